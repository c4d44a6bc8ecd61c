"""Benchmark of the fleet-budget step (issue 10 target: it adds ≤ 2 ms to a fast Bloomington
evaluation). Prints a table.

    TRANSITNET_DATA=../shared/datasets OMP_NUM_THREADS=1 NUMBA_NUM_THREADS=1 \
        .venv/bin/python benchmarks/bench_budget.py

* budget step: `budget_frequencies` − `max_load_frequencies` (same network, same plans made
  inside both), i.e. the max-load fleet, the cycle times, the boardings per route and the
  reallocation, on the 16 existing Bloomington routes and on a 16-route random-walk network,
  for a binding budget (30 at α = 0.3, 49 at α = 1.0) and for no budget;
* fast evaluation: `evaluate(mode="fast")` of the existing routes with and without a binding
  budget, for scale (the budgeted one simulates another fleet, so the difference is not the
  step's cost alone).

Timings interleave A and B (A, B, A, B, …) and report medians, so a busy machine slows both.
"""

from __future__ import annotations

import os
import platform
import statistics
import sys
import time
import warnings
from pathlib import Path

warnings.simplefilter("ignore", UserWarning)
sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "tests"))

from testnets import random_walk_network  # noqa: E402
from transitnet.data import load_city  # noqa: E402
from transitnet.network import RouteNetwork, max_load_frequencies  # noqa: E402
from transitnet.network.frequencies import budget_frequencies  # noqa: E402
from transitnet.sim import SimConfig, evaluate  # noqa: E402
from transitnet.sim.evaluate import warmup  # noqa: E402

REPEATS = int(os.environ.get("BENCH_REPEATS", "15"))
TARGET_MS = 2.0


def _interleaved(fa, fb, repeats=REPEATS) -> tuple[float, float]:
    ta, tb = [], []
    for _ in range(repeats):
        t = time.perf_counter()
        fa()
        ta.append(time.perf_counter() - t)
        t = time.perf_counter()
        fb()
        tb.append(time.perf_counter() - t)
    return statistics.median(ta), statistics.median(tb)


def bench_step(city, net, alpha: float, budget: int | None) -> tuple[float, float]:
    base = SimConfig()
    budgeted = SimConfig(fleet_budget=budget)
    fr = budget_frequencies(city, net, alpha, service=budgeted)
    assert budget is None or fr.vehicles.sum() <= budget
    return _interleaved(lambda: max_load_frequencies(city, net, alpha, service=base),
                        lambda: budget_frequencies(city, net, alpha, service=budgeted))


def main() -> None:
    city = load_city("bloomington")
    existing = RouteNetwork.existing(city).validate(None)
    walk = random_walk_network(city, seed=0)
    warmup()
    print(f"# bench_budget — {platform.processor() or platform.machine()}, "
          f"python {platform.python_version()}, {REPEATS} interleaved repeats (median)")
    print(f"{'case':<44} {'max-load ms':>12} {'+budget ms':>11} {'added ms':>9}  target")
    worst = 0.0
    for name, net in (("existing 16 routes", existing), ("random walk 16 routes", walk)):
        for alpha, budget in ((0.3, 30), (1.0, 49), (1.0, None)):
            a, b = bench_step(city, net, alpha, budget)
            added = (b - a) * 1000
            worst = max(worst, added)
            label = f"{name}, α = {alpha:g}, B = {budget if budget else 'none'}"
            print(f"{label:<44} {a * 1000:12.3f} {b * 1000:11.3f} {added:9.3f}  "
                  f"≤ {TARGET_MS:g} ms {'ok' if added <= TARGET_MS else 'MISSED'}")
    cfg_free = dict(link_times="free")
    a, b = _interleaved(
        lambda: evaluate(city, existing, alpha=1.0, mode="fast", config=SimConfig(**cfg_free)),
        lambda: evaluate(city, existing, alpha=1.0, mode="fast",
                         config=SimConfig(fleet_budget=49, **cfg_free)), repeats=max(5, REPEATS // 3))
    print(f"{'fast evaluate, existing, α = 1, free links':<44} {a * 1000:12.3f} {b * 1000:11.3f} "
          f"{(b - a) * 1000:9.3f}  (other fleet simulated: scale only)")
    print(f"worst added by the budget step: {worst:.3f} ms (target ≤ {TARGET_MS:g} ms)")


if __name__ == "__main__":
    main()
