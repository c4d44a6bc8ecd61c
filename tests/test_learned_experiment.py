"""The learned designers in `transitnet experiment` (Mandl, fast mode, tiny policies made here):
rows, the summary's columns, the policy's SHA-256 in experiment.json, the resume refused when
the policy changes, --policies DIR, missing policies, training the missing ones."""

from __future__ import annotations

import csv
import json
import shutil

import pytest
from typer.testing import CliRunner

from learned_policies import make_policy
from transitnet.cli import app
from transitnet.learn.shipped import policy_sha256

runner = CliRunner()
BASE = ["experiment", "--city", "mandl", "--alpha", "0.3", "--init", "random", "--designs", "2",
        "--eval-mode", "fast", "--no-maps"]
LEARNED = ["--designers", "random_walk,learned,learned_best_of_n", "--learned-samples", "2"]


def _rows(out):
    with open(out / "results.csv", newline="") as fh:
        return list(csv.DictReader(fh))


@pytest.fixture(scope="module")
def run(tmp_path_factory, data_dir):
    """One experiment with both learned designers and one policy, run once."""
    tmp = tmp_path_factory.mktemp("learned_exp")
    policy = make_policy(tmp / "policy.pt", seed=4)
    out = tmp / "exp"
    res = runner.invoke(app, BASE + LEARNED + ["--policy", str(policy), "--out", str(out)])
    assert res.exit_code == 0, res.output
    return out, policy


def _copy(run, tmp_path):
    out, policy = run
    shutil.copytree(out, tmp_path / "exp")
    p = tmp_path / "policy.pt"
    shutil.copy(policy, p)
    return tmp_path / "exp", p


def test_rows_summary_and_fingerprint(run):
    out, policy = run
    rows = _rows(out)
    assert sorted((r["designer"], r["seed"]) for r in rows) == sorted(
        (d, s) for d in ("random_walk", "learned", "learned_best_of_n") for s in ("0", "1"))
    summary = (out / "summary.md").read_text()
    assert "| Learned | Learned best-of-2 |" in summary
    assert "N = 2 sampled networks" in summary and "12 fast simulations per design" in summary
    fp = json.loads((out / "experiment.json").read_text())["learned"]
    assert fp == {"policies": {"random a0.3": policy_sha256(policy)}, "best_of_n_samples": 2}
    assert all(float(r["reward"]) == float(r["reward"]) for r in rows)


def test_resume_with_the_same_policy_runs_nothing(run, tmp_path):
    out, policy = _copy(run, tmp_path)
    before = (out / "results.csv").read_bytes()
    res = runner.invoke(app, BASE + LEARNED + ["--policy", str(policy), "--out", str(out)])
    assert res.exit_code == 0, res.output
    assert "0 design(s) to run" in res.output
    assert (out / "results.csv").read_bytes() == before


def test_resume_with_another_policy_is_refused(run, tmp_path):
    """The same path with other weights, or another N: refused, naming what changed; the
    table is left as it was."""
    out, policy = _copy(run, tmp_path)
    before = (out / "results.csv").read_bytes()
    old_sha = policy_sha256(policy)
    make_policy(policy, seed=5)  # other weights at the same path
    res = runner.invoke(app, BASE + LEARNED + ["--policy", str(policy), "--out", str(out)])
    assert res.exit_code == 2
    assert "learned policy file of random a0.3" in res.output and old_sha[:8] in res.output
    shutil.copy(run[1], policy)
    res = runner.invoke(app, BASE + ["--designers", "learned,learned_best_of_n",
                                     "--learned-samples", "3", "--policy", str(policy),
                                     "--out", str(out)])
    assert res.exit_code == 2 and "learned best-of-N samples: 2 (there) → 3 (now)" in res.output
    assert (out / "results.csv").read_bytes() == before


def test_learned_columns_added_to_an_experiment_without_them(tmp_path, data_dir):
    out = tmp_path / "exp"
    res = runner.invoke(app, BASE + ["--designers", "random_walk", "--out", str(out)])
    assert res.exit_code == 0, res.output
    assert "learned" not in json.loads((out / "experiment.json").read_text())
    policy = make_policy(tmp_path / "p.pt", seed=6)
    res = runner.invoke(app, BASE + ["--designers", "random_walk,learned", "--policy",
                                     str(policy), "--out", str(out)])
    assert res.exit_code == 0, res.output
    assert "2 design(s) to run, 2 already" in res.output
    fp = json.loads((out / "experiment.json").read_text())
    assert fp["learned"] == {"policies": {"random a0.3": policy_sha256(policy)}}


def test_policies_dir_and_missing_policies(tmp_path, data_dir):
    runs = tmp_path / "runs"
    policy = make_policy(runs / "mandl-a0.3-random" / "policy.pt", seed=7)
    out = tmp_path / "exp"
    res = runner.invoke(app, BASE + ["--designers", "learned", "--policies", str(runs),
                                     "--out", str(out)])
    assert res.exit_code == 0, res.output
    fp = json.loads((out / "experiment.json").read_text())["learned"]
    assert fp["policies"] == {"random a0.3": policy_sha256(policy)}
    # α = 1.0 has no run in DIR and none is shipped for Mandl: refused before anything is made
    out2 = tmp_path / "exp2"
    res = runner.invoke(app, BASE[:4] + ["1.0"] + BASE[5:] + ["--designers", "learned",
                                                              "--policies", str(runs),
                                                              "--out", str(out2)])
    assert res.exit_code == 2 and "no mandl-a1.0-random/policy.pt" in res.output
    assert "--train-episodes" in res.output and not out2.exists()
    res = runner.invoke(app, BASE + ["--designers", "learned", "--out", str(out2)])
    assert res.exit_code == 2 and "no shipped policy mandl-a0.3-random" in res.output
    assert not out2.exists()


@pytest.mark.parametrize("args, message", [
    (["--designers", "learned_best_of_n"], "learned_best_of_n needs --learned-samples N"),
    (["--designers", "learned", "--learned-samples", "3"], "applies to the learned_best_of_n"),
    (["--designers", "random_walk", "--policy", "x.pt"], "no learned designer in --designers"),
    (["--designers", "learned", "--policy", "x.pt", "--policies", "d"], "not both"),
    (["--designers", "learned", "--policy", "x.pt", "--train-episodes", "3"],
     "--policy names one that exists"),
    (["--designers", "learned_best_of_n", "--learned-samples", "0"],
     "--learned-samples must be in 1..100,000, got 0"),
    (["--designers", "learned", "--policy", "nowhere/policy.pt"], "no such policy file"),
])
def test_bad_learned_options(tmp_path, data_dir, args, message):
    out = tmp_path / "exp"
    res = runner.invoke(app, BASE + args + ["--out", str(out)])
    assert res.exit_code == 2 and message in res.output, res.output
    assert not out.exists()


def test_missing_policy_is_trained_by_the_same_command(tmp_path, data_dir):
    """--train-episodes N trains the policy that is neither shipped nor in OUT/policies, then
    designs with it; the rerun finds it and runs nothing."""
    out = tmp_path / "exp"
    args = BASE + ["--designers", "learned", "--train-episodes", "4", "--out", str(out)]
    res = runner.invoke(app, args)
    assert res.exit_code == 0, res.output
    run_dir = out / "policies" / "mandl-a0.3-random"
    cfg = json.loads((run_dir / "config.json").read_text())
    assert cfg["run"]["ppo"]["episodes"] == 4 and "transitnet train --city mandl" in cfg["command"]
    fp = json.loads((out / "experiment.json").read_text())["learned"]
    assert fp["policies"] == {"random a0.3": policy_sha256(run_dir / "policy.pt")}
    assert len(_rows(out)) == 2
    res = runner.invoke(app, args)
    assert res.exit_code == 0 and "0 design(s) to run" in res.output


def test_parallel_jobs_design_the_same_networks(run, tmp_path):
    """--jobs 2 (forked workers, each loading the policy) gives the serial run's designs."""
    out, policy = run
    par = tmp_path / "par"
    res = runner.invoke(app, BASE + LEARNED + ["--policy", str(policy), "--jobs", "2",
                                               "--out", str(par)])
    assert res.exit_code == 0, res.output
    for d in ("learned", "learned_best_of_n"):
        for s in ("0", "1"):
            name = f"designs/{d}__random__a0.3__s{s}.json"
            assert (par / name).read_bytes() == (out / name).read_bytes()


def test_frontier_trains_each_missing_policy_once(tmp_path, data_dir):
    """Several fleet budgets share OUT/policies: one training per configuration, not per
    budget, and every budget's experiment.json records the same policy."""
    out = tmp_path / "frontier"
    res = runner.invoke(app, BASE + ["--designers", "learned", "--train-episodes", "2",
                                     "--fleet-budget", "20", "40", "--out", str(out)])
    assert res.exit_code == 0, res.output
    trained = sorted(p.relative_to(out).as_posix() for p in out.rglob("policy.pt"))
    assert trained == ["policies/mandl-a0.3-random/policy.pt"]
    sha = policy_sha256(out / trained[0])
    for b in ("20", "40"):
        fp = json.loads((out / f"budget_{b}" / "experiment.json").read_text())
        assert fp["learned"]["policies"] == {"random a0.3": sha}
