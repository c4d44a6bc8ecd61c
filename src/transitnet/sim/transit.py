"""The transit logic, written once for both movers (docs/model.md §9).

A mover (fast: `transitnet.sim.fast`; UXsim: `transitnet.sim.uxsim_mode`) produces *bus stop
events* in time order and hands them to `TransitState.process` in one or more chunks:

- kind ALIGHT at the time a bus arrives at a stop: passengers whose current leg ends there get
  off; those with another leg join the queue of that leg at once (a transfer), the others have
  completed their trip — except a passenger whose next leg this very bus serves (it boards
  here and the bus stops at its alight stop further on: in its current direction, or on the
  way back when this stop is the terminal where it turns): they stay on board, keep their seat
  and simply move on to the next leg (docs/model.md §9, no alight-and-reboard);
- kind BOARD at the time a bus leaves a stop (arrival + dwell): waiting passengers board in the
  order they joined their queue, up to the capacity, if this bus *stops* at their leg's alight
  stop further on in its current direction (common lines: any route, any bus).

Only stop positions of a route (`RouteArrays.stop`) have events; a node a bus merely drives
through (an existing route's gap node, docs/model.md §2) is never a boarding or alighting point — events
there are ignored, and it is never taken as a downstream alight stop.

Waiting passengers are indexed by queue = (stop, alight stop of their current leg), each a FIFO
linked list (`sim.fifo`, shared with the fast mover's bus queues), so a departure looks only at
the queues towards the stops downstream of the bus (at most L_max − 1 of them) — never at all
waiting passengers. The event loop is compiled with numba; the state lives in NumPy arrays,
grouped in named tuples (`Passengers`, `Queues`, `Transit`; the events are `BusEvents`, the
routes `RouteWalks`), so a mover can feed events chunk by chunk (UXsim mode) or all at once
(fast mode).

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
from typing import NamedTuple

import numpy as np
from numba import njit

from transitnet.sim.fifo import fifo_pop, fifo_push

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

# the counters of a run (`Transit.counts`)
_MAX_LOAD = 0  # highest bus load seen
_BOARDINGS = 1  # boardings so far (rows of the boarding log)
_STAYED_ON = 2  # leg changes without leaving the bus
_RELEASED = 3  # passengers released into their first queue (they are sorted by time)
_N_COUNTS = 4


# ---- the kernels' arguments: named tuples of arrays (numba takes them as they are) ----------
class BusEvents(NamedTuple):
    """Columns of a chunk of bus stop events (`BUS_EVENT_DTYPE`); also the fast mover's
    output buffers."""

    t: np.ndarray  # float64
    kind: np.ndarray  # ALIGHT / BOARD
    bus: np.ndarray
    route: np.ndarray
    dir: np.ndarray  # 0: along the route's node order, 1: back
    pos: np.ndarray  # position on the route


class RouteWalks(NamedTuple):
    """`RouteArrays` as the kernels read it."""

    nodes: np.ndarray  # (Σ n_k,) node index of each route position
    stop: np.ndarray  # (Σ n_k,) bool: the position is a stop
    off: np.ndarray  # (K+1,) route k is positions off[k]..off[k+1]-1


class Passengers(NamedTuple):
    """Per bus passenger (sorted by generation time)."""

    t_gen: np.ndarray
    leg: np.ndarray  # current leg (index into the legs table)
    last_leg: np.ndarray  # one past the plan's last leg
    state: np.ndarray  # NOT_YET / WAITING / ON_BOARD / COMPLETED
    t_queued: np.ndarray  # when they joined their current queue
    next_in_queue: np.ndarray  # the FIFO links of the queues
    wait: np.ndarray  # Σ waits so far
    ivt: np.ndarray  # Σ in-vehicle time so far
    t_boarded: np.ndarray  # when they boarded their current bus
    n_boarded: np.ndarray  # vehicles boarded
    t_done: np.ndarray  # arrival time (NaN until completed)


class Queues(NamedTuple):
    """The waiting queues, one per (board stop, alight stop) of a leg, and the legs table."""

    qid: np.ndarray  # (n, n) queue of (stop, alight stop), -1: none
    head: np.ndarray
    tail: np.ndarray
    leg_board: np.ndarray  # board stop of each leg
    leg_alight: np.ndarray  # alight stop of each leg


_NO_EVENTS = BusEvents(np.zeros(0), *(np.zeros(0, dtype=np.int64) for _ in range(5)))


class BoardingLog(NamedTuple):
    """One row per boarding (filled only when `Transit.log_on`)."""

    passenger: np.ndarray
    bus: np.ndarray
    route: np.ndarray
    dir: np.ndarray
    pos: np.ndarray
    t: np.ndarray
    leg: np.ndarray  # the leg boarded for
    load_after: np.ndarray  # the bus load after the boarding


class Transit(NamedTuple):
    """Everything `_process` changes: passengers, queues, bus loads, counters, boarding log."""

    px: Passengers
    queues: Queues
    bus_pax: np.ndarray  # (B, capacity) passengers on board of each bus
    bus_load: np.ndarray  # (B,)
    capacity: int
    counts: np.ndarray  # (_N_COUNTS,) int64
    log_on: bool
    log: BoardingLog


@njit(cache=True)
def _serves_ahead(nodes, is_stop, lo, n_k, pos, d, node):
    """Will the bus at position `pos` of the route at positions lo..lo+n_k-1, arriving in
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
        if nodes[lo + j] == node and is_stop[lo + j]:
            return True
        j += step
    return False


@njit(cache=True)
def _process(ev, routes, tr, t_release):
    """Run the transit logic over a chunk of bus events (sorted by time), then release the
    passengers generated up to t_release.

    The arrays are taken out of the named tuples once, here, and the steps (release, alight,
    board) are inner functions that numba inlines: a numba function that takes a named tuple
    of arrays pays a reference count per array per call, which made a version with the steps
    as separate functions of the tuples 3× slower (measured)."""
    ev_t, ev_kind, ev_bus, ev_route, ev_dir, ev_pos = ev
    nodes, is_stop, off = routes
    px, qs, log = tr.px, tr.queues, tr.log
    t_gen, leg, last_leg, state, t_queued, next_in_queue = (
        px.t_gen, px.leg, px.last_leg, px.state, px.t_queued, px.next_in_queue)
    wait, ivt, t_boarded, n_boarded, t_done = (px.wait, px.ivt, px.t_boarded, px.n_boarded,
                                               px.t_done)
    qid, head, tail, leg_board, leg_alight = qs
    bus_pax, bus_load, capacity, counts, log_on = (tr.bus_pax, tr.bus_load, tr.capacity,
                                                   tr.counts, tr.log_on)

    def join_queue(p, lg, t):
        """Passenger p joins the queue of leg lg at time t."""
        state[p] = WAITING
        t_queued[p] = t
        fifo_push(head, tail, next_in_queue, qid[leg_board[lg], leg_alight[lg]], p)

    def release(t_until):
        """Every passenger generated at or before t_until joins the queue of their first leg
        (passengers are sorted by generation time)."""
        n = t_gen.shape[0]
        i = counts[_RELEASED]
        while i < n and t_gen[i] <= t_until:
            join_queue(i, leg[i], t_gen[i])
            i += 1
        counts[_RELEASED] = i

    def alight(t, b, k, d, pos, stop):
        """Bus b (route k, direction d) arrives at `stop` (position pos): passengers whose leg
        ends here get off (transfer or arrival) — or stay on when this bus serves their next
        leg."""
        lo = off[k]
        n_k = off[k + 1] - lo
        load = bus_load[b]
        j = 0
        while j < load:
            p = bus_pax[b, j]
            lg = leg[p]
            if leg_alight[lg] != stop:
                j += 1
                continue
            if lg + 1 < last_leg[p] and leg_board[lg + 1] == stop and _serves_ahead(
                    nodes, is_stop, lo, n_k, pos, d, leg_alight[lg + 1]):
                # the bus serves the next leg too: stay on board, keep the seat (no transfer,
                # no wait; the in-vehicle time runs on)
                leg[p] = lg + 1
                counts[_STAYED_ON] += 1
                j += 1
                continue
            ivt[p] += t - t_boarded[p]
            # remove: move the last passenger into this slot
            load -= 1
            bus_pax[b, j] = bus_pax[b, load]
            if lg + 1 < last_leg[p]:
                leg[p] = lg + 1
                join_queue(p, lg + 1, t)
            else:
                state[p] = COMPLETED
                t_done[p] = t
        bus_load[b] = load

    def board(t, b, k, d, pos, stop):
        """Bus b leaves `stop`: the waiting passengers whose alight stop it serves further on
        board in the order they joined their queues, up to the capacity."""
        lo = off[k]
        n_k = off[k + 1] - lo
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
                q = qid[stop, nodes[lo + j]] if is_stop[lo + j] else -1
                if q >= 0:
                    h = head[q]
                    if h >= 0 and t_queued[h] < best_t:
                        best_t = t_queued[h]
                        best_q = q
                j += step
            if best_q < 0:
                break
            p = fifo_pop(head, tail, next_in_queue, best_q)
            wait[p] += t - t_queued[p]
            t_boarded[p] = t
            state[p] = ON_BOARD
            n_boarded[p] += 1
            bus_pax[b, bus_load[b]] = p
            bus_load[b] += 1
            free -= 1
            if log_on:
                r = counts[_BOARDINGS]
                log.passenger[r] = p
                log.bus[r] = b
                log.route[r] = k
                log.dir[r] = d
                log.pos[r] = pos
                log.t[r] = t
                log.leg[r] = leg[p]
                log.load_after[r] = bus_load[b]
            counts[_BOARDINGS] += 1
        if bus_load[b] > counts[_MAX_LOAD]:
            counts[_MAX_LOAD] = bus_load[b]

    for e in range(ev_t.shape[0]):
        t = ev_t[e]
        release(t)
        k = ev_route[e]
        pos = ev_pos[e]
        if not is_stop[off[k] + pos]:
            continue  # driven through, not a stop
        stop = nodes[off[k] + pos]
        if ev_kind[e] == ALIGHT:
            alight(t, ev_bus[e], k, ev_dir[e], pos, stop)
        else:
            board(t, ev_bus[e], k, ev_dir[e], pos, stop)
    release(t_release)


@njit(cache=True)
def _finish(px, horizon):
    """Close the books at the horizon: the current wait or ride counts up to it."""
    state, wait, ivt, t_queued, t_boarded = px.state, px.wait, px.ivt, px.t_queued, px.t_boarded
    for p in range(state.shape[0]):
        if state[p] == WAITING:
            wait[p] += horizon - t_queued[p]
        elif state[p] == ON_BOARD:
            ivt[p] += horizon - t_boarded[p]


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

    def walks(self) -> RouteWalks:
        """The arrays as the compiled kernels take them."""
        return RouteWalks(nodes=np.ascontiguousarray(self.nodes, dtype=np.int64),
                          stop=self.stop, off=np.ascontiguousarray(self.off, dtype=np.int64))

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
        self.p_first_leg = np.ascontiguousarray(first_leg, dtype=np.int64)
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
        n_b = max(self.n_buses, 1)
        m = int((self.p_last_leg - self.p_first_leg).sum()) if (record and n) else 1
        self.record = bool(record)
        self.passengers = Passengers(
            t_gen=t_gen, leg=self.p_first_leg.copy(), last_leg=self.p_last_leg,
            state=np.zeros(n, dtype=np.int64), t_queued=np.zeros(n),
            next_in_queue=np.full(n, -1, dtype=np.int64), wait=np.zeros(n), ivt=np.zeros(n),
            t_boarded=np.zeros(n), n_boarded=np.zeros(n, dtype=np.int64),
            t_done=np.full(n, np.nan))
        self._transit = Transit(
            px=self.passengers,
            queues=Queues(qid=qid, head=np.full(n_q, -1, dtype=np.int64),
                          tail=np.full(n_q, -1, dtype=np.int64), leg_board=self.leg_board,
                          leg_alight=self.leg_alight),
            bus_pax=np.zeros((n_b, self.capacity), dtype=np.int64),
            bus_load=np.zeros(n_b, dtype=np.int64), capacity=self.capacity,
            counts=np.zeros(_N_COUNTS, dtype=np.int64), log_on=self.record,
            log=BoardingLog(*(np.zeros(m, dtype=np.float64 if f == "t" else np.int64)
                              for f in BoardingLog._fields)))
        self._routes = routes.walks()
        self.finished_at: float | None = None
        self._event_chunks: list[np.ndarray] = []  # the bus events processed, chunk by chunk

    # the passengers' arrays under their historical names (metrics and tests read them)
    p_t = property(lambda self: self.passengers.t_gen)
    p_leg = property(lambda self: self.passengers.leg)
    p_state = property(lambda self: self.passengers.state)
    p_wait = property(lambda self: self.passengers.wait)
    p_ivt = property(lambda self: self.passengers.ivt)
    p_nboard = property(lambda self: self.passengers.n_boarded)
    p_done = property(lambda self: self.passengers.t_done)
    bus_load = property(lambda self: self._transit.bus_load)
    bus_pax = property(lambda self: self._transit.bus_pax)

    @property
    def n_passengers(self) -> int:
        return int(self.p_t.shape[0])

    def process(self, ev_t, ev_kind, ev_bus, ev_route, ev_dir, ev_pos) -> None:
        """Apply a chunk of bus events (sorted by time, later than any chunk before)."""
        if self.finished_at is not None:
            raise RuntimeError("simulation already finished")
        if len(ev_t) == 0:
            return
        ev = BusEvents(np.ascontiguousarray(ev_t, dtype=np.float64),
                       *(np.ascontiguousarray(a, dtype=np.int64)
                         for a in (ev_kind, ev_bus, ev_route, ev_dir, ev_pos)))
        chunk = np.empty(len(ev.t), dtype=BUS_EVENT_DTYPE)
        for name, col in zip(BUS_EVENT_DTYPE.names, ev):
            chunk[name] = col
        self._event_chunks.append(chunk)
        _process(ev, self._routes, self._transit, -np.inf)

    def finish(self, horizon: float) -> None:
        """Release passengers generated up to the horizon and close the books at t = H."""
        if self.finished_at is not None:
            return
        _process(_NO_EVENTS, self._routes, self._transit, float(horizon))
        _finish(self.passengers, float(horizon))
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
        return int(self._transit.counts[_MAX_LOAD])

    @property
    def n_boardings(self) -> int:
        return int(self._transit.counts[_BOARDINGS])

    @property
    def n_stayed_on(self) -> int:
        """Leg changes made without leaving the bus (the bus served the next leg too)."""
        return int(self._transit.counts[_STAYED_ON])

    def boardings(self) -> dict:
        """Log of every boarding (only with record=True): passenger, bus, route, dir, pos, t,
        leg, load_after."""
        r = self.n_boardings if self.record else 0
        return {f: a[:r] for f, a in zip(BoardingLog._fields, self._transit.log)}
