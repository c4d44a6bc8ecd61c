"""Bus fleet and dispatch (docs/model.md §7), shared by both movers.

Route k runs n_k = ceil(f_k · cycle_k / 3600) vehicles (or the n_k a fleet budget set, with
f_k = n_k · 3600 / cycle_k; see network.frequencies.budget_frequencies), cycle_k = 2 × (Σ link free-flow times +
dwell × (stops_k − 1)); a node the route only drives through (not a stop) has no dwell. The vehicles are spread evenly around the cycle at t = 0: vehicle i has
phase φ_i = i · cycle_k / n_k, vehicle 0 leaves terminal A (the first node) at t = 0 and, for
even n_k, vehicle n_k/2 leaves terminal B at t = 0; the others start at the stop their phase
puts them next (they wait there until the time the free-flow cycle would have them leave it;
only stops are starting points).
Every vehicle shuttles end to end until the horizon, with the dwell at every stop (terminals
included). So the headway in each direction is cycle_k / n_k ≤ 3600 / f_k from the start.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from transitnet.sim.transit import RouteArrays


@dataclass(frozen=True)
class Fleet:
    routes: RouteArrays
    seg_dl_fwd: np.ndarray  # (Σ (n_k − 1),) directed link index of segment j, forward
    seg_dl_bwd: np.ndarray  # same, driven backwards (node j+1 -> node j)
    seg_time_ff: np.ndarray  # (Σ (n_k − 1),) free-flow seconds of each segment
    cycle_s: np.ndarray  # (K,)
    vehicles: np.ndarray  # (K,) n_k
    bus_route: np.ndarray  # (B,)
    bus_dir: np.ndarray  # (B,) direction of its first departure
    bus_pos: np.ndarray  # (B,) stop position of its first departure
    bus_t0: np.ndarray  # (B,) time of its first departure
    dwell_s: float

    @property
    def n_buses(self) -> int:
        return int(self.bus_route.shape[0])

    @property
    def seg_off(self) -> np.ndarray:
        """(K,) index of route k's first segment in the seg_* arrays."""
        return self.routes.off[:-1] - np.arange(self.routes.n_routes)


def directed_link(city, a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Directed link index (city.directed_edges order): link l as (u,v) is l, as (v,u) is l+m."""
    lid = city.link_id_matrix[a, b]
    if np.any(lid < 0):
        bad = int(np.flatnonzero(lid < 0)[0])
        raise ValueError(f"route nodes {city.node_ids[a[bad]]} and {city.node_ids[b[bad]]} "
                         "are not joined by a link")
    forward = city.link_ends[lid, 0] == a
    return np.where(forward, lid, lid + city.n_links)


def link_steps(city, step_s: float) -> tuple[np.ndarray, np.ndarray]:
    """Per directed link: (steps of the free-flow time rounded up, steps UXsim needs from the
    step a held bus is moved onto the link to the step it is at the link's end).

    UXsim moves a bus that has been standing at a stop onto its next link with one step of
    travel carried over and then drives it in the same step, so it reaches the end after
    max(ceil(L / (u·Δt)) − 2, 0) steps; a vehicle starting from a node's queue reaches it
    ceil(L / (u·Δt)) steps after its departure step.
    """
    L = np.concatenate([city.link_length, city.link_length])
    ff = np.concatenate([city.link_time, city.link_time])
    n = np.ceil(ff / step_s - 1e-9).astype(np.int64)
    n_ux = np.ceil(L / ((L / ff) * step_s) - 1e-9).astype(np.int64)
    return n, np.maximum(n_ux - 2, 0)


def build_fleet(city, routes: RouteArrays, freq, dwell_s: float, step_s: float = 0.0, *,
                vehicles=None) -> Fleet:
    """Vehicles per route and their starting states from the frequencies (buses/h/direction).

    `vehicles` (K,), when given, are the vehicles per route as they are (the fleet budget sets
    them; `freq` is then only checked for its shape): both movers take the fleet from here, so
    they run the same vehicles. With step_s > 0 the first departures are put on the step grid
    (rounded up), as a UXsim vehicle can only depart at a step."""
    freq = np.asarray(freq, dtype=float)
    K = routes.n_routes
    if freq.shape != (K,):
        raise ValueError(f"need one frequency per route ({K}), got shape {freq.shape}")
    if vehicles is not None:
        vehicles = np.asarray(vehicles, dtype=np.int64)
        if vehicles.shape != (K,) or np.any(vehicles < 1):
            raise ValueError(f"need one vehicle count >= 1 per route ({K}), got "
                             f"{vehicles.tolist()}")
    fwd, bwd, tff = [], [], []
    for k in range(K):
        r = routes.route(k)
        a, b = r[:-1], r[1:]
        fwd.append(directed_link(city, a, b))
        bwd.append(directed_link(city, b, a))
        tff.append(city.link_time[city.link_id_matrix[a, b]])
    cat = (lambda xs, dt: np.concatenate(xs).astype(dt)) if K else (lambda xs, dt: np.zeros(0, dt))
    seg_fwd, seg_bwd, seg_t = cat(fwd, np.int64), cat(bwd, np.int64), cat(tff, np.float64)
    dws = [dwell_s * routes.route_stop(k).astype(np.float64) for k in range(K)]  # per position
    cycle = (np.array([2.0 * (tff[k].sum() + dws[k][1:].sum()) for k in range(K)]) if K
             else np.zeros(0))
    if vehicles is None:
        vehicles = np.maximum(1, np.ceil(freq * cycle / 3600.0 - 1e-9)).astype(np.int64)
    br, bd, bp, bt = [], [], [], []
    for k in range(K):
        t = tff[k]
        dw = dws[k]
        st = routes.route_stop(k)
        n = len(t) + 1
        half = cycle[k] / 2.0
        # departures of one free-flow cycle: (phase, dir, pos)
        fwd_ph = np.concatenate([[0.0], np.cumsum(t[:-1] + dw[1:-1])]) if n > 1 else np.zeros(0)
        bwd_ph = half + np.concatenate([[0.0], np.cumsum((t + dw[:-1])[::-1][:-1])])
        ph = np.concatenate([fwd_ph, bwd_ph, [cycle[k]]])
        dirs = np.concatenate([np.zeros(n - 1, np.int64), np.ones(n - 1, np.int64), [0]])
        poss = np.concatenate([np.arange(n - 1), np.arange(n - 1, 0, -1), [0]])
        keep = st[poss]  # buses start only at stops
        ph, dirs, poss = ph[keep], dirs[keep], poss[keep]
        nv = int(vehicles[k])
        phi = np.arange(nv) * (cycle[k] / nv)
        j = np.searchsorted(ph, phi - 1e-9, side="left")
        br.append(np.full(nv, k, np.int64))
        bd.append(dirs[j])
        bp.append(poss[j])
        t0 = np.maximum(ph[j] - phi, 0.0)
        if step_s > 0:
            t0 = np.ceil(t0 / step_s - 1e-9) * step_s
        bt.append(t0)
    return Fleet(routes=routes, seg_dl_fwd=seg_fwd, seg_dl_bwd=seg_bwd, seg_time_ff=seg_t,
                 cycle_s=cycle, vehicles=vehicles,
                 bus_route=cat(br, np.int64), bus_dir=cat(bd, np.int64),
                 bus_pos=cat(bp, np.int64), bus_t0=cat(bt, np.float64), dwell_s=float(dwell_s))
