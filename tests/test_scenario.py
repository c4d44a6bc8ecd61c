"""One rule for a scenario (α ∈ (0, 1], seed ≥ 0 whole, mode fast|uxsim, engine python|cpp),
enforced with the same message by every entry point that makes a scenario."""

from __future__ import annotations

import re

import pytest
from env_helpers import hand_city

from transitnet.designers import DesignConfig, design
from transitnet.env import RouteDesignEnv
from transitnet.errors import TransitnetError
from transitnet.network import RouteNetwork, max_load_frequencies
from transitnet.sim import SimConfig, evaluate
from transitnet.sim.scenario import validate_scenario

CITY = hand_city(2, 3)
NET = RouteNetwork(CITY, [(1, 0, 3), (1, 2, 5)])

BAD = [  # (alpha, seed, mode, engine), the message
    ((0.0, 0, "fast", "python"), r"alpha must lie in \(0, 1\]"),  # nobody rides, σ undefined
    ((-0.1, 0, "fast", "python"), r"alpha must lie in \(0, 1\]"),
    ((1.5, 0, "fast", "python"), r"alpha must lie in \(0, 1\]"),
    ((float("nan"), 0, "fast", "python"), r"alpha must lie in \(0, 1\]"),
    ((0.3, -1, "fast", "python"), r"seed must be a whole number in 0\.\.2\^63-1"),
    ((0.3, 1.5, "fast", "python"), r"seed must be a whole number in 0\.\.2\^63-1"),
    ((0.3, 0, "warp", "python"), "mode must be one of fast, uxsim"),
    ((0.3, 0, "fast", "gpu"), "engine must be one of python, cpp"),
]


def _evaluate(alpha, seed, mode, engine):
    return evaluate(CITY, NET, alpha=alpha, seed=seed, mode=mode,
                    config=SimConfig(link_times="free", horizon_s=3000.0, demand_start_s=0.0,
                                     demand_end_s=2500.0, uxsim_engine=engine))


def _env(alpha, seed, mode, engine):
    return RouteDesignEnv(CITY, alpha=alpha, sim_seed=seed, sim_mode=mode,
                          sim_config=SimConfig(uxsim_engine=engine))


def _design(alpha, seed, mode, engine):
    return design("random_walk", CITY, DesignConfig(alpha=alpha, sim_mode=mode,
                                                    sim_config=SimConfig(uxsim_engine=engine)),
                  seed=seed)


ENTRY_POINTS = {"validate_scenario": validate_scenario, "evaluate": _evaluate,
                "RouteDesignEnv": _env, "design": _design}


@pytest.mark.parametrize("entry", ENTRY_POINTS)
@pytest.mark.parametrize("scenario, message", BAD)
def test_every_entry_point_rejects_the_same_scenarios(entry, scenario, message):
    if entry != "validate_scenario" and scenario[3] == "gpu":
        message = "uxsim_engine must be one of python, cpp"  # SimConfig holds the engine
    with pytest.raises(ValueError, match=message) as exc:
        ENTRY_POINTS[entry](*scenario)
    assert isinstance(exc.value, TransitnetError)  # the CLI reports it in one line


@pytest.mark.parametrize("alpha", [0.0, -0.5, 1.0001])
def test_frequencies_use_the_same_alpha_rule(alpha):
    with pytest.raises(ValueError, match=r"alpha must lie in \(0, 1\]"):
        max_load_frequencies(CITY, NET, alpha)


@pytest.mark.parametrize("entry", ENTRY_POINTS)
@pytest.mark.parametrize("alpha, seed", [(1.0, 0), (1e-6, 2**40)])
def test_every_entry_point_accepts_the_edges(entry, alpha, seed):
    ENTRY_POINTS[entry](alpha, seed, "fast", "python")


def test_validate_scenario_normalises():
    import numpy as np

    assert validate_scenario(1, np.int64(3), "uxsim", "cpp") == (1.0, 3, "uxsim", "cpp")
    assert type(validate_scenario(0.5, np.int64(3))[1]) is int
