"""Shared test fixtures: the real datasets are read from $TRANSITNET_DATA (../shared/datasets)."""

from __future__ import annotations

import os
from pathlib import Path

import pytest

_DEFAULT = Path(__file__).resolve().parents[2] / "shared" / "datasets"
DATA_DIR = Path(os.environ.get("TRANSITNET_DATA") or _DEFAULT).resolve()
os.environ["TRANSITNET_DATA"] = str(DATA_DIR)
# keep tests away from a developer's real cache
os.environ.setdefault("TRANSITNET_CACHE", str(Path(__file__).resolve().parent / ".cache"))


@pytest.fixture(scope="session")
def data_dir() -> Path:
    if not DATA_DIR.is_dir():
        pytest.fail(f"datasets not found at {DATA_DIR}; set TRANSITNET_DATA")
    return DATA_DIR


@pytest.fixture(scope="session")
def city_named(data_dir):
    """`city_named(name)`: the registry city `name` ('bloomington', 'mandl', 'mumford0', ...),
    loaded once per test session (its loading UserWarnings silenced) and shared by every test
    that asks for it, so a test must not change the City it gets."""
    import warnings

    from transitnet.data import load_city

    cities: dict = {}

    def get(name: str):
        if name not in cities:
            with warnings.catch_warnings():
                warnings.simplefilter("ignore", UserWarning)
                cities[name] = load_city(name)
        return cities[name]

    return get


@pytest.fixture(scope="session")
def bloomington(city_named):
    return city_named("bloomington")


@pytest.fixture(autouse=True)
def no_debian_javascript(tmp_path_factory, monkeypatch):
    """Every test runs as on a machine without Debian's libjs-leaflet / libjs-jquery (issue 18):
    the overrides point at an empty folder and the Debian folders at nowhere, so a page can
    inline Leaflet and jQuery only from the XStatic packages transitnet depends on."""
    from transitnet.outputs import webmap

    empty = tmp_path_factory.mktemp("no-javascript-here")
    monkeypatch.setenv("TRANSITNET_LEAFLET_DIR", str(empty))
    monkeypatch.setenv("TRANSITNET_JQUERY_DIR", str(empty))
    monkeypatch.setattr(webmap, "LOCAL_JS", {
        name: (var, module, str(empty / "debian" / name), js, css)
        for name, (var, module, _debian, js, css) in webmap.LOCAL_JS.items()})
