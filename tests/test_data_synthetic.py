"""Synthetic cities (`transitnet city generate`), the gravity model and the size rule (issue 20)."""

from __future__ import annotations

import json
import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from scipy import sparse
from scipy.sparse import csgraph
from typer.testing import CliRunner

from transitnet.cli import app
from transitnet.data.city import DesignConstraints
from transitnet.data.city_folder import write_city_folder
from transitnet.data.gravity import PEAK_SHARE_OF_POPULATION, furness, gravity_demand, mean_cost
from transitnet.data.loaders import load_city_folder
from transitnet.data.synthetic import KINDS, generate_city
from transitnet.errors import TransitnetError

runner = CliRunner()


def _connected(city) -> bool:
    e = city.link_ends
    g = sparse.coo_matrix((np.ones(len(e)), (e[:, 0], e[:, 1])), shape=(city.n_nodes,) * 2)
    return csgraph.connected_components(g, directed=False)[0] == 1


def _check_road_graph(city):
    e = city.link_ends
    assert (e[:, 0] != e[:, 1]).all()  # no self-loops
    assert len({tuple(sorted(p)) for p in e.tolist()}) == len(e)  # no parallel links
    assert _connected(city)
    deg = city.degree
    assert deg.min() >= 1 and deg.max() <= 8 and 2.3 <= deg.mean() <= 4.5
    straight = np.hypot(*(city.xy[e[:, 0]] - city.xy[e[:, 1]]).T)
    assert (city.link_length >= straight).all()  # a road is never shorter than the crow flies
    assert (city.link_length <= 1.25 * straight + 1e-9).all()
    assert 100 <= city.link_length.min() and city.link_length.max() <= 3500
    assert set(np.round(city.link_speed * 3.6, 6)) <= {30.0, 50.0}


@pytest.mark.parametrize("kind", KINDS)
@pytest.mark.parametrize("n", [20, 150, 600])
def test_generated_cities_are_road_like_and_their_demand_sums(kind, n):
    c = generate_city(n, seed=4, kind=kind)
    assert c.n_nodes == n
    _check_road_graph(c)
    assert np.all(np.diagonal(c.demand) == 0) and np.all(c.demand == np.round(c.demand))
    # ≈ 1,000 inhabitants per node, PEAK_SHARE of them travel in the peak hour
    assert c.total_demand == round(PEAK_SHARE_OF_POPULATION * 1000.0 * n)
    assert c.constraints == DesignConstraints.for_size(n)
    assert 0 <= c.transit_center < n
    assert c.origin_totals[c.transit_center] < c.destination_totals[c.transit_center]  # the jobs


@pytest.mark.parametrize("kind", KINDS)
def test_same_seed_same_city_other_seed_another(kind):
    a, b, c = generate_city(80, 7, kind), generate_city(80, 7, kind), generate_city(80, 8, kind)
    for attr in ("xy", "link_ends", "link_length", "link_speed", "demand"):
        assert np.array_equal(getattr(a, attr), getattr(b, attr)), attr
    assert a.transit_center == b.transit_center
    assert not np.array_equal(a.demand, c.demand)


@settings(max_examples=12, deadline=None)
@given(n=st.integers(20, 120), seed=st.integers(0, 2**32 - 1), kind=st.sampled_from(KINDS))
def test_any_seed_gives_a_connected_simple_graph(n, seed, kind):
    _check_road_graph(generate_city(n, seed, kind))


def test_sizes_and_kinds_out_of_range_are_refused():
    for n in (19, 2001, 1.5, True):
        with pytest.raises(TransitnetError, match="--nodes"):
            generate_city(n)
    with pytest.raises(TransitnetError, match="unknown kind 'maze'"):
        generate_city(50, kind="maze")


def test_furness_meets_both_margins_on_a_hand_example():
    # f = [[1, 2], [3, 4]], O = (3, 7), D = (4, 6): T = a_i f_ij b_j with rows summing to O and
    # columns to D; checked on the margins and on the cross-ratio T00 T11 / (T01 T10), which
    # scaling rows and columns never changes: (1·4)/(2·3) = 2/3
    t = furness(np.array([3.0, 7.0]), np.array([4.0, 6.0]), np.array([[1.0, 2.0], [3.0, 4.0]]))
    assert t.sum(axis=1) == pytest.approx([3, 7], rel=1e-8)
    assert t.sum(axis=0) == pytest.approx([4, 6], rel=1e-8)
    assert t[0, 0] * t[1, 1] / (t[0, 1] * t[1, 0]) == pytest.approx(2 / 3, rel=1e-8)


def test_gravity_is_calibrated_to_the_mean_trip_time():
    c = generate_city(150, 1, "grid")
    pop = np.ones(c.n_nodes)
    cost = c.shortest_time
    free, beta0 = gravity_demand(pop, pop, cost, total=1000.0, mean_trip_s=1e9)
    assert beta0 == 0.0  # nothing asks for long trips: no deterrence
    target = 0.6 * mean_cost(free, np.where(np.isfinite(cost), cost, 0))
    t, beta = gravity_demand(pop, pop, cost, total=1000.0, mean_trip_s=target)
    assert beta > 0 and t.sum() == pytest.approx(1000.0)
    assert mean_cost(t, cost) == pytest.approx(target, rel=1e-3)
    assert np.all(np.diagonal(t) == 0)
    with pytest.raises(TransitnetError, match="no population"):
        gravity_demand(np.zeros(3), np.ones(3), np.ones((3, 3)), total=10.0)


def test_size_rule_matches_bloomington_and_covers_big_cities():
    assert DesignConstraints.for_size(143) == DesignConstraints(16, 2, 14)
    for n in (30, 150, 500, 1000, 2000):
        c = DesignConstraints.for_size(n)
        assert 1.3 * n <= c.n_routes * c.max_nodes <= 1.7 * n


def test_written_folder_loads_back_as_the_same_city(tmp_path):
    c = generate_city(60, 2, "organic")
    out = write_city_folder(c, tmp_path / "city")
    back = load_city_folder(out)
    assert back.node_ids == c.node_ids and back.name == c.name
    assert np.allclose(back.xy, c.xy) and np.array_equal(back.link_ends, c.link_ends)
    assert np.allclose(back.link_length, c.link_length)
    assert np.allclose(back.link_speed, c.link_speed)
    assert np.array_equal(back.demand, c.demand)
    assert back.transit_center == c.transit_center and back.constraints == c.constraints
    with pytest.raises(TransitnetError, match="already exists"):
        write_city_folder(c, out)
    assert not [p for p in tmp_path.iterdir() if p.name.endswith(".tmp")]


def test_a_folder_without_city_json_takes_the_size_rule(tmp_path):
    out = write_city_folder(generate_city(400, 0, "grid"), tmp_path / "c")
    (out / "city.json").unlink()
    assert load_city_folder(out).constraints == DesignConstraints.for_size(400)
    (out / "city.json").write_text(json.dumps({"constraints": {"max_nodes": 9}}))
    assert load_city_folder(out).constraints == DesignConstraints(
        DesignConstraints.for_size(400).n_routes, 2, 9)


def test_city_generate_command_writes_a_city_every_command_reads(tmp_path):
    out = tmp_path / "gen"
    r = runner.invoke(app, ["city", "generate", "--nodes", "120", "--seed", "5", "--kind",
                            "radial", "--out", str(out)])
    assert r.exit_code == 0, r.output
    assert "synthetic-radial-120-s5" in r.output and "K=14" in r.output
    r = runner.invoke(app, ["city", "show", str(out), "--json"])
    assert r.exit_code == 0 and json.loads(r.output)["nodes"] == 120
    again = runner.invoke(app, ["city", "generate", "--nodes", "120", "--seed", "5", "--kind",
                                "radial", "--out", str(out)])
    assert again.exit_code == 2 and "already exists" in again.output
    for args, needle in ((["--nodes", "5"], "--nodes must be a whole number in 20..2000"),
                         (["--nodes", "50", "--kind", "maze"], "'maze' is not one of"),
                         (["--nodes", "50", "--seed", "-1"], "--seed")):
        r = runner.invoke(app, ["city", "generate", *args, "--out", str(tmp_path / "x")])
        assert r.exit_code == 2 and needle in r.output and "Traceback" not in r.output, r.output
        assert not (tmp_path / "x").exists()


def test_a_generated_city_simulates_and_designs(tmp_path):
    from transitnet.designers import design
    from transitnet.sim import evaluate

    c = generate_city(100, 3, "organic")
    net = design("greedy_demand", c, seed=0)
    res = evaluate(c, net, alpha=0.5, mode="fast", seed=1)
    assert 0 < res.to_json()["service_rate"] <= 100 and math.isfinite(res.to_json()["psi"])
