"""The fleet budget on the command line: simulate, network check, experiment and the
cost–service frontier (real Bloomington data, fast mode, free-flow link times, tiny budgets)."""

from __future__ import annotations

import csv
import json

import pytest
from typer.testing import CliRunner

from transitnet.cli import app

runner = CliRunner()
FAST = ["--eval-mode", "fast", "--link-times", "free", "--no-maps"]
# the real network's max-load fleet on Bloomington (test_network_bloomington)
EXISTING_FLEET = {"0.3": 49, "1.0": 134}
SKIP = {"elapsed_s", "eval_s", "design_s", "design_sha256", "fleet_budget", "budget_bound"}


def _rows(path):
    with open(path, newline="") as fh:
        return list(csv.DictReader(fh))


def test_simulate_fleet_budget_json(data_dir, tmp_path):
    out = tmp_path / "r.json"
    r = runner.invoke(app, ["simulate", "--city", "bloomington", "--routes", "existing",
                            "--alpha", "1.0", "--mode", "fast", "--link-times", "free",
                            "--fleet-budget", "49", "--cost-per-vehicle-hour", "100",
                            "--json", str(out)])
    assert r.exit_code == 0, r.output
    js = json.loads(out.read_text())
    assert js["fleet_size"] == 49 and sum(js["vehicles"]) == 49
    assert js["fleet_budget"] == 49 and js["budget_bound"] is True
    assert js["config"]["fleet_budget"] == 49
    assert js["vehicle_hours_per_h"] == 49.0
    assert js["operating_cost_per_h"] == pytest.approx(4900.0)  # no per-km cost given
    assert js["wait_pax_hours_per_h"] > 0 and js["in_vehicle_pax_hours_per_h"] > 0
    assert any(isinstance(f, float) for f in js["frequencies"])  # n · 3600 / cycle


@pytest.mark.parametrize("extra, needle", [
    (["--fleet-budget", "0"], "--fleet-budget must be a whole number of vehicles >= 1, got 0"),
    (["--fleet-budget", "10"], "--fleet-budget 10 is below the 16 routes"),
    (["--cost-per-vehicle-km", "-2"], "--cost-per-vehicle-km must be a finite number >= 0"),
])
def test_simulate_bad_budget_is_one_line(data_dir, tmp_path, extra, needle):
    out = tmp_path / "r.json"
    r = runner.invoke(app, ["simulate", "--city", "bloomington", "--routes", "existing",
                            "--alpha", "0.3", "--mode", "fast", "--json", str(out)] + extra)
    assert r.exit_code == 2, r.output
    assert needle in r.output and "Traceback" not in r.output
    assert not out.exists()


def test_network_check_fleet_budget(data_dir):
    r = runner.invoke(app, ["network", "check", "--city", "bloomington", "--routes", "existing",
                            "--alpha", "1.0", "--json", "--fleet-budget", "49"])
    assert r.exit_code == 0, r.output
    js = json.loads(r.stdout)  # the data warning goes to stderr
    assert js["fleet_size"] == 49 and js["budget_bound"] is True
    assert js["max_load_fleet_size"] == 134
    assert sum(x["vehicles"] for x in js["routes"]) == 49


@pytest.fixture(scope="module")
def frontier_run(tmp_path_factory, data_dir):
    out = tmp_path_factory.mktemp("frontier") / "f"
    r = runner.invoke(app, ["experiment", "--city", "bloomington", "--alpha", "0.3", "1.0",
                            "--init", "random", "--designs", "1", "--designers",
                            "real_world,greedy_demand,genetic", "--ga-evaluations", "4", *FAST,
                            "--fleet-budget", "30", "existing", "--out", str(out)])
    assert r.exit_code == 0, r.output
    return out, r.output


def test_no_design_exceeds_its_budget(frontier_run):
    out, _ = frontier_run
    for budget in ("30", "existing"):
        rows = _rows(out / f"budget_{budget}" / "results.csv")
        assert len(rows) == 2 * 3
        for row in rows:
            limit = 30 if budget == "30" else EXISTING_FLEET[row["alpha"]]
            assert int(row["fleet_size"]) <= limit, row
            assert int(row["fleet_budget"]) == limit
        meta = json.loads((out / f"budget_{budget}" / "experiment.json").read_text())
        assert meta["fleet_budget"]["spec"] == (30 if budget == "30" else "existing")
    meta = json.loads((out / "budget_existing" / "experiment.json").read_text())
    assert meta["fleet_budget"]["vehicles"] == EXISTING_FLEET


def test_frontier_files_and_the_real_network_point(frontier_run):
    out, output = frontier_run
    for name in ("frontier.csv", "frontier.md", "frontier.png"):
        assert (out / name).is_file()
    rows = _rows(out / "frontier.csv")
    assert {r["budget"] for r in rows} == {"30", "existing"}
    md = (out / "frontier.md").read_text()
    assert "Real-world ★" in md and "Cost–service frontier" in md
    assert "## α = 0.3" in output and "## α = 1.0" in output
    summary = (out / "budget_30" / "summary.md").read_text()
    assert "fleet budget 30 vehicles" in summary
    for label in ("Vehicle-km per h", "Wait passenger-hours per h",
                  "In-vehicle passenger-hours per h"):
        assert f"| {label} ↓ |" in summary
    # no unit costs were set: no row of zeros, one note saying how to set them (issue 18)
    assert "| Operating cost" not in summary
    assert summary.count("*Operating cost not shown: no unit costs were set") == 1
    assert "Operating cost/h" not in md and md.count("Operating cost not shown") == 1
    assert "fleet budget: the real network's fleet at each α" in \
        (out / "budget_existing" / "summary.md").read_text()


def test_real_world_row_at_budget_existing_is_the_unbudgeted_one(frontier_run, tmp_path):
    out, _ = frontier_run
    plain = tmp_path / "plain"
    r = runner.invoke(app, ["experiment", "--city", "bloomington", "--alpha", "0.3", "1.0",
                            "--designers", "real_world", *FAST, "--out", str(plain)])
    assert r.exit_code == 0, r.output
    unbudgeted = {row["alpha"]: row for row in _rows(plain / "results.csv")}
    budgeted = {row["alpha"]: row for row in _rows(out / "budget_existing" / "results.csv")
                if row["designer"] == "real_world"}
    for a in ("0.3", "1.0"):
        assert int(budgeted[a]["fleet_size"]) == EXISTING_FLEET[a]
        assert budgeted[a]["budget_bound"] == "False"
        same = {k: v for k, v in budgeted[a].items() if k not in SKIP}
        assert same == {k: v for k, v in unbudgeted[a].items() if k not in SKIP}
    # an experiment without a budget records no budget (folders written before it resume)
    meta = json.loads((plain / "experiment.json").read_text())
    assert "fleet_budget" not in meta and "fleet_budget" not in meta["sim_config"]


def test_resume_with_another_budget_is_refused(frontier_run):
    out, _ = frontier_run
    r = runner.invoke(app, ["experiment", "--city", "bloomington", "--alpha", "0.3", "1.0",
                            "--init", "random", "--designs", "1", "--designers",
                            "real_world,greedy_demand,genetic", "--ga-evaluations", "4", *FAST,
                            "--fleet-budget", "31", "--out", str(out / "budget_30")])
    assert r.exit_code == 2, r.output
    assert "fleet_budget.spec: 30 (there) → 31 (now)" in r.output


def test_experiment_budget_below_the_routes_writes_nothing(data_dir, tmp_path):
    out = tmp_path / "e"
    r = runner.invoke(app, ["experiment", "--city", "bloomington", "--alpha", "0.3",
                            "--designers", "greedy_demand", "--designs", "1", *FAST,
                            "--fleet-budget", "10", "--out", str(out)])
    assert r.exit_code == 2, r.output
    assert "--fleet-budget 10: 10 vehicles at α = 0.3 is below the 16 routes" in r.output
    assert not out.exists()
    r = runner.invoke(app, ["experiment", "--city", "bloomington", "--alpha", "0.3",
                            "--designers", "greedy_demand", "--designs", "1", *FAST,
                            "--fleet-budget", "many", "--out", str(out)])
    assert r.exit_code == 2 and "'existing', got 'many'" in r.output
    assert not out.exists()
