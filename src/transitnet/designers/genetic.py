"""A genetic algorithm over route sets (designer `genetic`): the metaheuristic baseline.

Search space: networks a field expert would accept, i.e.

- K distinct routes (a route and its reverse are the same route), each a simple walk on the road
  graph with L_min..L_max nodes;
- with `init="transit_center"` every route has a terminal at the transit centre (the real-world
  configuration);
- one connected transit network (every route can be reached from every other by transfers).

Objective: the terminal reward R_final = β3 Ψ + β4 σ − β5 τ − β6 ω of the complete network,
simulated in the configured mode (fast by default) with the fitness seed
`ga.fitness_seed_offset + seed`.

Operators:

- initial population: the random-walk and greedy constructions of the environment (repaired
  into the feasible set: duplicates and detached routes are replaced by new routes grown from
  the covered network), then demand-biased random constructions;
- route-level crossover: the child draws its K routes from the union of both parents' routes;
- mutations that keep every route valid: extend a terminal, trim a terminal, replace a route by
  a new random construction, re-route a segment between two of a route's nodes along a
  randomised shortest path that avoids the rest of the route;
- tournament selection, elitism; a fitness cache so no network is simulated twice.

Everything stochastic draws from one `numpy.random.Generator` seeded by the design seed; the run
stops at the time or evaluation budget. Every tuning value is a `GAConfig` field.

`genetic_search` reads top to bottom: initial population, evaluate, then per generation
elitism + children (tournament selection, crossover, mutation, repair, evaluation). It reports
progress only through its optional `on_generation(GenerationStats)` callback; the `genetic`
designer (the layer a user runs) turns that into a Rich progress bar.
"""

from __future__ import annotations

import contextlib
from dataclasses import dataclass, field
from typing import Callable, Iterator

import numpy as np
from scipy import sparse
from scipy.sparse import csgraph

from transitnet.data.city import City
from transitnet.designers.base import DesignConfig, GAConfig, register
from transitnet.designers.heuristics import (choose_random, construct, make_choose_demand,
                                             make_choose_shortest)
from transitnet.designers.route_sets import Budget, route_components
from transitnet.env.reward import terminal_reward
from transitnet.errors import TransitnetError

CandidateNetwork = tuple
"""One individual of the search: a tuple of K routes, each a tuple of node indices in canonical
orientation (`_Space.canon`). Hashable, so it can key the fitness cache and be compared."""


@dataclass
class GenerationStats:
    """What `on_generation` receives after the initial population (generation 0) and after
    every generation."""

    generation: int
    evaluations: int  # simulations so far
    best_fitness: float  # best R_final so far
    elapsed_s: float


@dataclass
class GAResult:
    routes: list[tuple[int, ...]]
    fitness: float
    parts: dict
    evaluations: int
    generations: int
    elapsed_s: float
    history: list[tuple[int, int, float]] = field(default_factory=list)  # (gen, evals, best)
    seed_fitness: dict = field(default_factory=dict)  # best fitness of each seeding source


class _Space:
    """Feasibility rules and valid-route generators."""

    def __init__(self, city: City, cfg: DesignConfig, rng: np.random.Generator):
        self.city, self.rng, self.ga = city, rng, cfg.ga
        self.K, self.L, self.Lmin = cfg.n_routes, cfg.max_nodes, max(2, cfg.min_nodes)
        if self.Lmin > self.L:
            raise TransitnetError(f"min_nodes {self.Lmin} exceeds max_nodes {self.L}")
        if cfg.init == "transit_center" and city.transit_center is None:
            raise TransitnetError(f"{city.name} has no transit centre; use init='random'")
        self.tc = int(city.transit_center) if cfg.init == "transit_center" else None
        self.nb = city.neighbors
        d = city.demand  # zero diagonal (City enforces it)
        self.sym = d + d.T
        self.adj = city.adjacency.tocsr()
        self.n = city.n_nodes
        self.linkable = np.flatnonzero(np.asarray(city.degree) > 0)

    # ----- canonical forms and checks --------------------------------------------------------
    def canon(self, r: tuple) -> tuple:
        if self.tc is not None:
            return r if r[0] == self.tc else r[::-1]
        return min(r, r[::-1])

    def route_ok(self, r: tuple) -> bool:
        if not self.Lmin <= len(r) <= self.L or len(set(r)) != len(r):
            return False
        if self.tc is not None and self.tc not in (r[0], r[-1]):
            return False
        a = np.asarray(r)
        return bool((self.city.link_id_matrix[a[:-1], a[1:]] >= 0).all())

    def connected(self, routes) -> bool:
        comps = route_components(self.city, routes)
        return len(set(comps)) == 1

    def acceptable(self, routes) -> bool:
        if len(routes) != self.K or not all(self.route_ok(r) for r in routes):
            return False
        if len({self.canon(r) for r in routes}) != self.K:
            return False
        return self.connected(routes)

    # ----- generators ------------------------------------------------------------------------
    def _oriented(self, r: list[int]) -> tuple:
        t = tuple(r)
        return self.canon(t)

    def grow(self, start: int, demand_bias: float) -> tuple | None:
        """A self-avoiding walk from `start` of a random target length in Lmin..L.

        With probability `demand_bias` per step the next node is drawn with weights ∝ demand
        to the route so far (+ `ga.demand_weight_floor`, so every candidate stays possible),
        else uniformly.
        """
        rng = self.rng
        target = int(rng.integers(max(self.Lmin, min(self.L, self.ga.min_grown_nodes)),
                                  self.L + 1))
        r = [int(start)]
        seen = {int(start)}
        while len(r) < target:
            nb = self.nb[r[-1]]
            cand = np.array([v for v in nb if v not in seen], dtype=np.int64)
            if cand.size == 0:
                break
            if rng.random() < demand_bias:
                v = self._demand_weighted(cand, r)
            else:
                v = int(cand[rng.integers(cand.size)])
            r.append(v)
            seen.add(v)
        if len(r) < self.Lmin:
            return None
        return self._oriented(r)

    def _demand_weighted(self, cand: np.ndarray, route) -> int:
        """One of `cand`, drawn ∝ its demand to the nodes of `route` + the weight floor."""
        w = self.sym[np.ix_(cand, np.asarray(route))].sum(axis=1) + self.ga.demand_weight_floor
        return int(cand[self.rng.choice(cand.size, p=w / w.sum())])

    def new_route(self, others, demand_bias: float | None = None) -> tuple | None:
        """A fresh valid route; in random mode it starts on the covered network when there is one."""
        rng = self.rng
        bias = rng.random() if demand_bias is None else demand_bias
        for _ in range(self.ga.route_attempts):
            if self.tc is not None:
                start = self.tc
            else:
                covered = sorted({v for r in others for v in r})
                if covered and rng.random() < self.ga.covered_start_rate:
                    start = covered[rng.integers(len(covered))]
                else:
                    start = int(self.linkable[rng.integers(self.linkable.size)])
            r = self.grow(start, bias)
            if r is not None:
                return r
        return None

    def repair(self, routes) -> CandidateNetwork | None:
        """Make a route list feasible: fix length/validity, duplicates, detached routes."""
        rs = [tuple(r) for r in routes][: self.K]
        for _ in range(self.ga.repair_rounds_per_route * self.K + self.ga.repair_rounds_extra):
            keys = [self.canon(r) for r in rs]
            bad = next((i for i, r in enumerate(rs) if not self.route_ok(r)), None)
            if bad is None:
                seen: set = set()
                for i, kk in enumerate(keys):
                    if kk in seen:
                        bad = i
                        break
                    seen.add(kk)
            if bad is None and len(rs) == self.K:
                comps = route_components(self.city, rs)
                if len(set(comps)) == 1:
                    return tuple(self.canon(r) for r in rs)
                sizes = {c: sum(len(rs[i]) for i in range(len(rs)) if comps[i] == c) for c in comps}
                main = max(sizes, key=lambda c: (sizes[c], -c))
                detached = [i for i in range(len(rs)) if comps[i] != main]
                bad = detached[self.rng.integers(len(detached))]
                others = [rs[i] for i in range(len(rs)) if comps[i] == main]
            else:
                others = [r for i, r in enumerate(rs) if i != bad]
            new = self.new_route(others)
            if new is None:
                return None
            if bad is None:
                rs.append(new)
            else:
                rs[bad] = new
        return None

    # ----- mutations -------------------------------------------------------------------------
    def _ends(self, r: tuple) -> list[int]:
        """Positions (0 or -1) of the terminals that may move (not the transit centre)."""
        if self.tc is None:
            return [0, -1]
        return [-1] if r[0] == self.tc else [0]

    def extend(self, r: tuple) -> tuple | None:
        if len(r) >= self.L:
            return None
        end = self._ends(r)[self.rng.integers(len(self._ends(r)))]
        seen = set(r)
        cand = np.array([v for v in self.nb[r[end]] if v not in seen], dtype=np.int64)
        if cand.size == 0:
            return None
        if self.rng.random() < self.ga.extend_demand_rate:
            v = self._demand_weighted(cand, r)
        else:
            v = int(cand[self.rng.integers(cand.size)])
        return self.canon(r + (v,) if end == -1 else (v,) + r)

    def trim(self, r: tuple) -> tuple | None:
        if len(r) <= self.Lmin:
            return None
        end = self._ends(r)[self.rng.integers(len(self._ends(r)))]
        return self.canon(r[:-1] if end == -1 else r[1:])

    def reroute(self, r: tuple) -> tuple | None:
        """Replace the part between positions i < j by a randomised shortest path avoiding r."""
        if len(r) < 3:
            return None
        rng = self.rng
        i = int(rng.integers(0, len(r) - 2))
        j = int(rng.integers(i + 2, min(len(r), i + 2 + self.L)))
        keep = set(r[:i]) | set(r[j + 1:])
        a = self.adj.tocoo()
        w = a.data * rng.uniform(self.ga.reroute_jitter_min, self.ga.reroute_jitter_max,
                                 size=a.data.size)
        ok = ~(np.isin(a.row, list(keep)) | np.isin(a.col, list(keep)))
        # forbid the old interior so that the segment really changes
        interior = set(r[i + 1:j])
        if interior and rng.random() < self.ga.reroute_avoid_interior_rate:
            ok &= ~(np.isin(a.row, list(interior)) | np.isin(a.col, list(interior)))
        g = sparse.csr_matrix((w[ok], (a.row[ok], a.col[ok])), shape=a.shape)
        _, pred = csgraph.dijkstra(g, indices=r[i], return_predecessors=True)
        if pred[r[j]] < 0:
            return None
        seg = [r[j]]
        while seg[-1] != r[i]:
            seg.append(int(pred[seg[-1]]))
        seg = seg[::-1]
        new = r[:i] + tuple(seg) + r[j + 1:]
        if len(new) > self.L or len(new) < self.Lmin or new == r:
            return None
        return self.canon(new)

    def mutate(self, routes: CandidateNetwork) -> CandidateNetwork | None:
        """One mutation of one random route (None when it cannot apply)."""
        rs = list(routes)
        k = int(self.rng.integers(len(rs)))
        op = self.rng.choice(4, p=list(self.ga.mutation_weights))
        if op == 0:
            new = self.extend(rs[k])
        elif op == 1:
            new = self.trim(rs[k])
        elif op == 2:
            new = self.new_route(rs[:k] + rs[k + 1:])
        else:
            new = self.reroute(rs[k])
        if new is None:
            return None
        rs[k] = new
        return tuple(rs)

    def crossover(self, a: CandidateNetwork, b: CandidateNetwork) -> CandidateNetwork:
        """The child draws its K routes from the union of both parents' routes."""
        pool = list(dict.fromkeys(a + b))
        pick = self.rng.choice(len(pool), size=min(self.K, len(pool)), replace=False)
        return tuple(pool[i] for i in sorted(pick))


class _CachedFitness:
    """R_final of a candidate network, simulated once per distinct set of routes."""

    def __init__(self, city: City, cfg: DesignConfig, seed: int):
        self.city, self.cfg = city, cfg
        self.sim_seed = int(cfg.ga.fitness_seed_offset) + int(seed)
        self._cache: dict[frozenset, tuple[float, dict]] = {}

    @property
    def evaluations(self) -> int:
        return len(self._cache)

    def __call__(self, candidate: CandidateNetwork) -> float:
        return self._entry(candidate)[0]

    def parts(self, candidate: CandidateNetwork) -> dict:
        return self._entry(candidate)[1]

    def _entry(self, candidate: CandidateNetwork) -> tuple[float, dict]:
        key = frozenset(candidate)
        hit = self._cache.get(key)
        if hit is None:
            c = self.cfg
            val, parts, _ = terminal_reward(self.city, [list(r) for r in candidate], alpha=c.alpha,
                                            mode=c.sim_mode, seed=self.sim_seed, reward=c.reward,
                                            sim_config=c.sim_config)
            hit = self._cache[key] = (float(val), parts)
        return hit


# ----- the steps of the algorithm -----------------------------------------------------------
def constructed_candidates(city: City, cfg: DesignConfig, space: _Space,
                           rng: np.random.Generator) -> list[tuple[str, CandidateNetwork]]:
    """Networks of the environment's construction rules, repaired into the feasible set,
    `ga.seeding_rounds` per rule, named by rule."""
    rules = [("greedy_demand", make_choose_demand(city)),
             ("greedy_shortest", make_choose_shortest(city)),
             ("random_walk", choose_random)]
    out = []
    for _ in range(cfg.ga.seeding_rounds):
        for name, choose in rules:
            try:
                raw = construct(city, cfg, int(rng.integers(2**31)), choose)
            except TransitnetError:  # this rule cannot reach L_min here: no seed from it
                continue
            fixed = space.repair(raw)
            if fixed is not None:
                out.append((name, fixed))
    return out


def random_candidate(space: _Space, rng: np.random.Generator, ga: GAConfig
                     ) -> CandidateNetwork | None:
    """K routes grown with random demand biases, repaired (None if unrepairable)."""
    raw = []
    for _ in range(space.K):
        nr = space.new_route(raw, demand_bias=float(rng.uniform(ga.fill_demand_bias_min,
                                                                ga.fill_demand_bias_max)))
        if nr is not None:
            raw.append(nr)
    return space.repair(raw)


def initial_population(city: City, cfg: DesignConfig, space: _Space, rng: np.random.Generator,
                       fitness: _CachedFitness, operator=None
                       ) -> tuple[list[CandidateNetwork], dict]:
    """Distinct constructed networks (each evaluated: the best per rule is returned), then
    random networks up to `ga.population`. With a policy `operator`, its networks come first
    (`learned_ga.policy_networks`, repaired into the feasible set)."""
    ga = cfg.ga
    population: list[CandidateNetwork] = []
    seed_fitness: dict[str, float] = {}
    seeded = []
    if operator is not None:
        seeded = [("policy", space.repair(net))
                  for net in operator.networks(cfg.learned_ga.policy_networks)]
        seeded = [(name, c) for name, c in seeded if c is not None]
    for name, candidate in seeded + constructed_candidates(city, cfg, space, rng):
        if candidate not in population:
            population.append(candidate)
            seed_fitness[name] = max(seed_fitness.get(name, -np.inf), fitness(candidate))
    attempts = 0
    while len(population) < ga.population and attempts < ga.fill_attempts_per_slot * ga.population:
        attempts += 1
        candidate = random_candidate(space, rng, ga)
        if candidate is not None and candidate not in population:
            population.append(candidate)
    if not population:
        raise TransitnetError(f"genetic: could not build any feasible network on {city.name}")
    return population, seed_fitness


def tournament(population: list[CandidateNetwork], fits: list[float], rng: np.random.Generator,
               size: int) -> CandidateNetwork:
    """The fittest of `size` networks drawn without replacement."""
    idx = rng.choice(len(population), size=min(size, len(population)), replace=False)
    return population[max(idx, key=lambda i: fits[i])]


def mutated(child: CandidateNetwork, space: _Space, rng: np.random.Generator, ga: GAConfig,
            operator=None, rebuild_rate: float = 0.0) -> CandidateNetwork:
    """With `ga.mutation_rate` one mutation, then more, each with `ga.repeat_mutation_rate`.
    With a policy `operator`, a share `rebuild_rate` of the children instead has one route,
    drawn at random, rebuilt by the policy given the others (the plain GA draws nothing more
    from `rng`, so its designs are unchanged)."""
    if operator is not None and rng.random() < rebuild_rate:
        i = int(rng.integers(len(child)))
        new = list(child)
        new[i] = space.canon(operator.rebuild(child, i))
        return tuple(new)
    if rng.random() < ga.mutation_rate:
        while True:
            m = space.mutate(child)
            if m is not None:
                child = m
            if rng.random() < 1.0 - ga.repeat_mutation_rate:
                break
    return child


def bred_child(population: list[CandidateNetwork], fits: list[float], space: _Space,
               rng: np.random.Generator, ga: GAConfig, operator=None,
               rebuild_rate: float = 0.0) -> CandidateNetwork | None:
    """Select, cross over, mutate, repair: one feasible child, or None if unrepairable."""
    first = tournament(population, fits, rng, ga.tournament)
    if rng.random() < ga.crossover_rate:
        child = space.crossover(first, tournament(population, fits, rng, ga.tournament))
    else:
        child = first
    child = mutated(child, space, rng, ga, operator, rebuild_rate)
    if not space.acceptable(child):
        child = space.repair(child)
    return child


def next_generation(population: list[CandidateNetwork], fits: list[float], space: _Space,
                    rng: np.random.Generator, ga: GAConfig, fitness: _CachedFitness,
                    budget: Budget, operator=None, rebuild_rate: float = 0.0
                    ) -> tuple[list[CandidateNetwork], list[float], int]:
    """Elitism, then distinct evaluated children until the population is full, the budget is
    spent or `ga.child_attempts_per_slot × population` tries are used. Returns the new
    population, its fitness values and the number of elites at its head."""
    order = np.argsort(fits)[::-1]
    new_pop = [population[i] for i in order[: ga.elites]]
    new_fits = [fits[i] for i in order[: ga.elites]]
    n_elites = len(new_pop)
    attempts = 0
    while len(new_pop) < ga.population and attempts < ga.child_attempts_per_slot * ga.population:
        attempts += 1
        if budget.exhausted():
            break
        child = bred_child(population, fits, space, rng, ga, operator, rebuild_rate)
        if child is None or child in new_pop:
            continue
        new_pop.append(child)
        new_fits.append(fitness(child))
    return new_pop, new_fits, n_elites


def genetic_search(city: City, config: DesignConfig, seed: int, *,
                   on_generation: Callable[[GenerationStats], None] | None = None,
                   operator=None) -> GAResult:
    """Run the genetic algorithm (see the module docstring); `on_generation` is called with the
    stats after the initial population (generation 0) and after every generation. `operator`
    (a `learn.policy_operator.PolicyOperator`): the policy seeds the first population and
    rebuilds routes as a mutation (`config.learned_ga`); the designer `learned_genetic`."""
    cfg = config.resolved(city)
    ga = cfg.ga
    rng = np.random.default_rng(seed)
    space = _Space(city, cfg, rng)
    fitness = _CachedFitness(city, cfg, seed)
    budget = Budget(ga.time_budget_s, ga.max_evaluations, lambda: fitness.evaluations)
    history: list[tuple[int, int, float]] = []  # (generation, evaluations, best so far)

    def report(generation: int, best_fitness: float) -> None:
        history.append((generation, fitness.evaluations, best_fitness))
        if on_generation is not None:
            on_generation(GenerationStats(generation, fitness.evaluations, best_fitness,
                                          budget.elapsed_s))

    population, seed_fitness = initial_population(city, cfg, space, rng, fitness, operator)
    rebuild_rate = float(cfg.learned_ga.rebuild_rate) if operator is not None else 0.0
    fits = [fitness(c) for c in population]
    best, best_fitness = population[int(np.argmax(fits))], max(fits)
    generation = 0
    report(generation, best_fitness)
    while not budget.exhausted():
        generation += 1
        population, fits, n_elites = next_generation(population, fits, space, rng, ga, fitness,
                                                     budget, operator, rebuild_rate)
        for child, f in zip(population[n_elites:], fits[n_elites:]):  # in the order bred
            if f > best_fitness:
                best, best_fitness = child, f
        report(generation, best_fitness)
    return GAResult(routes=[tuple(r) for r in best], fitness=best_fitness,
                    parts=fitness.parts(best), evaluations=fitness.evaluations,
                    generations=generation, elapsed_s=budget.elapsed_s, history=history,
                    seed_fitness=seed_fitness)


# ----- the designer: the search plus its progress bar ----------------------------------------
@contextlib.contextmanager
def _progress_bar(cfg: DesignConfig, seed: int
                  ) -> Iterator[Callable[[GenerationStats], None] | None]:
    """A Rich bar over the evaluation (or time) budget, fed by `on_generation`; None when
    `cfg.progress` is off."""
    if not cfg.progress:
        yield None
        return
    from rich.progress import BarColumn, Progress, TextColumn, TimeElapsedColumn

    ga = cfg.ga
    by_evaluations = ga.max_evaluations is not None
    progress = Progress(TextColumn("[bold]genetic[/] {task.description}"), BarColumn(),
                        TextColumn("{task.fields[info]}"), TimeElapsedColumn(), transient=True)
    task = progress.add_task(f"α={cfg.alpha:g} {cfg.init} seed {seed}", info="",
                             total=float(ga.max_evaluations) if by_evaluations
                             else ga.time_budget_s)

    def on_generation(stats: GenerationStats) -> None:
        done = stats.evaluations if by_evaluations else min(stats.elapsed_s, ga.time_budget_s)
        progress.update(task, completed=done,
                        info=f"gen {stats.generation} · {stats.evaluations} sims · "
                             f"best R_final {stats.best_fitness:.3f}")

    with progress:
        yield on_generation


def lengthen_short_routes(city: City, config: DesignConfig, routes, seed: int
                          ) -> tuple[list[tuple], int]:
    """(routes, number changed): every route below L_min grown at its ends (demand-weighted,
    like the GA's `extend` mutation) until it has L_min nodes, or, when both ends are dead
    ends, replaced by a fresh valid route (`new_route`). A learned design ends a route at a dead
    end however short (paper §3.2); where the city asks for L_min > 2 (Mumford: 10..12) this
    makes it obey the rule with as little change as possible. Seeded; a route that can be
    neither grown nor replaced is a TransitnetError."""
    cfg = config.resolved(city)
    space = _Space(city, cfg, np.random.default_rng([int(seed), 0x1E6]))
    rs = [tuple(int(v) for v in r) for r in routes]
    changed = 0
    for i, r in enumerate(rs):
        if len(r) >= space.Lmin:
            continue
        changed += 1
        while r is not None and len(r) < space.Lmin:
            grown = next((g for g in (space.extend(r) for _ in range(8)) if g is not None), None)
            r = grown
        if r is None:
            r = space.new_route([x for j, x in enumerate(rs) if j != i])
        if r is None:
            raise TransitnetError(f"{city.name}: route {i + 1} is below {space.Lmin} nodes and "
                                  f"no valid route could replace it")
        rs[i] = r
    return rs, changed


def genetic_network(city: City, config: DesignConfig, seed: int, *, operator=None):
    """(RouteNetwork, GAResult) of one genetic design (with its progress bar when the config
    asks for one); the network's `design_info` has its simulations and generations. `operator`:
    see `genetic_search` (designer `learned_genetic`)."""
    from transitnet.network.routes import Route, RouteNetwork

    with _progress_bar(config, seed) as on_generation:
        res = genetic_search(city, config, seed, on_generation=on_generation, operator=operator)
    net = RouteNetwork(city, [Route(r, f"route {k + 1}") for k, r in enumerate(res.routes)])
    net.design_info = {"simulations": int(res.evaluations), "generations": int(res.generations)}
    return net, res


@register("genetic")
def genetic(city: City, config: DesignConfig, seed: int):
    return genetic_network(city, config, seed)[0]
