"""`transitnet experiment`: files, columns, resumability (fast mode, tiny budget)."""

from __future__ import annotations

import csv
import json
import math

import pytest

from typer.testing import CliRunner

from transitnet.cli import app

runner = CliRunner()
ARGS = ["experiment", "--city", "bloomington", "--alpha", "0.3", "1.0", "--init",
        "transit_center", "random", "--designs", "1",
        "--designers", "real_world,random_walk,greedy_demand,greedy_shortest,genetic",
        "--eval-mode", "fast", "--ga-evaluations", "12", "--ga-seconds", "60"]


def _rows(path):
    with open(path, newline="") as fh:
        return list(csv.DictReader(fh))


@pytest.fixture(scope="module")
def experiment_run(tmp_path_factory, data_dir):
    """One small experiment, run once for the tests below (they copy it before changing it)."""
    out = tmp_path_factory.mktemp("exp") / "exp"
    res = runner.invoke(app, ARGS + ["--out", str(out)])
    assert res.exit_code == 0, res.output
    return out, _rows(out / "results.csv")


def _copy(run, tmp_path):
    import shutil

    out, rows = run
    dst = tmp_path / "exp"
    shutil.copytree(out, dst)
    return dst, rows


def test_experiment_writes_every_row_file_and_figure(experiment_run):
    out, rows = experiment_run
    # per α: real_world once + 4 designers × 2 inits × 1 seed
    assert len(rows) == 2 * (1 + 4 * 2 * 1)
    cols = list(rows[0])
    assert cols[:5] == ["designer", "alpha", "init", "seed", "reward"]
    for key in ("service_rate", "wait_time_min", "transfer_rate", "travel_time_min",
                "route_efficiency", "fleet_size", "bus_utilization", "demand_served", "psi",
                "omega", "passengers.generated", "passengers.completed", "passengers.ongoing",
                "passengers.waiting"):
        assert key in cols
    # the simulation settings live once in experiment.json, not in every row
    assert not [c for c in cols if c.startswith("config.")]
    keys = {(r["designer"], r["alpha"], r["init"], r["seed"]) for r in rows}
    assert ("real_world", "1.0", "existing", "0") in keys
    assert ("genetic", "0.3", "random", "0") in keys
    for r in rows:
        assert math.isfinite(float(r["reward"]))
        assert (out / "designs" / f"{r['designer']}__{r['init']}__a{r['alpha']}__s{r['seed']}.json").is_file()
    assert len(list((out / "maps").glob("*.png"))) == len(rows)
    assert (out / "bars.png").stat().st_size > 0
    summary = (out / "summary.md").read_text()
    assert "## Transit centre start" in summary and "## Random start" in summary
    assert "Service Rate (%)" in summary and "Genetic" in summary
    designs = json.loads((out / "designs" / "genetic__random__a0.3__s0.json").read_text())
    assert len(designs) == 16
    # every design evaluated with the same simulation seed and mode
    assert {(r["sim_seed"], r["eval_mode"]) for r in rows} == {("0", "fast")}


def test_experiment_reward_is_r_final_of_the_saved_design(experiment_run):
    """reward = R_final of the complete network, from the evaluation simulation (seed 0)."""
    from transitnet.env import terminal_reward
    from transitnet.env.design_env import resolve_city
    from transitnet.network.routes import load_routes_json

    out, rows = experiment_run
    city = resolve_city("bloomington")
    for name in ("genetic__random__a0.3__s0", "greedy_demand__transit_center__a1.0__s0"):
        net = load_routes_json(out / "designs" / f"{name}.json", city)
        net.validate(city.constraints)
        d, i, a, s = name.split("__")
        row = next(r for r in rows if (r["designer"], r["init"], "a" + r["alpha"],
                                       "s" + r["seed"]) == (d, i, a, s))
        want, _, _ = terminal_reward(city, net, alpha=float(a[1:]), mode="fast", seed=0)
        assert float(row["reward"]) == pytest.approx(want, rel=1e-9)


def test_experiment_resume_with_nothing_to_do_keeps_the_table(experiment_run, tmp_path):
    out, _ = _copy(experiment_run, tmp_path)
    before = (out / "results.csv").read_text()
    res = runner.invoke(app, ARGS + ["--out", str(out)])
    assert res.exit_code == 0, res.output
    assert "0 design(s) to run" in res.output
    assert (out / "results.csv").read_text() == before


def test_experiment_resume_adds_back_exactly_the_missing_rows(experiment_run, tmp_path):
    """Drop two rows (as if interrupted): a rerun adds exactly those back, reusing saved designs."""
    out, rows = _copy(experiment_run, tmp_path)
    lines = (out / "results.csv").read_text().splitlines(keepends=True)
    (out / "results.csv").write_text("".join(lines[:-2]))
    res = runner.invoke(app, ARGS + ["--out", str(out)])
    assert res.exit_code == 0, res.output
    assert "2 design(s) to run" in res.output
    again = _rows(out / "results.csv")
    assert len(again) == len(rows)
    by_key = {(r["designer"], r["alpha"], r["init"], r["seed"]): r["reward"] for r in again}
    for r in rows:
        assert float(by_key[(r["designer"], r["alpha"], r["init"], r["seed"])]) == \
            float(r["reward"])


def test_experiment_resume_with_other_settings_is_refused(experiment_run, tmp_path):
    out, _ = _copy(experiment_run, tmp_path)
    before = (out / "results.csv").read_text()
    # a different evaluation mode into the same folder is refused with one clear line
    res = runner.invoke(app, [a if a != "fast" else "uxsim" for a in ARGS] + ["--out", str(out)])
    assert res.exit_code == 2
    assert "different experiment" in res.output
    # so is a different genetic budget (its designs would not be comparable)
    i = ARGS.index("--ga-evaluations")
    other = ARGS[:i + 1] + [str(int(ARGS[i + 1]) + 1)] + ARGS[i + 2:]
    res = runner.invoke(app, other + ["--out", str(out)])
    assert res.exit_code == 2
    assert "different experiment" in res.output and "ga_budget" in res.output
    assert (out / "results.csv").read_text() == before


def test_experiment_cli_bad_input(tmp_path, data_dir):
    res = runner.invoke(app, ["experiment", "--city", "bloomington", "--designers", "bogus",
                              "--eval-mode", "fast", "--out", str(tmp_path / "x")])
    assert res.exit_code == 2 and "unknown designer" in res.output
    res = runner.invoke(app, ["experiment", "--city", "mandl", "--designers", "random_walk",
                              "--init", "transit_center", "--eval-mode", "fast",
                              "--out", str(tmp_path / "y")])
    assert res.exit_code == 2 and "no transit centre" in res.output


def test_experiment_cli_empty_lists_are_errors(tmp_path, data_dir):
    for extra in (["--designers", ""], ["--designers", ","]):
        res = runner.invoke(app, ["experiment", "--city", "bloomington", "--eval-mode", "fast",
                                  "--out", str(tmp_path / "e")] + extra)
        assert res.exit_code == 2 and "at least one designer" in res.output


def test_experiment_refuses_a_design_that_breaks_the_constraints(tmp_path, data_dir):
    """A designer's network is checked against K, L_min, L_max before it is saved or evaluated."""
    from transitnet.designers import DESIGNERS, design
    from transitnet.network.routes import RouteNetwork

    def short_one(city, config, seed):  # one route too few
        net = design("random_walk", city, config, seed)
        return RouteNetwork(city, net.routes[:-1])

    DESIGNERS["short_one"] = short_one
    try:
        out = tmp_path / "bad"
        res = runner.invoke(app, ["experiment", "--city", "bloomington", "--alpha", "0.3",
                                  "--init", "random", "--designs", "1", "--designers",
                                  "short_one", "--eval-mode", "fast", "--no-maps",
                                  "--out", str(out)])
    finally:
        del DESIGNERS["short_one"]
    assert res.exit_code == 2, res.output
    assert "15 routes" in res.output and "requires 16" in res.output
    assert not list(out.glob("designs/*.json"))
    assert not (out / "results.csv").exists()


def test_parallel_failure_keeps_the_rows_of_running_jobs(tmp_path, data_dir):
    """--jobs 2: a job that fails must not throw away the row another worker finishes."""
    import time

    from transitnet.designers import DESIGNERS, design
    from transitnet.errors import TransitnetError

    def flaky(city, config, seed):
        if seed == 1:
            raise TransitnetError("flaky designer: seed 1 fails")
        time.sleep(1.0)  # seed 0 is still running when seed 1 fails
        return design("random_walk", city, config, seed)

    DESIGNERS["flaky"] = flaky
    try:
        out = tmp_path / "par"
        res = runner.invoke(app, ["experiment", "--city", "bloomington", "--alpha", "0.3",
                                  "--init", "random", "--designs", "2", "--designers", "flaky",
                                  "--eval-mode", "fast", "--no-maps", "--jobs", "2",
                                  "--out", str(out)])
    finally:
        del DESIGNERS["flaky"]
    assert res.exit_code == 2 and "seed 1 fails" in res.output
    rows = _rows(out / "results.csv")
    assert [(r["designer"], r["seed"]) for r in rows] == [("flaky", "0")]


def test_ga_evaluation_budget_alone_has_no_time_limit(tmp_path, monkeypatch, data_dir):
    """--ga-evaluations N without --ga-seconds: designs that repeat exactly (no clock cut-off)."""
    import math

    import transitnet.experiments as experiments

    seen = {}

    def fake_run(out, settings, console=None):
        seen["settings"] = settings
        (tmp_path / "summary.md").write_text("ok\n")

    monkeypatch.setattr(experiments, "run_experiment", fake_run)
    base = ["experiment", "--designers", "genetic", "--eval-mode", "fast", "--out", str(tmp_path)]
    assert runner.invoke(app, base + ["--ga-evaluations", "50"]).exit_code == 0
    assert seen["settings"].ga_evaluations == 50 and math.isinf(seen["settings"].ga_seconds)
    assert runner.invoke(app, base).exit_code == 0
    assert seen["settings"].ga_seconds == 60.0 and seen["settings"].ga_evaluations is None
    assert runner.invoke(app, base + ["--ga-evaluations", "50", "--ga-seconds", "5"]).exit_code == 0
    assert seen["settings"].ga_seconds == 5.0


def test_experiment_cli_bad_budgets(tmp_path, data_dir):
    for extra, msg in ((["--ga-seconds", "0"], "--ga-seconds must be in (0, 604,800]"),
                       (["--ga-evaluations", "0"], "--ga-evaluations must be in 1..100,000,000")):
        res = runner.invoke(app, ["experiment", "--designers", "genetic", "--eval-mode", "fast",
                                  "--out", str(tmp_path / "b")] + extra)
        assert res.exit_code == 2 and msg in res.output, res.output


def test_summary_states_the_ga_budget():
    from transitnet.experiments.reports import summary_markdown
    from transitnet.experiments.grid import ExperimentSettings

    s = summary_markdown([], ExperimentSettings(ga_seconds=float("inf"), ga_evaluations=40))
    assert "genetic budget: 40 simulations per design" in s
    s = summary_markdown([], ExperimentSettings(ga_seconds=30, ga_evaluations=None))
    assert "genetic budget: 30 s per design" in s


def test_summary_names_only_the_designers_it_ran():
    """No real-world or genetic line in the header of an experiment without those designers."""
    from transitnet.experiments.reports import summary_markdown
    from transitnet.experiments.grid import ExperimentSettings

    s = summary_markdown([], ExperimentSettings(designers=("random_walk", "learned")))
    assert "genetic budget" not in s and "real-world: the existing routes" not in s
    s = summary_markdown([], ExperimentSettings(designers=("real_world", "genetic")))
    assert "genetic budget" in s and "real-world: the existing routes" in s
