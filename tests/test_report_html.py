"""report.html (issue 11): `simulate --report`, the experiment's and the frontier's page — what
they hold, that they are self-contained, bad paths refused before a run, and the pages in a
real browser (no JavaScript error, every figure and map drawn)."""

from __future__ import annotations

import html
import json
import re

import pytest
from typer.testing import CliRunner

from browser_helpers import check_map_drawn, chromium, javascript_errors, open_page
from transitnet.cli import app
from transitnet.experiments import ExperimentSettings, run_experiment
from transitnet.outputs.html_page import invocation

runner = CliRunner()


def _external_refs(text: str) -> list[str]:
    """Scripts, style sheets and images the page would fetch (the maps' srcdoc included)."""
    text = html.unescape(text)
    return re.findall(r"<script src=\"[^\"]+\"|<link rel=\"stylesheet\" href=\"[^\"]+\"|"
                      r"<img[^>]+src=\"(?!data:)[^\"]+\"", text)


def test_simulate_report(data_dir, tmp_path, monkeypatch):
    """The page of a designed network: the metrics of the run, one row per route, the
    figure, its map beside the real network's, and the command (as the console entry point
    sees it: sys.argv)."""
    design = tmp_path / "design.json"
    design.write_text(json.dumps([{"name": "A", "nodes": ["96", "126", "128", "129"]},
                                  {"name": "B", "nodes": ["1", "3"]}]))
    rep, js = tmp_path / "report.html", tmp_path / "sim.json"
    args = ["simulate", "--city", "bloomington", "--routes", str(design), "--alpha", "0.3",
            "--json", str(js), "--report", str(rep)]
    monkeypatch.setattr("sys.argv", ["/usr/local/bin/transitnet", *args])
    r = runner.invoke(app, args)
    assert r.exit_code == 0, r.output
    res = json.loads(js.read_text())
    text = rep.read_text()
    assert f"<td>{res['service_rate']:.2f}</td>" in text
    assert f"<td>{res['fleet_size']}</td>" in text
    assert text.count("<iframe") == 2  # the design and the real network
    assert text.count("<img class=\"figure\"") == 1
    assert re.search(r"<td>A</td><td>4</td>", text) and re.search(r"<td>B</td><td>2</td>", text)
    assert f"<pre class='command' id='command'>transitnet simulate --city bloomington --routes " \
           f"{design} --alpha 0.3 --json {js} --report {rep}</pre>" in html.unescape(text)
    assert _external_refs(text) == []  # Leaflet and jQuery inlined from XStatic (issue 18)


def test_simulate_report_bad_paths_refused_before_the_run(data_dir, tmp_path):
    base = ["simulate", "--city", "bloomington", "--routes", "existing", "--alpha", "0.3"]
    r = runner.invoke(app, base + ["--report", str(tmp_path / "no" / "r.html")])
    assert r.exit_code == 2 and "--report: folder" in r.output and "Service" not in r.output
    r = runner.invoke(app, base + ["--report", str(tmp_path)])
    assert r.exit_code == 2 and "is a folder" in r.output
    same = str(tmp_path / "x.html")
    r = runner.invoke(app, base + ["--report", same, "--json", same])
    assert r.exit_code == 2 and "is the --json file too" in r.output


def _small_experiment(out, **kw):
    settings = ExperimentSettings(city="bloomington", alphas=(0.3,), inits=("random",),
                                  n_designs=2, designers=("real_world", "random_walk",
                                                          "greedy_demand"),
                                  eval_mode="fast", ga_seconds=1.0, **kw)
    return run_experiment(out, settings)


def test_experiment_report(data_dir, tmp_path):
    """The experiment's page: summary tables, the bar chart, and the map of the best design
    (highest R_final) of every designer beside the real network."""
    rows = _small_experiment(tmp_path / "exp")
    text = (tmp_path / "exp" / "report.html").read_text()
    assert "<table>" in text and "Terminal reward R_final" in text
    assert text.count("<img class=\"figure\"") == 1  # bars.png (bars_random.png is the same)
    best = {}
    for r in rows:
        if r["designer"] != "real_world" and (r["designer"] not in best or
                                              float(r["reward"]) > float(best[r["designer"]]["reward"])):
            best[r["designer"]] = r
    assert text.count("<iframe") == 1 + len(best) == 3
    for d, label in (("random_walk", "Random walk"), ("greedy_demand", "Greedy demand")):
        assert (f"best {label}: random start, α = 0.3, seed {best[d]['seed']}, R_final "
                f"{float(best[d]['reward']):.2f}") in text
    assert _external_refs(text) == []  # Leaflet and jQuery inlined from XStatic (issue 18)
    _small_experiment(tmp_path / "nomaps", maps=False)
    assert "<iframe" not in (tmp_path / "nomaps" / "report.html").read_text()


def test_frontier_report(data_dir, tmp_path):
    from transitnet.experiments.runner import run_frontier

    settings = ExperimentSettings(city="bloomington", alphas=(0.3,), inits=("random",),
                                  n_designs=1, designers=("real_world",), eval_mode="fast",
                                  maps=False)
    run_frontier(tmp_path / "fr", settings, [20, 30])
    text = (tmp_path / "fr" / "report.html").read_text()
    assert "Cost–service frontier" in text and text.count("<img class=\"figure\"") == 1
    for b in ("20", "30", "existing"):
        assert f"href='budget_{b}/report.html'" in text
        assert (tmp_path / "fr" / f"budget_{b}" / "report.html").is_file()


@pytest.mark.slow  # an experiment and a simulation first, then two pages (~15 s)
def test_reports_in_chromium(data_dir, tmp_path):
    """Both pages in headless Chromium: no JavaScript error, every figure decoded, every map
    drawn (SVG paths inside its iframe, a screenshot that is not blank)."""
    _small_experiment(tmp_path / "exp")
    rep = tmp_path / "sim.html"
    r = runner.invoke(app, ["simulate", "--city", "bloomington", "--routes", "existing",
                            "--alpha", "0.3", "--report", str(rep)])
    assert r.exit_code == 0, r.output
    with chromium(tmp_path) as d:
        for name, page in (("experiment", tmp_path / "exp" / "report.html"), ("simulate", rep)):
            open_page(d, page, settle_s=1.5)
            assert javascript_errors(d) == [], name
            imgs = d.find_elements("css selector", "img.figure")
            assert imgs, name
            for img in imgs:
                assert d.execute_script("return arguments[0].complete && "
                                        "arguments[0].naturalWidth", img) > 100
            frames = d.find_elements("css selector", "iframe.map")
            assert len(frames) == (3 if name == "experiment" else 1)
            for k, frame in enumerate(frames):
                d.execute_script("arguments[0].scrollIntoView()", frame)
                d.switch_to.frame(frame)
                try:
                    assert javascript_errors(d) == []
                    check_map_drawn(d, d.find_element("css selector", ".folium-map"),
                                    tmp_path / f"{name}_map{k}.png", min_paths=18)
                finally:
                    d.switch_to.default_content()
            assert d.find_element("id", "command").text == invocation()  # this process
            d.save_screenshot(str(tmp_path / f"{name}_page.png"))


def test_learning_curves_of_the_policies_used(data_dir, tmp_path):
    """A learned designer's training run with a curve.png puts it on the page; a policy file
    without one (a shipped policy) adds nothing."""
    from dataclasses import replace

    from transitnet.data import load_city
    from transitnet.experiments.reports import experiment_sections, learning_curves

    run = tmp_path / "runs" / "bloomington-a0.3-random"
    run.mkdir(parents=True)
    (run / "policy.pt").write_bytes(b"")
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots()
    ax.plot([1, 2, 3])
    fig.savefig(run / "curve.png")
    plt.close(fig)
    bare = tmp_path / "shipped" / "policy.pt"
    bare.parent.mkdir()
    bare.write_bytes(b"")
    settings = replace(ExperimentSettings(city="bloomington", maps=False),
                       learned_policy_files=((0.3, "random", str(run / "policy.pt")),
                                             (1.0, "random", str(bare)),
                                             (1.0, "transit_center", str(run))))
    assert learning_curves(settings) == [run / "curve.png"]
    secs = "".join(experiment_sections(tmp_path / "empty", [], settings, load_city("bloomington")))
    assert "<h2>Learning curves</h2>" in secs and secs.count('<img class="figure"') == 1
