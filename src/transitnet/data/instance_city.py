"""A Mandl/Mumford benchmark instance as a city of the simulation (issue 21's evaluation set).

The static benchmark scores route sets by the instance's trip matrix as weights, so its scale
never matters there. The simulation, the environment and the designers read a city's demand as
trips per *peak hour* (`City.demand`), and the instances give *daily* trips (their README): read
as an hour, Mumford1's 1.9 million trips flood a 70-node city: the construction baselines
all serve 7–10 % of them (README), and designs hardly differ. So an instance becomes a city by one of two
stated rules, OD by OD (the pattern is the instance's):

- `peak_share`: the peak hour carries this share of the day's trips (`PEAK_HOUR_SHARE_OF_DAILY`,
  ~10 %, the usual planning figure). Faithful to the instance's scale, which is large: Mumford1
  becomes 2,750 trips per node and hour (Bloomington: 64), one fast evaluation 0.1–1 s;
- `trips_per_node`: the total is this many trips per node and hour. The evaluation set of the
  general policies uses the generated cities' density (`EVALUATION_TRIPS_PER_NODE` = 1,000
  inhabitants per node × 5 % peak-hour trips = 50), so that an instance tests a policy on its
  road graph and OD pattern at the density of the other test cities.

Road graph, link times (lengths = time × the nominal speed, `loaders`) and the standard
constraints are the instance's; there is no transit centre.
"""

from __future__ import annotations

import dataclasses

import numpy as np

from transitnet.errors import TransitnetError

PEAK_HOUR_SHARE_OF_DAILY = 0.10
"""Share of a day's trips made in the busiest hour: ~10 %, the usual planning figure (the same
assumption as `gravity.PEAK_SHARE_OF_POPULATION`'s ~10 % of a day's trips per person)."""
INSTANCES = ("mandl", "mumford0", "mumford1", "mumford2", "mumford3")


def evaluation_trips_per_node() -> float:
    """Peak-hour trips per node of the generated cities (inhabitants per node × peak share)."""
    from transitnet.data.gravity import PEAK_SHARE_OF_POPULATION
    from transitnet.data.synthetic import PEOPLE_PER_NODE

    return PEAK_SHARE_OF_POPULATION * PEOPLE_PER_NODE


def instance_city(name: str, *, peak_share: float | None = None,
                  trips_per_node: float | None = None):
    """The registry instance `name` (mandl, mumford0..3) as a `City` with peak-hour demand:
    the daily trips × `peak_share` (default `PEAK_HOUR_SHARE_OF_DAILY`), or scaled to
    `trips_per_node` × n trips in all."""
    from transitnet.data.registry import load_city

    if name not in INSTANCES:
        raise TransitnetError(f"unknown instance {name!r}; choose one of {', '.join(INSTANCES)}")
    if peak_share is not None and trips_per_node is not None:
        raise TransitnetError("--peak-share and --trips-per-node are exclusive: give one")
    for option, value, top in (("--peak-share", peak_share, 1.0),
                               ("--trips-per-node", trips_per_node, 1e6)):
        if value is not None and (isinstance(value, bool) or not isinstance(value, (int, float))
                                  or not np.isfinite(value) or not 0 < value <= top):
            raise TransitnetError(f"{option} must be a number in (0, {top:g}], got {value!r}")
    daily = load_city(name)
    if trips_per_node is not None:
        factor = float(trips_per_node) * daily.n_nodes / float(daily.demand.sum())
        how = f"scaled to {trips_per_node:g} trips per node and peak hour"
    else:
        factor = PEAK_HOUR_SHARE_OF_DAILY if peak_share is None else float(peak_share)
        how = f"daily trips × {factor:g}: the peak hour"
    return dataclasses.replace(
        daily, demand=daily.demand * factor, warnings=list(daily.warnings),
        source=f"{daily.source} ({how})", source_files=list(daily.source_files))
