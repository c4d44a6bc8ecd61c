"""Dataset registry: $TRANSITNET_DATA, then the cache, else a sha256-checked download.

The "public" server is a local http.server on 127.0.0.1 serving ../shared/datasets (or a
corrupted copy of it), selected with $TRANSITNET_DATA_URL.
"""

from __future__ import annotations

import functools
import hashlib
import http.server
import shutil
import threading
import warnings
from pathlib import Path

import pytest

from transitnet.data import DATASETS, load_city
from transitnet.data.registry import cache_dir
from transitnet.errors import DataError


class _Server:
    def __init__(self, root: Path):
        self.requests: list[str] = []
        log = self.requests

        class Handler(http.server.SimpleHTTPRequestHandler):
            def do_GET(self):  # noqa: N802 - http.server API
                log.append(self.path)
                super().do_GET()

            def log_message(self, *args):  # keep test output clean
                pass

        self.httpd = http.server.ThreadingHTTPServer(
            ("127.0.0.1", 0), functools.partial(Handler, directory=str(root)))
        self.url = f"http://127.0.0.1:{self.httpd.server_address[1]}"
        self.thread = threading.Thread(target=self.httpd.serve_forever, args=(0.05,), daemon=True)
        self.thread.start()

    def close(self):
        self.httpd.shutdown()
        self.httpd.server_close()
        self.thread.join(5)


@pytest.fixture
def serve(monkeypatch):
    servers = []

    def start(root: Path) -> _Server:
        s = _Server(root)
        servers.append(s)
        monkeypatch.setenv("TRANSITNET_DATA_URL", s.url)
        return s

    for var in ("HTTP_PROXY", "http_proxy", "HTTPS_PROXY", "https_proxy", "ALL_PROXY",
                "all_proxy"):
        monkeypatch.delenv(var, raising=False)
    monkeypatch.setenv("NO_PROXY", "127.0.0.1,localhost")
    monkeypatch.setenv("no_proxy", "127.0.0.1,localhost")
    yield start
    for s in servers:
        s.close()


@pytest.fixture
def isolated(tmp_path, monkeypatch):
    """No local data folder (empty $TRANSITNET_DATA) and a fresh cache."""
    empty = tmp_path / "no_data"
    empty.mkdir()
    monkeypatch.setenv("TRANSITNET_DATA", str(empty))
    monkeypatch.setenv("TRANSITNET_CACHE", str(tmp_path / "cache"))
    return tmp_path / "cache" / "datasets"  # the datasets' part of the one cache folder


def _load(name):
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", UserWarning)
        return load_city(name)


def _sha(p: Path) -> str:
    return hashlib.sha256(p.read_bytes()).hexdigest()


def test_registry_pins_match_sha256sums(data_dir):
    sums = {}
    for line in (data_dir / "SHA256SUMS").read_text().splitlines():
        sha, rel = line.split()
        sums[rel] = sha
    for ds in DATASETS.values():
        for fname, (url, sha) in ds.files.items():
            assert sums[f"{ds.folder}/{fname}"] == sha, (ds.name, fname)
            assert url.startswith("https://raw.githubusercontent.com/")


def test_local_data_folder_wins(data_dir, isolated, monkeypatch, serve):
    monkeypatch.setenv("TRANSITNET_DATA", str(data_dir))
    server = serve(data_dir)
    assert _load("bloomington").n_nodes == 143
    assert server.requests == []
    assert not isolated.exists()


def test_download_then_cache_reuse(data_dir, isolated, serve):
    server = serve(data_dir)
    assert cache_dir() == isolated
    city = _load("bloomington")
    assert (city.n_nodes, city.n_links, len(city.od_pairs)) == (143, 243, 5737)
    assert city.total_demand == pytest.approx(9181)
    assert len(city.existing_routes) == 16
    assert sorted(server.requests) == sorted(f"/bloomington/{f}"
                                             for f in DATASETS["bloomington"].files)
    for f in DATASETS["bloomington"].files:
        assert _sha(isolated / "bloomington" / f) == _sha(data_dir / "bloomington" / f)
    assert Path(city.source) == isolated / "bloomington"

    # (b) a second load is served from the cache: the server sees no new request
    n = len(server.requests)
    city2 = _load("bloomington")
    assert city2.n_nodes == 143 and len(server.requests) == n
    assert Path(city2.source) == isolated / "bloomington"


def test_mumford_download_shares_folder(data_dir, isolated, serve):
    server = serve(data_dir)
    assert _load("mandl").n_nodes == 15
    assert sorted(server.requests) == sorted(f"/mumford/Mandl{p}.txt"
                                             for p in ("Coords", "TravelTimes", "Demand"))
    assert _load("mumford0").n_nodes == 30
    assert len(server.requests) == 6
    _load("mandl")
    _load("mumford0")
    assert len(server.requests) == 6


def test_damaged_cache_file_is_not_trusted(data_dir, isolated, serve):
    server = serve(data_dir)
    _load("bloomington")
    n = len(server.requests)
    cached = isolated / "bloomington" / "links.csv"
    data = bytearray(cached.read_bytes())
    data[-3] = ord("7") if data[-3] != ord("7") else ord("8")
    cached.write_bytes(bytes(data))
    city = _load("bloomington")  # re-downloads the damaged file only
    assert server.requests[n:] == ["/bloomington/links.csv"]
    assert _sha(cached) == DATASETS["bloomington"].files["links.csv"][1]
    assert city.n_links == 243


def _corrupt_copy(data_dir: Path, dst: Path, rel: str) -> Path:
    shutil.copytree(data_dir / "bloomington", dst / "bloomington")
    p = dst / rel
    data = bytearray(p.read_bytes())
    k = data.index(b"\n") + 3  # a byte on line 2 (a demand value digit or separator)
    data[k] = ord("9") if data[k] != ord("9") else ord("8")
    p.write_bytes(bytes(data))
    return p


def test_corrupted_download_is_rejected(data_dir, isolated, serve, tmp_path):
    bad_root = tmp_path / "bad_mirror"
    _corrupt_copy(data_dir, bad_root, "bloomington/demand.csv")
    server = serve(bad_root)
    with pytest.raises(DataError, match="sha256") as info:
        _load("bloomington")
    assert "demand.csv" in str(info.value)
    assert "\n" not in str(info.value)
    assert "/bloomington/demand.csv" in server.requests
    # nothing that a later load could trust is left behind
    folder = isolated / "bloomington"
    assert not (folder / "demand.csv").exists()
    for f in folder.iterdir():
        assert f.name in DATASETS["bloomington"].files, f  # no stray temporary files
        assert _sha(f) == DATASETS["bloomington"].files[f.name][1]

    # a second try against the same bad mirror fails again (the corrupt bytes were not kept)
    with pytest.raises(DataError, match="sha256"):
        _load("bloomington")

    # the good mirror then completes the cache, fetching only what is missing
    good = serve(data_dir)
    city = _load("bloomington")
    assert city.total_demand == pytest.approx(9181)
    # nodes.csv and links.csv came (verified) from the first try; the rest had never arrived
    assert sorted(good.requests) == ["/bloomington/demand.csv",
                                     "/bloomington/existing_routes.json"]


def test_download_failure_is_a_data_error(data_dir, isolated, serve, tmp_path):
    (tmp_path / "empty_mirror").mkdir()
    serve(tmp_path / "empty_mirror")
    with pytest.raises(DataError, match="download failed"):
        _load("sioux_falls")
    assert not list((isolated / "sioux_falls").glob("*.csv"))


def test_unknown_city(isolated):
    with pytest.raises(DataError, match="unknown city 'atlantis'"):
        load_city("atlantis")


def test_path_to_city_folder(data_dir):
    city = _load(str(data_dir / "bloomington"))
    assert city.n_nodes == 143 and city.name == "bloomington"
    assert city.transit_center is None  # a bare folder carries no registry metadata
