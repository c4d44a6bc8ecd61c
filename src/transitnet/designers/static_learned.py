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
import time
from dataclasses import dataclass

import numpy as np

from transitnet.data.city import City, DesignConstraints
from transitnet.designers.static_search import (RoutePool, StaticResult, StaticSearchConfig,
                                                StaticSpace, static_genetic)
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


def learned_static(city: City, constraints: DesignConstraints, search_cfg, seed: int, *,
                   policy_cfg: StaticPolicyConfig = StaticPolicyConfig(), pool=None,
                   on_progress=None) -> LearnedStaticResult:
    """Train the route chooser on `city` for `train_share` of the budget, then design: the
    greedy set (argmax every step) and the best of the sets sampled with the rest of the budget
    (training episodes count as samples: each is a set of the policy as it was then).
    `search_cfg` is a `StaticSearchConfig` (weight and budget: seconds or evaluations; every
    episode, training or sampling, is one evaluation)."""
    t0 = time.perf_counter()
    rng = np.random.default_rng(seed)
    pool = pool or RoutePool(city, constraints, seed=seed)
    space = StaticSpace(city, constraints, search_cfg.weight, rng, pool)
    tr = ChooserTrainer(city, constraints, search_cfg.weight, seed, policy_cfg, pool, space)
    tb, eb = search_cfg.time_budget_s, search_cfg.max_evaluations
    evals = 0
    best = (None, None, math.inf)
    history = []

    def spent(share: float) -> bool:
        return ((tb is not None and time.perf_counter() - t0 >= share * tb)
                or (eb is not None and evals >= share * eb))

    def consider(res):
        nonlocal best
        if res[0] is not None and res[2] < best[2]:
            best = res
            history.append((time.perf_counter() - t0, evals, res[2]))
            if on_progress:
                on_progress(evals, res[2])

    while not spent(policy_cfg.train_share):
        for res in tr.update():
            evals += 1
            consider(res)
    greedy = tr.design(greedy=True)
    evals += 1
    samples = 0
    while not spent(1.0) or samples == 0:
        res = tr.design(greedy=False, temperature=policy_cfg.temperature)
        evals += 1
        samples += 1
        consider(res)
    consider(greedy)
    if best[0] is None:
        raise TransitnetError(f"{city.name}: the learned constructor found no feasible set")
    for rs in (best[0], greedy[0]):
        if rs is not None and constraint_violations(city, rs, constraints):
            raise TransitnetError("internal error: a learned set breaks a constraint")
    return LearnedStaticResult(
        routes=list(best[0]), cost=best[1], objective=best[2],
        greedy_routes=list(greedy[0]) if greedy[0] is not None else None,
        greedy_cost=greedy[1], greedy_objective=greedy[2], evaluations=evals,
        wall_s=time.perf_counter() - t0, train_episodes=tr.episodes, samples=samples,
        history=history, curve=tr.curve)


def learned_genetic(city: City, constraints: DesignConstraints, search_cfg: StaticSearchConfig,
                    seed: int, *, policy_cfg: StaticPolicyConfig = StaticPolicyConfig(),
                    train_share: float = 0.25, proposal_share: float = 0.3, pool=None,
                    on_progress=None) -> StaticResult:
    """Train the chooser for `train_share` of the budget, then run `static_genetic` for the
    rest with the chooser as a mutation operator for `proposal_share` of the replacements."""
    t0 = time.perf_counter()
    rng = np.random.default_rng(seed)
    pool = pool or RoutePool(city, constraints, seed=seed)
    space = StaticSpace(city, constraints, search_cfg.weight, rng, pool)
    tr = ChooserTrainer(city, constraints, search_cfg.weight, seed, policy_cfg, pool, space)
    tb, eb = search_cfg.time_budget_s, search_cfg.max_evaluations
    evals = 0
    best = (None, None, math.inf)

    def spent() -> bool:
        return ((tb is not None and time.perf_counter() - t0 >= train_share * tb)
                or (eb is not None and evals >= train_share * eb))

    while not spent():
        for res in tr.update():
            evals += 1
            if res[0] is not None and res[2] < best[2]:
                best = res
    greedy = tr.design(greedy=True)
    evals += 1
    initial = [r[0] for r in (greedy, best) if r[0] is not None]
    rest = dataclasses.replace(
        search_cfg,
        time_budget_s=None if tb is None else max(tb - (time.perf_counter() - t0), 1e-3),
        max_evaluations=None if eb is None else max(eb - evals, 1))
    res = static_genetic(city, constraints, rest, seed, pool=pool, initial=initial,
                         proposer=tr.propose, proposal_share=proposal_share,
                         on_progress=on_progress)
    return StaticResult(res.routes, res.cost, res.objective, res.evaluations + evals,
                        time.perf_counter() - t0, res.history)
