"""Time-dependent link travel times for fast mode, from one car-only UXsim run (docs/model.md §12.3).

The car demand of the run does not depend on the route network (so one run serves every network
the design loop evaluates). `SimConfig.link_table_cars` says which it is:

- "connected" (default): the car share of a network that connected every pair — each trip of
  the seeded trip set (`passengers.generate_trips`) whose mode uniform is ≥ α. At α = 1.0 there
  are no cars at all, although a real network's unconnected pairs go by car (5,391 car trips
  with Bloomington's existing routes).
- "existing": those, plus every trip of the pairs the city's *own* routes leave unconnected —
  the exact car demand of the existing network's scenario, an approximation for any other
  network (its unconnected set differs; an exact table per network would need a UXsim run per
  evaluation, which is what fast mode exists to avoid). It is not the default because it did
  not make fast mode agree better with UXsim on the one network where it is exact (Bloomington
  existing routes, α = 1.0, seed 0; fast "connected" / fast "existing" / UXsim): service rate
  89.4 / 90.4 / 90.5 %, wait 23.7 / 22.4 / 23.1 min, transfer rate 74.5 / 75.1 / 75.4 %,
  travel time 40.1 / 38.6 / 40.2 min — closer in service and transfer rate, as far off in
  wait (2.8 % against 2.7 %) and further off in travel time (3.8 % against 0.2 %); at
  α = 0.3 it moves wait and travel time by < 0.2 %.

Each car trip is carried as a platoon with probability 1/Δn. The table holds, per directed link
and time bin, the mean UXsim actual travel time of a vehicle entering the link in that bin
(UXsim's free-flow time where no car entered). Computed once per (city content, α, seed,
settings) and cached on disk under $TRANSITNET_CACHE or the user cache directory (platformdirs),
and in memory (the `_MEM_MAX` most recently used tables).
"""

from __future__ import annotations

import hashlib
import os
from collections import OrderedDict
from pathlib import Path

import numpy as np

from transitnet.atomic import atomic_path
from transitnet.sim.config import SimConfig

_MEM: OrderedDict = OrderedDict()  # key -> (table, bin_s), least recently used first
_MEM_MAX = 8

def cache_dir() -> Path:
    """`linktables/` of transitnet's one cache folder (see transitnet.cache)."""
    from transitnet.cache import cache_dir as shared_cache_dir

    return shared_cache_dir("linktables")


def _key(city, alpha: float, seed: int, config: SimConfig, city_key: str | None = None) -> str:
    """Content key of a table: the city's content (`city_key`: its content_key, when the
    caller has it), the routes behind the car demand (link_table_cars "existing") and every
    setting the car-only run depends on."""
    cars = config.link_table_cars
    h = hashlib.sha1()
    h.update((city.content_key() if city_key is None else city_key).encode())
    for v in (config.horizon_s, config.demand_start_s, config.demand_end_s, config.delta_n,
              config.reaction_time_s, config.table_bin_s, config.jam_density,
              round(float(alpha), 6), int(seed), cars):
        h.update(repr(v).encode())
    if cars == "existing":
        for r in city.existing_routes:
            h.update(repr((tuple(r.path), tuple(r.stops))).encode())
    h.update(b"v2")
    return h.hexdigest()[:16]


def unconnected_by_existing(city, config: SimConfig) -> np.ndarray:
    """(p,) bool per row of `city.od_pairs`: no journey on the city's own routes (all False
    when the city has none)."""
    from transitnet.network.paths import plan_paths
    from transitnet.network.routes import RouteNetwork

    if not city.existing_routes:
        return np.zeros(len(city.od_pairs), dtype=bool)
    plans = plan_paths(city, RouteNetwork.existing(city), service=config, pairs=city.od_pairs)
    return ~(plans.reachable & (plans.pair_n_legs > 0))


def car_only_platoons(city, alpha: float, seed: int, config: SimConfig):
    """The car platoons of the car-only run (`config.link_table_cars`, see the module doc)."""
    from transitnet.sim.passengers import car_platoons, trips_for

    trips = trips_for(city, seed, config)
    car = trips.u_mode >= alpha
    if config.link_table_cars == "existing":
        car = car | unconnected_by_existing(city, config)[trips.pair]
    return car_platoons(trips, car, config.delta_n)


def compute_car_link_table(city, alpha: float, seed: int, config: SimConfig):
    """Run UXsim with cars only and bin the link travel times. Returns (table, bin_s, info)."""
    from transitnet.sim.uxworld import (add_cars, build_world, cpp_available,
                                        link_actual_times, quiet_uxsim)

    bin_s = float(config.table_bin_s)
    n_bins = int(np.ceil(config.horizon_s / bin_s))
    ff = np.concatenate([city.link_time, city.link_time])
    platoons = car_only_platoons(city, alpha, seed, config)
    if platoons.n_platoons == 0:
        return np.repeat(ff[:, None], n_bins, axis=1), bin_s, platoons.to_json()
    W = build_world(city, config, cpp=cpp_available(), seed=seed)
    with quiet_uxsim():
        add_cars(W, platoons)
        W.exec_simulation()
    tt = link_actual_times(W, 2 * city.n_links)  # (2m, TSIZE)
    dt = float(W.DELTAT)
    steps = tt.shape[1]
    per_bin = max(1, int(round(bin_s / dt)))
    n_full = int(np.ceil(steps / per_bin))
    pad = n_full * per_bin - steps
    if pad:
        tt = np.concatenate([tt, np.repeat(tt[:, -1:], pad, axis=1)], axis=1)
    table = tt.reshape(tt.shape[0], n_full, per_bin).mean(axis=2)
    if table.shape[1] < n_bins:
        table = np.concatenate([table, np.repeat(table[:, -1:], n_bins - table.shape[1], axis=1)],
                               axis=1)
    table = np.maximum(table[:, :n_bins], ff[:, None])
    return table, bin_s, platoons.to_json()


def car_link_table(city, alpha: float, seed: int, config: SimConfig = SimConfig(), *,
                   city_key: str | None = None):
    """(table (2m, bins) seconds, bin_s), from the disk/memory cache or a fresh UXsim run."""
    key = _key(city, alpha, seed, config, city_key)
    hit = _MEM.get(key)
    if hit is not None:
        _MEM.move_to_end(key)
        return hit
    path = cache_dir() / f"{_safe(city.name)}-{key}.npz"
    out = None
    if path.is_file():
        try:
            with np.load(path) as z:
                out = (z["table"], float(z["bin_s"]))
            if out[0].shape[0] != 2 * city.n_links:
                out = None
        except Exception:  # corrupt cache file: recompute
            out = None
    if out is None:
        table, bin_s, _info = compute_car_link_table(city, alpha, seed, config)
        with atomic_path(path) as tmp:
            with open(tmp, "wb") as f:
                np.savez(f, table=table, bin_s=bin_s)
        out = (table, bin_s)
    _remember(key, out)
    return out


def _remember(key: str, value) -> None:
    """Keep a table in the memory cache (the `_MEM_MAX` most recent)."""
    _MEM[key] = value
    while len(_MEM) > _MEM_MAX:
        _MEM.popitem(last=False)


def table_entry(city, alpha: float, seed: int, config: SimConfig = SimConfig()):
    """(key, (table, bin_s)) of a scenario's table, for another process's `preload` (the Ray
    backend sends the tables of an experiment's evaluations once)."""
    return _key(city, alpha, seed, config), car_link_table(city, alpha, seed, config)


def preload(entries: dict) -> None:
    """Put tables computed elsewhere (`table_entry`) into this process's memory cache."""
    for key, value in entries.items():
        if key not in _MEM:
            _remember(key, value)


def _safe(name: str) -> str:
    return "".join(ch if ch.isalnum() or ch in "-_" else "_" for ch in str(name)) or "city"
