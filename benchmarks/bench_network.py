"""Benchmarks of the route-network rules (issue 2 targets). Prints a table; see BENCHMARKS.md.

    TRANSITNET_DATA=../shared/datasets OMP_NUM_THREADS=1 .venv/bin/python benchmarks/bench_network.py

* tracker step: one `extend` of CoverageTracker + OverlapTracker while 16 routes of up to 14
  nodes grow from the transit centre on Bloomington (target ≤ 1 ms per step);
* frequencies + fleet: `max_load_frequencies` (path plans included) + `fleet_size` for the 16
  existing Bloomington routes, α = 1.0, from a fresh RouteNetwork (target ≤ 20 ms);
* static eval: `static_evaluate` of Mumford's best-for-passenger Mumford3 set (60 routes).
"""

from __future__ import annotations

import os
import platform
import statistics
import sys
import time
import warnings
from pathlib import Path

import numpy as np

warnings.simplefilter("ignore", UserWarning)

from transitnet.data import load_city  # noqa: E402
from transitnet.network import (CoverageTracker, OverlapTracker, Route, RouteNetwork,  # noqa: E402
                                fleet_size, max_load_frequencies, static_evaluate)
from transitnet.network.mumford_routes import parse_mumford_routes  # noqa: E402

REPEATS = int(os.environ.get("BENCH_REPEATS", "7"))


def _median(fn, repeats=REPEATS):
    times = []
    for _ in range(repeats):
        t = time.perf_counter()
        fn()
        times.append(time.perf_counter() - t)
    return statistics.median(times)


def design_walks(city, seed=0, k=16, lmax=14):
    rng = np.random.default_rng(seed)
    walks = []
    for _ in range(k):
        w = [city.transit_center]
        while len(w) < lmax:
            nb = [int(v) for v in city.neighbors[w[-1]] if int(v) not in w]
            if not nb:
                break
            w.append(nb[rng.integers(len(nb))])
        walks.append(w)
    return walks


def bench_tracker_step(city):
    walks = design_walks(city)
    n_steps = sum(len(w) - 1 for w in walks)

    def run():
        cov, ov = CoverageTracker(city), OverlapTracker(city)
        for w in walks:
            cov.start_route(w[0])
            ov.start_route(w[0])
            for v in w[1:]:
                cov.extend(v)
                ov.extend(v)
                _ = cov.value, ov.value
            cov.end_route()
            ov.end_route()

    return _median(run) / n_steps, n_steps


def bench_frequencies(city):
    def run():
        net = RouteNetwork.existing(city)
        fr = max_load_frequencies(city, net, 1.0)
        fleet_size(city, net, fr.freq)

    run()  # warm the city's cached arrays (computed once per city, not per call)
    return _median(run)


def bench_static_eval(data_root: Path):
    city = load_city("mumford3")
    f = data_root / "mumford/published/mumford2013_cec2013supp/Best Route Sets.extracted.txt"
    rs = next(s for s in parse_mumford_routes(f)
              if s.instance == "mumford3" and s.perspective == "passenger")
    routes = [Route([city.index_of[i] for i in r]) for r in rs.routes]

    def run():
        static_evaluate(city, RouteNetwork(city, routes))

    run()
    return _median(run)


def main() -> None:
    data_root = Path(os.environ.get("TRANSITNET_DATA", "../shared/datasets"))
    city = load_city("bloomington")
    step, n_steps = bench_tracker_step(city)
    freq = bench_frequencies(city)
    stat = bench_static_eval(data_root)
    rows = [("tracker step (Ψ+ω), Bloomington", step * 1e3, 1.0, f"{n_steps} steps/run"),
            ("frequencies + fleet, Bloomington 16 existing", freq * 1e3, 20.0, "α = 1.0"),
            ("static eval, Mumford3 best-passenger (60 routes)", stat * 1e3, None, "")]
    print(f"machine: {platform.machine()} {platform.processor() or ''} cpus={os.cpu_count()} "
          f"python {sys.version.split()[0]}, median of {REPEATS}")
    print(f"{'benchmark':<50} {'median ms':>10} {'target ms':>10} {'ratio':>7}  note")
    for name, ms, target, note in rows:
        t = f"{target:.1f}" if target else "-"
        r = f"{ms / target:.3f}" if target else "-"
        print(f"{name:<50} {ms:>10.4f} {t:>10} {r:>7}  {note}")


if __name__ == "__main__":
    main()
