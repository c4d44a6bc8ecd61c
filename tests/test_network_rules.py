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
from transitnet.network.service import ServiceSettings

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
    fr10 = max_load_frequencies(city, net, 1.0, service=ServiceSettings(capacity=10))
    assert fr10.freq.tolist() == [6, 5]  # ceil(6.0), ceil(4.75)
    assert max_load_frequencies(city, net, 0.3).freq.tolist() == [1, 1]  # 18 and 14.25 → 1
    assert max_load_frequencies(city, net, 1.0, service=ServiceSettings(capacity=1)
                                ).freq.tolist() == [30, 30]  # clamp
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
    with pytest.raises(RouteError, match=r"bad.json(, line 1)?: route 'x'.*A and D"):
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
    (dict(headways_s=[-600.0, 100.0]), "headways_s"),
    (dict(headways_s=[float("nan"), 100.0]), "headways_s"),
])
def test_plan_paths_rejects_negative_costs(city, net, kw, message):
    with pytest.raises(ValueError, match=message):
        plan_paths(city, net, **kw)


@pytest.mark.parametrize("kw, message", [
    (dict(dwell_s=-500.0), "dwell_s"),  # negative edge costs crashed plan_paths (bad_alloc)
    (dict(transfer_penalty_s=-1000.0), "transfer_penalty_s"),
    (dict(dwell_s=float("nan")), "dwell_s"),
    (dict(capacity=0), "capacity"),  # was f = 30 for every route
    (dict(capacity=-40), "capacity"),
    (dict(capacity=2.5), "capacity"),
    (dict(load_factor=0.0), "load_factor"),
    (dict(f_min=5, f_max=2), "f_max"),  # was silently f = 2
    (dict(f_min=-1), "f_min"),
    (dict(f_min=0), "f_min"),  # f = 0: a route without service, headway 3600/0
    (dict(horizon_s=0.0), "horizon_s"),
    (dict(horizon_s=float("inf")), "horizon_s"),
])
def test_service_settings_reject_bad_values(kw, message):
    with pytest.raises(ValueError, match=rf"ServiceSettings\.{message} must"):
        ServiceSettings(**kw)


@pytest.mark.parametrize("alpha", [-0.5, 0.0, 2.0, float("nan"), "x"])
def test_max_load_frequencies_rejects_alpha_outside_0_1(city, net, alpha):
    with pytest.raises(ValueError, match=r"alpha must .*\(0, 1\]"):
        max_load_frequencies(city, net, alpha)


def test_frequencies_reject_plans_made_with_other_settings(city, net):
    plans = plan_paths(city, net, service=ServiceSettings(dwell_s=30.0))
    with pytest.raises(ValueError, match="plans were chosen with another dwell"):
        max_load_frequencies(city, net, 1.0, plans=plans)
    fr = max_load_frequencies(city, net, 1.0, plans=plans, service=ServiceSettings(dwell_s=30.0))
    assert fr.plans is plans


def test_fleet_rejects_bad_frequencies(city, net):
    with pytest.raises(ValueError, match="frequency"):
        fleet_size(city, net, [2, -3])  # was a fleet of −1 vehicles
    with pytest.raises(ValueError, match="one frequency per route"):
        vehicles_per_route(city, net, [2, 2, 2])
    with pytest.raises(ValueError, match="frequency"):
        bus_trips(city, net, [2, float("nan")])
    assert fleet_size(city, net, [0, 2]) == 1  # a route at f = 0 needs no vehicle


# ----- one settings object for every rule ---------------------------------------------------
SERVICE = ServiceSettings(dwell_s=30.0, transfer_penalty_s=100.0, capacity=10, load_factor=0.5,
                          f_max=11, horizon_s=3600.0)


def test_one_settings_object_reaches_every_rule_by_hand(city, net):
    s = SERVICE
    plans = plan_paths(city, net, service=s)
    cost = {tuple(p): c for p, c in zip(plans.pairs.tolist(), plans.cost_s)}
    # A→D: 300 + 2 × 30; E→F: 200 + 2 × 30; A→F: R1 A→C 200 + 30, R2 C→F 50, + 100
    assert cost[(A, D)] == pytest.approx(360) and cost[(E, F)] == pytest.approx(260)
    assert cost[(A, F)] == pytest.approx(380) and cost[(E, D)] == pytest.approx(380)
    assert plans.service is s
    fr = max_load_frequencies(city, net, 1.0, service=s)
    # Q = (60, 47.5) as with the defaults; ceil(60 / (0.5 · 10)) = 12 → f_max 11, ceil(9.5) = 10
    assert fr.q_max == pytest.approx([60, 47.5]) and fr.freq.tolist() == [11, 10]
    assert fr.service is s and fr.plans.service is s
    # cycles 2 × (300 + 3 × 30) = 780, 2 × (200 + 3 × 30) = 580; ceil(11·780/3600) = 3, ceil(1.61) = 2
    assert cycle_times_s(city, net, service=s).tolist() == pytest.approx([780, 580])
    assert vehicles_per_route(city, net, fr.freq, service=s).tolist() == [3, 2]
    assert fleet_size(city, net, fr.freq, service=s) == 5
    assert bus_trips(city, net, fr.freq, service=s) == 2 * (11 + 10)  # H = 1 h
    # the defaults give the numbers of test_segment_loads_frequencies_fleet_by_hand
    assert cycle_times_s(city, net).tolist() == pytest.approx([960, 760])


def test_simconfig_drives_plans_frequencies_fleet_and_cycles(city, net):
    """The simulation and the network rules read the one SimConfig: a changed dwell (and the
    rest of SERVICE) changes every step the same way as the network functions compute it."""
    import dataclasses

    from transitnet.sim import SimConfig, evaluate

    cfg = SimConfig(**{f.name: getattr(SERVICE, f.name) for f in dataclasses.fields(SERVICE)},
                    link_times="free", demand_start_s=0.0, demand_end_s=3000.0)
    assert isinstance(cfg, ServiceSettings)
    res, sc, _ = evaluate(city, net, alpha=1.0, mode="fast", seed=0, config=cfg,
                          return_state=True)
    assert sc.freq.tolist() == [11, 10]
    assert sc.plans.service is cfg
    assert sc.fleet.cycle_s.tolist() == pytest.approx([780, 580])
    assert sc.fleet.vehicles.tolist() == [3, 2] and res.fleet_size == 5
    assert res.bus_trips == 42
    q = int(np.flatnonzero((sc.plans.pairs == [A, D]).all(1))[0])
    assert sc.plans.in_vehicle_s[q] == pytest.approx(360)
    assert sc.plans.cost_s[q] == pytest.approx(360 + 0.5 * 3600 / 11)  # + half the headway
    # only the dwell changed: cycle and in-vehicle times follow it, in the simulation too
    res60, sc60, _ = evaluate(city, net, alpha=1.0, mode="fast", seed=0, return_state=True,
                              config=dataclasses.replace(cfg, dwell_s=60.0))
    assert sc60.fleet.cycle_s.tolist() == pytest.approx([960, 760])
    assert sc60.plans.in_vehicle_s[q] == pytest.approx(420)
    assert sc60.fleet.vehicles.tolist() == vehicles_per_route(
        city, net, sc60.freq, service=ServiceSettings(**{
            f.name: getattr(sc60.config, f.name) for f in dataclasses.fields(ServiceSettings)}
        )).tolist() == [3, 3]  # ceil(11·960/3600) = 3, ceil(10·760/3600) = 3


def test_no_network_function_declares_its_own_service_default():
    """Every network function takes the settings as `service` (default DEFAULT_SERVICE) or, for
    the two one-number primitives, a dwell whose default (if any) is DEFAULT_SERVICE's own: no
    second copy of 60/300/40/30 anywhere in a signature."""
    import dataclasses
    import inspect

    import transitnet.network as network
    from transitnet.network.service import DEFAULT_SERVICE
    from transitnet.network.static_eval import MUMFORD_TRANSFER_PENALTY_S
    from transitnet.sim import SimConfig

    names = {f.name for f in dataclasses.fields(ServiceSettings)} | {"delta", "horizon"}
    callables = [getattr(network, n) for n in network.__all__ if callable(getattr(network, n))]
    callables += [network.RouteNetwork.route_times, network.leg_candidates]
    checked = 0
    for fn in callables:
        if inspect.isclass(fn):
            continue
        for p in inspect.signature(fn).parameters.values():
            if fn is network.static_evaluate and p.name == "transfer_penalty_s":
                # the literature's 5 min, deliberately not the service setting
                assert p.default is MUMFORD_TRANSFER_PENALTY_S
                continue
            if p.name in names:  # none, or the very object DEFAULT_SERVICE holds (no copy)
                assert p.default is inspect.Parameter.empty or \
                    p.default is getattr(DEFAULT_SERVICE, p.name), (fn.__name__, p.name)
            if p.name == "service":
                assert p.default is DEFAULT_SERVICE, fn.__name__
                checked += 1
    assert checked >= 6
    # SimConfig inherits the fields: the defaults are the same objects, declared once
    assert issubclass(SimConfig, ServiceSettings)
    for f in dataclasses.fields(ServiceSettings):
        assert getattr(SimConfig(), f.name) == getattr(DEFAULT_SERVICE, f.name)
        assert f.name not in SimConfig.__dict__.get("__annotations__", {})
