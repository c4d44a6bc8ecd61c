"""Hypothesis properties of the route-network rules on random simple routes in a grid city."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import HealthCheck, assume, given, settings
from hypothesis import strategies as st
from network_helpers import grid_city, random_walk
from scipy import sparse
from scipy.sparse import csgraph

from transitnet.network import (CoverageTracker, OverlapTracker, Route, RouteNetwork,
                                coverage_potential, max_load_frequencies, overlap, plan_paths,
                                transit_components)
from transitnet.network.service import ServiceSettings

CITY = grid_city(4, 5, seed=3)
SETTINGS = settings(max_examples=40, deadline=None, suppress_health_check=[HealthCheck.too_slow])

route_specs = st.lists(
    st.tuples(st.integers(0, CITY.n_nodes - 1), st.lists(st.integers(0, 7), min_size=1, max_size=9)),
    min_size=1, max_size=5)


def build(specs) -> list[list[int]]:
    return [random_walk(CITY, s, ch) for s, ch in specs]


@SETTINGS
@given(route_specs)
def test_trackers_match_batch_and_psi_is_monotone(specs):
    routes = build(specs)
    cov, ov = CoverageTracker(CITY), OverlapTracker(CITY)
    done: list[list[int]] = []
    last = 0.0
    for r in routes:
        cov.start_route(r[0])
        ov.start_route(r[0])
        for i, v in enumerate(r[1:], start=2):
            cov.extend(v)
            ov.extend(v)
            partial = done + [r[:i]]
            # integer demand: the incremental sums are exact, so equality is exact
            assert cov.value == coverage_potential(CITY, partial)
            assert ov.value == pytest.approx(overlap(CITY, partial), abs=1e-15)
            assert 0.0 <= ov.value <= 1.0
            assert cov.value >= last
            last = cov.value
        cov.end_route()
        ov.end_route()
        done.append(r)
        # a copy evolves independently
        c2 = cov.copy()
        c2.add_route(routes[0])
        assert cov.value == coverage_potential(CITY, done)
    assert CoverageTracker(CITY, done).value == coverage_potential(CITY, done)
    assert OverlapTracker(CITY, done).value == pytest.approx(overlap(CITY, done), abs=1e-15)


def _reference_costs(net: RouteNetwork, dwell: float, pen: float) -> np.ndarray:
    """Independent check: Dijkstra on the explicit (stop, route, direction) graph.

    Nodes: stops, then per route/direction/position an arrival and a departure node.
    stop → departure: penalty (per boarding); departure(p) → arrival(p+1): link time;
    arrival(p) → departure(p): dwell (staying on); arrival → stop: 0.
    """
    n = CITY.n_nodes
    rows, cols, w = [], [], []
    nxt = n
    for k, r in enumerate(net.routes):
        for seq in (list(r.nodes), list(r.nodes)[::-1]):
            L = len(seq)
            arr = np.arange(nxt, nxt + L)
            dep = np.arange(nxt + L, nxt + 2 * L)
            nxt += 2 * L
            for p, s in enumerate(seq):
                rows += [s, arr[p], arr[p]]
                cols += [dep[p], s, dep[p]]
                w += [pen, 1e-9, dwell if dwell > 0 else 1e-9]
                if p + 1 < L:
                    rows.append(dep[p])
                    cols.append(arr[p + 1])
                    w.append(CITY.link_time[CITY.link_id_matrix[s, seq[p + 1]]])
    g = sparse.csr_matrix((w, (rows, cols)), shape=(nxt, nxt))
    dist = csgraph.dijkstra(g, directed=True, indices=np.arange(n))[:, :n]
    return dist - pen  # one boarding is not a transfer


@SETTINGS
@given(route_specs, st.sampled_from([(60.0, 300.0), (0.0, 300.0), (30.0, 100.0)]))
def test_path_legs_are_valid_walks_and_optimal(specs, params):
    dwell, pen = params
    net = RouteNetwork(CITY, [Route(r) for r in build(specs) if len(r) >= 2])
    assume(net.n_routes > 0)
    plans = plan_paths(CITY, net, service=ServiceSettings(dwell_s=dwell, transfer_penalty_s=pen))
    lab = transit_components(CITY, net)
    o, d = plans.pairs[:, 0], plans.pairs[:, 1]
    # reachable exactly when origin and destination share a transit component (Ψ's definition)
    assert np.array_equal(plans.reachable, (lab[o] == lab[d]) & (lab[o] >= 0))
    vol = CITY.demand[o, d]
    assert vol[plans.reachable].sum() / vol.sum() == pytest.approx(coverage_potential(CITY, net))
    ref = _reference_costs(net, dwell, pen)[o, d]
    ok = plans.reachable
    assert np.allclose(plans.cost_s[ok], ref[ok], atol=0.05)
    assert np.all(np.isinf(ref[~ok]))
    lt = CITY.link_time
    for q in np.flatnonzero(ok)[:60]:
        legs = plans.legs_of(q)
        assert len(legs) == plans.n_transfers[q] + 1
        assert legs[0]["board_stop"] == o[q] and legs[-1]["alight_stop"] == d[q]
        for a, b in zip(legs[:-1], legs[1:]):
            assert a["alight_stop"] == b["board_stop"]
        total = 0.0
        for leg in legs:
            nodes = net.routes[leg["route"]].nodes
            bp, ap = leg["board_pos"], leg["alight_pos"]
            assert nodes[bp] == leg["board_stop"] and nodes[ap] == leg["alight_stop"]
            assert (ap > bp) if leg["dir"] == 0 else (ap < bp)
            lo, hi = min(bp, ap), max(bp, ap)
            ivt = sum(lt[CITY.link_id_matrix[nodes[i], nodes[i + 1]]] for i in range(lo, hi))
            ivt += dwell * (hi - lo - 1)
            assert leg["in_vehicle_s"] == pytest.approx(ivt)
            total += ivt
        assert plans.cost_s[q] == pytest.approx(total + pen * (len(legs) - 1))


@SETTINGS
@given(route_specs, st.floats(0.05, 1.0), st.sampled_from([1.0, 5.0, 40.0]))
def test_frequencies_within_bounds(specs, alpha, capacity):
    net = RouteNetwork(CITY, [Route(r) for r in build(specs) if len(r) >= 2])
    assume(net.n_routes > 0)
    fr = max_load_frequencies(CITY, net, alpha, service=ServiceSettings(capacity=capacity))
    assert fr.freq.dtype.kind == "i"
    assert np.all((fr.freq >= 1) & (fr.freq <= 30))
    expect = np.clip(np.ceil(fr.q_max / capacity - 1e-9), 1, 30)
    assert np.array_equal(fr.freq, expect)
    # all assigned bus demand rides: every leg's volume lands on ≥ 1 segment
    assert fr.loads.directed.min() >= -1e-9
    vol = alpha * CITY.demand[fr.plans.pairs[:, 0], fr.plans.pairs[:, 1]]
    assert (fr.loads.directed.sum() >= vol[fr.plans.reachable].sum() - 1e-6)
