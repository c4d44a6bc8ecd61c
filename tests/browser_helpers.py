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
import shutil
import time
from contextlib import contextmanager
from pathlib import Path

import numpy as np
import pytest

FLAGS = ("--headless", "--no-sandbox", "--disable-gpu", "--disable-quic", "--no-first-run",
         "--disable-background-networking", "--disable-component-update", "--disable-sync")


def _find(*names) -> str | None:
    for n in names:
        p = shutil.which(n) or (f"/usr/bin/{n}" if Path(f"/usr/bin/{n}").exists() else None)
        if p:
            return p
    return None


@contextmanager
def chromium(tmp_path: Path, size=(1300, 1000)):
    """A headless Chromium (fresh profile in tmp_path) with its console log recorded."""
    browser, driver_bin = _find("chromium", "chromium-browser"), _find("chromedriver")
    try:
        from selenium import webdriver
        from selenium.webdriver.chrome.service import Service
    except ImportError:  # pragma: no cover - selenium is a dev dependency
        browser = None
    if browser is None or driver_bin is None:
        if os.environ.get("CI"):
            pytest.fail("Chromium / chromedriver not installed (.ci/run installs them)")
        pytest.skip("Chromium / chromedriver not installed (apt-get install chromium "
                    "chromium-driver)")
    opts = webdriver.ChromeOptions()
    opts.binary_location = browser
    profile = tmp_path / "chromium-profile"
    for flag in (*FLAGS, f"--user-data-dir={profile}", f"--window-size={size[0]},{size[1]}"):
        opts.add_argument(flag)
    opts.set_capability("goog:loggingPrefs", {"browser": "ALL"})
    driver = webdriver.Chrome(service=Service(driver_bin), options=opts)
    try:
        yield driver
    finally:
        driver.quit()


def open_page(driver, path: Path, *, settle_s: float = 1.0) -> None:
    driver.get(Path(path).resolve().as_uri())
    t0 = time.monotonic()
    while driver.execute_script("return document.readyState") != "complete":
        if time.monotonic() - t0 > 30:
            raise AssertionError(f"{path}: the page did not finish loading in 30 s")
        time.sleep(0.1)
    time.sleep(settle_s)  # Leaflet draws after load (fitBounds, SVG renderer)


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
