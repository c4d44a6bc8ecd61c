"""`transitnet city build` (issue 20): the road graph of small OSM files written here, bad input
as one line, and the São Paulo centre as a planner brings it (OSM + GTFS + hexagon zones)."""

from __future__ import annotations

import json
import math
from pathlib import Path

import numpy as np
import pytest
from typer.testing import CliRunner

from transitnet.cli import app
from transitnet.data.osm import SPEED_KMH, parse_maxspeed, road_graph
from transitnet.errors import DataError

runner = CliRunner()
LAT0, LON0 = -23.55, -46.63
DEG_LAT = 1 / 111_195.0  # degrees per metre, north
DEG_LON = DEG_LAT / math.cos(math.radians(LAT0))


def _osm(path: Path, nodes: dict, ways: list) -> Path:
    """An OSM XML file: nodes {id: (east m, north m)}, ways [(node ids, {tag: value})]."""
    lines = ['<?xml version="1.0" encoding="UTF-8"?>', '<osm version="0.6" generator="test">']
    for nid, (e, n) in nodes.items():
        lines.append(f'<node id="{nid}" version="1" lat="{LAT0 + n * DEG_LAT:.8f}" '
                     f'lon="{LON0 + e * DEG_LON:.8f}"/>')
    for k, (ids, tags) in enumerate(ways, start=100):
        lines.append(f'<way id="{k}" version="1">')
        lines += [f'<nd ref="{i}"/>' for i in ids]
        lines += [f'<tag k="{a}" v="{b}"/>' for a, b in tags.items()]
        lines.append("</way>")
    lines.append("</osm>")
    path.write_text("\n".join(lines) + "\n")
    return path


def _town(tmp_path: Path) -> Path:
    """A 3 × 3 grid of streets 200 m apart (nodes 1..9), with: a primary at 60 km/h up the
    middle, residential streets without maxspeed, one street in 30 mph across the middle; a
    one-way dead-end spur (10), a footway (11–12) and a ferry (13) that are no roads, and an
    island road (14–15)."""
    nodes = {r * 3 + c + 1: (200.0 * c, 200.0 * r) for r in range(3) for c in range(3)}
    nodes.update({10: (600.0, 0.0), 11: (100.0, 500.0), 12: (300.0, 500.0),
                  13: (-400.0, 0.0), 14: (1500.0, 1500.0), 15: (1700.0, 1500.0)})
    res = {"highway": "residential"}
    ways = [([1, 2, 3], res),
            ([4, 5, 6], {"highway": "residential", "maxspeed": "30 mph"}),
            ([7, 8, 9], res), ([1, 4, 7], res), ([2, 5, 8], {"highway": "primary", "maxspeed": "60"}),
            ([3, 6, 9], res),
            ([3, 10], {"highway": "residential", "oneway": "yes"}),
            ([7, 11, 12, 9], {"highway": "footway"}),
            ([1, 13], {"route": "ferry", "highway": "service"}),
            ([14, 15], res)]
    return _osm(tmp_path / "town.osm", nodes, ways)


def test_parse_maxspeed():
    assert parse_maxspeed("50") == 50 and parse_maxspeed("30 mph") == pytest.approx(48.28, 0.01)
    assert parse_maxspeed("50;40") == 50
    assert parse_maxspeed("signals") is None and parse_maxspeed(None) is None
    assert parse_maxspeed("BR:urban") is None and parse_maxspeed("999") is None


def test_small_town_road_graph(tmp_path):
    g = road_graph(_town(tmp_path), node_spacing_m=50.0)
    # the spur's end and the island are not strongly connected; the footway and the ferry are
    # no roads; osmnx's simplification drops the four corners (degree 2), whose two streets
    # become one link of 400 m: 5 design nodes (the middle of each side and the centre), 8 links
    assert g.report["dropped_not_strongly_connected"] == 3
    assert len(g.xy) == 5 and len(g.link_ends) == 8
    assert g.crs == "EPSG:32723"  # UTM zone 23 south, from the centroid
    xy = np.round(g.xy - g.xy.min(axis=0), -1)
    assert sorted(map(tuple, xy.tolist())) == [(0, 200), (200, 0), (200, 200), (200, 400),
                                               (400, 200)]
    kmh = {tuple(sorted(map(tuple, xy[e].tolist()))): s * 3.6
           for e, s in zip(g.link_ends, g.link_speed)}
    length = {tuple(sorted(map(tuple, xy[e].tolist()))): d
              for e, d in zip(g.link_ends, g.link_length)}
    assert kmh[((200, 0), (200, 200))] == pytest.approx(60)  # the primary's maxspeed
    assert kmh[((0, 200), (200, 200))] == pytest.approx(48.28, 0.01)  # 30 mph
    assert kmh[((0, 200), (200, 0))] == pytest.approx(SPEED_KMH["residential"])  # no maxspeed
    assert length[((200, 0), (200, 200))] == pytest.approx(200, rel=0.02)
    assert length[((0, 200), (200, 0))] == pytest.approx(400, rel=0.02)  # round the corner


def test_bad_osm_inputs_are_one_line(tmp_path):
    notosm = tmp_path / "notes.osm"
    notosm.write_text("this is not OpenStreetMap\n")
    with pytest.raises(DataError, match="not an OpenStreetMap file"):
        road_graph(notosm)
    walk = _osm(tmp_path / "walk.osm", {1: (0, 0), 2: (100, 0)}, [([1, 2], {"highway": "footway"})])
    with pytest.raises(DataError, match="no drivable road"):
        road_graph(walk)
    with pytest.raises(DataError, match="outside the data's extent"):
        road_graph(_town(tmp_path), bbox=(10.0, 10.0, 11.0, 11.0))
    out = tmp_path / "city"
    for args, needle in (
            (["--osm", str(notosm)], "not an OpenStreetMap file"),
            (["--osm", str(tmp_path / "none.pbf")], "OSM file not found"),
            (["--osm", str(walk)], "no drivable road"),
            (["--osm", str(tmp_path / "town.osm"), "--bbox", "1,2,3"], "--bbox must be W,S,E,N"),
            (["--osm", str(tmp_path / "town.osm"), "--modes", "zeppelin"], "unknown mode"),
            (["--osm", str(tmp_path / "town.osm"), "--node-spacing", "1"], "--node-spacing"),
            (["--osm", str(tmp_path / "town.osm"), "--crs", "EPSG:4326"], "not a projected CRS"),
            (["--osm", str(tmp_path / "town.osm"), "--crs", "EPSG:99999"], "not a coordinate"),
            (["--osm", str(tmp_path / "town.osm"), "--crs", "EPSG:27700"], "does not fit")):
        r = runner.invoke(app, ["city", "build", *args, "--out", str(out)])
        assert r.exit_code == 2, (args, r.output)
        assert needle in r.output and "Traceback" not in r.output, (args, r.output)
        assert not out.exists() and not list(tmp_path.glob(".city.*"))


SPO = "raw/sao_paulo"


@pytest.fixture(scope="module")
def spo(data_dir, tmp_path_factory):
    d = data_dir / SPO
    out = tmp_path_factory.mktemp("spo") / "spo"
    r = runner.invoke(app, ["city", "build", "--osm", str(d / "spo_osm.pbf"), "--gtfs",
                            str(d / "spo_gtfs.zip"), "--zones", str(d / "spo_hexgrid.csv"),
                            "--out", str(out)])
    assert r.exit_code == 0, r.output
    return out, r.output


def test_sao_paulo_builds_with_its_bus_routes_matched(spo, data_dir):
    import warnings

    from transitnet.data.loaders import load_city_folder
    from transitnet.data.gtfs_feed import read_feed

    out, output = spo
    assert "13 routes of other modes left out" in output  # the CPTM and metro lines
    report = json.loads((out / "build_report.json").read_text())
    feed = read_feed(data_dir / SPO / "spo_gtfs.zip")
    bus = set(feed.routes.loc[feed.routes["route_type"] == 3, "route_short_name"])
    kept = {name.split(" (")[0] for name, *_ in report["routes_kept"]}
    assert kept == bus  # every one of the feed's 6 bus routes, in one or two patterns
    assert all(k[1] >= 2 for k in report["routes_kept"]) and report["routes_dropped"] == []
    assert report["zones_used"] == 323 and report["zones_dropped"] == 0
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        c = load_city_folder(out)
    assert c.crs == "EPSG:32723" and c.timezone == "America/Sao_Paulo"
    gaps = [w for w in c.warnings if "gaps between consecutive stops" in w]  # many: one line
    assert len(gaps) == 1 and not [w for w in c.warnings if "are not adjacent;" in w
                                   and "gaps between" not in w]
    assert len(c.existing_routes) == len(report["routes_kept"]) and c.transit_center is not None
    # population 517,570 × 5 % in the peak hour, whole trips
    assert c.total_demand == round(0.05 * report["population"])
    assert np.all(c.demand == np.round(c.demand)) and np.all(np.diagonal(c.demand) == 0)
    assert c.constraints.n_routes == len(c.existing_routes)
    for r in c.existing_routes:  # simple road paths, as every route must be
        assert len(set(r.path)) == len(r.path)
        assert all(c.are_adjacent(a, b) for a, b in zip(r.path, r.path[1:]))


def test_sao_paulo_simulates_designs_and_exports(spo, tmp_path):
    out, _ = spo
    r = runner.invoke(app, ["simulate", "--city", str(out), "--routes", "existing", "--alpha",
                            "0.3", "--json", str(tmp_path / "sim.json")])
    assert r.exit_code == 0, r.output
    assert 0 < json.loads((tmp_path / "sim.json").read_text())["service_rate"] <= 100
    exp = tmp_path / "exp"
    r = runner.invoke(app, ["experiment", "--city", str(out), "--alpha", "0.3", "--init",
                            "transit_center", "--designs", "1", "--designers",
                            "real_world,random_walk,greedy_demand,greedy_shortest,genetic,learned",
                            "--policy", "bloomington-a0.3-transit_center", "--eval-mode", "fast",
                            "--ga-evaluations", "24", "--no-maps", "--out", str(exp)])
    assert r.exit_code == 0, r.output
    import csv

    rows = list(csv.DictReader((exp / "results.csv").open()))
    assert {row["designer"] for row in rows} == {"real_world", "random_walk", "greedy_demand",
                                                 "greedy_shortest", "genetic", "learned"}
    feed = tmp_path / "spo.zip"
    r = runner.invoke(app, ["export", "gtfs", "--city", str(out), "--routes", "existing",
                            "--alpha", "0.3", "--out", str(feed)])
    assert r.exit_code == 0 and "gtfs-kit validate: no errors" in r.output, r.output


def test_sao_paulo_bad_gtfs_and_zones_are_one_line(spo, data_dir, tmp_path):
    d = data_dir / SPO
    base = ["city", "build", "--osm", str(d / "spo_osm.pbf")]
    nopop = tmp_path / "zones.csv"
    nopop.write_text("lon,lat,people\n-46.63,-23.55,100\n")
    far = tmp_path / "far.csv"
    far.write_text("lon,lat,population\n10.0,50.0,100\n")
    (empty := tmp_path / "empty.csv").write_text("")
    (text := tmp_path / "text.csv").write_text("lon,lat,population\nabc,-23.55,10\n")
    (script := tmp_path / "script.csv").write_text(
        "lon,lat,population\n-46.63,-23.55,<script>alert(1)</script>\n")
    (blank := tmp_path / "blank.csv").write_text("lon,lat,population\n-46.63,-23.55,\n")
    (od := tmp_path / "od.csv").write_text("orig_lon,orig_lat,dest_lon,dest_lat,trips\nx,1,2,3,4\n")
    for args, needle in ((["--gtfs", str(d / "spo_gtfs.zip"), "--modes", "ferry"],
                          "no route of the modes ferry"),
                         (["--zones", str(nopop)], "population column"),
                         (["--zones", str(far)], "no zone with population"),
                         (["--zones", str(empty)], "empty.csv: file is empty"),
                         (["--zones", str(text)], "text.csv, line 2: lon is not a finite number"),
                         (["--zones", str(script)], "line 2: population is not a finite number"),
                         (["--zones", str(blank)], "blank.csv, line 2: missing population"),
                         (["--od", str(od)], "od.csv, line 2: orig_lon is not a finite number"),
                         (["--od", str(empty)], "file is empty"),
                         (["--out", str(spo[0])], "already exists")):
        out = ["--out", str(tmp_path / "c")] if "--out" not in args else []
        r = runner.invoke(app, [*base, *args, *out])
        assert r.exit_code == 2 and needle in r.output and "Traceback" not in r.output, r.output
        assert not (tmp_path / "c").exists()


def _lonlat(e, n):
    return LON0 + e * DEG_LON, LAT0 + n * DEG_LAT


def test_od_files_and_polygon_zones_on_the_small_town(tmp_path):
    import geopandas as gpd
    from shapely.geometry import box

    from transitnet.data.city_build import build_city

    town = _town(tmp_path)
    zones = tmp_path / "zones.csv"
    rows = ["id,lon,lat,population,jobs"]
    for zid, (e, n) in (("a", (200, 0)), ("b", (0, 200)), ("c", (400, 200))):
        lon, lat = _lonlat(e, n)
        rows.append(f"{zid},{lon:.8f},{lat:.8f},100,10")
    zones.write_text("\n".join(rows) + "\n")
    od = tmp_path / "od.csv"
    od.write_text("orig,dest,trips\na,b,12\nb,c,5\na,a,7\n")
    c, rep = build_city(osm=town, name="town", zones=zones, od=od, node_spacing_m=50.0)
    assert c.total_demand == 17  # a -> a is no trip between nodes
    (od2 := tmp_path / "bad.csv").write_text("orig,dest,trips\na,z,1\n")
    with pytest.raises(DataError, match="unknown zone 'z'"):
        build_city(osm=town, name="town", zones=zones, od=od2, node_spacing_m=50.0)
    # points: one trip pair on the graph, one far away (dropped, counted)
    (od3 := tmp_path / "pts.csv").write_text(
        "orig_lon,orig_lat,dest_lon,dest_lat,trips\n"
        "%.8f,%.8f,%.8f,%.8f,9\n%.8f,%.8f,%.8f,%.8f,4\n"
        % (*_lonlat(0, 200), *_lonlat(400, 200), *_lonlat(5000, 5000), *_lonlat(0, 200)))
    c, rep = build_city(osm=town, name="town", od=od3, node_spacing_m=50.0)
    assert c.total_demand == 9 and rep.zones_dropped == 1
    # one polygon round the whole town: its population is shared by the 5 design nodes
    poly = tmp_path / "zones.geojson"
    lo, hi = _lonlat(-100, -100), _lonlat(500, 500)
    gpd.GeoDataFrame({"population": [1000.0]}, geometry=[box(*lo, *hi)],
                     crs="EPSG:4326").to_file(poly, driver="GeoJSON")
    c, rep = build_city(osm=town, name="town", zones=poly, node_spacing_m=50.0)
    assert rep.zones_used == 1 and rep.population == pytest.approx(1000)
    assert c.total_demand == 50  # 5 % of 1,000 in the peak hour
    assert (c.origin_totals > 0).sum() == 5  # every node of the polygon produces trips
