"""Hostile input (issue 17): text from files that must print as typed, legal but hostile JSON,
and messages that must name the file, line and value plainly.

Every case goes through the real command line (CliRunner) where a user would meet it; a city
folder is Sioux Falls copied into tmp_path with a city.json / existing_routes.json written by
the test.
"""

from __future__ import annotations

import json
import os
import shutil
from pathlib import Path

import numpy as np
import pytest
from typer.testing import CliRunner

from transitnet.cli.support import console as cli_console
from transitnet.cli import app
from transitnet.cli.errors import report_error
from transitnet.data import load_city
from transitnet.data.json_input import (MAX_INT_DIGITS, MAX_JSON_BYTES, MAX_JSON_DEPTH,
                                        parse_json_text, read_json_file)
from transitnet.outputs.console_text import one_line
from transitnet.errors import DataError, TransitnetError

runner = CliRunner()

# stops of Sioux Falls that are joined by road links (a valid route each)
ROUTE_NODES = [[1, 2, 6], [3, 4, 5], [1, 3, 12], [2, 6, 8], [10, 11, 12]]

MARKUP_NAMES = ["Route 6 [Express]", "[/]", "[bold red]x", "[link=http://x]y[/link]",
                "ends in a backslash \\"]
UNICODE_NAMES = ["Bus 🚌 :bus: :smile:", "שלום עולם", "خط الحافلة", "e\u0301te\u0301 n\u0303",
                 "家 ☃ ÅÉÎ"]
CONTROL_NAMES = [("line\nbreak", "line\\nbreak"), ("tab\there", "tab\\there"),
                 ("esc\x1b[31mred", "esc\\x1b[31mred"), ("bidi \u202eevil", "bidi \\u202eevil"),
                 ("cr\rhere", "cr\\rhere")]


@pytest.fixture(autouse=True)
def wide_consoles(monkeypatch):
    """Tables wide enough that no name is wrapped: the assertions look for whole names."""
    monkeypatch.setattr(cli_console, "_width", 400)


def make_city(tmp_path: Path, data_dir: Path, *, name=None, routes=None, folder="city",
              city_json_text: str | None = None, routes_text: str | None = None) -> Path:
    """Sioux Falls in tmp_path/folder with an optional city.json and existing_routes.json."""
    city = tmp_path / folder
    city.mkdir(parents=True)
    for f in ("nodes.csv", "links.csv", "demand.csv"):
        shutil.copy(data_dir / "sioux_falls" / f, city / f)
    if city_json_text is not None:
        (city / "city.json").write_text(city_json_text, encoding="utf-8")
    elif name is not None:
        (city / "city.json").write_text(json.dumps({"name": name}), encoding="utf-8")
    if routes_text is not None:
        (city / "existing_routes.json").write_text(routes_text, encoding="utf-8")
    elif routes is not None:
        (city / "existing_routes.json").write_text(
            json.dumps([{"name": n, "nodes": ROUTE_NODES[k % len(ROUTE_NODES)]}
                        for k, n in enumerate(routes)], indent=1), encoding="utf-8")
    return city


def flat(res) -> str:
    """The output with runs of white space as one space: a table's title wraps to its width."""
    return " ".join(res.output.split())


def one_error_line(res) -> str:
    """The single `error: ...` line of a refused command (exit 2, no traceback)."""
    assert res.exit_code == 2, res.output
    assert "Traceback" not in res.output
    lines = [ln for ln in res.output.splitlines() if ln.strip()]
    assert len(lines) == 1 and lines[0].startswith("error: "), res.output
    return lines[0][len("error: "):]


# ----------------------------------------------------------------------------------------------
# 1. text from files is shown as typed, never as markup
# ----------------------------------------------------------------------------------------------
@pytest.mark.parametrize("name", MARKUP_NAMES + UNICODE_NAMES)
def test_city_show_prints_a_city_name_as_typed(tmp_path, data_dir, name):
    city = make_city(tmp_path, data_dir, name=name)
    res = runner.invoke(app, ["city", "show", str(city)])
    assert res.exit_code == 0, res.output
    assert f"city {name}" in res.output
    res = runner.invoke(app, ["city", "show", str(city), "--json"])
    assert json.loads(res.stdout)["name"] == name


def test_network_check_prints_route_names_as_typed(tmp_path, data_dir):
    names = MARKUP_NAMES + UNICODE_NAMES
    city = make_city(tmp_path, data_dir, name="[/]", routes=names)
    res = runner.invoke(app, ["network", "check", "--city", str(city), "--routes", "existing"])
    assert res.exit_code == 0, res.output
    assert "[/]: 10 routes from existing" in res.output
    for n in names:
        assert n in res.output, n
    res = runner.invoke(app, ["network", "check", "--city", str(city), "--routes", "existing",
                              "--json"])
    assert [r["name"] for r in json.loads(res.stdout)["routes"]] == names


@pytest.mark.parametrize("raw, shown", CONTROL_NAMES)
def test_control_characters_in_names_are_shown_escaped(tmp_path, data_dir, raw, shown):
    city = make_city(tmp_path, data_dir, name=raw, routes=[raw, "plain"])
    for args in (["city", "show", str(city)],
                 ["network", "check", "--city", str(city), "--routes", "existing"]):
        res = runner.invoke(app, args)
        assert res.exit_code == 0, res.output
        assert shown in res.output
        assert raw not in res.output and "\x1b" not in res.output


def test_static_eval_and_simulate_titles_show_the_name(tmp_path, data_dir):
    city = make_city(tmp_path, data_dir, name="[bold]Sioux [/] Falls", routes=["[x]", "y"])
    res = runner.invoke(app, ["static-eval", "--city", str(city), "--routes", "existing"])
    assert res.exit_code == 0, res.output
    assert "static evaluation: [bold]Sioux [/] Falls, 2 routes" in flat(res)  # title may wrap
    out = tmp_path / "[red]out.json"
    res = runner.invoke(app, ["simulate", "--city", str(city), "--routes", "existing",
                              "--alpha", "0.3", "--link-times", "free", "--json", str(out)])
    assert res.exit_code == 0, res.output
    assert "[bold]Sioux [/] Falls: 2 routes from existing, α = 0.3" in flat(res)
    assert f"wrote {out}" in res.output and out.is_file()


def test_a_routes_file_in_a_folder_named_like_markup(tmp_path, data_dir):
    city = make_city(tmp_path, data_dir)
    folder = tmp_path / "[bold]" / "[/]"
    folder.mkdir(parents=True)
    routes = folder / "r.json"
    routes.write_text(json.dumps([{"name": "[i]a", "nodes": [1, 2, 6]}]))
    res = runner.invoke(app, ["static-eval", "--city", str(city), "--routes", str(routes)])
    assert res.exit_code == 0, res.output
    res = runner.invoke(app, ["network", "check", "--city", str(city), "--routes", str(routes),
                              "--n-routes", "1"])
    assert res.exit_code == 0, res.output
    assert f"routes from {routes}" in flat(res) and "[i]a" in res.output
    missing = folder / "[missing].json"
    msg = one_error_line(runner.invoke(app, ["static-eval", "--city", str(city), "--routes",
                                             str(missing)]))
    assert msg.startswith(str(missing))


@pytest.mark.parametrize("name", ["[/]", "[bold red]boom", "two\nlines", "emoji 🚌 :bus:",
                                  "עברית", "bad\\"])
def test_an_error_about_a_named_route_is_one_line_with_the_name(tmp_path, data_dir, name):
    routes = json.dumps([{"name": "fine", "nodes": [1, 2]}, {"name": name, "nodes": [1, 999]}])
    city = make_city(tmp_path, data_dir, routes_text=routes)
    msg = one_error_line(runner.invoke(app, ["city", "show", str(city)]))
    assert f"existing_routes.json, line 1: route {name!r}: unknown node id '999'" in msg


def test_report_error_is_one_line_whatever_the_message(capsys):
    report_error("a [/] b\nc [bold]d\x1b[0m \ud800 e\\")
    err = capsys.readouterr().err
    assert err == "error: a [/] b\\nc [bold]d\\x1b[0m \\ud800 e\\\n"


@pytest.mark.parametrize("text, expected", [
    ("plain", "plain"), ("a\nb", "a\\nb"), ("\x00\x07\x7f\x85", "\\x00\\x07\\x7f\\x85"),
    ("\u2028\u2029", "\\u2028\\u2029"), ("\u202e\u2066", "\\u202e\\u2066"),
    ("\udcff", "\\xff"), ("\ud800\udfff", "\\ud800\\udfff"),
    ("שלום e\u0301 🚌 \u200d", "שלום e\u0301 🚌 \u200d"),
])
def test_one_line_escapes_only_what_breaks_a_line(text, expected):
    assert one_line(text) == expected


@pytest.mark.parametrize("arg", ["", "   "])
def test_city_show_of_an_empty_name_says_so(arg):
    msg = one_error_line(runner.invoke(app, ["city", "show", arg]))
    assert msg.startswith("no city given (an empty name)") and "bloomington" in msg


def test_a_folder_name_that_is_not_utf8_becomes_a_printable_city_name(tmp_path, data_dir):
    folder = os.fsdecode(b"city\xff")  # what Python makes of such a name: a lone surrogate
    city = make_city(tmp_path, data_dir, folder=folder)
    assert load_city(city).name == "city\\xff"
    res = runner.invoke(app, ["city", "show", str(city)])
    assert res.exit_code == 0 and "city city\\xff" in res.output


def test_a_city_name_cannot_steer_a_policy_folder():
    from transitnet.learn.shipped import policy_name

    assert policy_name("bloomington", 0.3, "random") == "bloomington-a0.3-random"
    for name in ("[/]", "../../etc", "a/b\\c", "x\ny"):
        p = policy_name(name, 1.0, "random")
        assert "/" not in p and "\\" not in p and "\n" not in p and p.endswith("-a1.0-random")


# ----------------------------------------------------------------------------------------------
# 1b. unpaired surrogates: refused on loading, naming file, line and escape
# ----------------------------------------------------------------------------------------------
@pytest.mark.parametrize("text, esc, line", [
    ('[{"name": "ok", "nodes": [1, 2]},\n {"name": "bad \\ud800", "nodes": [1, 2]}]', "\\ud800", 2),
    ('[{"name": "x\\udc00", "nodes": [1, 2]}]', "\\udc00", 1),
    ('[\n{"name": "\\udc00\\ud800 reversed", "nodes": [1, 2]}]', "\\udc00", 2),
    ('[\n\n{"\\uDBFF": 1, "name": "key", "nodes": [1, 2]}]', "\\uDBFF", 3),
    ('[{"name": "a", "nodes": ["\\ud83d"]}]', "\\ud83d", 1),
])
def test_lone_surrogates_in_existing_routes_are_refused(tmp_path, data_dir, text, esc, line):
    city = make_city(tmp_path, data_dir, routes_text=text)
    msg = one_error_line(runner.invoke(app, ["city", "show", str(city)]))
    assert msg.startswith(f"{city / 'existing_routes.json'}, line {line}: text escape {esc}")
    assert "surrogate" in msg


def test_lone_surrogate_in_city_json_and_routes_file(tmp_path, data_dir):
    city = make_city(tmp_path, data_dir, city_json_text='{\n "name": "Sioux \\ud800 Falls"}')
    msg = one_error_line(runner.invoke(app, ["city", "show", str(city)]))
    assert msg.startswith(f"{city / 'city.json'}, line 2: text escape \\ud800")
    good = make_city(tmp_path, data_dir, folder="good")
    routes = tmp_path / "r.json"
    routes.write_text('[{"name": "r\\udfff", "nodes": [1, 2]}]')
    for cmd in (["network", "check"], ["static-eval"], ["simulate", "--alpha", "0.3"]):
        msg = one_error_line(runner.invoke(app, [*cmd, "--city", str(good), "--routes",
                                                 str(routes)]))
        assert msg.startswith(f"{routes}, line 1: text escape \\udfff")


def test_surrogate_pairs_and_escaped_backslashes_are_text(tmp_path, data_dir):
    text = json.dumps([{"name": "bus \U0001F68C", "nodes": [1, 2, 6]},  # written as \ud83d\ude8c
                       {"name": "\\ud800 is six characters", "nodes": [3, 4, 5]}])
    assert "\\ud83d\\ude8c" in text
    city = make_city(tmp_path, data_dir, routes_text=text)
    res = runner.invoke(app, ["network", "check", "--city", str(city), "--routes", "existing"])
    assert res.exit_code == 0, res.output
    assert "bus \U0001F68C" in res.output and "\\ud800 is six characters" in res.output


# ----------------------------------------------------------------------------------------------
# 2. legal but hostile JSON: one bounded reader for every file
# ----------------------------------------------------------------------------------------------
DEEP = "[" * 100_000 + "]" * 100_000


@pytest.mark.parametrize("text, line, match", [
    ('[{"name": "a",\n "nodes": ' + DEEP + "}]", 2, f"nested deeper than {MAX_JSON_DEPTH} levels"),
    ("\n\n" + DEEP, 3, "nested deeper than"),
    ('[{"name": "a", "nodes": [1, 2]},\n' + "{" * 50_000 + "}" * 50_000 + "]", 2, "nested deeper"),
    ('[{"name": "a",\n "nodes": [' + "1" * 5000 + ", 2]}]", 2, "number of 5000 digits"),
    ('[{"name": "a", "nodes": [-' + "9" * (MAX_INT_DIGITS + 1) + "]}]", 1,
     f"number of {MAX_INT_DIGITS + 1} digits"),
    ('[{"name": "a", "nodes": [1, 2],\n "x": NaN}]', 2, "NaN is not a number JSON allows"),
    ('[{"name": "a", "nodes": [1, 2]},\n\n {"name": "b", "nodes": [Infinity]}]', 3,
     "Infinity is not a number"),
    ('[{"name": "a", "nodes": [1, 2], "w": -Infinity}]', 1, "-Infinity is not a number"),
    ('[{"name": "a", "nodes": [1, 2], "w": 1e999}]', 1, "number 1e999 is out of range"),
    ('[{"name": "a", "nodes": [1, 2]},\n {"name": "b",\n  "nodes": [1, 2],\n  "nodes": [3, 4]}]',
     4, "duplicate key 'nodes'"),
    ('[{"name": "a", "nodes": [1, 2], "meta": {"k": 1,\n "k": 2}}]', 2, "duplicate key 'k'"),
    ('{"name": "a", "nodes": [1, 2]}', 1, "expected a JSON list of routes"),
    ('"routes"', 1, "expected a JSON list of routes"),
    ('[{"name": "a", "nodes": [1, 2]}\n x]', 2, "invalid JSON"),
])
def test_hostile_routes_files_are_one_line_naming_file_and_line(tmp_path, data_dir, text, line,
                                                                 match):
    good = make_city(tmp_path, data_dir)
    routes = tmp_path / "routes.json"
    routes.write_text(text)
    for cmd in (["network", "check"], ["static-eval"]):
        msg = one_error_line(runner.invoke(app, [*cmd, "--city", str(good), "--routes",
                                                 str(routes)]))
        assert msg.startswith(f"{routes}, line {line}: "), msg
        assert match in msg
    # the same file as a city's existing routes
    shutil.copy(routes, good / "existing_routes.json")
    msg = one_error_line(runner.invoke(app, ["city", "show", str(good)]))
    assert msg.startswith(f"{good / 'existing_routes.json'}, line {line}: ") and match in msg


@pytest.mark.parametrize("text, line, match", [
    ('{"name": "x",\n "constraints": ' + DEEP + "}", 2, "nested deeper than"),
    ('{"name": "x", "constraints": {"n_routes": 1' + "0" * 200 + "}}", 1, "number of 201 digits"),
    ('{"name": "x",\n\n "transit_center": NaN}', 3, "NaN is not a number"),
    ('{"name": "x",\n "name": "y"}', 2, "duplicate key 'name'"),
    ('[{"name": "x"}]', 1, "expected a JSON object"),
    ('{"name": 5}', None, "name must be a non-empty string, got 5"),
    ('{"name": ""}', None, "name must be a non-empty string"),
])
def test_hostile_city_json(tmp_path, data_dir, text, line, match):
    city = make_city(tmp_path, data_dir, city_json_text=text)
    msg = one_error_line(runner.invoke(app, ["city", "show", str(city)]))
    where = f"{city / 'city.json'}" + (f", line {line}" if line else "")
    assert msg.startswith(where + ": ") and match in msg, msg


def test_a_file_over_the_size_limit_is_refused_before_reading(tmp_path, data_dir):
    good = make_city(tmp_path, data_dir)
    routes = tmp_path / "huge.json"
    with open(routes, "wb") as f:  # sparse: no disk used, and never read
        f.truncate(MAX_JSON_BYTES + 1)
    msg = one_error_line(runner.invoke(app, ["network", "check", "--city", str(good),
                                             "--routes", str(routes)]))
    assert msg == (f"{routes}: file of 64.0 MiB is larger than the 64 MiB a JSON input may be")
    shutil.move(routes, good / "existing_routes.json")
    msg = one_error_line(runner.invoke(app, ["city", "show", str(good)]))
    assert "larger than the 64 MiB" in msg
    # the limit is a parameter of the one reader
    small = tmp_path / "small.json"
    small.write_text("[1, 2, 3]")
    with pytest.raises(DataError, match="larger than the 4.76837e-06 MiB"):
        read_json_file(small, max_bytes=5)
    assert read_json_file(small, max_bytes=9)[0] == [1, 2, 3]


@pytest.mark.parametrize("text", [DEEP, '{"city": "x", "city": "y"}', '{"a": NaN}',
                                  '{"seed": ' + "7" * 5000 + "}", '{"seed": 1e999}', "[1, 2]"])
def test_a_hostile_experiment_json_is_one_line_and_nothing_is_run(tmp_path, data_dir, text):
    from transitnet.experiments.run_folder import read_record

    out = tmp_path / "exp"
    out.mkdir()
    meta = out / "experiment.json"
    meta.write_text(text)
    with pytest.raises(TransitnetError) as info:
        read_record(meta)
    assert str(info.value).startswith(f"{meta}") and "another --out folder" in str(info.value)
    msg = one_error_line(runner.invoke(app, ["experiment", "--city", "mandl", "--alpha", "0.3",
                                             "--init", "random", "--designs", "1",
                                             "--designers", "random_walk", "--eval-mode",
                                             "fast", "--out", str(out)]))
    assert msg.startswith(f"{meta}")
    assert [p.name for p in out.iterdir() if p.name != ".lock"] == ["experiment.json"]


@pytest.mark.parametrize("text, match", [
    (DEEP, "nested deeper"), ('{"sets": {}, "sets": {}}', "duplicate key 'sets'"),
    ('{"sets": {"a": {"cost": ' + "1" * 4400 + "}}}", "number of 4400 digits"),
    ('{"sets": {}, "wall_s": Infinity}', "Infinity is not a number"),
])
def test_a_hostile_benchmark_record_is_a_damaged_record(tmp_path, text, match):
    from transitnet.experiments.benchmark import finished_run

    (tmp_path / "runs").mkdir()
    path = tmp_path / "runs" / "k.json"
    path.write_text(text)
    rec, probs = finished_run(tmp_path, "k", city=None)
    assert rec is None and len(probs) == 1
    assert probs[0].startswith(f"{path}: damaged record") and match in probs[0]


@pytest.mark.parametrize("text, match", [
    (DEEP, "nested deeper"), ('{"alpha": 1, "alpha": 2}', "duplicate key"),
    ('{"alpha": ' + "1" * 4400 + "}", "digits"), ('["meta"]', "expected a JSON object"),
])
def test_policy_meta_and_training_config_use_the_bounded_reader(tmp_path, text, match):
    with pytest.raises(DataError, match=match) as info:
        parse_json_text(text, "policy.pt (meta)", expect=dict, allow_nan=True)
    assert str(info.value).startswith("policy.pt (meta)")
    assert parse_json_text('{"x": NaN}', "m", allow_nan=True)["x"] != 0  # NaN where allowed
    from transitnet.learn.shipped import POLICY_FILE, SHIPPED_DIR, ship_policy

    run = tmp_path / "run"
    run.mkdir()
    shutil.copy(SHIPPED_DIR / "bloomington-a0.3-random" / POLICY_FILE, run / POLICY_FILE)
    (run / "config.json").write_text(text)
    with pytest.raises(TransitnetError, match=match) as info:
        ship_policy(run, dest=tmp_path / "dest")
    assert str(info.value).startswith(f"{run / 'config.json'}")
    assert not (tmp_path / "dest").exists()


def test_ordinary_json_reads_as_before(tmp_path):
    text = ('\ufeff[{"name": "a", "nodes": [1, "2", -3, 4.5e2, 1e-3, true, null],'
            ' "nested": ' + "[" * MAX_JSON_DEPTH_MINUS + "]" * MAX_JSON_DEPTH_MINUS + "}]")
    p = tmp_path / "ok.json"
    p.write_text(text, encoding="utf-8")
    data, _ = read_json_file(p, expect=list)
    assert data[0]["nodes"] == [1, "2", -3, 450.0, 0.001, True, None]
    big = 10 ** MAX_INT_DIGITS - 1  # the longest integer allowed
    assert parse_json_text(f"[{big}]", "x") == [big]


MAX_JSON_DEPTH_MINUS = MAX_JSON_DEPTH - 2  # the list and its object are two levels


# ----------------------------------------------------------------------------------------------
# 3. messages that say plainly what is wrong, and where
# ----------------------------------------------------------------------------------------------
@pytest.mark.parametrize("volume", ["-3.0", "-1e-9", "-7"])
def test_negative_demand_is_the_files_number(tmp_path, data_dir, volume):
    city = make_city(tmp_path, data_dir)
    path = city / "demand.csv"
    lines = path.read_text().splitlines()
    lines[4] = ",".join(lines[4].split(",")[:2] + [volume])
    path.write_text("\n".join(lines) + "\n")
    msg = one_error_line(runner.invoke(app, ["city", "show", str(city)]))
    assert msg == f"{path}, line 5: negative demand {volume!r}"


def test_numpy_scalars_are_plain_numbers_in_messages():
    from transitnet.data.city import DesignConstraints
    from transitnet.network.service import validate_alpha
    from transitnet.network.static_eval import StaticObjective

    for bad in (np.float64(1.5), np.float32(-0.5), np.float64("nan")):
        with pytest.raises(TransitnetError) as info:
            validate_alpha(bad)
        assert "np." not in str(info.value) and "got " in str(info.value)
    with pytest.raises(ValueError) as info:
        DesignConstraints(n_routes=np.int64(0))
    assert str(info.value) == "n_routes must be a whole number >= 1, got 0"
    with pytest.raises(TransitnetError) as info:
        StaticObjective.for_city(None, np.float64(2.0))
    assert str(info.value) == "objective weight must be in [0, 1], got 2.0"


def test_a_gap_filled_route_that_crosses_itself_names_the_file_and_line(tmp_path, data_dir):
    """Stops 1, 24, 2 are not adjacent; the road paths between them pass nodes twice."""
    text = ('[{"name": "fine", "nodes": [1, 2, 6]},\n'
            ' {"name": "[loop]",\n  "nodes": [1, 24, 2]}]')
    city = make_city(tmp_path, data_dir, routes_text=text)
    res = runner.invoke(app, ["city", "show", str(city)])  # loading: warnings with the line
    assert res.exit_code == 0, res.output
    assert "existing_routes.json, line 3: route '[loop]': stops 1 -> 24 are not adjacent" \
        in res.output
    rpath = city / "existing_routes.json"
    for cmd in (["network", "check"], ["static-eval"],
                ["simulate", "--alpha", "0.3", "--link-times", "free"]):
        msg = one_error_line(runner.invoke(app, [*cmd, "--city", str(city), "--routes",
                                                 "existing"]))
        assert msg.startswith(f"{rpath}, line 3: route '[loop]': node ")
        assert "appears more than once" in msg and "1 -> 3 -> 12 -> 13 -> 24" in msg
        assert "list more of its stops" in msg


def test_stops_with_no_road_between_them_name_the_file_and_line(tmp_path, data_dir):
    city = make_city(tmp_path, data_dir, routes_text='[\n{"name": "r", "nodes": [1, 99]}]')
    with open(city / "nodes.csv", "a") as f:
        f.write("99,0.0,0.0\n")
    msg = one_error_line(runner.invoke(app, ["city", "show", str(city),
                                             "--allow-disconnected"]))
    assert msg == (f"{city / 'existing_routes.json'}, line 2: route 'r': no road between "
                   f"consecutive stops '1' and '99'")
