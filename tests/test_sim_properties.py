"""Invariants of the simulation on small random cities and random valid networks, both modes."""

from __future__ import annotations

import numpy as np
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from sim_helpers import events_in_time_order, random_city
from transitnet.network import RouteNetwork, leg_candidates
from transitnet.sim import SimConfig, evaluate
from testnets import random_walk_routes
from transitnet.sim.transit import ALIGHT, BOARD, COMPLETED, NOT_YET, ON_BOARD, WAITING

SHORT = dict(horizon_s=3000.0, demand_start_s=300.0, demand_end_s=2500.0)


@st.composite
def scenarios(draw):
    seed = draw(st.integers(0, 10_000))
    n = draw(st.integers(4, 9))
    city = random_city(seed, n, draw(st.integers(0, 4)))
    k = draw(st.integers(1, 4))
    routes = random_walk_routes(city, seed, n_routes=k, max_nodes=draw(st.integers(2, 7)))
    alpha = draw(st.sampled_from([0.3, 0.7, 1.0]))
    capacity = draw(st.sampled_from([3, 10, 40]))
    return city, RouteNetwork(city, routes), alpha, capacity, seed


def _min_leg_ivt(city, net, dwell):
    """Free-flow in-vehicle time of the fastest route serving each (board, alight) stop pair."""
    c = leg_candidates(city, net, dwell)
    best = np.full((city.n_nodes, city.n_nodes), np.inf)
    np.minimum.at(best, (c.board_stop, c.alight_stop), c.in_vehicle_s)
    return best


def assert_no_reboarding_of_the_same_bus(sc, state):
    """Nobody alights and boards the same bus again at the same stop visit (docs/model.md §9: a
    passenger whose next leg the bus serves stays on). Two consecutive boardings of one
    passenger on bus b, at t1 and then at stop X at t2, are a phantom transfer unless b left
    X at least once in between (t1 < BOARD of b at X < t2): the passenger got off at the first
    visit of b to X after t1, so without such a departure they re-boarded at that very visit."""
    log = state.boardings()
    ev = state.bus_event_log
    r = sc.routes
    ev_node = r.nodes[r.off[ev["route"]] + ev["pos"]]
    order = np.lexsort((log["t"], log["passenger"]))
    p, bus, t = log["passenger"][order], log["bus"][order], log["t"][order]
    node = r.nodes[r.off[log["route"][order]] + log["pos"][order]]
    again = np.flatnonzero((p[1:] == p[:-1]) & (bus[1:] == bus[:-1]))
    for i in again:
        t1, t2, b, x = t[i], t[i + 1], bus[i], node[i + 1]
        left_x = (ev["bus"] == b) & (ev["kind"] == BOARD) & (ev_node == x) \
            & (ev["t"] > t1) & (ev["t"] < t2)
        assert left_x.any(), f"passenger {p[i]} re-boarded bus {b} at stop {x} at t={t2}"


def check_invariants(city, net, alpha, mode, cfg, seed):
    res, sc, state = evaluate(city, net, alpha=alpha, mode=mode, seed=seed, config=cfg,
                              record=True, return_state=True)
    # every generated passenger is completed, on board or waiting at H
    ps = state.p_state
    assert not np.any(ps == NOT_YET)
    assert res.generated == state.n_passengers == int(sc.bus.sum())
    assert res.completed + res.ongoing + res.waiting == res.generated
    assert res.completed == int((ps == COMPLETED).sum())
    assert res.ongoing == int((ps == ON_BOARD).sum()) and res.waiting == int((ps == WAITING).sum())
    # no bus ever over capacity
    log = state.boardings()
    assert res.max_load <= cfg.capacity
    assert np.all(log["load_after"] <= cfg.capacity)
    # nobody boards a bus that does not reach their alight stop in its direction
    r = sc.routes
    for p, k, d, pos, leg in zip(log["passenger"], log["route"], log["dir"], log["pos"], log["leg"]):
        nodes = list(r.route(int(k)))
        assert nodes[pos] == state.leg_board[leg]
        j = nodes.index(int(state.leg_alight[leg]))  # the route reaches the alight stop ...
        assert (j > pos) if d == 0 else (j < pos)  # ... downstream in its direction
        assert state.p_first_leg[p] <= leg < state.p_last_leg[p]
    # ... and the direction a boarding was labelled with is where the bus really goes: every bus
    # alternates BOARD(pos, d) -> ALIGHT(next stop in d, d) -> BOARD(same stop, d, reversed only
    # at the terminal), so the log's direction is the mover's, not just a label
    ev = state.bus_event_log
    for b in range(sc.fleet.n_buses):
        e = events_in_time_order(ev[ev["bus"] == b])
        n = len(r.route(int(sc.fleet.bus_route[b])))
        assert np.all(e["route"] == sc.fleet.bus_route[b])
        for x, y in zip(e[:-1], e[1:]):
            d, pos = int(x["dir"]), int(x["pos"])
            if x["kind"] == BOARD:  # BOARD -> ALIGHT at the next stop in direction d
                nxt = pos + (1 if d == 0 else -1)
                assert (y["kind"], y["dir"], y["pos"]) == (ALIGHT, d, nxt), (b, x, y)
            else:  # ALIGHT -> BOARD at the same stop, turning only at the terminal
                turn = (d == 0 and pos == n - 1) or (d == 1 and pos == 0)
                d_next = 1 - d if turn else d
                assert (y["kind"], y["pos"], y["dir"]) == (BOARD, pos, d_next), (b, x, y)
                assert y["t"] >= x["t"] + cfg.dwell_s - 1e-6  # the dwell
    assert_no_reboarding_of_the_same_bus(sc, state)
    # times are non-negative
    assert np.all(state.p_wait >= 0) and np.all(state.p_ivt >= 0)
    assert res.wait_time_s >= 0 and res.travel_time_s >= 0
    assert 0 <= res.bus_utilization_frac <= 1 and 0 <= res.service_rate_frac <= 1
    # travel time >= free-flow in-vehicle time of the plan's legs (fastest route per leg)
    best = _min_leg_ivt(city, net, cfg.dwell_s)
    done = np.flatnonzero(ps == COMPLETED)
    for p in done:
        legs = np.arange(state.p_first_leg[p], state.p_last_leg[p])
        ff = best[state.leg_board[legs], state.leg_alight[legs]].sum()
        assert state.p_wait[p] + state.p_ivt[p] >= ff - 1e-6
    # boardings are consistent with the counts
    assert res.boarded == int((state.p_nboard > 0).sum())
    assert log["passenger"].shape[0] == int(state.p_nboard.sum())
    return res


@settings(max_examples=40, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(scenarios(), st.sampled_from(["free", "uxsim"]))
def test_invariants_fast(sc, link_times):
    city, net, alpha, capacity, seed = sc
    cfg = SimConfig(capacity=capacity, link_times=link_times, **SHORT)
    res = check_invariants(city, net, alpha, "fast", cfg, seed)
    again = evaluate(city, net, alpha=alpha, mode="fast", seed=seed, config=cfg)
    a, b = res.to_json(), again.to_json()
    a.pop("elapsed_s"), b.pop("elapsed_s")
    assert a == b  # same seed -> identical result


@settings(max_examples=4, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(scenarios(), st.sampled_from(["python", "cpp"]))
def test_invariants_uxsim(sc, engine):
    city, net, alpha, capacity, seed = sc
    cfg = SimConfig(capacity=capacity, uxsim_engine=engine, **SHORT)
    res = check_invariants(city, net, alpha, "uxsim", cfg, seed)
    again = evaluate(city, net, alpha=alpha, mode="uxsim", seed=seed, config=cfg)
    a, b = res.to_json(), again.to_json()
    a.pop("elapsed_s"), b.pop("elapsed_s")
    assert a == b
    # (the promise that the cars simulated match the intended car trips within 5 % in
    # expectation is tested on its own: test_sim_settings.py::
    # test_car_platoons_match_the_intended_car_trips_in_expectation)


@st.composite
def multi_route_scenarios(draw):
    """Several overlapping routes on a small city: where plans switch between routes that
    share a corridor, so that one bus can serve two consecutive legs."""
    seed = draw(st.integers(0, 10_000))
    n = draw(st.integers(5, 10))
    city = random_city(seed, n, draw(st.integers(0, 5)))
    routes = random_walk_routes(city, seed, n_routes=draw(st.integers(2, 6)),
                                max_nodes=draw(st.integers(3, 8)))
    return city, RouteNetwork(city, routes), seed


@settings(max_examples=150, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(multi_route_scenarios())
def test_nobody_reboards_the_bus_they_left(sc):
    """Many small scenarios, fast mode only (cheap); without the stay-on rule a passenger
    re-boards the bus they left in a few % of them, so a return of the phantom transfers is
    found with high probability."""
    city, net, seed = sc
    cfg = SimConfig(capacity=10, link_times="free", **SHORT)
    _, scen, state = evaluate(city, net, alpha=1.0, mode="fast", seed=seed, config=cfg,
                              record=True, return_state=True)
    assert_no_reboarding_of_the_same_bus(scen, state)


def test_partial_networks_any_route_count(bloomington):
    """The design environment evaluates after each route: 1..K routes all work."""
    from testnets import random_walk_routes

    routes = random_walk_routes(bloomington, 3)
    prev = None
    for k in (1, 2, 5, 16):
        res = evaluate(bloomington, RouteNetwork(bloomington, routes[:k]), alpha=0.3, mode="fast")
        assert res.n_routes == k and res.fleet_size >= k
        assert res.completed + res.ongoing + res.waiting == res.generated
        if prev is not None:
            assert res.psi >= prev.psi - 1e-12
        prev = res
