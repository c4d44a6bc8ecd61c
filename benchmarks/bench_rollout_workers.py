"""Benchmark of PPO training with rollout workers on Ray (issue 23): the same run with the envs
in this process (`rollout_workers` 0) and in N Ray actors, wall time per update after the
first (the first pays the actors' imports and caches), and where an update's time goes.

    TRANSITNET_DATA=../shared/datasets OMP_NUM_THREADS=1 \\
        .venv/bin/python benchmarks/bench_rollout_workers.py [--city bloomington] [--workers 2]

Default: Bloomington, α = 0.3, random starts, 8 envs, 512 transitions per update (64 per env),
2 epochs of minibatch 128, 16 episodes, one torch thread in the driver and in each actor.
Median over the updates 2..end of each run.
"""

from __future__ import annotations

import argparse
import csv
import os
import platform
import statistics
import tempfile
import time
import warnings
from pathlib import Path

import torch

warnings.simplefilter("ignore")


def per_update(run: Path) -> list[float]:
    with open(run / "metrics.csv", newline="") as fh:
        t = [float(r["wall_time_s"]) for r in csv.DictReader(fh)]
    return [b - a for a, b in zip(t, t[1:])]


def main() -> None:
    from transitnet.learn.ppo import PPOConfig, train

    ap = argparse.ArgumentParser()
    ap.add_argument("--city", default="bloomington")
    ap.add_argument("--workers", type=int, default=2)
    ap.add_argument("--episodes", type=int, default=16)
    args = ap.parse_args()
    torch.set_num_threads(1)
    print(f"machine: {platform.machine()}, {os.cpu_count()} cores, torch {torch.__version__}")
    print("| rollout workers | wall per update (s) | × in-process | simulation share | "
          "actor start (s) |\n|---:|---:|---:|---:|---:|")
    base = None
    for n in (0, args.workers):
        cfg = PPOConfig(city=args.city, alpha=0.3, init="random", episodes=args.episodes,
                        n_envs=8, rollout_steps=512, minibatch_size=128, update_epochs=2,
                        rollout_workers=n)
        with tempfile.TemporaryDirectory() as d:
            t0 = time.perf_counter()
            res = train(cfg, Path(d) / "run", tensorboard=False)
            total = time.perf_counter() - t0
            steps = per_update(Path(d) / "run")
        m = statistics.median(steps)
        base = base or m
        t = res.timings
        sim = t["simulation_s"] / max(1e-9, t["simulation_s"] + t["env_step_s"]
                                      + t["rollout_forward_s"] + t["update_s"])
        print(f"| {n} | {m:.2f} | {base / m:.2f} | {100 * sim:.0f} % (CPU) | "
              f"{total - res.wall_time_s:.1f} |", flush=True)


if __name__ == "__main__":
    main()
