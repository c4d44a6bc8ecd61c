"""`evaluate`: frequencies → plans with headways → passengers → mover → metrics."""

from __future__ import annotations

import time
from dataclasses import dataclass

import numpy as np

from transitnet.sim.config import SimConfig
from transitnet.sim.fleet import Fleet, build_fleet
from transitnet.sim.metrics import SimulationResult, cost_metrics, passenger_metrics
from transitnet.sim.passengers import Trips, bus_mask, check_trip_volume, trips_for
from transitnet.sim.transit import RouteArrays, TransitState

from transitnet.sim.scenario import MODES, validate_scenario  # MODES: re-exported

@dataclass
class Scenario:
    """Everything a mover needs: fleet, passengers and their plans, the trips."""

    city: object
    network: object
    alpha: float
    seed: int
    config: SimConfig
    freq: np.ndarray
    plans: object
    routes: RouteArrays
    fleet: Fleet
    trips: Trips
    bus: np.ndarray  # (N_trips,) bool: travels by bus
    pax_trip: np.ndarray  # (N_bus,) index into trips of each bus passenger
    city_key: str = ""  # city.content_key() when the scenario was made (keys the link table)
    budget_bound: bool = False  # the fleet budget took vehicles away (freq: n · 3600 / cycle)

    def new_state(self, record: bool = False) -> TransitState:
        plans = self.plans
        pair = self.trips.pair[self.pax_trip]
        return TransitState(self.city.n_nodes, self.routes, self.fleet.n_buses,
                            self.trips.t[self.pax_trip], plans.pair_first_leg[pair],
                            plans.pair_n_legs[pair], plans.leg_board_stop, plans.leg_alight_stop,
                            self.config.capacity, record=record)


def prepare(city, network, *, alpha: float, seed: int = 0, config: SimConfig = SimConfig()
            ) -> Scenario:
    """Frequencies (max-load rule, then the fleet budget `config.fleet_budget`), plans with the
    headways 3600/f, passengers, fleet."""
    from transitnet.network.frequencies import budget_frequencies
    from transitnet.network.paths import plan_paths

    alpha, seed, _, _ = validate_scenario(alpha, seed, engine=config.uxsim_engine)
    if network.n_routes < 1:
        raise ValueError("the network has no routes")
    # every route a simple walk of >= 2 valid nodes (a 1-node route crashed the compiled movers)
    network.validate()
    c = config
    # the content key, once per scenario; derived city data cached for an older content (a
    # changed demand) is dropped by it
    city_key = city.content_key()
    check_trip_volume(city, c)  # before the frequencies and the trips allocate anything
    fr = budget_frequencies(city, network, alpha, service=c)  # max-load, then the budget B
    freq = np.asarray(fr.freq)
    plans = plan_paths(city, network, service=c,
                       headways_s=3600.0 / freq, pairs=city.od_pairs)
    routes = RouteArrays.from_lists([r.nodes for r in network.routes],
                               [r.stops for r in network.routes])
    # under a binding budget the vehicles are given as they are (f = n · 3600 / cycle is a
    # float); otherwise the fleet follows from the max-load frequencies as it always has
    fleet = build_fleet(city, routes, freq, c.dwell_s, step_s=c.delta_n * c.reaction_time_s,
                        vehicles=fr.vehicles if fr.budget_bound else None)
    trips = trips_for(city, seed, c, city_key=city_key)
    reachable = plans.reachable & (plans.pair_n_legs > 0)
    bus = bus_mask(trips, reachable, alpha)
    return Scenario(city=city, network=network, alpha=float(alpha), seed=int(seed), config=c,
                    freq=freq, plans=plans, routes=routes, fleet=fleet, trips=trips, bus=bus,
                    pax_trip=np.flatnonzero(bus), city_key=city_key,
                    budget_bound=fr.budget_bound)


def network_metrics(city, network, freq, service) -> dict:
    """Ψ, ω and the static counts; `service` (a SimConfig) gives the horizon of `bus_trips`."""
    from transitnet.network.coverage import coverage_potential, overlap
    from transitnet.network.frequencies import bus_trips

    return {
        "psi": float(coverage_potential(city, network)),
        "omega": float(overlap(city, network)),
        "nodes_covered": int(network.nodes_covered),
        "edges_used": int(network.edges_used),
        "edges_shared": int(network.edges_shared),
        "bus_trips": int(bus_trips(city, network, freq, service=service)),
        "route_length_km": float(np.sum(network.route_lengths_m()) / 1000.0),
    }


def finish_result(sc: Scenario, state: TransitState, *, mode: str, t_start: float,
                  cars: dict | None = None, extras: dict | None = None) -> SimulationResult:
    c = sc.config
    pm = passenger_metrics(state, alpha=sc.alpha, trips_total=sc.trips.n, horizon=c.horizon_s,
                           n_buses=sc.fleet.n_buses)
    nm = network_metrics(sc.city, sc.network, sc.freq, c)
    km = nm["route_length_km"]
    cm = cost_metrics(vehicles=sc.fleet.vehicles, cycle_s=sc.fleet.cycle_s,
                      route_length_m=sc.network.route_lengths_m(),
                      wait_s_total=float(state.p_wait.sum()),
                      in_vehicle_s_total=float(state.p_ivt.sum()), window_s=c.window_s,
                      cost_per_vehicle_hour=c.cost_per_vehicle_hour,
                      cost_per_vehicle_km=c.cost_per_vehicle_km)
    res = SimulationResult(
        mode=mode, alpha=sc.alpha, seed=sc.seed,
        route_efficiency=pm["completed"] / km if km > 0 else 0.0,
        fleet_size=int(sc.fleet.n_buses), n_routes=int(sc.network.n_routes),
        trips_total=int(sc.trips.n),
        frequencies=[int(f) if float(f).is_integer() else float(f) for f in sc.freq],
        vehicles=[int(v) for v in sc.fleet.vehicles], cars=dict(cars or {}),
        extras=dict(extras or {}), config=c.to_json(), fleet_budget=c.fleet_budget,
        budget_bound=sc.budget_bound, **pm, **nm, **cm)
    res.elapsed_s = time.perf_counter() - t_start
    return res


def evaluate(city, network, *, alpha: float, mode: str = "fast", seed: int = 0,
             config: SimConfig = SimConfig(), record: bool = False, return_state: bool = False):
    """Simulate `network` on `city` and return its `SimulationResult` (docs/model.md §13).

    mode "fast": event-driven buses on the link travel-time table (`config.link_times`);
    mode "uxsim": buses as UXsim vehicles in car traffic. Works for any network with ≥ 1 route
    (the design environment calls it after each route). With `return_state`, returns
    (result, scenario, transit state) for inspection and tests.
    """
    validate_scenario(alpha, seed, mode, config.uxsim_engine)  # one rule (sim.scenario)
    t0 = time.perf_counter()
    sc = prepare(city, network, alpha=alpha, seed=seed, config=config)
    state = sc.new_state(record=record)
    if mode == "fast":
        from transitnet.sim.fast import run_fast

        cars, extras = run_fast(sc, state)
    else:
        from transitnet.sim.uxsim_mode import run_uxsim

        cars, extras = run_uxsim(sc, state)
    res = finish_result(sc, state, mode=mode, t_start=t0, cars=cars, extras=extras)
    if return_state:
        return res, sc, state
    return res


def warmup() -> None:
    """Load the compiled kernels (numba cache) on a tiny city, so that a timed evaluation
    measures the simulation, not start-up."""
    import numpy as _np

    from transitnet.data.city import City
    from transitnet.network.routes import RouteNetwork

    dem = _np.zeros((3, 3))
    dem[0, 2] = 30.0
    city = City(name="warmup", node_ids=["0", "1", "2"], xy=_np.array([[0.0, 0], [600, 0], [1200, 0]]),
                link_ends=_np.array([[0, 1], [1, 2]]), link_length=_np.array([600.0, 600.0]),
                link_speed=_np.array([10.0, 10.0]), demand=dem)
    evaluate(city, RouteNetwork(city, [(0, 1, 2)]), alpha=1.0, mode="fast",
             config=SimConfig(link_times="free", horizon_s=2000.0, demand_start_s=0.0,
                              demand_end_s=1500.0))
