"""`experiment`'s list options are read by position, never by guessing (issue 17 §1).

Every value belongs to the list option written before it; repeated flags mean the same; a
stray word is one line, exit code 2. The README's own command lines parse to the grids they
describe, and a real run records in experiment.json / results.csv the grid that was typed.
"""

from __future__ import annotations

import csv
import itertools
import json
import re
import shlex
from pathlib import Path

import pytest
from typer.testing import CliRunner

import transitnet.experiments as experiments
import transitnet.experiments.runner as runner_mod
from transitnet.cli import app
from transitnet.cli.parsing import expand_list_options

runner = CliRunner()
README = Path(__file__).resolve().parents[1] / "README.md"

# option -> (two values as typed, what the settings hold for them)
LIST_OPTIONS = {
    "--alpha": (["0.3", "0.7"], (0.3, 0.7)),
    "--init": (["random", "transit_center"], ("random", "transit_center")),
    "--sim-seed": (["4", "7"], (4, 7)),
    "--fleet-budget": (["40", "60"], (40, 60)),
}


@pytest.fixture
def captured(monkeypatch):
    """Run the experiment command up to its settings: run_experiment / run_frontier record
    what they were given instead of designing."""
    got: dict = {}

    def fake_run(out, settings, console=None):
        got.update(settings=settings, budgets=[settings.fleet_budget]
                   if settings.fleet_budget is not None else [])
        Path(out).mkdir(parents=True, exist_ok=True)
        (Path(out) / "summary.md").write_text("")

    def fake_frontier(out, settings, budgets, console=None):
        got.update(settings=settings, budgets=list(budgets))
        Path(out).mkdir(parents=True, exist_ok=True)
        (Path(out) / "frontier.md").write_text("")

    monkeypatch.setattr(experiments, "run_experiment", fake_run)
    monkeypatch.setattr(runner_mod, "run_frontier", fake_frontier)
    return got


def _grid(got: dict) -> dict:
    s = got["settings"]
    return {"--alpha": tuple(s.alphas), "--init": tuple(s.inits),
            "--sim-seed": tuple(s.sim_seeds), "--fleet-budget": tuple(got["budgets"])}


def _invoke(args, tmp_path):
    return runner.invoke(app, ["experiment", "--city", "bloomington", *args,
                               "--out", str(tmp_path / "out")])


# ----- the two forms of every list option, for every pair ----------------------------------
@pytest.mark.parametrize("first,second", list(itertools.permutations(LIST_OPTIONS, 2)))
def test_every_pair_space_separated(first, second, captured, tmp_path):
    (v1, want1), (v2, want2) = LIST_OPTIONS[first], LIST_OPTIONS[second]
    r = _invoke([first, *v1, second, *v2], tmp_path)
    assert r.exit_code == 0, r.output
    grid = _grid(captured)
    assert grid[first] == want1 and grid[second] == want2


@pytest.mark.parametrize("first,second", list(itertools.permutations(LIST_OPTIONS, 2)))
def test_every_pair_repeated_and_mixed(first, second, captured, tmp_path):
    (v1, want1), (v2, want2) = LIST_OPTIONS[first], LIST_OPTIONS[second]
    # repeated flags, interleaved with the other option: the same grid
    r = _invoke([first, v1[0], second, v2[0], first, v1[1], second, v2[1]], tmp_path)
    assert r.exit_code == 0, r.output
    grid = _grid(captured)
    assert grid[first] == want1 and grid[second] == want2


def test_the_issue_examples(captured, tmp_path):
    """The two command lines that were read wrong: α = 0.3 only; one budget, two seeds."""
    r = _invoke(["--alpha", "0.3", "--sim-seed", "0", "1"], tmp_path)
    assert r.exit_code == 0, r.output
    assert _grid(captured)["--alpha"] == (0.3,)
    assert _grid(captured)["--sim-seed"] == (0, 1)
    r = _invoke(["--fleet-budget", "40", "--sim-seed", "0", "3"], tmp_path)
    assert r.exit_code == 0, r.output
    assert _grid(captured)["--fleet-budget"] == (40,)
    assert _grid(captured)["--sim-seed"] == (0, 3)


def test_values_after_other_options_stay_with_their_option(captured, tmp_path):
    r = _invoke(["--alpha", "0.3", "1.0", "--designs", "2", "--init", "random",
                 "--designers", "random_walk", "--sim-seed", "2", "5", "9"], tmp_path)
    assert r.exit_code == 0, r.output
    s = captured["settings"]
    assert s.alphas == (0.3, 1.0) and s.inits == ("random",) and s.sim_seeds == (2, 5, 9)
    assert s.n_designs == 2 and s.designers == ("random_walk",)


def test_equals_form_and_comma_form(captured, tmp_path):
    r = _invoke(["--alpha=0.3", "0.5", "--init", "transit_center,random",
                 "--fleet-budget", "30,49", "70"], tmp_path)
    assert r.exit_code == 0, r.output
    g = _grid(captured)
    assert g["--alpha"] == (0.3, 0.5)
    assert g["--init"] == ("transit_center", "random")
    assert g["--fleet-budget"] == (30, 49, 70)


@pytest.mark.parametrize("args,word", [
    (["--designs", "2", "stray"], "stray"),            # after a single-value option
    (["--no-maps", "0.5"], "0.5"),                     # after a flag: not an α
    (["--jobs", "1", "transit_center"], "transit_center"),  # not an --init either
    (["--eval-mode", "fast", "existing"], "existing"),  # nor a fleet budget
    (["--designers", "genetic", "2"], "2"),
])
def test_a_stray_word_is_one_line_exit_2(args, word, captured, tmp_path):
    r = _invoke(args, tmp_path)
    assert r.exit_code == 2
    assert "settings" not in captured  # nothing ran
    lines = [ln for ln in r.output.strip().splitlines() if ln.strip()]
    assert len(lines) == 1, r.output
    assert lines[0].startswith("error:") and word in lines[0] and "--help" in lines[0]
    assert not (tmp_path / "out").exists()


def test_a_non_number_in_a_number_list_is_one_line(captured, tmp_path):
    r = _invoke(["--alpha", "0.3", "random"], tmp_path)  # not guessed to be an --init
    assert r.exit_code == 2
    lines = [ln for ln in r.output.strip().splitlines() if ln.strip()]
    assert len(lines) == 1 and "--alpha" in lines[0] and "random" in lines[0]


def test_unknown_option_is_one_line(captured, tmp_path):
    r = _invoke(["--alpah", "0.3"], tmp_path)
    assert r.exit_code == 2
    lines = [ln for ln in r.output.strip().splitlines() if ln.strip()]
    assert len(lines) == 1 and "--alpah" in lines[0]


def test_negative_number_is_a_value_not_an_option(captured, tmp_path):
    """`-3` after --sim-seed is its value (refused later by the scenario rule), not a flag."""
    r = _invoke(["--sim-seed", "1", "-3"], tmp_path)
    assert r.exit_code == 0, r.output
    assert captured["settings"].sim_seeds == (1, -3)


def test_negative_seed_is_refused_by_the_real_run(tmp_path):
    out = tmp_path / "out"
    r = runner.invoke(app, ["experiment", "--city", "bloomington", "--sim-seed", "1", "-3",
                            "--out", str(out)])
    assert r.exit_code == 2 and "--sim-seed" in r.output and "-3" in r.output
    assert not out.exists()


def test_expand_is_positional_only():
    """The rewriting itself: bare words follow the list option before them, and only it."""
    import typer.main

    cmd = typer.main.get_command(app).commands["experiment"]
    params = cmd.params
    assert expand_list_options(["--alpha", "0.3", "1.0", "--jobs", "2"], params) == \
        ["--alpha", "0.3", "--alpha", "1.0", "--jobs", "2"]
    assert expand_list_options(["--jobs", "2", "1.0"], params) == ["--jobs", "2", "1.0"]
    assert expand_list_options(["--alpha", "0.3", "--", "x"], params) == \
        ["--alpha", "0.3", "--", "x"]


def test_help_shows_both_forms():
    r = runner.invoke(app, ["experiment", "--help"], env={"COLUMNS": "200"})
    assert r.exit_code == 0
    text = re.sub(r"\s+", " ", r.output)
    assert "--alpha 0.3 1.0" in text and "--alpha 0.3 --alpha 1.0" in text
    assert "--sim-seed 1 2 3" in text


# ----- the README's own command lines -------------------------------------------------------
def _readme_experiment_lines() -> list[str]:
    """Every `transitnet experiment …` command of README's code blocks (continuations
    joined, comments dropped), without placeholders ("…")."""
    text = README.read_text(encoding="utf-8")
    lines, out, in_code = text.splitlines(), [], False
    i = 0
    while i < len(lines):
        ln = lines[i]
        if ln.startswith("```"):
            in_code = not in_code
        elif in_code and ln.strip().startswith("transitnet experiment"):
            cmd = ln
            while cmd.rstrip().endswith("\\") and i + 1 < len(lines):
                i += 1
                cmd = cmd.rstrip()[:-1] + " " + lines[i].strip()
            cmd = cmd.split("  #")[0].strip()
            if "…" not in cmd:
                out.append(cmd)
        i += 1
    return out


def _typed_grid(words: list[str]) -> dict:
    """The grid as a reader of the line sees it: the words after each list flag."""
    grid: dict = {k: [] for k in LIST_OPTIONS}
    current = None
    for w in words:
        if w.startswith("--"):
            current = w if w in grid else None
            continue
        if current is not None:
            grid[current].extend(x for x in w.split(",") if x)
            continue
    return grid


README_LINES = _readme_experiment_lines()


def test_readme_has_experiment_lines():
    assert len(README_LINES) >= 3


@pytest.mark.parametrize("line", README_LINES)
def test_readme_lines_parse_to_what_they_say(line, captured, tmp_path):
    words = shlex.split(line)[2:]  # after "transitnet experiment"
    words = [str(tmp_path / "out") if w.startswith("runs/") else w for w in words]
    # a single-value option's value is never a list value: drop them from the typed reading
    typed = _typed_grid([w for k, w in enumerate(words)
                         if not (k > 0 and words[k - 1] in SINGLE_VALUE and w[:2] != "--")])
    r = runner.invoke(app, ["experiment", *words])
    assert r.exit_code == 0, (line, r.output)
    grid = _grid(captured)
    s = captured["settings"]
    if typed["--alpha"]:
        assert grid["--alpha"] == tuple(float(a) for a in typed["--alpha"])
    if typed["--init"]:
        assert grid["--init"] == tuple(typed["--init"])
    if typed["--sim-seed"]:
        assert grid["--sim-seed"] == tuple(int(x) for x in typed["--sim-seed"])
    else:
        assert s.sim_seeds == (0,)
    budgets = [b if b == "existing" else int(b) for b in typed["--fleet-budget"]]
    assert list(grid["--fleet-budget"]) == budgets


SINGLE_VALUE = {"--city", "--designs", "--designers", "--eval-mode", "--ga-evaluations",
                "--ga-seconds", "--jobs", "--learned-samples", "--policies", "--policy",
                "--out", "--train-episodes", "--link-times", "--cost-per-vehicle-hour",
                "--cost-per-vehicle-km"}


# ----- a real run records the grid that was typed -------------------------------------------
def test_real_run_records_the_typed_grid(data_dir, tmp_path):
    out = tmp_path / "exp"
    r = runner.invoke(app, ["experiment", "--city", "sioux_falls", "--alpha", "0.3", "0.5",
                            "--init", "random", "--designers", "random_walk", "--designs", "1",
                            "--eval-mode", "fast", "--link-times", "free", "--no-maps",
                            "--sim-seed", "2", "5", "--out", str(out)])
    assert r.exit_code == 0, r.output
    meta = json.loads((out / "experiment.json").read_text())
    assert meta["sim_seeds"] == [2, 5]
    with open(out / "results.csv", newline="") as fh:
        rows = list(csv.DictReader(fh))
    assert sorted((row["alpha"], row["init"]) for row in rows) == [("0.3", "random"),
                                                                  ("0.5", "random")]
    for row in rows:  # both seeds evaluated, their mean is the row's reward
        per_seed = [float(row["reward.sim_seed_2"]), float(row["reward.sim_seed_5"])]
        assert float(row["reward"]) == pytest.approx(sum(per_seed) / 2)
    # summary.md: R_final over designs × seeds, mean ± sample std of the row's two seeds
    summary = (out / "summary.md").read_text()
    for row in rows:
        a, b = float(row["reward.sim_seed_2"]), float(row["reward.sim_seed_5"])
        mean, sd = (a + b) / 2, abs(a - b) / 2 ** 0.5  # sample std of two values
        section = summary.split(f"### α = {row['alpha']}")[1].split("###")[0]
        line = next(x for x in section.splitlines() if "designs × seeds" in x)
        assert line.endswith(f"| {mean:.2f} ± {sd:.2f} |"), line
