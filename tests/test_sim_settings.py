"""Every result carries its settings; cars reported as simulated only when they were; the trip
limit stops a run before it allocates; jam density reaches UXsim; caches keyed by content."""

from __future__ import annotations

import json
from importlib import import_module

import numpy as np
import pytest

from sim_helpers import line_city
from transitnet.errors import TransitnetError
from transitnet.network import RouteNetwork
from transitnet.sim import SimConfig, evaluate
from transitnet.sim import linktable
from transitnet.sim.config import SimConfigError
from transitnet.sim.passengers import (DemandTooLargeError, car_platoons, expected_trips,
                                       generate_trips)
from transitnet.sim.uxworld import build_world

# the module (the name transitnet.sim.evaluate is the function)
passengers_module = import_module("transitnet.sim.passengers")
SHORT = dict(horizon_s=3000.0, demand_start_s=300.0, demand_end_s=2500.0)


def _line(demand=None):
    city = line_city(4, demand=demand or {(0, 3): 120.0, (3, 0): 60.0})
    return city, RouteNetwork(city, [(0, 1, 2, 3)])


# ---- the settings used are part of every result ----------------------------------------------
def test_result_json_carries_the_config_used():
    city, net = _line()
    cfg = SimConfig(link_times="free", fast_bus_queueing=False, fast_uxsim_steps=False,
                    dwell_s=30.0, **SHORT)
    out = evaluate(city, net, alpha=1.0, mode="fast", config=cfg).to_json()
    assert out["config"] == cfg.to_json()
    s = out["config"]
    assert (s["link_times"], s["fast_bus_queueing"], s["fast_uxsim_steps"], s["dwell_s"]) == \
        ("free", False, False, 30.0)
    assert {"uxsim_engine", "uxsim_cars", "max_trips", "link_table_cars"} <= set(s)
    assert json.loads(json.dumps(out))["config"] == s  # plain JSON


@pytest.mark.parametrize("engine", ["python", "cpp"])
def test_uxsim_without_cars_reports_no_simulated_cars(engine):
    city, net = _line({(0, 3): 120.0, (3, 0): 60.0, (1, 2): 200.0})
    cfg = SimConfig(uxsim_cars=False, uxsim_engine=engine, **SHORT)
    res = evaluate(city, net, alpha=0.5, mode="uxsim", config=cfg)
    assert res.cars["intended"] > 0
    assert res.cars["simulated"] == 0 and res.cars["platoons"] == 0
    assert res.cars["cars_simulated"] is False
    assert res.to_json()["config"]["uxsim_cars"] is False
    with_cars = evaluate(city, net, alpha=0.5, mode="uxsim",
                         config=SimConfig(uxsim_engine=engine, **SHORT))
    assert with_cars.cars["cars_simulated"] is True and with_cars.cars["simulated"] > 0
    assert with_cars.cars["intended"] == res.cars["intended"]


def test_fast_mode_reports_cars_not_simulated():
    city, net = _line({(0, 3): 120.0, (1, 2): 200.0})
    res = evaluate(city, net, alpha=0.5, mode="fast", config=SimConfig(link_times="free", **SHORT))
    assert res.cars["intended"] > 0 and res.cars["simulated"] == 0
    assert res.cars["cars_simulated"] is False


def test_car_platoons_match_the_intended_car_trips_in_expectation(bloomington):
    """Spec §3: the cars simulated match the intended car trips within 5 % in expectation.
    Each of N car trips becomes a platoon of Δn cars with probability 1/Δn, so the simulated
    count Δn × Binomial(N, 1/Δn) has mean N and standard deviation
    Δn·sqrt(N/Δn·(1 − 1/Δn)).
    Over S seeds the mean relative error has sd s = that / (N·sqrt(S)); it must be within 4 s
    of 0 (a failure of a right implementation is a 1-in-15,000 event), and 4 s is far below
    the promised 5 %."""
    cfg = SimConfig()
    rel = []
    for seed in range(12):
        trips = generate_trips(bloomington, seed, cfg)
        car = trips.u_mode >= 0.3
        p = car_platoons(trips, car, cfg.delta_n)
        assert p.intended_cars == int(car.sum())
        rel.append(p.simulated_cars / p.intended_cars - 1.0)
    n, dn = p.intended_cars, cfg.delta_n
    sd_one = dn * np.sqrt(n / dn * (1 - 1 / dn)) / n
    tol = 4 * sd_one / np.sqrt(len(rel))
    assert tol < 0.05
    assert abs(np.mean(rel)) <= tol
    # and each run on its own stays within the promised 5 % (here > 2.8 sd)
    assert np.max(np.abs(rel)) <= 0.05


# ---- the trip limit ---------------------------------------------------------------------------
@pytest.mark.parametrize("volume", [1e9, 1e300, np.inf])
def test_huge_demand_is_refused_before_allocating(volume):
    """(Were the check after the generation, 1e9 trips/h would try to allocate ~2e9 trips:
    the test would run out of memory rather than fail politely.)"""
    city, net = _line({(0, 3): volume})
    with pytest.raises(DemandTooLargeError) as e:
        evaluate(city, net, alpha=1.0, mode="fast", config=SimConfig(link_times="free"))
    msg = str(e.value)
    assert "SimConfig.max_trips" in msg and "5,000,000" in msg and "line4" in msg
    assert isinstance(e.value, TransitnetError)
    with pytest.raises(DemandTooLargeError):
        generate_trips(city, 0, SimConfig())  # the generator itself refuses too


def test_trip_limit_is_a_setting():
    city, net = _line({(0, 3): 360.0})  # 360 trips/h × 2200 s = 220 trips expected
    cfg = dict(link_times="free", **SHORT)
    assert expected_trips(city, SimConfig(**cfg)) == pytest.approx(220.0)
    with pytest.raises(DemandTooLargeError, match="220 trips"):
        evaluate(city, net, alpha=1.0, config=SimConfig(max_trips=200, **cfg))
    assert evaluate(city, net, alpha=1.0, config=SimConfig(max_trips=300, **cfg)).generated > 0
    with pytest.raises(SimConfigError, match="max_trips"):
        SimConfig(max_trips=0)


# ---- jam density --------------------------------------------------------------------------
@pytest.mark.parametrize("cpp", [False, True])
def test_jam_density_reaches_the_uxsim_links(cpp):
    city = line_city(3)
    for jam in (0.2, 0.1):
        W = build_world(city, SimConfig(jam_density=jam), cpp=cpp, seed=0)
        for name in ("0", "1", "2", "3"):  # both directions of both links
            assert W.get_link(name).jam_density == pytest.approx(jam)
            assert W.get_link(name).kappa == pytest.approx(jam)


# ---- caches keyed by content ------------------------------------------------------------------
def test_tripled_demand_of_the_same_city_object_triples_the_passengers():
    """Issue 8's bar: after `city.demand *= 3` the next evaluation of the same object generates
    the tripled passengers — exactly what a fresh city with that demand generates."""
    cfg = SimConfig(link_times="free", **SHORT)
    city, net = _line({(0, 3): 120.0, (3, 0): 60.0, (1, 3): 30.0})
    before = evaluate(city, net, alpha=1.0, config=cfg)
    city.demand *= 3
    after = evaluate(city, RouteNetwork(city, [(0, 1, 2, 3)]), alpha=1.0, config=cfg)
    fresh_city, fresh_net = _line({(0, 3): 360.0, (3, 0): 180.0, (1, 3): 90.0})
    fresh = evaluate(fresh_city, fresh_net, alpha=1.0, config=cfg)
    a, b = after.to_json(), fresh.to_json()
    a.pop("elapsed_s"), b.pop("elapsed_s")
    assert a == b
    assert 2.5 < after.generated / before.generated < 3.5
    # the derived demand views follow the change too
    assert city.od_volume.sum() == pytest.approx(fresh_city.od_volume.sum())


def test_content_key_follows_the_content():
    a, _ = _line()
    b, _ = _line()
    assert a.content_key() == b.content_key()  # same content, two objects
    k = a.content_key()
    a.demand[0, 3] += 1.0
    assert a.content_key() != k
    a.demand[0, 3] -= 1.0
    assert a.content_key() == k
    c = line_city(4, link_m=700.0, demand={(0, 3): 120.0, (3, 0): 60.0})
    assert c.content_key() != k


def test_trips_cache_is_bounded():
    cfg = SimConfig(**SHORT)
    city, _ = _line()
    for seed in range(passengers_module._TRIPS_CACHE_MAX + 5):
        passengers_module.trips_for(city, seed, cfg)
    assert len(passengers_module._TRIPS_CACHE) == passengers_module._TRIPS_CACHE_MAX
    # the most recent entries are the ones kept
    key = (city.content_key(), passengers_module._TRIPS_CACHE_MAX + 4, 300.0, 2500.0)
    assert key in passengers_module._TRIPS_CACHE


def test_link_table_memory_cache_is_bounded(tmp_path, monkeypatch):
    monkeypatch.setenv("TRANSITNET_CACHE", str(tmp_path))
    city, _ = _line({(0, 3): 300.0, (3, 0): 300.0})
    cfg = SimConfig(**SHORT)
    for seed in range(linktable._MEM_MAX + 3):
        table, _ = linktable.car_link_table(city, 0.3, seed, cfg)
        assert table.shape[0] == 2 * city.n_links
    assert len(linktable._MEM) == linktable._MEM_MAX


def test_link_table_cars_existing_adds_the_unconnected_pairs(bloomington):
    """At α = 1.0 the default table has no cars; "existing" carries the trips of the pairs the
    city's own routes leave unconnected (5,391 car trips on Bloomington, seed 0)."""
    cfg = SimConfig(link_table_cars="existing")
    p = linktable.car_only_platoons(bloomington, 1.0, 0, cfg)
    assert p.intended_cars == 5391
    assert linktable.car_only_platoons(bloomington, 1.0, 0, SimConfig()).intended_cars == 0
    assert linktable._key(bloomington, 1.0, 0, cfg) != linktable._key(bloomington, 1.0, 0,
                                                                         SimConfig())


def test_summary_table_says_when_cars_were_not_simulated():
    from transitnet.sim.metrics import summary_table_rows

    city, net = _line({(0, 3): 120.0, (1, 2): 200.0})
    cells = {}
    for mode, cars in (("fast", True), ("uxsim", False), ("uxsim", True)):
        res = evaluate(city, net, alpha=0.5, mode=mode,
                       config=SimConfig(uxsim_cars=cars, link_times="free", **SHORT))
        cells[mode, cars] = dict(summary_table_rows(res))["cars (intended / simulated)"]
    assert cells["fast", True].endswith("not simulated (fast mode)")
    assert cells["uxsim", False].endswith("not simulated (uxsim_cars off)")
    assert "not simulated" not in cells["uxsim", True]


def test_uxsim_runs_leave_matplotlibs_settings_alone():
    """UXsim's analyzer sets matplotlib's global font family (made with the C++ World, or at
    the Python engine's first step); transitnet undoes it, so a figure drawn after a UXsim run
    looks like one drawn before (an experiment's maps were in another font when UXsim had run
    first in their process, and differed between backends)."""
    import matplotlib

    from transitnet.sim.uxworld import cpp_available

    city = line_city(4)
    net = RouteNetwork(city, [[0, 1, 2, 3]])
    before = dict(matplotlib.rcParams)
    for engine in ("python", "cpp") if cpp_available() else ("python",):
        build_world(city, SimConfig(), cpp=engine == "cpp", seed=0)
        evaluate(city, net, alpha=0.3, mode="uxsim", seed=0,
                 config=SimConfig(uxsim_engine=engine, horizon_s=1200.0,
                                   demand_start_s=0.0, demand_end_s=600.0))
        assert dict(matplotlib.rcParams) == before, engine
