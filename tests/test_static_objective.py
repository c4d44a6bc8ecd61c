"""The static objective for search (issue 12): the fast and the incremental evaluator give
`static_evaluate`'s numbers, the constraints are checked, the normalisation is the stated one,
and the searches return only feasible sets that re-evaluate to their reported numbers."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from transitnet.data.city import DesignConstraints
from transitnet.designers.nsga import nsga_front
from transitnet.designers.static_moves import StaticSpace
from transitnet.designers.static_pool import RoutePool
from transitnet.designers.static_search import StaticSearchConfig, static_genetic
from transitnet.errors import TransitnetError
from transitnet.network import RouteNetwork, static_evaluate
from transitnet.network.mumford_routes import parse_mumford_routes
from transitnet.network.static_eval import (StaticCost, StaticEvaluator, StaticObjective,
                                            constraint_violations, operator_reference_min,
                                            passenger_reference_min)

KEYS = ("att_min", "d0", "d1", "d2", "d_un", "route_time_min")
def assert_same(a: dict, b: dict):
    for k in KEYS:
        if isinstance(b[k], float) and math.isnan(b[k]):
            assert math.isnan(a[k]), k
        else:
            assert a[k] == pytest.approx(b[k], abs=1e-9), k


@pytest.fixture(scope="module")
def published(data_dir):
    f = (data_dir / "mumford" / "published" / "mumford2013_cec2013supp"
         / "Best Route Sets.extracted.txt")
    return parse_mumford_routes(f)


def test_fast_and_incremental_match_static_evaluate_on_published_sets(city_named, published):
    assert len(published) == 10
    for s in published:
        c = city_named(s.instance)
        routes = [[c.index_of[i] for i in r] for r in s.routes]
        ev = StaticEvaluator(c)
        ref = static_evaluate(c, RouteNetwork(c, routes))
        full = ev.evaluate(routes)
        assert_same(full.to_dict(), ref)
        assert full.connected and full.unserved_demand == 0
        for k in (0, len(routes) // 2, len(routes) - 1):
            assert_same(ev.with_route(ev.base_without(routes, k), routes[k]).to_dict(), ref)


def test_published_values_through_the_fast_evaluator(city_named, published):
    # Mumford 2013 Table IV, Mumford3 best for passengers: 31.44 / 6665 / d0 27.46 / d_un 2.81
    s = next(p for p in published if p.key == "mumford3-60-passenger")
    c = city_named("mumford3")
    r = StaticEvaluator(c).evaluate([[c.index_of[i] for i in x] for x in s.routes])
    assert round(r.att_min, 2) == 31.44 and r.route_time_min == 6665
    assert round(r.d0, 2) == 27.46 and round(r.d_un, 2) == 2.81


def _walk(c, rng, length):
    """A random simple walk on the road graph (may end early at a dead end)."""
    r = [int(rng.integers(c.n_nodes))]
    for _ in range(length - 1):
        nb = [int(v) for v in c.neighbors[r[-1]] if int(v) not in r]
        if not nb:
            break
        r.append(nb[int(rng.integers(len(nb)))])
    return r if len(r) >= 2 else None


@settings(max_examples=40, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(seed=st.integers(0, 10_000), name=st.sampled_from(["mandl", "mumford0"]),
       k_routes=st.integers(1, 8), length=st.integers(2, 9))
def test_random_route_sets_full_and_incremental_agree(city_named, seed, name, k_routes, length):
    c = city_named(name)
    rng = np.random.default_rng(seed)
    routes = [r for r in (_walk(c, rng, length) for _ in range(k_routes)) if r]
    if not routes:
        return
    ev = StaticEvaluator(c)
    ref = static_evaluate(c, RouteNetwork(c, routes))
    full = ev.evaluate(routes)
    assert_same(full.to_dict(), ref)
    k = int(rng.integers(len(routes)))
    new = _walk(c, rng, length) or routes[k]
    changed = routes[:k] + [new] + routes[k + 1:]
    inc = ev.with_route(ev.base_without(routes, k), new)
    assert_same(inc.to_dict(), ev.evaluate(changed).to_dict())
    assert_same(inc.to_dict(), static_evaluate(c, RouteNetwork(c, changed)))


def test_hand_computed_line(city_named):
    # Mandl: the single route 1-2-3 (ids) serves only pairs among {1, 2, 3}; others unserved
    c = city_named("mandl")
    ix = c.index_of
    route = [ix["1"], ix["2"], ix["3"]]
    r = StaticEvaluator(c).evaluate([route])
    t12 = c.link_time[c.link_id_matrix[ix["1"], ix["2"]]] / 60
    t23 = c.link_time[c.link_id_matrix[ix["2"], ix["3"]]] / 60
    d = c.demand
    a, b, e = ix["1"], ix["2"], ix["3"]
    num = (d[a, b] + d[b, a]) * t12 + (d[b, e] + d[e, b]) * t23 + (d[a, e] + d[e, a]) * (t12 + t23)
    den = d[a, b] + d[b, a] + d[b, e] + d[e, b] + d[a, e] + d[e, a]
    assert r.att_min == pytest.approx(num / den)
    assert r.route_time_min == pytest.approx(t12 + t23)
    assert r.d0 == pytest.approx(100 * den / d.sum())
    assert r.d_un == pytest.approx(100 - r.d0)
    assert not r.connected and r.unserved_demand == pytest.approx(d.sum() - den)


def test_references_are_the_lower_bounds_and_road_total(city_named):
    assert passenger_reference_min(city_named("mandl")) == pytest.approx(10.0058, abs=5e-5)
    assert passenger_reference_min(city_named("mumford0")) == pytest.approx(13.0121, abs=5e-5)
    c = city_named("mandl")
    assert operator_reference_min(c) == pytest.approx(c.link_time.sum() / 60)


def test_objective_normalisation_and_infeasible(city_named):
    obj = StaticObjective(0.25, cp_ref=10.0, co_ref=200.0)
    c = StaticCost(12.0, 90, 10, 0, 0, 100.0, 0.0, True)
    assert obj(c) == pytest.approx(0.25 * 1.2 + 0.75 * 0.5)
    assert StaticObjective(1.0, 10.0, 200.0)(c) == pytest.approx(1.2 + 1e-6 * 0.5)
    assert StaticObjective(0.0, 10.0, 200.0)(c) == pytest.approx(0.5 + 1e-6 * 1.2)
    assert math.isinf(obj(StaticCost(12.0, 90, 10, 0, 0, 100.0, 0.0, False)))
    assert math.isinf(obj(StaticCost(12.0, 90, 0, 0, 10, 100.0, 5.0, True)))
    with pytest.raises(TransitnetError):
        StaticObjective.for_city(city_named("mandl"), 1.5)


def test_constraint_violations_name_each_rule(city_named, published):
    c = city_named("mandl")
    cons = DesignConstraints(6, 2, 8)
    s = next(p for p in published if p.key == "mandl-6-passenger")
    good = [[c.index_of[i] for i in r] for r in s.routes]
    assert constraint_violations(c, good, cons) == []
    assert any("5 routes; mandl requires 6" in v for v in constraint_violations(c, good[:5], cons))
    longest = max(len(r) for r in good)
    v = constraint_violations(c, good, DesignConstraints(6, 2, longest - 1))
    assert any(f"{longest} nodes; allowed 2..{longest - 1}" in x for x in v)
    assert any("1 nodes" in x for x in constraint_violations(c, good[:5] + [good[5][:1]], cons))
    rep = good[:5] + [good[5] + [good[5][0]]]
    assert any("repeats" in x for x in constraint_violations(c, rep, cons))
    a, b = map(int, np.argwhere((c.link_id_matrix < 0) & ~np.eye(c.n_nodes, dtype=bool))[0])
    jump = good[:5] + [[a, b]]
    assert any("share no road link" in x for x in constraint_violations(c, jump, cons))
    u, v2 = map(int, c.link_ends[0])
    far = [int(x) for x in c.link_ends[-1]]
    if {u, v2} & set(far):
        far = [int(x) for x in c.link_ends[len(c.link_ends) // 2]]
    two = [[u, v2], far]
    out = constraint_violations(c, two, DesignConstraints(2, 2, 8))
    assert any("on no route" in x for x in out)
    assert any("disconnected" in x for x in out) == (not ({u, v2} & set(far)))


@pytest.mark.parametrize("name", ["mandl", "mumford1", "mumford3"])
def test_pool_routes_meet_the_length_bounds(city_named, name):
    c = city_named(name)
    cons = c.constraints
    pool = RoutePool(c, cons)
    assert len(pool) > 0
    for p in pool.paths[:: max(1, len(pool) // 200)]:
        assert cons.min_nodes <= len(p) <= cons.max_nodes
        assert len(set(p)) == len(p) and all(c.are_adjacent(x, y) for x, y in zip(p, p[1:]))
    for a in range(0, c.n_nodes, 7):  # every in-bounds shortest path is in the pool
        for b in range(a + 1, c.n_nodes, 5):
            sp = c.shortest_path(a, b)
            if cons.min_nodes <= len(sp) <= cons.max_nodes:
                assert tuple(sp) in pool.index or tuple(sp[::-1]) in pool.index
    space = StaticSpace(c, cons, 1.0, np.random.default_rng(0), pool)
    for _ in range(3):
        s = space.random_set()
        assert s is not None and constraint_violations(c, s, cons) == []
        r = s[0]
        for _ in range(20):
            r = space.terminal_step(r) or r
            assert cons.min_nodes <= len(r) <= cons.max_nodes and len(set(r)) == len(r)


def test_pool_refuses_impossible_lengths(city_named):
    c = city_named("mandl")
    with pytest.raises(TransitnetError, match="no route of 16..20 nodes"):
        RoutePool(c, DesignConstraints(6, 16, 20))  # Mandl has 15 nodes


@pytest.mark.parametrize("weight", [1.0, 0.0])
def test_static_genetic_is_seeded_feasible_and_reevaluates(city_named, weight):
    c = city_named("mandl")
    cfg = StaticSearchConfig(weight=weight, time_budget_s=None, max_evaluations=3000)
    a = static_genetic(c, c.constraints, cfg, seed=3)
    b = static_genetic(c, c.constraints, cfg, seed=3)
    assert a.routes == b.routes and a.objective == b.objective
    assert constraint_violations(c, a.routes, c.constraints) == []
    assert_same(a.cost.to_dict(), static_evaluate(c, RouteNetwork(c, a.routes)))
    assert a.evaluations >= 3000
    if weight == 1.0:
        assert a.cost.att_min < 10.6  # Mumford 2013's 10.33 is reached in a few thousand sets
    else:
        assert a.cost.route_time_min <= 70  # LB_op 63


def test_nsga_front_is_feasible_non_dominated_and_seeded(city_named):
    c = city_named("mandl")
    cfg = StaticSearchConfig(time_budget_s=None, max_evaluations=1500)
    r = nsga_front(c, c.constraints, cfg, seed=1, population=20)
    r2 = nsga_front(c, c.constraints, cfg, seed=1, population=20)
    assert [p.routes for p in r.front] == [p.routes for p in r2.front]
    assert len(r.front) >= 3
    for p, q in zip(r.front, r.front[1:]):
        assert p.cost.att_min <= q.cost.att_min and p.cost.route_time_min > q.cost.route_time_min
    for p in r.front:
        assert constraint_violations(c, p.routes, c.constraints) == []
        assert_same(p.cost.to_dict(), static_evaluate(c, RouteNetwork(c, p.routes)))


def test_registered_static_genetic_designer(city_named):
    from transitnet.designers import DesignConfig, GAConfig, design

    c = city_named("mandl")
    net = design("static_genetic", c, DesignConfig(ga=GAConfig(max_evaluations=400)), seed=0)
    net.validate(c.constraints)
    assert constraint_violations(c, [r.nodes for r in net.routes], c.constraints) == []
