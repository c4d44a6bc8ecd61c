"""Benchmark of the searching designers at one simulation budget (issue 22 target: the whole
2,000-simulation `mcts` design of Bloomington within 2× the genetic algorithm's wall time at
the same budget). Prints a table: wall time per design (median of the repeats), simulations
used, simulations/s, policy forwards (states scored) and forwards/s, ratio to `genetic`.

    TRANSITNET_DATA=../shared/datasets OMP_NUM_THREADS=1 \\
        .venv/bin/python benchmarks/bench_search.py [--budget 2000] [--repeats 3]

Bloomington, α = 0.3, random starts, the shipped policy bloomington-a0.3-random, design seeds
0..repeats−1 (one design per seed and designer, designers interleaved so a busy machine slows
each alike). One torch thread.
"""

from __future__ import annotations

import argparse
import platform
import statistics
import time
import warnings

import torch

warnings.simplefilter("ignore")

from transitnet.data import load_city  # noqa: E402
from transitnet.designers import DesignConfig  # noqa: E402
from transitnet.designers.base import GAConfig, LearnedGAConfig, MCTSConfig  # noqa: E402
from transitnet.designers.genetic import genetic_network  # noqa: E402
from transitnet.designers.learned import (learned_design, learned_genetic_design,  # noqa: E402
                                          tree_search_design)


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--budget", type=int, default=2000)
    ap.add_argument("--repeats", type=int, default=3)
    args = ap.parse_args()
    torch.set_num_threads(1)
    city = load_city("bloomington")
    n = args.budget
    base = DesignConfig(init="random", alpha=0.3, policy="bloomington-a0.3-random",
                        progress=False,
                        ga=GAConfig(time_budget_s=float("inf"), max_evaluations=n),
                        mcts=MCTSConfig(max_evaluations=n), learned_ga=LearnedGAConfig())
    k = city.constraints.n_routes

    def genetic(seed):
        net, res = genetic_network(city, base, seed)
        return net.design_info["simulations"], 0, float(res.fitness)

    def best_of_n(seed):
        _, info = learned_design(city, base, seed, samples=n // k)
        return info["simulations"], 0, info["r_final"]  # forwards: not counted there

    def mcts(seed):
        _, info = tree_search_design(city, base, seed)
        return info["simulations"], info["forwards"], info["r_final"]

    def learned_genetic(seed):
        _, info = learned_genetic_design(city, base, seed)
        return info["simulations"], info.get("forwards", 0), info["r_final"]

    designers = {"genetic": genetic, "learned_best_of_n": best_of_n, "mcts": mcts,
                 "learned_genetic": learned_genetic}
    rows: dict[str, list[tuple[float, int, int, float]]] = {d: [] for d in designers}
    for seed in range(args.repeats):
        for name, fn in designers.items():
            t = time.perf_counter()
            sims, fwd, r = fn(seed)
            rows[name].append((time.perf_counter() - t, sims, fwd, r))
    print(f"machine: {platform.machine()} {platform.processor() or ''}, torch threads 1, "
          f"budget {n}, repeats {args.repeats}")
    g = statistics.median(t for t, *_ in rows["genetic"])
    print("| designer | wall s (median) | × genetic | simulations | sims/s | forwards | "
          "forwards/s | R_final (fast, search seed) |")
    print("|---|---|---|---|---|---|---|---|")
    for name, rs in rows.items():
        t = statistics.median(x[0] for x in rs)
        sims = statistics.median(x[1] for x in rs)
        fwd = statistics.median(x[2] for x in rs)
        r = statistics.mean(x[3] for x in rs)
        fw = f"{fwd:.0f} | {fwd / t:.0f}" if fwd else "— | —"
        print(f"| {name} | {t:.1f} | {t / g:.2f} | {sims:.0f} | {sims / t:.1f} | {fw} | "
              f"{r:.2f} |")


if __name__ == "__main__":
    main()
