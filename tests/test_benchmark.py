"""`transitnet benchmark` end to end on the real instances (issue 12): the tables, the route
files in both formats, resume, refusal of changed settings, a damaged run recomputed, Pareto
fronts — and every reported route set re-evaluates to its numbers with
`transitnet static-eval`."""

from __future__ import annotations

import csv
import json
import math

import pytest
from typer.testing import CliRunner

from transitnet.cli import app
from transitnet.experiments.benchmark import META_NAME, gap_pct, hypervolume
from transitnet.network.mumford_routes import parse_mumford_routes

runner = CliRunner()
METRICS = ("att_min", "d0", "d1", "d2", "d_un", "route_time_min")


def bench(out, *args):
    return runner.invoke(app, ["benchmark", "--out", str(out), *args])


def static_eval(instance, path) -> dict:
    res = runner.invoke(app, ["static-eval", "--city", instance, "--routes", str(path), "--json"])
    assert res.exit_code == 0, res.output
    return json.loads(res.stdout)


def rows(out) -> list[dict]:
    with open(out / "results.csv", newline="") as fh:
        return list(csv.DictReader(fh))


def check_every_row(out):
    from transitnet.data import load_city

    for r in rows(out):
        got = static_eval(r["instance"], out / r["routes_json"])
        for k in METRICS:
            assert got[k] == pytest.approx(float(r[k]), abs=1e-9), (r["routes_json"], k)
        c = load_city(r["instance"])
        sets = parse_mumford_routes(out / r["routes_txt"])
        assert len(sets) == 1 and sets[0].instance == r["instance"]
        js = json.loads((out / r["routes_json"]).read_text())
        assert sets[0].routes == [x["nodes"] for x in js]
        cons = c.constraints
        assert len(js) == cons.n_routes
        assert all(cons.min_nodes <= len(x["nodes"]) <= cons.max_nodes for x in js)
        assert got["d_un"] >= 0 and math.isfinite(got["att_min"])


@pytest.fixture(scope="module")
def passenger_run(tmp_path_factory):
    out = tmp_path_factory.mktemp("bench") / "mandl"
    res = bench(out, "--instances", "mandl,mumford1", "--seeds", "2", "--budget-evals", "600")
    assert res.exit_code == 0, res.output
    return out, res


def test_passenger_benchmark_tables_and_files(passenger_run):
    out, res = passenger_run
    rs = rows(out)
    assert [(r["instance"], r["seed"]) for r in rs] == [("mandl", "0"), ("mandl", "1"),
                                                       ("mumford1", "0"), ("mumford1", "1")]
    assert all(int(r["evaluations"]) >= 600 for r in rs)
    summary = (out / "summary.md").read_text()
    assert "| mandl | genetic | 2 |" in summary and "| mumford1 | genetic | 2 |" in summary
    assert "10.18" in summary and "21.5" in summary  # the published bests beside ours
    best = min(float(r["att_min"]) for r in rs if r["instance"] == "mandl")
    assert f"{gap_pct(best, 10.18):+.2f}" in summary
    assert "| mandl |" in res.stdout  # the table is printed at the end
    check_every_row(out)


def test_rerun_resumes_and_changed_settings_are_refused(passenger_run):
    out, _ = passenger_run
    before = {p.name: p.read_bytes() for p in (out / "routes").iterdir()}
    res = bench(out, "--instances", "mandl,mumford1", "--seeds", "2", "--budget-evals", "600")
    assert res.exit_code == 0, res.output
    assert res.output.count("done before") == 4
    assert {p.name: p.read_bytes() for p in (out / "routes").iterdir()} == before
    res = bench(out, "--instances", "mandl,mumford1", "--seeds", "2", "--budget-evals", "700")
    assert res.exit_code == 2
    assert "budget_evals: 600 (there) → 700 (now)" in res.output
    assert "Traceback" not in res.output


def test_damaged_route_file_is_reported_and_rerun(tmp_path):
    out = tmp_path / "b"
    args = ["--instances", "mandl", "--seeds", "1", "--budget-evals", "300"]
    assert bench(out, *args).exit_code == 0
    f = out / "routes" / "mandl__genetic__passenger__s0.json"
    good = f.read_text()
    js = json.loads(good)
    js[0]["nodes"] = js[0]["nodes"][:-1] if len(js[0]["nodes"]) > 2 else js[0]["nodes"]
    js[0], js[1] = js[1], js[0]
    js[0]["nodes"] = list(reversed(js[0]["nodes"]))[:2]
    f.write_text(json.dumps(js))
    res = bench(out, *args)
    assert res.exit_code == 0, res.output
    assert "run again" in res.output and "running" in res.output
    assert f.read_text() == good  # same seed, same evaluation budget: the same design
    check_every_row(out)


def test_pareto_front_files_and_figure(tmp_path):
    out = tmp_path / "p"
    res = bench(out, "--instances", "mandl", "--seeds", "1", "--objective", "pareto",
                "--budget-evals", "1200", "--population", "20")
    assert res.exit_code == 0, res.output
    with open(out / "fronts" / "mandl__genetic__pareto__s0.csv", newline="") as fh:
        pts = [(float(r["C_p"]), float(r["C_o"])) for r in csv.DictReader(fh)]
    assert len(pts) >= 3
    for (p1, o1), (p2, o2) in zip(pts, pts[1:]):
        assert p1 <= p2 and o1 > o2  # non-dominated, sorted by C_p
    png = (out / "fronts" / "mandl.png").read_bytes()
    assert png[:8] == b"\x89PNG\r\n\x1a\n"
    rs = rows(out)
    assert {r["set"] for r in rs} == {"passenger", "operator"}
    by = {r["set"]: r for r in rs}
    assert float(by["passenger"]["att_min"]) == pytest.approx(pts[0][0], abs=1e-5)
    assert float(by["operator"]["route_time_min"]) == pytest.approx(pts[-1][1])
    summary = (out / "summary.md").read_text()
    assert "Front's best for operator" in summary and "hypervolume" in summary
    check_every_row(out)


def test_learned_designers_tables_and_files(tmp_path):
    out = tmp_path / "l"
    res = bench(out, "--instances", "mandl", "--seeds", "1", "--designers",
                "learned,learned_genetic", "--budget-evals", "400")
    assert res.exit_code == 0, res.output
    rs = rows(out)
    assert sorted((r["designer"], r["set"]) for r in rs) == [
        ("learned", "greedy"), ("learned", "passenger"), ("learned_genetic", "passenger")]
    summary = (out / "summary.md").read_text()
    for label in ("learned", "learned greedy", "learned_genetic"):
        assert f"| mandl | {label} | 1 |" in summary
    rec = json.loads((out / "runs" / "mandl__learned__passenger__s0.json").read_text())
    assert rec["train_episodes"] >= 200 and len(rec["curve"]) >= 25
    assert json.loads((out / META_NAME).read_text())["learned"]["batch_episodes"] == 8
    assert (out / "learning_curves.png").read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    check_every_row(out)


@pytest.mark.parametrize("args, message", [
    (["--instances", "mandl,nowhere"], "unknown instance 'nowhere'"),
    (["--instances", "mandl", "--designers", "genetic,ppo"], "unknown designer 'ppo'"),
    (["--instances", "mandl", "--designers", "learned", "--objective", "pareto"],
     "the learned designers optimise one weighted objective"),
    (["--instances", "mandl", "--objective", "both"], "'--objective': 'both' is not one of 'passenger', 'operator', 'pareto'"),
    (["--instances", "mandl", "--budget-s", "5", "--budget-evals", "10"], "exactly one budget"),
    (["--instances", "mandl", "--budget-s", "inf"], "--budget-s must be in (0, 604,800], got inf"),
    (["--instances", "mandl", "--seeds", "0"], "--seeds must be in 1..1,000"),
])
def test_bad_options_are_one_line_errors(tmp_path, args, message):
    res = bench(tmp_path / "x", *args)
    assert res.exit_code == 2 and message in res.output and "Traceback" not in res.output
    assert not (tmp_path / "x").exists()  # nothing written before everything is checked


def test_hypervolume_hand_computed():
    front = [{"cost": {"att_min": 1.0, "route_time_min": 3.0}},
             {"cost": {"att_min": 2.0, "route_time_min": 1.0}}]
    # ref (4, 4): [1,4]×[3,4] + [2,4]×[1,3] = 3 + 4
    assert hypervolume(front, (4.0, 4.0)) == pytest.approx(7.0)
