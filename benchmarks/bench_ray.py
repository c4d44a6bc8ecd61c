"""Benchmark of the experiment backends (issue 23): the README's baseline grid in fast mode with
`--backend local --jobs 1`, `--backend local --jobs 2` and `--backend ray` (a local cluster of
2 CPUs, its start included), then the fixed and per-task costs of Ray against the local pool and
the task length below which Ray costs more than it gains.

    TRANSITNET_DATA=../shared/datasets OMP_NUM_THREADS=1 \\
        .venv/bin/python benchmarks/bench_ray.py [--designs 2] [--ga-evaluations 200] [--repeats 2]

The grid: Bloomington, α 0.3 and 1.0, transit-centre and random starts, the designers of the
README's baseline table (real_world, random_walk, greedy_demand, greedy_shortest, genetic),
fast evaluation on seed 1, no maps; each backend runs it into a fresh folder as a real
`transitnet experiment` process (wall time of the whole command: imports, cluster start,
reports). The genetic budget is cut to --ga-evaluations so that the grid takes minutes.
Median of --repeats runs per backend, backends interleaved.
"""

from __future__ import annotations

import argparse
import os
import platform
import shutil
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path


def grid_command(out: Path, designs: int, evaluations: int) -> list[str]:
    return [sys.executable, "-m", "transitnet.cli", "experiment", "--city", "bloomington",
            "--alpha", "0.3", "1.0", "--init", "transit_center", "random",
            "--designs", str(designs),
            "--designers", "real_world,random_walk,greedy_demand,greedy_shortest,genetic",
            "--ga-evaluations", str(evaluations), "--eval-mode", "fast", "--sim-seed", "1",
            "--no-maps", "--out", str(out)]


def sleeper(shared, task):
    """A task of a known length (Ray form: shared, task)."""
    time.sleep(task)
    return (task,)


def pool_sleeper(task):
    time.sleep(task)
    return (task,)


def timed(fn) -> float:
    t0 = time.perf_counter()
    fn()
    return time.perf_counter() - t0


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--designs", type=int, default=2)
    ap.add_argument("--ga-evaluations", type=int, default=200)
    ap.add_argument("--repeats", type=int, default=2)
    args = ap.parse_args()
    print(f"machine: {platform.processor() or platform.machine()}, {os.cpu_count()} cores, "
          f"Python {platform.python_version()}")

    # ----- 1. the grid, three ways -----------------------------------------------------------
    backends = {"local --jobs 1": ["--jobs", "1"], "local --jobs 2": ["--jobs", "2"],
                "ray (local cluster, 2 CPUs)": ["--backend", "ray", "--jobs", "2"]}
    walls: dict[str, list[float]] = {b: [] for b in backends}
    tasks = None
    root = Path(tempfile.mkdtemp(prefix="bench-ray-"))
    try:
        for r in range(args.repeats):
            for name, extra in backends.items():
                out = root / f"{r}-{len(walls[name])}-{extra[-1]}-{extra[1]}"
                cmd = grid_command(out, args.designs, args.ga_evaluations) + extra
                t = timed(lambda: subprocess.run(cmd, check=True, capture_output=True))
                walls[name].append(t)
                tasks = len((out / "results.csv").read_text().splitlines()) - 1
                print(f"  {name}: {t:.1f} s", flush=True)
    finally:
        shutil.rmtree(root, ignore_errors=True)
    base = statistics.median(walls["local --jobs 1"])
    print(f"\ngrid: {tasks} designs ({args.designs} per designer and configuration, genetic "
          f"{args.ga_evaluations} evaluations), median of {args.repeats}")
    print("| backend | wall (s) | speed-up over local --jobs 1 |\n|---|---:|---:|")
    for name, w in walls.items():
        m = statistics.median(w)
        print(f"| {name} | {m:.1f} | {base / m:.2f} × |")

    # ----- 2. fixed and per-task costs --------------------------------------------------------
    from transitnet.experiments import ray_backend as rb
    from transitnet.experiments.pool import run_pool

    start = timed(lambda: rb.connect(None, 2))
    print(f"\nRay: start a local cluster of 2 CPUs and check its node: {start:.1f} s")
    n = 400
    noop = [0.0] * n
    ray_noop = statistics.median(
        timed(lambda: rb.run_tasks(noop, sleeper, shared={}, record=lambda *_: None,
                                   labels=[""] * n)) for _ in range(args.repeats + 1))
    pool_noop = statistics.median(
        timed(lambda: run_pool(noop, pool_sleeper, jobs=2, record=lambda *_: None))
        for _ in range(args.repeats + 1))
    print(f"per-task cost of an empty task on 2 CPUs ({n} tasks): Ray "
          f"{1000 * ray_noop / n:.2f} ms, local pool {1000 * pool_noop / n:.2f} ms "
          f"(pool start included)")
    print("\n| task length (s) | tasks | ideal on 2 CPUs (s) | Ray (s) | local pool (s) |"
          "\n|---:|---:|---:|---:|---:|")
    for length, count in ((0.01, 200), (0.1, 60), (1.0, 20)):
        ts = [length] * count
        ray_w = statistics.median(
            timed(lambda: rb.run_tasks(ts, sleeper, shared={}, record=lambda *_: None,
                                       labels=[""] * count)) for _ in range(args.repeats))
        pool_w = statistics.median(
            timed(lambda: run_pool(ts, pool_sleeper, jobs=2, record=lambda *_: None))
            for _ in range(args.repeats))
        print(f"| {length:g} | {count} | {length * count / 2:.2f} | {ray_w:.2f} | "
              f"{pool_w:.2f} |")
    rb.shutdown()


if __name__ == "__main__":
    main()
