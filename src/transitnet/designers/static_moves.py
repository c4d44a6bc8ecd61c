"""The moves of the static-objective searches (issue 12): `StaticSpace`, the feasible route
sets of one instance.

A route is a `RoutePool` path or such a route changed by a move that keeps it simple and its
node count in bounds (a terminal step: extend by a neighbour not on the route while < L_max,
trim an end while > L_min; a detour, a shortcut, cut-and-extend; two routes' tail exchange).
Coverage and connectivity are restored by `StaticSpace.repair` (replace the route that covers
least on its own by a pool path through an uncovered node that touches the main network), so
every set a search scores is feasible.
"""

from __future__ import annotations

import numpy as np

from transitnet.data.city import City, DesignConstraints
from transitnet.designers.route_sets import Route, canon, components, road_path
from transitnet.designers.static_pool import RoutePool
from transitnet.network.static_eval import constraint_violations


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
            covered, label = components(self.city, out)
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
        a, b = road_path(self.city, r[i], w), road_path(self.city, w, r[j])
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
        seg = road_path(self.city, r[i], r[j])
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
