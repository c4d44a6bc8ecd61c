"""A Mandl/Mumford instance as a city of the simulation (`data.instance_city`, `city
from-instance`): daily trips turned into a peak hour by a stated rule, the road graph kept."""

from __future__ import annotations

import numpy as np
import pytest
from typer.testing import CliRunner

from transitnet.cli import app
from transitnet.data import load_city
from transitnet.data.heldout import heldout_cities, road_graph_hash
from transitnet.data.instance_city import evaluation_trips_per_node, instance_city
from transitnet.errors import TransitnetError

runner = CliRunner()


def test_peak_share_and_density_rules_by_hand(data_dir):
    daily = load_city("mandl")
    assert daily.demand.sum() == 15570  # the instance's full symmetric matrix (its README)
    peak = instance_city("mandl")  # default: 10 % of the day in the peak hour
    assert peak.demand.sum() == pytest.approx(1557.0)
    dense = instance_city("mandl", trips_per_node=50)
    assert dense.demand.sum() == pytest.approx(50 * 15)
    assert evaluation_trips_per_node() == 50.0  # 1,000 inhabitants per node × 5 %
    # the OD pattern is the instance's, cell by cell
    np.testing.assert_allclose(dense.demand, daily.demand * (750 / 15570))
    assert "50 trips per node" in dense.source and "× 0.1" in peak.source
    # the road graph, constraints and link times are the instance's: still the held-out city
    want = {r["name"]: r["road_hash"] for r in heldout_cities()}
    assert road_graph_hash(dense) == road_graph_hash(daily) == want["mandl"]
    assert dense.constraints == daily.constraints and dense.transit_center is None


@pytest.mark.parametrize("kwargs, message", [
    ({"peak_share": 0.0}, "--peak-share must be a number in (0, 1]"),
    ({"peak_share": 1.5}, "--peak-share must be a number in (0, 1]"),
    ({"peak_share": float("nan")}, "--peak-share must be a number in (0, 1]"),
    ({"trips_per_node": -3}, "--trips-per-node must be a number in (0, 1e+06]"),
    ({"peak_share": 0.1, "trips_per_node": 50}, "exclusive"),
])
def test_bad_rules_are_one_error(data_dir, kwargs, message):
    with pytest.raises(TransitnetError, match=message.replace("(", r"\(").replace("]", r"\]")
                       .replace("+", r"\+")):
        instance_city("mandl", **kwargs)


def test_city_from_instance_writes_a_folder_the_simulation_reads(tmp_path, data_dir):
    out = tmp_path / "mumford1"
    res = runner.invoke(app, ["city", "from-instance", "mumford1", "--trips-per-node", "50",
                              "--out", str(out)])
    assert res.exit_code == 0, res.output
    city = load_city(out)
    assert city.n_nodes == 70 and city.demand.sum() == pytest.approx(3500, rel=1e-6)
    assert city.constraints.n_routes == 15 and city.constraints.max_nodes == 30
    mumford = load_city("mumford1")
    np.testing.assert_allclose(city.shortest_time, mumford.shortest_time, rtol=1e-9)
    again = runner.invoke(app, ["city", "from-instance", "mumford1", "--out", str(out)])
    assert again.exit_code == 2 and "already exists" in again.output
    bad = runner.invoke(app, ["city", "from-instance", "sioux_falls", "--out",
                              str(tmp_path / "x")])
    assert bad.exit_code == 2 and "unknown instance 'sioux_falls'" in bad.output
    assert not (tmp_path / "x").exists()
