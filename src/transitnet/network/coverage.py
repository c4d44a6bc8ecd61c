"""Coverage potential Ψ and overlap ω (docs/model.md §4), batch and incremental.

The design environment grows a route one node at a time and needs Ψ and ω after every step, so
the trackers keep just enough state to update in O(n) (Ψ) and O(1) (ω) per node instead of
recomputing components and edge counts from scratch.

Routes with non-stop positions (an existing route's gap nodes, docs/model.md §2): Ψ is about where a
passenger can get on, get off and transfer, so its components join each route's consecutive
*stops* and cover only stop nodes (a node a bus merely drives through neither covers demand nor
links two routes). ω is about the roads shared, so it counts every link the buses drive (the
whole walk). Designed routes stop everywhere, where the two readings agree.
"""

from __future__ import annotations

import numpy as np
from scipy import sparse
from scipy.sparse import csgraph

from transitnet.data.city import City
from transitnet.errors import RouteError
from transitnet.network.routes import as_node_lists, as_stop_lists


def _offdiag_demand(city: City) -> np.ndarray:
    # a private copy: the trackers keep it; the zero diagonal is City's promise
    return np.array(city.demand, dtype=float)


def transit_components(city: City, routes) -> np.ndarray:
    """(n,) component label of each node in the transit network; -1 for uncovered nodes.

    Routes sharing a stop are one component (a passenger can transfer there); a node a route
    only drives through is neither covered by it nor a transfer point.
    """
    n = city.n_nodes
    lists = [r for r in as_stop_lists(routes) if len(r) > 0]
    if not lists:
        return np.full(n, -1, dtype=np.int64)
    stops = np.concatenate([np.asarray(r, dtype=np.int64) for r in lists])
    within = np.ones(len(stops) - 1, dtype=bool)  # consecutive stops of one route
    within[np.cumsum([len(r) for r in lists])[:-1] - 1] = False
    a, b = stops[:-1][within], stops[1:][within]
    # the CSR arrays built directly (a COO matrix's conversion cost more than the search on
    # Mandl-sized cities, where the static searches call this per candidate)
    indptr = np.zeros(n + 1, dtype=np.int64)
    np.cumsum(np.bincount(a, minlength=n), out=indptr[1:])
    g = sparse.csr_matrix((np.ones(len(a)), b[np.argsort(a, kind="stable")], indptr),
                          shape=(n, n))
    _, labels = csgraph.connected_components(g, directed=False)
    covered = np.zeros(n, dtype=bool)
    covered[stops] = True
    return np.where(covered, labels, -1).astype(np.int64)


def coverage_potential(city: City, routes) -> float:
    """Ψ: share of Σ_{i≠j} D_ij whose origin and destination share a transit component."""
    d = _offdiag_demand(city)
    total = d.sum()
    if total <= 0:
        return 0.0
    lab = transit_components(city, routes)
    same = (lab[:, None] == lab[None, :]) & (lab[:, None] >= 0)
    return float(d[same].sum() / total)


def overlap(city: City, routes) -> float:
    """ω: mean over covered links of (c_e − 1)/(K_eff − 1); 0 when fewer than 2 routes have a link."""
    mat = city.link_id_matrix
    cnt = np.zeros(city.n_links, dtype=np.int64)
    k_eff = 0
    for r in as_node_lists(routes):
        if len(r) < 2:
            continue
        a = np.asarray(r, dtype=np.int64)
        links = mat[a[:-1], a[1:]]
        if (links < 0).any():
            raise RouteError("overlap: a route has consecutive nodes without a road link")
        cnt[np.unique(links)] += 1
        k_eff += 1
    return _omega(int(cnt.sum()), int((cnt > 0).sum()), k_eff)


def _omega(s: int, e: int, k_eff: int) -> float:
    """ω from S = Σ c_e, E = covered links, K_eff; the same formula batch and incremental."""
    if k_eff < 2 or e == 0:
        return 0.0
    return float((s - e) / (e * (k_eff - 1)))


class _GrowingRoutes:
    """Shared by the trackers: a whole route is its start plus one extension per node."""

    def add_route(self, nodes) -> None:
        nodes = list(nodes)
        if not nodes:
            return
        self.start_route(nodes[0])
        for v in nodes[1:]:
            self.extend(v)
        self.end_route()


class CoverageTracker(_GrowingRoutes):
    """Ψ while routes grow node by node.

    State per transit component c: row sums R_c = Σ_{i∈c} D_i·, column sums C_c = Σ_{j∈c} D_·j
    and the internal demand W_c. Adding an uncovered node v to c adds R_c[v] + C_c[v];
    merging c and c' adds R_c[c'] + R_c'[c]. Each step costs O(n).
    """

    def __init__(self, city: City, routes=None):
        self.city = city
        self._d = _offdiag_demand(city)
        self._total = float(self._d.sum())
        n = city.n_nodes
        self._label = np.full(n, -1, dtype=np.int64)  # component id per node
        self._rows: dict[int, np.ndarray] = {}
        self._cols: dict[int, np.ndarray] = {}
        self._internal: dict[int, float] = {}
        self._next = 0
        self._current: int | None = None  # component of the route being built
        self._frontier: int | None = None
        if routes is not None:
            for r in as_node_lists(routes):
                self.add_route(r)

    def copy(self) -> "CoverageTracker":
        new = object.__new__(CoverageTracker)
        new.city, new._d, new._total = self.city, self._d, self._total
        new._label = self._label.copy()
        new._rows = {k: v.copy() for k, v in self._rows.items()}
        new._cols = {k: v.copy() for k, v in self._cols.items()}
        new._internal = dict(self._internal)
        new._next, new._current, new._frontier = self._next, self._current, self._frontier
        return new

    # ----- updates ---------------------------------------------------------------------------
    def _component_of(self, v: int) -> int:
        c = int(self._label[v])
        if c >= 0:
            return c
        c = self._next
        self._next += 1
        self._label[v] = c
        self._rows[c] = self._d[v].copy()
        self._cols[c] = self._d[:, v].copy()
        self._internal[c] = 0.0
        return c

    def start_route(self, node: int) -> None:
        self._current = self._component_of(int(node))
        self._frontier = int(node)

    def extend(self, node: int) -> None:
        if self._current is None:
            raise RouteError("extend() before start_route()")
        v = int(node)
        if not self.city.are_adjacent(self._frontier, v):
            raise RouteError(f"node {self.city.node_ids[v]} is not adjacent to "
                             f"{self.city.node_ids[self._frontier]}")
        self._frontier = v
        c = self._current
        cv = int(self._label[v])
        if cv == c:
            return
        rows, cols = self._rows[c], self._cols[c]
        if cv < 0:
            self._internal[c] += rows[v] + cols[v]
            self._label[v] = c
            rows += self._d[v]
            cols += self._d[:, v]
            return
        members = np.flatnonzero(self._label == cv)
        self._internal[c] += (self._internal.pop(cv) + rows[members].sum()
                              + cols[members].sum())
        rows += self._rows.pop(cv)
        cols += self._cols.pop(cv)
        self._label[members] = c

    def end_route(self) -> None:
        self._current = None
        self._frontier = None

    @property
    def value(self) -> float:
        if self._total <= 0:
            return 0.0
        return float(sum(self._internal.values()) / self._total)

    @property
    def labels(self) -> np.ndarray:
        """Current component id per node (-1 uncovered); ids are not canonical."""
        return self._label.copy()


class OverlapTracker(_GrowingRoutes):
    """ω while routes grow node by node: keeps S = Σ c_e, E = #covered links and K_eff (O(1))."""

    def __init__(self, city: City, routes=None):
        self.city = city
        self._count = np.zeros(city.n_links, dtype=np.int64)
        self._s = 0
        self._e = 0
        self._k_eff = 0
        self._cur_links: set[int] | None = None
        self._frontier: int | None = None
        if routes is not None:
            for r in as_node_lists(routes):
                self.add_route(r)

    def copy(self) -> "OverlapTracker":
        new = object.__new__(OverlapTracker)
        new.city = self.city
        new._count = self._count.copy()
        new._s, new._e, new._k_eff = self._s, self._e, self._k_eff
        new._cur_links = None if self._cur_links is None else set(self._cur_links)
        new._frontier = self._frontier
        return new

    def start_route(self, node: int) -> None:
        self._cur_links = set()
        self._frontier = int(node)

    def extend(self, node: int) -> None:
        if self._cur_links is None:
            raise RouteError("extend() before start_route()")
        v = int(node)
        link = int(self.city.link_id_matrix[self._frontier, v])
        if link < 0:
            raise RouteError(f"node {self.city.node_ids[v]} is not adjacent to "
                             f"{self.city.node_ids[self._frontier]}")
        self._frontier = v
        if link in self._cur_links:
            return  # a route counts once per link
        if not self._cur_links:
            self._k_eff += 1  # the route now has an edge
        self._cur_links.add(link)
        if self._count[link] == 0:
            self._e += 1
        self._count[link] += 1
        self._s += 1

    def end_route(self) -> None:
        self._cur_links = None
        self._frontier = None

    @property
    def value(self) -> float:
        return _omega(self._s, self._e, self._k_eff)

    @property
    def link_counts(self) -> np.ndarray:
        return self._count.copy()
