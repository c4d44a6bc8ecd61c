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
stops at the time or evaluation budget, and a Rich progress bar shows the best reward so far.
"""

from __future__ import annotations

import time
from dataclasses import dataclass, field

import numpy as np
from scipy import sparse
from scipy.sparse import csgraph

from transitnet.data.city import City
from transitnet.designers.base import DesignConfig, register
from transitnet.designers.heuristics import (choose_random, construct, make_choose_demand,
                                             make_choose_shortest)
from transitnet.env.reward import terminal_reward
from transitnet.errors import TransitnetError

Routes = tuple  # tuple of route tuples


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
        self.city, self.rng = city, rng
        self.K, self.L, self.Lmin = cfg.n_routes, cfg.max_nodes, max(2, cfg.min_nodes)
        if self.Lmin > self.L:
            raise TransitnetError(f"min_nodes {self.Lmin} exceeds max_nodes {self.L}")
        if cfg.init == "transit_center" and city.transit_center is None:
            raise TransitnetError(f"{city.name} has no transit centre; use init='random'")
        self.tc = int(city.transit_center) if cfg.init == "transit_center" else None
        self.nb = city.neighbors
        d = np.array(city.demand, dtype=float)
        np.fill_diagonal(d, 0.0)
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
        comps = self.components(routes)
        return len(set(comps)) == 1

    def components(self, routes) -> list[int]:
        """Component id of each route (routes sharing a node are connected)."""
        k = len(routes)
        parent = list(range(k))

        def find(i):
            while parent[i] != i:
                parent[i] = parent[parent[i]]
                i = parent[i]
            return i

        owner: dict[int, int] = {}
        for i, r in enumerate(routes):
            for v in r:
                j = owner.setdefault(v, i)
                if j != i:
                    a, b = find(i), find(j)
                    if a != b:
                        parent[a] = b
        return [find(i) for i in range(k)]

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
        to the route so far (+1 to keep every candidate possible), else uniformly.
        """
        rng = self.rng
        target = int(rng.integers(max(self.Lmin, min(self.L, 4)), self.L + 1))
        r = [int(start)]
        seen = {int(start)}
        while len(r) < target:
            nb = self.nb[r[-1]]
            cand = np.array([v for v in nb if v not in seen], dtype=np.int64)
            if cand.size == 0:
                break
            if rng.random() < demand_bias:
                w = self.sym[np.ix_(cand, np.asarray(r))].sum(axis=1) + 1.0
                v = int(cand[rng.choice(cand.size, p=w / w.sum())])
            else:
                v = int(cand[rng.integers(cand.size)])
            r.append(v)
            seen.add(v)
        if len(r) < self.Lmin:
            return None
        return self._oriented(r)

    def new_route(self, others, demand_bias: float | None = None) -> tuple | None:
        """A fresh valid route; in random mode it starts on the covered network when there is one."""
        rng = self.rng
        bias = rng.random() if demand_bias is None else demand_bias
        for _ in range(20):
            if self.tc is not None:
                start = self.tc
            else:
                covered = sorted({v for r in others for v in r})
                if covered and rng.random() < 0.8:
                    start = covered[rng.integers(len(covered))]
                else:
                    start = int(self.linkable[rng.integers(self.linkable.size)])
            r = self.grow(start, bias)
            if r is not None:
                return r
        return None

    def repair(self, routes) -> Routes | None:
        """Make a route list feasible: fix length/validity, duplicates, detached routes."""
        rs = [tuple(r) for r in routes][: self.K]
        for _ in range(4 * self.K + 10):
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
                comps = self.components(rs)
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
        if self.rng.random() < 0.5:
            w = self.sym[np.ix_(cand, np.asarray(r))].sum(axis=1) + 1.0
            v = int(cand[self.rng.choice(cand.size, p=w / w.sum())])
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
        w = a.data * rng.uniform(0.5, 2.0, size=a.data.size)
        ok = ~(np.isin(a.row, list(keep)) | np.isin(a.col, list(keep)))
        # forbid the old interior so that the segment really changes
        interior = set(r[i + 1:j])
        if interior and rng.random() < 0.7:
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

    def mutate(self, routes: Routes) -> Routes | None:
        rs = list(routes)
        k = int(self.rng.integers(len(rs)))
        op = self.rng.choice(4, p=[0.3, 0.2, 0.25, 0.25])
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

    def crossover(self, a: Routes, b: Routes) -> Routes:
        pool = list(dict.fromkeys(a + b))
        pick = self.rng.choice(len(pool), size=min(self.K, len(pool)), replace=False)
        return tuple(pool[i] for i in sorted(pick))


def genetic_search(city: City, config: DesignConfig, seed: int) -> GAResult:
    """Run the genetic algorithm; see the module docstring."""
    cfg = config.resolved(city)
    ga = cfg.ga
    if ga.population < 2 or not 0 <= ga.elites < ga.population:
        raise TransitnetError("genetic: need population >= 2 and 0 <= elites < population")
    rng = np.random.default_rng(seed)
    space = _Space(city, cfg, rng)
    fit_seed = int(ga.fitness_seed_offset) + int(seed)
    cache: dict[frozenset, tuple[float, dict]] = {}
    t0 = time.perf_counter()
    state = {"evals": 0}

    def out_of_budget() -> bool:
        if ga.max_evaluations is not None and state["evals"] >= ga.max_evaluations:
            return True
        return time.perf_counter() - t0 >= ga.time_budget_s

    def fitness(routes: Routes) -> float:
        key = frozenset(routes)
        hit = cache.get(key)
        if hit is None:
            val, parts, _ = terminal_reward(city, [list(r) for r in routes], alpha=cfg.alpha,
                                            mode=cfg.sim_mode, seed=fit_seed, reward=cfg.reward,
                                            sim_config=cfg.sim_config)
            hit = (float(val), parts)
            cache[key] = hit
            state["evals"] += 1
        return hit[0]

    progress = None
    if cfg.progress:
        from rich.progress import BarColumn, Progress, TextColumn, TimeElapsedColumn

        progress = Progress(TextColumn("[bold]genetic[/] {task.description}"), BarColumn(),
                            TextColumn("{task.fields[info]}"), TimeElapsedColumn(), transient=True)
        total = float(ga.max_evaluations) if ga.max_evaluations is not None else ga.time_budget_s
        task = progress.add_task(f"α={cfg.alpha:g} {cfg.init} seed {seed}", total=total, info="")
        progress.start()

    def tick(best: float, gen: int):
        if progress is None:
            return
        done = (state["evals"] if ga.max_evaluations is not None
                else min(time.perf_counter() - t0, ga.time_budget_s))
        progress.update(task, completed=done,
                        info=f"gen {gen} · {state['evals']} sims · best R_final {best:.3f}")

    try:
        # ----- initial population: environment constructions, repaired ----------------------
        seeds: list[tuple[str, Routes]] = []
        sources = [("greedy_demand", make_choose_demand(city)),
                   ("greedy_shortest", make_choose_shortest(city)),
                   ("random_walk", choose_random)]
        for s_i in range(2):
            for name, choose in sources:
                try:
                    raw = construct(city, cfg, int(rng.integers(2**31)), choose)
                except TransitnetError:  # this rule cannot reach L_min here: no seed from it
                    continue
                fixed = space.repair(raw)
                if fixed is not None:
                    seeds.append((name, fixed))
        pop: list[Routes] = []
        seed_fitness: dict[str, float] = {}
        for name, r in seeds:
            if r not in pop:
                pop.append(r)
                f = fitness(r)
                seed_fitness[name] = max(seed_fitness.get(name, -np.inf), f)
        attempts = 0
        while len(pop) < ga.population and attempts < 50 * ga.population:
            attempts += 1
            raw = []
            for _ in range(space.K):
                nr = space.new_route(raw, demand_bias=float(rng.uniform(0.3, 1.0)))
                if nr is not None:
                    raw.append(nr)
            fixed = space.repair(raw)
            if fixed is not None and fixed not in pop:
                pop.append(fixed)
        if not pop:
            raise TransitnetError(f"genetic: could not build any feasible network on {city.name}")
        fits = []
        for r in pop:
            fits.append(fitness(r))
            tick(max(fits), 0)
        history = [(0, state["evals"], max(fits))]
        gen = 0
        best_r, best_f = pop[int(np.argmax(fits))], max(fits)

        def tournament() -> Routes:
            idx = rng.choice(len(pop), size=min(ga.tournament, len(pop)), replace=False)
            return pop[max(idx, key=lambda i: fits[i])]

        while not out_of_budget():
            gen += 1
            order = np.argsort(fits)[::-1]
            new_pop = [pop[i] for i in order[: ga.elites]]
            new_fits = [fits[i] for i in order[: ga.elites]]
            tries = 0
            while len(new_pop) < ga.population and tries < 20 * ga.population:
                tries += 1
                if out_of_budget():
                    break
                a = tournament()
                child = space.crossover(a, tournament()) if rng.random() < ga.crossover_rate else a
                if rng.random() < ga.mutation_rate:
                    while True:
                        m = space.mutate(child)
                        if m is not None:
                            child = m
                        if rng.random() < 0.5:
                            break
                if not space.acceptable(child):
                    child = space.repair(child)
                    if child is None:
                        continue
                if child in new_pop:
                    continue
                f = fitness(child)
                new_pop.append(child)
                new_fits.append(f)
                if f > best_f:
                    best_r, best_f = child, f
                tick(best_f, gen)
            pop, fits = new_pop, new_fits
            history.append((gen, state["evals"], best_f))
    finally:
        if progress is not None:
            progress.stop()
    return GAResult(routes=[tuple(r) for r in best_r], fitness=best_f,
                    parts=cache[frozenset(best_r)][1], evaluations=state["evals"],
                    generations=gen, elapsed_s=time.perf_counter() - t0, history=history,
                    seed_fitness=seed_fitness)


@register("genetic")
def genetic(city: City, config: DesignConfig, seed: int):
    from transitnet.network.routes import Route, RouteNetwork

    res = genetic_search(city, config, seed)
    return RouteNetwork(city, [Route(r, f"route {k + 1}") for k, r in enumerate(res.routes)])
