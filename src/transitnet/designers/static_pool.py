"""The route pool of the static-objective searches (issue 12): every route they start from.

Route construction that cannot strand a route below L_min: a pool route is a road **shortest
path between two chosen terminals, extended by further shortest paths** until it has L_min
nodes, plus longer variants and, when L_min > 2, cheap walks of L_min nodes, all computed once
per run. So a route is never grown node by node into a dead end: its length is known before it
is chosen.
"""

from __future__ import annotations

import numpy as np

from transitnet.data.city import City, DesignConstraints
from transitnet.designers.route_sets import Route, canon, road_path
from transitnet.errors import TransitnetError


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
        self.city = city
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
                p = road_path(self.city, a, b)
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
            seg = road_path(self.city, p[0] if front else p[-1], int(rng.integers(self.n)))[1:]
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

