"""GTFS export and import (issue 11): the CRS, the feed's tables against hand-computed values,
gtfs-kit's validator on the real and a designed Bloomington network, the round trip, bad input."""

from __future__ import annotations

import io
import json
import zipfile

import numpy as np
import pandas as pd
import pytest
from typer.testing import CliRunner

from transitnet.cli import app
from transitnet.data.city import City
from transitnet.errors import TransitnetError
from transitnet.network import RouteNetwork
from transitnet.network.frequencies import budget_frequencies
from transitnet.network.service import ServiceSettings
from transitnet.outputs.geo import check_crs_fits, to_lonlat
from transitnet.data.gtfs_feed import read_feed, trip_patterns, validate_feed
from transitnet.outputs.gtfs import export_gtfs, feed_tables, write_feed_zip
from transitnet.outputs.gtfs_import import read_gtfs_network

runner = CliRunner()
TABLES = {"agency", "stops", "routes", "trips", "stop_times", "frequencies", "calendar",
          "shapes", "feed_info"}


def _line_city(crs="EPSG:32616"):
    """Three nodes 600 m apart on a line near Bloomington's centre (UTM 16N), 10 m/s roads:
    every link takes 60 s."""
    dem = np.zeros((3, 3))
    dem[0, 2] = dem[2, 0] = 20.0
    return City(name="line", node_ids=["a", "b", "c"],
                xy=np.array([[536000.0, 4335000.0], [536600.0, 4335000.0], [537200.0, 4335000.0]]),
                link_ends=np.array([[0, 1], [1, 2]]), link_length=np.array([600.0, 600.0]),
                link_speed=np.array([10.0, 10.0]), demand=dem, crs=crs)


def _tables_of(path) -> dict[str, pd.DataFrame]:
    with zipfile.ZipFile(path) as zf:
        return {n[:-4]: pd.read_csv(io.BytesIO(zf.read(n)), dtype=str) for n in zf.namelist()}


def test_bloomington_crs_lands_in_bloomington(bloomington):
    """EPSG:32616 (UTM 16N) puts the nodes on Bloomington, Indiana (39.17 N, 86.53 W, the
    city's published position); swapped axes or the British grid do not fit them."""
    assert bloomington.crs == "EPSG:32616"
    ll = check_crs_fits(bloomington, bloomington.crs)
    lon, lat = ll.mean(axis=0)
    assert abs(lat - 39.17) < 0.05 and abs(lon + 86.53) < 0.05
    assert 39.0 < ll[:, 1].min() and ll[:, 1].max() < 39.3
    with pytest.raises(TransitnetError, match="does not fit the coordinates of bloomington"):
        check_crs_fits(bloomington, "EPSG:27700")
    swapped = City(**{**{k: getattr(bloomington, k) for k in (
        "name", "node_ids", "link_ends", "link_length", "link_speed", "demand")},
        "xy": bloomington.xy[:, ::-1]})
    with pytest.raises(TransitnetError, match="outside the CRS's area of use"):
        check_crs_fits(swapped, "EPSG:32616")
    with pytest.raises(TransitnetError, match="not a coordinate reference system"):
        check_crs_fits(bloomington, "EPSG:nonsense")


def test_feed_tables_hand_computed():
    """Route a-b-c: stop times from 60 s links and the 60 s dwell (the last stop too: the
    trip's duration is the one-way time), headway 3600 / f, shape along the road in metres."""
    c = _line_city()
    net = RouteNetwork(c, [(0, 1, 2)])
    t = feed_tables(c, net, alpha=1.0, start_date="20260105", service_start="07:00:00")
    assert set(t) == TABLES
    st = t["stop_times"]
    fwd = st[st.trip_id == "route_1_0"]
    assert fwd.stop_id.tolist() == ["a", "b", "c"]
    assert fwd.arrival_time.tolist() == ["07:00:00", "07:01:00", "07:03:00"]
    assert fwd.departure_time.tolist() == ["07:00:00", "07:02:00", "07:04:00"]
    assert fwd.shape_dist_traveled.tolist() == [0.0, 600.0, 1200.0]
    back = st[st.trip_id == "route_1_1"]
    assert back.stop_id.tolist() == ["c", "b", "a"]
    fr = budget_frequencies(c, net, 1.0)
    f = t["frequencies"]
    assert f.headway_secs.tolist() == [round(3600 / fr.freq[0])] * 2
    # service window = the simulated horizon H (10,000 s) from 07:00
    assert f.start_time.tolist() == ["07:00:00"] * 2 and f.end_time.tolist() == ["09:46:40"] * 2
    assert t["shapes"].shape_dist_traveled.tolist() == [0.0, 600.0, 1200.0] * 2
    assert t["routes"].route_type.tolist() == [3]
    assert not t["routes"].route_color.str.startswith("#").any()
    assert t["calendar"].start_date.tolist() == ["20260105"]
    assert t["calendar"].end_date.tolist() == ["20270104"]
    lat = t["stops"].stop_lat.to_numpy()
    assert np.allclose(lat, to_lonlat(c.xy, "EPSG:32616")[:, 1], atol=1e-6)


def test_existing_bloomington_feed_is_valid_and_round_trips(bloomington, tmp_path):
    """The real network's feed: gtfs-kit finds no error; read back it is the same 16 routes
    (names, stop sequences, the road walk with gap nodes) with the simulation's headways."""
    net = RouteNetwork.existing(bloomington)
    path = tmp_path / "feed.zip"
    s = export_gtfs(bloomington, net, path, alpha=0.3, start_date="20260105")
    assert len(s.errors) == 0, s.errors
    assert set(_tables_of(path)) == TABLES
    assert (s.routes, s.stops, s.trips, s.fleet_size) == (16, 114, 32, 49)
    fr = budget_frequencies(bloomington, net, 0.3)
    assert s.headways_s == [round(3600 / f) for f in fr.freq]
    back, report = read_gtfs_network(path, bloomington)
    assert [r.name for r in back.routes] == [r.name for r in net.routes]
    assert [r.stop_nodes for r in back.routes] == [r.stop_nodes for r in net.routes]
    assert [r.nodes for r in back.routes] == [r.nodes for r in net.routes]  # gap 47-56-121
    assert max(m.distance_m for m in report.matches.values()) < 0.01
    pats = trip_patterns(read_feed(path))
    assert all(p.both_directions for p in pats)
    assert [p.headways_s for p in pats] == [[h, h] for h in s.headways_s]
    # the shape of "3 West" passes the gap node 56 that is no stop
    shapes = _tables_of(path)["shapes"]
    k = [r.name for r in net.routes].index("3 West")
    n_shape = (shapes.shape_id == f"route_{k + 1}_0").sum()
    assert n_shape == len(net.routes[k].nodes) == net.routes[k].n_stops + 1


def test_designed_network_feed_under_a_budget(bloomington, tmp_path):
    """A random-walk design held to 30 vehicles: valid feed, headways from the budgeted
    frequencies (cycle / vehicles), and the round trip keeps every route."""
    from transitnet.designers import DesignConfig, design

    net = design("random_walk", bloomington, DesignConfig(init="random"), 0)
    service = ServiceSettings(fleet_budget=30)
    path = tmp_path / "design.zip"
    s = export_gtfs(bloomington, net, path, alpha=1.0, service=service, start_date="20260105")
    assert len(s.errors) == 0, s.errors
    fr = budget_frequencies(bloomington, net, 1.0, service=service)
    assert fr.budget_bound and s.budget_bound and s.fleet_size == 30
    assert s.headways_s == [max(round(3600 / f), 1) for f in fr.freq]
    back, _ = read_gtfs_network(path, bloomington)
    assert [r.nodes for r in back.routes] == [r.nodes for r in net.routes]


def test_validator_catches_a_broken_feed(tmp_path):
    """The check can fail: a '#' colour and a stop time naming an unknown stop are errors."""
    c = _line_city()
    t = feed_tables(c, RouteNetwork(c, [(0, 1, 2)]), alpha=1.0, start_date="20260105")
    t["routes"]["route_color"] = "#" + t["routes"]["route_color"]
    t["stop_times"].loc[0, "stop_id"] = "zzz"
    write_feed_zip(t, tmp_path / "bad.zip")
    problems = validate_feed(tmp_path / "bad.zip")
    msgs = " ".join(problems[problems.type == "error"].message)
    assert "route_color" in msgs and "stop_id" in msgs


def test_import_refuses_a_stop_far_from_every_node(tmp_path):
    c = _line_city()
    t = feed_tables(c, RouteNetwork(c, [(0, 1, 2)]), alpha=1.0, start_date="20260105")
    t["stops"].loc[t["stops"].stop_id == "b", "stop_lat"] += 0.01  # ~1.1 km north
    write_feed_zip(t, tmp_path / "far.zip")
    with pytest.raises(TransitnetError, match=r"far.zip: stop 'b' is 11\d\d m from the nearest"):
        read_gtfs_network(tmp_path / "far.zip", c)
    # within the limit it is matched, and the distance reported
    net, rep = read_gtfs_network(tmp_path / "far.zip", c, max_stop_distance_m=2000)
    assert net.routes[0].nodes == (0, 1, 2)
    assert 1100 < rep.matches["b"].distance_m < 1200


def test_export_cli_crs_and_bad_inputs(data_dir, tmp_path):
    out = tmp_path / "f.zip"
    base = ["export", "gtfs", "--routes", "existing", "--alpha", "0.3", "--out", str(out)]
    r = runner.invoke(app, base + ["--city", "sioux_falls"])
    assert r.exit_code == 2 and "sioux_falls has no coordinate reference system" in r.output
    assert "--crs EPSG" in r.output and not out.exists()
    r = runner.invoke(app, base + ["--city", "sioux_falls", "--crs", "EPSG:32616"])
    assert r.exit_code == 2 and "does not fit the coordinates of sioux_falls" in r.output
    for extra, msg in ((["--alpha", "0"], "--alpha"),
                       (["--fleet-budget", "3"], "fleet budget 3 is below the number of routes"),
                       (["--service-start", "7am"], "--service-start must be a time HH:MM:SS"),
                       (["--start-date", "2026-01-05"], "--start-date must be a real calendar date YYYYMMDD"),
                       (["--crs", "EPSG:99999999"], "not a coordinate reference system")):
        r = runner.invoke(app, base + ["--city", "bloomington", *extra])
        assert r.exit_code == 2 and msg in r.output, (extra, r.output)
        assert not out.exists()
    r = runner.invoke(app, ["export", "gtfs", "--city", "bloomington", "--routes", "existing",
                            "--alpha", "0.3", "--out", str(tmp_path / "no" / "f.zip")])
    assert r.exit_code == 2 and "does not exist" in r.output
    r = runner.invoke(app, base + ["--city", "bloomington", "--start-date", "20260105"])
    assert r.exit_code == 0, r.output
    assert "gtfs-kit validate: no errors" in r.output


def test_gtfs_feed_as_routes_in_simulate_and_network_check(data_dir, tmp_path):
    """`--routes feed.zip` / `gtfs:PATH`: the existing network through its own feed simulates
    to the same numbers and checks to the same frequencies."""
    feed = tmp_path / "feed.zip"
    r = runner.invoke(app, ["export", "gtfs", "--city", "bloomington", "--routes", "existing",
                            "--alpha", "0.3", "--start-date", "20260105", "--out", str(feed)])
    assert r.exit_code == 0, r.output
    res = {}
    for name, routes in (("existing", "existing"), ("feed", str(feed))):
        j = tmp_path / f"{name}.json"
        r = runner.invoke(app, ["simulate", "--city", "bloomington", "--routes", routes,
                                "--alpha", "0.3", "--json", str(j)])
        assert r.exit_code == 0, r.output
        res[name] = json.loads(j.read_text())
    assert "114 stops matched to the nearest road node" in r.output
    for k in ("service_rate", "wait_time_min", "transfer_rate", "travel_time_min",
              "fleet_size", "psi", "omega", "frequencies", "vehicles"):
        assert res["feed"][k] == res["existing"][k], k
    # a feed is held to the design rules like a routes file (issue 17): the real network's
    # longest route (24 nodes) exceeds Bloomington's L_max of 14 ...
    r = runner.invoke(app, ["network", "check", "--city", "bloomington", "--routes",
                            f"gtfs:{feed}", "--alpha", "0.3", "--json"])
    assert r.exit_code == 2 and "has 18 nodes; allowed 2..14" in r.output, r.output
    # ... and passes with the limits it meets
    r = runner.invoke(app, ["network", "check", "--city", "bloomington", "--routes",
                            f"gtfs:{feed}", "--alpha", "0.3", "--json", "--max-nodes", "24"])
    assert r.exit_code == 0, r.output
    chk = json.loads(r.stdout[r.stdout.index("{"):])
    assert chk["fleet_size"] == 49 and len(chk["routes"]) == 16
    r = runner.invoke(app, ["simulate", "--city", "bloomington", "--routes",
                            f"gtfs:{tmp_path / 'missing.zip'}", "--alpha", "0.3"])
    assert r.exit_code == 2 and "missing.zip: GTFS feed not found" in r.output
    (tmp_path / "junk.zip").write_text("not a zip")
    r = runner.invoke(app, ["simulate", "--city", "bloomington", "--routes",
                            str(tmp_path / "junk.zip"), "--alpha", "0.3"])
    assert r.exit_code == 2 and "junk.zip: not a readable GTFS feed (not a zip archive" in \
        r.output


from hypothesis import HealthCheck, given, settings, strategies as st  # noqa: E402


@settings(max_examples=8, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture])
@given(seed=st.integers(0, 10_000), alpha=st.sampled_from([0.3, 1.0]))
def test_round_trip_and_trip_times_hold_for_any_design(bloomington, tmp_path, seed, alpha):
    """For any random-walk design: read back, the feed is the same network; every trip's
    times never go back, and its duration is the route's one-way time (link times + dwell)."""
    from transitnet.designers import DesignConfig, design

    net = design("random_walk", bloomington, DesignConfig(init="random"), seed)
    t = feed_tables(bloomington, net, alpha=alpha, start_date="20260105")
    path = tmp_path / f"p{seed}.zip"
    write_feed_zip(t, path)
    back, _ = read_gtfs_network(path, bloomington)
    assert [r.nodes for r in back.routes] == [r.nodes for r in net.routes]
    secs = lambda s: sum(int(x) * m for x, m in zip(s.split(":"), (3600, 60, 1)))  # noqa: E731
    times = net.route_times(60.0)
    for k in range(net.n_routes):
        for d in (0, 1):
            st_ = t["stop_times"][t["stop_times"].trip_id == f"route_{k + 1}_{d}"]
            arr = [secs(x) for x in st_.arrival_time]
            dep = [secs(x) for x in st_.departure_time]
            flat = [v for pair in zip(arr, dep) for v in pair]
            assert flat == sorted(flat)
            assert abs((dep[-1] - dep[0]) - times[k]) <= 1  # whole seconds
