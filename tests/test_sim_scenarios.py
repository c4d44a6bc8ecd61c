"""Hand-checked simulation scenarios: known headway, a transfer, a capacity-bound route."""

from __future__ import annotations

import numpy as np
import pytest

from sim_helpers import events_in_time_order, line_city
from transitnet.network import RouteNetwork
from transitnet.sim import SimConfig, evaluate
from transitnet.sim.transit import BOARD, COMPLETED

FREE = dict(link_times="free")


def _run(city, routes, *, alpha=1.0, mode="fast", seed=0, **cfg):
    net = RouteNetwork(city, routes)
    return evaluate(city, net, alpha=alpha, mode=mode, seed=seed, config=SimConfig(**{**FREE, **cfg}),
                    record=True, return_state=True)


def test_one_route_known_headway_fast():
    # 4 stops, 60 s links: cycle = 2 × (180 + 180) = 720 s; f = 10/h -> 2 buses, headway 360 s
    city = line_city(4, demand={(0, 3): 200.0})
    res, sc, st = _run(city, [(0, 1, 2, 3)], f_min=10, f_max=10)
    assert list(sc.freq) == [10] and list(sc.fleet.vehicles) == [2]
    assert res.fleet_size == 2
    # departures from stop 0 every 360 s
    ev = st.bus_event_log
    dep0 = np.sort(ev["t"][(ev["kind"] == BOARD) & (ev["pos"] == 0)])
    assert np.allclose(np.diff(dep0), 360.0)
    done = st.p_state == COMPLETED
    assert done.sum() > 300
    # exact in-vehicle time: 3 links of 60 s + 2 intermediate dwells of 60 s
    assert np.allclose(st.p_ivt[done], 300.0)
    # Poisson arrivals, periodic departures: mean wait = headway / 2
    assert abs(st.p_wait[done].mean() - 180.0) < 15.0
    assert res.transfer_rate_frac == 0.0
    assert res.service_rate_frac == pytest.approx(1.0)
    assert res.max_load <= 40


@pytest.mark.parametrize("engine", ["python", "cpp"])
def test_one_route_uxsim_matches_fast_exactly(engine):
    """No cars, no congestion: the UXsim buses run exactly the fast mode's timetable."""
    city = line_city(4, demand={(0, 3): 200.0, (3, 1): 50.0})
    fast, _, st_f = _run(city, [(0, 1, 2, 3)], f_min=10, f_max=10, horizon_s=4000.0,
                         demand_start_s=300.0, demand_end_s=3000.0)
    ux, _, st_u = _run(city, [(0, 1, 2, 3)], mode="uxsim", f_min=10, f_max=10, horizon_s=4000.0,
                       demand_start_s=300.0, demand_end_s=3000.0, uxsim_engine=engine)
    a, b = st_f.bus_event_log, st_u.bus_event_log
    assert a.shape == b.shape
    assert np.array_equal(events_in_time_order(a), events_in_time_order(b))
    assert np.array_equal(st_f.p_wait, st_u.p_wait) and np.array_equal(st_f.p_ivt, st_u.p_ivt)
    done = st_u.p_state == COMPLETED
    assert np.allclose(st_u.p_ivt[done & (st_u.p_nboard == 1)], np.where(
        sc_pairs_dest(st_u, city)[done & (st_u.p_nboard == 1)] == 3, 300.0, 180.0))
    assert ux.wait_time_s == fast.wait_time_s


def sc_pairs_dest(st, city):
    """Alight stop of each passenger's last leg."""
    return st.leg_alight[st.p_last_leg - 1]


def test_transfer_scenario():
    # 0-1-2 on route A, 2-3-4 on route B: every trip 0 -> 4 transfers at 2
    city = line_city(5, demand={(0, 4): 100.0})
    res, sc, st = _run(city, [(0, 1, 2), (2, 3, 4)], f_min=6, f_max=6)
    plans = sc.plans
    q = int(np.flatnonzero((plans.pairs[:, 0] == 0) & (plans.pairs[:, 1] == 4))[0])
    assert plans.pair_n_legs[q] == 2
    done = st.p_state == COMPLETED
    assert done.sum() > 100
    assert np.all(st.p_nboard[done] == 2)
    assert res.transfer_rate_frac == 1.0
    # in-vehicle: (60 + 60 + 60) on each route
    assert np.allclose(st.p_ivt[done], 360.0)
    # waiting includes the transfer wait: at least the first wait, at most two headways
    heads = sc.fleet.cycle_s / sc.fleet.vehicles
    assert np.all(st.p_wait[done] <= heads.sum() + 1e-6)
    # passengers waiting at H after a transfer count as boarded (docs/model.md §13)
    mid = (st.p_state == 1) & (st.p_nboard == 1)
    assert res.boarded == int((st.p_nboard > 0).sum())
    assert res.boarded >= res.completed + res.ongoing + int(mid.sum())


def test_capacity_bound_leaves_passengers_behind():
    # one bus (cycle 720 s) of 40 seats for 2000 trips/h: most are left behind
    city = line_city(4, demand={(0, 3): 2000.0})
    res, sc, st = _run(city, [(0, 1, 2, 3)], f_min=1, f_max=1)
    assert list(sc.fleet.vehicles) == [1]
    assert res.max_load == 40
    log = st.boardings()
    assert np.all(log["load_after"] <= 40)
    # each departure from stop 0 during the demand window fills the bus
    dep = log["t"][log["pos"] == 0]
    t_dep, counts = np.unique(dep, return_counts=True)
    busy = (t_dep > 2500) & (t_dep < 8500)
    assert np.all(counts[busy] == 40)
    assert res.generated > 3500 and res.waiting > 0.8 * res.generated
    # some passengers watched full buses leave: waited more than one headway and still boarded
    boarded = st.p_nboard > 0
    assert np.any(st.p_wait[boarded] > 720.0)
    assert res.service_rate_frac < 0.15


@pytest.mark.parametrize("alpha", [0.3, 1.0])
def test_metrics_follow_spec_section_4(alpha):
    """Each metric recomputed from the passengers' own times by the definitions of docs/model.md §13, on a
    scenario with completed, on-board, waiting and never-connected passengers."""
    # 0-1-2-3 served; 4 is joined by road only (4->0 trips go by car); a full bus leaves people
    city = line_city(5, demand={(0, 3): 900.0, (3, 0): 100.0, (3, 1): 50.0, (4, 0): 300.0})
    res, sc, st = _run(city, [(0, 1, 2, 3)], alpha=alpha, f_min=1, f_max=1,
                       demand_end_s=10_000.0)  # demand until H: some are on board at the end
    H = sc.config.horizon_s
    n = st.n_passengers
    comp, on, wait = (st.p_state == s for s in (COMPLETED, 2, 1))
    assert comp.any() and on.any() and wait.any()
    boarded = st.p_nboard > 0
    # modal split: only connected pairs ride, α of them
    assert res.trips_total == sc.trips.n and n == int(sc.bus.sum())
    assert not np.any(sc.bus & (sc.trips.origin == 4))
    conn = sc.trips.origin != 4
    assert n == int((conn & (sc.trips.u_mode < alpha)).sum())
    assert res.service_rate_frac == pytest.approx(boarded.sum() / n)
    assert res.demand_served_frac == pytest.approx(boarded.sum() / (alpha * sc.trips.n))
    # a passenger still waiting for a first bus has waited since generation, until H
    never = wait & ~boarded
    assert np.allclose(st.p_wait[never], H - st.p_t[never])
    assert res.wait_time_s == pytest.approx(st.p_wait.sum() / n)
    served = comp | on
    assert res.travel_time_s == pytest.approx((st.p_wait + st.p_ivt)[served].mean())
    assert res.transfer_rate_frac == 0.0
    assert res.route_efficiency == pytest.approx(comp.sum() / (3 * 0.6))
    assert res.bus_utilization_frac == pytest.approx(
        st.p_ivt.sum() / (sc.config.capacity * sc.fleet.n_buses * H))
    assert res.fleet_size == sc.fleet.n_buses == 1
