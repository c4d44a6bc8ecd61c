"""The fleet budget through the simulation (both movers), the environment and the genetic
designer, and the operating-cost / passenger-hour metrics."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from network_helpers import toy_city
from test_budget_frequencies import budget_cases

from transitnet.network import Route, RouteNetwork
from transitnet.network.frequencies import FleetBudgetError
from transitnet.sim import SimConfig, evaluate

A, B, C, D, E, F = range(6)
SHORT = dict(horizon_s=3000.0, demand_start_s=300.0, demand_end_s=2500.0, link_times="free")


def _metrics(res) -> dict:
    """to_json without what is not a simulated quantity (the settings, the wall clock)."""
    js = res.to_json()
    for k in ("config", "elapsed_s", "fleet_budget"):
        js.pop(k)
    return js


@pytest.fixture
def city():
    return toy_city()


@pytest.fixture
def net(city):
    return RouteNetwork(city, [Route((A, B, C, D), "R1"), Route((E, B, C, F), "R2")]).validate()


@pytest.mark.parametrize("mode", ["fast", "uxsim"])
def test_budget_at_or_above_the_max_load_fleet_changes_nothing(city, net, mode):
    base = evaluate(city, net, alpha=1.0, mode=mode, config=SimConfig(capacity=5, **SHORT))
    assert base.fleet_size == 7  # vehicles (4, 3), see test_budget_frequencies
    for budget in (7, 8, 1000):
        res = evaluate(city, net, alpha=1.0, mode=mode,
                       config=SimConfig(capacity=5, fleet_budget=budget, **SHORT))
        assert _metrics(res) == _metrics(base)
        assert res.fleet_budget == budget and not res.budget_bound


def test_bloomington_real_network_at_its_own_fleet_is_unchanged(bloomington):
    existing = RouteNetwork.existing(bloomington)
    cfg = dict(link_times="free")
    base = evaluate(bloomington, existing, alpha=0.3, config=SimConfig(**cfg))
    at = evaluate(bloomington, existing, alpha=0.3,
                  config=SimConfig(fleet_budget=base.fleet_size, **cfg))
    assert base.fleet_size == 49
    assert _metrics(at) == _metrics(base)
    below = evaluate(bloomington, existing, alpha=0.3, config=SimConfig(fleet_budget=30, **cfg))
    assert below.fleet_size == 30 and below.budget_bound
    assert min(below.vehicles) >= 1


@pytest.mark.parametrize("mode", ["fast", "uxsim"])
def test_both_movers_run_the_budgeted_fleet(city, net, mode):
    cfg = SimConfig(capacity=5, fleet_budget=5, **SHORT)
    res, sc, _ = evaluate(city, net, alpha=1.0, mode=mode, config=cfg, return_state=True)
    assert res.fleet_size == 5 and res.vehicles == [3, 2] and res.budget_bound
    assert res.frequencies == pytest.approx([3 * 3600 / 960, 2 * 3600 / 760])
    # the headways of the passengers' plans are the ones the vehicles run
    assert sc.fleet.n_buses == 5
    assert np.bincount(sc.fleet.bus_route).tolist() == [3, 2]


def test_movers_agree_on_the_budgeted_fleet(city, net):
    cfg = SimConfig(capacity=5, fleet_budget=4, **SHORT)
    _, fast, _ = evaluate(city, net, alpha=1.0, mode="fast", config=cfg, return_state=True)
    _, ux, _ = evaluate(city, net, alpha=1.0, mode="uxsim", config=cfg, return_state=True)
    assert fast.fleet.vehicles.tolist() == ux.fleet.vehicles.tolist() == [2, 2]
    assert fast.fleet.bus_t0.tolist() == ux.fleet.bus_t0.tolist()


def test_budget_below_the_routes_is_one_clear_error(city, net):
    with pytest.raises(FleetBudgetError, match="fleet budget 1 is below the number of routes "
                                               r"\(2\)"):
        evaluate(city, net, alpha=1.0, config=SimConfig(fleet_budget=1, **SHORT))


def test_cost_and_passenger_hours_by_hand(city, net):
    # capacity 40: one vehicle per route. R1 A-B-C-D is 3000 m with cycle 960 s, R2 E-B-C-F
    # 2000 m with cycle 760 s: vehicle-km/h = 6 km · 3600/960 + 4 km · 3600/760
    cfg = SimConfig(cost_per_vehicle_hour=100.0, cost_per_vehicle_km=2.0, **SHORT)
    res, _, state = evaluate(city, net, alpha=1.0, config=cfg, return_state=True)
    km_h = 6.0 * 3600 / 960 + 4.0 * 3600 / 760
    assert res.vehicle_hours_per_h == 2.0
    assert res.vehicle_km_per_h == pytest.approx(km_h)
    assert res.operating_cost_per_h == pytest.approx(2 * 100.0 + 2.0 * km_h)
    window = SHORT["demand_end_s"] - SHORT["demand_start_s"]
    assert res.wait_pax_hours_per_h == pytest.approx(state.p_wait.sum() / window)
    assert res.in_vehicle_pax_hours_per_h == pytest.approx(state.p_ivt.sum() / window)
    assert res.wait_pax_hours_per_h > 0 and res.in_vehicle_pax_hours_per_h > 0
    js = res.to_json()
    assert js["operating_cost_per_h"] == pytest.approx(200.0 + 2.0 * km_h)
    # without unit costs the operating cost is 0 (there is no sourced default)
    assert evaluate(city, net, alpha=1.0, config=SimConfig(**SHORT)).operating_cost_per_h == 0.0


def test_environment_rewards_under_the_budget(city):
    from transitnet.env.design_env import RouteDesignEnv

    cfg = SimConfig(capacity=5, fleet_budget=2, **SHORT)
    env = RouteDesignEnv(city, n_routes=2, max_nodes=4, init="random", alpha=1.0,
                         sim_config=cfg)
    env.reset(seed=0)
    done = False
    while not done:
        mask = env.builder.mask()
        _, _, done, _, _ = env.step(int(np.flatnonzero(mask)[-1]))
    assert env.last_sim.fleet_size <= 2 and env.last_sim.fleet_budget == 2


def test_environment_refuses_a_budget_below_its_routes(city):
    from transitnet.env.design_env import RouteDesignEnv
    from transitnet.errors import TransitnetError

    with pytest.raises(TransitnetError, match="fleet budget 1 is below the 2 routes"):
        RouteDesignEnv(city, n_routes=2, max_nodes=4, init="random", alpha=1.0,
                       sim_config=SimConfig(fleet_budget=1, **SHORT))


@settings(max_examples=25, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(budget_cases())
def test_simulated_fleet_never_exceeds_the_budget(case):
    city, net, alpha, service = case
    cfg = SimConfig(capacity=service.capacity, f_max=service.f_max,
                    fleet_budget=service.fleet_budget, **SHORT)
    res, sc, _ = evaluate(city, net, alpha=alpha, config=cfg, return_state=True)
    assert res.fleet_size <= service.fleet_budget and min(res.vehicles) >= 1
    assert sc.fleet.n_buses == sum(res.vehicles) == res.vehicle_hours_per_h


def test_genetic_designer_optimises_under_the_budget(bloomington):
    from transitnet.designers import DesignConfig, GAConfig, genetic_search
    from transitnet.env.reward import terminal_reward

    sim = SimConfig(link_times="free", fleet_budget=30)
    cfg = DesignConfig(init="random", alpha=0.3, progress=False, sim_config=sim,
                       ga=GAConfig(time_budget_s=1e9, max_evaluations=12, population=6))
    res = genetic_search(bloomington, cfg, seed=1)
    v, _, r = terminal_reward(bloomington, [list(x) for x in res.routes], alpha=0.3,
                              seed=cfg.ga.fitness_seed_offset + 1, sim_config=sim)
    assert v == pytest.approx(res.fitness)  # its objective was the budgeted simulation
    assert r.fleet_size <= 30
