"""Benchmarks of the design environment (issue 4 targets). Prints a table; see BENCHMARKS.md.

    TRANSITNET_DATA=../shared/datasets OMP_NUM_THREADS=1 .venv/bin/python benchmarks/bench_env.py

* partial step: `RouteDesignEnv.step` on a step that does not end a route (mask check, route
  construction, Ψ/ω trackers, R_partial, the 143 × 16 feature matrix and a fresh observation),
  Bloomington, random policy over the mask (target ≤ 1 ms);
* route-end step: the same on a step that ends a route (includes one fast-mode simulation);
* episode: reset + a full 16-route Bloomington episode with the fast evaluator (16 simulations),
  random policy (target ≤ 2 s).
The car-only UXsim link table of the fast mode is built once before timing (it is cached on disk).
"""

from __future__ import annotations

import os
import platform
import statistics
import time
import warnings

import numpy as np

warnings.simplefilter("ignore", UserWarning)

from transitnet.data import load_city  # noqa: E402
from transitnet.env import RouteDesignEnv  # noqa: E402

REPEATS = int(os.environ.get("BENCH_REPEATS", "7"))


def episode(env, seed):
    obs, _ = env.reset(seed=seed)
    rng = np.random.default_rng(seed)
    partial, final = [], []
    done = False
    while not done:
        a = int(rng.choice(np.flatnonzero(obs["action_mask"])))
        t = time.perf_counter()
        obs, _, done, _, info = env.step(a)
        (partial if info["reward_kind"] == "partial" else final).append(time.perf_counter() - t)
    return partial, final


def main():
    city = load_city("bloomington")
    out = {}
    for init in ("transit_center", "random"):
        for alpha in (0.3, 1.0):
            env = RouteDesignEnv(city, init=init, alpha=alpha, sim_mode="fast")
            episode(env, 999)  # warm-up: link table, trips cache
            ep_times, partial, final = [], [], []
            for r in range(REPEATS):
                t = time.perf_counter()
                p, f = episode(env, r)
                ep_times.append(time.perf_counter() - t)
                partial += p
                final += f
            out[(init, alpha)] = (statistics.median(partial) * 1e3, np.percentile(partial, 99) * 1e3,
                                  statistics.median(final) * 1e3, statistics.median(ep_times))
    print(f"machine: {platform.machine()} {platform.processor() or ''} python "
          f"{platform.python_version()}, {os.cpu_count()} cores, repeats {REPEATS}")
    print("| init | α | partial step median (p99) | route-end step median | episode median |")
    print("|---|---|---|---|---|")
    for (init, alpha), (pm, p99, fm, em) in out.items():
        print(f"| {init} | {alpha} | {pm:.3f} ms ({p99:.3f} ms) | {fm:.1f} ms | {em:.2f} s |")
    worst_p = max(v[0] for v in out.values())
    worst_e = max(v[3] for v in out.values())
    print(f"worst partial-step median {worst_p:.3f} ms (target ≤ 1 ms); worst episode median "
          f"{worst_e:.2f} s (target ≤ 2 s)")
    if worst_p > 1.0 or worst_e > 2.0:
        raise SystemExit("target missed")


if __name__ == "__main__":
    main()
