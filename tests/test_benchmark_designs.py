"""The best route sets README reports for Mandl/Mumford0–3 (docs/results/mumford/) satisfy every
constraint and `transitnet static-eval` gives the numbers recorded beside them; the Mumford text
copies hold the same routes."""

from __future__ import annotations

import json
from pathlib import Path

import pytest
from typer.testing import CliRunner

from transitnet.cli import app
from transitnet.network.mumford_routes import parse_mumford_routes

HERE = Path(__file__).resolve().parent.parent / "docs" / "results" / "mumford"
NUMBERS = json.loads((HERE / "numbers.json").read_text())
PUBLISHED = {"passenger": {"mandl": 10.18, "mumford0": 13.95, "mumford1": 21.50,
                           "mumford2": 24.22, "mumford3": 26.92},
             "operator": {"mandl": 63, "mumford0": 94}}


@pytest.mark.parametrize("key", sorted(NUMBERS))
def test_reported_set_reevaluates_and_is_feasible(key):
    from transitnet.data import load_city
    from transitnet.network.routes import load_routes_json
    from transitnet.network.static_eval import constraint_violations

    instance, persp = key.split("_")
    res = CliRunner().invoke(app, ["static-eval", "--city", instance, "--routes",
                                   str(HERE / f"{key}.json"), "--json"])
    assert res.exit_code == 0, res.output
    got = json.loads(res.stdout)
    for k in ("att_min", "route_time_min", "d0", "d1", "d2", "d_un"):
        assert got[k] == pytest.approx(NUMBERS[key][k], abs=1e-9), k
    c = load_city(instance)
    net = load_routes_json(HERE / f"{key}.json", c)
    routes = [list(r.nodes) for r in net.routes]
    assert constraint_violations(c, routes, c.constraints) == []
    txt = parse_mumford_routes(HERE / f"{key}.txt")
    assert txt[0].routes == [[c.node_ids[v] for v in r] for r in routes]
    bar = PUBLISHED[persp].get(instance)
    if persp == "passenger":
        assert got["att_min"] <= 1.02 * bar  # the bar: within 2 % of the best published
    elif bar is not None:
        assert got["route_time_min"] == bar  # the operator lower bound
