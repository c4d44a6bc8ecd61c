"""The learner's speed on Bloomington (issue 9): PPO training time per episode, split into
route-end simulations, rollout forwards, PPO updates and the rest (env steps, batching), for the
default and the paper-size model; extrapolated to the paper's budget of 2,000 episodes.

    TRANSITNET_DATA=../shared/datasets OMP_NUM_THREADS=1 .venv/bin/python benchmarks/bench_learn.py \
        [--updates 30] [--paper-updates 1] [--models default,paper] [--presets paper,fast] [--json out.json]

Each model trains a fresh run (one process, one torch thread, 8 envs; PPO batch shapes from
`PPOConfig.preset`: paper = 128 transitions per update, 8 epochs of minibatch 16; fast = 4 epochs
of minibatch 32) for a fixed number of updates; the time per
transition is scaled to an episode by the mean episode length, measured on 10 random-policy
episodes (random starts, α = 0.3). The paper needed 48 h for 2,000 episodes (i9-14900K + RTX 4090).
"""

from __future__ import annotations

import argparse
import json
import shutil
import sys
import tempfile
import time
from pathlib import Path

PAPER_HOURS = 48.0


def mean_episode_length(init: str = "random", alpha: float = 0.3, episodes: int = 10) -> float:
    sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "tests"))
    import numpy as np

    from transitnet.env import RouteDesignEnv

    env = RouteDesignEnv("bloomington", init=init, alpha=alpha)
    rng = np.random.default_rng(0)
    lengths = []
    for e in range(episodes):
        obs, _ = env.reset(seed=e)
        n, term = 0, False
        while not term:
            obs, _, term, _, _ = env.step(int(rng.choice(np.flatnonzero(obs["action_mask"]))))
            n += 1
        lengths.append(n)
    return float(np.mean(lengths))


def run(model: str, updates: int, preset: str, ep_len: float, init: str = "random",
        alpha: float = 0.3, n_envs: int = 8) -> dict:
    import torch

    from transitnet.learn.ppo import PPOConfig, train

    torch.set_num_threads(1)
    out = Path(tempfile.mkdtemp(prefix=f"bench_learn_{model}_"))
    try:
        cfg = PPOConfig.preset(preset, city="bloomington", alpha=alpha, init=init,
                               episodes=10**6, model=model, n_envs=n_envs, seed=0)
        t0 = time.perf_counter()
        res = train(cfg, out / "run", tensorboard=False, stop_after_updates=updates)
        wall = time.perf_counter() - t0
    finally:
        shutil.rmtree(out, ignore_errors=True)
    per_ep = {k[:-2]: v / res.steps * ep_len for k, v in res.timings.items()}
    s_per_ep = wall / res.steps * ep_len
    per_ep["other"] = s_per_ep - sum(per_ep.values())
    total_2000 = s_per_ep * 2000
    return {"model": model, "preset": preset, "updates": res.updates, "steps": res.steps,
            "episode_length": ep_len, "wall_s": wall, "s_per_episode": s_per_ep,
            "per_episode_s": per_ep, "minutes_for_2000": total_2000 / 60,
            "ratio_to_paper_48h": PAPER_HOURS * 3600 / total_2000}


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--updates", type=int, default=30, help="PPO updates for the default model")
    ap.add_argument("--paper-updates", type=int, default=1, help="PPO updates for the paper model")
    ap.add_argument("--models", default="default,paper")
    ap.add_argument("--presets", default="paper,fast",
                    help="PPO batch shapes (PPOConfig.preset) for the default model; the paper "
                         "model runs with the paper's")
    ap.add_argument("--json", default=None)
    a = ap.parse_args(argv)
    ep_len = mean_episode_length()
    print(f"mean episode length (random policy, random starts): {ep_len:.1f} steps")
    rows = []
    jobs = [(m, p) for m in a.models.split(",") for p in
            (["paper"] if m == "paper" else a.presets.split(","))]
    for m, preset in jobs:
        r = run(m, a.paper_updates if m == "paper" else a.updates, preset, ep_len)
        rows.append(r)
        p = r["per_episode_s"]
        print(f"{m:8s} ppo {preset:11s} {r['updates']:3d} updates, {r['steps']:5d} steps: {r['s_per_episode']:.2f} "
              f"s/episode (simulations {p['simulation']:.2f}, rollout forwards "
              f"{p['rollout_forward']:.2f}, PPO updates {p['update']:.2f}, env steps "
              f"{p['env_step']:.2f}, other {p['other']:.2f}) -> 2,000 episodes: "
              f"{r['minutes_for_2000']:.0f} min, {r['ratio_to_paper_48h']:.1f}x faster than the "
              f"paper's 48 h", flush=True)
    if a.json:
        Path(a.json).write_text(json.dumps(rows, indent=2) + "\n")


if __name__ == "__main__":
    main()
