"""Fast mode: event-driven buses on a link travel-time table (spec §3).

With a fixed dwell, bus trajectories do not depend on passengers, so the mover computes every
bus's stop events (arrival = ALIGHT, departure = BOARD) from the link table in one compiled
pass, sorts them by time, and the shared transit logic (`transit.py`) runs over them. There is
no loop over simulation time steps: the work is proportional to the number of stop events.

The link table gives, for each directed link and each time bin, the travel time of a vehicle
entering the link in that bin: free flow (one bin), or the mean link travel times measured in
one car-only UXsim run of the scenario (`linktable.py`, cached on disk).
"""

from __future__ import annotations

import numpy as np
from numba import njit

from transitnet.sim.fleet import Fleet
from transitnet.sim.transit import ALIGHT, BOARD


@njit(cache=True)
def _bus_events(fill, out_t, out_kind, out_bus, out_route, out_dir, out_pos,
                bus_route, bus_dir, bus_pos, bus_t0, r_off, seg_off, seg_fwd, seg_bwd,
                table, bin_s, dwell, horizon):
    nb = table.shape[1]
    c = 0
    for b in range(bus_route.shape[0]):
        k = bus_route[b]
        n = r_off[k + 1] - r_off[k]
        so = seg_off[k]
        d = bus_dir[b]
        pos = bus_pos[b]
        t = bus_t0[b]
        while t <= horizon:
            if fill:
                out_t[c] = t
                out_kind[c] = BOARD
                out_bus[c] = b
                out_route[c] = k
                out_dir[c] = d
                out_pos[c] = pos
            c += 1
            if d == 0:
                dl = seg_fwd[so + pos]
                nxt = pos + 1
            else:
                dl = seg_bwd[so + pos - 1]
                nxt = pos - 1
            ib = int(t / bin_s)
            if ib >= nb:
                ib = nb - 1
            t = t + table[dl, ib]
            if t > horizon:
                break
            pos = nxt
            if fill:
                out_t[c] = t
                out_kind[c] = ALIGHT
                out_bus[c] = b
                out_route[c] = k
                out_dir[c] = d
                out_pos[c] = pos
            c += 1
            if (d == 0 and pos == n - 1) or (d == 1 and pos == 0):
                d = 1 - d
            t = t + dwell
    return c


def bus_events(fleet: Fleet, table: np.ndarray, bin_s: float, horizon: float):
    """All stop events of the fleet up to the horizon, sorted by (time, ALIGHT before BOARD, bus).

    Returns (t, kind, bus, route, dir, pos) arrays.
    """
    table = np.ascontiguousarray(table, dtype=np.float64)
    if table.ndim == 1:
        table = table[:, None]
    args = (fleet.bus_route, fleet.bus_dir, fleet.bus_pos, fleet.bus_t0, fleet.routes.off,
            np.ascontiguousarray(fleet.seg_off), fleet.seg_dl_fwd, fleet.seg_dl_bwd, table,
            float(bin_s), float(fleet.dwell_s), float(horizon))
    z_f, z_i = np.zeros(0), np.zeros(0, dtype=np.int64)
    n = _bus_events(False, z_f, z_i, z_i, z_i, z_i, z_i, *args)
    t = np.empty(n)
    kind, bus, route, d, pos = (np.empty(n, dtype=np.int64) for _ in range(5))
    _bus_events(True, t, kind, bus, route, d, pos, *args)
    order = np.lexsort((bus, kind, t))
    return t[order], kind[order], bus[order], route[order], d[order], pos[order]


def free_flow_table(city) -> np.ndarray:
    """(2m, 1) free-flow time of each directed link."""
    t = city.link_time
    return np.concatenate([t, t])[:, None]


def link_table_for(sc):
    """(table (2m, bins), bin_s, source) for the scenario, per `config.link_times`."""
    c = sc.config
    if c.link_times == "free":
        return free_flow_table(sc.city), c.horizon_s, "free"
    if c.link_times == "uxsim":
        from transitnet.sim.linktable import car_link_table

        table, bin_s = car_link_table(sc.city, sc.alpha, sc.seed, c)
        return table, bin_s, "uxsim"
    raise ValueError(f"config.link_times must be 'free' or 'uxsim', got {c.link_times!r}")


def run_fast(sc, state):
    """Fast mover: all bus stop events from the link table, then the transit logic over them."""
    table, bin_s, source = link_table_for(sc)
    ev = bus_events(sc.fleet, table, bin_s, sc.config.horizon_s)
    state.process(*ev)
    state.finish(sc.config.horizon_s)
    n_car = int((~sc.bus).sum())
    return {"intended": n_car, "simulated": 0}, {"link_times": source, "bus_events": int(len(ev[0]))}
