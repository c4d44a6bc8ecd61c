"""Search on the literature's static objective (Mandl/Mumford; issue 12).

Every route set a search here builds is feasible by construction: its routes come from the
`RoutePool` (`static_pool`) or from its moves (`static_moves.StaticSpace`, with `repair`),
and every candidate is scored by `StaticEvaluator`, whose `connected` flag rejects a set that
leaves a node unreachable. A route set that breaks a constraint is never returned.

`static_genetic` is the genetic designer on this objective: a memetic GA (tournament, Mumford's
route-set crossover + repair, and as mutation one *best-of-m route replacement* scored by the
incremental evaluator: the rest of the set fixed, m candidate routes for one route).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from transitnet.data.city import City, DesignConstraints
from transitnet.designers.base import DesignConfig, register
from transitnet.designers.route_sets import Budget, Route, canon
from transitnet.designers.static_moves import StaticSpace
from transitnet.designers.static_pool import RoutePool
from transitnet.errors import TransitnetError
from transitnet.network.routes import Route as NetRoute
from transitnet.network.routes import RouteNetwork
from transitnet.network.static_eval import (StaticCost, StaticEvaluator, StaticObjective,
                                            constraint_violations)


@dataclass(frozen=True)
class StaticSearchConfig:
    """Budget and settings of the static-objective searches (`static_genetic`, `nsga`)."""

    weight: float = 1.0
    """w of w·C_p/C_p,ref + (1 − w)·C_o/C_o,ref (1 passenger, 0 operator; NSGA-II ignores
    it)."""
    time_budget_s: float | None = 60.0
    """Stop after this many seconds (None: evaluations only)."""
    max_evaluations: int | None = None
    """Stop after this many scored route sets (full or incremental; None: time only)."""
    population: int = 16
    elites: int = 2
    tournament: int = 2
    crossover_rate: float = 0.3
    """Share of children that are crossovers (+ repair); the rest are copies of one parent."""
    candidates: int = 12
    """m of the best-of-m route replacement (the GA's mutation)."""
    mutation_steps: int = 3
    """Route replacements per child (each the best of m candidates)."""
    forced_steps: int = 1
    """The first this many of them must change the route (the best candidate even if worse):
    without them a child of an elite climbs back to its parent and the population stalls."""
    exchange_rate: float = 0.3
    """Share of children that also try one tail exchange between two routes that share a node
    (`StaticSpace.tail_exchange`, fully re-evaluated; kept when it is better)."""
    rich_moves: bool = True
    """Route candidates include detours, shortcuts and cut-and-extend moves and children try
    tail exchanges (False: terminal steps and pool paths only, the GA before these moves)."""
    stall_generations: int = 30
    """After this many generations without a better set, restart round the best: the best
    kept, half the population copies of it with K/4 random route replacements (kicks), half
    fresh sets (iterated local search's escape from a local optimum)."""

    def __post_init__(self):
        if self.time_budget_s is None and self.max_evaluations is None:
            raise TransitnetError("a static search needs a budget: time_budget_s or "
                                  "max_evaluations")
        if self.time_budget_s is not None and not (self.time_budget_s > 0
                                                   and math.isfinite(self.time_budget_s)):
            raise TransitnetError(f"time budget must be a finite number of seconds > 0, got "
                                  f"{self.time_budget_s!r}")
        me = self.max_evaluations
        if me is not None and (isinstance(me, bool) or int(me) != me or me < 1):
            raise TransitnetError(f"evaluation budget must be a whole number >= 1, got "
                                  f"{self.max_evaluations!r}")
        if not 0.0 <= self.weight <= 1.0:
            raise TransitnetError(f"objective weight must be in [0, 1], got {self.weight!r}")
        for f in ("population", "candidates", "mutation_steps", "tournament"):
            if getattr(self, f) < 1:
                raise TransitnetError(f"StaticSearchConfig.{f} must be >= 1")
        if not 0.0 <= self.exchange_rate <= 1.0:
            raise TransitnetError("StaticSearchConfig.exchange_rate must be in [0, 1]")
        if not 0 <= self.elites < self.population:
            raise TransitnetError("StaticSearchConfig.elites must be in 0..population-1")


@dataclass
class StaticResult:
    """The best feasible route set found, its numbers, and what it cost to find."""

    routes: list[Route]
    cost: StaticCost
    objective: float
    evaluations: int
    wall_s: float
    history: list[tuple[float, int, float]] = field(default_factory=list)  # (s, evals, best)


def improve_route(space: StaticSpace, ev: StaticEvaluator, objective: StaticObjective,
                  routes: list[Route], f: float, cost: StaticCost, m: int,
                  k: int | None = None, forced: bool = False, proposer=None
                  ) -> tuple[list[Route], float, StaticCost]:
    """Best-of-m replacement of one route (k random if None): the other K − 1 routes' journeys
    are computed once and each candidate added incrementally. The current route competes too
    unless `forced` (then the best candidate is taken even if worse: a move, not a climb)."""
    if k is None:
        k = int(space.rng.integers(len(routes)))
    base = ev.base_without(routes, k)
    best = (routes, math.inf if forced else f, cost)
    cands = []
    if proposer is not None:  # a learned operator: half the candidates from the policy
        others = set(routes)
        cands = [c for c in (canon(r) for r in proposer(routes, k, max(1, m // 2)))
                 if c not in others]
    cands += space.replacement_candidates(routes, k, m - len(cands))
    for c in cands:
        cc = ev.with_route(base, c)
        fc = objective(cc)
        if fc < best[1]:
            best = (routes[:k] + [c] + routes[k + 1:], fc, cc)
    if math.isinf(best[1]):  # forced, and no candidate keeps the network connected
        return routes, f, cost
    return best


def try_tail_exchange(space: StaticSpace, ev: StaticEvaluator, objective: StaticObjective,
                      current: tuple) -> tuple:
    """One tail exchange between two routes of `current` (routes, f, cost), kept if better."""
    routes = list(current[0])
    move = space.tail_exchange(routes)
    if move is None:
        return current
    ka, kb, na, nb = move
    routes[ka], routes[kb] = na, nb
    c = ev.evaluate(routes)
    f = objective(c)
    return (routes, f, c) if f < current[1] else current


def static_genetic(city: City, constraints: DesignConstraints, cfg: StaticSearchConfig,
                   seed: int, *, evaluator: StaticEvaluator | None = None,
                   pool: RoutePool | None = None, on_progress=None, initial=(),
                   proposer=None, proposal_share: float = 0.0) -> StaticResult:
    """The genetic designer on the static objective (memetic GA; see the module docstring).
    `initial`: route sets put in the first population (repaired if need be). `proposer(routes,
    k, m)`: a source of replacement routes for slot k (the learned operator of
    `designers.static_learned`), used for `proposal_share` of the route replacements."""
    rng = np.random.default_rng(seed)
    ev = evaluator or StaticEvaluator(city)
    objective = StaticObjective.for_city(city, cfg.weight)
    space = StaticSpace(city, constraints, cfg.weight, rng, pool, rich_moves=cfg.rich_moves)
    budget = Budget.of(cfg, ev)
    pop: list[tuple[list[Route], float, StaticCost]] = []
    if cfg.weight < 0.5:  # operator-minded: sets that run exactly the minimum spanning tree
        initial = list(initial) + [t for t in (space.tree_set() for _ in range(3)) if t]
    for s in initial:
        s = space.repair(list(s))
        if s is not None and len(pop) < cfg.population:
            c = ev.evaluate(s)
            pop.append((s, objective(c), c))
    for _ in range(50 * cfg.population):
        if len(pop) >= cfg.population or (pop and budget.exhausted()):
            break
        s = space.random_set()
        if s is None:
            continue
        c = ev.evaluate(s)
        pop.append((s, objective(c), c))
    if not pop:
        raise TransitnetError(f"{city.name}: no feasible route set found for K = {space.K}, "
                              f"{space.lo}..{space.hi} nodes per route")
    best = min(pop, key=lambda t: t[1])
    history = [(budget.elapsed_s, budget.evaluations, best[1])]

    def pick():
        idx = rng.choice(len(pop), size=min(cfg.tournament, len(pop)), replace=False)
        return pop[min(idx, key=lambda i: pop[i][1])]

    stall = 0
    while not budget.exhausted():
        pop.sort(key=lambda t: t[1])
        if stall >= cfg.stall_generations:  # restart round the best: kicked copies + fresh sets
            stall = 0
            pop = [best]
            while len(pop) < cfg.population and not budget.exhausted():
                if len(pop) % 2:
                    s = list(best[0])
                    for _ in range(max(1, len(s) // 4)):
                        s = improve_route(space, ev, objective, s, math.inf, best[2], 1,
                                          forced=True)[0]
                else:
                    s = space.random_set()
                    if s is None:
                        continue
                c = ev.evaluate(s)
                pop.append((s, objective(c), c))
        nxt = pop[:cfg.elites]
        stall += 1
        while len(nxt) < cfg.population and not budget.exhausted():
            a = pick()
            if rng.random() < cfg.crossover_rate:
                s = space.crossover(a[0], pick()[0])
                if s is None:
                    continue
                c = ev.evaluate(s)
                child = (s, objective(c), c)
            else:
                child = a
            for step in range(cfg.mutation_steps):
                prop = proposer if proposer is not None and rng.random() < proposal_share \
                    else None
                child = improve_route(space, ev, objective, list(child[0]), child[1], child[2],
                                      cfg.candidates, forced=step < cfg.forced_steps,
                                      proposer=prop)
            if cfg.rich_moves and rng.random() < cfg.exchange_rate:
                child = try_tail_exchange(space, ev, objective, child)
            nxt.append(child)
            if child[1] < best[1] - 1e-12:
                best = child
                stall = 0
                history.append((budget.elapsed_s, budget.evaluations, best[1]))
                if on_progress:
                    on_progress(budget, best)
        pop = nxt
    routes, f, cost = best
    problems = constraint_violations(city, routes, constraints)
    if problems:  # cannot happen by construction; never report such a set
        raise TransitnetError(f"internal error: the best route set breaks a constraint: "
                              f"{problems[0]}")
    return StaticResult(list(routes), cost, f, budget.evaluations, budget.elapsed_s, history)


@register("static_genetic")
def static_genetic_designer(city: City, config: DesignConfig, seed: int) -> RouteNetwork:
    """`static_genetic` with the passenger objective (w = 1) behind the common designer
    interface: K, L_min, L_max from the config/city, the budget from `config.ga`
    (max_evaluations when set, else time_budget_s)."""
    cfg = config.resolved(city)
    ga = cfg.ga
    sc = StaticSearchConfig(weight=1.0,
                            time_budget_s=None if ga.max_evaluations else ga.time_budget_s,
                            max_evaluations=ga.max_evaluations)
    res = static_genetic(city, DesignConstraints(cfg.n_routes, cfg.min_nodes, cfg.max_nodes),
                         sc, seed)
    return RouteNetwork(city, [NetRoute(r, f"route {k + 1}") for k, r in enumerate(res.routes)])
