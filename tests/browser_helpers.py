"""Open transitnet's HTML pages in a real browser: headless Debian Chromium driven by Selenium
through /usr/bin/chromedriver (`apt-get install chromium chromium-driver`; .ci/run installs
them). Used by tests/test_webmap.py and tests/test_report_html.py.

Without Chromium the browser tests are skipped, except under CI (`$CI` set), where a missing
browser is a failure: the check must not silently vanish. The basemap's tiles cannot load on
an offline machine; the checks look only at what transitnet draws (SVG paths, images).
"""

from __future__ import annotations

import io
import os
from contextlib import contextmanager
from pathlib import Path

import numpy as np
import pytest

from transitnet.outputs.screenshot import browser_missing, chromium_driver, open_page  # noqa: F401


@contextmanager
def chromium(tmp_path: Path, size=(1300, 1000)):
    """A headless Chromium (fresh profile in tmp_path) with its console log recorded."""
    why = browser_missing()
    if why is not None:
        if os.environ.get("CI"):
            pytest.fail(f"{why} (.ci/run installs them)")
        pytest.skip(why)
    with chromium_driver(tmp_path / "chromium-profile", size=size) as driver:
        yield driver


def javascript_errors(driver) -> list[str]:
    """Console errors other than failed network requests (the basemap tiles offline)."""
    return [e["message"] for e in driver.get_log("browser")
            if e.get("level") == "SEVERE" and e.get("source") != "network"]


def leaflet_paths(driver) -> int:
    """SVG paths Leaflet drew (routes, roads, stops, markers) in the current document."""
    return len(driver.find_elements("css selector", ".leaflet-overlay-pane svg path"))


def drawn_fraction(png: bytes, background=(221, 221, 221)) -> tuple[float, int]:
    """(share of pixels that differ from Leaflet's empty background, number of distinct
    colours) of a screenshot: a blank map is ~0 and 1."""
    from PIL import Image

    img = np.asarray(Image.open(io.BytesIO(png)).convert("RGB")).astype(int)
    differs = np.abs(img - np.array(background)).sum(axis=2) > 30
    colours = len(np.unique(img.reshape(-1, 3) // 16, axis=0))
    return float(differs.mean()), colours


def check_map_drawn(driver, element, shot: Path, *, min_paths: int) -> None:
    """The map in `element` has at least `min_paths` SVG paths and its screenshot (saved to
    `shot`) is not blank."""
    n = leaflet_paths(driver)
    assert n >= min_paths, f"only {n} SVG paths drawn, expected >= {min_paths}"
    png = element.screenshot_as_png
    shot.write_bytes(png)
    frac, colours = drawn_fraction(png)
    assert frac > 0.03 and colours > 8, (f"the map looks blank ({frac:.1%} drawn, {colours} "
                                         f"colours; screenshot {shot})")
