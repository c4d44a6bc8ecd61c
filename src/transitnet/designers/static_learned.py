"""Learned designers on the static objective (Mandl/Mumford; issue 12): the GATv2 route chooser
of `learn.static_policy`, trained on the instance inside the run's budget, used

- `learned_static`: on its own — the greedy set (argmax every step) and the best of its sampled
  sets (best-of-N);
- `learned_genetic`: as one of the genetic designer's mutation operators — a share of the route
  replacements draw their candidates from the chooser (the slot's route rebuilt by the policy,
  the other K − 1 routes fixed), the rest from `StaticSpace.replacement_candidates`; the GA's
  first population also holds the chooser's greedy and best sampled sets.

Training time is part of the budget: the reported wall time and evaluations include it.
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass

import numpy as np

from transitnet.data.city import City, DesignConstraints
from transitnet.designers.route_sets import Budget
from transitnet.designers.static_moves import StaticSpace
from transitnet.designers.static_pool import RoutePool
from transitnet.designers.static_search import StaticResult, StaticSearchConfig, static_genetic
from transitnet.errors import TransitnetError
from transitnet.learn.static_policy import ChooserTrainer, StaticPolicyConfig
from transitnet.network.static_eval import constraint_violations


@dataclass
class LearnedStaticResult:
    routes: list
    cost: object
    objective: float
    greedy_routes: list
    greedy_cost: object
    greedy_objective: float
    evaluations: int
    wall_s: float
    train_episodes: int
    samples: int
    history: list
    curve: list


class _LearnedRun:
    """One learned run: the instance's chooser and the budget it spends (seconds or
    evaluations; every episode, training or sampling, is one evaluation)."""

    def __init__(self, city, constraints, search_cfg, seed, policy_cfg, pool):
        self.evals = 0
        self.budget = Budget(search_cfg.time_budget_s, search_cfg.max_evaluations,
                             lambda: self.evals)
        self.pool = pool or RoutePool(city, constraints, seed=seed)
        self.space = StaticSpace(city, constraints, search_cfg.weight,
                                 np.random.default_rng(seed), self.pool)
        self.tr = ChooserTrainer(city, constraints, search_cfg.weight, seed, policy_cfg,
                                 self.pool, self.space)
        self.cfg = search_cfg
        self.best = (None, None, math.inf)  # (routes, cost, objective)
        self.history: list[tuple[float, int, float]] = []

    @property
    def elapsed_s(self) -> float:
        return self.budget.elapsed_s

    def spent(self, share: float) -> bool:
        return self.budget.spent(share)

    def consider(self, res, on_progress=None) -> None:
        self.evals += 1
        if res[0] is not None and res[2] < self.best[2]:
            self.best = res
            self.history.append((self.elapsed_s, self.evals, res[2]))
            if on_progress:
                on_progress(self.evals, res[2])

    def train(self, share: float, on_progress=None) -> None:
        """REINFORCE updates until `share` of the budget is spent."""
        while not self.spent(share):
            for res in self.tr.update():
                self.consider(res, on_progress)


def learned_static(city: City, constraints: DesignConstraints, search_cfg, seed: int, *,
                   policy_cfg: StaticPolicyConfig = StaticPolicyConfig(), pool=None,
                   on_progress=None) -> LearnedStaticResult:
    """Train the route chooser on `city` for `train_share` of the budget, then design: the
    greedy set (argmax every step) and the best of the sets sampled with the rest of the budget
    (training episodes count as samples: each is a set of the policy as it was then).
    `search_cfg` is a `StaticSearchConfig` (weight and budget: seconds or evaluations; every
    episode, training or sampling, is one evaluation)."""
    run = _LearnedRun(city, constraints, search_cfg, seed, policy_cfg, pool)
    run.train(policy_cfg.train_share, on_progress)
    greedy = run.tr.design(greedy=True)
    run.consider(greedy, on_progress)
    samples = 0
    while not run.spent(1.0) or samples == 0:
        run.consider(run.tr.design(greedy=False, temperature=policy_cfg.temperature),
                     on_progress)
        samples += 1
    best = run.best
    if best[0] is None:
        raise TransitnetError(f"{city.name}: the learned constructor found no feasible set")
    for rs in (best[0], greedy[0]):
        if rs is not None and constraint_violations(city, rs, constraints):
            raise TransitnetError("internal error: a learned set breaks a constraint")
    return LearnedStaticResult(
        routes=list(best[0]), cost=best[1], objective=best[2],
        greedy_routes=list(greedy[0]) if greedy[0] is not None else None,
        greedy_cost=greedy[1], greedy_objective=greedy[2], evaluations=run.evals,
        wall_s=run.elapsed_s, train_episodes=run.tr.episodes, samples=samples,
        history=run.history, curve=run.tr.curve)


def learned_genetic(city: City, constraints: DesignConstraints, search_cfg: StaticSearchConfig,
                    seed: int, *, policy_cfg: StaticPolicyConfig = StaticPolicyConfig(),
                    train_share: float = 0.25, proposal_share: float = 0.3, pool=None,
                    on_progress=None) -> StaticResult:
    """Train the chooser for `train_share` of the budget, then run `static_genetic` for the
    rest with the chooser as a mutation operator for `proposal_share` of the replacements."""
    run = _LearnedRun(city, constraints, search_cfg, seed, policy_cfg, pool)
    run.train(train_share)
    greedy = run.tr.design(greedy=True)
    run.consider(greedy)
    initial = [r[0] for r in (greedy, run.best) if r[0] is not None]
    tb, eb = search_cfg.time_budget_s, search_cfg.max_evaluations
    rest = dataclasses.replace(
        search_cfg, time_budget_s=None if tb is None else max(tb - run.elapsed_s, 1e-3),
        max_evaluations=None if eb is None else max(eb - run.evals, 1))
    res = static_genetic(city, constraints, rest, seed, pool=run.pool, initial=initial,
                         proposer=run.tr.propose, proposal_share=proposal_share,
                         on_progress=on_progress)
    return StaticResult(res.routes, res.cost, res.objective, res.evaluations + run.evals,
                        run.elapsed_s, res.history)
