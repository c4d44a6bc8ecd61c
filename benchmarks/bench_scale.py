"""How transitnet scales with the city (issue 20): generated cities of 150 … 2,000 nodes beside
Bloomington, each measured in a fresh process (its peak memory is its own).

    TRANSITNET_DATA=../shared/datasets OMP_NUM_THREADS=1 NUMBA_NUM_THREADS=1 \\
        .venv/bin/python benchmarks/bench_scale.py [--sizes 150,500,1000,2000] [--runs 5] [--json out.json]

Per city: `load` (`load_city_folder` of the written folder; Bloomington: the registry load),
`generate` (`generate_city` alone), `link table` (the car-only UXsim run of fast mode, α = 0.3, uncached), `fast eval`
(median of `--runs` fast evaluations of a seeded random-walk network with the city's size-rule
constraints, link table cached), `env step` (median time of one step of the design environment,
random admissible actions, over one episode), `peak RSS` (the process's maximum resident size).
"""

from __future__ import annotations

import argparse
import json
import resource
import statistics
import subprocess
import sys
import tempfile
import time
import warnings
from pathlib import Path


def measure(spec: str, runs: int) -> dict:
    import numpy as np

    from transitnet.data import load_city
    from transitnet.data.city_folder import write_city_folder
    from transitnet.data.loaders import load_city_folder
    from transitnet.data.synthetic import generate_city
    from transitnet.designers import design
    from transitnet.env import RouteDesignEnv
    from transitnet.sim import SimConfig, evaluate
    from transitnet.sim.linktable import compute_car_link_table

    warnings.simplefilter("ignore")
    t0 = time.perf_counter()
    if spec == "bloomington":
        city = load_city("bloomington")
    elif not spec.isdigit():  # a city folder (e.g. one built by `transitnet city build`)
        t0 = time.perf_counter()
        city = load_city_folder(spec)
    else:
        with tempfile.TemporaryDirectory() as tmp:
            folder = write_city_folder(generate_city(int(spec), 0, "organic"), Path(tmp) / "c")
            t0 = time.perf_counter()  # the load alone (the generation is timed below)
            city = load_city_folder(folder)
    load_s = time.perf_counter() - t0
    gen_s = None
    if spec.isdigit():
        t1 = time.perf_counter()
        generate_city(int(spec), 0, "organic")
        gen_s = time.perf_counter() - t1
    cfg = SimConfig()
    t0 = time.perf_counter()
    compute_car_link_table(city, 0.3, 0, cfg)
    table_s = time.perf_counter() - t0
    net = design("random_walk", city, seed=0)
    evaluate(city, net, alpha=0.3, mode="fast", seed=0, config=cfg)  # the table into the cache
    fast = []
    for _ in range(runs):
        t0 = time.perf_counter()
        evaluate(city, net, alpha=0.3, mode="fast", seed=0, config=cfg)
        fast.append(time.perf_counter() - t0)
    env = RouteDesignEnv(city, init="random", alpha=0.3)
    obs, _ = env.reset(seed=0)
    rng = np.random.default_rng(0)
    steps, done = [], False
    while not done:
        a = int(rng.choice(np.flatnonzero(obs["action_mask"])))
        t0 = time.perf_counter()
        obs, _, done, _, _ = env.step(a)
        steps.append(time.perf_counter() - t0)
    return {"city": spec, "nodes": city.n_nodes, "links": city.n_links,
            "od_pairs": int(len(city.od_pairs)), "trips_per_h": city.total_demand,
            "load_s": load_s, "generate_s": gen_s, "link_table_s": table_s, "fast_eval_s": statistics.median(fast),
            "env_step_ms": 1000 * statistics.median(steps), "episode_steps": len(steps),
            "peak_rss_mb": resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024}


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--sizes", default="150,500,1000,2000")
    ap.add_argument("--runs", type=int, default=5)
    ap.add_argument("--json", default=None)
    ap.add_argument("--one", default=None, help=argparse.SUPPRESS)
    a = ap.parse_args(argv)
    if a.one:
        print(json.dumps(measure(a.one, a.runs)))
        return
    rows = []
    for spec in ["bloomington", *[x for x in a.sizes.split(",") if x]]:
        p = subprocess.run([sys.executable, __file__, "--one", spec, "--runs", str(a.runs)],
                           capture_output=True, text=True, check=True)
        rows.append(json.loads(p.stdout.strip().splitlines()[-1]))
        r = rows[-1]
        print(f"{r['city']:>11}: {r['nodes']} nodes, {r['links']} links, {r['od_pairs']} OD pairs; "
              f"load {r['load_s']:.2f} s, generate {r['generate_s'] or 0:.2f} s, link table {r['link_table_s']:.1f} s, fast eval "
              f"{r['fast_eval_s']:.3f} s, env step {r['env_step_ms']:.2f} ms, peak "
              f"{r['peak_rss_mb']:.0f} MB", flush=True)
    base = rows[0]["fast_eval_s"]
    for r in rows[1:]:
        print(f"{r['city']} fast eval / Bloomington's: {r['fast_eval_s'] / base:.1f}x")
    if a.json:
        Path(a.json).write_text(json.dumps(rows, indent=2) + "\n")


if __name__ == "__main__":
    main()
