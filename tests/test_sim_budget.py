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
    args = BASE + ["--designers", "random_walk,genetic,learned,learned_best_of_n,mcts,"
                   "learned_genetic",
                   "--sim-budget", "40", "--policy", str(policy), "--out", str(out)]
    res = runner.invoke(app, args)
    assert res.exit_code == 0, res.output
    rows = _rows(out)
    used = {(r["designer"], r["seed"]): int(r["simulations"]) for r in rows}
    assert len(used) == 12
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
    assert "mcts_config" not in fp  # mcts at its defaults: a folder from before resumes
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
    other = runner.invoke(app, args[:-6] + ["--sim-budget", "50", "--policy", str(policy),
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
    (["--designers", "genetic", "--sim-budget", "20"], "below the genetic population of 24"),
])
def test_bad_budgets_are_one_line(policy, tmp_path, data_dir, extra, message):
    out = tmp_path / "bad"
    pol = ["--policy", str(policy)] if "learned_best_of_n" in " ".join(extra) else []
    res = runner.invoke(app, BASE + extra + pol + ["--out", str(out)])
    assert res.exit_code == 2, res.output
    assert message in res.output
    assert not (out / "results.csv").exists()


def test_learned_genetic_seeds_with_the_policy_and_rebuilds_routes(policy, city_named):
    from dataclasses import replace

    from transitnet.designers import DesignConfig, design
    from transitnet.designers.base import GAConfig, LearnedGAConfig
    from transitnet.designers.learned import learned_genetic_design

    city = city_named("mandl")
    cfg = DesignConfig(init="random", alpha=1.0, policy=str(policy), progress=False,
                       ga=GAConfig(time_budget_s=float("inf"), max_evaluations=60),
                       learned_ga=LearnedGAConfig(policy_networks=4, rebuild_rate=0.5))
    net, info = learned_genetic_design(city, cfg, 3)
    assert info["simulations"] <= 60 and info["policy_rebuilds"] > 0
    assert "policy" in info["seed_fitness"]  # the policy's networks were in the first population
    # elitism: never below the best of the policy's networks in the first population
    assert info["r_final"] >= info["seed_fitness"]["policy"] - 1e-9
    net.validate(None)
    again = design("learned_genetic", city, cfg, 3)
    assert [r.nodes for r in again.routes] == [r.nodes for r in net.routes]  # seeded
    # the plain GA is unchanged by the operator's existence (same seed, same design)
    plain = [r.nodes for r in design("genetic", city, replace(cfg, policy=None), 3).routes]
    assert plain == [r.nodes for r in design("genetic", city, replace(cfg, policy=None), 3).routes]


def test_a_partial_network_is_completed_by_the_environment(city_named):
    import numpy as np

    from transitnet.env.design_env import RouteDesignEnv
    from transitnet.network.coverage import CoverageTracker

    city = city_named("mandl")
    env = RouteDesignEnv(city, init="random", simulate=False)
    full, _ = env.reset(seed=1)
    while not env.builder.done:
        env.step(int(np.flatnonzero(env.builder.mask())[0]))
    routes = env.routes
    obs, _ = env.reset(seed=2, options={"routes": routes[:-1]})
    assert env.routes == routes[:-1] and len(env.current_route) == 1
    want = CoverageTracker(city, routes[:-1])
    assert env.psi == pytest.approx(want.value)  # the built routes count in Ψ
    while not env.builder.done:
        env.step(int(np.flatnonzero(env.builder.mask())[0]))
    assert env.routes[:-1] == routes[:-1] and len(env.routes) == len(routes)
    with pytest.raises(Exception, match="fewer than"):
        env.reset(seed=0, options={"routes": routes})
    with pytest.raises(Exception, match="reset"):  # a refused reset leaves no half episode
        env.step(0)
    with pytest.raises(Exception):
        env.reset(seed=0, options={"routes": [(0, 14)]})  # not a road path


def test_several_budgets_draw_the_anytime_curve(policy, tmp_path, data_dir):
    """`--sim-budget 32 60`: the searching designers once per budget in sim_budget_<N>/, the
    others once in without_budget/, and anytime.csv/.md/.png over all of them; a rerun
    resumes (nothing designed again)."""
    out = tmp_path / "any"
    args = BASE + ["--designers", "random_walk,genetic,learned_best_of_n", "--policy",
                   str(policy), "--sim-budget", "32", "60", "--out", str(out)]
    res = runner.invoke(app, args)
    assert res.exit_code == 0, res.output
    for sub, designers in (("sim_budget_32", {"genetic", "learned_best_of_n"}),
                           ("sim_budget_60", {"genetic", "learned_best_of_n"}),
                           ("without_budget", {"random_walk"})):
        rows = _rows(out / sub)
        assert {r["designer"] for r in rows} == designers and len(rows) == 2 * len(designers)
    with open(out / "anytime.csv", newline="") as fh:
        every = list(csv.DictReader(fh))
    assert len(every) == 10
    for r in every:
        if r["designer"] == "random_walk":
            assert r["sim_budget"] == ""
        else:
            assert int(r["simulations"]) <= int(r["sim_budget"])
    assert {int(r["simulations"]) for r in every if r["designer"] == "learned_best_of_n"} \
        == {30, 60}  # ⌊32 / 6⌋ · 6 and ⌊60 / 6⌋ · 6
    md = (out / "anytime.md").read_text()
    assert "| Genetic | 32 | 2 |" in md and "| Genetic | 60 | 2 |" in md
    assert "| Random walk | — | 2 |" in md
    assert (out / "anytime.png").stat().st_size > 10_000
    stamps = {p: p.stat().st_mtime_ns for p in out.rglob("designs/*.json")}
    again = runner.invoke(app, args)
    assert again.exit_code == 0, again.output
    assert {p: p.stat().st_mtime_ns for p in out.rglob("designs/*.json")} == stamps
    # a plain experiment's folder is not an anytime curve's, and the reverse
    bad = runner.invoke(app, BASE + ["--designers", "genetic", "--sim-budget", "30",
                                     "--out", str(out)])
    assert bad.exit_code == 2 and "anytime curve" in bad.output
    for extra, message in ((["--sim-budget", "30", "60", "--fleet-budget", "8", "9"],
                            "not both"),
                           (["--sim-budget", "30", "x"], "is not a whole number"),
                           (["--sim-budget", "10", "60"], "below the genetic population")):
        bad = runner.invoke(app, BASE + ["--designers", "genetic"] + extra
                            + ["--out", str(tmp_path / "bad")])
        assert bad.exit_code == 2 and message in bad.output, (extra, bad.output)
        assert not (tmp_path / "bad").exists()


def test_the_tree_search_settings_are_part_of_the_fingerprint(policy, tmp_path, data_dir):
    out = tmp_path / "m"
    args = BASE + ["--designers", "mcts", "--designs", "1", "--policy", str(policy),
                   "--sim-budget", "12"]
    res = runner.invoke(app, args + ["--mcts-start-draws", "2", "--out", str(out)])
    assert res.exit_code == 0, res.output
    fp = json.loads((out / "experiment.json").read_text())
    assert fp["mcts_config"]["start_draws"] == 2 and "max_evaluations" not in fp["mcts_config"]
    info = json.loads(next((out / "design_info").glob("mcts__*.json")).read_text())
    assert info["simulations"] <= 12
    other = runner.invoke(app, args + ["--out", str(out)])  # D = 1 now: another experiment
    assert other.exit_code == 2 and "start_draws" in other.output, other.output
    bad = runner.invoke(app, BASE + ["--designers", "genetic", "--sim-budget", "30",
                                     "--mcts-start-draws", "3", "--out", str(tmp_path / "b")])
    assert bad.exit_code == 2 and "no mcts in --designers" in bad.output
    assert not (tmp_path / "b").exists()


def test_a_folder_that_recorded_every_tree_search_setting_resumes(policy, tmp_path, data_dir):
    """Folders written before the mcts settings were recorded only where they differ from the
    defaults hold every setting: at the defaults they resume; a setting that differs is still
    refused."""
    from dataclasses import asdict

    from transitnet.designers.base import MCTSConfig

    out = tmp_path / "m"
    args = BASE + ["--designers", "mcts", "--designs", "1", "--policy", str(policy),
                   "--sim-budget", "12", "--out", str(out)]
    assert runner.invoke(app, args).exit_code == 0
    meta = out / "experiment.json"
    fp = json.loads(meta.read_text())
    assert "mcts_config" not in fp
    full = {k: v for k, v in asdict(MCTSConfig()).items() if k != "max_evaluations"}
    meta.write_text(json.dumps({**fp, "mcts_config": full}))  # the older record
    again = runner.invoke(app, args)
    assert again.exit_code == 0, again.output
    assert "0 design(s) to run, 1 already in" in " ".join(again.output.split())
    meta.write_text(json.dumps({**fp, "mcts_config": {**full, "c_puct": 2.5}}))
    other = runner.invoke(app, args)
    assert other.exit_code == 2 and "c_puct" in other.output, other.output


def test_a_frontier_at_a_simulation_budget_runs_and_resumes(tmp_path, data_dir):
    """`--sim-budget N --fleet-budget B1 B2` with the real network: its real-world-only run
    (budget_existing) is not refused for a budget it does not use, and a rerun resumes (the
    pre-checks fingerprint the sub-experiments with their budget applied, as they were run)."""
    out = tmp_path / "fr"
    args = ["experiment", "--city", "bloomington", "--alpha", "1.0", "--init", "random",
            "--designs", "1", "--designers", "real_world,genetic", "--eval-mode", "fast",
            "--no-maps", "--sim-budget", "30", "--fleet-budget", "20", "30", "--out", str(out)]
    res = runner.invoke(app, args)
    assert res.exit_code == 0, res.output
    assert {r["designer"] for r in _rows(out / "budget_existing")} == {"real_world"}
    assert [int(r["simulations"]) for r in _rows(out / "budget_20")
            if r["designer"] == "genetic"] == [30]
    stamps = {p: p.stat().st_mtime_ns for p in out.rglob("designs/*.json")}
    again = runner.invoke(app, args)
    assert again.exit_code == 0, again.output
    assert {p: p.stat().st_mtime_ns for p in out.rglob("designs/*.json")} == stamps
