"""Outputs never overwrite inputs, and a bad output path is refused before the run."""

from __future__ import annotations

import json
import os
import shutil

import pytest
from typer.testing import CliRunner

from transitnet.cli import app
from transitnet.errors import TransitnetError
from transitnet.cli.io_guard import refuse_overwriting_inputs

runner = CliRunner()
MANDL_ROUTES = [["12", "4"], ["5", "4", "2", "1"], ["11", "10", "7", "15", "8", "6", "3", "2"],
                ["11", "13"], ["13", "14"], ["9", "15"]]


@pytest.fixture
def routes_file(tmp_path):
    f = tmp_path / "routes.json"
    f.write_text(json.dumps([{"name": f"r{k}", "nodes": r} for k, r in enumerate(MANDL_ROUTES)]))
    return f


def _simulate(city, routes, json_out):
    return runner.invoke(app, ["simulate", "--city", str(city), "--routes", str(routes),
                               "--alpha", "0.3", "--json", str(json_out)])


def test_simulate_refuses_to_write_over_its_routes_file(routes_file, tmp_path):
    before = routes_file.read_bytes()
    res = _simulate("mandl", routes_file, routes_file)
    assert res.exit_code == 2, res.output
    assert "is an input of this command" in res.output and "Traceback" not in res.output
    assert routes_file.read_bytes() == before
    # the same file through a symbolic link, and through a hard link
    (tmp_path / "link.json").symlink_to(routes_file)
    os.link(routes_file, tmp_path / "hard.json")
    for other in ("link.json", "hard.json"):
        res = _simulate("mandl", tmp_path / other, routes_file)
        assert res.exit_code == 2 and "is an input" in res.output, other
        res = _simulate("mandl", routes_file, tmp_path / other)
        assert res.exit_code == 2 and "is an input" in res.output, other
    assert routes_file.read_bytes() == before


def test_simulate_refuses_to_write_over_a_city_data_file(data_dir, tmp_path):
    city = tmp_path / "bloom"
    shutil.copytree(data_dir / "bloomington", city)
    for name in ("demand.csv", "existing_routes.json"):
        before = (city / name).read_bytes()
        res = _simulate(city, "existing", city / name)
        assert res.exit_code == 2 and "is an input of this command" in res.output, res.output
        assert (city / name).read_bytes() == before


def test_a_new_output_beside_the_inputs_is_fine(routes_file, tmp_path):
    res = _simulate("mandl", routes_file, tmp_path / "metrics.json")
    assert res.exit_code == 0, res.output
    assert json.loads((tmp_path / "metrics.json").read_text())["city"] == "mandl"


def test_bad_output_paths_are_one_line_before_the_run(routes_file, tmp_path):
    (tmp_path / "folder").mkdir()
    cases = {tmp_path / "folder": "is a folder, expected a file",
             routes_file / "x.json": "is a file, not a folder",
             tmp_path / "missing" / "x.json": "does not exist"}
    for out, expected in cases.items():
        res = _simulate("mandl", routes_file, out)
        assert res.exit_code == 2 and expected in res.output, (out, res.output)
        assert "service rate" not in res.output  # refused before simulating


def test_refuse_overwriting_inputs_unit(tmp_path):
    a = tmp_path / "a.json"
    a.write_text("[]")
    refuse_overwriting_inputs(tmp_path / "b.json", [a, None])  # a new file: fine
    refuse_overwriting_inputs(None, [a])
    with pytest.raises(TransitnetError, match="--out-file .*a.json: is an input"):
        refuse_overwriting_inputs(tmp_path / "sub" / ".." / "a.json", [a], option="--out-file")
