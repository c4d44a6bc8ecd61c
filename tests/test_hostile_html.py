"""Hostile names in the HTML pages (issue 17): route, stop, city and file names that carry markup
or script reach the map (`transitnet map`) and report.html as text — never as HTML, never as
script. Unit checks on the written pages and on the escaping helpers, then the pages in headless
Chromium: no alert fires, no injected element exists, and the names read as text in the popups,
tooltips, layer list and titles."""

from __future__ import annotations

import html
import json
import re
import shutil
import types

import numpy as np
import pytest
from typer.testing import CliRunner

from browser_helpers import chromium, javascript_errors, open_page
from transitnet.cli import app
from transitnet.data.city import City
from transitnet.network import RouteNetwork
from transitnet.network.routes import Route
from transitnet.outputs.escape import html_text, js_string, markdown_html
from transitnet.experiments.reports import summary_section
from transitnet.outputs.html_page import map_iframe, route_figure, write_simulation_report
from transitnet.outputs.webmap import build_map, page_html, route_table
from transitnet.sim import SimConfig

runner = CliRunner()

PAYLOADS = ["</script><script>alert(1)</script>", '"><img src=x onerror=alert(1)>',
            "<b>bold</b>", "'; alert(1); '", "${alert(1)}`+alert(1)+`", "<!-- <script>",
            "\\x3cimg src=x onerror=alert(1)\\x3e", "a\u2028b\u2029c"]
"""Each breaks a different context: the script element, an attribute, HTML text, a quoted JS
string, a JS template literal (what folium uses), an HTML comment, a JS escape that a template
literal turns into '<', and the two line separators older JavaScript ends a string at."""

FILE_PAYLOADS = ['"><img src=x onerror=alert(1)>', "'; alert(1); '", "${alert(1)}"]
"""Payloads that can be file names (no '/')."""

RAW_MARKERS = ("<script>alert", "<img src=x", "<b>bold", "'; alert")
"""What a payload looks like unescaped in a page."""


def _line_city(name="line", ids=("a", "b", "c")):
    """Three nodes 600 m apart near Bloomington (UTM 16N), with demand."""
    dem = np.zeros((3, 3))
    dem[0, 2] = dem[2, 0] = 20.0
    return City(name=name, node_ids=list(ids),
                xy=np.array([[536000.0, 4335000.0], [536600.0, 4335000.0], [537200.0, 4335000.0]]),
                link_ends=np.array([[0, 1], [1, 2]]), link_length=np.array([600.0, 600.0]),
                link_speed=np.array([10.0, 10.0]), demand=dem, crs="EPSG:32616", transit_center=1)


def _hostile_map(payload: str, **kw):
    c = _line_city(name=payload, ids=(f"{payload}0", f"{payload}1", f"{payload}2"))
    net = RouteNetwork(c, [Route((0, 1, 2), payload), Route((1, 2), payload + " 2")])
    return c, net, build_map(c, net, alpha=0.3, crs=c.crs, label=payload, riders=False, **kw)


def _unescaped(text: str, payload: str) -> list[str]:
    """Where `payload` (one with an HTML-special character: inert otherwise) or a raw marker
    appears in a page as it is (not escaped)."""
    hits = [payload] if re.search(r"[<>&\"']", payload) and payload in text else []
    return hits + [m for m in RAW_MARKERS if m in text]


def _template_literals(text: str) -> int:
    """Backticks in the map's own script (folium's, not Leaflet's) outside its string
    literals: a template literal there would evaluate a `${...}` in a name."""
    script = [s for s in re.findall(r"<script>(.*?)</script>", text, re.S) if "L.map(" in s][-1]
    return re.sub(r'"(?:[^"\\\n]|\\.)*"', '""', script).count("`")


# ----------------------------------------------------------------------------------------------
# the escaping helpers
# ----------------------------------------------------------------------------------------------
@pytest.mark.parametrize("payload", PAYLOADS + ["\ud800 lone surrogate", "Zürich ☃ שלום"])
def test_js_string_round_trips_and_cannot_leave_the_script(payload):
    lit = js_string(payload)
    assert json.loads(lit) == payload  # the same string once parsed
    assert lit.isascii() and not re.search(r"[<>&\u2028\u2029]", lit)
    assert lit.startswith('"') and '"' not in lit[1:-1].replace('\\"', "")


@pytest.mark.parametrize("payload", PAYLOADS)
def test_html_text_escapes_markup_and_quotes(payload):
    out = html_text(payload)
    assert not re.search(r"[<>\"']", out) and html.unescape(out) == payload
    assert html_text("\ud800x") == "\ufffdx"  # writable as UTF-8


def test_markdown_keeps_raw_html_and_script_links_as_text():
    md = ("# Experiment: </script><script>alert(1)</script>\n\n| Metric | <b>bold</b> |\n"
          "|---|---|\n| x | \"><img src=x onerror=alert(1)> |\n\n"
          "<div onclick='alert(1)'>block</div>\n\n[click](javascript:alert(1)) "
          "![i](JaVaScRiPt:alert(2)) [ok](https://example.org/a)\n")
    out = markdown_html(md)
    for raw in ("<script>", "<img src=x", "<b>bold", "<div onclick", "javascript:",
                "JaVaScRiPt:"):
        assert raw not in out, raw
    assert "&lt;b&gt;bold&lt;/b&gt;" in out and "<table>" in out and "<td>x</td>" in out
    assert '<a href="https://example.org/a">ok</a>' in out


# ----------------------------------------------------------------------------------------------
# the written pages
# ----------------------------------------------------------------------------------------------
@pytest.mark.parametrize("payload", PAYLOADS)
def test_map_page_has_no_raw_payload(payload):
    """City, route, stop (node id) and layer names all carry the payload; the page holds it only
    escaped: as HTML entities inside a JavaScript string literal."""
    _, _, m = _hostile_map(payload, compare_label=payload)
    text = page_html(m)
    assert _unescaped(text, payload) == [] and _template_literals(text) == 0
    # the route's tooltip and popup carry the escaped name as a JS string literal
    assert js_string(f"<div>{html_text(payload)}: {html_text(payload)}</div>") in text
    assert js_string(f"<b>{html_text(payload)}</b>")[:-1] in text
    assert html_text(payload) in text  # the title box (HTML text)


@pytest.mark.parametrize("payload", PAYLOADS)
def test_report_page_has_no_raw_payload(tmp_path, payload):
    """report.html of a simulation of a hostile city and network: the tables, the caption, the
    title and the map iframe (sandboxed) hold the names only escaped."""
    c, net, _ = _hostile_map(payload)
    rep = tmp_path / "r.html"
    write_simulation_report(rep, c, net, {}, label=payload, alpha=0.3, mode="fast", seed=0,
                            sim_config=SimConfig(), command=f"transitnet simulate {payload}")
    text = rep.read_text(encoding="utf-8")
    assert _unescaped(text, payload) == []
    frames = re.findall(r"<iframe [^>]*>", text)
    assert frames and all('sandbox="allow-scripts"' in f for f in frames)
    assert "allow-same-origin" not in text
    # inside srcdoc, once unescaped, it is the map page: still no raw payload
    doc = html.unescape(re.search(r'srcdoc="([^"]*)"', text).group(1))
    assert _unescaped(doc, payload) == [] and "L.map(" in doc


def test_experiment_summary_section_escapes_names(tmp_path):
    md = tmp_path / "summary.md"
    md.write_text("# Experiment: x\n\n| Metric | </script><script>alert(1)</script> |\n|---|---|\n"
                  "| R | 1 |\n", encoding="utf-8")
    out = "".join(summary_section(md))
    assert "<script>" not in out and "&lt;/script&gt;&lt;script&gt;alert(1)" in out


def test_route_figure_takes_names_with_dollar_signs():
    """Route names are text in the PNG too: '$' would otherwise start a (broken) formula."""
    infos = [types.SimpleNamespace(name=n, riders=3, vehicles=1)
             for n in (r"$\x$", "$", "a $^$ b", "<b>bold</b>")]
    png = route_figure(infos, r"$\broken$: riders")
    assert png[:8] == b"\x89PNG\r\n\x1a\n" and len(png) > 1000


def test_map_iframe_is_sandboxed():
    _, _, m = _hostile_map("x")
    frame = map_iframe(m, '"><img src=x onerror=alert(1)>')
    assert frame.count("<iframe") == 1 and 'sandbox="allow-scripts"' in frame
    assert "<img src=x" not in frame and 'title="&quot;&gt;&lt;img' in frame


# ----------------------------------------------------------------------------------------------
# a hostile city folder through the commands
# ----------------------------------------------------------------------------------------------
def _hostile_city_folder(data_dir, folder, city_name: str, route_names: list[str]):
    """A copy of Bloomington whose city.json name and first routes' names are hostile."""
    folder.mkdir()
    for f in ("nodes.csv", "links.csv", "demand.csv"):
        shutil.copy(data_dir / "bloomington" / f, folder / f)
    routes = json.loads((data_dir / "bloomington" / "existing_routes.json").read_text())[:6]
    for r, n in zip(routes, route_names):
        r["name"] = n
    (folder / "existing_routes.json").write_text(json.dumps(routes))
    (folder / "city.json").write_text(json.dumps({"name": city_name, "crs": "EPSG:32616",
                                                  "transit_center": "96"}))
    return routes


def test_map_command_page_has_no_raw_payload(data_dir, tmp_path):
    folder = tmp_path / "city"
    _hostile_city_folder(data_dir, folder, PAYLOADS[0], PAYLOADS[:6])
    design = tmp_path / f"{FILE_PAYLOADS[0]}.json"
    design.write_text(json.dumps([{"name": PAYLOADS[2], "nodes": ["96", "126", "128"]}]))
    out = tmp_path / "map.html"
    r = runner.invoke(app, ["map", "--city", str(folder), "--routes", "existing", "--compare",
                            str(design), "--no-riders", "--out", str(out)])
    assert r.exit_code == 0, r.output
    text = out.read_text(encoding="utf-8")
    for p in PAYLOADS[:6] + [FILE_PAYLOADS[0]]:
        assert _unescaped(text, p) == [], p


# ----------------------------------------------------------------------------------------------
# in the browser
# ----------------------------------------------------------------------------------------------
RECORD_ALERTS = ("window.__alerts = [];"
                 "for (const f of ['alert', 'confirm', 'prompt']) {"
                 "  window[f] = function (m) { window.__alerts.push(f + ':' + m); }; }")
"""Run in every document (frames included) before its scripts: a dialog call is recorded."""

INJECTED = """
const found = [];
for (const e of document.querySelectorAll('img:not(.leaflet-tile):not(.figure)'))
  found.push('img ' + e.outerHTML);
for (const e of document.querySelectorAll('b')) if (e.textContent === 'bold') found.push('b');
for (const e of document.querySelectorAll('script'))
  if (/^\\s*alert\\(1\\)\\s*$/.test(e.textContent)) found.push('script ' + e.textContent);
for (const e of document.querySelectorAll('*'))
  for (const a of e.attributes) if (/^on/i.test(a.name)) found.push('handler ' + a.name);
return found;
"""
"""Elements a payload would have injected: an <img> (other than a basemap tile or a report
figure), a <b> holding only 'bold', a script that is `alert(1)`, any inline event handler."""


def _alerts(d) -> list[str]:
    from selenium.common.exceptions import NoAlertPresentException

    try:
        text = d.switch_to.alert.text  # a real dialog (the recorder did not run)
        d.switch_to.alert.accept()
        return [f"dialog:{text}"]
    except NoAlertPresentException:
        return d.execute_script("return window.__alerts || ['recorder missing']")


def _browser(tmp_path):
    return chromium(tmp_path)


def _open(d, path, settle_s=1.0):
    open_page(d, path, settle_s=settle_s)
    return _alerts(d), d.execute_script(INJECTED)


def _route_texts(d) -> tuple[list[str], list[str]]:
    """(popup texts, tooltip texts) of every interactive line and circle of the current map,
    hovered and clicked one by one."""
    return d.execute_script("""
        const popups = [], tips = [];
        const ev = (t) => new MouseEvent(t, {bubbles: true, clientX: 5, clientY: 5});
        for (const p of document.querySelectorAll(
                '.leaflet-overlay-pane svg path.leaflet-interactive')) {
            p.dispatchEvent(ev('mouseover'));
            for (const t of document.querySelectorAll('.leaflet-tooltip')) tips.push(t.innerText);
            p.dispatchEvent(ev('mouseout'));
            p.dispatchEvent(ev('click'));
            for (const t of document.querySelectorAll('.leaflet-popup-content'))
                popups.push(t.innerText);
        }
        return [popups, tips];""")


def test_detector_catches_a_real_injection(tmp_path):
    """The checks can fail: a page with the payloads unescaped records the alert and the
    injected elements."""
    page = tmp_path / "bad.html"
    page.write_text("<html><body><p>" + '"><img src=x onerror=alert(1)>' + "<b>bold</b>"
                    "</p><script>alert(1)</script></body></html>")
    with _browser(tmp_path) as d:
        d.execute_cdp_cmd("Page.addScriptToEvaluateOnNewDocument", {"source": RECORD_ALERTS})
        alerts, injected = _open(d, page, settle_s=0.3)
    assert "alert:1" in alerts and len(alerts) >= 2
    assert any(i.startswith("img") for i in injected) and "b" in injected
    assert any(i.startswith("script") for i in injected)


def test_hostile_names_in_the_browser(data_dir, tmp_path):
    """`map` and `simulate --report` on a city whose name and route names are payloads, with a
    compare file whose name is one: no dialog, nothing injected, no JavaScript error, and every
    name reads as itself in the title, the layer list, the popups and the tooltips — in the
    report inside its sandboxed iframe too."""
    folder = tmp_path / "city"
    names = PAYLOADS[:6]
    _hostile_city_folder(data_dir, folder, PAYLOADS[1], names)
    compare = tmp_path / f"{FILE_PAYLOADS[1]}.json"
    compare.write_text(json.dumps([{"name": "<b>bold</b>", "nodes": ["96", "126", "128"]}]))
    out, rep = tmp_path / "map.html", tmp_path / "report.html"
    r = runner.invoke(app, ["map", "--city", str(folder), "--routes", "existing", "--compare",
                            str(compare), "--out", str(out)])
    assert r.exit_code == 0, r.output
    r = runner.invoke(app, ["simulate", "--city", str(folder), "--routes", "existing",
                            "--alpha", "0.3", "--report", str(rep)])
    assert r.exit_code == 0, r.output
    with _browser(tmp_path) as d:
        d.execute_cdp_cmd("Page.addScriptToEvaluateOnNewDocument", {"source": RECORD_ALERTS})
        alerts, injected = _open(d, out)
        assert alerts == [] and injected == [] and javascript_errors(d) == []
        title = d.find_element("id", "transitnet-title").get_attribute("innerText")
        assert PAYLOADS[1] in title
        layers = d.find_element("css selector", ".leaflet-control-layers").get_attribute(
            "innerText")
        assert f"{FILE_PAYLOADS[1]}.json (1 routes, dashed)" in layers
        popups, tips = _route_texts(d)
        for n in names:
            assert any(p.startswith(n + "\n") for p in popups), (n, popups[:3])
            assert f"existing: {n}" in tips, (n, tips[:3])
        assert any(p.startswith("<b>bold</b>\n") for p in popups)
        assert f"{FILE_PAYLOADS[1]}.json: <b>bold</b>" in tips
        # a stop's tooltip lists the routes serving it
        assert any(t.startswith("stop 96: ") and names[0] in t for t in tips), tips[-5:]
        assert _alerts(d) == [] and d.execute_script(INJECTED) == []

        alerts, injected = _open(d, rep, settle_s=1.5)
        assert alerts == [] and injected == [] and javascript_errors(d) == []
        assert d.title == f"transitnet simulation: {PAYLOADS[1]}, existing"
        cells = [c.text for c in d.find_elements("css selector", "table td:first-child")]
        assert all(n in cells for n in names), cells
        frame = d.find_element("css selector", "iframe.map")
        assert frame.get_attribute("sandbox") == "allow-scripts"
        d.execute_script("arguments[0].scrollIntoView()", frame)
        d.switch_to.frame(frame)
        try:
            # the recorder does not reach a srcdoc frame; the sandbox blocks dialogs there and
            # logs the attempt ("Ignored call to 'alert()'"): no log line may name one
            assert d.execute_script(INJECTED) == []
            n_paths = len(d.find_elements("css selector", ".leaflet-overlay-pane svg path"))
            assert n_paths >= 6 + 1  # the map draws inside the sandbox: routes and roads
            # the sandbox: no access to the page that holds the frame
            assert d.execute_script("try { return parent.document.title; } "
                                    "catch (e) { return 'blocked'; }") == "blocked"
            popups, tips = _route_texts(d)
            for n in names:
                assert any(p.startswith(n + "\n") for p in popups), n
                assert f"existing: {n}" in tips, n
            assert d.execute_script(INJECTED) == []
            assert [e for e in d.get_log("browser") if "alert" in e["message"]] == []
        finally:
            d.switch_to.default_content()
        # the frame's page opened on its own (not sandboxed), where the recorder runs
        doc = tmp_path / "frame.html"
        doc.write_text(frame.get_attribute("srcdoc"), encoding="utf-8")
        alerts, injected = _open(d, doc)
        assert alerts == [] and injected == [] and javascript_errors(d) == []
        popups, tips = _route_texts(d)
        assert all(f"existing: {n}" in tips for n in names)
        assert _alerts(d) == [] and d.execute_script(INJECTED) == []
