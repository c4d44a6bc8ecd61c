"""GTFS import: a feed's trip patterns as a route network (`--routes feed.zip`, `gtfs:PATH`).

`read_gtfs_network`: every distinct
trip pattern (a route's stop sequence; a pattern and its reverse are one bidirectional route)
becomes a route; each stop is matched to the nearest road node in the city's CRS, the
distances are reported, and a stop farther than `max_stop_distance_m` is an error naming it.
Stops matched to the same node one after the other are one stop; consecutive stops on
non-adjacent nodes are joined by the shortest road path (driven through, as for an existing
route file). With design rules (`network check`) the routes are held to K, L_min, L_max like a
routes JSON file of the same network (`design_constraints`).
The feed is read by `data.gtfs_feed.read_feed` (stated limits, streams, errors with member and
line).
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np
import pandas as pd

from transitnet.errors import DataError, RouteError, TransitnetError
from transitnet.data.gtfs_feed import (DEFAULT_MAX_STOP_DISTANCE_M, read_feed, table_line,
                                      trip_patterns)
from transitnet.outputs.gtfs import GTFS_PREFIX

def is_gtfs_source(routes: str) -> bool:
    """A `--routes` value that names a GTFS feed: `gtfs:PATH` or a `.zip` file."""
    s = str(routes)
    return s.startswith(GTFS_PREFIX) or s.lower().endswith(".zip")


def gtfs_path(routes: str) -> Path:
    s = str(routes)
    return Path(s[len(GTFS_PREFIX):] if s.startswith(GTFS_PREFIX) else s)


@dataclass
class StopMatch:
    """The road node a feed's stop was matched to, and how far it is."""

    stop_id: str
    node: int
    distance_m: float


@dataclass
class ImportReport:
    path: str
    patterns: int
    matches: dict[str, StopMatch]

    def line(self, city) -> str:
        d = np.array([m.distance_m for m in self.matches.values()])
        far = max(self.matches.values(), key=lambda m: m.distance_m)
        return (f"GTFS {self.path}: {self.patterns} trip pattern(s) → routes; "
                f"{len(self.matches)} stops matched to the nearest road node (distance mean "
                f"{d.mean():.1f} m, max {far.distance_m:.1f} m at stop {far.stop_id} → node "
                f"{city.node_ids[far.node]})")


def read_gtfs_network(path, city, *, crs: str | None = None,
                      max_stop_distance_m: float = DEFAULT_MAX_STOP_DISTANCE_M,
                      constraints=None):
    """A GTFS feed as a `RouteNetwork` on `city` (stop sequences, like an existing-routes
    file) and its `ImportReport`. With `constraints` (DesignConstraints) the network is held to
    K, L_min, L_max as a routes JSON file is. Errors name the feed, the member, the line, the
    stop or the route."""
    from scipy.spatial import cKDTree

    from transitnet.data.loaders import check_stop_sequence, expand_stop_sequence
    from transitnet.network.routes import Route, RouteNetwork
    from transitnet.outputs.geo import city_crs, from_lonlat

    path = Path(path)
    crs = city_crs(city, crs)
    feed = read_feed(path)
    src = feed.transitnet_source
    patterns = trip_patterns(feed)
    if not patterns:
        raise DataError("no trip of trips.txt has stop times in stop_times.txt: nothing to "
                        "import", file=str(path))
    st = feed.stop_times
    stops = feed.stops.assign(stop_id=feed.stops["stop_id"].astype(str),
                              _line=feed.stops.index + 2).set_index("stop_id")
    used = sorted({s for p in patterns for s in p.stop_ids})
    missing = [s for s in used if s not in stops.index]
    if missing:
        j = int(np.flatnonzero((st["stop_id"].astype(str) == missing[0]).to_numpy())[0])
        raise DataError(f"names stop_id {missing[0]!r}, which stops.txt lacks",
                        file=src.place("stop_times"), line=table_line(st, j), value=missing[0])
    lat = pd.to_numeric(stops.loc[used, "stop_lat"], errors="coerce").to_numpy(float)
    lon = pd.to_numeric(stops.loc[used, "stop_lon"], errors="coerce").to_numpy(float)
    bad = ~(np.isfinite(lat) & np.isfinite(lon) & (np.abs(lat) <= 90) & (np.abs(lon) <= 180))
    if bad.any():
        s = used[int(np.flatnonzero(bad)[0])]
        row = stops.loc[s]
        shown = ["empty" if pd.isna(row[k]) else f"{row[k]:g}" for k in ("stop_lat", "stop_lon")]
        raise DataError(f"stop {s!r} has no valid position (stop_lat {shown[0]}, stop_lon "
                        f"{shown[1]}; latitude -90..90, longitude -180..180)",
                        file=src.place("stops"), line=int(row["_line"]), value=s)
    xy = from_lonlat(np.column_stack([lon, lat]), crs)
    dist, node = cKDTree(np.asarray(city.xy, dtype=float)).query(xy)
    matches = {s: StopMatch(s, int(n), float(d)) for s, n, d in zip(used, node, dist)}
    far = [m for m in matches.values() if m.distance_m > max_stop_distance_m]
    if far:
        m = max(far, key=lambda m: m.distance_m)
        raise DataError(f"stop {m.stop_id!r} is {m.distance_m:.0f} m from the nearest road node "
                        f"of {city.name} (node {city.node_ids[m.node]}); the limit is "
                        f"{max_stop_distance_m:g} m (wrong city or CRS?)", file=str(path),
                        value=m.stop_id)
    routes, lines = [], []
    route_line = {str(r): table_line(feed.routes, j) for j, r in enumerate(feed.routes["route_id"])}
    for p in patterns:
        nodes = [matches[s].node for s in p.stop_ids]
        nodes = [v for j, v in enumerate(nodes) if j == 0 or v != nodes[j - 1]]
        where = f"{src.place('routes')}, line {route_line[p.route_id]}"
        check_stop_sequence(city, p.name, nodes, where, None)
        try:
            walk, mask = expand_stop_sequence(city, nodes)
        except ValueError as exc:
            raise DataError(f"route {p.name!r}: {exc}", file=where) from None
        routes.append(Route(walk, p.name, stops=mask))
        lines.append(where)
    net = RouteNetwork(city, routes)
    try:
        net.validate(constraints)
    except RouteError as exc:  # as for a routes file: the route's line, else the feed
        where = lines[exc.route] if exc.route is not None else str(path)
        raise RouteError(f"{where}: {exc}", route=exc.route) from None
    except TransitnetError as exc:
        raise DataError(str(exc), file=str(path)) from None
    return net, ImportReport(str(path), len(patterns), matches)
