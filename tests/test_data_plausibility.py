"""Plausibility limits of the loaders, city.json constraints, the demand diagonal, empty demand.

Fixtures are copies of the real datasets with one value changed; every error names the file,
the line (where there is one) and the value, in one line.
"""

from __future__ import annotations

import json

import numpy as np
import pytest

from test_data_validation import bloom, expect_error, load, mumford, set_field  # noqa: F401
from transitnet.data import City, DesignConstraints, load_mumford


@pytest.mark.parametrize("value, shown", [("100001", "'100001'"), ("0.5", "'0.5'"),
                                          ("1e300", "'1e300'")])
def test_implausible_link_length(bloom, value, shown):
    p = bloom / "links.csv"
    set_field(p, 12, 3, value)
    expect_error(lambda: load(bloom), p, 12, shown, match=r"implausible length .*1\.\.100000 m")


@pytest.mark.parametrize("value", ["71", "0.2", "1e9"])
def test_implausible_speed(bloom, value):
    p = bloom / "links.csv"
    set_field(p, 30, 4, value)
    expect_error(lambda: load(bloom), p, 30, f"'{value}'",
                 match=r"implausible free_flow_speed .*1\.\.70 m/s")


def test_limits_accept_the_real_extremes(bloom):
    """Each documented limit itself loads (1..100000 m, 1..70 m/s, 100000 trips per OD pair);
    the values just beyond are refused by the tests around this one."""
    p = bloom / "links.csv"
    set_field(p, 12, 3, "100000")
    set_field(p, 13, 4, "70")
    set_field(p, 14, 4, "1")
    set_field(p, 15, 3, "1")
    set_field(bloom / "demand.csv", 40, 2, "100000")
    city = load(bloom)
    assert city.link_length.max() == 100_000 and city.link_speed.max() == 70
    assert city.link_length.min() == 1 and city.link_speed.min() == 1
    assert city.demand.max() == 100_000


@pytest.mark.parametrize("value", ["1e9", "1e300", "100000.5"])
def test_absurd_demand_volume(bloom, value):
    p = bloom / "demand.csv"
    set_field(p, 40, 2, value)
    err = expect_error(lambda: load(bloom), p, 40, None, match="implausible demand")
    assert "limit 100000" in str(err)


def test_infinite_demand_volume(bloom):
    p = bloom / "demand.csv"
    set_field(p, 40, 2, "inf")
    expect_error(lambda: load(bloom), p, 40, "'inf'", match="not a finite number")


def test_mumford_implausible_values(mumford):
    p = mumford / "MandlDemand.txt"
    text = p.read_text()
    p.write_text(text.replace("400", "4e9", 1))
    expect_error(lambda: load_mumford(mumford, "Mandl"), p, None, None, match="implausible demand")
    p.write_text(text)
    t = mumford / "Mumford0TravelTimes.txt"
    rows = t.read_text().split("\n")
    toks = rows[0].split()
    assert toks[12] == "4"
    rows[0] = " ".join(toks[:12] + ["500"] + toks[13:])
    col = rows[12].split()
    rows[12] = " ".join(col[:0] + ["500"] + col[1:])  # keep the matrix symmetric
    t.write_text("\n".join(rows))
    expect_error(lambda: load_mumford(mumford, "Mumford0"), t, 1, None,
                 match=r"implausible travel time 500 min.*100 km")


# ----- city.json constraints -------------------------------------------------------------------
@pytest.mark.parametrize("constraints, match", [
    ([16, 2, 14], '"constraints" must be an object'),
    ("16", '"constraints" must be an object'),
    (None, '"constraints" must be an object'),
    ({"n_routes": None}, r"constraints\.n_routes must be a whole number >= 1, got None"),
    ({"n_routes": "8"}, r"constraints\.n_routes must be a whole number >= 1, got '8'"),
    ({"n_routes": 1e400}, r"number 1e400 is out of range"),  # refused by the JSON reader
    ({"max_nodes": 7.5}, r"constraints\.max_nodes must be a whole number >= 1, got 7\.5"),
    ({"min_nodes": -2}, r"constraints\.min_nodes must be a whole number >= 1, got -2"),
    ({"min_nodes": 0}, r"constraints\.min_nodes must be a whole number >= 1, got 0"),
    ({"n_routes": True}, r"constraints\.n_routes must be a whole number >= 1, got True"),
    ({"min_nodes": 9, "max_nodes": 4}, "min_nodes 9 exceeds max_nodes 4"),
    ({"min_nodes": 20}, "min_nodes 20 exceeds max_nodes 14"),  # against the default L_max
    ({"routes": 8}, r"unknown key constraints\.routes"),
])
def test_bad_constraints_name_city_json(bloom, constraints, match):
    p = bloom / "city.json"
    p.write_text(json.dumps({"constraints": constraints}).replace("Infinity", "1e400"))
    expect_error(lambda: load(bloom), p, None, None, match=match)


def test_whole_float_constraints_are_accepted(bloom):
    (bloom / "city.json").write_text('{"constraints": {"n_routes": 8.0, "max_nodes": 10}}')
    assert load(bloom).constraints == DesignConstraints(8, 2, 10)


def test_design_constraints_validate_themselves():
    with pytest.raises(ValueError, match="min_nodes 5 exceeds max_nodes 4"):
        DesignConstraints(3, 5, 4)
    with pytest.raises(ValueError, match="n_routes must be a whole number"):
        DesignConstraints(2.5, 2, 4)


# ----- demand: zero diagonal, empty ------------------------------------------------------------
def _line_city(demand) -> City:
    return City(name="line", node_ids=["a", "b", "c"], xy=np.zeros((3, 2)),
                link_ends=np.array([[0, 1], [1, 2]]), link_length=np.array([100.0, 100.0]),
                link_speed=np.array([10.0, 10.0]), demand=demand)


def test_city_enforces_a_zero_demand_diagonal():
    d = np.array([[5.0, 1, 2], [3, 0, 4], [5, 6, 7]])
    city = _line_city(d)
    assert np.diagonal(city.demand).tolist() == [0, 0, 0]
    assert city.demand[0, 1] == 1 and city.total_demand == 21
    assert d[0, 0] == 5  # the caller's array is not changed behind its back
    assert any("2 non-zero diagonal entries" in w for w in city.warnings)
    clean = np.array([[0.0, 1, 2], [3, 0, 4], [5, 6, 0]])
    city = _line_city(clean)
    assert city.demand is clean and city.warnings == []  # nothing to fix: no copy, no warning
    city.demand *= 3  # the owner may still change its city
    assert city.total_demand == 63


def test_city_rejects_a_demand_matrix_of_the_wrong_shape():
    with pytest.raises(ValueError, match=r"\(3, 3\) matrix"):
        _line_city(np.zeros((2, 2)))


def test_empty_demand_is_a_warning(bloom):
    p = bloom / "demand.csv"
    p.write_text("orig,dest,volume\n1,10,0\n")
    city = load(bloom)
    assert len(city.od_pairs) == 0
    assert any("no OD pair has positive demand" in w for w in city.warnings)


def test_implausible_coordinates(bloom, mumford):
    p = bloom / "nodes.csv"
    set_field(p, 9, 1, "1e300")
    expect_error(lambda: load(bloom), p, 9, "'1e300'", match=r"implausible x .*-1e\+08\.\.1e\+08 m")
    c = mumford / "MandlCoords.txt"
    lines = c.read_text().split("\n")
    lineno = next(i for i, ln in enumerate(lines) if i > 0 and len(ln.split()) == 2) + 1
    lines[lineno - 1] = "5 -3e12"
    c.write_text("\n".join(lines))
    expect_error(lambda: load_mumford(mumford, "Mandl"), c, lineno, "'5 -3e12'",
                 match="implausible coordinates")


def test_existing_routes_json_that_is_a_folder_is_an_error(bloom):
    (bloom / "existing_routes.json").unlink()
    (bloom / "existing_routes.json").mkdir()
    expect_error(lambda: load(bloom), bloom / "existing_routes.json", None, None,
                 match="is a folder, expected a file")
