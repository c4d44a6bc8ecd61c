"""`transitnet generalization` (issue 21): the evaluation set designed by every designer at
equal simulations, one table, one figure, the goals measured (tiny real policies: the path,
not the quality, is tested here)."""

from __future__ import annotations

import csv

import pytest
from typer.testing import CliRunner

from learned_policies import TINY, make_policy
from transitnet.cli import app
from transitnet.errors import TransitnetError
from transitnet.experiments.generalization import evaluation_cities, goals, summarise
from transitnet.learn import ModelConfig

runner = CliRunner()


def test_summary_means_and_sample_std_by_hand():
    rows = [{"city": "a", "nodes": 10, "n_routes": 4, "designer": "genetic", "r_final": r,
             "demand_served": s, "design_s": t} for r, s, t in ((30.0, 80.0, 2.0),
                                                                 (32.0, 84.0, 4.0))]
    rows.append({"city": "a", "nodes": 10, "n_routes": 4, "designer": "general greedy",
                 "r_final": 33.0, "demand_served": 85.0, "design_s": 0.5})
    table = {r["designer"]: r for r in summarise(rows)}
    g = table["genetic"]
    assert (g["designs"], g["r_final"], g["demand_served"], g["design_s"]) == (2, 31.0, 82.0, 3.0)
    assert g["r_final_sd"] == pytest.approx(2 ** 0.5) and g["demand_served_sd"] == pytest.approx(8 ** 0.5)
    assert table["general greedy"]["r_final_sd"] != table["general greedy"]["r_final_sd"]  # NaN
    text = "\n".join(goals(summarise(rows)))
    assert "1 of 1 unseen cities" in text  # no baseline rows for `a`: nothing to lose to


def test_generalization_runs_every_designer_on_the_chosen_cities(tmp_path, data_dir):
    general = make_policy(tmp_path / "general.pt", seed=1,
                          config=ModelConfig(**{**TINY.to_dict(), "name": "tiny-general",
                                                "features": "general"}))
    one_city = make_policy(tmp_path / "one.pt", seed=2)
    out = tmp_path / "gen"
    first = runner.invoke(app, ["generalization", "--baselines-only", "--alpha", "1.0",
                                "--designs", "2", "--sim-budget", "24", "--only", "mandl",
                                "--out", str(out)])
    assert first.exit_code == 0, first.output
    assert sorted(p.name for p in (out / "mandl").iterdir()) == ["baselines", "genetic"]
    ga_file = next((out / "mandl" / "genetic" / "designs").iterdir())
    ga_stamp = ga_file.stat().st_mtime_ns
    res = runner.invoke(app, ["generalization", "--policy", str(general), "--baseline-policy",
                              str(one_city), "--alpha", "1.0", "--designs", "2",
                              "--sim-budget", "24", "--only", "mandl,test-grid-50-s0",
                              "--out", str(out)])
    assert res.exit_code == 0, res.output
    rows = list(csv.DictReader((out / "generalization.csv").open()))
    designers = {"random_walk", "greedy_demand", "greedy_shortest", "genetic", "general greedy",
                 "general best-of-N", "bloomington greedy"}
    for city in ("mandl", "test-grid-50-s0"):
        mine = {r["designer"]: r for r in rows if r["city"] == city}
        assert set(mine) == designers
        assert {d: r["designs"] for d, r in mine.items() if r["designs"] != "2"} == \
            {"genetic": "1", "general best-of-N": "1"}  # --search-designs 1
    # the table's numbers are the experiments' own rows
    exp = list(csv.DictReader((out / "mandl" / "baselines" / "results.csv").open()))
    rw = [float(r["reward"]) for r in exp if r["designer"] == "random_walk"]
    row = next(r for r in rows if r["city"] == "mandl" and r["designer"] == "random_walk")
    assert len(rw) == 2 and float(row["r_final"]) == pytest.approx(sum(rw) / 2)
    assert (out / "cities" / "test-grid-50-s0" / "nodes.csv").is_file()
    assert ga_file.stat().st_mtime_ns == ga_stamp  # the baselines-only run's GA was resumed
    assert (out / "generalization_gap.png").stat().st_size > 10_000
    md = (out / "generalization.md").read_text()
    assert "| mandl | 15 | 6 |" in md and "## Goals" in md and "24 fast simulations" in md
    # the same command again resumes every experiment: nothing is designed twice
    designs = sorted((out / "mandl").rglob("designs/*"))
    stamps = [p.stat().st_mtime_ns for p in designs]
    again = runner.invoke(app, ["generalization", "--policy", str(general), "--baseline-policy",
                                str(one_city), "--alpha", "1.0", "--designs", "2",
                                "--sim-budget", "24", "--only", "mandl,test-grid-50-s0",
                                "--out", str(out)])
    assert again.exit_code == 0, again.output
    assert len(designs) >= 12 and [p.stat().st_mtime_ns for p in designs] == stamps
    assert list(csv.DictReader((out / "generalization.csv").open())) == rows
    # --report-only: the table of the finished cities, nothing run (a city with an experiment
    # missing is left out)
    import shutil

    shutil.rmtree(out / "test-grid-50-s0" / "search")
    rep = runner.invoke(app, ["generalization", "--report-only", "--policy", str(general),
                              "--baseline-policy", str(one_city), "--alpha", "1.0",
                              "--sim-budget", "24", "--out", str(out)])
    assert rep.exit_code == 0, rep.output
    assert not (out / "test-grid-50-s0" / "search").exists()
    assert list(csv.DictReader((out / "generalization.csv").open())) == \
        [r for r in rows if r["city"] == "mandl"]


def test_bad_choices_are_one_error(tmp_path, data_dir):
    with pytest.raises(TransitnetError, match="unknown city 'atlantis'"):
        evaluation_cities(tmp_path, only=("mandl", "atlantis"))
    with pytest.raises(TransitnetError, match="not the São Paulo city of the evaluation set"):
        evaluation_cities(tmp_path, sao_paulo=str(data_dir / "sioux_falls"),
                          only=("sao_paulo",))


def test_two_policies_compared_greedy_only_with_their_labels(tmp_path, data_dir):
    """`--no-search --label --baseline-label`: a policy reading α against a per-α one, greedy
    designs only (the comparison of issue 21's α question)."""
    alpha_pol = make_policy(tmp_path / "alpha.pt", seed=3, config=ModelConfig(**{
        **TINY.to_dict(), "name": "tiny-alpha", "features": "general_alpha",
        "node_features": 17}))
    per_alpha = make_policy(tmp_path / "general.pt", seed=1, config=ModelConfig(**{
        **TINY.to_dict(), "name": "tiny-general", "features": "general"}))
    out = tmp_path / "cmp"
    res = runner.invoke(app, ["generalization", "--policy", str(alpha_pol), "--label", "alpha",
                              "--baseline-policy", str(per_alpha), "--baseline-label",
                              "general", "--no-search", "--alpha", "0.3", "--designs", "2",
                              "--sim-budget", "24", "--only", "mandl", "--out", str(out)])
    assert res.exit_code == 0, res.output
    assert sorted(p.name for p in (out / "mandl").iterdir()) == [
        "baseline", "baselines", "genetic", "learned"]
    rows = list(csv.DictReader((out / "generalization.csv").open()))
    assert {r["designer"] for r in rows} == {"random_walk", "greedy_demand", "greedy_shortest",
                                             "genetic", "alpha greedy", "general greedy"}
    md = (out / "generalization.md").read_text()
    assert "| alpha greedy | general greedy |" in md and "alpha best-of-N" not in md
    for opts, msg in ((["--label", "general"], "name them apart"),
                      (["--label", "a|b"], "give a short name"),
                      (["--label", "<script>x</script>"], "give a short name"),
                      (["--label", "x" * 41], "give a short name"),
                      (["--label", " lead"], "give a short name"),
                      (["--label", "x" * 100_000], "give a short name")):
        bad = runner.invoke(app, ["generalization", "--policy", str(alpha_pol), *opts,
                                  "--baseline-label", "general", "--alpha", "0.3",
                                  "--only", "mandl", "--out", str(tmp_path / "bad")])
        assert bad.exit_code == 2 and msg in bad.output, bad.output
        assert len(bad.output) < 600  # a huge value is shown cut
