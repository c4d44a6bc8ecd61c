"""UXsim mode: buses as UXsim vehicles in car traffic (spec §3).

Cars: every trip that does not go by bus (1 − α of connected pairs, all of unconnected pairs)
becomes a platoon of Δn cars with probability 1/Δn (`passengers.car_platoons`), added with
`World.addVehicle`; the simulated car volume matches the intended one in expectation and is
reported. Every link both ways, one lane, UXsim defaults otherwise (`uxworld.py`).

Buses, Python engine (default): each one-way run of a bus is a UXsim vehicle held to its
route's links with `Vehicle.enforce_route`; a per-vehicle `user_function` hook notices the bus
at the end of a link (it has reached a stop: ALIGHT event) and withholds its next link until the
dwell is over (BOARD event), so the bus stands on the road and the traffic behind it waits. At
the terminal the run ends and the next run (the other direction) is added to depart after the
dwell. Buses are thus delayed by congestion and delay the cars.

Buses, C++ engine (`config.uxsim_engine="cpp"`): the C++ engine calls no Python hooks, so each
stop-to-stop segment of a bus is its own UXsim vehicle (one link, enforce_route). The world is
stepped in chunks of one dwell; after each chunk the segments that arrived are read, and the
next segment is added to depart after the dwell. The bus then leaves the road while it dwells
(it does not block the traffic behind it), the difference from the Python engine.

Both feed the *same* `TransitState` with the stop events read from UXsim, chunk by chunk, so
passengers and boarding are the shared transit logic; only the mover differs.
"""

from __future__ import annotations

import contextlib
import heapq
import io
import warnings

import numpy as np

from transitnet.sim.passengers import car_platoons
from transitnet.sim.transit import ALIGHT, BOARD
from transitnet.sim.uxworld import add_cars, build_world, cpp_available


class _EventSink:
    """Stop events read from UXsim; fed to the transit state in time order."""

    def __init__(self, state):
        self.state = state
        self.heap: list = []  # (t, kind, bus, route, dir, pos)
        self.n = 0

    def push(self, t, kind, bus, route, d, pos):
        heapq.heappush(self.heap, (float(t), int(kind), int(bus), int(route), int(d), int(pos)))
        self.n += 1

    def flush(self, t_until):
        out = []
        h = self.heap
        while h and h[0][0] <= t_until:
            out.append(heapq.heappop(h))
        if out:
            a = np.array(out)
            self.state.process(a[:, 0], a[:, 1].astype(np.int64), a[:, 2].astype(np.int64),
                               a[:, 3].astype(np.int64), a[:, 4].astype(np.int64),
                               a[:, 5].astype(np.int64))


class _PythonBuses:
    """Buses in the Python engine, held at stops by per-step vehicle hooks."""

    def __init__(self, W, fleet, sink, horizon):
        self.W, self.fleet, self.sink, self.H = W, fleet, sink, horizon
        self.dt = float(W.DELTAT)
        self.dwell = float(fleet.dwell_s)
        self.routes = fleet.routes
        self.seg_off = fleet.seg_off
        self.links = {}  # directed link index -> UXsim Link
        self.runs = 0
        self.info = {}  # vehicle name -> [bus, route, dir, positions list, next index, hold_until]

    def _link(self, dl):
        lk = self.links.get(dl)
        if lk is None:
            lk = self.links[dl] = self.W.get_link(str(int(dl)))
        return lk

    def start_run(self, b, d, pos, t_dep):
        """Add the one-way run of bus b from stop `pos` in direction d, leaving at t_dep."""
        if t_dep > self.H:
            return
        f = self.fleet
        k = int(f.bus_route[b])
        n = int(self.routes.off[k + 1] - self.routes.off[k])
        so = int(self.seg_off[k])
        if d == 0:
            positions = list(range(pos, n))
            dls = [int(f.seg_dl_fwd[so + j]) for j in range(pos, n - 1)]
        else:
            positions = list(range(pos, -1, -1))
            dls = [int(f.seg_dl_bwd[so + j - 1]) for j in range(pos, 0, -1)]
        nodes = self.routes.route(k)
        self.sink.push(t_dep, BOARD, b, k, d, pos)
        name = f"bus{b}_{self.runs}"
        self.runs += 1
        # a vehicle departing at step s enters its first link at step s+1
        veh = self.W.addVehicle(str(int(nodes[positions[0]])), str(int(nodes[positions[-1]])),
                                max(t_dep - self.dt, 0.0), name=name, user_function=self._hook)
        veh.enforce_route([self._link(dl) for dl in dls])
        self.info[name] = [b, k, d, positions, 1, None, None]

    def _hook(self, veh):
        if veh.state not in ("run", "end"):
            return
        inf = self.info[veh.name]
        b, k, d, positions, nxt, hold_until, last_link = inf
        T = self.W.T
        t = T * self.dt
        if veh.state == "end" or veh.flag_waiting_for_trip_end:
            if nxt is not None and nxt < len(positions):
                pos = positions[-1]
                self.sink.push(t, ALIGHT, b, k, d, pos)
                inf[4] = None  # done
                self.start_run(b, 1 - d, pos, t + self.dwell)
            return
        link = veh.link
        if link is None or veh.x < link.length:
            return
        if last_link is not link:  # just reached the stop at the end of this link
            pos = positions[nxt]
            self.sink.push(t, ALIGHT, b, k, d, pos)
            self.sink.push(t + self.dwell, BOARD, b, k, d, pos)
            inf[4] = nxt + 1
            inf[5] = hold_until = t + self.dwell
            inf[6] = link
        # the node moves the bus on at the next step: release one step before the dwell ends
        if (T + 1) * self.dt < hold_until - 1e-9:
            veh.route_next_link = None


class _CppBuses:
    """Buses in the C++ engine: one UXsim vehicle per stop-to-stop segment, chunked stepping."""

    def __init__(self, W, fleet, sink, horizon):
        self.W, self.fleet, self.sink, self.H = W, fleet, sink, horizon
        self.dt = float(W.DELTAT)
        self.dwell = float(fleet.dwell_s)
        self.routes = fleet.routes
        self.seg_off = fleet.seg_off
        self.active = []  # (vehicle, bus, route, dir, arrival pos)
        self.n_seg = 0

    def start_segment(self, b, d, pos, t_dep):
        if t_dep > self.H:
            return
        f = self.fleet
        k = int(f.bus_route[b])
        n = int(self.routes.off[k + 1] - self.routes.off[k])
        so = int(self.seg_off[k])
        if d == 0:
            dl, nxt = int(f.seg_dl_fwd[so + pos]), pos + 1
        else:
            dl, nxt = int(f.seg_dl_bwd[so + pos - 1]), pos - 1
        nodes = self.routes.route(k)
        self.sink.push(t_dep, BOARD, b, k, d, pos)
        veh = self.W.addVehicle(str(int(nodes[pos])), str(int(nodes[nxt])),
                                max(t_dep - self.dt, 0.0), name=f"bus{b}_{self.n_seg}")
        veh.enforce_route([self.W.get_link(str(dl))])
        self.n_seg += 1
        self.active.append((veh, b, k, d, nxt, n))

    def after_chunk(self):
        """Read the segments that arrived in the chunk; add each bus's next segment."""
        old, self.active = self.active, []
        for item in old:
            veh, b, k, d, pos, n = item
            if veh.state in ("end", "abort"):
                t = float(veh.arrival_time) * self.dt
                self.sink.push(t, ALIGHT, b, k, d, pos)
                if (d == 0 and pos == n - 1) or (d == 1 and pos == 0):
                    d = 1 - d
                self.start_segment(b, d, pos, t + self.dwell)
            else:
                self.active.append(item)


def run_uxsim(sc, state):
    """UXsim mover. Returns (cars info, extras)."""
    c = sc.config
    engine = c.uxsim_engine
    if engine not in ("python", "cpp"):
        raise ValueError(f"config.uxsim_engine must be 'python' or 'cpp', got {engine!r}")
    if engine == "cpp" and not cpp_available():  # pragma: no cover - platform dependent
        raise RuntimeError("UXsim's C++ engine is not available on this platform")
    H = float(c.horizon_s)
    platoons = car_platoons(sc.trips, ~sc.bus, c.delta_n)
    W = build_world(sc.city, c, cpp=(engine == "cpp"), seed=sc.seed)
    sink = _EventSink(state)
    fleet = sc.fleet
    with warnings.catch_warnings(), contextlib.redirect_stdout(io.StringIO()):
        warnings.simplefilter("ignore")
        add_cars(W, platoons)
        if engine == "python":
            buses = _PythonBuses(W, fleet, sink, H)
            for b in range(fleet.n_buses):
                buses.start_run(b, int(fleet.bus_dir[b]), int(fleet.bus_pos[b]),
                                float(fleet.bus_t0[b]))
            chunk = 100.0
        else:
            buses = _CppBuses(W, fleet, sink, H)
            for b in range(fleet.n_buses):
                buses.start_segment(b, int(fleet.bus_dir[b]), int(fleet.bus_pos[b]),
                                    float(fleet.bus_t0[b]))
            chunk = max(float(W.DELTAT), np.floor(c.dwell_s / W.DELTAT) * W.DELTAT)
        W.finalize_scenario()
    progress = _progress(c.progress, H)
    try:
        while True:
            with warnings.catch_warnings(), contextlib.redirect_stdout(io.StringIO()):
                warnings.simplefilter("ignore")
                done = W.exec_simulation(duration_t2=chunk)
            t_now = W.T * float(W.DELTAT)
            if engine == "cpp":
                buses.after_chunk()
            sink.flush(min(t_now - 1e-9, H) if not done else H)
            if progress is not None:
                progress[0].update(progress[1], completed=min(t_now, H))
            if done or t_now >= H:
                break
    finally:
        if progress is not None:
            progress[0].stop()
    sink.flush(H)
    state.finish(H)
    extras = {"engine": engine, "bus_events": int(sink.n), "uxsim_step_s": float(W.DELTAT)}
    return platoons.to_json(), extras


def _progress(enabled: bool, total: float):
    if not enabled:
        return None
    from rich.progress import BarColumn, Progress, TextColumn, TimeElapsedColumn

    p = Progress(TextColumn("UXsim"), BarColumn(), TextColumn("{task.completed:.0f}/{task.total:.0f} s"),
                 TimeElapsedColumn(), transient=True)
    task = p.add_task("sim", total=total)
    p.start()
    return p, task
