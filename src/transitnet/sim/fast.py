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

import heapq

import numpy as np
from numba import njit

from transitnet.sim.fleet import Fleet
from transitnet.sim.passengers import cars_not_simulated
from transitnet.sim.transit import ALIGHT, BOARD


@njit(cache=True)
def _bus_events(fill, out_t, out_kind, out_bus, out_route, out_dir, out_pos,
                bus_route, bus_dir, bus_pos, bus_t0, r_off, seg_off, seg_fwd, seg_bwd,
                table, bin_s, dwell, horizon, r_stop):
    """Stop events of every bus (free of each other). A position that is not a stop (r_stop)
    is driven through: no events, no dwell."""
    nb = table.shape[1]
    c = 0
    for b in range(bus_route.shape[0]):
        k = bus_route[b]
        ro = r_off[k]
        n = r_off[k + 1] - ro
        so = seg_off[k]
        d = bus_dir[b]
        pos = bus_pos[b]
        t = bus_t0[b]
        at_stop = r_stop[ro + pos]
        while t <= horizon:
            if at_stop:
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
            at_stop = r_stop[ro + pos]
            if not at_stop:
                continue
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


_ARRIVE = 0
_RELEASE = 1
_ADMIT = 2


@njit(cache=True)
def _enter(x, nl, t, horizon, head, tail, nxt_on, occ, last_leave, t_free, cur_link,
           blocked_until, step, table, bin_s, gap, heap, seq):
    """Bus x enters link nl at time t (at its tail); it heads for the stop at the link's end.
    The next vehicle can enter once x has moved on (one step later)."""
    nb = table.shape[1]
    nxt_on[x] = -1
    if tail[nl] < 0:
        head[nl] = x
    else:
        nxt_on[tail[nl]] = x
    tail[nl] = x
    occ[nl] += 1
    if t + step > blocked_until[nl]:
        blocked_until[nl] = t + step
    ib = int(t / bin_s)
    if ib >= nb:
        ib = nb - 1
    t_free[x] = t + table[nl, ib]
    cur_link[x] = nl
    if head[nl] == x:
        ta = t_free[x]
        if ta < last_leave[nl] + gap:
            ta = last_leave[nl] + gap
        if ta <= horizon:
            heapq.heappush(heap, (ta, seq, _ARRIVE, x))
            seq += 1
    return seq


@njit(cache=True)
def _leave(x, dl, t, gap, horizon, head, tail, nxt_on, occ, last_leave, t_free, cur_link,
           link_cap, blocked_until, step, heap, seq):
    """Bus x (the head of link dl) leaves the stop at its end at time t. The bus behind it may
    now reach the stop. If the link was full (jammed to its entrance), its entrance frees
    only when the backward wave has moved every remaining bus up one place (one step each);
    then an ADMIT event lets a waiting bus in."""
    full = occ[dl] >= link_cap[dl]
    h = nxt_on[x]
    head[dl] = h
    if h < 0:
        tail[dl] = -1
    nxt_on[x] = -1
    occ[dl] -= 1
    cur_link[x] = -1
    last_leave[dl] = t
    if h >= 0:
        ta = t_free[h]
        if ta < t + gap:
            ta = t + gap
        if ta <= horizon:
            heapq.heappush(heap, (ta, seq, _ARRIVE, h))
            seq += 1
    t_f = t + occ[dl] * step if full else t
    if t_f > blocked_until[dl]:
        blocked_until[dl] = t_f
    if blocked_until[dl] <= horizon:
        heapq.heappush(heap, (blocked_until[dl], seq, _ADMIT, dl))
        seq += 1
    return seq


@njit(cache=True)
def _fifo_push(q_head, q_tail, q_next, q, b):
    """Append bus b to FIFO queue q (linked list: head/tail per queue, next per bus)."""
    if q_tail[q] < 0:
        q_head[q] = b
    else:
        q_next[q_tail[q]] = b
    q_tail[q] = b


@njit(cache=True)
def _bus_events_queued(out_t, out_kind, out_bus, out_route, out_dir, out_pos,
                       bus_route, bus_dir, bus_pos, bus_t0, r_off, seg_off, seg_fwd, seg_bwd,
                       table, bin_s, dwell, horizon, r_stop, link_cap, gap, hold_extra,
                       r_nodes, dl_start, n_nodes, step):
    """Buses on one-lane links, event by event (a heap of ARRIVE / RELEASE / ADMIT events).

    Each directed link is a FIFO: no overtaking, and a bus reaches the stop at the link's end
    only after the bus ahead of it has left that stop (+ gap). A link holds at most
    link_cap[dl] buses (its length over a platoon's jam spacing); a bus whose dwell is over but
    whose next link is full waits at its stop — still blocking its own link — until there is
    room (spillback). A bus that starts a run (at t = 0, or after the dwell at a terminal, where
    it leaves the road) departs through its node's FIFO departure queue, whose head blocks the
    rest, and which goes before buses waiting on the road (UXsim generates before it
    transfers). A link takes one new vehicle per step. A bus physically leaves its stop
    hold_extra[next link] after its dwell (UXsim step grid, see `bus_link_times`). At a
    position that is not a stop (r_stop) the bus is handled as at a stop with no dwell and no
    events (it drives through).
    Returns the number of events, or -1 when the output arrays are too small.
    """
    n_dl = table.shape[0]
    cap = out_t.shape[0]
    B = bus_route.shape[0]
    head = np.full(n_dl, -1, np.int64)
    tail = np.full(n_dl, -1, np.int64)
    nxt_on = np.full(B, -1, np.int64)
    occ = np.zeros(n_dl, np.int64)
    blocked_until = np.full(n_dl, -np.inf)
    wl_head = np.full(n_dl, -1, np.int64)
    wl_tail = np.full(n_dl, -1, np.int64)
    wl_next = np.full(B, -1, np.int64)
    g_head = np.full(n_nodes, -1, np.int64)
    g_tail = np.full(n_nodes, -1, np.int64)
    last_leave = np.full(n_dl, -np.inf)
    cur_link = np.full(B, -1, np.int64)
    want = np.full(B, -1, np.int64)
    t_free = np.zeros(B)
    cur_dir = bus_dir.copy()
    cur_pos = bus_pos.copy()
    heap = [(0.0, 0, 0, 0)]
    heap.pop()
    seq = 0
    for b in range(B):
        if bus_t0[b] <= horizon:
            heap.append((bus_t0[b], seq, _RELEASE, b))
            seq += 1
    heapq.heapify(heap)
    c = 0
    while len(heap) > 0:
        t, _s, typ, b = heapq.heappop(heap)
        if typ == _ADMIT:
            dl = b
            if t < blocked_until[dl] - 1e-9:
                continue  # a later ADMIT of this link is scheduled
            # 1. the departure queue of the link's start node (head first; it blocks the rest)
            node = dl_start[dl]
            while g_head[node] >= 0:
                g = g_head[node]
                nl = want[g]
                if occ[nl] >= link_cap[nl]:
                    break
                if t < blocked_until[nl] - 1e-9:
                    heapq.heappush(heap, (blocked_until[nl], seq, _ADMIT, nl))
                    seq += 1
                    break
                g_head[node] = wl_next[g]
                if g_head[node] < 0:
                    g_tail[node] = -1
                wl_next[g] = -1
                want[g] = -1
                seq = _enter(g, nl, t, horizon, head, tail, nxt_on, occ, last_leave, t_free,
                             cur_link, blocked_until, step, table, bin_s, gap, heap, seq)
            # 2. a bus waiting on the road to enter dl
            if wl_head[dl] >= 0 and occ[dl] < link_cap[dl]:
                if t < blocked_until[dl] - 1e-9:
                    heapq.heappush(heap, (blocked_until[dl], seq, _ADMIT, dl))
                    seq += 1
                else:
                    x = wl_head[dl]
                    wl_head[dl] = wl_next[x]
                    if wl_head[dl] < 0:
                        wl_tail[dl] = -1
                    wl_next[x] = -1
                    want[x] = -1
                    seq = _leave(x, cur_link[x], t, gap, horizon, head, tail, nxt_on, occ,
                                 last_leave, t_free, cur_link, link_cap, blocked_until, step,
                                 heap, seq)
                    seq = _enter(x, dl, t, horizon, head, tail, nxt_on, occ, last_leave,
                                 t_free, cur_link, blocked_until, step, table, bin_s, gap,
                                 heap, seq)
            continue
        k = bus_route[b]
        n = r_off[k + 1] - r_off[k]
        so = seg_off[k]
        d = cur_dir[b]
        pos = cur_pos[b]
        if c >= cap:
            return -1
        out_t[c] = t
        out_bus[c] = b
        out_route[c] = k
        out_dir[c] = d
        if typ == _RELEASE:
            out_kind[c] = BOARD
            out_pos[c] = pos
            if r_stop[r_off[k] + pos]:
                c += 1
            if d == 0:
                nl = seg_fwd[so + pos]
            else:
                nl = seg_bwd[so + pos - 1]
            free = occ[nl] < link_cap[nl]
            open_now = free and t >= blocked_until[nl] - 1e-9
            if cur_link[b] < 0:
                # off the road (run start): through the node's departure queue
                node = r_nodes[r_off[k] + pos]
                if g_head[node] < 0 and open_now:
                    seq = _enter(b, nl, t, horizon, head, tail, nxt_on, occ, last_leave,
                                 t_free, cur_link, blocked_until, step, table, bin_s, gap,
                                 heap, seq)
                else:
                    want[b] = nl
                    _fifo_push(g_head, g_tail, wl_next, node, b)
                    if free:
                        heapq.heappush(heap, (max(t, blocked_until[nl]), seq, _ADMIT, nl))
                        seq += 1
            elif open_now and wl_head[nl] < 0:
                seq = _leave(b, cur_link[b], t + hold_extra[nl], gap, horizon, head, tail,
                             nxt_on, occ, last_leave, t_free, cur_link, link_cap,
                             blocked_until, step, heap, seq)
                seq = _enter(b, nl, t, horizon, head, tail, nxt_on, occ, last_leave, t_free,
                             cur_link, blocked_until, step, table, bin_s, gap, heap, seq)
            else:
                want[b] = nl
                _fifo_push(wl_head, wl_tail, wl_next, nl, b)
                if free:
                    heapq.heappush(heap, (max(t, blocked_until[nl]), seq, _ADMIT, nl))
                    seq += 1
        else:
            out_kind[c] = ALIGHT
            nxt = pos + 1 if d == 0 else pos - 1
            out_pos[c] = nxt
            nxt_stop = r_stop[r_off[k] + nxt]
            if nxt_stop:
                c += 1
            cur_pos[b] = nxt
            if (d == 0 and nxt == n - 1) or (d == 1 and nxt == 0):
                cur_dir[b] = 1 - d
                # the run ends: the bus leaves the road while it dwells at the terminal
                seq = _leave(b, cur_link[b], t, gap, horizon, head, tail, nxt_on, occ,
                             last_leave, t_free, cur_link, link_cap, blocked_until, step, heap,
                             seq)
            t_dep = t + dwell if nxt_stop else t
            if t_dep <= horizon:
                heapq.heappush(heap, (t_dep, seq, _RELEASE, b))
                seq += 1
    return c


def bus_link_times(city, table: np.ndarray, step_s: float) -> np.ndarray:
    """Bus link times on UXsim's step grid: the free-flow time rounded up to whole steps (what
    a UXsim bus takes, see `uxsim_mode`), plus the congestion in `table` (its time above free
    flow)."""
    from transitnet.sim.fleet import link_steps

    ff = np.concatenate([city.link_time, city.link_time])
    n, _ = link_steps(city, step_s)
    delay = np.maximum(table - ff[:, None], 0.0)
    return n[:, None] * step_s + delay


def link_capacity(city, config) -> np.ndarray:
    """Buses a directed link holds in a jam: length / (Δn / jam density) (UXsim defaults)."""
    L = np.concatenate([city.link_length, city.link_length])
    spacing = config.delta_n / config.jam_density
    return np.maximum(np.ceil(L / spacing - 1e-9), 1).astype(np.int64)


def bus_events(fleet: Fleet, table: np.ndarray, bin_s: float, horizon: float, *,
               queueing: bool = False, gap_s: float = 0.0, link_cap=None, hold_extra=None,
               dl_start=None, n_nodes: int = 0, step_s: float = 0.0):
    """All stop events of the fleet up to the horizon, sorted by (time, ALIGHT before BOARD, bus).

    Buses are independent (`queueing=False`: one compiled pass per bus) or queue on one-lane
    links (`queueing=True`: a heap of link-entry events). Returns (t, kind, bus, route, dir,
    pos) arrays.
    """
    table = np.ascontiguousarray(table, dtype=np.float64)
    if table.ndim == 1:
        table = table[:, None]
    args = (fleet.bus_route, fleet.bus_dir, fleet.bus_pos, fleet.bus_t0, fleet.routes.off,
            np.ascontiguousarray(fleet.seg_off), fleet.seg_dl_fwd, fleet.seg_dl_bwd, table,
            float(bin_s), float(fleet.dwell_s), float(horizon),
            np.ascontiguousarray(fleet.routes.stop, dtype=np.bool_))
    z_f, z_i = np.zeros(0), np.zeros(0, dtype=np.int64)
    n = _bus_events(False, z_f, z_i, z_i, z_i, z_i, z_i, *args)
    if queueing:
        cap = n + 64
        while True:
            t = np.empty(cap)
            kind, bus, route, d, pos = (np.empty(cap, dtype=np.int64) for _ in range(5))
            lc = (np.full(table.shape[0], 1 << 30, dtype=np.int64) if link_cap is None
                  else np.ascontiguousarray(link_cap, dtype=np.int64))
            he = (np.zeros(table.shape[0]) if hold_extra is None
                  else np.ascontiguousarray(hold_extra, dtype=np.float64))
            n = _bus_events_queued(t, kind, bus, route, d, pos, *args, lc, float(gap_s), he,
                                   fleet.routes.nodes, np.ascontiguousarray(dl_start, dtype=np.int64),
                                   int(n_nodes), float(step_s))
            if n >= 0:
                break
            cap *= 2
        t, kind, bus, route, d, pos = t[:n], kind[:n], bus[:n], route[:n], d[:n], pos[:n]
    else:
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
    c = sc.config
    hold_extra = None
    if c.fast_uxsim_steps:
        from transitnet.sim.fleet import link_steps

        step = c.delta_n * c.reaction_time_s
        table = bus_link_times(sc.city, table, step)
        n_ff, n_ux = link_steps(sc.city, step)
        hold_extra = (n_ff - n_ux) * step
    ev = bus_events(sc.fleet, table, bin_s, c.horizon_s, queueing=c.fast_bus_queueing,
                    gap_s=c.fast_queue_gap_s, link_cap=link_capacity(sc.city, c),
                    hold_extra=hold_extra, dl_start=sc.city.directed_edges[0],
                    n_nodes=sc.city.n_nodes,
                    step_s=(c.delta_n * c.reaction_time_s) if c.fast_uxsim_steps else 0.0)
    state.process(*ev)
    state.finish(sc.config.horizon_s)
    cars = cars_not_simulated(int((~sc.bus).sum()), c.delta_n)  # they are in the link table
    return cars, {"link_times": source, "bus_events": int(len(ev[0]))}
