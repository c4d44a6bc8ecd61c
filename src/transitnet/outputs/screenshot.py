"""A picture of a report.html as a reader sees it: headless Chromium (Selenium + chromedriver,
the `dev` extra and `apt-get install chromium chromium-driver`).

`python -m transitnet.outputs.screenshot runs/demo/report.html docs/img/report.png` makes the
README's image: the top of the page (title, section index, summary) above its maps section, each
map drawn by Leaflet inside its iframe. The browser tests open pages through `chromium_driver`
too, so the picture and the tests see the same browser.
"""

from __future__ import annotations

import io
import shutil
import sys
import tempfile
import time
from contextlib import contextmanager
from pathlib import Path

from transitnet.errors import TransitnetError

FLAGS = ("--headless", "--no-sandbox", "--disable-gpu", "--disable-quic", "--no-first-run",
         "--disable-background-networking", "--disable-component-update", "--disable-sync")
"""Offline, quiet, no first-run pages: the page is judged on what it holds itself."""


def _find(*names) -> str | None:
    for n in names:
        p = shutil.which(n) or (f"/usr/bin/{n}" if Path(f"/usr/bin/{n}").exists() else None)
        if p:
            return p
    return None


def browser_missing() -> str | None:
    """Why no headless Chromium can be started here (None: it can)."""
    try:
        import selenium  # noqa: F401
    except ImportError:
        return "selenium is not installed (pip install 'transitnet[dev]')"
    if _find("chromium", "chromium-browser") is None or _find("chromedriver") is None:
        return ("Chromium / chromedriver not installed (apt-get install chromium "
                "chromium-driver)")
    return None


@contextmanager
def chromium_driver(profile: Path, size=(1300, 1000)):
    """A headless Chromium with a fresh profile in `profile` and its console log recorded."""
    why = browser_missing()
    if why is not None:
        raise TransitnetError(why)
    from selenium import webdriver
    from selenium.webdriver.chrome.service import Service

    opts = webdriver.ChromeOptions()
    opts.binary_location = _find("chromium", "chromium-browser")
    for flag in (*FLAGS, f"--user-data-dir={profile}", f"--window-size={size[0]},{size[1]}"):
        opts.add_argument(flag)
    opts.set_capability("goog:loggingPrefs", {"browser": "ALL"})
    driver = webdriver.Chrome(service=Service(_find("chromedriver")), options=opts)
    try:
        yield driver
    finally:
        driver.quit()


def open_page(driver, path: Path, *, settle_s: float = 1.0) -> None:
    """Load a page from disk and give Leaflet time to draw (fitBounds, the SVG renderer)."""
    driver.get(Path(path).resolve().as_uri())
    t0 = time.monotonic()
    while driver.execute_script("return document.readyState") != "complete":
        if time.monotonic() - t0 > 30:
            raise TransitnetError(f"{path}: the page did not finish loading in 30 s")
        time.sleep(0.1)
    time.sleep(settle_s)


def report_picture(page: Path, png: Path, *, width: int = 1300, top_px: int = 330,
                   maps_px: int = 590, out_width: int = 1000) -> Path:
    """`top_px` of the page's top above `maps_px` from its maps section's heading (a window
    `width` wide: two maps side by side), scaled to `out_width`, one PNG (written atomically).
    A page without a maps section is refused: the picture shows maps."""
    from PIL import Image

    from transitnet.atomic import atomic_path

    page = Path(page)
    if not page.is_file():
        raise TransitnetError(f"{page}: no such page")
    with tempfile.TemporaryDirectory(prefix="transitnet-shot-") as tmp, \
            chromium_driver(Path(tmp) / "profile", size=(width, 1000)) as d:
        open_page(d, page, settle_s=1.5)
        top = Image.open(io.BytesIO(d.get_screenshot_as_png())).convert("RGB")
        heads = [h for h in d.find_elements("css selector", "h2") if h.text.startswith("Maps")]
        if not heads:
            raise TransitnetError(f"{page}: the page has no maps section to picture")
        d.execute_script("arguments[0].scrollIntoView()", heads[0])
        time.sleep(1.0)  # the iframes' maps draw once they are in view
        maps = Image.open(io.BytesIO(d.get_screenshot_as_png())).convert("RGB")
    w = min(top.width, maps.width)
    out = Image.new("RGB", (w, top_px + maps_px), "white")
    out.paste(top.crop((0, 0, w, top_px)), (0, 0))
    out.paste(maps.crop((0, 0, w, maps_px)), (0, top_px))
    if out_width and out_width < w:
        out = out.resize((out_width, round(out.height * out_width / w)), Image.LANCZOS)
    png = Path(png)
    with atomic_path(png) as t:
        out.save(t, format="PNG", optimize=True)
    return png


def main(argv=None) -> int:
    args = list(sys.argv[1:] if argv is None else argv)
    if len(args) != 2:
        print("usage: python -m transitnet.outputs.screenshot REPORT.html OUT.png",
              file=sys.stderr)
        return 2
    try:
        out = report_picture(Path(args[0]), Path(args[1]))
    except TransitnetError as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 2
    print(f"wrote {out}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
