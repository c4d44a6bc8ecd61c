"""UXsim mode: buses as UXsim vehicles in car traffic (docs/model.md §12.1–§12.2).

Cars: every trip that does not go by bus (1 − α of connected pairs, all of unconnected pairs)
becomes a platoon of Δn cars with probability 1/Δn (`passengers.car_platoons`), added with
`World.addVehicle`; the simulated car volume matches the intended one in expectation and is
reported. Every link both ways, one lane, UXsim defaults otherwise (`uxworld.py`).

Buses, Python engine (default): each one-way run of a bus is a UXsim vehicle held to its
route's links with `Vehicle.enforce_route`; a per-vehicle `user_function` hook notices the bus
at the end of a link (it has reached a stop: ALIGHT event) and withholds its next link until the
dwell is over (BOARD event; a node the route only drives through has neither events nor dwell), so the bus stands on the road and the traffic behind it waits. At
the terminal the run ends and the next run (the other direction) is added to depart after the
dwell. Buses are thus delayed by congestion and delay the cars.

Buses, C++ engine (`config.uxsim_engine="cpp"`): the C++ engine calls no Python hooks, so each
stop-to-stop segment of a bus is its own UXsim vehicle (its links, enforce_route). The world is
stepped in chunks of one dwell; after each chunk the segments that arrived are read, and the
next segment is added to depart after the dwell (a segment runs to the next stop, over the links
of any node the route only drives through). The bus then leaves the road while it dwells
(it does not block the traffic behind it), the difference from the Python engine.

Both feed the *same* `TransitState` with the stop events read from UXsim, chunk by chunk, so
passengers and boarding are the shared transit logic; only the mover differs.
"""

from __future__ import annotations

import heapq

import numpy as np

from transitnet.sim.passengers import car_platoons, cars_not_simulated
from transitnet.sim.transit import ALIGHT, BOARD
from transitnet.sim.uxworld import add_cars, build_world, cpp_available, quiet_uxsim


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


class _UXsimBuses:
    """What both engines' bus movers share: the fleet's routes, the UXsim link lookup, and the
    start of a bus's drive from a stop (the BOARD event, the links to drive, the vehicle)."""

    def __init__(self, W, fleet, sink, horizon):
        self.W, self.fleet, self.sink, self.H = W, fleet, sink, horizon
        self.dt = float(W.DELTAT)
        self.routes = fleet.routes
        self.is_stop = fleet.routes.stop.tolist()
        self.seg_off = fleet.seg_off
        self.links = {}  # directed link index -> UXsim Link
        self.n_vehicles = 0

    def _link(self, dl):
        lk = self.links.get(dl)
        if lk is None:
            lk = self.links[dl] = self.W.get_link(str(int(dl)))
        return lk

    def start_all(self) -> None:
        """Every bus's first departure (the fleet's starting states)."""
        f = self.fleet
        for b in range(f.n_buses):
            self.start(b, int(f.bus_dir[b]), int(f.bus_pos[b]), float(f.bus_t0[b]))

    def _drive(self, b, d, pos, to_terminal: bool):
        """Bus b leaves the stop at position pos in direction d: (route, route length, the
        positions it passes, the directed links it drives) — to the terminal, or to the next
        stop (over the links of any node the route only drives through)."""
        f = self.fleet
        k = int(f.bus_route[b])
        ro = int(self.routes.off[k])
        n = int(self.routes.off[k + 1]) - ro
        so = int(self.seg_off[k])
        positions, dls = [pos], []
        j = pos
        while True:
            if d == 0:
                dls.append(int(f.seg_dl_fwd[so + j]))
                j += 1
            else:
                dls.append(int(f.seg_dl_bwd[so + j - 1]))
                j -= 1
            positions.append(j)
            if j in (0, n - 1) or (not to_terminal and self.is_stop[ro + j]):
                break
        return k, n, positions, dls

    def _add_vehicle(self, k, positions, dls, t_dep, **kw):
        """The UXsim vehicle that drives `dls` from the node at positions[0] to positions[-1]."""
        nodes = self.routes.route(k)
        veh = self.W.addVehicle(str(int(nodes[positions[0]])), str(int(nodes[positions[-1]])),
                                float(t_dep), **kw)
        veh.enforce_route([self._link(dl) for dl in dls])
        self.n_vehicles += 1
        return veh


class _PythonBuses(_UXsimBuses):
    """Buses in the Python engine, held at stops by per-step vehicle hooks.

    A bus that reaches the end of a link is at a stop: ALIGHT now, BOARD after the dwell. It is
    then moved on (its next link withheld until then) at the step that puts it at the next stop
    after the free-flow time rounded up to whole steps — UXsim would otherwise carry a step of
    travel over from the wait and make a held bus faster than free flow (`fleet.link_steps`).
    """

    def __init__(self, W, city, fleet, sink, horizon):
        from transitnet.sim.fleet import link_steps

        super().__init__(W, fleet, sink, horizon)
        self.dwell_steps = int(round(fleet.dwell_s / self.dt))
        n_ff, n_ux = link_steps(city, self.dt)
        self.extra = (n_ff - n_ux).tolist()  # steps added to the dwell before entering a link
        # vehicle name -> [bus, route, dir, positions, dls, next index, release step, last link]
        self.info = {}

    def start(self, b, d, pos, t_dep):
        """Add the one-way run of bus b from stop `pos` in direction d, leaving at t_dep."""
        if t_dep > self.H:
            return
        k, _n, positions, dls = self._drive(b, d, pos, to_terminal=True)
        self.sink.push(t_dep, BOARD, b, k, d, pos)
        name = f"bus{b}_{self.n_vehicles}"
        self._add_vehicle(k, positions, dls, t_dep, name=name, user_function=self._hook)
        self.info[name] = [b, k, d, positions, dls, 1, -1, None]

    def _hook(self, veh):
        st = veh.state
        if st != "run" and st != "end":
            return
        inf = self.info[veh.name]
        nxt = inf[5]
        if nxt < 0:
            return
        T = self.W.T
        t = T * self.dt
        b, k, d, positions = inf[0], inf[1], inf[2], inf[3]
        if st == "end" or veh.flag_waiting_for_trip_end:
            pos = positions[-1]
            self.sink.push(t, ALIGHT, b, k, d, pos)
            inf[5] = -1  # run done
            self.start(b, 1 - d, pos, t + self.dwell_steps * self.dt)
            return
        link = veh.link
        if link is None or veh.x < link.length:
            return
        if inf[7] is not link:  # just reached the node at the end of this link
            pos = positions[nxt]
            if self.is_stop[int(self.routes.off[k]) + pos]:
                self.sink.push(t, ALIGHT, b, k, d, pos)
                self.sink.push(t + self.dwell_steps * self.dt, BOARD, b, k, d, pos)
                held = self.dwell_steps
            else:  # driven through: no dwell, no events (same step grid as a stop)
                held = 0
            inf[5] = nxt + 1
            inf[6] = T + held + self.extra[inf[4][nxt]]
            inf[7] = link
        # the node moves the bus on at the next step: withhold the link until then
        if T + 1 < inf[6]:
            veh.route_next_link = None


class _CppBuses(_UXsimBuses):
    """Buses in the C++ engine: one UXsim vehicle per stop-to-stop segment, chunked stepping."""

    def __init__(self, W, fleet, sink, horizon):
        super().__init__(W, fleet, sink, horizon)
        self.dwell = float(fleet.dwell_s)
        self.active = []  # (vehicle, bus, route, dir, arrival pos, route length)

    def start(self, b, d, pos, t_dep):
        """Add the segment of bus b from stop `pos` to the next stop in direction d."""
        if t_dep > self.H:
            return
        k, n, positions, dls = self._drive(b, d, pos, to_terminal=False)
        self.sink.push(t_dep, BOARD, b, k, d, pos)
        t_dep = max(t_dep, getattr(self.W, "T", 0) * self.dt)
        veh = self._add_vehicle(k, positions, dls, t_dep, name=f"bus{b}_{self.n_vehicles}")
        self.active.append((veh, b, k, d, positions[-1], n))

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
                self.start(b, d, pos, t + self.dwell)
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
    W = build_world(sc.city, c, cpp=(engine == "cpp"),
                    seed=sc.seed if c.uxsim_random_seed is None else c.uxsim_random_seed)
    sink = _EventSink(state)
    fleet = sc.fleet
    with quiet_uxsim():
        lazy = engine == "python"
        if c.uxsim_cars and not lazy:
            add_cars(W, platoons)
        if engine == "python":
            buses = _PythonBuses(W, sc.city, fleet, sink, H)
            chunk = 100.0
        else:
            buses = _CppBuses(W, fleet, sink, H)
            chunk = max(float(W.DELTAT), np.floor(c.dwell_s / W.DELTAT) * W.DELTAT)
        buses.start_all()
        W.finalize_scenario()
    progress = _progress(c.progress, H)
    # Python engine: UXsim updates every living vehicle at every step, departed or not, so the
    # cars are added chunk by chunk, shortly before they depart (not all at t = 0)
    car_o, car_d = platoons.origin.astype(str), platoons.dest.astype(str)
    car_t = np.asarray(platoons.t, dtype=float)
    next_car = 0 if (c.uxsim_cars and lazy) else car_t.shape[0]
    try:
        while True:
            with quiet_uxsim():
                t_end = W.T * float(W.DELTAT) + chunk + float(W.DELTAT)
                while next_car < car_t.shape[0] and car_t[next_car] < t_end:
                    W.addVehicle(car_o[next_car], car_d[next_car], float(car_t[next_car]))
                    next_car += 1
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
    cars = (platoons.to_json() if c.uxsim_cars
            else cars_not_simulated(platoons.intended_cars, c.delta_n))
    return cars, extras


def _progress(enabled: bool, total: float):
    if not enabled:
        return None
    from rich.progress import BarColumn, Progress, TextColumn, TimeElapsedColumn

    p = Progress(TextColumn("UXsim"), BarColumn(), TextColumn("{task.completed:.0f}/{task.total:.0f} s"),
                 TimeElapsedColumn(), transient=True)
    task = p.add_task("sim", total=total)
    p.start()
    return p, task
