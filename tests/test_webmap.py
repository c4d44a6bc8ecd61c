"""The interactive map (issue 11): popups from the network rules and a fast simulation, the
layers, the plain-x/y map of a city without CRS, the command, and the page in a real browser."""

from __future__ import annotations

import re

import numpy as np
import pytest
from typer.testing import CliRunner

from browser_helpers import check_map_drawn, chromium, javascript_errors, open_page
from transitnet.cli import app
from transitnet.network import RouteNetwork
from transitnet.network.frequencies import budget_frequencies
from transitnet.outputs.webmap import build_map, local_script, page_html, route_table
from transitnet.sim import SimConfig, evaluate

runner = CliRunner()


def test_route_table_matches_rules_and_simulation(bloomington):
    """Frequencies and vehicles are the frequency rule's (with the budget); riders add up to
    the simulation's boardings."""
    net = RouteNetwork.existing(bloomington)
    cfg = SimConfig(fleet_budget=40)
    infos = route_table(bloomington, net, alpha=0.3, seed=0, sim_config=cfg)
    fr = budget_frequencies(bloomington, net, 0.3, service=cfg)
    assert [i.frequency for i in infos] == pytest.approx(list(fr.freq))
    assert [i.vehicles for i in infos] == list(fr.vehicles) and sum(fr.vehicles) == 40
    _, _, state = evaluate(bloomington, net, alpha=0.3, seed=0, config=cfg, record=True,
                           return_state=True)
    assert sum(i.riders for i in infos) == state.n_boardings > 0
    assert [i.length_km for i in infos] == pytest.approx(net.route_lengths_m() / 1000)
    k = [i.name for i in infos].index("3 West")
    assert (infos[k].stops, infos[k].nodes) == (12, 13)


def test_map_layers_popups_and_compare(bloomington):
    from transitnet.designers import DesignConfig, design

    net = RouteNetwork.existing(bloomington)
    other = design("random_walk", bloomington, DesignConfig(init="random"), 0)
    m = build_map(bloomington, net, alpha=0.3, crs=bloomington.crs, compare=other,
                  label="existing", compare_label="random walk")
    text = m.get_root().render()  # folium's page (Leaflet's own source not inlined)
    for layer in ("road network", "OD demand by origin", "existing (16 routes)",
                  "random walk (16 routes, dashed)", "stops", "transit centre"):
        assert layer in text, layer
    infos = route_table(bloomington, net, alpha=0.3)
    assert f"{infos[0].riders:,} boardings" in text and "buses/h per direction" in text
    assert "tile.openstreetmap.org" in text  # a basemap where the city has a CRS
    assert "transit centre (node 96)" in text
    # colours as in the GTFS feed and the PNG maps (tab20)
    assert '"color": "#1F77B4"' in text
    assert local_script("leaflet") and local_script("jquery")  # the XStatic packages (issue 18)
    assert not re.search(r"<script src=|<link rel=\"stylesheet\"", page_html(m))  # offline


def test_map_of_a_city_without_crs_is_plain_xy(data_dir):
    from transitnet.data import load_city
    from transitnet.designers import DesignConfig, design

    mandl = load_city("mandl")
    net = design("random_walk", mandl, DesignConfig(init="random"), 0)
    text = build_map(mandl, net, alpha=0.3, riders=False).get_root().render()
    assert "L.CRS.Simple" in text and "L.tileLayer" not in text
    assert "plain x/y (the city has no CRS)" in text and "transit centre" not in text


def test_map_command_and_bad_input(data_dir, tmp_path):
    design = tmp_path / "design.json"
    design.write_text('[{"name": "a", "nodes": ["96", "126", "128"]}]')
    out = tmp_path / "map.html"
    r = runner.invoke(app, ["map", "--city", "bloomington", "--routes", "existing", "--compare",
                            str(design), "--out", str(out)])
    assert r.exit_code == 0, r.output
    assert "basemap in EPSG:32616" in r.output and "design.json (1 routes, dashed)" in \
        out.read_text()
    m2 = str(tmp_path / "m2.html")
    base = ["map", "--city", "bloomington"]
    for args, msg in (
            (["--routes", "existing", "--alpha", "0", "--out", m2], "--alpha"),
            (["--routes", str(tmp_path / "none.json"), "--out", m2], "none.json"),
            (["--routes", "existing", "--out", str(tmp_path / "no" / "m.html")], "does not exist"),
            (["--routes", "existing", "--compare", str(design), "--out", str(design)],
             "is an input of this command")):
        r = runner.invoke(app, base + args)
        assert r.exit_code == 2 and msg in r.output, (args, r.output)
        assert not (tmp_path / "m2.html").exists()


def test_map_in_chromium(bloomington, data_dir, tmp_path):
    """map.html in headless Chromium: no JavaScript error, every layer drawn (16 routes, roads,
    stops, the transit centre as SVG paths), the screenshot not blank where the map is, and a
    click on a route opens its popup with the riders."""
    out = tmp_path / "map.html"
    r = runner.invoke(app, ["map", "--city", "bloomington", "--routes", "existing",
                            "--out", str(out)])
    assert r.exit_code == 0, r.output
    with chromium(tmp_path) as d:
        open_page(d, out)
        assert javascript_errors(d) == []
        m = d.find_element("css selector", ".folium-map")
        n_stops = int(np.count_nonzero(RouteNetwork.existing(bloomington).node_route_counts))
        check_map_drawn(d, m, tmp_path / "map.png", min_paths=16 + 1 + n_stops + 1)
        route = d.find_elements("css selector", ".leaflet-overlay-pane svg path")[2]
        d.execute_script("arguments[0].dispatchEvent(new MouseEvent('click', {bubbles: true,"
                         " clientX: 1, clientY: 1}))", route)
        popup = d.find_elements("css selector", ".leaflet-popup-content")
        text = d.execute_script("return arguments[0].innerText", popup[0]) if popup else ""
        infos = route_table(bloomington, RouteNetwork.existing(bloomington), alpha=0.3)
        assert infos[1].name in text and f"riders\t{infos[1].riders:,} boardings" in text
        assert f"vehicles\t{infos[1].vehicles}" in text
        # the OD demand layer is hidden at first; toggled on, it draws a circle per origin
        before = len(d.find_elements("css selector", ".leaflet-overlay-pane svg path"))
        box = next(lab for lab in d.find_elements("css selector", ".leaflet-control-layers label")
                   if "OD demand by origin" in lab.text)
        box.find_element("css selector", "input").click()
        after = len(d.find_elements("css selector", ".leaflet-overlay-pane svg path"))
        assert after - before == int(np.count_nonzero(bloomington.origin_totals))
        assert javascript_errors(d) == []
