"""Validation of malformed city data: every error names the file, the line and the value.

Each malformed fixture is made in tmp_path by copying the real dataset files and corrupting one
line, so the rest of the file stays realistic. Line numbers are 1-based with the CSV header on
line 1.
"""

from __future__ import annotations

import json
import re
import shutil
import warnings
from pathlib import Path

import numpy as np
import pytest

from transitnet.data import load_city, load_city_folder, load_mumford
from transitnet.errors import DataError


# ----------------------------------------------------------------------------------------------
# helpers
# ----------------------------------------------------------------------------------------------
@pytest.fixture
def bloom(tmp_path, data_dir) -> Path:
    """A fresh copy of the Bloomington city folder."""
    dst = tmp_path / "bloom"
    shutil.copytree(data_dir / "bloomington", dst)
    return dst


@pytest.fixture
def mumford(tmp_path, data_dir) -> Path:
    dst = tmp_path / "mumford"
    dst.mkdir()
    for f in (data_dir / "mumford").glob("*.txt"):
        shutil.copy(f, dst / f.name)
    return dst


def lines_of(path: Path) -> list[str]:
    return path.read_text().split("\n")


def set_line(path: Path, lineno: int, text: str) -> None:
    """Replace 1-based line `lineno` of `path` with `text`."""
    lines = lines_of(path)
    lines[lineno - 1] = text
    path.write_text("\n".join(lines))


def set_field(path: Path, lineno: int, col: int, value: str) -> str:
    """Replace CSV field `col` of line `lineno`; returns the original field."""
    lines = lines_of(path)
    fields = lines[lineno - 1].split(",")
    old = fields[col]
    fields[col] = value
    lines[lineno - 1] = ",".join(fields)
    path.write_text("\n".join(lines))
    return old


def append_line(path: Path, text: str) -> int:
    """Append a line; returns its 1-based number."""
    body = path.read_text().rstrip("\n")
    path.write_text(body + "\n" + text + "\n")
    return body.count("\n") + 2


def load(folder: Path, **kw):
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", UserWarning)
        return load_city_folder(folder, **kw)


def expect_error(fn, file: Path, line: int | None, value: str | None, *, match: str = ""):
    """Run fn, expect a DataError naming file, line and value; return the error."""
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", UserWarning)
        with pytest.raises(DataError) as info:
            fn()
    err = info.value
    msg = str(err)
    assert err.file is not None and Path(err.file).name == file.name, msg
    assert str(file) in msg, msg
    if line is not None:
        assert err.line == line, msg
        assert f"line {line}:" in msg, msg
    if value is not None:
        assert value in msg, msg
    if match:
        assert re.search(match, msg), msg
    assert "\n" not in msg, msg  # one line for the CLI
    return err


def routes_nodes_line(path: Path, k: int) -> int:
    """Line of the k-th (0-based) '"nodes"' key, found by scanning the lines."""
    hits = [i for i, ln in enumerate(lines_of(path), 1) if '"nodes"' in ln]
    return hits[k]


def edit_route(path: Path, k: int, nodes) -> int:
    """Rewrite route k's node list in place (same line); returns its line."""
    ln = routes_nodes_line(path, k)
    lines = lines_of(path)
    prefix = lines[ln - 1].split('"nodes"')[0]
    lines[ln - 1] = prefix + '"nodes": ' + json.dumps(nodes)
    path.write_text("\n".join(lines))
    return ln


# ----------------------------------------------------------------------------------------------
# the copy itself loads (so every failure below is caused by the corruption)
# ----------------------------------------------------------------------------------------------
def test_unmodified_copy_loads(bloom):
    city = load(bloom)
    assert (city.n_nodes, city.n_links, len(city.existing_routes)) == (143, 243, 16)


# ----------------------------------------------------------------------------------------------
# nodes.csv
# ----------------------------------------------------------------------------------------------
def test_duplicate_node_id(bloom):
    p = bloom / "nodes.csv"
    assert lines_of(p)[1].split(",")[0] == "1"
    set_field(p, 10, 0, "1")
    err = expect_error(lambda: load(bloom), p, 10, "'1'", match="duplicate node id")
    assert "first on line 2" in str(err)


def test_non_numeric_coordinate(bloom):
    p = bloom / "nodes.csv"
    set_field(p, 7, 2, "north")
    expect_error(lambda: load(bloom), p, 7, "'north'", match=r"\by\b")


def test_empty_node_name(bloom):
    p = bloom / "nodes.csv"
    set_field(p, 12, 0, "")
    expect_error(lambda: load(bloom), p, 12, None, match="empty node name")


def test_missing_nodes_column(bloom):
    p = bloom / "nodes.csv"
    set_line(p, 1, "name,x,lat")
    expect_error(lambda: load(bloom), p, 1, "'y'", match="missing column")


def test_csv_row_with_too_many_fields(bloom):
    p = bloom / "nodes.csv"
    set_line(p, 20, lines_of(p)[19] + ",7")
    expect_error(lambda: load(bloom), p, 20, None, match="cannot parse CSV")


def test_utf8_bom_header_is_accepted(bloom):
    p = bloom / "nodes.csv"
    p.write_bytes(b"\xef\xbb\xbf" + p.read_bytes())
    assert load(bloom).n_nodes == 143


# ----------------------------------------------------------------------------------------------
# links.csv
# ----------------------------------------------------------------------------------------------
def test_link_unknown_start_node(bloom):
    p = bloom / "links.csv"
    set_field(p, 5, 1, "999")
    expect_error(lambda: load(bloom), p, 5, "'999'", match="unknown node id.*'start'")


def test_link_unknown_end_node(bloom):
    p = bloom / "links.csv"
    set_field(p, 200, 2, "X17")
    expect_error(lambda: load(bloom), p, 200, "'X17'", match="unknown node id.*'end'")


def test_self_loop(bloom):
    p = bloom / "links.csv"
    start = lines_of(p)[6].split(",")[1]
    set_field(p, 7, 2, start)
    expect_error(lambda: load(bloom), p, 7, repr(start), match="self-loop")


def test_duplicate_link_same_direction(bloom):
    p = bloom / "links.csv"
    first = lines_of(p)[1].split(",")  # 1,1,3,2060.0,13.89
    ln = append_line(p, ",".join(["9001", first[1], first[2], "100", "13.89"]))
    assert ln == 245
    err = expect_error(lambda: load(bloom), p, 245, f"{first[1]!r} -> {first[2]!r}",
                       match="duplicate link")
    assert "first on line 2" in str(err)


def test_duplicate_link_opposite_direction_different_length(bloom):
    p = bloom / "links.csv"
    first = lines_of(p)[1].split(",")
    ln = append_line(p, ",".join(["9001", first[2], first[1], "999.0", first[4]]))
    expect_error(lambda: load(bloom), p, ln, "'9001'", match="opposite-direction link on line 2")


def test_opposite_direction_copy_is_merged_with_warning(bloom):
    """A directed file lists each road twice (Sioux Falls); identical reverse rows merge."""
    p = bloom / "links.csv"
    first = lines_of(p)[1].split(",")
    append_line(p, ",".join(["9001", first[2], first[1], first[3], first[4]]))
    city = load(bloom)
    assert city.n_links == 243
    assert any("merged" in w for w in city.warnings)


def test_duplicate_link_name(bloom):
    p = bloom / "links.csv"
    ids = [ln.split(",")[0] for ln in lines_of(p)[1:] if ln]
    city = load(bloom)
    # a pair of nodes that no link joins
    i, j = map(int, np.argwhere(city.link_id_matrix + np.eye(city.n_nodes, dtype=int) < 0)[0])
    ln = append_line(p, ",".join([ids[3], city.node_ids[i], city.node_ids[j], "50", "13.89"]))
    err = expect_error(lambda: load(bloom), p, ln, repr(ids[3]), match="duplicate link name")
    assert "first on line 5" in str(err)


@pytest.mark.parametrize("bad", ["0", "-12.5", "0.0"])
def test_non_positive_length(bloom, bad):
    p = bloom / "links.csv"
    set_field(p, 8, 3, bad)
    expect_error(lambda: load(bloom), p, 8, repr(bad), match="non-positive length")


@pytest.mark.parametrize("bad", ["0", "-1"])
def test_non_positive_speed(bloom, bad):
    p = bloom / "links.csv"
    set_field(p, 9, 4, bad)
    expect_error(lambda: load(bloom), p, 9, repr(bad), match="non-positive free_flow_speed")


def test_non_numeric_length(bloom):
    p = bloom / "links.csv"
    set_field(p, 33, 3, "long")
    expect_error(lambda: load(bloom), p, 33, "'long'", match="length is not a finite number")


def test_missing_length_value(bloom):
    p = bloom / "links.csv"
    set_field(p, 34, 3, "")
    expect_error(lambda: load(bloom), p, 34, None, match="missing length")


def test_missing_links_column(bloom):
    p = bloom / "links.csv"
    set_line(p, 1, "name,start,finish,length,free_flow_speed")
    expect_error(lambda: load(bloom), p, 1, "'end'", match="missing column")


def test_missing_speed_column_uses_default(bloom):
    p = bloom / "links.csv"
    rows = [",".join(ln.split(",")[:4]) for ln in lines_of(p)]
    p.write_text("\n".join(rows))
    city = load(bloom)
    assert np.allclose(city.link_speed, 13.89)


def test_blank_lines_keep_line_numbers(bloom):
    """Blank lines count: an error after them still names the true file line."""
    p = bloom / "links.csv"
    lines = lines_of(p)
    lines[1:1] = ["", "  "]  # lines 2 and 3 are blank now, old line 5 is line 7
    p.write_text("\n".join(lines))
    assert load(bloom).n_links == 243
    set_field(p, 7, 3, "-4")
    expect_error(lambda: load(bloom), p, 7, "'-4'", match="non-positive length")


def test_disconnected_graph(bloom):
    p = bloom / "nodes.csv"
    append_line(p, "lonely,500000.0,4300000.0")
    expect_error(lambda: load(bloom), bloom / "links.csv", None, "'lonely'",
                 match="disconnected: 2 components")


def test_disconnected_graph_allowed_with_warning(bloom):
    append_line(bloom / "nodes.csv", "lonely,500000.0,4300000.0")
    city = load(bloom, allow_disconnected=True)
    assert city.n_nodes == 144
    assert any("disconnected" in w and "lonely" in w for w in city.warnings)
    # also through the registry entry point with a path
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", UserWarning)
        assert load_city(bloom, allow_disconnected=True).n_nodes == 144


# ----------------------------------------------------------------------------------------------
# demand.csv
# ----------------------------------------------------------------------------------------------
def test_demand_unknown_origin(bloom):
    p = bloom / "demand.csv"
    set_field(p, 100, 0, "777")
    expect_error(lambda: load(bloom), p, 100, "'777'", match="unknown node id.*'orig'")


def test_demand_unknown_destination(bloom):
    p = bloom / "demand.csv"
    set_field(p, 5000, 1, "abc")
    expect_error(lambda: load(bloom), p, 5000, "'abc'", match="unknown node id.*'dest'")


def test_negative_demand(bloom):
    p = bloom / "demand.csv"
    set_field(p, 50, 2, "-3")
    expect_error(lambda: load(bloom), p, 50, "-3", match="negative demand")


@pytest.mark.parametrize("bad", ["nan", "NaN", "inf"])
def test_nan_demand(bloom, bad):
    p = bloom / "demand.csv"
    set_field(p, 51, 2, bad)
    expect_error(lambda: load(bloom), p, 51, repr(bad), match="not a finite number")


@pytest.mark.parametrize("bad", ["lots", "3 trips", "1,5"])
def test_non_numeric_demand(bloom, bad):
    p = bloom / "demand.csv"
    if bad == "1,5":  # an extra comma: a parse error on that line
        set_field(p, 52, 2, bad)
        expect_error(lambda: load(bloom), p, 52, None, match="cannot parse CSV")
        return
    set_field(p, 52, 2, bad)
    expect_error(lambda: load(bloom), p, 52, repr(bad), match="volume is not a finite number")


def test_duplicate_od_pair(bloom):
    p = bloom / "demand.csv"
    o, d, _ = lines_of(p)[1].split(",")
    ln = append_line(p, f"{o},{d},7")
    expect_error(lambda: load(bloom), p, ln, f"'{o}' -> '{d}'", match="duplicate OD pair")


def test_missing_demand_column(bloom):
    p = bloom / "demand.csv"
    set_line(p, 1, "orig,dest,trips")
    expect_error(lambda: load(bloom), p, 1, "'volume'", match="missing column")


def test_orig_node_dest_node_header_accepted(bloom, bloomington):
    p = bloom / "demand.csv"
    set_line(p, 1, "orig_node,dest_node,volume")
    city = load(bloom)
    assert np.array_equal(city.demand, bloomington.demand)


# ----------------------------------------------------------------------------------------------
# missing files, city.json
# ----------------------------------------------------------------------------------------------
@pytest.mark.parametrize("fname", ["nodes.csv", "links.csv", "demand.csv"])
def test_missing_file(bloom, fname):
    (bloom / fname).unlink()
    expect_error(lambda: load(bloom), bloom / fname, None, None, match="file not found")


def test_empty_file(bloom):
    (bloom / "demand.csv").write_text("")
    expect_error(lambda: load(bloom), bloom / "demand.csv", None, None, match="empty")


def test_missing_routes_file_means_no_routes(bloom):
    (bloom / "existing_routes.json").unlink()
    city = load(bloom)
    assert city.existing_routes == [] and city.warnings == []


def test_missing_folder(tmp_path):
    with pytest.raises(DataError, match="city folder not found"):
        load_city_folder(tmp_path / "nowhere")


def test_city_json_metadata(bloom):
    (bloom / "city.json").write_text(json.dumps(
        {"name": "Bloom", "transit_center": "96",
         "constraints": {"n_routes": 8, "min_nodes": 3, "max_nodes": 10}}))
    city = load(bloom)
    assert city.name == "Bloom"
    assert city.node_ids[city.transit_center] == "96"
    assert (city.constraints.n_routes, city.constraints.min_nodes,
            city.constraints.max_nodes) == (8, 3, 10)


def test_city_json_malformed(bloom):
    p = bloom / "city.json"
    p.write_text('{\n  "name": "x",\n  "transit_center": 96,,\n}\n')
    expect_error(lambda: load(bloom), p, 3, None, match="invalid JSON")


def test_city_json_unknown_transit_center(bloom):
    p = bloom / "city.json"
    p.write_text('{"transit_center": "4242"}')
    expect_error(lambda: load(bloom), p, None, "'4242'", match="transit centre")


# ----------------------------------------------------------------------------------------------
# existing_routes.json
# ----------------------------------------------------------------------------------------------
def test_route_lines_are_the_nodes_lines(bloom):
    p = bloom / "existing_routes.json"
    assert routes_nodes_line(p, 0) == 4 and routes_nodes_line(p, 15) == 64


def test_route_unknown_node(bloom):
    p = bloom / "existing_routes.json"
    ln = edit_route(p, 2, [96, 137, 9999, 53])
    assert ln == 12
    expect_error(lambda: load(bloom), p, 12, "'9999'", match="route '2 South': unknown node id")


def test_route_unknown_node_in_last_route(bloom):
    p = bloom / "existing_routes.json"
    ln = edit_route(p, 15, [87, 88, "Q"])
    expect_error(lambda: load(bloom), p, ln, "'Q'", match="route '14': unknown node id")


def test_route_repeated_node(bloom):
    p = bloom / "existing_routes.json"
    ln = edit_route(p, 1, [96, 123, 124, 99, 123])
    expect_error(lambda: load(bloom), p, ln, "'123'", match="more than once")


@pytest.mark.parametrize("nodes", [[], [96]])
def test_route_too_few_stops(bloom, nodes):
    p = bloom / "existing_routes.json"
    ln = edit_route(p, 3, nodes)
    expect_error(lambda: load(bloom), p, ln, None, match="at least 2 stops")


@pytest.mark.parametrize("nodes", ["96,126", {"a": 1}, 96, None])
def test_route_nodes_not_a_list(bloom, nodes):
    p = bloom / "existing_routes.json"
    ln = edit_route(p, 4, nodes)
    expect_error(lambda: load(bloom), p, ln, None, match="'nodes' must be a list")


def test_route_item_not_an_object(bloom):
    p = bloom / "existing_routes.json"
    routes = json.loads(p.read_text())
    routes.insert(1, [96, 126])
    p.write_text(json.dumps(routes, indent=1))
    # route #2 starts on line: "[" then route 1 spans its own lines
    text_lines = lines_of(p)
    expected = next(i for i, ln in enumerate(text_lines, 1) if ln.strip() == "[" and i > 1)
    expect_error(lambda: load(bloom), p, expected, None, match="route #2 must be an object")


def test_route_without_nodes_key(bloom):
    p = bloom / "existing_routes.json"
    text = p.read_text()
    ln = routes_nodes_line(p, 6)
    set_line(p, ln, lines_of(p)[ln - 1].replace('"nodes"', '"stops"'))
    assert p.read_text() != text
    # the error names the line where that route object starts (its "{" line)
    expect_error(lambda: load(bloom), p, ln - 2, None, match="route #7 must be an object")


def test_route_name_containing_nodes_does_not_shift_lines(bloom):
    p = bloom / "existing_routes.json"
    routes = json.loads(p.read_text())
    routes[0]["name"] = "nodes"
    routes[1]["nodes"] = [96, 123, "nope"]
    p.write_text(json.dumps(routes, indent=2))
    expected = [i for i, ln in enumerate(lines_of(p), 1) if ln.strip().startswith('"nodes":')][1]
    expect_error(lambda: load(bloom), p, expected, "'nope'")


def test_routes_malformed_json(bloom):
    p = bloom / "existing_routes.json"
    ln = routes_nodes_line(p, 1)  # line 8: drop a comma inside the list
    set_line(p, ln, lines_of(p)[ln - 1].replace("96, 123", "96 123"))
    expect_error(lambda: load(bloom), p, ln, None, match="invalid JSON")


def test_routes_not_a_list(bloom):
    p = bloom / "existing_routes.json"
    p.write_text('{"name": "1", "nodes": [96, 126]}')
    expect_error(lambda: load(bloom), p, 1, None, match="expected a JSON list")


# ----------------------------------------------------------------------------------------------
# Mumford / Mandl text format
# ----------------------------------------------------------------------------------------------
def test_mumford_copy_loads(mumford):
    assert load_mumford(mumford, "Mandl").n_nodes == 15


def test_mandl_line_numbers_count_blank_crlf_lines(mumford):
    """Mandl has CRLF and a blank line between rows: row r (1-based) is on line 2r - 1."""
    p = mumford / "MandlDemand.txt"
    raw = p.read_bytes().split(b"\r\n")
    row4 = raw[6].split()
    assert len(row4) == 15
    row4[5] = b"x5"
    raw[6] = b"  ".join(row4)
    p.write_bytes(b"\r\n".join(raw))
    expect_error(lambda: load_mumford(mumford, "Mandl"), p, 7, "'x5'", match="not a number")


def test_mumford_missing_matrix_row(mumford):
    p = mumford / "Mumford0TravelTimes.txt"
    lines = lines_of(p)
    del lines[10]
    p.write_text("\n".join(lines))
    expect_error(lambda: load_mumford(mumford, "Mumford0"), p, 30, None,
                 match="expected 30 matrix rows, found 29")


def test_mumford_extra_matrix_row(mumford):
    p = mumford / "Mumford0Demand.txt"
    lines = [ln for ln in lines_of(p) if ln.strip()]
    assert len(lines) == 30
    lines.append(lines[0])
    p.write_text("\n".join(lines) + "\n")
    expect_error(lambda: load_mumford(mumford, "Mumford0"), p, 31, None,
                 match="expected 30 matrix rows, found 31")


def test_mumford_short_row(mumford):
    p = mumford / "Mumford0Demand.txt"
    set_line(p, 4, " ".join(lines_of(p)[3].split()[:-1]))
    expect_error(lambda: load_mumford(mumford, "Mumford0"), p, 4, None,
                 match="expected 30 values, found 29")


def test_mumford_non_numeric_time(mumford):
    p = mumford / "Mumford0TravelTimes.txt"
    toks = lines_of(p)[11].split()
    toks[3] = "fast"
    set_line(p, 12, " ".join(toks))
    expect_error(lambda: load_mumford(mumford, "Mumford0"), p, 12, "'fast'",
                 match="not a number.*column 4")


def test_mumford_nan_demand(mumford):
    p = mumford / "Mumford0Demand.txt"
    toks = lines_of(p)[2].split()
    toks[7] = "NaN"
    set_line(p, 3, " ".join(toks))
    expect_error(lambda: load_mumford(mumford, "Mumford0"), p, 3, "'NaN'", match="NaN")


def test_mumford_negative_demand(mumford):
    p = mumford / "Mumford0Demand.txt"
    toks = lines_of(p)[5].split()
    toks[2] = "-5"
    set_line(p, 6, " ".join(toks))
    expect_error(lambda: load_mumford(mumford, "Mumford0"), p, 6, "-5",
                 match="negative demand.*row 6, column 3")


def test_mumford_asymmetric_times(mumford):
    p = mumford / "MandlTravelTimes.txt"
    raw = p.read_bytes().split(b"\r\n")
    row2 = raw[2].split()  # line 3 = row 2: "8 0 2 3 6 Inf ..."
    assert row2[2] == b"2"
    row2[2] = b"4"
    raw[2] = b"    ".join(row2)
    p.write_bytes(b"\r\n".join(raw))
    expect_error(lambda: load_mumford(mumford, "Mandl"), p, 3, None, match="not symmetric")


def test_mumford_non_positive_time(mumford):
    p = mumford / "Mumford0TravelTimes.txt"
    toks = lines_of(p)[0].split()
    j = next(c for c, t in enumerate(toks) if t != "Inf" and c > 0)
    toks[j] = "-2"
    set_line(p, 1, " ".join(toks))
    expect_error(lambda: load_mumford(mumford, "Mumford0"), p, 1, "-2",
                 match="non-positive travel time")


def test_mumford_coords_count_mismatch(mumford):
    p = mumford / "Mumford0Coords.txt"
    set_line(p, 1, "31")
    expect_error(lambda: load_mumford(mumford, "Mumford0"), p, 32, None,
                 match="expected 31 coordinate lines, found 30")


def test_mumford_bad_coordinate(mumford):
    p = mumford / "Mumford0Coords.txt"
    set_line(p, 5, "   14  abc")
    expect_error(lambda: load_mumford(mumford, "Mumford0"), p, 5, "'14 abc'",
                 match="expected 'x y'")


def test_mumford_bad_node_count(mumford):
    p = mumford / "Mumford0Coords.txt"
    set_line(p, 1, "thirty")
    expect_error(lambda: load_mumford(mumford, "Mumford0"), p, 1, "'thirty'", match="node count")


def test_mumford_missing_file(mumford):
    (mumford / "Mumford1Demand.txt").unlink()
    expect_error(lambda: load_mumford(mumford, "Mumford1"), mumford / "Mumford1Demand.txt",
                 None, None, match="file not found")


def test_mumford_disconnected(mumford):
    p = mumford / "Mumford0TravelTimes.txt"
    lines = [ln.split() for ln in lines_of(p) if ln.strip()]
    # cut node 1 off: every link of node 1 becomes Inf (both triangle halves)
    for j in range(1, 30):
        lines[0][j] = "Inf"
        lines[j][0] = "Inf"
    p.write_text("\n".join(" ".join(t) for t in lines) + "\n")
    expect_error(lambda: load_mumford(mumford, "Mumford0"), p, None, "'1'", match="disconnected")
    city = load_mumford(mumford, "Mumford0", allow_disconnected=True)
    assert any("disconnected" in w for w in city.warnings)
