"""The evaluation set of the general policies (issue 21): cities no training run may use.

A policy that designs "cities it never saw" is only shown to do so if its training never saw
them. `heldout_cities.json` (committed beside this module) lists every evaluation city with
the hash of its road graph (`road_graph_hash`: node positions, links, lengths and speeds; not
the demand, so a rescaled or re-gravitated copy of a test city is still that city).
`check_not_heldout` is called by the trainer on every city it is given or generates.
"""

from __future__ import annotations

import hashlib
import json
from functools import lru_cache
from pathlib import Path

import numpy as np

from transitnet.errors import TransitnetError

HELDOUT_FILE = Path(__file__).with_name("heldout_cities.json")
HELDOUT_REGISTRY = ("sioux_falls", "mandl", "mumford1", "mumford2", "mumford3")
"""Real and benchmark cities of the evaluation set (registry names)."""
SAO_PAULO_BUILD = ("transitnet city build --osm spo_osm.pbf --gtfs spo_gtfs.zip "
                   "--zones spo_hexgrid.csv --out runs/cities/spo")
"""How the São Paulo city of the evaluation set is made (README "Your own city")."""


def heldout_generated() -> tuple[tuple[int, str, int], ...]:
    """The 20 generated test cities: (nodes, kind, seed), sizes 50..800 log-spaced, the
    kinds in turn, generator seeds 0..19 (training cities draw theirs from 10^6 up)."""
    from transitnet.data.synthetic import KINDS

    return tuple((int(round(50 * 16 ** (i / 19))), KINDS[i % len(KINDS)], i) for i in range(20))


def generated_name(n: int, kind: str, seed: int) -> str:
    return f"test-{kind}-{n}-s{seed}"


def road_graph_hash(city) -> str:
    """SHA-256 of a city's road graph: node count, x/y, link ends, lengths and speeds."""
    h = hashlib.sha256()
    h.update(str(int(city.n_nodes)).encode())
    for a in (np.asarray(city.xy, dtype=np.float64), np.asarray(city.link_ends, dtype=np.int64),
              np.asarray(city.link_length, dtype=np.float64),
              np.asarray(city.link_speed, dtype=np.float64)):
        a = np.ascontiguousarray(a)
        h.update(f"{a.dtype.str}{a.shape}".encode())
        h.update(a.tobytes())
    return h.hexdigest()


@lru_cache(maxsize=1)
def heldout_cities() -> tuple[dict, ...]:
    """The committed evaluation set: one dict per city (name, how it is made, road_hash)."""
    try:
        rows = json.loads(HELDOUT_FILE.read_text())["cities"]
    except (OSError, ValueError, KeyError, TypeError) as exc:
        raise TransitnetError(f"{HELDOUT_FILE}: unreadable evaluation set ({exc}); reinstall "
                              f"transitnet") from None
    return tuple(rows)


def heldout_match(city) -> dict | None:
    """The evaluation-set entry whose road graph is `city`'s, or None."""
    key = road_graph_hash(city)
    for row in heldout_cities():
        if row.get("road_hash") == key:
            return row
    return None


def check_not_heldout(city, label: str) -> None:
    """Refuse to train on a city of the evaluation set (one line naming both)."""
    row = heldout_match(city)
    if row is not None:
        raise TransitnetError(
            f"{label}: this city is {row['name']} of the general policies' evaluation set "
            f"({HELDOUT_FILE.name}); training on it would make those results meaningless — "
            f"choose another city")


def write_heldout_file(sao_paulo_dir, path=HELDOUT_FILE) -> Path:
    """Maintainers: (re)write heldout_cities.json from the definitions above (the São Paulo
    city from its built folder). `python -m transitnet.data.heldout runs/cities/spo`."""
    from transitnet.atomic import atomic_write_text
    from transitnet.data import load_city
    from transitnet.data.synthetic import generate_city

    rows = [{"name": name, "made_by": f"load_city({name!r})",
             "road_hash": road_graph_hash(load_city(name))} for name in HELDOUT_REGISTRY]
    rows.append({"name": "sao_paulo", "made_by": SAO_PAULO_BUILD,
                 "road_hash": road_graph_hash(load_city(str(sao_paulo_dir)))})
    for n, kind, seed in heldout_generated():
        rows.append({"name": generated_name(n, kind, seed), "nodes": n, "kind": kind,
                     "seed": seed, "made_by": f"generate_city({n}, {seed}, {kind!r})",
                     "road_hash": road_graph_hash(generate_city(n, seed, kind))})
    atomic_write_text(Path(path), json.dumps({"cities": rows}, indent=1) + "\n")
    heldout_cities.cache_clear()
    return Path(path)


if __name__ == "__main__":  # pragma: no cover - a maintainer's command
    import sys

    print(write_heldout_file(sys.argv[1]))
