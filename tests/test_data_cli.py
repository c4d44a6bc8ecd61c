"""`transitnet city show`: the summary table, --json, and one-line errors with exit code 2."""

from __future__ import annotations

import json
import shutil

import pytest
from typer.testing import CliRunner

from transitnet.cli import app

runner = CliRunner()


def _show(*args):
    return runner.invoke(app, ["city", "show", *args])


def test_city_show_bloomington_table(data_dir):
    r = _show("bloomington")
    assert r.exit_code == 0, r.output
    out = r.stdout
    for fact in ("143", "243", "5737", "9,181", "node 1: 344", "node 129: 1,681", "16", "96",
                 "3 West"):
        assert fact in out, fact
    assert "Traceback" not in r.output


def test_city_show_bloomington_json(data_dir):
    r = _show("bloomington", "--json")
    assert r.exit_code == 0, r.output
    s = json.loads(r.stdout)
    assert {"nodes", "links", "od_pairs", "total_demand", "routes"} <= set(s)
    assert (s["nodes"], s["links"], s["od_pairs"], s["routes"]) == (143, 243, 5737, 16)
    assert s["total_demand"] == pytest.approx(9181)
    assert s["max_origin"] == {"node": "1", "demand": 344.0}
    assert s["max_destination"] == {"node": "129", "demand": 1681.0}
    assert s["transit_center"] == "96"
    assert any("3 West" in w for w in s["warnings"])


def test_city_show_mandl_json(data_dir):
    r = _show("mandl", "--json")
    assert r.exit_code == 0, r.output
    s = json.loads(r.stdout)
    assert (s["nodes"], s["links"], s["routes"]) == (15, 21, 0)
    assert s["total_demand"] == pytest.approx(15570)


def test_city_show_mandl_table(data_dir):
    r = _show("mandl")
    assert r.exit_code == 0, r.output
    assert "15,570" in r.stdout and "21" in r.stdout


def test_city_show_sioux_falls(data_dir):
    r = _show("sioux_falls", "--json")
    assert r.exit_code == 0, r.output
    s = json.loads(r.stdout)
    assert (s["nodes"], s["links"]) == (24, 38)
    assert s["total_demand"] == pytest.approx(36060)
    r = _show("sioux_falls")
    assert r.exit_code == 0 and "36,060" in r.stdout


def test_city_show_folder_path(data_dir, tmp_path):
    folder = tmp_path / "my_city"
    shutil.copytree(data_dir / "bloomington", folder)
    r = _show(str(folder), "--json")
    assert r.exit_code == 0, r.output
    s = json.loads(r.stdout)
    assert s["name"] == "my_city"
    assert (s["nodes"], s["links"], s["od_pairs"], s["routes"]) == (143, 243, 5737, 16)


def _malformed(data_dir, tmp_path):
    # a deep path: the message must stay on one line even when longer than the terminal
    folder = tmp_path / ("deeply_nested_folder_name_" * 3) / "bad_city"
    shutil.copytree(data_dir / "bloomington", folder)
    p = folder / "links.csv"
    lines = p.read_text().split("\n")
    f = lines[4].split(",")
    f[1] = "999"
    lines[4] = ",".join(f)
    p.write_text("\n".join(lines))
    return folder, p


def test_city_show_malformed_folder(data_dir, tmp_path):
    folder, p = _malformed(data_dir, tmp_path)
    for extra in ([], ["--json"]):
        r = _show(str(folder), *extra)
        assert r.exit_code == 2, r.output
        assert r.stdout == ""
        err = r.stderr.strip()
        assert "\n" not in err, err
        assert err.startswith("error:")
        assert str(p) in err and "line 5" in err and "'999'" in err
        assert "Traceback" not in r.output
        assert r.exception is None or isinstance(r.exception, SystemExit)


def test_city_show_markup_like_values_are_printed_verbatim(data_dir, tmp_path):
    folder = tmp_path / "c"
    shutil.copytree(data_dir / "bloomington", folder)
    p = folder / "demand.csv"
    lines = p.read_text().split("\n")
    lines[9] = "1,[bold]x[/bold],3"
    p.write_text("\n".join(lines))
    r = _show(str(folder))
    assert r.exit_code == 2
    assert "'[bold]x[/bold]'" in r.stderr and "line 10" in r.stderr


def test_city_show_unknown_city(data_dir):
    r = _show("atlantis")
    assert r.exit_code == 2
    assert "unknown city 'atlantis'" in r.stderr
    assert "\n" not in r.stderr.strip()
    assert "Traceback" not in r.output
