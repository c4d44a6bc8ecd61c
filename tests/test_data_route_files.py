"""Route files: every rule error names the file and the route's line, also in long files;
an empty route list is refused everywhere."""

from __future__ import annotations

import json
import random
import re

import pytest
from typer.testing import CliRunner

from transitnet.cli import app
from transitnet.data.loaders import _json_list_item_lines, read_route_file
from transitnet.errors import DataError

runner = CliRunner()


def _reference_lines(text: str) -> list[int]:
    """Line of each route's "nodes" key, by the obvious quadratic count (a test oracle)."""
    return [text.count("\n", 0, m.start()) + 1 for m in re.finditer(r'"nodes"\s*:', text)]


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_line_numbers_of_many_routes_in_mixed_layouts(seed):
    """3,000 routes laid out at random (one per line, indented over several lines, blank lines):
    every route's line is the line of its "nodes" key."""
    rng = random.Random(seed)
    parts = []
    for k in range(3000):
        nodes = json.dumps([str(rng.randint(1, 15)) for _ in range(rng.randint(1, 4))])
        style = rng.randrange(4)
        if style == 0:
            parts.append(f'{{"name": "r{k}", "nodes": {nodes}}}')
        elif style == 1:
            parts.append(f'{{\n  "name": "r{k}",\n  "nodes": {nodes}\n}}')
        elif style == 2:
            parts.append(f'{{"nodes":\n {nodes}, "name": "r{k}"}}\n\n')
        else:
            parts.append(f'{{\n\n "name": "nodes: r{k}",\n\n\n "nodes" : {nodes}}}')
    text = "[\n" + ",\n".join(parts) + "\n]\n"
    lines = _json_list_item_lines(text)
    assert len(lines) == 3000
    assert lines == _reference_lines(text)


def test_an_error_in_a_long_file_names_its_line(tmp_path, data_dir):
    from transitnet.data import load_city

    city = load_city("mandl")
    routes = [{"name": f"r{k}", "nodes": ["1", "2"]} for k in range(20_000)]
    routes[-2]["nodes"] = ["1", "no-such-node"]
    f = tmp_path / "long.json"
    f.write_text(json.dumps(routes, indent=2))
    with pytest.raises(DataError) as info:
        read_route_file(f, city)
    expected = _reference_lines(f.read_text())[-2]
    assert info.value.line == expected and f"line {expected}:" in str(info.value)


@pytest.mark.parametrize("nodes, match", [
    (["1", "2", "3", "2"], "node 2 appears more than once"),
    (["1", "15"], "consecutive nodes 1 and 15 are not joined by a road link"),
    (["1"], "needs at least 2 nodes, has 1"),
])
@pytest.mark.parametrize("command", [["network", "check"], ["static-eval"],
                                     ["simulate", "--alpha", "0.3"]])
def test_route_rule_errors_name_file_and_line(tmp_path, command, nodes, match):
    f = tmp_path / "r.json"
    f.write_text('[\n {"name": "ok",\n  "nodes": ["1", "2"]},\n {"name": "bad",\n  "nodes": '
                 + json.dumps(nodes) + "}\n]\n")
    res = runner.invoke(app, [*command, "--city", "mandl", "--routes", str(f)])
    assert res.exit_code == 2, res.output
    assert f"{f}, line 5: route 'bad': " in res.output and re.search(match, res.output)
    assert "Traceback" not in res.output


@pytest.mark.parametrize("command", [["network", "check"], ["static-eval"],
                                     ["simulate", "--alpha", "0.3"]])
def test_an_empty_route_list_is_refused_everywhere(tmp_path, command):
    f = tmp_path / "empty.json"
    f.write_text("[]\n")
    res = runner.invoke(app, [*command, "--city", "mandl", "--routes", str(f)])
    assert res.exit_code == 2
    assert f"{f}, line 1: no routes: the file holds an empty list" in res.output
    assert "nan" not in res.output.lower()


def test_existing_routes_file_with_a_repeated_stop_names_its_line(tmp_path, data_dir):
    import shutil

    from transitnet.data import load_city_folder

    city = tmp_path / "bloom"
    shutil.copytree(data_dir / "bloomington", city)
    f = city / "existing_routes.json"
    routes = json.loads(f.read_text())
    routes[3]["nodes"] = routes[3]["nodes"][:3] + routes[3]["nodes"][:1]
    f.write_text(json.dumps(routes, indent=1))
    with pytest.raises(DataError, match="appears more than once") as info:
        load_city_folder(city)
    assert info.value.line == _reference_lines(f.read_text())[3]
