"""Facts of the real datasets (docs/model.md §2): Bloomington, Sioux Falls, Mandl and Mumford0-3."""

from __future__ import annotations

import csv
import json
import warnings

import numpy as np
import pytest

from transitnet.data import DATASETS, load_city


def test_bloomington_sizes(bloomington):
    assert bloomington.n_nodes == 143
    assert bloomington.n_links == 243
    assert len(bloomington.od_pairs) == 5737
    assert bloomington.total_demand == pytest.approx(9181)
    assert len(bloomington.existing_routes) == 16


def test_bloomington_demand_marginals(bloomington):
    o, d = bloomington.origin_totals, bloomington.destination_totals
    assert o.max() == pytest.approx(344)
    assert bloomington.node_ids[int(np.argmax(o))] == "1"
    assert d.max() == pytest.approx(1681)
    assert bloomington.node_ids[int(np.argmax(d))] == "129"
    s = bloomington.summary()
    assert s["max_origin"] == {"node": "1", "demand": 344.0}
    assert s["max_destination"] == {"node": "129", "demand": 1681.0}


def test_bloomington_demand_matches_file(bloomington, data_dir):
    """Independent re-read of demand.csv with the csv module."""
    total, pairs = 0.0, 0
    idx = bloomington.index_of
    with open(data_dir / "bloomington" / "demand.csv") as fh:
        for row in csv.DictReader(fh):
            v = float(row["volume"])
            if row["orig"] != row["dest"] and v > 0:
                pairs += 1
                total += v
                assert bloomington.demand[idx[row["orig"]], idx[row["dest"]]] == v
    assert (pairs, total) == (5737, 9181)
    assert np.all(np.diag(bloomington.demand) == 0)


def test_bloomington_links_match_file(bloomington, data_dir):
    with open(data_dir / "bloomington" / "links.csv") as fh:
        rows = list(csv.DictReader(fh))
    assert len(rows) == 243
    for k, row in enumerate(rows):
        u, v = bloomington.index_of[row["start"]], bloomington.index_of[row["end"]]
        lid = bloomington.link_id_matrix[u, v]
        assert lid == bloomington.link_id_matrix[v, u] >= 0
        assert bloomington.link_length[lid] == pytest.approx(float(row["length"]))
        assert bloomington.link_speed[lid] == pytest.approx(float(row["free_flow_speed"]))
    assert np.allclose(bloomington.link_time, bloomington.link_length / bloomington.link_speed)


def test_bloomington_transit_center_and_constraints(bloomington):
    assert bloomington.node_ids[bloomington.transit_center] == "96"
    c = bloomington.constraints
    assert (c.n_routes, c.min_nodes, c.max_nodes) == (16, 2, 14)


def test_bloomington_3_west_gap_expanded_with_warning(data_dir):
    with pytest.warns(UserWarning, match=r"3 West.*47 -> 121"):
        city = load_city("bloomington")
    assert sum("3 West" in w for w in city.warnings) == 1
    route = next(r for r in city.existing_routes if r.name == "3 West")
    i47, i121 = city.index_of["47"], city.index_of["121"]
    assert not city.are_adjacent(i47, i121)
    stops = city.ids(route.stops)
    assert stops == ["96", "123", "124", "54", "47", "121", "16", "27", "28", "23", "24", "19"]
    path = city.ids(route.path)
    k = path.index("47")
    gap = path[k:path.index("121") + 1]
    assert len(gap) >= 3  # at least one inserted node
    # the inserted nodes follow the shortest road path, and the walk is a walk
    seg = [city.index_of[x] for x in gap]
    t = sum(city.link_time[city.link_id_matrix[a, b]] for a, b in zip(seg[:-1], seg[1:]))
    assert t == pytest.approx(city.shortest_time[i47, i121])
    # the stops appear in the path in order
    pos = [route.path.index(s) for s in route.stops]
    assert pos == sorted(pos)
    assert len(route.path) == len(route.stops) + len(gap) - 2


def test_bloomington_existing_routes_are_walks(bloomington, data_dir):
    raw = json.loads((data_dir / "bloomington" / "existing_routes.json").read_text())
    assert [r.name for r in bloomington.existing_routes] == [r["name"] for r in raw]
    for route, item in zip(bloomington.existing_routes, raw):
        assert bloomington.ids(route.stops) == [str(x) for x in item["nodes"]]
        p = route.path
        assert len(set(p)) == len(p), route.name
        assert all(bloomington.are_adjacent(a, b) for a, b in zip(p[:-1], p[1:])), route.name
        assert p[0] == route.stops[0] and p[-1] == route.stops[-1]
    assert max(len(r.stops) for r in bloomington.existing_routes) == 24
    # only 3 West has a gap
    assert [r.name for r in bloomington.existing_routes if r.path != r.stops] == ["3 West"]


def test_bloomington_graph_connected_and_shortest_times(bloomington):
    st = bloomington.shortest_time
    assert np.isfinite(st).all()
    assert np.allclose(st, st.T)
    assert np.all(np.diag(st) == 0)
    # triangle inequality along links
    u, v = bloomington.link_ends.T
    assert np.all(st[u, v] <= bloomington.link_time + 1e-9)


def _quiet(name):
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", UserWarning)
        return load_city(name)


def test_sioux_falls_loads(data_dir):
    city = _quiet("sioux_falls")
    assert city.n_nodes == 24
    # the file lists each of the 38 roads in both directions (76 rows)
    assert city.n_links == 38
    assert any("merged" in w for w in city.warnings)
    assert city.total_demand == pytest.approx(36060)
    assert np.isfinite(city.shortest_time).all()
    assert city.existing_routes == []


@pytest.mark.parametrize("name,nodes,links", [
    ("mandl", 15, 21), ("mumford0", 30, 90), ("mumford1", 70, 210),
    ("mumford2", 110, 385), ("mumford3", 127, 425)])
def test_mumford_instances_load(name, nodes, links, data_dir):
    city = _quiet(name)
    assert (city.n_nodes, city.n_links) == (nodes, links)
    assert city.node_ids == [str(i + 1) for i in range(nodes)]
    assert np.isfinite(city.shortest_time).all()
    assert np.all(np.diag(city.demand) == 0)
    c, ds = city.constraints, DATASETS[name].constraints
    assert (c.n_routes, c.min_nodes, c.max_nodes) == (ds.n_routes, ds.min_nodes, ds.max_nodes)


def test_mandl_demand_and_times(data_dir):
    city = _quiet("mandl")
    assert city.total_demand == pytest.approx(15570)
    assert np.allclose(city.demand, city.demand.T)
    # link 1-2 is 8 minutes in MandlTravelTimes.txt (kept as given)
    lid = city.link_id_matrix[0, 1]
    assert city.link_time[lid] == pytest.approx(8 * 60)
    assert not city.are_adjacent(0, 2)  # Inf in the file
    # row 1 of MandlDemand.txt: 0 400 200 60 80 150 75 75 30 160 30 25 35 0 0
    assert city.demand[0].tolist() == [0, 400, 200, 60, 80, 150, 75, 75, 30, 160, 30, 25, 35, 0, 0]
