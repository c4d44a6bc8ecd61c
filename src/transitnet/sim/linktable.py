"""Time-dependent link travel times for fast mode, from one car-only UXsim run (spec §3).

The car demand of the run does not depend on the route network (so one run serves every network
the design loop evaluates): it is the car share of a network that connected every pair — each
trip of the seeded trip set (`passengers.generate_trips`) whose mode uniform is ≥ α, carried as
a platoon with probability 1/Δn. The table holds, per directed link and time bin, the mean
UXsim actual travel time of a vehicle entering the link in that bin (UXsim's free-flow time
where no car entered). Computed once per (city, α, seed, settings) and cached on disk under
$TRANSITNET_CACHE or the user cache directory (platformdirs), and in memory.
"""

from __future__ import annotations

import hashlib
import os
from pathlib import Path

import numpy as np

from transitnet.atomic import atomic_path
from transitnet.sim.config import SimConfig

_MEM: dict = {}


def cache_dir() -> Path:
    env = os.environ.get("TRANSITNET_CACHE")
    if env:
        base = Path(env)
    else:
        import platformdirs

        base = Path(platformdirs.user_cache_dir("transitnet"))
    return base / "linktables"


def _key(city, alpha: float, seed: int, config: SimConfig) -> str:
    h = hashlib.sha1()
    for a in (city.link_ends, city.link_length, city.link_time, city.demand, city.xy):
        h.update(np.ascontiguousarray(a).tobytes())
    for v in (config.horizon_s, config.demand_start_s, config.demand_end_s, config.delta_n,
              config.reaction_time_s, config.table_bin_s, round(float(alpha), 6), int(seed)):
        h.update(repr(v).encode())
    h.update(b"v1")
    return h.hexdigest()[:16]


def car_only_platoons(city, alpha: float, seed: int, config: SimConfig):
    from transitnet.sim.evaluate import trips_for
    from transitnet.sim.passengers import car_platoons

    trips = trips_for(city, seed, config)
    return car_platoons(trips, trips.u_mode >= alpha, config.delta_n)


def compute_car_link_table(city, alpha: float, seed: int, config: SimConfig):
    """Run UXsim with cars only and bin the link travel times. Returns (table, bin_s, info)."""
    from transitnet.sim.uxworld import add_cars, build_world, cpp_available, link_actual_times

    bin_s = float(config.table_bin_s)
    n_bins = int(np.ceil(config.horizon_s / bin_s))
    ff = np.concatenate([city.link_time, city.link_time])
    platoons = car_only_platoons(city, alpha, seed, config)
    if platoons.n_platoons == 0:
        return np.repeat(ff[:, None], n_bins, axis=1), bin_s, platoons.to_json()
    W = build_world(city, config, cpp=cpp_available(), seed=seed)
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


def car_link_table(city, alpha: float, seed: int, config: SimConfig = SimConfig()):
    """(table (2m, bins) seconds, bin_s), from the disk/memory cache or a fresh UXsim run."""
    key = _key(city, alpha, seed, config)
    hit = _MEM.get(key)
    if hit is not None:
        return hit
    path = cache_dir() / f"{_safe(city.name)}-{key}.npz"
    if path.is_file():
        try:
            with np.load(path) as z:
                out = (z["table"], float(z["bin_s"]))
            if out[0].shape[0] == 2 * city.n_links:
                _MEM[key] = out
                return out
        except Exception:  # corrupt cache file: recompute
            pass
    table, bin_s, _info = compute_car_link_table(city, alpha, seed, config)
    with atomic_path(path) as tmp:
        with open(tmp, "wb") as f:
            np.savez(f, table=table, bin_s=bin_s)
    _MEM[key] = (table, bin_s)
    return table, bin_s


def _safe(name: str) -> str:
    return "".join(ch if ch.isalnum() or ch in "-_" else "_" for ch in str(name)) or "city"
