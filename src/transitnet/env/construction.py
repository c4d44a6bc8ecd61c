"""Sequential route construction (paper §3.2, docs/model.md §15.1): the rules every designer shares.

A network of K routes is built one route at a time. Route k starts at the transit centre
(`init="transit_center"`) or at a node drawn uniformly at random (`init="random"`, seeded); each
move appends one *admissible* node, i.e. an unvisited road neighbour of the frontier (the node
added last). A route ends when it has `max_nodes` nodes, or automatically when the frontier has
no admissible neighbour left (no move is needed for that).

Dead starts. A route whose first node has no road link could never reach the 2 nodes a route
needs. Because a route starts with only its first node visited, every neighbour of that node is
admissible, so this happens exactly when the start node has degree 0 (possible only in a city
loaded with disconnected graphs allowed). We handle it up front: `random` starts draw uniformly
from the nodes with at least one link, and a transit centre with no link is rejected when the
builder is created (a clear `TransitnetError`). Hence every route has 2..max_nodes nodes and
every episode yields K valid routes.

Routes shorter than L_min. A city may require more than 2 nodes per route (`min_nodes`; the
Mumford instances ask for 10..12). The paper's construction still ends a route at a dead end,
however short: the builder does not look ahead. `RouteBuilder.min_nodes` holds L_min and
`short_of_min(route)` tells whether a finished route falls below it; the environment reports this
in `info` (`below_min_nodes`) and leaves the episode as the paper defines it. The designers, which
must deliver valid networks, use `build_with_policy`, which builds a route that dead-ended short
of L_min again (`redo_route`: a new start drawn for `init="random"`, the same start otherwise; the
policy's own random draws differ) and raises a clear `TransitnetError` when `max_tries`
consecutive attempts all dead-end short (e.g. a deterministic greedy rule from the transit
centre). With L_min = 2 nothing changes: a route always reaches 2 nodes.

Mask rules (`mask_rule`). `"paper"` (the default) is the paper's mask: every unvisited
neighbour of the frontier. `"fresh_first"` narrows it, softly: while the frontier has unvisited
neighbours that lie on no finished route, only those are admissible; when it has none, every
unvisited neighbour is (so a route never ends earlier than under `"paper"`, and routes still meet
where they must, e.g. around a transit centre). It encodes one piece of domain knowledge — a new
route should first reach demand no route serves yet (what Ψ rewards and ω punishes) — that PPO
finds only slowly at 16 routes x 14 nodes (docs/model.md §15.5). It changes the design space the
policy searches, not the rules a network is judged by: every network it builds is a valid network
under the paper's rules.

`RouteBuilder` is shared by the Gymnasium environment and the heuristic designers, so both run
under exactly the same constraints.
"""

from __future__ import annotations

import copy

import numpy as np

from transitnet.data.city import City
from transitnet.errors import TransitnetError

INITS = ("transit_center", "random")
MASK_RULES = ("paper", "fresh_first")


class InvalidActionError(TransitnetError, ValueError):
    """An action outside the current action mask (or a move after the episode ended)."""


class RouteBuilder:
    """Grows K routes node by node under the paper's construction rules.

    Attributes after `reset`: `routes` (completed routes, tuples of node indices), `current`
    (list of the route under construction; empty once all K routes are done), `done`.
    """

    def __init__(self, city: City, *, n_routes: int | None = None, max_nodes: int | None = None,
                 init: str = "transit_center", min_nodes: int | None = None,
                 mask_rule: str = "paper"):
        if init not in INITS:
            raise TransitnetError(f"unknown init {init!r}; choose one of {', '.join(INITS)}")
        if mask_rule not in MASK_RULES:
            raise TransitnetError(f"unknown mask rule {mask_rule!r}; choose one of "
                                  f"{', '.join(MASK_RULES)}")
        n_routes = city.constraints.n_routes if n_routes is None else int(n_routes)
        max_nodes = city.constraints.max_nodes if max_nodes is None else int(max_nodes)
        if n_routes < 1:
            raise TransitnetError(f"n_routes must be at least 1, got {n_routes}")
        if int(max_nodes) < 2:
            raise TransitnetError(f"max_nodes (L_max) must be at least 2, got {max_nodes}")
        min_nodes = city.constraints.min_nodes if min_nodes is None else int(min_nodes)
        if min_nodes > int(max_nodes):
            raise TransitnetError(f"min_nodes (L_min) {min_nodes} exceeds max_nodes (L_max) "
                                  f"{max_nodes}")
        self.city = city
        self.n_routes = n_routes
        self.max_nodes = int(max_nodes)
        self.min_nodes = max(2, int(min_nodes))
        self.init = init
        self.mask_rule = mask_rule
        self._neighbors = city.neighbors
        self._start_pool = np.flatnonzero(np.asarray(city.degree) > 0)
        if self._start_pool.size == 0:
            raise TransitnetError(f"{city.name}: the road graph has no links; no route can be built")
        if init == "transit_center":
            tc = city.transit_center
            if tc is None:
                raise TransitnetError(f"{city.name} has no transit centre; use init='random'")
            if city.degree[tc] == 0:
                raise TransitnetError(
                    f"{city.name}: transit centre {city.node_ids[tc]} has no road link, so a "
                    f"route starting there would have 1 node (dead start); use init='random'")
        self._visited = np.zeros(city.n_nodes, dtype=bool)
        self._served = np.zeros(city.n_nodes, dtype=bool)  # on a finished route
        self.routes: list[tuple[int, ...]] = []
        self.current: list[int] = []
        self.done = True
        self._rng = np.random.default_rng(0)

    def clone(self, rng: np.random.Generator) -> "RouteBuilder":
        """An independent copy of the construction so far, drawing its next random starts from
        `rng` (the city and its neighbour lists are shared)."""
        new = copy.copy(self)
        new._visited, new._served = self._visited.copy(), self._served.copy()
        new.routes, new.current = list(self.routes), list(self.current)
        new._rng = rng
        return new

    # ----- episode ---------------------------------------------------------------------------
    def reset(self, rng: np.random.Generator, routes=()) -> int:
        """Start a new network — with `routes` (node sequences, fewer than K) already built,
        to complete a partial network — and return the next route's start node."""
        self._rng = rng
        self.routes = [tuple(int(v) for v in r) for r in routes]
        if len(self.routes) >= self.n_routes:
            raise TransitnetError(f"a partial network has fewer than the {self.n_routes} "
                                  f"routes to build; got {len(self.routes)}")
        self._served[:] = False
        for r in self.routes:
            self._served[list(r)] = True
        self.done = False
        return self._start_route()

    def _start_route(self) -> int:
        if self.init == "transit_center":
            s = int(self.city.transit_center)
        else:
            s = int(self._start_pool[self._rng.integers(self._start_pool.size)])
        self._visited[:] = False
        self._visited[s] = True
        self.current = [s]
        return s

    def short_of_min(self, route) -> bool:
        """Whether a finished route has fewer than L_min (`min_nodes`) nodes."""
        return len(route) < self.min_nodes

    def redo_route(self) -> int:
        """Discard the route that ended last and start it again; returns its new start node.

        Any route already started after it is discarded too (the construction is sequential).
        """
        if not self.routes:
            raise TransitnetError("redo_route: no finished route to build again")
        self.routes.pop()
        self._served[:] = False
        for r in self.routes:
            self._served[list(r)] = True
        self.done = False
        return self._start_route()

    @property
    def frontier(self) -> int | None:
        return self.current[-1] if self.current else None

    def candidates(self) -> np.ndarray:
        """Admissible next nodes C_t (sorted node indices); empty when the episode is done."""
        if self.done or not self.current:
            return np.zeros(0, dtype=np.int64)
        nb = self._neighbors[self.current[-1]]
        nb = nb[~self._visited[nb]]
        if self.mask_rule == "fresh_first":
            fresh = nb[~self._served[nb]]
            if fresh.size:
                return fresh
        return nb

    def mask(self) -> np.ndarray:
        """(n,) bool action mask m_t."""
        m = np.zeros(self.city.n_nodes, dtype=bool)
        m[self.candidates()] = True
        return m

    def add(self, node: int) -> tuple[bool, tuple[int, ...] | None, int | None]:
        """Append `node` to the current route.

        Returns (route_ended, finished_route or None, start node of the next route or None).
        Raises InvalidActionError for a node outside the mask.
        """
        if self.done:
            raise InvalidActionError("the episode is over (all routes are built); call reset()")
        v = int(node)
        cand = self.candidates()
        if v not in cand:
            n = self.city.n_nodes
            what = (f"node index {v} (id {self.city.node_ids[v]})" if 0 <= v < n
                    else f"node index {v} (the city has {n} nodes)")
            raise InvalidActionError(
                f"invalid action: {what} is not an admissible next node of route "
                f"{len(self.routes) + 1}; admissible: {[int(c) for c in cand]}")
        self.current.append(v)
        self._visited[v] = True
        if len(self.current) < self.max_nodes and self.candidates().size > 0:
            return False, None, None
        finished = tuple(self.current)
        self.routes.append(finished)
        self._served[list(finished)] = True
        if len(self.routes) >= self.n_routes:
            self.done = True
            self.current = []
            return True, finished, None
        return True, finished, self._start_route()


def build_with_policy(builder: RouteBuilder, rng: np.random.Generator, choose, *,
                      max_tries: int = 200) -> list[tuple[int, ...]]:
    """Run a whole construction with `choose(builder, candidates, rng) -> node`; returns K routes.

    Every route has at least `builder.min_nodes` nodes: a route that dead-ends short of it is
    built again (`redo_route`); after `max_tries` short attempts in a row a `TransitnetError`
    says which route could not reach L_min.
    """
    builder.reset(rng)
    fails = 0
    while not builder.done:
        ended, finished, _ = builder.add(choose(builder, builder.candidates(), rng))
        if not ended:
            continue
        if not builder.short_of_min(finished):
            fails = 0
            continue
        fails += 1
        if fails >= max_tries:
            c = builder.city
            raise TransitnetError(
                f"{c.name}: route {len(builder.routes)} dead-ended short of L_min = "
                f"{builder.min_nodes} nodes in {max_tries} attempts in a row (last: "
                f"{len(finished)} nodes from {c.node_ids[finished[0]]}, init {builder.init}); "
                f"lower min_nodes" + (" or use init='random'" if builder.init == "transit_center"
                                      else ""))
        builder.redo_route()
    return list(builder.routes)
