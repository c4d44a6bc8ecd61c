"""Pareto mode: NSGA-II over (C_p, C_o) with pymoo, on our own route-set operators (issue 12).

pymoo supplies the algorithm (non-dominated sorting, crowding distance, survival, termination);
the variables are whole route sets, so sampling, crossover and mutation are ours
(`static_moves.StaticSpace`): sampling = pool paths + repair, crossover = Mumford's route-set
crossover + repair, mutation = one route replaced by a random candidate (a terminal step or a
pool path) that keeps the network connected. Every individual is feasible, so no constraint
handling is needed and no infeasible set can reach the front.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from transitnet.data.city import City, DesignConstraints
from transitnet.designers.route_sets import Budget, canon, components
from transitnet.designers.static_moves import StaticSpace
from transitnet.designers.static_pool import RoutePool
from transitnet.designers.static_search import StaticSearchConfig
from transitnet.errors import TransitnetError
from transitnet.network.static_eval import StaticCost, StaticEvaluator, constraint_violations


class RouteSetVar:
    """One route set as a single pymoo variable (an opaque object, so numpy never unpacks it)."""

    __slots__ = ("routes", "key")

    def __init__(self, routes):
        self.routes = [canon(r) for r in routes]
        self.key = tuple(sorted(self.routes))

    def __eq__(self, other):
        return isinstance(other, RouteSetVar) and self.key == other.key

    def __hash__(self):
        return hash(self.key)


@dataclass
class FrontPoint:
    routes: list
    cost: StaticCost


@dataclass
class ParetoResult:
    front: list[FrontPoint]  # non-dominated among every set scored, sorted by C_p
    evaluations: int
    wall_s: float


def nsga_front(city: City, constraints: DesignConstraints, cfg: StaticSearchConfig, seed: int,
               *, population: int = 60, evaluator: StaticEvaluator | None = None,
               pool: RoutePool | None = None) -> ParetoResult:
    """Run NSGA-II (pymoo) for cfg's budget; the non-dominated feasible sets found."""
    from pymoo.algorithms.moo.nsga2 import NSGA2
    from pymoo.core.crossover import Crossover
    from pymoo.core.duplicate import ElementwiseDuplicateElimination
    from pymoo.core.mutation import Mutation
    from pymoo.core.problem import Problem
    from pymoo.core.sampling import Sampling
    from pymoo.core.termination import Termination
    from pymoo.optimize import minimize

    rng = np.random.default_rng(seed)
    ev = evaluator or StaticEvaluator(city)
    space = StaticSpace(city, constraints, 0.5, rng, pool)
    budget = Budget.of(cfg, ev)
    seen: dict[tuple, tuple[RouteSetVar, StaticCost]] = {}  # every set scored: the archive

    def score(var: RouteSetVar) -> StaticCost:
        if var.key not in seen:
            seen[var.key] = (var, ev.evaluate(var.routes))
        return seen[var.key][1]

    class RouteSetProblem(Problem):
        def __init__(self):
            super().__init__(n_var=1, n_obj=2, vtype=object)

        def _evaluate(self, X, out, *args, **kwargs):
            F = np.empty((len(X), 2))
            for i, x in enumerate(X[:, 0]):
                c = score(x)
                F[i] = (c.att_min, c.route_time_min) if c.connected else (math.inf, math.inf)
            out["F"] = F

    class RouteSetSampling(Sampling):
        def _do(self, problem, n_samples, *args, **kwargs):
            X = np.empty((n_samples, 1), dtype=object)
            i = 0
            for w in np.linspace(0.0, 1.0, n_samples):  # spread the pool bias over the front
                space.p_bias = space.pool.weights(float(w))
                for _ in range(50):
                    s = space.random_set()
                    if s is not None:
                        X[i, 0] = RouteSetVar(s)
                        i += 1
                        break
                if i == 0 and w == 0.0:
                    raise TransitnetError(f"{city.name}: no feasible route set found")
            for j in range(i, n_samples):
                X[j, 0] = X[j % max(i, 1), 0]
            space.p_bias = space.pool.weights(0.5)
            return X

    class RouteSetCrossover(Crossover):
        def __init__(self):
            super().__init__(2, 1, prob=0.5)

        def _do(self, problem, X, *args, **kwargs):
            _, n_matings, _ = X.shape
            Y = np.empty((1, n_matings, 1), dtype=object)
            for m in range(n_matings):
                a, b = X[0, m, 0], X[1, m, 0]
                child = space.crossover(a.routes, b.routes)
                Y[0, m, 0] = RouteSetVar(child) if child is not None else a
            return Y

    class RouteSetMutation(Mutation):
        def _do(self, problem, X, *args, **kwargs):
            Y = np.empty_like(X)
            for i, x in enumerate(X[:, 0]):
                routes = list(x.routes)
                for _ in range(int(rng.geometric(0.5))):  # 1, 2, ... changes
                    routes = mutate_once(space, ev, routes)
                Y[i, 0] = RouteSetVar(routes)
            return Y

    class Dedup(ElementwiseDuplicateElimination):
        def is_equal(self, a, b):
            return a.X[0] == b.X[0]

    class BudgetTermination(Termination):
        def _update(self, algorithm):
            return 1.0 if budget.exhausted() else 0.0

    algorithm = NSGA2(pop_size=population, sampling=RouteSetSampling(),
                      crossover=RouteSetCrossover(), mutation=RouteSetMutation(),
                      eliminate_duplicates=Dedup())
    minimize(RouteSetProblem(), algorithm, BudgetTermination(), seed=seed, verbose=False)
    # the front: non-dominated among every set scored (an archive; NSGA-II may drop a point)
    front = non_dominated([FrontPoint(list(x.routes), c) for x, c in seen.values()
                           if c.connected])
    front = [p for p in front if not constraint_violations(city, p.routes, constraints)]
    return ParetoResult(front, budget.evaluations, budget.elapsed_s)


def mutate_once(space: StaticSpace, ev: StaticEvaluator, routes: list) -> list:
    """Replace one random route by one random candidate that keeps the set connected (tries a
    few; the set is returned unchanged if none does)."""
    k = int(space.rng.integers(len(routes)))
    cands = space.replacement_candidates(routes, k, 6)
    rest = routes[:k] + routes[k + 1:]
    covered = np.zeros(space.n, dtype=bool)
    for r in rest:
        covered[list(r)] = True
    label = None  # the others' components, computed once a candidate covers every node
    for c in cands:
        cov = covered.copy()
        cov[list(c)] = True
        if not cov.all():
            continue
        if label is None:
            label = components(space.city, rest)[1]
            parts = set(label[covered].tolist())
        if parts <= set(label[list(c)].tolist()):  # it touches each part: one network
            return routes[:k] + [c] + routes[k + 1:]
    return routes


def non_dominated(points: list[FrontPoint]) -> list[FrontPoint]:
    """The points no other point beats in both C_p and C_o (pymoo's non-dominated sorting; of
    equal points the first is kept), sorted by C_p."""
    from pymoo.util.nds.non_dominated_sorting import NonDominatedSorting

    if not points:
        return []
    F = np.array([(p.cost.att_min, p.cost.route_time_min) for p in points], dtype=float)
    keep = NonDominatedSorting().do(F, only_non_dominated_front=True)
    out: list[FrontPoint] = []
    for i in sorted(keep, key=lambda i: (F[i, 0], F[i, 1], i)):
        if not out or (F[i] != (out[-1].cost.att_min, out[-1].cost.route_time_min)).any():
            out.append(points[i])
    return out


def hypervolume(points, ref: tuple[float, float]) -> float:
    """Area of the (C_p, C_o) `points` dominate up to `ref` (pymoo's indicator; points beyond
    `ref` add nothing); 0 for none."""
    from pymoo.indicators.hv import HV

    F = np.asarray(points, dtype=float).reshape(-1, 2)
    return float(HV(ref_point=np.asarray(ref, dtype=float))(F))

