"""Numbers that are legal for Python but hostile for a run (issue 17 §2–§4): seeds beyond 64
bits, counts and budgets past their stated maxima, α values that print alike, the seeds that
training and evaluation use, and the PPO ratio before the first step."""

from __future__ import annotations

import csv
import json

import pytest
import torch
from typer.testing import CliRunner

from transitnet.cli import app
from transitnet.errors import TransitnetError
from transitnet.data.limits import SEED_LIMIT
from transitnet.sim.scenario import (TRAINING_SEED_BASE, training_seed_clash,
                                     validate_evaluation_seed, validate_seed)

runner = CliRunner()
HUGE = "9" * 5000  # past Python's 4,300-digit int-to-string limit


def _one_error(res) -> str:
    lines = [ln for ln in res.output.splitlines() if ln.strip()]
    assert res.exit_code == 2, res.output
    assert len(lines) == 1 and lines[0].startswith("error:"), res.output
    assert "Traceback" not in res.output
    return lines[0]


# ----- seeds: one range, checked by the one scenario rule -----------------------------------
@pytest.mark.parametrize("seed", [-1, SEED_LIMIT, SEED_LIMIT + 1, 10 ** 5000, 1.5, True, "3"],
                         ids=["-1", "2^63", "2^63+1", "10^5000", "1.5", "True", "str"])
def test_seed_rule(seed):
    with pytest.raises(TransitnetError) as info:
        validate_seed(seed)
    assert "0..2^63-1" in str(info.value)
    assert len(str(info.value)) < 200  # a 5,000-digit number is described, not spelled out


def test_seed_rule_accepts_the_ends():
    assert validate_seed(0) == 0 and validate_seed(SEED_LIMIT - 1) == SEED_LIMIT - 1
    assert validate_evaluation_seed(TRAINING_SEED_BASE - 1) == TRAINING_SEED_BASE - 1
    with pytest.raises(TransitnetError, match="reserved for training"):
        validate_evaluation_seed(TRAINING_SEED_BASE)


SIMULATE = ["simulate", "--city", "bloomington", "--routes", "existing", "--alpha", "0.3",
            "--mode", "fast"]


@pytest.mark.parametrize("args,option", [
    (SIMULATE + ["--seed", str(2 ** 63)], "--seed"),
    (SIMULATE + ["--seed", str(2 ** 62)], "--seed"),  # the training range
    (SIMULATE + ["--mode", "uxsim", "--seed", str(2 ** 64)], "--seed"),
    (["map", "--city", "bloomington", "--routes", "existing", "--seed", str(2 ** 63),
      "--out", "MAP"], "--seed"),
    (["design", "--policy", "bloomington-a0.3-random", "--city", "bloomington", "--alpha",
      "0.3", "--init", "random", "--sim-seed", str(2 ** 63), "--out", "R"], "--sim-seed"),
    (["design", "--policy", "bloomington-a0.3-random", "--city", "bloomington", "--alpha",
      "0.3", "--init", "random", "--seed", str(2 ** 63), "--out", "R"], "--seed"),
    (["experiment", "--city", "bloomington", "--designers", "random_walk", "--sim-seed",
      str(2 ** 63), "--out", "EXP"], "--sim-seed"),
    (["train", "--city", "mandl", "--alpha", "1.0", "--init", "random", "--seed",
      str(2 ** 63), "--out", "RUN"], "--seed"),
])
def test_big_seeds_are_one_line_and_write_nothing(args, option, tmp_path, data_dir):
    args = [str(tmp_path / a) if a in ("MAP", "R", "EXP", "RUN") else a for a in args]
    line = _one_error(runner.invoke(app, args))
    assert option in line
    assert not any(tmp_path.iterdir())  # no design, map, folder or run left behind


@pytest.mark.parametrize("args", [
    SIMULATE + ["--seed", HUGE],
    SIMULATE + ["--fleet-budget", HUGE],
    ["experiment", "--city", "bloomington", "--designs", HUGE, "--out", "EXP"],
    ["experiment", "--city", "bloomington", "--fleet-budget", HUGE, "--out", "EXP"],
    ["experiment", "--city", "bloomington", "--sim-seed", "1", HUGE, "--out", "EXP"],
], ids=["simulate-seed", "simulate-budget", "designs", "experiment-budget", "sim-seeds"])
def test_thousands_of_digits_are_one_line(args, tmp_path, data_dir):
    args = [str(tmp_path / a) if a == "EXP" else a for a in args]
    line = _one_error(runner.invoke(app, args))
    assert len(line) < 400
    assert not any(tmp_path.iterdir())


# ----- every count and budget has a stated maximum, checked before anything starts ----------
EXP = ["experiment", "--city", "bloomington", "--eval-mode", "fast", "--no-maps"]


@pytest.mark.parametrize("args,message", [
    (EXP + ["--designers", "genetic", "--ga-seconds", "1e300"], "--ga-seconds must be in (0, 604,800]"),
    (EXP + ["--designers", "genetic", "--ga-evaluations", str(10 ** 12)], "--ga-evaluations must be in 1..100,000,000"),
    (EXP + ["--designs", "1000000"], "--designs must be in 1..1,000"),
    (EXP + ["--jobs", "100000"], "--jobs must be in 1..256"),
    (EXP + ["--designers", "learned_best_of_n", "--learned-samples", str(10 ** 9)],
     "--learned-samples must be in 1..100,000"),
    (EXP + ["--designers", "learned", "--train-episodes", str(10 ** 9), "--policies", "POL"],
     "--train-episodes must be in 1..10,000,000"),
    (EXP + ["--fleet-budget", str(10 ** 12)], "--fleet-budget must be a whole number of vehicles in 1..1,000,000"),
])
def test_experiment_counts_have_a_maximum(args, message, tmp_path, data_dir):
    out = tmp_path / "exp"
    args = [str(tmp_path / "pol") if a == "POL" else a for a in args]
    line = _one_error(runner.invoke(app, args + ["--out", str(out)]))
    assert message in line
    assert not out.exists()


TRAIN = ["train", "--city", "mandl", "--alpha", "1.0", "--init", "random"]


@pytest.mark.parametrize("args,message", [
    (TRAIN + ["--envs", "100000"], "--envs must be in 1..1,024"),
    (TRAIN + ["--episodes", str(10 ** 12)], "--episodes must be in 1..10,000,000"),
    (TRAIN + ["--update-epochs", str(10 ** 6)], "--update-epochs must be in 1..1,000"),
    (TRAIN + ["--envs", "8", "--rollout-steps", str(1 << 30)], "--rollout-steps must be in"),
])
def test_train_counts_have_a_maximum(args, message, tmp_path, data_dir):
    out = tmp_path / "run"
    line = _one_error(runner.invoke(app, args + ["--out", str(out)]))
    assert message in line
    assert not out.exists()


def test_rollout_buffers_are_bounded_before_allocation(data_dir):
    """A batch shape within every count's maximum can still need too much memory together."""
    from transitnet.learn.ppo import PPOConfig, _check_rollout_memory
    from transitnet.data import load_city

    city = load_city("bloomington")
    cfg = PPOConfig(city="bloomington", n_envs=8, rollout_steps=1 << 20, minibatch_size=64)
    with pytest.raises(TransitnetError, match="GiB of rollout buffers"):
        _check_rollout_memory(cfg, city.n_nodes)
    _check_rollout_memory(PPOConfig(city="bloomington", n_envs=8, rollout_steps=1024,
                                    minibatch_size=64), city.n_nodes)


@pytest.mark.parametrize("args,message", [
    (["--seeds", "1000000"], "--seeds must be in 1..1,000"),
    (["--budget-s", "1e300"], "--budget-s must be in (0, 604,800]"),
    (["--budget-evals", str(10 ** 12)], "--budget-evals must be in 1..100,000,000"),
    (["--budget-s", "5", "--population", str(10 ** 9)], "--population must be in 2..100,000"),
])
def test_benchmark_counts_have_a_maximum(args, message, tmp_path, data_dir):
    out = tmp_path / "bench"
    line = _one_error(runner.invoke(app, ["benchmark", "--instances", "mandl", *args,
                                          "--out", str(out)]))
    assert message in line
    assert not out.exists()


def test_design_samples_have_a_maximum(tmp_path, data_dir):
    line = _one_error(runner.invoke(app, [
        "design", "--policy", "bloomington-a0.3-random", "--city", "bloomington", "--alpha",
        "0.3", "--init", "random", "--samples", str(10 ** 9), "--out", str(tmp_path / "r.json")]))
    assert "--samples must be in 1..100,000" in line


@pytest.mark.parametrize("overrides,message", [
    ({"channels": [10 ** 6, 10 ** 6, 10 ** 6]}, "channels must be in 1..4,096"),
    ({"heads": [1000, 1, 1]}, "heads must be in 1..64"),
    ({"actor_hidden": [4096] * 64}, "weights, more than"),
    ({"channels": [32] * 100, "heads": [1] * 100, "attn_dropout": [0.0] * 100,
      "block_dropout": [0.0] * 100}, "entries must be in 0..64"),
    ({"proj_channels": 10 ** 9}, "proj_channels must be in 1..4,096"),
])
def test_a_policy_file_claiming_huge_sizes_is_refused_before_allocation(overrides, message,
                                                                       tmp_path):
    """The model config inside a policy file is checked before any weight exists."""
    from transitnet.learn.model import ModelConfig
    from transitnet.learn.policy_file import FORMAT, VERSION, load_policy

    cfg = {**ModelConfig.named("default").to_dict(), **overrides}
    payload = {"format": FORMAT, "version": VERSION, "model_config": json.dumps(cfg),
               "meta": json.dumps({}), "state_dict": {}}
    path = tmp_path / "policy.pt"
    torch.save(payload, path)
    with pytest.raises(TransitnetError) as info:
        load_policy(path)
    assert message in str(info.value) and str(path) in str(info.value)


# ----- α keys at full precision -------------------------------------------------------------
def test_alphas_that_print_alike_are_different_rows(tmp_path, data_dir):
    out = tmp_path / "exp"
    args = ["experiment", "--city", "sioux_falls", "--alpha", "0.3", "0.3000001", "--init",
            "random", "--designers", "random_walk", "--designs", "1", "--eval-mode", "fast",
            "--link-times", "free", "--no-maps", "--out", str(out)]
    res = runner.invoke(app, args)
    assert res.exit_code == 0, res.output
    with open(out / "results.csv", newline="") as fh:
        rows = list(csv.DictReader(fh))
    assert sorted(r["alpha"] for r in rows) == ["0.3", "0.3000001"]
    assert len({r["design_sha256"] for r in rows}) >= 1
    designs = sorted(p.name for p in (out / "designs").iterdir())
    assert designs == ["random_walk__random__a0.3000001__s0.json", "random_walk__random__a0.3__s0.json"]
    again = runner.invoke(app, args)  # both rows are found on resume, nothing recomputed
    assert again.exit_code == 0, again.output
    assert "0 design(s) to run" in again.output or "nothing to do" in again.output.lower() \
        or "2 already" in again.output


# ----- training and evaluation seeds are disjoint ---------------------------------------------
def test_training_uses_the_reserved_range():
    from transitnet.learn.ppo import PPOConfig

    assert PPOConfig().sim_seed == TRAINING_SEED_BASE
    for s in range(0, 5):  # no evaluation seed a user can give reaches it
        assert training_seed_clash({"ppo": {"sim_seed": PPOConfig().sim_seed}}, [s]) == []


def test_train_records_its_simulation_seed(tmp_path, data_dir):
    out = tmp_path / "run"
    res = runner.invoke(app, TRAIN + ["--episodes", "2", "--envs", "2", "--out", str(out)])
    assert res.exit_code == 0, res.output
    cfg = json.loads((out / "config.json").read_text())
    assert cfg["run"]["ppo"]["sim_seed"] == TRAINING_SEED_BASE


def test_shipped_policies_warn_at_their_training_seed(tmp_path, data_dir):
    """The shipped policies were trained at simulation seed 0: evaluating there is flagged."""
    base = ["design", "--policy", "bloomington-a0.3-random", "--city", "bloomington", "--alpha",
            "0.3", "--init", "random"]
    res = runner.invoke(app, base + ["--sim-seed", "0", "--out", str(tmp_path / "a.json")])
    assert res.exit_code == 0, res.output
    assert "warning" in res.output and "trained on" in res.output
    res = runner.invoke(app, base + ["--sim-seed", "1", "--out", str(tmp_path / "b.json")])
    assert res.exit_code == 0, res.output
    assert "trained on" not in res.output


def test_experiment_warns_about_a_training_seed(data_dir):
    from transitnet.experiments.learned import training_seed_warnings
    from transitnet.learn.shipped import shipped_policy

    path = shipped_policy("bloomington", 0.3, "random")
    plan = {(0.3, "random"): (path, False)}
    assert len(training_seed_warnings(plan, [0, 1])) == 1
    assert "seed 0" in training_seed_warnings(plan, [0, 1])[0]
    assert training_seed_warnings(plan, [1, 2, 3]) == []


# ----- PPO: the ratio is exactly 1 before any gradient step ---------------------------------
@pytest.mark.parametrize("model", ["default", "paper"])
def test_ppo_ratio_is_one_before_the_first_step(model, tmp_path, monkeypatch, data_dir):
    import transitnet.learn.ppo as ppo

    seen = []
    real = ppo.ppo_losses

    def spy(*args, **kwargs):
        out = real(*args, **kwargs)
        seen.append(out[4].detach().clone())
        return out

    monkeypatch.setattr(ppo, "ppo_losses", spy)
    cfg = ppo.PPOConfig(city="mandl", alpha=1.0, init="random", episodes=1, model=model,
                        n_envs=2, rollout_steps=16, minibatch_size=16, update_epochs=2)
    ppo.train(cfg, out_dir=tmp_path / "run", stop_after_updates=1)
    assert seen, "no PPO minibatch was computed"
    first = seen[0]  # the first minibatch of the first epoch: no optimiser step yet
    assert torch.equal(first, torch.ones_like(first)), (first - 1).abs().max()
    # and the later minibatches did move the policy
    assert any(not torch.equal(r, torch.ones_like(r)) for r in seen[1:])
