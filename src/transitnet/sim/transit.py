"""The transit logic, written once for both movers (spec §3).

A mover (fast: `transitnet.sim.fast`; UXsim: `transitnet.sim.uxsim_mode`) produces *bus stop
events* in time order and hands them to `TransitState.process` in one or more chunks:

- kind ALIGHT at the time a bus arrives at a stop: passengers whose current leg ends there get
  off; those with another leg join the queue of that leg at once (a transfer), the others have
  completed their trip — except a passenger whose next leg this very bus serves (it boards
  here and the bus stops at its alight stop further on: in its current direction, or on the
  way back when this stop is the terminal where it turns): they stay on board, keep their seat
  and simply move on to the next leg (spec §3, no alight-and-reboard);
- kind BOARD at the time a bus leaves a stop (arrival + dwell): waiting passengers board in the
  order they joined their queue, up to the capacity, if this bus *stops* at their leg's alight
  stop further on in its current direction (common lines: any route, any bus).

Only stop positions of a route (`RouteArrays.stop`) have events; a node a bus merely drives
through (an existing route's gap node, spec §1) is never a boarding or alighting point — events there
are ignored, and it is never taken as a downstream alight stop.

Waiting passengers are indexed by queue = (stop, alight stop of their current leg), each a FIFO
linked list, so a departure looks only at the queues towards the stops downstream of the bus
(at most L_max − 1 of them) — never at all waiting passengers. The event loop is compiled with
numba; the state lives in NumPy arrays so a mover can feed events chunk by chunk (UXsim mode)
or all at once (fast mode).

A *transfer* is a change of vehicle: a passenger's boardings (`p_nboard`) count the vehicles
they rode, so the metrics' "completed with a transfer" is `p_nboard >= 2`; a plan with two legs
ridden on one bus is a trip without a transfer (it is the plan's legs, not the vehicles, that
the path choice counted — the plan's transfer penalty is then paid for nothing, which is rare:
only where two routes share a corridor and the plan switched between them).

Times: a passenger's wait runs from joining a queue to boarding; the in-vehicle time from the
departure of the boarding stop to the arrival at the alight stop, so with free-flow links it is
exactly the plan's in-vehicle time (links + dwell at intermediate stops).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numba import njit

ALIGHT = 0
BOARD = 1

BUS_EVENT_DTYPE = np.dtype([("t", np.float64), ("kind", np.int64), ("bus", np.int64),
                            ("route", np.int64), ("dir", np.int64), ("pos", np.int64)])
"""One bus stop event: time, ALIGHT/BOARD, vehicle, route, direction, route position."""

# passenger states
NOT_YET = 0
WAITING = 1
ON_BOARD = 2
COMPLETED = 3


@njit(cache=True)
def _enqueue(p, q, t, p_tq, p_next, q_head, q_tail):
    p_tq[p] = t
    p_next[p] = -1
    if q_tail[q] < 0:
        q_head[q] = p
    else:
        p_next[q_tail[q]] = p
    q_tail[q] = p


@njit(cache=True)
def _release(t_until, cur, p_t, p_leg, leg_board, leg_alight, qid, p_state, p_tq, p_next,
             q_head, q_tail):
    """Put every passenger generated at or before t_until into the queue of their first leg."""
    n = p_t.shape[0]
    i = cur[0]
    while i < n and p_t[i] <= t_until:
        lg = p_leg[i]
        q = qid[leg_board[lg], leg_alight[lg]]
        p_state[i] = WAITING
        _enqueue(i, q, p_t[i], p_tq, p_next, q_head, q_tail)
        i += 1
    cur[0] = i


@njit(cache=True)
def _serves_ahead(r_nodes, r_stop, lo, n_k, pos, d, node):
    """Will the bus at position `pos` of the route (positions lo..lo+n_k-1), arriving in
    direction d, stop at `node` further on? At a terminal the bus turns: what lies ahead is
    then the way back."""
    if (d == 0 and pos == n_k - 1) or (d == 1 and pos == 0):
        d = 1 - d
    if d == 0:
        j = pos + 1
        step = 1
    else:
        j = pos - 1
        step = -1
    while 0 <= j < n_k:
        if r_nodes[lo + j] == node and r_stop[lo + j]:
            return True
        j += step
    return False


@njit(cache=True)
def _process(ev_t, ev_kind, ev_bus, ev_route, ev_dir, ev_pos,
             r_nodes, r_stop, r_off, leg_board, leg_alight, qid, capacity,
             p_t, p_leg, p_last_leg, p_state, p_tq, p_next, p_wait, p_ivt, p_tb, p_nboard,
             p_done, q_head, q_tail, bus_pax, bus_load, cur, stats,
             rec_on, rec_p, rec_bus, rec_route, rec_dir, rec_pos, rec_t, rec_leg, rec_load):
    """Run the transit logic over a chunk of bus events (sorted by time)."""
    n_ev = ev_t.shape[0]
    for e in range(n_ev):
        t = ev_t[e]
        _release(t, cur, p_t, p_leg, leg_board, leg_alight, qid, p_state, p_tq, p_next,
                 q_head, q_tail)
        b = ev_bus[e]
        k = ev_route[e]
        pos = ev_pos[e]
        if not r_stop[r_off[k] + pos]:
            continue  # driven through, not a stop
        stop = r_nodes[r_off[k] + pos]
        if ev_kind[e] == ALIGHT:
            load = bus_load[b]
            j = 0
            while j < load:
                p = bus_pax[b, j]
                lg = p_leg[p]
                if leg_alight[lg] == stop:
                    if lg + 1 < p_last_leg[p] and leg_board[lg + 1] == stop and _serves_ahead(
                            r_nodes, r_stop, r_off[k], r_off[k + 1] - r_off[k], pos,
                            ev_dir[e], leg_alight[lg + 1]):
                        # the bus serves the next leg too: stay on board, keep the seat
                        # (no transfer, no wait; the in-vehicle time runs on)
                        p_leg[p] = lg + 1
                        stats[2] += 1
                        j += 1
                        continue
                    p_ivt[p] += t - p_tb[p]
                    # remove: move the last passenger into this slot
                    load -= 1
                    bus_pax[b, j] = bus_pax[b, load]
                    if lg + 1 < p_last_leg[p]:
                        lg += 1
                        p_leg[p] = lg
                        p_state[p] = WAITING
                        _enqueue(p, qid[leg_board[lg], leg_alight[lg]], t, p_tq, p_next,
                                 q_head, q_tail)
                    else:
                        p_state[p] = COMPLETED
                        p_done[p] = t
                else:
                    j += 1
            bus_load[b] = load
        else:
            d = ev_dir[e]
            lo = r_off[k]
            n_k = r_off[k + 1] - lo
            free = capacity - bus_load[b]
            while free > 0:
                best_q = -1
                best_t = np.inf
                if d == 0:
                    j = pos + 1
                    step = 1
                else:
                    j = pos - 1
                    step = -1
                while 0 <= j < n_k:
                    q = qid[stop, r_nodes[lo + j]] if r_stop[lo + j] else -1
                    if q >= 0:
                        h = q_head[q]
                        if h >= 0 and p_tq[h] < best_t:
                            best_t = p_tq[h]
                            best_q = q
                    j += step
                if best_q < 0:
                    break
                p = q_head[best_q]
                q_head[best_q] = p_next[p]
                if p_next[p] < 0:
                    q_tail[best_q] = -1
                p_next[p] = -1
                p_wait[p] += t - p_tq[p]
                p_tb[p] = t
                p_state[p] = ON_BOARD
                p_nboard[p] += 1
                bus_pax[b, bus_load[b]] = p
                bus_load[b] += 1
                free -= 1
                if rec_on:
                    r = stats[1]
                    rec_p[r] = p
                    rec_bus[r] = b
                    rec_route[r] = k
                    rec_dir[r] = d
                    rec_pos[r] = pos
                    rec_t[r] = t
                    rec_leg[r] = p_leg[p]
                    rec_load[r] = bus_load[b]
                stats[1] += 1
            if bus_load[b] > stats[0]:
                stats[0] = bus_load[b]


@njit(cache=True)
def _finish(horizon, p_state, p_tq, p_tb, p_wait, p_ivt):
    n = p_state.shape[0]
    for p in range(n):
        if p_state[p] == WAITING:
            p_wait[p] += horizon - p_tq[p]
        elif p_state[p] == ON_BOARD:
            p_ivt[p] += horizon - p_tb[p]


@dataclass
class RouteArrays:
    """The route network as the compiled movers see it: every route's walk concatenated into
    flat arrays (node indices, offsets) with a per-position stop flag. (Not to be confused with
    `network.routes.Route`, one route, and `RouteNetwork`, the validated network.)"""

    nodes: np.ndarray  # (Σ n_k,) int64
    off: np.ndarray  # (K+1,) int64
    stop: np.ndarray | None = None  # (Σ n_k,) bool; None: every position is a stop

    def __post_init__(self):
        if self.stop is None:
            self.stop = np.ones(self.nodes.shape[0], dtype=np.bool_)
        else:
            self.stop = np.ascontiguousarray(self.stop, dtype=np.bool_)
            if self.stop.shape != self.nodes.shape:
                raise ValueError("RouteArrays.stop must have one flag per route position")
            for k in range(self.n_routes):
                a, b = int(self.off[k]), int(self.off[k + 1])
                if b > a and not (self.stop[a] and self.stop[b - 1]):
                    raise ValueError(f"route {k}: terminals must be stops")

    @classmethod
    def from_lists(cls, routes, stops=None) -> "RouteArrays":
        """`routes`: node index sequences; `stops`: per route a bool mask or None (all stops)."""
        lens = [len(r) for r in routes]
        off = np.zeros(len(routes) + 1, dtype=np.int64)
        off[1:] = np.cumsum(lens)
        nodes = (np.concatenate([np.asarray(r, dtype=np.int64) for r in routes])
                 if routes else np.zeros(0, dtype=np.int64))
        stop = None
        if stops is not None:
            stop = np.ones(nodes.shape[0], dtype=np.bool_)
            for k, m in enumerate(stops):
                if m is not None:
                    stop[off[k]:off[k + 1]] = np.asarray(m, dtype=np.bool_)
        return cls(nodes=nodes, off=off, stop=stop)

    def route_stop(self, k: int) -> np.ndarray:
        return self.stop[self.off[k]:self.off[k + 1]]

    @property
    def n_routes(self) -> int:
        return int(self.off.shape[0] - 1)

    def route(self, k: int) -> np.ndarray:
        return self.nodes[self.off[k]:self.off[k + 1]]


class TransitState:
    """Passengers, queues and bus loads; advanced by `process(events)`.

    Parameters
    ----------
    n_nodes : number of city nodes.
    routes : `RouteArrays`.
    n_buses : number of vehicles (ids 0..n_buses-1 in the events).
    t_gen, first_leg, n_legs : per bus passenger (sorted by t_gen): generation time and the
        index range of their plan's legs in the legs table.
    leg_board, leg_alight : legs table (node indices).
    capacity : bus capacity.
    record : keep a log of every boarding (for tests).
    """

    def __init__(self, n_nodes: int, routes: RouteArrays, n_buses: int, t_gen, first_leg, n_legs,
                 leg_board, leg_alight, capacity: int, record: bool = False):
        t_gen = np.ascontiguousarray(t_gen, dtype=np.float64)
        if t_gen.size > 1 and np.any(np.diff(t_gen) < 0):
            raise ValueError("passengers must be sorted by generation time")
        self.routes = routes
        self.capacity = int(capacity)
        self.n_buses = int(n_buses)
        self.leg_board = np.ascontiguousarray(leg_board, dtype=np.int64)
        self.leg_alight = np.ascontiguousarray(leg_alight, dtype=np.int64)
        n = t_gen.shape[0]
        self.p_t = t_gen
        self.p_first_leg = np.ascontiguousarray(first_leg, dtype=np.int64)
        self.p_leg = self.p_first_leg.copy()
        self.p_last_leg = self.p_first_leg + np.asarray(n_legs, dtype=np.int64)
        if n and np.any(self.p_last_leg <= self.p_first_leg):
            raise ValueError("every bus passenger needs a plan with at least one leg")
        # queues: one per (board stop, alight stop) that a leg of a passenger uses
        qid = np.full((n_nodes, n_nodes), -1, dtype=np.int64)
        if n:
            used = np.zeros(self.leg_board.shape[0], dtype=bool)
            cnt = self.p_last_leg - self.p_first_leg
            idx = np.repeat(self.p_first_leg, cnt) + (np.arange(cnt.sum())
                                                      - np.repeat(np.cumsum(cnt) - cnt, cnt))
            used[idx] = True
            key = np.unique(self.leg_board[used] * n_nodes + self.leg_alight[used])
            qid.flat[key] = np.arange(key.shape[0])
            n_q = key.shape[0]
        else:
            n_q = 0
        self.qid = qid
        self.q_head = np.full(n_q, -1, dtype=np.int64)
        self.q_tail = np.full(n_q, -1, dtype=np.int64)
        self.p_state = np.zeros(n, dtype=np.int64)
        self.p_tq = np.zeros(n)
        self.p_next = np.full(n, -1, dtype=np.int64)
        self.p_wait = np.zeros(n)
        self.p_ivt = np.zeros(n)
        self.p_tb = np.zeros(n)
        self.p_nboard = np.zeros(n, dtype=np.int64)
        self.p_done = np.full(n, np.nan)
        self.bus_pax = np.zeros((max(self.n_buses, 1), self.capacity), dtype=np.int64)
        self.bus_load = np.zeros(max(self.n_buses, 1), dtype=np.int64)
        self.cur = np.zeros(1, dtype=np.int64)  # next passenger to release
        self.stats = np.zeros(3, dtype=np.int64)  # max load seen, boardings, stays on board
        self.record = bool(record)
        m = int((self.p_last_leg - self.p_first_leg).sum()) if (record and n) else 1
        self.rec_p = np.zeros(m, dtype=np.int64)
        self.rec_bus = np.zeros(m, dtype=np.int64)
        self.rec_route = np.zeros(m, dtype=np.int64)
        self.rec_dir = np.zeros(m, dtype=np.int64)
        self.rec_pos = np.zeros(m, dtype=np.int64)
        self.rec_t = np.zeros(m)
        self.rec_leg = np.zeros(m, dtype=np.int64)
        self.rec_load = np.zeros(m, dtype=np.int64)
        self.finished_at: float | None = None
        self._event_chunks: list[np.ndarray] = []  # the bus events processed, chunk by chunk

    @property
    def n_passengers(self) -> int:
        return int(self.p_t.shape[0])

    def process(self, ev_t, ev_kind, ev_bus, ev_route, ev_dir, ev_pos) -> None:
        """Apply a chunk of bus events (sorted by time, later than any chunk before)."""
        if self.finished_at is not None:
            raise RuntimeError("simulation already finished")
        if len(ev_t) == 0:
            return
        chunk = np.empty(len(ev_t), dtype=BUS_EVENT_DTYPE)
        for name, col in zip(BUS_EVENT_DTYPE.names, (ev_t, ev_kind, ev_bus, ev_route, ev_dir,
                                                     ev_pos)):
            chunk[name] = col
        self._event_chunks.append(chunk)
        _process(np.ascontiguousarray(ev_t, dtype=np.float64),
                 np.ascontiguousarray(ev_kind, dtype=np.int64),
                 np.ascontiguousarray(ev_bus, dtype=np.int64),
                 np.ascontiguousarray(ev_route, dtype=np.int64),
                 np.ascontiguousarray(ev_dir, dtype=np.int64),
                 np.ascontiguousarray(ev_pos, dtype=np.int64),
                 self.routes.nodes, self.routes.stop, self.routes.off, self.leg_board,
                 self.leg_alight, self.qid,
                 self.capacity, self.p_t, self.p_leg, self.p_last_leg, self.p_state, self.p_tq,
                 self.p_next, self.p_wait, self.p_ivt, self.p_tb, self.p_nboard, self.p_done,
                 self.q_head, self.q_tail, self.bus_pax, self.bus_load, self.cur, self.stats,
                 self.record, self.rec_p, self.rec_bus, self.rec_route, self.rec_dir,
                 self.rec_pos, self.rec_t, self.rec_leg, self.rec_load)

    def finish(self, horizon: float) -> None:
        """Release passengers generated up to the horizon and close the books at t = H."""
        if self.finished_at is not None:
            return
        _release(horizon, self.cur, self.p_t, self.p_leg, self.leg_board, self.leg_alight,
                 self.qid, self.p_state, self.p_tq, self.p_next, self.q_head, self.q_tail)
        _finish(float(horizon), self.p_state, self.p_tq, self.p_tb, self.p_wait, self.p_ivt)
        self.finished_at = float(horizon)

    @property
    def bus_event_log(self) -> np.ndarray:
        """Every bus stop event processed so far, in processing order: a structured array
        with the fields of `BUS_EVENT_DTYPE` (t, kind, bus, route, dir, pos)."""
        if len(self._event_chunks) > 1:
            self._event_chunks = [np.concatenate(self._event_chunks)]
        return self._event_chunks[0] if self._event_chunks else np.empty(0, BUS_EVENT_DTYPE)

    @property
    def max_load(self) -> int:
        return int(self.stats[0])

    @property
    def n_boardings(self) -> int:
        return int(self.stats[1])

    @property
    def n_stayed_on(self) -> int:
        """Leg changes made without leaving the bus (the bus served the next leg too)."""
        return int(self.stats[2])

    def boardings(self) -> dict:
        """Log of every boarding (only with record=True)."""
        r = self.n_boardings if self.record else 0
        return {"passenger": self.rec_p[:r], "bus": self.rec_bus[:r], "route": self.rec_route[:r],
                "dir": self.rec_dir[:r], "pos": self.rec_pos[:r], "t": self.rec_t[:r],
                "leg": self.rec_leg[:r], "load_after": self.rec_load[:r]}
