"""Fine-tuning a general policy on a new city (issue 21): how many episodes until its greedy
design reaches the genetic algorithm.

    TRANSITNET_DATA=../shared/datasets OMP_NUM_THREADS=1 .venv/bin/python \
        benchmarks/bench_finetune.py --policy general-a0.3-random --city CITY --alpha 0.3 \
        --milestones 0,50,100,200 --out runs/finetune/CITY

One `train --init-from POLICY --city CITY` run (the shipped batch shape, training seeds);
after the update that passes each milestone the model is copied and its greedy design is
evaluated (fast mode, simulation seed 1, the evaluation seed of `transitnet generalization`,
design seeds 0..S−1). Prints one JSON line per milestone: episodes, wall time, R_final mean and
spread, demand served.
"""

from __future__ import annotations

import argparse
import copy
import json
import time

import numpy as np


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--policy", required=True)
    ap.add_argument("--city", required=True)
    ap.add_argument("--alpha", type=float, required=True)
    ap.add_argument("--init", default="random")
    ap.add_argument("--milestones", default="0,50,100,200")
    ap.add_argument("--seeds", type=int, default=3)
    ap.add_argument("--out", required=True)
    a = ap.parse_args()

    import torch

    torch.set_num_threads(1)
    from transitnet.data import load_city
    from transitnet.experiments.training import batch_shape, train_in_folder
    from transitnet.learn.decode import design_with_policy
    from transitnet.learn.policy_file import load_policy
    from transitnet.learn.ppo import PPOConfig
    from transitnet.learn.shipped import resolve_policy
    from transitnet.sim import SimConfig, evaluate

    city = load_city(a.city)
    path = str(resolve_policy(a.policy))
    start = load_policy(path)
    milestones = sorted(int(m) for m in a.milestones.split(","))
    snapshots: dict[int, tuple[dict, float]] = {0: (copy.deepcopy(start.model.state_dict()), 0.0)}
    t0 = time.perf_counter()

    def observer(model, row):
        for m in milestones:
            if m and m not in snapshots and row["episodes"] >= m:
                snapshots[m] = (copy.deepcopy(model.state_dict()), time.perf_counter() - t0)

    if max(milestones) > 0:
        cfg = PPOConfig(city=a.city, alpha=a.alpha, init=a.init, episodes=max(milestones),
                        model=start.model_config.name, init_from=path,
                        **batch_shape("long_rollout", 8))
        train_in_folder(cfg, a.out, city=city, observer=observer, tensorboard=False)
    sim = SimConfig()
    for m in milestones:
        state, wall = snapshots[m]
        model = copy.deepcopy(start.model)
        model.load_state_dict(state)
        r, served = [], []
        for s in range(a.seeds):
            net, info = design_with_policy(model, city, alpha=a.alpha, init=a.init, seed=s,
                                           sim_seed=1)
            res = evaluate(city, net, alpha=a.alpha, mode="fast", seed=1, config=sim)
            r.append(info["r_final"])
            served.append(100.0 * res.demand_served_frac)
        print(json.dumps({"episodes": m, "train_s": round(wall, 1),
                          "r_final": round(float(np.mean(r)), 3),
                          "r_final_sd": round(float(np.std(r, ddof=1)), 3) if len(r) > 1 else None,
                          "demand_served": round(float(np.mean(served)), 2)}), flush=True)


if __name__ == "__main__":
    main()
