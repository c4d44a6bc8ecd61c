"""Existing routes stop only at their published stops (docs/model.md §2): the nodes the loader inserts in
a gap are driven through — no dwell, no boarding, no alighting there."""

from __future__ import annotations

import json

import numpy as np
import pytest

from transitnet.network import RouteNetwork, max_load_frequencies, vehicles_per_route
from transitnet.network.frequencies import cycle_times_s
from transitnet.network.paths import leg_candidates, plan_paths
from transitnet.network.routes import Route, load_routes_json
from sim_helpers import events_in_time_order
from transitnet.sim import SimConfig, evaluate
from transitnet.sim.transit import ALIGHT, BOARD, COMPLETED


def _west(city):
    net = RouteNetwork.existing(city)
    k = next(i for i, r in enumerate(net.routes) if r.name == "3 West")
    return net, k


def test_3_west_has_12_stops_and_56_is_driven_through(bloomington):
    net, k = _west(bloomington)
    r = net.routes[k]
    v56 = bloomington.index_of["56"]
    assert v56 in r.nodes
    assert r.n_stops == 12 and len(r.stop_nodes) == 12
    assert v56 not in r.stop_nodes
    assert not r.stop_mask[r.nodes.index(v56)]
    assert r.stop_nodes == bloomington.existing_routes[k].stops
    # every other existing route stops everywhere
    assert all(q.stops is None for i, q in enumerate(net.routes) if i != k)


def test_3_west_times_cycle_and_fleet_use_stops_only(bloomington):
    net, k = _west(bloomington)
    r = net.routes[k]
    links = net.route_links[k]
    one_way = bloomington.link_time[links].sum() + 60.0 * 11
    assert net.route_times(60.0)[k] == pytest.approx(one_way)
    assert cycle_times_s(bloomington, net)[k] == pytest.approx(2 * one_way)
    fr = max_load_frequencies(bloomington, net, 1.0)
    veh = vehicles_per_route(bloomington, net, fr.freq)
    assert veh[k] == int(np.ceil(fr.freq[k] * 2 * one_way / 3600.0 - 1e-9))
    from transitnet.sim.fleet import build_fleet
    from transitnet.sim.transit import RouteArrays

    routes = RouteArrays.from_lists([q.nodes for q in net.routes], [q.stops for q in net.routes])
    fleet = build_fleet(bloomington, routes, fr.freq, 60.0)
    assert fleet.cycle_s[k] == pytest.approx(2 * one_way)
    assert fleet.vehicles[k] == max(1, veh[k])
    # buses start only at stops
    mine = fleet.bus_route == k
    assert r.stop_mask[fleet.bus_pos[mine]].all()


def test_no_plan_boards_or_alights_3_west_at_56(bloomington):
    net, k = _west(bloomington)
    v56 = bloomington.index_of["56"]
    cand = leg_candidates(bloomington, net)
    w = cand.route == k
    assert not np.any(cand.board_stop[w] == v56) and not np.any(cand.alight_stop[w] == v56)
    plans = plan_paths(bloomington, net)
    w = plans.leg_route == k
    assert w.any()
    assert not np.any(plans.leg_board_stop[w] == v56)
    assert not np.any(plans.leg_alight_stop[w] == v56)
    # in-vehicle time of a 3 West leg: links + dwell at the stops strictly between
    r = net.routes[k]
    cum = np.concatenate([[0.0], np.cumsum(bloomington.link_time[net.route_links[k]])])
    stop = r.stop_mask
    for i in np.flatnonzero(w)[:50]:
        a, b = sorted((plans.leg_board_pos[i], plans.leg_alight_pos[i]))
        exp = cum[b] - cum[a] + 60.0 * stop[a + 1:b].sum()
        assert plans.leg_in_vehicle_s[i] == pytest.approx(exp)


def test_existing_json_round_trip_keeps_stops(bloomington, tmp_path):
    net, k = _west(bloomington)
    p = tmp_path / "existing.json"
    net.save_routes_json(p)
    data = json.loads(p.read_text())
    assert data[k]["nodes"] == bloomington.ids(bloomington.existing_routes[k].stops)
    back = load_routes_json(p, bloomington, check=False)
    assert [r.nodes for r in back.routes] == [r.nodes for r in net.routes]
    assert [r.stops for r in back.routes] == [r.stops for r in net.routes]


def test_bloomington_sim_never_uses_a_non_stop(bloomington):
    net, _ = _west(bloomington)
    res, sc, st = evaluate(bloomington, net, alpha=1.0, mode="fast", seed=0, record=True,
                           return_state=True)
    stop = sc.routes.stop
    ev = st.bus_event_log
    assert len(ev)
    assert stop[sc.routes.off[ev["route"]] + ev["pos"]].all()
    log = st.boardings()
    assert len(log["pos"])
    assert stop[sc.routes.off[log["route"]] + log["pos"]].all()


# ---- a tiny hand-built city: route A drives 0-1-2-3-4 but does not stop at 2 -----------------
def _tiny():
    """Line 0-1-2-3-4 plus node 5 joined to 1 and 2 (all links 600 m at 10 m/s = 60 s).
    A = 0-1-2-3-4 not stopping at 2; B = 1-5-2 (no link shared with A, so no bus queues)."""
    from transitnet.data.city import City

    ends = np.array([[0, 1], [1, 2], [2, 3], [3, 4], [1, 5], [2, 5]])
    dem = np.zeros((6, 6))
    for (o, d), v in {(0, 4): 120.0, (1, 2): 80.0, (2, 1): 60.0, (0, 2): 40.0}.items():
        dem[o, d] = v
    xy = np.array([[0, 0], [600, 0], [1200, 0], [1800, 0], [2400, 0], [900, 520]], dtype=float)
    city = City(name="tiny", node_ids=[str(i) for i in range(6)], xy=xy, link_ends=ends,
                link_length=np.full(6, 600.0), link_speed=np.full(6, 10.0), demand=dem)
    a = Route((0, 1, 2, 3, 4), "A", stops=(True, True, False, True, True))
    b = Route((1, 5, 2), "B")
    return city, RouteNetwork(city, [a, b])


CFG = dict(link_times="free", f_min=6, f_max=6, horizon_s=4000.0, demand_start_s=300.0,
           demand_end_s=3000.0)


def _check_tiny(city, net, st, sc):
    ev = st.bus_event_log
    route, pos = ev["route"], ev["pos"]
    assert len(ev) and not np.any((route == 0) & (pos == 2))
    log = st.boardings()
    assert not np.any((log["route"] == 0) & (log["pos"] == 2))
    # nobody alights route A at node 2: no plan leg of A ends (or starts) there
    a_legs = sc.plans.leg_route == 0
    assert not np.any(sc.plans.leg_alight_stop[a_legs] == 2)
    assert not np.any(sc.plans.leg_board_stop[a_legs] == 2)
    # buses of A do not dwell at 2: stop 1 -> stop 3 is two 60 s links, no dwell between
    a = ev[route == 0]
    for bus in np.unique(a["bus"]):
        e = a[a["bus"] == bus]
        for x, y in zip(e[:-1], e[1:]):
            one_to_three = {int(x["pos"]), int(y["pos"])} == {1, 3}
            if x["kind"] == BOARD and y["kind"] == ALIGHT and one_to_three:
                assert y["t"] - x["t"] == pytest.approx(120.0)
    done = st.p_state == COMPLETED
    dest = st.leg_alight[st.p_last_leg - 1]
    orig = st.leg_board[st.p_first_leg]
    one = done & (st.p_nboard == 1)
    # 0 -> 4 on A: 4 links + dwell at stops 1 and 3 only
    sel = one & (orig == 0) & (dest == 4)
    assert sel.sum() > 20
    assert np.allclose(st.p_ivt[sel], 4 * 60.0 + 2 * 60.0)
    # 1 -> 2 and 2 -> 1 can only ride B (A does not stop at 2): 2 links + dwell at 5
    for o, d in ((1, 2), (2, 1)):
        sel = one & (orig == o) & (dest == d)
        assert sel.sum() > 10
        assert np.allclose(st.p_ivt[sel], 180.0)
        assert np.all(st.leg_board[st.p_first_leg[sel]] == o)
    # 0 -> 2 transfers from A to B at 1 (never alights A at 2)
    sel = done & (orig == 0) & (dest == 2)
    assert sel.sum() > 5 and np.all(st.p_nboard[sel] == 2)


def test_tiny_plans_skip_the_non_stop():
    city, net = _tiny()
    plans = plan_paths(city, net)
    a = plans.leg_route == 0
    assert not np.any(plans.leg_board_stop[a] == 2) and not np.any(plans.leg_alight_stop[a] == 2)
    assert net.route_times(60.0)[0] == pytest.approx(240.0 + 3 * 60.0)
    assert net.nodes_covered == 6 and net.routes[0].n_stops == 4
    assert net.edges_used == 6


def test_tiny_fast_no_boarding_or_dwell_at_non_stop():
    city, net = _tiny()
    res, sc, st = evaluate(city, net, alpha=1.0, mode="fast", seed=0,
                           config=SimConfig(**CFG), record=True, return_state=True)
    assert sc.fleet.cycle_s[0] == pytest.approx(2 * (240.0 + 180.0))
    _check_tiny(city, net, st, sc)


@pytest.mark.parametrize("engine", ["python", "cpp"])
def test_tiny_uxsim_no_boarding_or_dwell_at_non_stop(engine):
    city, net = _tiny()
    fast = evaluate(city, net, alpha=1.0, mode="fast", seed=0, config=SimConfig(**CFG),
                    record=True, return_state=True)
    ux = evaluate(city, net, alpha=1.0, mode="uxsim", seed=0,
                  config=SimConfig(**CFG, uxsim_engine=engine), record=True, return_state=True)
    _check_tiny(city, net, ux[2], ux[1])
    a, b = fast[2].bus_event_log, ux[2].bus_event_log
    assert a.shape == b.shape and np.array_equal(events_in_time_order(a), events_in_time_order(b))
