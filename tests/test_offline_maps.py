"""Issue 18: every map page draws offline on any machine. Leaflet and jQuery are inlined from
the XStatic-Leaflet / XStatic-jQuery packages (dependencies), `$TRANSITNET_LEAFLET_DIR` /
`$TRANSITNET_JQUERY_DIR` override them, Debian's copies come last; where no copy exists at all
report.html shows the static PNG map with one line saying why, and `transitnet map` says that
its page needs the internet. (conftest's autouse fixture already hides Debian's copies.)"""

from __future__ import annotations

import html
import re
from pathlib import Path

import pytest
from typer.testing import CliRunner

from browser_helpers import chromium, javascript_errors, open_page
from transitnet.cli import app
from transitnet.outputs import webmap

runner = CliRunner()


def _stripped(monkeypatch):
    """A stripped install: no XStatic package, no Debian copy, the override empty."""
    monkeypatch.setattr(webmap, "_xstatic_dir", lambda module: None)


def test_xstatic_copies_are_found_without_debian():
    for name in ("leaflet", "jquery"):
        d = webmap.local_dir(name)
        assert d is not None and "xstatic" in str(d), (name, d)
    assert webmap.missing_scripts() == [] and webmap.missing_note() is None
    js, css = webmap.local_script("leaflet")
    assert "Leaflet" in js[:400] and ".leaflet-container" in css
    js, css = webmap.local_script("jquery")
    assert "jQuery" in js[:400] and css is None


def test_the_override_wins_and_a_half_copy_is_skipped(tmp_path, monkeypatch):
    own = tmp_path / "own"
    own.mkdir()
    (own / "leaflet.js").write_text("/* my leaflet */")
    monkeypatch.setenv("TRANSITNET_LEAFLET_DIR", str(own))
    assert webmap.local_dir("leaflet") != own  # no leaflet.css beside it: not a usable copy
    (own / "leaflet.css").write_text(".leaflet-container{}")
    assert webmap.local_dir("leaflet") == own
    assert webmap.local_script("leaflet") == ("/* my leaflet */", ".leaflet-container{}")
    assert "xstatic" in str(webmap.local_dir("jquery"))  # the other one is unaffected


def test_debian_copies_are_the_last_resort(tmp_path, monkeypatch):
    _stripped(monkeypatch)
    deb = Path(webmap.LOCAL_JS["jquery"][2])
    deb.mkdir(parents=True)
    (deb / "jquery.min.js").write_text("/* debian jquery */")
    assert webmap.local_dir("jquery") == deb
    assert webmap.missing_scripts() == ["leaflet"]
    assert webmap.missing_note().startswith("no local copy of Leaflet was found")


def test_page_inlines_the_xstatic_scripts(bloomington):
    from transitnet.network.routes import RouteNetwork

    page = webmap.page_html(webmap.build_map(bloomington, RouteNetwork.existing(bloomington),
                                             alpha=0.3, crs=bloomington.crs, riders=False))
    assert not re.search(r"<script src=|<link rel=\"stylesheet\"", page)
    assert "Leaflet 1." in page and "jQuery" in page
    assert "url(data:image/png;base64," in page  # the layer-control icon, inlined


def _report(data_dir, tmp_path, name="report.html"):
    rep = tmp_path / name
    r = runner.invoke(app, ["simulate", "--city", "bloomington", "--routes", "existing",
                            "--alpha", "0.3", "--report", str(rep)])
    assert r.exit_code == 0, r.output
    return rep, r.output


def test_report_of_a_stripped_install_shows_the_static_map(data_dir, tmp_path, monkeypatch):
    _stripped(monkeypatch)
    rep, _ = _report(data_dir, tmp_path)
    text = rep.read_text(encoding="utf-8")
    assert "<iframe" not in text  # never an empty box waiting for a CDN
    assert text.count("<figure class='static-map'>") == 1
    assert re.search(r"<img class=\"figure\" alt=\"map: existing \(α = 0.3\)\" "
                     r"src=\"data:image/png;base64,", text)
    why = re.findall(r"static map: the interactive one is not drawn because ([^<]*)</p>", text)
    assert why == [html.escape("no local copy of Leaflet and jQuery was found (pip install "
                               "XStatic-Leaflet XStatic-jQuery, or set $TRANSITNET_LEAFLET_DIR "
                               "/ $TRANSITNET_JQUERY_DIR)", quote=False)]
    assert "Leaflet (BSD-2-Clause)" not in text  # no map, no credit line


def test_report_credits_what_it_inlines(data_dir, tmp_path):
    rep, _ = _report(data_dir, tmp_path)
    text = rep.read_text(encoding="utf-8")
    assert "<iframe class=\"map\"" in text and "static-map" not in text
    assert "Leaflet (BSD-2-Clause) and jQuery (MIT)" in text


def test_map_command_of_a_stripped_install_says_it_needs_the_internet(data_dir, tmp_path,
                                                                        monkeypatch):
    _stripped(monkeypatch)
    out = tmp_path / "m.html"
    r = runner.invoke(app, ["map", "--city", "bloomington", "--routes", "existing",
                            "--no-riders", "--out", str(out)])
    assert r.exit_code == 0, r.output
    notes = [ln for ln in r.output.splitlines() if ln.startswith("note: ")]
    assert notes == ["note: no local copy of Leaflet and jQuery was found (pip install "
                     "XStatic-Leaflet XStatic-jQuery, or set $TRANSITNET_LEAFLET_DIR / "
                     "$TRANSITNET_JQUERY_DIR); the page loads them from the internet"]
    assert "<script src=" in out.read_text(encoding="utf-8")


def test_map_command_draws_offline_without_a_note(data_dir, tmp_path):
    out = tmp_path / "m.html"
    r = runner.invoke(app, ["map", "--city", "bloomington", "--routes", "existing",
                            "--no-riders", "--out", str(out)])
    assert r.exit_code == 0, r.output
    assert "note:" not in r.output
    assert "<script src=" not in out.read_text(encoding="utf-8")


@pytest.mark.slow  # a browser: the stripped install's page shows its static map
def test_stripped_report_in_chromium(data_dir, tmp_path, monkeypatch):
    _stripped(monkeypatch)
    rep, _ = _report(data_dir, tmp_path)
    with chromium(tmp_path) as d:
        open_page(d, rep, settle_s=0.5)
        assert javascript_errors(d) == []
        img = d.find_element("css selector", "figure.static-map img.figure")
        assert d.execute_script("return arguments[0].complete && arguments[0].naturalWidth",
                                img) > 300
        assert d.find_elements("css selector", "iframe") == []


def test_screenshot_command_refuses_what_it_cannot_picture(tmp_path, capsys):
    from transitnet.outputs import screenshot

    assert screenshot.main([]) == 2
    assert screenshot.main([str(tmp_path / "none.html"), str(tmp_path / "x.png")]) == 2
    err = capsys.readouterr().err
    assert "usage:" in err
    assert not (tmp_path / "x.png").exists()


@pytest.mark.slow  # an experiment report, then its picture in the browser (~40 s)
def test_the_readme_picture_of_a_report_shows_drawn_maps(data_dir, tmp_path):
    """What `python -m transitnet.outputs.screenshot runs/demo/report.html docs/img/report.png`
    does, on a small experiment, without Debian's JavaScript: the picture's maps are drawn."""
    import io as _io

    import numpy as np
    from PIL import Image

    from browser_helpers import drawn_fraction
    from transitnet.outputs import screenshot

    if screenshot.browser_missing():
        pytest.skip(screenshot.browser_missing())
    out = tmp_path / "exp"
    r = runner.invoke(app, ["experiment", "--city", "bloomington", "--alpha", "0.3", "--init",
                            "random", "--designers", "real_world,random_walk", "--designs", "1",
                            "--link-times", "free", "--out", str(out)])
    assert r.exit_code == 0, r.output
    png = tmp_path / "report.png"
    assert screenshot.main([str(out / "report.html"), str(png)]) == 0
    img = Image.open(png).convert("RGB")
    assert img.size[0] == 1000 and 680 <= img.size[1] <= 740  # (330 + 590) px at 1000/1300
    maps = np.asarray(img)[round(330 * 1000 / 1300) + 70:, :, :]  # below the maps heading
    buf = _io.BytesIO()
    Image.fromarray(maps).save(buf, format="PNG")
    frac, colours = drawn_fraction(buf.getvalue(), background=(221, 221, 221))
    assert frac > 0.05 and colours > 8, (frac, colours)
    # route colours (tab20) are in the picture: Leaflet drew the vector layers
    assert (np.abs(maps.astype(int) - np.array([31, 119, 180])).sum(axis=2) < 40).sum() > 50
    # a page without a maps section is refused
    nomaps = tmp_path / "nomaps"
    r = runner.invoke(app, ["experiment", "--city", "bloomington", "--alpha", "0.3", "--init",
                            "random", "--designers", "random_walk", "--designs", "1",
                            "--link-times", "free", "--no-maps", "--out", str(nomaps)])
    assert r.exit_code == 0, r.output
    assert screenshot.main([str(nomaps / "report.html"), str(tmp_path / "n.png")]) == 2
    assert not (tmp_path / "n.png").exists()


def test_an_override_that_is_not_text_is_one_error_naming_the_file(data_dir, tmp_path,
                                                                   monkeypatch):
    bad = tmp_path / "bad"
    bad.mkdir()
    (bad / "leaflet.js").write_bytes(b"\xff\xfe\x00 not a script")
    (bad / "leaflet.css").write_text(".leaflet-container{}")
    monkeypatch.setenv("TRANSITNET_LEAFLET_DIR", str(bad))
    out = tmp_path / "m.html"
    r = runner.invoke(app, ["map", "--city", "bloomington", "--routes", "existing",
                            "--no-riders", "--out", str(out)])
    assert r.exit_code == 2, r.output
    assert r.output.strip() == (f"error: {bad / 'leaflet.js'}: not UTF-8 text (byte 0), not a "
                                f"copy of leaflet.js")
    assert not out.exists()
