"""Simulation speed: fast mode vs UXsim mode on Bloomington (issue 3).

    TRANSITNET_DATA=../shared/datasets OMP_NUM_THREADS=1 NUMBA_NUM_THREADS=1 \\
        .venv/bin/python benchmarks/bench_sim.py [--fast-runs 21] [--uxsim-runs 3] [--json out.json]

Fast mode: median wall time of one full `evaluate` (max-load frequencies + plans with headways
+ passengers + bus events + transit logic + metrics) with the car-only link table already cached,
on the existing 16-route network and on a seeded 16-route random-walk network.
UXsim mode: median of a few evaluations of the existing network (Python engine, the default;
and the C++ engine variant), plus a car-only UXsim run for scale. Prints a Markdown section.
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import statistics
import sys
from pathlib import Path
import time
import warnings

PAPER_S = 8.0  # the paper's simulator, seconds per evaluation


def machine() -> str:
    cpu = platform.processor() or ""
    try:
        with open("/proc/cpuinfo") as f:
            for line in f:
                if line.startswith("model name"):
                    cpu = line.split(":", 1)[1].strip()
                    break
    except OSError:
        pass
    return f"{cpu}, {os.cpu_count()} cores, Python {platform.python_version()}"


def timed(fn, runs):
    ts = []
    for _ in range(runs):
        t = time.perf_counter()
        fn()
        ts.append(time.perf_counter() - t)
    return statistics.median(ts), ts


def main(argv=None):
    ap = argparse.ArgumentParser()
    ap.add_argument("--fast-runs", type=int, default=21)
    ap.add_argument("--uxsim-runs", type=int, default=3)
    ap.add_argument("--json", default=None)
    args = ap.parse_args(argv)

    from transitnet.data import load_city
    from transitnet.network import RouteNetwork
    from transitnet.sim import SimConfig, evaluate
    from transitnet.sim.evaluate import warmup
    from transitnet.sim.linktable import car_link_table, compute_car_link_table
    sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "tests"))
    from testnets import random_walk_network  # the tests' seeded random-walk networks

    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        city = load_city("bloomington")
    nets = {"existing": RouteNetwork.existing(city), "random-walk (seed 0)": random_walk_network(city, 0)}
    cfg = SimConfig()
    warmup()
    out = {"machine": machine(), "fast": {}, "uxsim": {}, "uxsim_cpp": {}, "car_only": {}}
    for alpha in (1.0, 0.3):
        car_link_table(city, alpha, 0, cfg)  # cache the table (start-up, not timed)
        for name, net in nets.items():
            evaluate(city, net, alpha=alpha, mode="fast", config=cfg)
            med, ts = timed(lambda: evaluate(city, net, alpha=alpha, mode="fast", config=cfg),
                            args.fast_runs)
            out["fast"][f"{name} a={alpha}"] = {"median_s": med, "min_s": min(ts)}
            print(f"fast {name} alpha={alpha}: {1e3 * med:.1f} ms", file=sys.stderr)
    for alpha in (0.3, 1.0):
        net = nets["existing"]
        med, ts = timed(lambda: evaluate(city, net, alpha=alpha, mode="uxsim", config=cfg),
                        args.uxsim_runs)
        out["uxsim"][f"a={alpha}"] = {"median_s": med, "runs": ts}
        print(f"uxsim python alpha={alpha}: {med:.2f} s", file=sys.stderr)
        cc = SimConfig(uxsim_engine="cpp")
        med, ts = timed(lambda: evaluate(city, net, alpha=alpha, mode="uxsim", config=cc),
                        args.uxsim_runs)
        out["uxsim_cpp"][f"a={alpha}"] = {"median_s": med, "runs": ts}
        print(f"uxsim cpp alpha={alpha}: {med:.2f} s", file=sys.stderr)
        if alpha < 1.0:
            t = time.perf_counter()
            compute_car_link_table(city, alpha, 0, cfg)
            out["car_only"][f"a={alpha}"] = time.perf_counter() - t
    print(markdown(out))
    if args.json:
        with open(args.json, "w") as f:
            json.dump(out, f, indent=1)
    return 0


def markdown(o) -> str:
    f, u, c = o["fast"], o["uxsim"], o["uxsim_cpp"]
    lines = [f"Machine: {o['machine']}; one thread (`OMP_NUM_THREADS=1 NUMBA_NUM_THREADS=1`).",
             "Command: `TRANSITNET_DATA=../shared/datasets OMP_NUM_THREADS=1 NUMBA_NUM_THREADS=1 "
             ".venv/bin/python benchmarks/bench_sim.py`.", "",
             "| evaluation (Bloomington, 16 routes) | α = 1.0 | α = 0.3 |", "|---|---|---|"]
    for name in ("existing", "random-walk (seed 0)"):
        lines.append(f"| fast mode, {name} network (median) | {1e3 * f[f'{name} a=1.0']['median_s']:.1f} ms "
                     f"| {1e3 * f[f'{name} a=0.3']['median_s']:.1f} ms |")
    lines.append(f"| UXsim mode, Python engine, existing (median) | {u['a=1.0']['median_s']:.2f} s "
                 f"| {u['a=0.3']['median_s']:.2f} s |")
    lines.append(f"| UXsim mode, C++ engine variant, existing (median) | {c['a=1.0']['median_s']:.2f} s "
                 f"| {c['a=0.3']['median_s']:.2f} s |")
    r1 = u["a=1.0"]["median_s"] / f["existing a=1.0"]["median_s"]
    r3 = u["a=0.3"]["median_s"] / f["existing a=0.3"]["median_s"]
    p1 = PAPER_S / f["existing a=1.0"]["median_s"]
    p3 = PAPER_S / f["existing a=0.3"]["median_s"]
    lines.append(f"| fast mode speed-up vs our UXsim mode | {r1:.0f}× | {r3:.0f}× |")
    lines.append(f"| fast mode speed-up vs the paper's ~8 s | {p1:.0f}× | {p3:.0f}× |")
    if o.get("car_only"):
        lines.append("")
        lines.append("One car-only UXsim run (the fast mode's link table, computed once per (city, α, "
                     f"seed) and cached): {o['car_only'].get('a=0.3', float('nan')):.2f} s at α = 0.3.")
    return "\n".join(lines)


if __name__ == "__main__":
    sys.exit(main())
