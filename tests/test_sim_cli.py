"""`transitnet simulate`: metrics table, JSON keys and sane values; bad input -> exit 2."""

from __future__ import annotations

import json

from typer.testing import CliRunner

from transitnet.cli import app

runner = CliRunner()
KEYS = {"service_rate", "wait_time_min", "transfer_rate", "travel_time_min", "route_efficiency",
        "fleet_size", "bus_utilization", "demand_served", "psi", "omega", "passengers", "elapsed_s"}


def test_simulate_existing_fast_json(data_dir, tmp_path):
    out = tmp_path / "m.json"
    r = runner.invoke(app, ["simulate", "--city", "bloomington", "--routes", "existing",
                            "--alpha", "0.3", "--mode", "fast", "--seed", "1", "--json", str(out)])
    assert r.exit_code == 0, r.output
    assert "service rate" in r.stdout and "bus utilization" in r.stdout
    j = json.loads(out.read_text())
    assert KEYS <= set(j)
    assert set(j["passengers"]) >= {"generated", "completed", "ongoing", "waiting"}
    p = j["passengers"]
    assert p["generated"] == p["completed"] + p["ongoing"] + p["waiting"] > 1000
    for k in ("service_rate", "transfer_rate", "bus_utilization", "demand_served"):
        assert 0.0 <= j[k] <= 100.0, k
    assert 0 < j["wait_time_min"] < 60 and 5 < j["travel_time_min"] < 120
    assert j["fleet_size"] > 16 and 0 < j["psi"] <= 1 and 0 <= j["omega"] <= 1
    assert j["edges_used"] == 135 and j["edges_shared"] == 47
    assert j["elapsed_s"] > 0  # measured; how fast is for benchmarks/, not tests (issue 19)
    # only connected pairs can be served (Poisson noise aside)
    assert j["demand_served"] <= 100 * j["psi"] * 1.05
    assert not list(tmp_path.glob(".m.json.*"))  # atomic write left no temp file


def test_simulate_bad_input_exit_2(data_dir, tmp_path):
    base = ["simulate", "--city", "bloomington", "--routes", "existing"]
    for extra in (["--alpha", "1.5"], ["--alpha", "0.3", "--mode", "warp"],
                  ["--alpha", "0.3", "--engine", "gpu", "--mode", "uxsim"],
                  ["--alpha", "0.3", "--seed", "-1"]):
        r = runner.invoke(app, base + extra)
        assert r.exit_code == 2, (extra, r.output)
        assert "Traceback" not in r.output
    r = runner.invoke(app, ["simulate", "--city", "bloomington", "--routes",
                            str(tmp_path / "missing.json"), "--alpha", "0.3"])
    assert r.exit_code == 2 and "Traceback" not in r.output
    bad = tmp_path / "bad.json"
    bad.write_text('[{"name": "x", "nodes": ["1", "no-such-node"]}]')
    r = runner.invoke(app, ["simulate", "--city", "bloomington", "--routes", str(bad), "--alpha", "0.3"])
    assert r.exit_code == 2 and "Traceback" not in r.output
    r = runner.invoke(app, base + ["--alpha", "0.3", "--json", str(tmp_path / "nodir" / "x.json")])
    assert r.exit_code == 2 and "Traceback" not in r.output
