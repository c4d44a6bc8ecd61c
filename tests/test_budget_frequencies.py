"""The fleet budget of the frequency step, by hand on the toy city (network_helpers.toy_city)
and as invariants on random cities.

Toy city, routes R1 = A-B-C-D and R2 = E-B-C-F, dwell 60 s: cycles 960 s and 760 s; boardings
per hour at α = 1 (one per leg): R1 A→D 40 + A→F 20 + D→A 30 + E→D 10 = 100, R2 A→F 20 +
E→D 10 + E→F 25 = 55; critical loads Q = 60 and 47.5 (test_network_rules).
"""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st
from network_helpers import toy_city
from sim_helpers import random_city
from testnets import random_walk_routes

from transitnet.network import Route, RouteNetwork, max_load_frequencies, vehicles_per_route
from transitnet.network.frequencies import (FleetBudgetError, budget_frequencies,
                                            reallocate_fleet, route_boardings)
from transitnet.network.service import ServiceSettings, SettingsError

A, B, C, D, E, F = range(6)


@pytest.fixture
def city():
    return toy_city()


@pytest.fixture
def net(city):
    return RouteNetwork(city, [Route((A, B, C, D), "R1"), Route((E, B, C, F), "R2")]).validate()


def test_route_boardings_by_hand(city, net):
    fr = max_load_frequencies(city, net, 1.0)
    assert route_boardings(city, fr).tolist() == pytest.approx([100, 55])
    assert route_boardings(city, max_load_frequencies(city, net, 0.3)).tolist() == \
        pytest.approx([30, 16.5])


# capacity 5: f = ceil(60/5) = 12, ceil(47.5/5) = 10; vehicles ceil(12·960/3600) = 4,
# ceil(10·760/3600) = 3. Added wait per hour of each removal, P·(cycle/(n−1) − cycle/n)/2:
#   R1 4→3: 100·(320 − 240)/2 = 4000   3→2: 100·(480 − 320)/2 = 8000   2→1: 24000
#   R2 3→2: 55·(380 − 253.3)/2 = 3483  2→1: 55·(760 − 380)/2 = 10450
# so the removals go R2, R1, R1, R2, R1 in that order.
@pytest.mark.parametrize("budget, vehicles", [(7, [4, 3]), (6, [4, 2]), (5, [3, 2]),
                                              (4, [2, 2]), (3, [2, 1]), (2, [1, 1])])
def test_reallocation_by_hand(city, net, budget, vehicles):
    fr = budget_frequencies(city, net, 1.0,
                            service=ServiceSettings(capacity=5, fleet_budget=budget))
    assert fr.vehicles.tolist() == vehicles
    if budget >= 7:  # at the max-load fleet: the max-load frequencies, unchanged
        assert not fr.budget_bound
        assert fr.freq.tolist() == [12, 10] and fr.freq.dtype.kind == "i"
    else:  # f = vehicles × 3600 / cycle, for every route
        assert fr.budget_bound and fr.max_load_freq.tolist() == [12, 10]
        assert fr.freq.tolist() == pytest.approx([vehicles[0] * 3600 / 960,
                                                  vehicles[1] * 3600 / 760])


def test_untouched_route_runs_what_its_vehicles_allow(city, net):
    # B = 6 takes one vehicle from R2; R1 keeps 4, whose headway 960/4 = 240 s is 15 buses/h
    fr = budget_frequencies(city, net, 1.0, service=ServiceSettings(capacity=5, fleet_budget=6))
    assert fr.freq.tolist() == pytest.approx([15.0, 2 * 3600 / 760])


def test_no_budget_is_the_max_load_rule(city, net):
    s = ServiceSettings(capacity=5)
    fr, ml = budget_frequencies(city, net, 1.0, service=s), max_load_frequencies(city, net, 1.0,
                                                                                 service=s)
    assert fr.freq.tolist() == ml.freq.tolist() and not fr.budget_bound
    assert fr.vehicles.tolist() == vehicles_per_route(city, net, ml.freq, service=s).tolist()


def test_f_max_cap_and_ties():
    # cycle 1200 s, f_max 6 (headway at least 600 s): route 0 loses 5→4→3→2 at no cost (its
    # headway stays 600 s); then 2→1 costs 100·(1200 − 600)/2 = 30000 on both routes: the tie
    # goes to the lower route index
    kept = reallocate_fleet([5, 2], [1200.0, 1200.0], [100.0, 100.0], budget=3, f_max=6)
    assert kept.tolist() == [1, 2]
    kept = reallocate_fleet([5, 2], [1200.0, 1200.0], [100.0, 100.0], budget=4, f_max=6)
    assert kept.tolist() == [2, 2]


def test_route_without_riders_loses_first():
    kept = reallocate_fleet([3, 3, 3], [900.0, 900.0, 900.0], [50.0, 0.0, 10.0], budget=6,
                            f_max=30)
    assert kept.tolist() == [3, 1, 2]  # the empty route down to 1, then the lightly used one


def test_budget_below_the_routes_is_an_error(city, net):
    with pytest.raises(FleetBudgetError, match="fleet budget 1 is below the number of routes"):
        budget_frequencies(city, net, 1.0, service=ServiceSettings(fleet_budget=1))


@pytest.mark.parametrize("bad", [0, -3, 2.5, True, "10", float("nan")])
def test_budget_setting_is_validated(bad):
    with pytest.raises(SettingsError, match="fleet_budget"):
        ServiceSettings(fleet_budget=bad)


@pytest.mark.parametrize("field", ["cost_per_vehicle_hour", "cost_per_vehicle_km"])
def test_unit_costs_are_validated(field):
    with pytest.raises(SettingsError, match=field):
        ServiceSettings(**{field: -1.0})


def _greedy_one_at_a_time(n0, cycle, riders, budget, f_max):
    """The rule as words say it: remove one vehicle at a time, cheapest added wait first."""
    n = np.array(n0, dtype=np.int64)
    h = lambda k, v: max(cycle[k] / v, 3600.0 / f_max)  # noqa: E731
    while n.sum() > budget:
        cost = [riders[k] * (h(k, n[k] - 1) - h(k, n[k])) / 2 if n[k] > 1 else np.inf
                for k in range(len(n))]
        n[int(np.argmin(cost))] -= 1  # argmin: the first (lowest index) of equal costs
    return n


@st.composite
def budget_cases(draw):
    seed = draw(st.integers(0, 10_000))
    city = random_city(seed, draw(st.integers(4, 9)), draw(st.integers(0, 4)))
    k = draw(st.integers(1, 5))
    net = RouteNetwork(city, random_walk_routes(city, seed, n_routes=k,
                                                max_nodes=draw(st.integers(2, 7))))
    service = ServiceSettings(capacity=draw(st.sampled_from([1, 3, 10, 40])),
                              f_max=draw(st.sampled_from([4, 12, 30])),
                              fleet_budget=draw(st.integers(k, k + 40)))
    return city, net, draw(st.sampled_from([0.3, 0.7, 1.0])), service


@settings(max_examples=60, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(budget_cases())
def test_fleet_never_exceeds_the_budget(case):
    city, net, alpha, service = case
    fr = budget_frequencies(city, net, alpha, service=service)
    ml = max_load_frequencies(city, net, alpha, service=service)
    n0 = np.maximum(vehicles_per_route(city, net, ml.freq, service=service), 1)
    B = service.fleet_budget
    assert fr.vehicles.sum() <= B and fr.vehicles.min() >= 1
    assert np.all(fr.vehicles <= n0)  # the budget only takes away
    assert fr.vehicles.sum() == min(B, n0.sum())  # and no more than it must
    assert np.all(fr.freq <= service.f_max + 1e-9)
    # the fleet the frequencies need is the vehicles (no rounding buys an extra bus)
    assert vehicles_per_route(city, net, fr.freq, service=service).tolist() == \
        fr.vehicles.tolist()
    if fr.budget_bound:
        cycle = 2.0 * net.route_times(service.dwell_s)
        assert fr.vehicles.tolist() == _greedy_one_at_a_time(
            n0, cycle, route_boardings(city, ml), B, service.f_max).tolist()
    else:
        assert fr.freq.tolist() == ml.freq.tolist()
