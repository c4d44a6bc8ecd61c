"""Dataset registry: `load_city(name_or_path)`.

Lookup order for a registered name: `$TRANSITNET_DATA/<folder>/`, then the user cache
(transitnet.cache: `datasets/` under $TRANSITNET_CACHE or the platform's user cache folder),
else download the pinned public files with sha256 checks (pooch) into the cache.
A path to a folder is loaded directly (city-folder format).
"""

from __future__ import annotations

import hashlib
import logging
import os
from contextlib import contextmanager
from dataclasses import dataclass, field
from pathlib import Path

from transitnet.cache import cache_dir as shared_cache_dir
from transitnet.data.city import City, DesignConstraints
from transitnet.data.loaders import load_city_folder, load_mumford
from transitnet.errors import DataError

_ALPHA_BASE = "https://raw.githubusercontent.com/poudel-bibek/AlphaTransit"
_BLOOM = f"{_ALPHA_BASE}/234dc8f679b2c76f871b0e72915ecea042e69496/networks/bloomington"
_SIOUX = f"{_ALPHA_BASE}/1101d5dd7bb37f78b4e257e34454fd74a7d28169/networks/sioux_falls"
_MUMFORD = ("https://raw.githubusercontent.com/IA-Avanzada-2013/UTRP-MO/"
            "4f80c98470c2ceb44e5b041e51d41841c0f016fa/instances")


@dataclass(frozen=True)
class Dataset:
    """A registered dataset: where its files live and the metadata the files do not carry."""

    name: str
    folder: str  # sub-folder under $TRANSITNET_DATA / cache
    kind: str  # "city_folder" | "mumford"
    files: dict[str, tuple[str, str]]  # local file name -> (public URL, sha256)
    instance: str = ""  # Mumford file prefix
    transit_center: str | None = None
    constraints: DesignConstraints = field(default_factory=DesignConstraints)
    description: str = ""
    crs: str | None = None
    """CRS of the node x/y (see City.crs); checked by transitnet.outputs.geo.check_crs_fits."""
    timezone: str | None = None


def _mumford_files(prefix: str, sums: dict[str, str]) -> dict[str, tuple[str, str]]:
    return {f"{prefix}{part}.txt": (f"{_MUMFORD}/{prefix}{part}.txt", sums[part])
            for part in ("Coords", "TravelTimes", "Demand")}


DATASETS: dict[str, Dataset] = {
    "bloomington": Dataset(
        "bloomington", "bloomington", "city_folder",
        {
            "nodes.csv": (f"{_BLOOM}/bloomington_nodes_standard.csv",
                          "7503a951452d236bf23e6132291a68441a86d323a66e85a7768b7d4c4c4ef3f1"),
            "links.csv": (f"{_BLOOM}/bloomington_links_standard.csv",
                          "a8d13cf6e83cdc29411f76bb53b3a4f269dfd15392a1691223d160de40a5f7dc"),
            "demand.csv": (f"{_BLOOM}/bloomington_demand_standard.csv",
                           "695c7ae4ac9ffdc35de56357948d9e816a74c8bc50326c0f114e95b2e34d15a9"),
            "existing_routes.json": (f"{_BLOOM}/bloomington_existing_routes.json",
                                     "bdf396ef850de3573b44ce0e52db126cf4eab1c787cac34708ff3b3a9bf4e49d"),
        },
        transit_center="96", constraints=DesignConstraints(16, 2, 14),
        description="Bloomington, Indiana (the paper's home city)",
        # x/y are UTM zone 16N metres (WGS 84): converted, the nodes fall on Bloomington,
        # Indiana (39.17 N, 86.53 W; tests/test_gtfs.py::test_bloomington_crs_lands_in_bloomington)
        crs="EPSG:32616", timezone="America/Indiana/Indianapolis"),
    "sioux_falls": Dataset(
        "sioux_falls", "sioux_falls", "city_folder",
        {
            "nodes.csv": (f"{_SIOUX}/sioux_falls_nodes_standard.csv",
                          "24e757b951047eb6eb8068104557452b54aae287999932122a83679e99ac1b74"),
            "links.csv": (f"{_SIOUX}/sioux_falls_links_standard.csv",
                          "d31f137625636818e9d671250059e31d9eb48b4a71b45d07b07983e04abc9f78"),
            "demand.csv": (f"{_SIOUX}/sioux_falls_demand_standard.csv",
                           "bc5f9e8bd0c9af67487dea5113521bc8e553c29d579889c9e906750872a7cdf5"),
        },
        constraints=DesignConstraints(10, 2, 10), description="Sioux Falls (LeBlanc test network)"),
    "mandl": Dataset("mandl", "mumford", "mumford", _mumford_files("Mandl", {
        "Coords": "b47b3452a1affd0a9aeceb110728767741ba494a59503ec86bd501487b0dcec1",
        "TravelTimes": "02277d9e8b043633e3645ac241baf8852e36a3cc221719cbf227fc9ea08c0078",
        "Demand": "79bd1d129477689a9ffeaa027e0e22c4d0e70738273caa82a216d92a3fb9a3d3"}),
        instance="Mandl", constraints=DesignConstraints(6, 2, 8), description="Mandl (Swiss network)"),
    "mumford0": Dataset("mumford0", "mumford", "mumford", _mumford_files("Mumford0", {
        "Coords": "e5af1dc76abcffdd24da6bf3fee27a320e90f20d0f60435a2fc31007d7e73d1d",
        "TravelTimes": "2c7925cdb9bed891c5aca1d30b35d849eff40f7c6db6da3e3543b69f0bf02eb6",
        "Demand": "a5d19f52bb7375c7365e4dd2489d1593129baeb169831e269cfa36d9c1bcc142"}),
        instance="Mumford0", constraints=DesignConstraints(12, 2, 15), description="Mumford0"),
    "mumford1": Dataset("mumford1", "mumford", "mumford", _mumford_files("Mumford1", {
        "Coords": "b47315deec26d545f159bcb31146a93fe3387a3b4510fc5996c7c490ad9ae4b0",
        "TravelTimes": "3039eeafdd13da49fcd82cbac272d1866e86ef390ebff7b58146afdaf1a84e70",
        "Demand": "21b963cb35b1e4d2c4c5ac2970c7daae851adb565cb8907cd901640248cce6b9"}),
        instance="Mumford1", constraints=DesignConstraints(15, 10, 30), description="Mumford1"),
    "mumford2": Dataset("mumford2", "mumford", "mumford", _mumford_files("Mumford2", {
        "Coords": "0ddaf5f5f21c65715184013192f266ddaa7faf20d7cfa01dc3270d45e52b78f2",
        "TravelTimes": "d0c6c415e220b9ba0cb4db2ce6148824804384021eed5cc95848970777d54bec",
        "Demand": "f9beadb922bbb764da249cd47adaa791c4c6632e751821cbf59aec17c995f3e0"}),
        instance="Mumford2", constraints=DesignConstraints(56, 10, 22), description="Mumford2"),
    "mumford3": Dataset("mumford3", "mumford", "mumford", _mumford_files("Mumford3", {
        "Coords": "eb81f8ce7b395348c8239ae53fd23968a26c5edd39eef34b6e4cfc31063ddd48",
        "TravelTimes": "5e111d6298a1c55843e900ea495c74d762337fb1bac408344defec8e960f3286",
        "Demand": "06b0a5d3abed08bc6a3e78a7439388a447f7f865c3103d051ecc5c0c67bca828"}),
        instance="Mumford3", constraints=DesignConstraints(60, 12, 25), description="Mumford3"),
}


def cache_dir() -> Path:
    """The cache folder of downloaded datasets: `datasets/` of transitnet's one cache folder
    ($TRANSITNET_CACHE, else the user cache folder; see transitnet.cache)."""
    return shared_cache_dir("datasets")


def _has_files(folder: Path, ds: Dataset) -> bool:
    return all((folder / f).is_file() for f in ds.files)


def sha256_file(path) -> str:
    """SHA-256 of a file, streamed (`hashlib.file_digest`): the one file hash of transitnet —
    downloads, policy files and an experiment's input files are all checked with it."""
    with open(path, "rb") as fh:
        return hashlib.file_digest(fh, "sha256").hexdigest()


def _cache_valid(folder: Path, ds: Dataset) -> bool:
    """True when every file of `ds` is in the cache folder with its pinned sha256.

    A cached file that fails the check (damaged, truncated, edited) is removed, so that nothing
    a later load would trust is left behind; the caller then downloads it again.
    """
    ok = True
    for fname, (_, sha) in ds.files.items():
        f = folder / fname
        if not f.is_file():
            ok = False
        elif sha256_file(f) != sha:
            f.unlink(missing_ok=True)
            ok = False
    return ok


@contextmanager
def _quiet(logger):
    """Mute a logger's INFO lines for the duration (restored afterwards)."""
    level = logger.level
    logger.setLevel(logging.WARNING)
    try:
        yield
    finally:
        logger.setLevel(level)


def fetch_dataset(ds: Dataset, base_url: str | None = None) -> Path:
    """Download (or reuse from cache) a dataset's files, checking sha256. Returns the folder.

    `base_url` (or $TRANSITNET_DATA_URL) replaces the public addresses with a mirror laid out
    like the data folder: `<base_url>/<folder>/<file>`.
    """
    import pooch

    base_url = base_url or os.environ.get("TRANSITNET_DATA_URL")
    target = cache_dir() / ds.folder
    for fname, (url, sha) in ds.files.items():
        if base_url:
            url = f"{base_url.rstrip('/')}/{ds.folder}/{fname}"
        try:
            # pooch downloads to a temporary file and moves it into place only when its
            # sha256 matches; an existing file is re-verified before reuse. Its "Downloading
            # data from ..." log line is muted: an offline run must print only the error
            with _quiet(pooch.get_logger()):
                pooch.retrieve(url, known_hash=f"sha256:{sha}", fname=fname, path=target,
                               progressbar=False)
        except ValueError as exc:  # pooch: hash mismatch
            (target / fname).unlink(missing_ok=True)
            raise DataError(f"downloaded file failed its sha256 check (expected sha256 {sha}; "
                            f"{' '.join(str(exc).split())})", file=url) from None
        except Exception as exc:  # network errors of any kind
            raise DataError(f"download failed (offline? $TRANSITNET_DATA can name a local data "
                            f"folder): {exc}", file=url) from None
    if not _cache_valid(target, ds):  # belt and braces: never hand back unverified files
        raise DataError("downloaded files failed their sha256 check", file=str(target))
    return target


def resolve_dataset_folder(ds: Dataset) -> Path:
    """$TRANSITNET_DATA/<folder>, then the cache, else download."""
    env = os.environ.get("TRANSITNET_DATA")
    if env:
        folder = Path(env) / ds.folder
        if _has_files(folder, ds):
            return folder
    cached = cache_dir() / ds.folder
    if _cache_valid(cached, ds):
        return cached
    return fetch_dataset(ds)


def load_city(name_or_path: str | Path, **kwargs) -> City:
    """Load a registered city by name (e.g. 'bloomington', 'mandl') or a city folder by path."""
    key = str(name_or_path).lower()
    if not key.strip():  # '' would be read as the current folder: "nodes.csv: file not found"
        raise DataError(f"no city given (an empty name): name a registered dataset "
                        f"({', '.join(DATASETS)}) or a city folder")
    if key in DATASETS:
        ds = DATASETS[key]
        folder = resolve_dataset_folder(ds)
        if ds.kind == "mumford":
            kwargs.setdefault("constraints", ds.constraints)
            return load_mumford(folder, ds.instance, name=ds.name, **kwargs)
        kwargs.setdefault("constraints", ds.constraints)
        kwargs.setdefault("transit_center", ds.transit_center)
        city = load_city_folder(folder, name=ds.name, **kwargs)
        city.crs = ds.crs or city.crs
        city.timezone = ds.timezone or city.timezone
        return city
    path = Path(name_or_path)
    if path.is_dir():
        return load_city_folder(path, **kwargs)
    if path.exists():
        raise DataError(f"is a file, expected a city folder or a registered dataset "
                        f"({', '.join(DATASETS)})", file=str(path))
    raise DataError(f"unknown city {str(name_or_path)!r}: not a registered dataset "
                    f"({', '.join(DATASETS)}) nor a folder")
