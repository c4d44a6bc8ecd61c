"""One simulation budget for every searching designer (issue 22): `experiment --sim-budget N`
binds genetic, learned_best_of_n and mcts; every row records the fast simulations its design
used, and none uses more than N."""

from __future__ import annotations

import csv
import json

import pytest
from typer.testing import CliRunner

from learned_policies import make_policy
from transitnet.cli import app

runner = CliRunner()
BASE = ["experiment", "--city", "mandl", "--alpha", "1.0", "--init", "random", "--designs", "2",
        "--eval-mode", "fast", "--no-maps"]


def _rows(out):
    with open(out / "results.csv", newline="") as fh:
        return list(csv.DictReader(fh))


@pytest.fixture(scope="module")
def policy(tmp_path_factory):
    return make_policy(tmp_path_factory.mktemp("pol") / "policy.pt", seed=6)


def test_every_searching_designer_obeys_one_budget(policy, tmp_path, data_dir):
    out = tmp_path / "exp"
    args = BASE + ["--designers", "random_walk,genetic,learned,learned_best_of_n,mcts",
                   "--sim-budget", "40", "--policy", str(policy), "--out", str(out)]
    res = runner.invoke(app, args)
    assert res.exit_code == 0, res.output
    rows = _rows(out)
    used = {(r["designer"], r["seed"]): int(r["simulations"]) for r in rows}
    assert len(used) == 10
    k = 6  # Mandl's routes
    for (designer, _), n in used.items():
        assert n <= 40, (designer, n)  # no row exceeds its budget
        if designer == "random_walk":
            assert n == 0
        elif designer == "learned":
            assert n == k  # one simulation per route end of its one episode
        elif designer == "learned_best_of_n":
            assert n == (40 // k) * k  # ⌊40 / 6⌋ = 6 networks × 6 route ends = 36
        else:
            assert n >= 1
    assert max(n for (d, _), n in used.items() if d == "genetic") == 40
    fp = json.loads((out / "experiment.json").read_text())
    assert fp["sim_budget"] == 40 and fp["ga_budget"]["evaluations"] == 40
    assert fp["learned"]["best_of_n_samples"] == 6
    info = json.loads(next((out / "design_info").glob("mcts__*s0.json")).read_text())
    assert info["simulations"] == used[("mcts", "0")]
    # a resume reads the counts back (the designs are not made again)
    stamps = {p: p.stat().st_mtime_ns for p in (out / "designs").iterdir()}
    (out / "results.csv").unlink()
    (out / "summary.md").unlink()
    again = runner.invoke(app, args)
    assert again.exit_code == 0, again.output
    assert {(r["designer"], r["seed"]): int(r["simulations"]) for r in _rows(out)} == used
    assert {p: p.stat().st_mtime_ns for p in (out / "designs").iterdir()} == stamps
    # another budget is another experiment
    other = runner.invoke(app, args[:-4] + ["--sim-budget", "50", "--policy", str(policy),
                                            "--out", str(out)])
    assert other.exit_code == 2 and "sim_budget" in other.output


@pytest.mark.parametrize("extra, message", [
    (["--designers", "genetic", "--sim-budget", "0"], "--sim-budget"),
    (["--designers", "genetic", "--sim-budget", "30", "--ga-evaluations", "30"],
     "not both"),
    (["--designers", "random_walk,learned_best_of_n", "--sim-budget", "30",
      "--learned-samples", "3"], "not both"),
    (["--designers", "random_walk", "--sim-budget", "30"], "no searching designer"),
    (["--designers", "learned_best_of_n", "--sim-budget", "5"], "below the 6 fast simulations"),
])
def test_bad_budgets_are_one_line(policy, tmp_path, data_dir, extra, message):
    out = tmp_path / "bad"
    pol = ["--policy", str(policy)] if "learned_best_of_n" in " ".join(extra) else []
    res = runner.invoke(app, BASE + extra + pol + ["--out", str(out)])
    assert res.exit_code == 2, res.output
    assert message in res.output
    assert not (out / "results.csv").exists()
