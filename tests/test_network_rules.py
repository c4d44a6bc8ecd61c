"""Hand-computed route-network rules on the six-node toy city (see network_helpers.toy_city).

Routes: R1 = A-B-C-D, R2 = E-B-C-F. Dwell 60 s, transfer penalty 300 s unless stated.
"""

from __future__ import annotations

import json

import numpy as np
import pytest
from network_helpers import toy_city

from transitnet.errors import DataError, RouteError
from transitnet.network import (CoverageTracker, OverlapTracker, Route, RouteNetwork, bus_trips,
                                coverage_potential, cycle_times_s, fleet_size,
                                load_routes_json, max_load_frequencies, overlap, plan_paths,
                                segment_loads, static_evaluate, vehicles_per_route)

A, B, C, D, E, F = range(6)


@pytest.fixture
def city():
    return toy_city()


@pytest.fixture
def net(city):
    return RouteNetwork(city, [Route((A, B, C, D), "R1"), Route((E, B, C, F), "R2")]).validate()


def test_coverage_potential_by_hand(city, net):
    # R1 alone joins A,B,C,D: pairs A→D 40 + D→A 30 = 70 of 125
    assert coverage_potential(city, [net.routes[0]]) == pytest.approx(70 / 125)
    # R2 alone joins E,B,C,F: E→F 25 of 125
    assert coverage_potential(city, [net.routes[1]]) == pytest.approx(25 / 125)
    # together (they share B and C) every pair is connected
    assert coverage_potential(city, net) == pytest.approx(1.0)
    assert coverage_potential(city, []) == 0.0


def test_overlap_by_hand(city, net):
    # covered links AB, BC, CD, EB, CF: c = 1, 2, 1, 1, 1; K_eff = 2
    # ω = mean(0, 1, 0, 0, 0) / (2 − 1) = 0.2
    assert overlap(city, net) == pytest.approx(0.2)
    assert overlap(city, [net.routes[0]]) == 0.0  # K_eff < 2
    # a third route on B-C: c_BC = 3, K_eff = 3: mean(0, 2, 0, 0, 0) / 2 = 0.2
    assert overlap(city, list(net.routes) + [Route((B, C))]) == pytest.approx(0.2)
    assert (net.nodes_covered, net.edges_used, net.edges_shared) == (6, 5, 1)


def test_trackers_by_hand(city):
    cov, ov = CoverageTracker(city), OverlapTracker(city)
    seen = []
    for route in [(A, B, C, D), (E, B, C, F)]:
        cov.start_route(route[0])
        ov.start_route(route[0])
        for v in route[1:]:
            cov.extend(v)
            ov.extend(v)
            seen.append((round(cov.value * 125), ov.value))
        cov.end_route()
        ov.end_route()
    # R1: A-B (0), A-B-C (0), A-B-C-D (70); R2 on top: E-B joins E (+10 E→D, 0 others), ...
    # E-B: +E→D 10 = 80; E-B-C: 80; E-B-C-F: + A→F 20 + E→F 25 = 125
    assert [s[0] for s in seen] == [0, 0, 70, 80, 80, 125]
    # ω: K_eff = 1 during R1; R2's first edge EB: S=4, E=4 -> 0; then BC shared: S=5,E=4 -> 1/4;
    # then CF: S=6, E=5 -> 1/5
    assert [s[1] for s in seen] == pytest.approx([0, 0, 0, 0, 0.25, 0.2])
    c2 = cov.copy()
    assert c2.value == cov.value
    with pytest.raises(RouteError):
        ov.start_route(A)
        ov.extend(D)  # not adjacent


def test_paths_by_hand(city, net):
    plans = plan_paths(city, net)
    cost = {tuple(p): c for p, c in zip(plans.pairs.tolist(), plans.cost_s)}
    tr = {tuple(p): t for p, t in zip(plans.pairs.tolist(), plans.n_transfers)}
    # A→D on R1: 3 links × 100 + 2 intermediate dwells × 60 = 420 s, no transfer
    assert cost[(A, D)] == pytest.approx(420) and tr[(A, D)] == 0
    assert cost[(D, A)] == pytest.approx(420) and tr[(D, A)] == 0
    # E→F on R2: 50 + 100 + 50 + 2 × 60 = 320 s
    assert cost[(E, F)] == pytest.approx(320) and tr[(E, F)] == 0
    # A→F: R1 A→C (200 + 60) then R2 C→F (50) + 300 penalty = 610 (B transfer ties at 610)
    assert cost[(A, F)] == pytest.approx(610) and tr[(A, F)] == 1
    # E→D: R2 E→C (150 + 60) then R1 C→D (100) + 300 = 610
    assert cost[(E, D)] == pytest.approx(610) and tr[(E, D)] == 1
    q = int(np.flatnonzero((plans.pairs == [D, A]).all(1))[0])
    (leg,) = plans.legs_of(q)
    assert leg == dict(route=0, dir=1, board_stop=D, alight_stop=A, board_pos=3, alight_pos=0,
                       in_vehicle_s=pytest.approx(420))
    # with headways 600 s and 1200 s a boarding adds half: A→D + 300 s wait
    hw = plan_paths(city, net, headways_s=[600.0, 1200.0])
    qad = int(np.flatnonzero((hw.pairs == [A, D]).all(1))[0])
    assert hw.cost_s[qad] == pytest.approx(720) and hw.wait_s[qad] == pytest.approx(300)


def test_segment_loads_frequencies_fleet_by_hand(city, net):
    plans = plan_paths(city, net)
    loads = segment_loads(city, net, plans, alpha=1.0)
    m = city.n_links
    lid = city.link_id_matrix

    def load(u, v):
        l = lid[u, v]
        return loads.directed[l if tuple(city.link_ends[l]) == (u, v) else l + m]

    # A→B: A→D 40 + A→F 20; B→C: 40 + 20 + E→D 10 + E→F 25; C→D: 40 + 10
    # reverse R1: D→A 30 on D→C, C→B, B→A; E→B: 10 + 25; C→F: 20 + 25
    expected = {(A, B): 60, (B, C): 95, (C, D): 50, (D, C): 30, (C, B): 30, (B, A): 30,
                (E, B): 35, (C, F): 45, (B, E): 0, (F, C): 0, (E, F): 0, (F, E): 0}
    for (u, v), x in expected.items():
        assert load(u, v) == pytest.approx(x), (u, v)
    assert loads.directed.sum() == pytest.approx(sum(expected.values()))
    # shares (B-C has 2 routes): A→B 60, B→C 47.5, C→D 50, …; Q_R1 = 60, Q_R2 = 47.5
    fr = max_load_frequencies(city, net, 1.0)
    assert fr.q_max == pytest.approx([60, 47.5])
    assert fr.freq.tolist() == [2, 2]  # ceil(60/40), ceil(47.5/40)
    fr10 = max_load_frequencies(city, net, 1.0, capacity=10)
    assert fr10.freq.tolist() == [6, 5]  # ceil(6.0), ceil(4.75)
    assert max_load_frequencies(city, net, 0.3).freq.tolist() == [1, 1]  # 18 and 14.25 → 1
    assert max_load_frequencies(city, net, 1.0, capacity=1).freq.tolist() == [30, 30]  # clamp
    # cycles: R1 2 × (300 + 3 × 60) = 960 s, R2 2 × (200 + 3 × 60) = 760 s
    assert cycle_times_s(city, net).tolist() == pytest.approx([960, 760])
    # f = (2, 2): ceil(2·960/3600) = 1, ceil(2·760/3600) = 1; f = (6, 5): ceil(1.6)=2, ceil(1.06)=2
    assert fleet_size(city, net, [2, 2]) == 2
    assert vehicles_per_route(city, net, [6, 5]).tolist() == [2, 2]
    # bus trips: per direction ceil(2 · 10000/3600) = 6 → 2 routes × 2 directions × 6
    assert bus_trips(city, net, [2, 2]) == 24
    assert bus_trips(city, net, [1, 1]) == 12  # ceil(2.78) = 3 departures per direction


def test_static_eval_by_hand(city, net):
    # dwell 0: A→D 300, D→A 300, E→F 200, A→F 200 + 50 + 300 = 550, E→D 150 + 100 + 300 = 550
    r = static_evaluate(city, net)
    att = (40 * 300 + 30 * 300 + 25 * 200 + 20 * 550 + 10 * 550) / 125 / 60
    assert r["att_min"] == pytest.approx(att)
    assert (r["d0"], r["d1"], r["d2"], r["d_un"]) == pytest.approx((76.0, 24.0, 0.0, 0.0))
    assert r["route_time_min"] == pytest.approx((300 + 200) / 60)
    # R1 alone: only A↔D have a path; ATT over them, the rest unserved
    r1 = static_evaluate(city, RouteNetwork(city, [net.routes[0]]))
    assert r1["att_min"] == pytest.approx(5.0)
    assert r1["d0"] == pytest.approx(56.0) and r1["d_un"] == pytest.approx(44.0)


def test_validation_messages_name_routes_and_ids(city):
    with pytest.raises(RouteError, match=r"route 'bad'.*A and D are not joined"):
        RouteNetwork(city, [Route((A, D), "bad")]).validate()
    with pytest.raises(RouteError, match=r"route 'loop'.*node B appears more than once"):
        RouteNetwork(city, [Route((A, B, C, B), "loop")]).validate()
    with pytest.raises(RouteError, match=r"needs at least 2 nodes"):
        RouteNetwork(city, [Route((A,), "one")]).validate()
    cons = city.constraints  # K = 2, 2..4 nodes
    with pytest.raises(RouteError, match=r"route 'long'.*has 5 nodes; allowed 2..4"):
        RouteNetwork(city, [Route((A, B, E, F, C), "long"), Route((C, D))]).validate(cons)
    with pytest.raises(RouteError, match=r"network has 1 routes; toy requires 2"):
        RouteNetwork(city, [Route((A, B))]).validate(cons)


def test_routes_json_roundtrip_and_errors(city, net, tmp_path):
    p = tmp_path / "r.json"
    net.save_routes_json(p)
    assert json.loads(p.read_text()) == [{"name": "R1", "nodes": ["A", "B", "C", "D"]},
                                         {"name": "R2", "nodes": ["E", "B", "C", "F"]}]
    assert [r.nodes for r in load_routes_json(p, city).routes] == [r.nodes for r in net.routes]
    assert not list(tmp_path.glob(".r.json.*"))  # atomic write leaves no temp file
    bad = tmp_path / "bad.json"
    bad.write_text('[{"name": "x", "nodes": ["A", "Z"]}]')
    with pytest.raises(DataError, match=r"bad.json.*unknown node id 'Z'"):
        load_routes_json(bad, city)
    bad.write_text('[{"name": "x", "nodes": ["A", "D"]}]')
    with pytest.raises(RouteError, match=r"bad.json: route 'x'.*A and D"):
        load_routes_json(bad, city)
    bad.write_text('{"nodes": 1}')
    with pytest.raises(DataError, match="expected a JSON list"):
        load_routes_json(bad, city)
    bad.write_text('[{"name": "x", "nodes": ["A", "B"]')
    with pytest.raises(DataError, match="invalid JSON"):
        load_routes_json(bad, city)
    with pytest.raises(DataError, match="not found"):
        load_routes_json(tmp_path / "missing.json", city)


def test_integer_ids_accepted(tmp_path):
    from network_helpers import grid_city

    g = grid_city()
    p = tmp_path / "r.json"
    p.write_text('[{"name": "a", "nodes": [1, 2, "3"]}]')
    assert load_routes_json(p, g).routes[0].nodes == (0, 1, 2)


@pytest.mark.parametrize("kw, message", [
    (dict(dwell_s=-500.0), "dwell_s"),  # negative edge costs crashed the process (bad_alloc)
    (dict(transfer_penalty_s=-1000.0), "transfer_penalty_s"),
    (dict(headways_s=[-600.0, 100.0]), "headways_s"),
    (dict(headways_s=[float("nan"), 100.0]), "headways_s"),
])
def test_plan_paths_rejects_negative_costs(city, net, kw, message):
    with pytest.raises(ValueError, match=message):
        plan_paths(city, net, **kw)


@pytest.mark.parametrize("alpha, kw, message", [
    (1.0, dict(capacity=0), "capacity"),  # was f = 30 for every route
    (1.0, dict(capacity=-40), "capacity"),
    (1.0, dict(delta=0.0), "delta"),
    (1.0, dict(f_min=5, f_max=2), "f_max"),  # was silently f = 2
    (1.0, dict(f_min=-1), "f_min"),
    (-0.5, {}, "alpha"),
    (2.0, {}, "alpha"),
])
def test_max_load_frequencies_rejects_bad_parameters(city, net, alpha, kw, message):
    with pytest.raises(ValueError, match=message):
        max_load_frequencies(city, net, alpha, **kw)


def test_fleet_rejects_bad_frequencies(city, net):
    with pytest.raises(ValueError, match="frequency"):
        fleet_size(city, net, [2, -3])  # was a fleet of −1 vehicles
    with pytest.raises(ValueError, match="one frequency per route"):
        vehicles_per_route(city, net, [2, 2, 2])
    with pytest.raises(ValueError, match="frequency"):
        bus_trips(city, net, [2, float("nan")])
    assert fleet_size(city, net, [0, 2]) == 1  # a route at f = 0 needs no vehicle
