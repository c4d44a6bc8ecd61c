"""Benchmarks of the readers (issue 7 §2: every reader linear). Prints a table.

    TRANSITNET_DATA=../shared/datasets OMP_NUM_THREADS=1 .venv/bin/python benchmarks/bench_readers.py

* 100k routes rejected: a routes file of 100,000 two-node routes on Mandl (one per line)
  checked by `network check`'s reader with the design rules (refused: Mandl requires K = 6).
  Before the fix the line lookup counted newlines from the file start for every route: 64 s.
* 6 MB indented file: the same kind of file written with `json.dumps(indent=4)` (each node on
  its own line), read as stop sequences (`static-eval`'s reader). Before: more than 2 minutes.
* scaling: time per route at 25k and 100k routes (a linear reader keeps it constant).

Targets: each file in a few seconds; the per-route time at 100k within 1.5× of that at 25k.
"""

from __future__ import annotations

import json
import platform
import sys
import tempfile
import time
import warnings
from pathlib import Path

warnings.simplefilter("ignore", UserWarning)

from transitnet.data import load_city  # noqa: E402
from transitnet.errors import TransitnetError  # noqa: E402
from transitnet.network import load_routes_json  # noqa: E402


def _write(folder: Path, name: str, n: int, indent: int | None) -> Path:
    routes = [{"name": f"r{k}", "nodes": ["1", "2", "3"] if k % 2 else ["3", "2"]}
              for k in range(n)]
    path = folder / name
    if indent is None:
        path.write_text("[\n" + ",\n".join(json.dumps(r) for r in routes) + "\n]\n")
    else:
        path.write_text(json.dumps(routes, indent=indent))
    return path


def _time(fn) -> float:
    t = time.perf_counter()
    try:
        fn()
    except TransitnetError:
        pass
    return time.perf_counter() - t


def main() -> None:
    city = load_city("mandl")
    rows = []
    with tempfile.TemporaryDirectory() as tmp:
        tmp = Path(tmp)
        rejected = _write(tmp, "many.json", 100_000, None)
        t_rej = _time(lambda: load_routes_json(rejected, city, constraints=city.constraints))
        rows.append(("100k routes, design rules (rejected)", f"{rejected.stat().st_size / 1e6:.1f} MB",
                     f"{t_rej:.2f} s"))
        indented = _write(tmp, "indented.json", 60_000, 4)
        t_ind = _time(lambda: load_routes_json(indented, city, check=False))
        rows.append(("60k routes, indent=4, stop sequences", f"{indented.stat().st_size / 1e6:.1f} MB",
                     f"{t_ind:.2f} s"))
        per = {}
        for n in (25_000, 100_000):
            f = _write(tmp, f"scale{n}.json", n, 2)
            per[n] = _time(lambda: load_routes_json(f, city, check=False)) / n
        rows.append(("per route at 25k / 100k routes", "",
                     f"{per[25_000] * 1e6:.1f} / {per[100_000] * 1e6:.1f} µs "
                     f"(ratio {per[100_000] / per[25_000]:.2f})"))
    print(f"readers ({platform.processor() or platform.machine()}, Python {sys.version.split()[0]})")
    width = max(len(r[0]) for r in rows)
    for what, size, t in rows:
        print(f"  {what:<{width}}  {size:>7}  {t}")


if __name__ == "__main__":
    main()
