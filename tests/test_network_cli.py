"""CLI: `transitnet network check` and `transitnet static-eval`."""

from __future__ import annotations

import json

from typer.testing import CliRunner

from transitnet.cli import app

runner = CliRunner()


def test_network_check_existing_json():
    res = runner.invoke(app, ["network", "check", "--city", "bloomington", "--routes", "existing",
                              "--alpha", "0.3", "--json"])
    assert res.exit_code == 0, res.output
    out = json.loads(res.stdout)
    assert out["valid"] and 0 < out["psi"] <= 1 and 0 <= out["omega"] <= 1
    assert len(out["routes"]) == 16 and out["fleet_size"] == sum(r["vehicles"] for r in out["routes"])
    assert all(1 <= r["frequency"] <= 30 and r["length_m"] > 0 for r in out["routes"])


def test_network_check_table():
    res = runner.invoke(app, ["network", "check", "--city", "bloomington", "--routes", "existing"])
    assert res.exit_code == 0, res.output
    assert "fleet" in res.stdout and "Ψ" in res.stdout


def test_network_check_design_rules_on_a_file(tmp_path):
    routes = [{"name": f"r{k}", "nodes": ["1", "2", "3"]} for k in range(6)]
    p = tmp_path / "ok.json"
    p.write_text(json.dumps(routes))
    res = runner.invoke(app, ["network", "check", "--city", "mandl", "--routes", str(p), "--json"])
    assert res.exit_code == 0, res.output
    assert json.loads(res.stdout)["routes"][0]["nodes"] == ["1", "2", "3"]
    p.write_text(json.dumps(routes[:5]))
    res = runner.invoke(app, ["network", "check", "--city", "mandl", "--routes", str(p)])
    assert res.exit_code == 2
    assert "network has 5 routes; mandl requires 6" in res.output


def test_network_check_bad_routes_file_exits_2(tmp_path):
    p = tmp_path / "bad.json"
    p.write_text(json.dumps([{"name": "broken", "nodes": ["1", "15"]}]))  # 1 and 15 not adjacent
    res = runner.invoke(app, ["network", "check", "--city", "mandl", "--routes", str(p)])
    assert res.exit_code == 2
    assert "route 'broken'" in res.output and "1 and 15 are not joined" in res.output
    assert "Traceback" not in res.output
    p.write_text(json.dumps([{"name": "ghost", "nodes": ["1", "999"]}]))
    res = runner.invoke(app, ["network", "check", "--city", "mandl", "--routes", str(p)])
    assert res.exit_code == 2 and "unknown node id '999'" in res.output and "bad.json" in res.output
    res = runner.invoke(app, ["network", "check", "--city", "mandl", "--routes", "nope.json"])
    assert res.exit_code == 2 and "not found" in res.output


def test_static_eval_json(tmp_path):
    # Mumford Table IV, Mandl best-for-operator set: C_p 15.13, C_o 63
    sets = [[12, 4], [5, 4, 2, 1], [11, 10, 7, 15, 8, 6, 3, 2], [11, 13], [13, 14], [9, 15]]
    p = tmp_path / "mandl_op.json"
    p.write_text(json.dumps([{"name": f"r{k + 1}", "nodes": r} for k, r in enumerate(sets)]))
    res = runner.invoke(app, ["static-eval", "--city", "mandl", "--routes", str(p), "--json"])
    assert res.exit_code == 0, res.output
    out = json.loads(res.stdout)
    assert set(out) == {"att_min", "d0", "d1", "d2", "d_un", "route_time_min"}
    assert round(out["att_min"], 2) == 15.13 and out["route_time_min"] == 63
    assert round(out["d_un"], 2) == 1.03
    res = runner.invoke(app, ["static-eval", "--city", "mandl", "--routes", str(p)])
    assert res.exit_code == 0 and "ATT" in res.stdout


def test_network_check_constraints_from_the_command_line(tmp_path):
    """Mandl's metadata says K = 6; a 4-route set is refused unless --n-routes 4 is given."""
    routes = [["1", "2", "3", "6", "8", "10", "11", "13"], ["9", "15", "6", "4", "12", "11", "13", "14"],
              ["14", "10", "7", "15", "6", "4", "2", "1"], ["12", "11", "10", "8", "6", "4", "5", "2"]]
    f = tmp_path / "mandl4.json"
    f.write_text(json.dumps([{"name": f"r{k}", "nodes": r} for k, r in enumerate(routes)]))
    res = runner.invoke(app, ["network", "check", "--city", "mandl", "--routes", str(f), "--json"])
    assert res.exit_code == 2
    assert "4 routes" in res.output and "requires 6" in res.output
    res = runner.invoke(app, ["network", "check", "--city", "mandl", "--routes", str(f), "--json",
                              "--n-routes", "4"])
    assert res.exit_code == 0, res.output
    assert json.loads(res.stdout)["valid"] is True
    res = runner.invoke(app, ["network", "check", "--city", "mandl", "--routes", str(f),
                              "--n-routes", "4", "--max-nodes", "7"])
    assert res.exit_code == 2 and "8 nodes" in res.output
    res = runner.invoke(app, ["network", "check", "--city", "mandl", "--routes", str(f),
                              "--min-nodes", "9", "--max-nodes", "8"])
    assert res.exit_code == 2 and "exceeds" in res.output


def test_routes_file_error_names_the_right_line(tmp_path):
    """A route *named* "nodes" must not shift the line reported for a later bad route."""
    f = tmp_path / "r.json"
    f.write_text('[\n {"name": "nodes",\n  "nodes": ["1", "2"]},\n {"name": "b",\n  "nodes": ["1", "999"]}\n]\n')
    res = runner.invoke(app, ["static-eval", "--city", "mandl", "--routes", str(f)])
    assert res.exit_code == 2
    assert "line 5" in res.output and "'999'" in res.output
