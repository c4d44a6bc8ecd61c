"""Search on the literature's static objective (Mandl/Mumford; issue 12).

Route construction that cannot strand a route below L_min: every route a search here builds is
a road **shortest path between two chosen terminals, extended by further shortest paths** until
it has L_min nodes, plus longer variants and, when L_min > 2, cheap walks of L_min nodes (the
`RoutePool`, computed once per run), or such a route changed by one terminal step that keeps the
count in bounds (extend by a neighbour not on the route while < L_max, trim an end while >
L_min). So a route is never grown node by node into a dead end: its length is known before it
is chosen. Coverage and connectivity are restored by `StaticSpace.repair` (replace the route
that covers least on its own by a pool path through an uncovered node that touches the main
network), and every candidate is scored by `StaticEvaluator`, whose `connected` flag rejects a
set that leaves a node unreachable. A route set that breaks a constraint is never returned.

`static_genetic` is the genetic designer on this objective: a memetic GA (tournament, Mumford's
route-set crossover + repair, and as mutation one *best-of-m route replacement* scored by the
incremental evaluator: the rest of the set fixed, m candidate routes for one route).
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass, field

import numpy as np

from transitnet.data.city import City, DesignConstraints
from transitnet.designers.base import DesignConfig, register
from transitnet.errors import TransitnetError
from transitnet.network.routes import Route as NetRoute
from transitnet.network.routes import RouteNetwork
from transitnet.network.static_eval import (StaticCost, StaticEvaluator, StaticObjective,
                                            constraint_violations)

Route = tuple  # node indices


def canon(r) -> Route:
    """One orientation per route (routes run both ways): the one with the smaller first node."""
    r = tuple(int(v) for v in r)
    return r if r[0] <= r[-1] else r[::-1]


class RoutePool:
    """The routes a search may use: for every terminal pair (a, b) the road shortest path
    (free-flow time) when it has L_min..L_max nodes; when it is shorter, that path extended at
    an end by the shortest path to a random further node (the new part must not touch the
    route, so it stays simple; cut at L_max) until it reaches L_min, given up after a few tries
    (no route below L_min is ever emitted); and one such extension of it to a random length up
    to L_max. When L_min > 2, also a few *cheap walks* of exactly L_min nodes from every node
    (each step to an unvisited neighbour ∝ 1/link time²; a walk that hits a dead end is
    dropped, not emitted short): the material of low-C_o sets. Seeded.

    `demand` is the demand a path serves without a transfer (Σ over its node pairs, both ways);
    `time_s` its one-way time. These weight the sampling (`weights(w)`).
    """

    def __init__(self, city: City, constraints: DesignConstraints, seed: int = 0,
                 extend_tries: int = 40, cheap_walks: int = 3):
        n = city.n_nodes
        self.n = n
        lo, hi = constraints.min_nodes, constraints.max_nodes
        self.lo, self.hi = lo, hi
        self.rng = np.random.default_rng(seed)
        self.pred = city._shortest[1]
        self.extend_tries = extend_tries
        self.neighbors = city.neighbors
        paths = []
        seen = set()

        def add(p):
            if p is not None and lo <= len(p) <= hi:
                q = canon(p)
                if q not in seen:
                    seen.add(q)
                    paths.append(q)

        for a in range(n):
            for b in range(a + 1, n):
                p = self.sp(a, b)
                if len(p) > hi or len(p) < 2:
                    continue
                add(self.extended(p, lo) if len(p) < lo else p)
                if len(p) < hi:  # and one longer variant: long routes serve more directly
                    add(self.extended(p, int(self.rng.integers(max(len(p), lo) + 1, hi + 1))))
        if lo > 2:  # cheap walks: what an operator-minded set is made of when L_min is large
            lt = city.link_time
            lid = city.link_id_matrix
            for a in range(n):
                for _ in range(cheap_walks):
                    add(self.cheap_walk(a, lo, lt, lid))
        if not paths:
            raise TransitnetError(f"{city.name}: no route of {lo}..{hi} nodes could be built "
                                  f"from shortest road paths; check the constraints")
        self.paths: list[Route] = paths
        self.mask = np.zeros((len(paths), n), dtype=bool)
        d = np.asarray(city.demand, dtype=float)
        self.demand = np.zeros(len(paths))
        self.time_s = np.zeros(len(paths))
        lt = city.link_time
        lid = city.link_id_matrix
        for i, p in enumerate(paths):
            a = np.asarray(p)
            self.mask[i, a] = True
            self.demand[i] = d[np.ix_(a, a)].sum()
            self.time_s[i] = lt[lid[a[:-1], a[1:]]].sum()
        self.ends = np.array([(p[0], p[-1]) for p in paths], dtype=np.int64)
        self.index = {p: i for i, p in enumerate(paths)}

    def __len__(self) -> int:
        return len(self.paths)

    def sp(self, i: int, j: int) -> list[int]:
        """The road shortest path i .. j (inclusive); [] if none."""
        if i == j:
            return [i]
        if self.pred[i, j] < 0:
            return []
        out = [j]
        while out[-1] != i:
            out.append(int(self.pred[i, out[-1]]))
        return out[::-1]

    def cheap_walk(self, start: int, length: int, lt, lid) -> list[int] | None:
        """A simple walk of `length` nodes from `start`, each step to an unvisited neighbour
        drawn ∝ 1/link time² (mostly the cheapest); None at a dead end (never emitted short)."""
        p = [start]
        on = {start}
        while len(p) < length:
            nb = [int(v) for v in self.neighbors[p[-1]] if int(v) not in on]
            if not nb:
                return None
            w = 1.0 / np.array([lt[lid[p[-1], v]] for v in nb]) ** 2
            v = nb[int(self.rng.choice(len(nb), p=w / w.sum()))]
            p.append(v)
            on.add(v)
        return p

    def extended(self, p, target: int, rng=None) -> list[int] | None:
        """`p` extended at its ends by shortest paths to random nodes (each new part must not
        touch the route: it stays simple; cut at L_max) until it has `target` nodes; None when
        `extend_tries` tries do not get it to L_min (a route is never left short)."""
        rng = rng or self.rng
        p = list(p)
        for _ in range(self.extend_tries):
            if len(p) >= target:
                break
            front = rng.random() < 0.5
            seg = self.sp(p[0] if front else p[-1], int(rng.integers(self.n)))[1:]
            if not seg or any(v in p for v in seg):
                continue
            seg = seg[:min(self.hi, target) - len(p)]
            p = seg[::-1] + p if front else p + seg
        return p if self.lo <= len(p) <= self.hi else None

    def weights(self, w: float) -> np.ndarray:
        """Sampling weights: w·(share of direct demand) + (1 − w)·(share of 1/time²)."""
        dem = self.demand / self.demand.sum() if self.demand.sum() > 0 else 0.0
        short = 1.0 / np.maximum(self.time_s, 1e-9) ** 2
        short = short / short.sum()
        p = w * dem + (1.0 - w) * short + 1e-12
        return p / p.sum()


class StaticSpace:
    """Feasible route sets of one instance: sampling, repair, crossover and route variants."""

    def __init__(self, city: City, constraints: DesignConstraints, weight: float,
                 rng: np.random.Generator, pool: RoutePool | None = None,
                 rich_moves: bool = True):
        self.city = city
        self.cons = constraints
        self.K = constraints.n_routes
        self.lo, self.hi = constraints.min_nodes, constraints.max_nodes
        self.n = city.n_nodes
        self.rng = rng
        self.pool = pool or RoutePool(city, constraints, seed=int(rng.integers(2**31)))
        self.p_bias = self.pool.weights(weight)
        self.neighbors = city.neighbors
        self.rich_moves = rich_moves

    # ----- sampling ---------------------------------------------------------------------------
    def pool_route(self, among=None, biased: bool = True) -> Route:
        rng = self.rng
        if among is None:
            if biased:
                return self.pool.paths[int(rng.choice(len(self.pool), p=self.p_bias))]
            return self.pool.paths[int(rng.integers(len(self.pool)))]
        among = np.asarray(among)
        if biased:
            p = self.p_bias[among]
            return self.pool.paths[int(among[rng.choice(len(among), p=p / p.sum())])]
        return self.pool.paths[int(among[rng.integers(len(among))])]

    def random_set(self, max_rounds: int = 400) -> list[Route] | None:
        """K pool paths (half by the objective's bias, half uniform), then repaired."""
        biased = self.rng.random() < 0.5
        return self.repair([self.pool_route(biased=biased) for _ in range(self.K)], max_rounds)

    def tree_set(self) -> list[Route] | None:
        """K routes that together run exactly the road network's minimum spanning tree (by
        link time), or None when the bounds do not allow it: the tree's links paired up at
        every node in a random order give edge-disjoint paths (a tree has no cycle, so the
        pairing cannot close one); paths longer than L_max are cut, and while there are fewer
        than K the longest is split at an inner node (the parts share it, no link is added).
        Its C_o is the tree's total time, which is the operator lower bound wherever a
        connected set covering every node cannot do better (Mandl 63, Mumford0 94)."""
        from scipy.sparse.csgraph import minimum_spanning_tree

        rng = self.rng
        T = minimum_spanning_tree(self.city.adjacency).tocoo()
        edges = [(int(a), int(b)) for a, b in zip(T.row, T.col)]
        if len(edges) != self.n - 1:
            return None
        inc: dict[int, list[int]] = {}
        for k, (a, b) in enumerate(edges):
            inc.setdefault(a, []).append(k)
            inc.setdefault(b, []).append(k)
        partner: dict[tuple[int, int], int] = {}  # (node, edge) -> the edge it continues on
        for v, ks in inc.items():
            ks = [ks[i] for i in rng.permutation(len(ks))]
            for x, y in zip(ks[0::2], ks[1::2]):
                partner[(v, x)], partner[(v, y)] = y, x
        used = [False] * len(edges)
        paths = []
        for v, ks in inc.items():
            for k in ks:
                if used[k] or (v, k) in partner:
                    continue
                p, u = [v], v
                while k is not None:  # walk from an end of the path
                    used[k] = True
                    a, b = edges[k]
                    u = b if u == a else a
                    p.append(u)
                    k = partner.get((u, k))
                paths.append(p)
        out = []
        for p in paths:  # cut at L_max (the parts share a node)
            while len(p) > self.hi:
                out.append(p[:self.hi])
                p = p[self.hi - 1:]
            out.append(p)
        while len(out) < self.K:
            j = max(range(len(out)), key=lambda i: len(out[i]))
            p = out[j]
            if len(p) < 3:
                return None
            cut = int(rng.integers(1, len(p) - 1))
            out[j:j + 1] = [p[:cut + 1], p[cut:]]
        routes = [canon(p) for p in out]
        if len(routes) != self.K or len(set(routes)) != self.K \
                or any(not self.lo <= len(r) <= self.hi for r in routes):
            return None
        return routes if self.feasible(routes) else None

    # ----- feasibility ------------------------------------------------------------------------
    def components(self, routes) -> tuple[np.ndarray, np.ndarray]:
        """(covered mask, component label per node; −1 = uncovered) of the route graph."""
        parent = np.arange(self.n)

        def find(x):
            while parent[x] != x:
                parent[x] = parent[parent[x]]
                x = parent[x]
            return x

        covered = np.zeros(self.n, dtype=bool)
        for r in routes:
            covered[list(r)] = True
            f = find(r[0])
            for v in r[1:]:
                g = find(v)
                if g != f:
                    parent[g] = f
        label = np.array([find(v) if covered[v] else -1 for v in range(self.n)])
        return covered, label

    def feasible(self, routes) -> bool:
        return not constraint_violations(self.city, routes, self.cons)

    def repair(self, routes, max_rounds: int = 400) -> list[Route] | None:
        """Make `routes` a feasible set (K distinct routes, all nodes, one network), changing
        as few routes as it can; None if `max_rounds` replacements do not get there."""
        rng = self.rng
        out: list[Route] = []
        for r in routes:
            r = canon(r)
            if r not in out and self.lo <= len(r) <= self.hi:
                out.append(r)
        out = out[:self.K]
        for _ in range(max_rounds):
            covered, label = self.components(out)
            comps = np.unique(label[label >= 0])
            if len(out) == self.K and covered.all() and len(comps) == 1:
                return out
            if len(comps):
                sizes = [(label == c).sum() for c in comps]
                main = label == comps[int(np.argmax(sizes))]
            else:
                main = np.zeros(self.n, dtype=bool)
            if not covered.all():
                u = int(rng.choice(np.flatnonzero(~covered)))
            elif len(comps) > 1:  # a node of a part other than the main one
                u = int(rng.choice(np.flatnonzero(~main)))
            else:  # feasible but short of K routes: one more through any node
                u = int(rng.integers(self.n))
            has_u = np.flatnonzero(self.pool.mask[:, u])
            if main.any():
                touch = has_u[self.pool.mask[np.ix_(has_u, np.flatnonzero(main))].any(axis=1)]
                if len(touch):
                    has_u = touch
            if not len(has_u):
                return None
            # of a few pool paths through u (touching the main part), the one covering most
            # uncovered nodes
            tries = [self.pool_route(has_u, biased=rng.random() < 0.7) for _ in range(6)]
            tries = [t for t in tries if t not in out]
            if not tries:
                continue
            gain = np.array([(~covered[list(t)]).sum() for t in tries])
            new = tries[int(rng.choice(np.flatnonzero(gain == gain.max())))]
            if len(out) < self.K:
                out.append(new)
                continue
            # drop the route that covers fewest nodes on its own, the new one counted (random
            # among ties)
            count = np.zeros(self.n, dtype=np.int64)
            for r in out + [new]:
                count[list(r)] += 1
            unique = np.array([(count[list(r)] == 1).sum() for r in out])
            j = int(rng.choice(np.flatnonzero(unique == unique.min())))
            out[j] = new
        return None

    # ----- variation --------------------------------------------------------------------------
    def crossover(self, a, b) -> list[Route] | None:
        """Mumford (2013): start from a random route of one parent, then alternately take from
        the other parent the unused route with the largest share of not yet covered nodes."""
        rng = self.rng
        parents = [list(a), list(b)]
        first = int(rng.integers(2))
        child = [parents[first][int(rng.integers(len(parents[first])))]]
        covered = np.zeros(self.n, dtype=bool)
        covered[list(child[0])] = True
        turn = 1 - first
        while len(child) < self.K:
            cand = [r for r in parents[turn] if r not in child]
            if not cand:
                turn = 1 - turn
                cand = [r for r in parents[turn] if r not in child]
                if not cand:
                    break
            share = np.array([(~covered[list(r)]).sum() / len(r) for r in cand])
            best = np.flatnonzero(share == share.max())
            r = cand[int(rng.choice(best))]
            child.append(r)
            covered[list(r)] = True
            turn = 1 - turn
        return self.repair(child)

    def terminal_step(self, r: Route) -> Route | None:
        """Extend an end by a neighbour not on the route (while < L_max) or trim an end (while >
        L_min): the route stays a simple path with a length in bounds."""
        rng = self.rng
        r = list(r)
        moves = []
        if len(r) < self.hi:
            on = set(r)
            for end in (0, -1):
                for v in self.neighbors[r[end]]:
                    if int(v) not in on:
                        moves.append(("extend", end, int(v)))
        if len(r) > self.lo:
            moves += [("trim", 0, -1), ("trim", -1, -1)]
        if not moves:
            return None
        kind, end, v = moves[int(rng.integers(len(moves)))]
        if kind == "extend":
            r = [v] + r if end == 0 else r + [v]
        else:
            r = r[1:] if end == 0 else r[:-1]
        return canon(r)

    def _path_ok(self, p) -> Route | None:
        """`p` as a route if it is a simple path with L_min..L_max nodes, else None."""
        if self.lo <= len(p) <= self.hi and len(set(p)) == len(p):
            return canon(p)
        return None

    def detour(self, r: Route) -> Route | None:
        """The part of the route between two of its nodes r[i], r[j] replaced by the shortest
        paths r[i] → w → r[j] through a node w off the route (half the time a neighbour of r[i]
        or r[j]; the new part must not touch the rest of the route): lengthens a route in its
        middle, where terminal steps cannot."""
        rng = self.rng
        r = list(r)
        if len(r) < 2:
            return None
        off = np.setdiff1d(np.arange(self.n), r)
        if not len(off):
            return None
        i = int(rng.integers(len(r) - 1))
        j = int(rng.integers(i + 1, min(i + 4, len(r))))
        near = [int(v) for u in (r[i], r[j]) for v in self.neighbors[u] if int(v) not in r]
        if near and rng.random() < 0.5:  # half the time a neighbour: a short detour
            w = near[int(rng.integers(len(near)))]
        else:
            w = int(off[rng.integers(len(off))])
        a, b = self.pool.sp(r[i], w), self.pool.sp(w, r[j])
        if not a or not b:
            return None
        return self._path_ok(r[:i] + a + b[1:] + r[j + 1:])

    def shortcut(self, r: Route) -> Route | None:
        """The part between r[i] and r[j] (j ≥ i + 2) replaced by the shortest path r[i] → r[j]
        when that has fewer nodes (a node removal when r[i], r[j] are adjacent)."""
        rng = self.rng
        r = list(r)
        if len(r) < 3 or len(r) <= self.lo:
            return None
        i = int(rng.integers(len(r) - 2))
        j = int(rng.integers(i + 2, min(i + 5, len(r))))
        seg = self.pool.sp(r[i], r[j])
        if not seg or len(seg) >= j - i + 1:
            return None
        return self._path_ok(r[:i] + seg + r[j + 1:])

    def cut_and_extend(self, r: Route) -> Route | None:
        """Keep one end part of the route (≥ 2 nodes), extend it by shortest paths to random
        nodes to a random length in bounds (`RoutePool.extended`): re-aims a route's far end."""
        rng = self.rng
        r = list(r)
        if len(r) < 3:
            return None
        cut = int(rng.integers(2, len(r)))
        part = r[:cut] if rng.random() < 0.5 else r[-cut:]
        t = int(rng.integers(max(self.lo, len(part) + 1), self.hi + 1)) \
            if len(part) < self.hi else self.hi
        c = self.pool.extended(part, t, rng)
        return canon(c) if c is not None else None

    def tail_exchange(self, routes) -> tuple[int, int, Route, Route] | None:
        """Two routes that share a node v swap the parts after v (a₁ v a₂, b₁ v b₂ → a₁ v b₂,
        b₁ v a₂), both kept simple and in bounds: a two-route move none of the one-route moves
        can make. Returns (k_a, k_b, new a, new b), or None when a few draws find none."""
        rng = self.rng
        K = len(routes)
        for _ in range(8):
            ka, kb = (int(x) for x in rng.choice(K, size=2, replace=False))
            a, b = list(routes[ka]), list(routes[kb])
            shared = list(set(a) & set(b))
            if not shared:
                continue
            v = shared[int(rng.integers(len(shared)))]
            if rng.random() < 0.5:
                b = b[::-1]
            i, j = a.index(v), b.index(v)
            na, nb = self._path_ok(a[:i] + b[j:]), self._path_ok(b[:j] + a[i:])
            if na is None or nb is None or {na, nb} == {canon(a), canon(b)}:
                continue
            others = set(routes) - {routes[ka], routes[kb]}
            if na == nb or na in others or nb in others:
                continue
            return ka, kb, na, nb
        return None

    def replacement_candidates(self, routes, k: int, m: int) -> list[Route]:
        """m distinct candidate routes for slot k: terminal steps of route k (one or two),
        pool paths sharing a terminal with it, pool paths by the objective's bias, uniform."""
        rng = self.rng
        r = routes[k]
        others = set(routes[:k]) | set(routes[k + 1:])
        out: list[Route] = []
        share = np.flatnonzero((self.pool.ends == r[0]).any(axis=1)
                               | (self.pool.ends == r[-1]).any(axis=1))
        for _ in range(4 * m):
            if len(out) >= m:
                break
            u = rng.random()
            if u < 0.2:
                c = self.terminal_step(r)
                if c is not None and rng.random() < 0.4:
                    c = self.terminal_step(c)
            elif u < 0.3 and self.rich_moves:
                c = self.detour(r)
            elif u < 0.35 and self.rich_moves:
                c = self.shortcut(r)
            elif u < 0.42 and self.rich_moves:
                c = self.cut_and_extend(r)
            elif u < 0.5 and len(r) < self.hi:  # extend by a shortest path to a random node
                t = int(rng.integers(len(r) + 1, self.hi + 1))
                c = self.pool.extended(r, t, rng)
                c = canon(c) if c is not None else None
            elif u < 0.6 and len(share):
                c = self.pool_route(share, biased=rng.random() < 0.5)
            elif u < 0.85:
                c = self.pool_route(biased=True)
            else:
                c = self.pool_route(biased=False)
            if c is not None and c != r and c not in others and c not in out:
                out.append(c)
        return out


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


def budget_spent(cfg: StaticSearchConfig, elapsed_s: float, evaluations: int,
                 share: float = 1.0) -> bool:
    """Whether `share` of the configured budget (seconds and/or evaluations) is used up."""
    return ((cfg.time_budget_s is not None and elapsed_s >= share * cfg.time_budget_s)
            or (cfg.max_evaluations is not None
                and evaluations >= share * cfg.max_evaluations))


class Budget:
    def __init__(self, cfg: StaticSearchConfig, ev: StaticEvaluator):
        self.cfg, self.ev = cfg, ev
        self.t0 = time.perf_counter()
        self.e0 = ev.evaluations

    @property
    def elapsed_s(self) -> float:
        return time.perf_counter() - self.t0

    @property
    def evaluations(self) -> int:
        return self.ev.evaluations - self.e0

    def exhausted(self) -> bool:
        return budget_spent(self.cfg, self.elapsed_s, self.evaluations)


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
    budget = Budget(cfg, ev)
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
