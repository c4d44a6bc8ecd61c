"""Static evaluation for search (issue 12): full vs incremental re-evaluation. See BENCHMARKS.md.

    TRANSITNET_DATA=../shared/datasets OMP_NUM_THREADS=1 NUMBA_NUM_THREADS=1 \\
        nice -n 15 .venv/bin/python benchmarks/bench_static_eval.py

On Mumford's best-for-passenger route sets (CEC 2013 Table IV), per instance:
* `static_evaluate` (RouteNetwork + SciPy Dijkstra on the leg graph: the reference evaluator);
* `StaticEvaluator.evaluate` (full: leg matrix + Floyd–Warshall, numba);
* `StaticEvaluator.with_route` (incremental: one route replaced, the other K − 1 routes' journeys
  reused), averaged over every route k of the set (the base without k computed beforehand, as a
  search that tries many replacements of one route does).
Each figure is the median of BENCH_REPEATS (default 15) timings after a warm-up; the script
runs the whole measurement BENCH_ROUNDS (default 3) times and prints the median of the medians,
so a machine busy with other work disturbs it less.
"""

from __future__ import annotations

import os
import platform
import statistics
import time
import warnings

warnings.simplefilter("ignore", UserWarning)

from transitnet.data import load_city  # noqa: E402
from transitnet.network import RouteNetwork, static_evaluate  # noqa: E402
from transitnet.network.mumford_routes import parse_mumford_routes  # noqa: E402
from transitnet.network.static_eval import StaticEvaluator  # noqa: E402

REPEATS = int(os.environ.get("BENCH_REPEATS", "15"))
ROUNDS = int(os.environ.get("BENCH_ROUNDS", "3"))
DATA = os.environ.get("TRANSITNET_DATA", "../shared/datasets")


def median_time(fn, repeats=REPEATS):
    fn()
    ts = []
    for _ in range(repeats):
        t = time.perf_counter()
        fn()
        ts.append(time.perf_counter() - t)
    return statistics.median(ts)


def main():
    path = f"{DATA}/mumford/published/mumford2013_cec2013supp/Best Route Sets.extracted.txt"
    sets = [s for s in parse_mumford_routes(path) if s.perspective == "passenger"]
    print(f"machine: {platform.machine()} {platform.processor() or ''} python "
          f"{platform.python_version()}, load average {os.getloadavg()[0]:.2f}")
    print("| instance (routes, nodes) | static_evaluate | full (StaticEvaluator) | incremental "
          "(one route) | full / incremental | static_evaluate / incremental |")
    print("|---|---:|---:|---:|---:|---:|")
    for s in sets:
        c = load_city(s.instance)
        routes = [[c.index_of[i] for i in r] for r in s.routes]
        ev = StaticEvaluator(c)
        bases = [ev.base_without(routes, k) for k in range(len(routes))]
        ref_r, full_r, inc_r = [], [], []
        for _ in range(ROUNDS):
            ref_r.append(median_time(lambda: static_evaluate(c, RouteNetwork(c, routes))))
            full_r.append(median_time(lambda: ev.evaluate(routes)))
            inc_r.append(median_time(
                lambda: [ev.with_route(b, routes[k]) for k, b in enumerate(bases)],
                max(3, REPEATS // 3)) / len(routes))
        ref, full, inc = (statistics.median(x) * 1e3 for x in (ref_r, full_r, inc_r))
        print(f"| {s.instance} ({len(routes)}, {c.n_nodes}) | {ref:.2f} ms | {full:.2f} ms | "
              f"{inc:.3f} ms | {full / inc:.1f} | {ref / inc:.1f} |")


if __name__ == "__main__":
    main()
