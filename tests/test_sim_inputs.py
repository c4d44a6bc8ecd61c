"""Bad input to the simulator is a clear error, never a crash, a hang or silently wrong metrics."""

from __future__ import annotations

import pytest

from sim_helpers import line_city
from transitnet.errors import RouteError, TransitnetError
from transitnet.network import RouteNetwork
from transitnet.sim import SimConfig, evaluate

CITY = line_city(4, demand={(0, 3): 200.0, (3, 0): 100.0})
FREE = SimConfig(link_times="free", horizon_s=3000.0, demand_start_s=300.0, demand_end_s=2500.0)


@pytest.mark.parametrize("mode", ["fast", "uxsim"])
@pytest.mark.parametrize("routes, message", [
    ([(0,)], "at least 2 nodes"),  # crashed the fast mover (segmentation fault)
    ([(0, 1, 2, 3), (2,)], "at least 2 nodes"),
    ([(0, 1, 0)], "appears more than once"),
    ([(0, 1, 9)], "not a node"),  # IndexError deep in numpy
])
def test_evaluate_rejects_invalid_routes(routes, message, mode):
    with pytest.raises(RouteError, match=message):
        evaluate(CITY, RouteNetwork(CITY, routes), alpha=1.0, mode=mode, config=FREE)


@pytest.mark.parametrize("kw, field", [
    (dict(horizon_s=3000.0, demand_start_s=300.0, demand_end_s=5000.0), "demand_end_s"),
    (dict(demand_start_s=5000.0, demand_end_s=1000.0), "demand_start_s"),
    (dict(demand_start_s=-1.0), "demand_start_s"),
    (dict(horizon_s=0.0, demand_start_s=0.0, demand_end_s=0.0), "horizon_s"),
    (dict(capacity=0), "capacity"),
    (dict(capacity=2.5), "capacity"),
    (dict(dwell_s=-60.0), "dwell_s"),  # the fast mover never terminated
    (dict(transfer_penalty_s=-1.0), "transfer_penalty_s"),
    (dict(delta_n=0), "delta_n"),  # fast mode: every passenger silently left waiting
    (dict(jam_density=0.0), "jam_density"),
    (dict(reaction_time_s=0.0), "reaction_time_s"),
    (dict(load_factor=0.0), "load_factor"),
    (dict(f_min=0), "f_min"),
    (dict(f_min=5, f_max=4), "f_max"),
    (dict(link_times="bogus"), "link_times"),  # UXsim mode ignored it
    (dict(table_bin_s=0.0), "table_bin_s"),
    (dict(fast_queue_gap_s=-1.0), "fast_queue_gap_s"),
    (dict(uxsim_engine="gpu"), "uxsim_engine"),
])
def test_config_rejects_bad_values(kw, field):
    with pytest.raises(ValueError, match=field) as exc:
        SimConfig(**kw)
    assert isinstance(exc.value, TransitnetError)


def test_config_accepts_the_edges_of_the_valid_range():
    SimConfig(demand_start_s=0.0, demand_end_s=10_000.0)  # window = the whole horizon
    SimConfig(dwell_s=0.0, transfer_penalty_s=0.0, f_min=30, f_max=30, capacity=1, delta_n=1)
    SimConfig(uxsim_random_seed=3, uxsim_engine="cpp", link_times="free")


@pytest.mark.parametrize("mode", ["fast", "uxsim"])
def test_demand_window_up_to_the_horizon_conserves_passengers(mode):
    cfg = SimConfig(link_times="free", horizon_s=3000.0, demand_start_s=0.0, demand_end_s=3000.0)
    res = evaluate(CITY, RouteNetwork(CITY, [(0, 1, 2, 3)]), alpha=1.0, mode=mode, config=cfg)
    assert res.generated > 0
    assert res.completed + res.ongoing + res.waiting == res.generated
