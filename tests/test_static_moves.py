"""The static search's richer moves (detour, shortcut, cut-and-extend, tail exchange) keep every
route a simple road path within L_min..L_max, and a tail exchange keeps the nodes the two routes
cover (property tests on the real instances)."""

from __future__ import annotations


import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from transitnet.designers.route_sets import canon
from transitnet.designers.static_moves import StaticSpace

_SPACES: dict = {}


def space(city_named, name, seed=0):
    """The search space of a registry city (built once; `city_named`: the conftest fixture)."""
    if name not in _SPACES:
        c = city_named(name)
        _SPACES[name] = StaticSpace(c, c.constraints, 1.0, np.random.default_rng(seed))
    sp = _SPACES[name]
    sp.rng = np.random.default_rng(seed)
    return sp


def is_route(sp, r) -> bool:
    c = sp.city
    return (sp.lo <= len(r) <= sp.hi and len(set(r)) == len(r)
            and all(c.are_adjacent(a, b) for a, b in zip(r, r[1:])) and tuple(r) == canon(r))


@settings(max_examples=25, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(name=st.sampled_from(["mandl", "mumford0", "mumford1"]), seed=st.integers(0, 10_000))
def test_one_route_moves_give_routes_in_bounds(city_named, name, seed):
    sp = space(city_named, name, seed)
    long = [p for p in sp.pool.paths if len(p) >= 4]
    r = long[seed % len(long)]
    changed = 0
    for _ in range(30):
        for move in (sp.detour, sp.shortcut, sp.cut_and_extend):
            c = move(r)
            if c is not None:
                assert is_route(sp, c), (move.__name__, r, c)
                changed += c != r
                r = c
    assert changed > 0


def test_shortcut_removes_a_node_between_adjacent_neighbours(city_named):
    sp = space(city_named, "mandl")
    c = sp.city
    # a route a-b-d where a, d are adjacent and b is a detour: the shortcut must drop b
    for a in range(c.n_nodes):
        for d in c.neighbors[a]:
            for b in set(map(int, c.neighbors[a])) & set(map(int, c.neighbors[int(d)])):
                if c.shortest_path(a, int(d)) == [a, int(d)]:
                    route = (a, b, int(d))
                    sp.lo = 2
                    outs = {sp.shortcut(route) for _ in range(20)}
                    sp.lo = c.constraints.min_nodes
                    assert canon((a, int(d))) in outs
                    return
    pytest.skip("no triangle in Mandl")


@settings(max_examples=25, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(name=st.sampled_from(["mumford0", "mumford1"]), seed=st.integers(0, 10_000))
def test_tail_exchange_keeps_the_covered_nodes_and_bounds(city_named, name, seed):
    sp = space(city_named, name, seed)
    routes = sp.random_set()
    assert routes is not None
    move = sp.tail_exchange(routes)
    if move is None:
        return
    ka, kb, na, nb = move
    assert ka != kb and is_route(sp, na) and is_route(sp, nb)
    assert set(na) | set(nb) == set(routes[ka]) | set(routes[kb])
    assert {na, nb} != {routes[ka], routes[kb]}
    rest = [r for k, r in enumerate(routes) if k not in (ka, kb)]
    assert na not in rest and nb not in rest and na != nb


def test_hand_made_tail_exchange(city_named):
    sp = space(city_named, "mandl")
    c = sp.city
    # two routes crossing at a node v: a1 v a2 and b1 v b2 swap to a1 v b2 / b1 v a2
    for v in range(c.n_nodes):
        nb = [int(x) for x in c.neighbors[v]]
        if len(nb) >= 4:
            a, b = (nb[0], v, nb[1]), (nb[2], v, nb[3])
            sp.rng = np.random.default_rng(0)
            got = None
            for _ in range(50):
                m = sp.tail_exchange([canon(a), canon(b)])
                if m is not None:
                    got = {m[2], m[3]}
                    break
            assert got is not None
            options = [{canon((nb[0], v, nb[3])), canon((nb[2], v, nb[1]))},
                       {canon((nb[0], v, nb[2])), canon((nb[3], v, nb[1]))}]
            assert got in options
            return
    pytest.skip("no node of degree 4 in Mandl")


@pytest.mark.parametrize("name, lb", [("mandl", 63.0), ("mumford0", 94.0)])
def test_tree_set_runs_the_minimum_spanning_tree(city_named, name, lb):
    """The operator lower bound of Mandl and Mumford0 (RESULTS.md: 63, 94) is the minimum
    spanning tree's time; the tree split into K paths reaches it and is feasible."""
    from transitnet.network.static_eval import StaticEvaluator, constraint_violations

    sp = space(city_named, name, 3)
    ev = StaticEvaluator(sp.city)
    for _ in range(3):
        t = sp.tree_set()
        assert t is not None and len(t) == sp.K
        assert constraint_violations(sp.city, t, sp.city.constraints) == []
        assert ev.evaluate(t).route_time_min == pytest.approx(lb)
        links = [tuple(sorted(x)) for r in t for x in zip(r, r[1:])]
        assert len(links) == len(set(links)) == sp.n - 1  # each tree link run once


def test_tree_set_is_none_when_routes_must_be_long(city_named):
    # L_min = 10: the tree's paths are shorter
    assert space(city_named, "mumford1").tree_set() is None
