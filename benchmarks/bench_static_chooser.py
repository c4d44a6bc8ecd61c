"""The learned route chooser's costs (issue 12): what a training episode, a sampled design and a
learned mutation proposal cost per instance, beside one full static evaluation. See BENCHMARKS.md.

    TRANSITNET_DATA=../shared/datasets OMP_NUM_THREADS=1 NUMBA_NUM_THREADS=1 \\
        nice -n 15 .venv/bin/python benchmarks/bench_static_chooser.py

Per instance (untrained chooser, seed 0; its cost does not depend on the weights):
* update / 8: one REINFORCE update of 8 episodes (sample with gradients, ∇, repair, evaluate,
  Adam step), per episode;
* sample: one sampled set without gradients (K steps) + repair + evaluation;
* propose: 6 replacement routes for one slot of a set (state from the other K − 1 routes);
* evaluate: one full `StaticEvaluator.evaluate` of a set, for scale.
Medians of BENCH_REPEATS (default 5) after a warm-up.
"""

from __future__ import annotations

import os
import platform
import warnings

warnings.simplefilter("ignore", UserWarning)

import numpy as np  # noqa: E402
import torch  # noqa: E402

from transitnet.data import load_city  # noqa: E402
from transitnet.designers.static_moves import StaticSpace  # noqa: E402
from transitnet.designers.static_pool import RoutePool  # noqa: E402
from transitnet.learn.static_policy import ChooserTrainer, StaticPolicyConfig  # noqa: E402

from bench_static_eval import median_time  # noqa: E402  (same folder: one timing rule)

REPEATS = int(os.environ.get("BENCH_REPEATS", "5"))


def main():
    torch.set_num_threads(1)
    print(f"machine: {platform.machine()} {platform.processor() or ''} python "
          f"{platform.python_version()} torch {torch.__version__}, load average "
          f"{os.getloadavg()[0]:.2f}")
    print("| instance (K, nodes, pool routes) | update / 8 episodes, per episode | sample | "
          "propose (6) | full evaluation |")
    print("|---|---:|---:|---:|---:|")
    for name in ("mandl", "mumford0", "mumford1", "mumford2", "mumford3"):
        c = load_city(name)
        pool = RoutePool(c, c.constraints, seed=0)
        space = StaticSpace(c, c.constraints, 1.0, np.random.default_rng(0), pool)
        tr = ChooserTrainer(c, c.constraints, 1.0, 0, StaticPolicyConfig(), pool, space)
        routes = space.random_set()
        upd = median_time(tr.update, max(2, REPEATS // 2)) / tr.cfg.batch_episodes
        smp = median_time(lambda: tr.design(greedy=False), REPEATS)
        prop = median_time(lambda: tr.propose(routes, 0, 6), REPEATS)
        ev = median_time(lambda: tr.prob.evaluator.evaluate(routes), REPEATS)
        print(f"| {name} ({c.constraints.n_routes}, {c.n_nodes}, {len(pool)}) | "
              f"{upd * 1e3:.0f} ms | {smp * 1e3:.0f} ms | {prop * 1e3:.1f} ms | "
              f"{ev * 1e3:.2f} ms |")


if __name__ == "__main__":
    main()
