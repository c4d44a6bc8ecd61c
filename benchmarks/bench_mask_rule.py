"""What the mask rule alone gives (docs/model.md §15.1): a uniformly random masked policy's fast
R_final and episode return on Bloomington under `mask_rule="paper"` and `"fresh_first"`, both
inits, α = 0.3 and 1.0, 6 episodes each (seeds 0–5).

    TRANSITNET_DATA=../shared/datasets OMP_NUM_THREADS=1 .venv/bin/python benchmarks/bench_mask_rule.py paper
    TRANSITNET_DATA=../shared/datasets OMP_NUM_THREADS=1 .venv/bin/python benchmarks/bench_mask_rule.py fresh_first
"""

from __future__ import annotations

import sys
import warnings

import numpy as np


def main(rule: str, episodes: int = 6) -> None:
    from transitnet.env.design_env import RouteDesignEnv

    warnings.simplefilter("ignore")
    for init in ("transit_center", "random"):
        for alpha in (0.3, 1.0):
            env = RouteDesignEnv("bloomington", init=init, alpha=alpha, mask_rule=rule)
            finals, returns = [], []
            for s in range(episodes):
                obs, info = env.reset(seed=s)
                rng = np.random.default_rng(s)
                total, done, r = 0.0, False, 0.0
                while not done:
                    obs, r, done, _, info = env.step(rng.choice(np.flatnonzero(obs["action_mask"])))
                    total += r
                finals.append(r + info["penalty"])  # the last step's R_final
                returns.append(total)
            print(f"{rule} {init} α={alpha}: R_final {np.mean(finals):.2f} ± {np.std(finals):.2f}, "
                  f"return {np.mean(returns):.0f}", flush=True)


if __name__ == "__main__":
    main(sys.argv[1] if len(sys.argv) > 1 else "paper")
