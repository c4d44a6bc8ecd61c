"""A travel-time standard in the design objective (issue 22, the real-fleet goal): R_final
loses `beta_travel_cap` per minute that the boarded riders' mean travel time (60 τ) lies above
`max_travel_time_min`; `experiment --max-travel-time MIN` sets it for every search and the
reward column, and rows say by how much each design missed it."""

from __future__ import annotations

import csv
import json

import pytest
from hypothesis import given, settings, strategies as st
from typer.testing import CliRunner

from transitnet.cli import app
from transitnet.env.reward import RewardConfig
from transitnet.errors import TransitnetError
from transitnet.experiments import ExperimentSettings
from transitnet.experiments.grid import check_reward

runner = CliRunner()
BASE = ["experiment", "--city", "mandl", "--alpha", "1.0", "--init", "random", "--designs", "1",
        "--eval-mode", "fast", "--sim-seed", "1", "--no-maps"]


def test_penalty_by_hand():
    # Ψ 0.5, σ 0.8, τ 0.6 (36 min), ω 0.1: 30·0.5 + 15·0.8 − 15·0.6 − 10·0.1 = 17
    assert RewardConfig().final(0.5, 0.8, 0.6, 0.1) == pytest.approx(17.0)
    capped = RewardConfig(max_travel_time_min=30.0)  # 6 min above: −5 × 6
    assert capped.travel_excess_min(0.6) == pytest.approx(6.0)
    assert capped.final(0.5, 0.8, 0.6, 0.1) == pytest.approx(-13.0)
    assert RewardConfig(max_travel_time_min=40.0).final(0.5, 0.8, 0.6, 0.1) == pytest.approx(17.0)
    steep = RewardConfig(max_travel_time_min=35.0, beta_travel_cap=2.0)
    assert steep.final(0.5, 0.8, 0.6, 0.1) == pytest.approx(15.0)
    assert RewardConfig().travel_excess_min(0.9) == 0.0  # no standard, no excess


@settings(max_examples=60, deadline=None)
@given(tau=st.floats(0, 1), cap=st.floats(1, 60))
def test_a_standard_only_ever_lowers_the_reward_and_only_above_it(tau, cap):
    plain = RewardConfig().final(0.6, 0.9, tau, 0.05)
    capped = RewardConfig(max_travel_time_min=cap).final(0.6, 0.9, tau, 0.05)
    if 60 * tau <= cap:
        assert capped == pytest.approx(plain)
    else:
        assert capped == pytest.approx(plain - 5.0 * (60 * tau - cap))


def test_records_without_a_standard_are_unchanged():
    # experiment.json / training configs written before the standard existed compare equal
    assert set(RewardConfig().to_dict()) == {f"beta{i}" for i in range(7)}
    d = RewardConfig(max_travel_time_min=32.0).to_dict()
    assert d["max_travel_time_min"] == 32.0 and d["beta_travel_cap"] == 5.0


@pytest.mark.parametrize("reward, needle", [
    (RewardConfig(max_travel_time_min=0.0), "(0, 60]"),
    (RewardConfig(max_travel_time_min=-3.0), "(0, 60]"),
    (RewardConfig(max_travel_time_min=75.0), "(0, 60]"),
    (RewardConfig(max_travel_time_min=float("nan")), "finite"),
    (RewardConfig(max_travel_time_min=float("inf")), "finite"),
    (RewardConfig(max_travel_time_min=30.0, beta_travel_cap=-1.0), "≥ 0"),
    (RewardConfig(beta3=float("nan")), "finite"),
])
def test_bad_standards_are_refused(reward, needle):
    with pytest.raises(TransitnetError) as e:
        check_reward(reward)
    assert needle in str(e.value)


@pytest.mark.parametrize("value", ["0", "-5", "61", "nan", "inf", "abc"])
def test_cli_refuses_a_bad_standard_in_one_line(tmp_path, data_dir, value):
    out = tmp_path / "exp"
    res = runner.invoke(app, BASE + ["--designers", "genetic", "--sim-budget", "24",
                                     "--max-travel-time", value, "--out", str(out)])
    assert res.exit_code == 2, res.output
    assert "Traceback" not in res.output
    assert not (out / "results.csv").exists()


def test_the_standard_reaches_the_searches_and_the_reward_column(tmp_path, data_dir):
    out = tmp_path / "exp"
    # Mandl's riders travel ~10–20 min: a 5-minute standard binds every design
    res = runner.invoke(app, BASE + ["--designers", "random_walk,genetic", "--sim-budget", "24",
                                     "--max-travel-time", "5", "--out", str(out)])
    assert res.exit_code == 0, res.output
    with open(out / "results.csv", newline="") as fh:
        rows = list(csv.DictReader(fh))
    assert len(rows) == 2
    for r in rows:
        tau = float(r["boarded_travel_time_min"]) / 60.0
        excess = float(r["travel_time_excess_min"])
        assert excess == pytest.approx(60.0 * tau - 5.0) and excess > 0
        plain = RewardConfig().final(float(r["psi"]), float(r["service_rate"]) / 100.0, tau,
                                     float(r["omega"]))
        assert float(r["reward"]) == pytest.approx(plain - 5.0 * excess)
    fp = json.loads((out / "experiment.json").read_text())
    assert fp["reward"]["max_travel_time_min"] == 5.0
    # another standard is another experiment: the resume refuses it, nothing is rewritten
    before = (out / "results.csv").read_bytes()
    res = runner.invoke(app, BASE + ["--designers", "random_walk,genetic", "--sim-budget", "24",
                                     "--max-travel-time", "6", "--out", str(out)])
    assert res.exit_code == 2 and "max_travel_time_min" in res.output, res.output
    assert (out / "results.csv").read_bytes() == before


def test_every_searching_designer_is_given_the_standard():
    from transitnet.experiments.grid import Job
    from transitnet.experiments.runner import design_config_for

    s = ExperimentSettings(city="mandl", alphas=(1.0,), inits=("random",), n_designs=1,
                           designers=("genetic",), reward=RewardConfig(max_travel_time_min=20.0))
    cfg = design_config_for(s, Job(designer="genetic", alpha=1.0, init="random", seed=0))
    assert cfg.reward.max_travel_time_min == 20.0
