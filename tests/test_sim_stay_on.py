"""A passenger whose next leg is served by the bus they are on stays on board (docs/model.md §9): no
alight-and-reboard of the same bus, no transfer counted, the seat kept."""

from __future__ import annotations

import numpy as np
import pytest

from sim_helpers import line_city
from transitnet.data.city import City
from transitnet.network import RouteNetwork
from transitnet.sim import SimConfig, evaluate
from transitnet.sim.metrics import passenger_metrics
from transitnet.sim.transit import ALIGHT, BOARD, COMPLETED, WAITING, RouteArrays, TransitState


def _events(rows):
    t, kind, bus, route, d, pos = (np.array(c) for c in zip(*rows))
    return t.astype(float), kind, bus, route, d, pos


def test_same_bus_serves_both_legs_hand_events():
    """Line 0-1-2-3 (60 s links, 60 s dwell), route A = 0-1-2-3, one bus of capacity 1.
    P (generated at t = 0) plans 0->1 then 1->3; Q waits at 1 for 1->3 since t = 10.
    The bus serves P's second leg, so P stays on: one boarding, no wait at 1, in-vehicle time
    3 links + 2 dwells = 300 s, arrival at 300; Q (first in the queue at 1) does not get P's
    seat. (The old alight-and-reboard gave P a 60 s "wait" at 1 behind Q and lost the seat.)"""
    routes = RouteArrays.from_lists([[0, 1, 2, 3]])
    # legs: P: (0->1), (1->3); Q: (1->3)
    leg_board, leg_alight = [0, 1, 1], [1, 3, 3]
    st = TransitState(4, routes, 1, t_gen=[0.0, 10.0], first_leg=[0, 2], n_legs=[2, 1],
                      leg_board=leg_board, leg_alight=leg_alight, capacity=1, record=True)
    st.process(*_events([(0.0, BOARD, 0, 0, 0, 0), (60.0, ALIGHT, 0, 0, 0, 1),
                         (120.0, BOARD, 0, 0, 0, 1), (180.0, ALIGHT, 0, 0, 0, 2),
                         (240.0, BOARD, 0, 0, 0, 2), (300.0, ALIGHT, 0, 0, 0, 3)]))
    st.finish(400.0)
    assert st.p_state.tolist() == [COMPLETED, WAITING]
    assert st.p_nboard.tolist() == [1, 0]
    assert st.p_done[0] == 300.0
    assert st.p_wait[0] == 0.0 and st.p_ivt[0] == 300.0
    assert st.p_wait[1] == 390.0  # Q never boarded: the only seat stayed taken
    assert st.n_stayed_on == 1 and st.n_boardings == 1
    m = passenger_metrics(st, alpha=1.0, trips_total=2, horizon=400.0, n_buses=1)
    assert m["transfer_rate_frac"] == 0.0


def test_stay_on_through_the_terminal_turn():
    """Route 0-1-2; the plan 0->2 then 2->1 (the way back). At the terminal 2 the bus turns
    and then serves 2->1: the passenger stays on through the terminal dwell — one boarding,
    no wait, in-vehicle 3 links + 2 dwells (at 1 and at the terminal) = 300 s."""
    routes = RouteArrays.from_lists([[0, 1, 2]])
    st = TransitState(3, routes, 1, t_gen=[0.0], first_leg=[0], n_legs=[2],
                      leg_board=[0, 2], leg_alight=[2, 1], capacity=5, record=True)
    st.process(*_events([(0.0, BOARD, 0, 0, 0, 0), (60.0, ALIGHT, 0, 0, 0, 1),
                         (120.0, BOARD, 0, 0, 0, 1), (180.0, ALIGHT, 0, 0, 0, 2),
                         (240.0, BOARD, 0, 0, 1, 2), (300.0, ALIGHT, 0, 0, 1, 1)]))
    st.finish(400.0)
    assert st.n_stayed_on == 1
    assert st.p_nboard[0] == 1 and st.p_state[0] == COMPLETED
    assert st.p_wait[0] == 0.0 and st.p_ivt[0] == 300.0 and st.p_done[0] == 300.0


def test_alight_when_the_bus_does_not_serve_the_next_leg():
    """Route 0-1-2-3; plan 0->1 then 1->0 (back): the bus goes on to 2, so the passenger gets
    off at 1 and waits (a real transfer, even if it is the same bus that comes back)."""
    routes = RouteArrays.from_lists([[0, 1, 2]])
    st = TransitState(3, routes, 1, t_gen=[0.0], first_leg=[0], n_legs=[2],
                      leg_board=[0, 1], leg_alight=[1, 0], capacity=5, record=True)
    st.process(*_events([(0.0, BOARD, 0, 0, 0, 0), (60.0, ALIGHT, 0, 0, 0, 1),
                         (120.0, BOARD, 0, 0, 0, 1), (180.0, ALIGHT, 0, 0, 0, 2),
                         (240.0, BOARD, 0, 0, 1, 2), (300.0, ALIGHT, 0, 0, 1, 1),
                         (360.0, BOARD, 0, 0, 1, 1), (420.0, ALIGHT, 0, 0, 1, 0)]))
    st.finish(500.0)
    assert st.n_stayed_on == 0
    assert st.p_nboard[0] == 2 and st.p_state[0] == COMPLETED
    assert st.p_wait[0] == 300.0 and st.p_ivt[0] == 120.0 and st.p_done[0] == 420.0


def _corridor_city():
    """Stops 0-1-2 on a line (600 m links, 60 s), and a detour 1-3-2 (3 km links, 300 s each).
    A = 0-1-3-2 (the detour), B = 1-2 (direct). With 2-minute headways (30 buses/h) the plan
    for 0 -> 2 is two legs, 0->1 on A then 1->2 on B (60 + 60 + 2 × 300 + 2 × 60 = 840 s
    against 780 + 300 + 60 = 1140 s for staying on A); but the first bus to reach 1 from 0 is
    an A bus, and A stops at 2 further on: its riders stay on it to 2."""
    ends = np.array([[0, 1], [1, 2], [1, 3], [3, 2]])
    dem = np.zeros((4, 4))
    dem[0, 2] = 100.0
    xy = np.array([[0.0, 0.0], [600.0, 0.0], [1200.0, 0.0], [900.0, 2900.0]])
    city = City(name="corridor", node_ids=["0", "1", "2", "3"], xy=xy, link_ends=ends,
                link_length=np.array([600.0, 600.0, 3000.0, 3000.0]),
                link_speed=np.full(4, 10.0), demand=dem)
    return city, RouteNetwork(city, [(0, 1, 3, 2), (1, 2)])


@pytest.mark.parametrize("mode", ["fast", "uxsim"])
def test_two_leg_plan_ridden_on_one_bus(mode):
    city, net = _corridor_city()
    cfg = SimConfig(link_times="free", fast_bus_queueing=False, f_min=30, f_max=30,
                    horizon_s=4000.0, demand_start_s=300.0, demand_end_s=3000.0)
    res, sc, st = evaluate(city, net, alpha=1.0, mode=mode, seed=0, config=cfg, record=True,
                           return_state=True)
    plans = sc.plans
    q = int(np.flatnonzero((plans.pairs[:, 0] == 0) & (plans.pairs[:, 1] == 2))[0])
    assert plans.pair_n_legs[q] == 2
    legs = plans.legs_of(q)
    assert [(g["board_stop"], g["alight_stop"], g["route"]) for g in legs] == [(0, 1, 0), (1, 2, 1)]
    done = st.p_state == COMPLETED
    assert done.sum() > 50
    # one vehicle each, the whole way on A: 60 + 300 + 300 s of links + dwells at 1 and 3
    assert np.all(st.p_nboard[done] == 1)
    assert np.allclose(st.p_ivt[done], 780.0)
    assert res.transfer_rate_frac == 0.0
    assert st.n_stayed_on >= done.sum()


@pytest.mark.parametrize("alpha", [0.3, 1.0])
def test_bloomington_nobody_reboards_the_bus_they_left(bloomington, alpha):
    """The existing network has corridors shared by several routes: the old alight-and-reboard
    happened there (358 of 19,330 boardings at α = 1.0); now those passengers stay on."""
    from test_sim_properties import assert_no_reboarding_of_the_same_bus

    res, sc, st = evaluate(bloomington, RouteNetwork.existing(bloomington), alpha=alpha,
                           mode="fast", seed=0, record=True, return_state=True)
    assert st.n_stayed_on > 0
    assert_no_reboarding_of_the_same_bus(sc, st)
