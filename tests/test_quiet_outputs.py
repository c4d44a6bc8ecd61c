"""Issue 18: no rows that carry no information, no repeated warnings.

- "Operating cost per h" is left out when no unit cost was given, in the terminal table,
  summary.md, frontier.md and report.html alike, with one note saying how to set the costs; with
  a unit cost it is there.
- A shipped city's own repaired data (Bloomington's "3 West" gap, expanded along the road) is one
  line `warning: …` once per command (not per load, not with Python's source line), and a row of
  `city show`'s table (not a second time on stderr).
"""

from __future__ import annotations

import json
import re

from typer.testing import CliRunner

from transitnet.cli import app

runner = CliRunner()
GAP = ("warning: existing_routes.json, line 20: route '3 West': stops 47 -> 121 are not "
       "adjacent; expanded along the shortest road path 47 -> 56 -> 121")
NOTE = ("operating cost not shown: no unit costs were set (--cost-per-vehicle-hour C, "
        "--cost-per-vehicle-km C)")
SIM = ["simulate", "--city", "bloomington", "--routes", "existing", "--alpha", "0.3"]
FAST_EXP = ["experiment", "--city", "bloomington", "--alpha", "0.3", "--init", "random",
            "--designers", "real_world,random_walk", "--designs", "2", "--link-times", "free",
            "--no-maps"]


def _lines(output: str) -> list[str]:
    return [" ".join(ln.split()) for ln in output.splitlines()]


def _flat(output: str) -> str:
    """Terminal output with the table's borders and line breaks removed."""
    return " ".join(re.sub(r"[│┃┏┓┗┛┡┩└┘┌┐├┤─━╭╮╰╯]", " ", output).split())


def test_simulate_without_unit_costs_has_no_cost_row_and_one_note(data_dir):
    r = runner.invoke(app, SIM)
    assert r.exit_code == 0, r.output
    flat = _flat(r.output)
    assert "operating cost per h" not in flat and "0 (no unit costs set)" not in flat
    assert flat.count(NOTE) == 1


def test_simulate_with_a_unit_cost_shows_the_cost(data_dir, tmp_path):
    js = tmp_path / "s.json"
    r = runner.invoke(app, SIM + ["--cost-per-vehicle-hour", "80", "--json", str(js)])
    assert r.exit_code == 0, r.output
    res = json.loads(js.read_text())
    flat = _flat(r.output)
    assert f"operating cost per h {res['operating_cost_per_h']:,.2f}" in flat
    assert res["operating_cost_per_h"] == 80 * res["vehicle_hours_per_h"] > 0
    assert "not shown" not in flat


def test_the_gap_warning_is_one_line_per_command(data_dir, tmp_path):
    for args in (SIM, ["map", "--city", "bloomington", "--routes", "existing", "--no-riders",
                       "--out", str(tmp_path / "m.html")],
                 ["network", "check", "--city", "bloomington", "--routes", "existing"]):
        for _ in range(2):  # a second command in the same process says it again, once
            r = runner.invoke(app, args)
            assert r.exit_code in (0, 1), r.output
            lines = _lines(r.output)
            assert lines.count(GAP) == 1, (args, r.output)
            assert not any("UserWarning" in ln or "DataWarning" in ln or "warnings.warn" in ln
                           for ln in lines), r.output


def test_city_show_has_the_warning_in_its_table_only(data_dir):
    r = runner.invoke(app, ["city", "show", "bloomington"])
    assert r.exit_code == 0, r.output
    assert GAP not in _lines(r.output)  # not as a stderr line ...
    assert "route '3 West': stops 47 -> 121 are not adjacent" in _flat(r.output)  # ... a row
    r = runner.invoke(app, ["city", "show", "bloomington", "--json"])
    assert r.exit_code == 0 and GAP not in _lines(r.output)
    assert any("3 West" in w for w in json.loads(r.output)["warnings"])


def test_a_city_without_gaps_says_nothing(data_dir):
    r = runner.invoke(app, ["simulate", "--city", "sioux_falls", "--routes", "existing",
                            "--alpha", "0.3"])
    assert "warning:" not in r.output


def test_experiment_summary_and_report_without_costs(data_dir, tmp_path):
    out = tmp_path / "exp"
    r = runner.invoke(app, FAST_EXP + ["--jobs", "2", "--out", str(out)])
    assert r.exit_code == 0, r.output
    assert _lines(r.output).count(GAP) == 1  # the parent and its workers: one line
    md = (out / "summary.md").read_text()
    assert "| Operating cost per h" not in md
    assert md.count("*Operating cost not shown: no unit costs were set") == 1
    assert "no unit costs (operating cost not shown)" in md
    page = (out / "report.html").read_text()
    assert "Operating cost per h" not in page
    # the terminal's copy of the summary too
    assert "| Operating cost per h" not in r.output


def test_experiment_with_unit_costs_keeps_the_row(data_dir, tmp_path):
    out = tmp_path / "exp"
    r = runner.invoke(app, FAST_EXP + ["--cost-per-vehicle-km", "2.5", "--out", str(out)])
    assert r.exit_code == 0, r.output
    md = (out / "summary.md").read_text()
    assert md.count("| Operating cost per h ↓ |") == 1 and "not shown" not in md
    assert "unit costs 0 per vehicle-hour, 2.5 per vehicle-km" in md


def test_simulate_report_without_costs(data_dir, tmp_path):
    rep = tmp_path / "r.html"
    r = runner.invoke(app, SIM + ["--report", str(rep)])
    assert r.exit_code == 0, r.output
    page = rep.read_text()
    assert "operating cost per h" not in page.lower().replace("not shown", "")
    assert page.count("Operating cost not shown: no unit costs were set") == 1
    rep2 = tmp_path / "r2.html"
    r = runner.invoke(app, SIM + ["--cost-per-vehicle-hour", "50", "--report", str(rep2)])
    assert r.exit_code == 0, r.output
    assert "Operating cost per h" in rep2.read_text() and "not shown" not in rep2.read_text()
