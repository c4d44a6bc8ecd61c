"""Fast mode: event-driven buses on a link travel-time table (docs/model.md §12.3, §10).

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
from typing import NamedTuple

import numpy as np
from numba import njit

from transitnet.sim.fifo import fifo_pop, fifo_push
from transitnet.sim.fleet import Fleet
from transitnet.sim.passengers import cars_not_simulated
from transitnet.sim.transit import ALIGHT, BOARD, BusEvents, RouteWalks


class BusFleet(NamedTuple):
    """The fleet as the kernels read it (`fleet.Fleet`)."""

    route: np.ndarray  # (B,) route of each bus
    dir: np.ndarray  # (B,) direction of its first departure
    pos: np.ndarray  # (B,) stop position of its first departure
    t0: np.ndarray  # (B,) time of its first departure
    routes: RouteWalks
    seg_off: np.ndarray  # (K,) first segment of route k in seg_fwd / seg_bwd
    seg_fwd: np.ndarray  # directed link of segment j driven forward
    seg_bwd: np.ndarray  # ... and backward


class Road(NamedTuple):
    """The road the buses drive on: link times and, for the queueing mover, the one-lane
    links' rules."""

    table: np.ndarray  # (2m, bins) travel time of a vehicle entering link dl in bin ib
    bin_s: float
    dwell: float
    horizon: float
    link_cap: np.ndarray  # (2m,) buses a link holds in a jam
    gap: float  # from a bus leaving a stop to the queued bus behind reaching it
    hold_extra: np.ndarray  # (2m,) extra hold at a stop before entering link dl (step grid)
    dl_start: np.ndarray  # (2m,) node where link dl starts
    n_nodes: int
    step: float  # a link takes one new vehicle per step


# The kernels take their arguments as named tuples (the fleet, the road, the output buffers),
# take the arrays out of them once, at their top, and their steps are inner functions that
# numba inlines (see transit._process: a numba function taking a named tuple of arrays pays a
# reference count per array per call). The FIFO queues of waiting buses are `sim.fifo`'s, the
# same as the transit logic's passenger queues.


@njit(cache=True)
def _link_time(table, bin_s, dl, t):
    """Travel time of a vehicle entering link dl at time t (the last bin after the table)."""
    ib = int(t / bin_s)
    nb = table.shape[1]
    if ib >= nb:
        ib = nb - 1
    return table[dl, ib]


@njit(cache=True)
def _next_link(seg_off, seg_fwd, seg_bwd, k, d, pos):
    """The directed link a bus of route k at position pos drives next in direction d."""
    if d == 0:
        return seg_fwd[seg_off[k] + pos]
    return seg_bwd[seg_off[k] + pos - 1]


@njit(cache=True)
def _bus_events(fill, out, fleet, road):
    """Stop events of every bus (free of each other); counts them, and writes them into `out`
    when `fill`. A position that is not a stop is driven through: no events, no dwell."""
    out_t, out_kind, out_bus, out_route, out_dir, out_pos = out
    nodes, is_stop, r_off = fleet.routes
    bus_route, bus_dir, bus_pos, bus_t0 = fleet.route, fleet.dir, fleet.pos, fleet.t0
    seg_off, seg_fwd, seg_bwd = fleet.seg_off, fleet.seg_fwd, fleet.seg_bwd
    table, bin_s, dwell, horizon = road.table, road.bin_s, road.dwell, road.horizon

    def put(c, t, kind, b, k, d, pos):
        if fill:
            out_t[c] = t
            out_kind[c] = kind
            out_bus[c] = b
            out_route[c] = k
            out_dir[c] = d
            out_pos[c] = pos

    c = 0
    for b in range(bus_route.shape[0]):
        k = bus_route[b]
        ro = r_off[k]
        n = r_off[k + 1] - ro
        d = bus_dir[b]
        pos = bus_pos[b]
        t = bus_t0[b]
        at_stop = is_stop[ro + pos]
        while t <= horizon:
            if at_stop:
                put(c, t, BOARD, b, k, d, pos)
                c += 1
            dl = _next_link(seg_off, seg_fwd, seg_bwd, k, d, pos)
            nxt = pos + 1 if d == 0 else pos - 1
            t = t + _link_time(table, bin_s, dl, t)
            if t > horizon:
                break
            pos = nxt
            at_stop = is_stop[ro + pos]
            if not at_stop:
                continue
            put(c, t, ALIGHT, b, k, d, pos)
            c += 1
            if (d == 0 and pos == n - 1) or (d == 1 and pos == 0):
                d = 1 - d
            t = t + dwell
    return c


_ARRIVE = 0
_RELEASE = 1
_ADMIT = 2


@njit(cache=True)
def _bus_events_queued(out, fleet, road):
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
    position that is not a stop the bus is handled as at a stop with no dwell and no events
    (it drives through).
    Returns the number of events, or -1 when the output buffers are too small.
    """
    out_t, out_kind, out_bus, out_route, out_dir, out_pos = out
    nodes, is_stop, r_off = fleet.routes
    bus_route, bus_t0 = fleet.route, fleet.t0
    seg_off, seg_fwd, seg_bwd = fleet.seg_off, fleet.seg_fwd, fleet.seg_bwd
    table, bin_s, dwell, horizon = road.table, road.bin_s, road.dwell, road.horizon
    link_cap, gap, hold_extra, dl_start = road.link_cap, road.gap, road.hold_extra, road.dl_start
    step = road.step
    n_dl = table.shape[0]
    cap = out_t.shape[0]
    B = bus_route.shape[0]
    # per directed link: its buses in order (head = the one at / heading for the end stop)
    head = np.full(n_dl, -1, np.int64)
    tail = np.full(n_dl, -1, np.int64)
    nxt_on = np.full(B, -1, np.int64)  # the bus behind on the same link
    occ = np.zeros(n_dl, np.int64)
    blocked_until = np.full(n_dl, -np.inf)  # the link takes no new vehicle before this time
    last_leave = np.full(n_dl, -np.inf)  # the last bus left the link's end stop
    # waiting buses: on the road to enter a link (wl_*), at a node to start a run (g_*)
    wl_head = np.full(n_dl, -1, np.int64)
    wl_tail = np.full(n_dl, -1, np.int64)
    g_head = np.full(road.n_nodes, -1, np.int64)
    g_tail = np.full(road.n_nodes, -1, np.int64)
    wait_next = np.full(B, -1, np.int64)  # FIFO links (a bus waits in at most one queue)
    want = np.full(B, -1, np.int64)  # link a waiting bus wants to enter
    cur_link = np.full(B, -1, np.int64)  # -1: off the road
    t_free = np.zeros(B)  # when the bus would reach its link's end unhindered
    cur_dir = fleet.dir.copy()
    cur_pos = fleet.pos.copy()
    heap = [(0.0, 0, 0, 0)]
    heap.pop()

    def put(c, t, kind, b, k, d, pos):
        out_t[c] = t
        out_kind[c] = kind
        out_bus[c] = b
        out_route[c] = k
        out_dir[c] = d
        out_pos[c] = pos

    def enter(x, nl, t, seq):
        """Bus x enters link nl at time t (at its tail); it heads for the stop at the link's
        end. The next vehicle can enter once x has moved on (one step later)."""
        fifo_push(head, tail, nxt_on, nl, x)  # the buses on a link are a FIFO queue too
        occ[nl] += 1
        if t + step > blocked_until[nl]:
            blocked_until[nl] = t + step
        t_free[x] = t + _link_time(table, bin_s, nl, t)
        cur_link[x] = nl
        if head[nl] == x:
            ta = t_free[x]
            if ta < last_leave[nl] + gap:
                ta = last_leave[nl] + gap
            if ta <= horizon:
                heapq.heappush(heap, (ta, seq, _ARRIVE, x))
                seq += 1
        return seq

    def leave(x, dl, t, seq):
        """Bus x (the head of link dl) leaves the stop at its end at time t. The bus behind
        it may now reach the stop. If the link was full (jammed to its entrance), its entrance
        frees only when the backward wave has moved every remaining bus up one place (one
        step each); then an ADMIT event lets a waiting bus in."""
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

    def admit(dl, t, seq):
        """The entrance of link dl may be open at t: first the departure queue of its start
        node (head first; it blocks the rest), then a bus waiting on the road to enter dl."""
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
            fifo_pop(g_head, g_tail, wait_next, node)
            want[g] = -1
            seq = enter(g, nl, t, seq)
        if wl_head[dl] >= 0 and occ[dl] < link_cap[dl]:
            if t < blocked_until[dl] - 1e-9:
                heapq.heappush(heap, (blocked_until[dl], seq, _ADMIT, dl))
                seq += 1
            else:
                x = fifo_pop(wl_head, wl_tail, wait_next, dl)
                want[x] = -1
                seq = leave(x, cur_link[x], t, seq)
                seq = enter(x, dl, t, seq)
        return seq

    def depart(b, t, seq):
        """Bus b's dwell at its stop is over at t: onto its next link, or into the queue for
        it."""
        k = bus_route[b]
        nl = _next_link(seg_off, seg_fwd, seg_bwd, k, cur_dir[b], cur_pos[b])
        free = occ[nl] < link_cap[nl]
        open_now = free and t >= blocked_until[nl] - 1e-9
        if cur_link[b] < 0:
            # off the road (run start): through the node's departure queue
            node = nodes[r_off[k] + cur_pos[b]]
            if g_head[node] < 0 and open_now:
                seq = enter(b, nl, t, seq)
            else:
                want[b] = nl
                fifo_push(g_head, g_tail, wait_next, node, b)
                if free:
                    heapq.heappush(heap, (max(t, blocked_until[nl]), seq, _ADMIT, nl))
                    seq += 1
        elif open_now and wl_head[nl] < 0:
            seq = leave(b, cur_link[b], t + hold_extra[nl], seq)
            seq = enter(b, nl, t, seq)
        else:
            want[b] = nl
            fifo_push(wl_head, wl_tail, wait_next, nl, b)
            if free:
                heapq.heappush(heap, (max(t, blocked_until[nl]), seq, _ADMIT, nl))
                seq += 1
        return seq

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
            if t < blocked_until[b] - 1e-9:
                continue  # a later ADMIT of this link is scheduled
            seq = admit(b, t, seq)
            continue
        k = bus_route[b]
        n = r_off[k + 1] - r_off[k]
        d = cur_dir[b]
        pos = cur_pos[b]
        if c >= cap:
            return -1
        if typ == _RELEASE:
            if is_stop[r_off[k] + pos]:
                put(c, t, BOARD, b, k, d, pos)
                c += 1
            seq = depart(b, t, seq)
        else:
            nxt = pos + 1 if d == 0 else pos - 1
            nxt_stop = is_stop[r_off[k] + nxt]
            if nxt_stop:
                put(c, t, ALIGHT, b, k, d, nxt)
                c += 1
            cur_pos[b] = nxt
            if (d == 0 and nxt == n - 1) or (d == 1 and nxt == 0):
                cur_dir[b] = 1 - d
                # the run ends: the bus leaves the road while it dwells at the terminal
                seq = leave(b, cur_link[b], t, seq)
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


def _event_buffers(n: int) -> BusEvents:
    return BusEvents(np.empty(n), *(np.empty(n, dtype=np.int64) for _ in range(5)))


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
    if queueing and dl_start is None:
        raise ValueError("bus_events(queueing=True) needs dl_start, the start node of each link")
    n_dl = table.shape[0]
    kf = BusFleet(route=fleet.bus_route, dir=fleet.bus_dir, pos=fleet.bus_pos, t0=fleet.bus_t0,
                  routes=fleet.routes.walks(), seg_off=np.ascontiguousarray(fleet.seg_off),
                  seg_fwd=fleet.seg_dl_fwd, seg_bwd=fleet.seg_dl_bwd)
    road = Road(table=table, bin_s=float(bin_s), dwell=float(fleet.dwell_s),
                horizon=float(horizon),
                link_cap=(np.full(n_dl, 1 << 30, dtype=np.int64) if link_cap is None
                          else np.ascontiguousarray(link_cap, dtype=np.int64)),
                gap=float(gap_s),
                hold_extra=(np.zeros(n_dl) if hold_extra is None
                            else np.ascontiguousarray(hold_extra, dtype=np.float64)),
                dl_start=(np.zeros(n_dl, dtype=np.int64) if dl_start is None
                          else np.ascontiguousarray(dl_start, dtype=np.int64)),
                n_nodes=int(n_nodes), step=float(step_s))
    n = _bus_events(False, _event_buffers(0), kf, road)
    if queueing:
        cap = n + 64
        while True:
            out = _event_buffers(cap)
            n = _bus_events_queued(out, kf, road)
            if n >= 0:
                break
            cap *= 2
    else:
        out = _event_buffers(n)
        _bus_events(True, out, kf, road)
    t, kind, bus, route, d, pos = (a[:n] for a in out)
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

        table, bin_s = car_link_table(sc.city, sc.alpha, sc.seed, c,
                                      city_key=sc.city_key or None)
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
