"""The static evaluator reproduces all 18 of Mumford's published best route sets (docs/model.md §14).

Expected values: ../shared/datasets/mumford/RESULTS.md, Table IV (10 sets) and Table III (8).
"""

from __future__ import annotations

import pytest

from transitnet.network import Route, RouteNetwork, static_evaluate
from transitnet.network.mumford_routes import parse_mumford_routes

# (instance, routes, perspective): C_p, C_o, d0, d1, d2, d_un
TABLE_IV = {
    ("mandl", 6, "passenger"): (10.33, 224, 94.54, 5.14, 0.32, 0.00),
    ("mandl", 6, "operator"): (15.13, 63, 59.34, 30.57, 9.06, 1.03),
    ("mumford0", 12, "passenger"): (16.05, 759, 63.20, 35.82, 0.98, 0.00),
    ("mumford0", 12, "operator"): (32.40, 111, 18.42, 23.40, 20.78, 37.40),
    ("mumford1", 15, "passenger"): (24.79, 2038, 36.60, 52.42, 10.71, 0.26),
    ("mumford1", 15, "operator"): (34.69, 568, 16.35, 29.06, 29.93, 24.66),
    ("mumford2", 56, "passenger"): (28.65, 5632, 30.92, 51.29, 16.36, 1.44),
    ("mumford2", 56, "operator"): (36.54, 2244, 13.76, 27.69, 29.53, 29.02),
    ("mumford3", 60, "passenger"): (31.44, 6665, 27.46, 50.97, 18.76, 2.81),
    ("mumford3", 60, "operator"): (36.92, 2830, 16.71, 33.69, 29.18, 20.42),
}
TABLE_III = {
    ("mandl", 4, "passenger"): (10.57, 149, 90.43, 9.57, 0.00, 0.00),
    ("mandl", 4, "operator"): (13.88, 63, 61.08, 36.61, 2.31, 0.00),
    ("mandl", 6, "passenger"): (10.27, 221, 95.38, 4.56, 0.06, 0.00),
    ("mandl", 6, "operator"): (13.48, 63, 70.91, 25.50, 2.95, 0.64),
    ("mandl", 7, "passenger"): (10.22, 264, 96.47, 3.34, 0.19, 0.00),
    ("mandl", 7, "operator"): (14.25, 63, 65.13, 22.93, 10.34, 1.61),
    ("mandl", 8, "passenger"): (10.17, 291, 97.56, 2.31, 0.13, 0.00),
    ("mandl", 8, "operator"): (14.45, 63, 57.93, 31.92, 9.70, 0.45),
}
FILES = {"IV": ("Best Route Sets.extracted.txt", TABLE_IV),
         "III": ("MandlRoutes.extracted.txt", TABLE_III)}
CASES = [(t, key) for t, (_, table) in FILES.items() for key in table]


@pytest.fixture(scope="module")
def published(data_dir):
    folder = data_dir / "mumford" / "published" / "mumford2013_cec2013supp"
    out = {}
    for t, (fname, _) in FILES.items():
        sets = parse_mumford_routes(folder / fname)
        out[t] = {(s.instance, len(s.routes), s.perspective): s for s in sets}
    return out


def test_parser_finds_all_18_sets(published):
    assert set(published["IV"]) == set(TABLE_IV)
    assert set(published["III"]) == set(TABLE_III)
    s = published["IV"][("mumford0", 12, "operator")]
    assert s.routes[0] == ["10", "2"] and s.routes[-1] == ["25", "5", "4", "2"]


@pytest.mark.parametrize("table,key", CASES, ids=[f"{t}-{k[0]}-{k[1]}-{k[2]}" for t, k in CASES])
def test_reproduces_published_values(published, city_named, table, key):
    rs = published[table][key]
    city = city_named(key[0])
    net = RouteNetwork(city, [Route([city.index_of[i] for i in r], f"r{k + 1}")
                              for k, r in enumerate(rs.routes)]).validate()
    got = static_evaluate(city, net)
    cp, co, d0, d1, d2, dun = FILES[table][1][key]
    assert round(got["att_min"], 2) == pytest.approx(cp, abs=1e-9)
    assert got["route_time_min"] == co
    for name, want in (("d0", d0), ("d1", d1), ("d2", d2), ("d_un", dun)):
        assert round(got[name], 2) == pytest.approx(want, abs=1e-9), name
    assert got["d0"] + got["d1"] + got["d2"] + got["d_un"] == pytest.approx(100.0)
