"""Routes and route networks (docs/model.md §3): validation, JSON I/O and the per-route geometry.

A `Route` is a tuple of node *indices* run in both directions (the road walk the buses drive)
with an optional per-position stop mask. Designed routes stop at every node (no mask); an
existing route whose published stops are not adjacent has the gap nodes the loader inserted
(docs/model.md §2) as non-stop positions: the bus drives through them without dwelling and nobody boards
or alights there. Terminals are always stops. Node ids appear only in messages and files, so a
user can find the offending route in their own data.
"""

from __future__ import annotations

import json
from dataclasses import dataclass
from functools import cached_property
from pathlib import Path
from typing import Iterable, Sequence

import numpy as np

from transitnet.atomic import atomic_write_text
from transitnet.data.city import City, DesignConstraints
from transitnet.data.loaders import check_stop_sequence, expand_stop_sequence, read_route_file
from transitnet.errors import DataError, RouteError


@dataclass(frozen=True)
class Route:
    """One bus route: the node indices it visits, in order (both directions are run)."""

    nodes: tuple[int, ...]
    name: str = ""
    stops: tuple[bool, ...] | None = None
    """Per-position stop mask (None: every node is a stop). Terminals must be stops."""

    def __post_init__(self):
        object.__setattr__(self, "nodes", tuple(int(v) for v in self.nodes))
        if self.stops is not None:
            m = tuple(bool(v) for v in self.stops)
            if len(m) != len(self.nodes):
                raise RouteError(f"route {self.name!r}: stop mask has {len(m)} entries for "
                                 f"{len(self.nodes)} nodes")
            if m and not (m[0] and m[-1]):
                raise RouteError(f"route {self.name!r}: terminals must be stops")
            object.__setattr__(self, "stops", None if all(m) else m)

    @property
    def stop_mask(self) -> np.ndarray:
        """(len,) bool: True where the bus stops (dwells, passengers board/alight)."""
        if self.stops is None:
            return np.ones(len(self.nodes), dtype=bool)
        return np.asarray(self.stops, dtype=bool)

    @property
    def stop_nodes(self) -> tuple[int, ...]:
        """The node indices the route stops at, in order."""
        if self.stops is None:
            return self.nodes
        return tuple(v for v, s in zip(self.nodes, self.stops) if s)

    @property
    def n_stops(self) -> int:
        return len(self.nodes) if self.stops is None else int(sum(self.stops))

    def __len__(self) -> int:
        return len(self.nodes)


def as_node_lists(routes) -> list[tuple[int, ...]]:
    """Accept a RouteNetwork, Routes or plain index sequences; return index tuples."""
    if isinstance(routes, RouteNetwork):
        routes = routes.routes
    out = []
    for r in routes:
        out.append(r.nodes if isinstance(r, Route) else tuple(int(v) for v in r))
    return out


def as_stop_lists(routes) -> list[tuple[int, ...]]:
    """Like `as_node_lists`, but each route's stop sequence (plain sequences: every node)."""
    if isinstance(routes, RouteNetwork):
        routes = routes.routes
    return [r.stop_nodes if isinstance(r, Route) else tuple(int(v) for v in r) for r in routes]


class RouteNetwork:
    """A set of routes on a city; derived arrays are cached (the network is not mutated)."""

    def __init__(self, city: City, routes: Iterable[Route | Sequence[int]]):
        self.city = city
        rs = []
        for k, r in enumerate(routes):
            if not isinstance(r, Route):
                r = Route(tuple(r), name=f"route {k + 1}")
            rs.append(r)
        self.routes: list[Route] = rs
        self.sources: list[str | None] = [None] * len(rs)
        """Per route, the file and line it was read from, where known: `validate` names it."""
        self.design_info: dict = {}
        """What the designer that made it reports (e.g. `simulations`: the fast simulations
        it ran); not part of the routes, not saved with them."""

    # ----- construction ----------------------------------------------------------------------
    @classmethod
    def existing(cls, city: City) -> "RouteNetwork":
        """The city's published routes, as the road walks the buses drive (gaps expanded); only
        the published stops are stops, the nodes inserted in gaps are driven through."""
        net = cls(city, [Route(r.path, r.name, stops=_stop_mask(r.path, r.stops))
                         for r in city.existing_routes])
        net.sources = [r.source for r in city.existing_routes]
        return net

    @classmethod
    def load_routes_json(cls, path, city: City, *, constraints: DesignConstraints | None = None,
                         check: bool = True) -> "RouteNetwork":
        return load_routes_json(path, city, constraints=constraints, check=check)

    def save_routes_json(self, path) -> None:
        save_routes_json(self, path)

    def __len__(self) -> int:
        return len(self.routes)

    def __iter__(self):
        return iter(self.routes)

    def __repr__(self) -> str:
        return f"RouteNetwork({self.city.name!r}, {len(self.routes)} routes)"

    @property
    def n_routes(self) -> int:
        return len(self.routes)

    def label(self, k: int) -> str:
        r = self.routes[k]
        return repr(r.name) if r.name else f"#{k + 1}"

    # ----- validation ------------------------------------------------------------------------
    def validate(self, constraints: DesignConstraints | None = None) -> "RouteNetwork":
        """`_validate`; a broken route read from a file (an existing route) is named by its file
        and line, and when its stops were joined along the road, the walk that broke the rule
        is shown (the file lists only the stops)."""
        try:
            return self._validate(constraints)
        except RouteError as exc:
            k = exc.route
            where = self.sources[k] if k is not None and k < len(self.sources) else None
            if where is None:
                raise
            r = self.routes[k]
            filled = (f"; non-adjacent stops are joined along the shortest road path, which gives "
                      f"the walk {' -> '.join(self.city.ids(r.nodes))}: list more of its stops "
                      f"to set the road it takes" if r.stops is not None else "")
            raise RouteError(f"{where}: {exc}{filled}", route=k) from None

    def _validate(self, constraints: DesignConstraints | None = None) -> "RouteNetwork":
        """Raise RouteError unless every route is a simple walk on the road graph.

        With `constraints`, also require min..max nodes per route and exactly K routes (the
        rules for *designed* networks; existing networks are checked without them).
        """
        c = self.city
        n = c.n_nodes
        for k, r in enumerate(self.routes):
            lab = f"route {self.label(k)}"
            bad = [v for v in r.nodes if not 0 <= v < n]
            if bad:
                raise RouteError(f"{lab}: node index {bad[0]} is not a node of {c.name}", route=k)
            if len(r.nodes) < 2:
                raise RouteError(f"{lab}: needs at least 2 nodes, has {len(r.nodes)}", route=k)
            seen: set[int] = set()
            for v in r.nodes:
                if v in seen:
                    raise RouteError(f"{lab}: node {c.node_ids[v]} appears more than once "
                                     f"(routes must be simple paths)", route=k)
                seen.add(v)
            arr = np.asarray(r.nodes)
            gaps = np.flatnonzero(c.link_id_matrix[arr[:-1], arr[1:]] < 0)
            if gaps.size:
                a, b = arr[gaps[0]], arr[gaps[0] + 1]
                raise RouteError(f"{lab}: consecutive nodes {c.node_ids[a]} and {c.node_ids[b]} "
                                 f"are not joined by a road link", route=k)
            if constraints is not None and not (constraints.min_nodes <= len(r.nodes)
                                                 <= constraints.max_nodes):
                raise RouteError(f"{lab}: has {len(r.nodes)} nodes; allowed "
                                 f"{constraints.min_nodes}..{constraints.max_nodes}", route=k)
        if constraints is not None and len(self.routes) != constraints.n_routes:
            raise RouteError(f"network has {len(self.routes)} routes; {c.name} requires "
                             f"{constraints.n_routes}")
        return self

    # ----- geometry --------------------------------------------------------------------------
    @cached_property
    def route_links(self) -> list[np.ndarray]:
        """Link index of each consecutive node pair of every route (-1 if not adjacent)."""
        mat = self.city.link_id_matrix
        out = []
        for r in self.routes:
            a = np.asarray(r.nodes, dtype=np.int64)
            out.append(mat[a[:-1], a[1:]] if len(a) > 1 else np.zeros(0, dtype=np.int64))
        return out

    def _checked_links(self, k: int) -> np.ndarray:
        links = self.route_links[k]
        if (links < 0).any():
            raise RouteError(f"route {self.label(k)} is not a walk on the road graph")
        return links

    def route_times(self, dwell_s: float) -> np.ndarray:
        """One-way time of each route in seconds: free-flow link times + dwell × (stops − 1).

        `dwell_s` has no default: pass `service.dwell_s` of the scenario's `ServiceSettings`
        (or 0 for link times alone, as the static benchmark convention does)."""
        lt = self.city.link_time
        return np.array([lt[self._checked_links(k)].sum() + dwell_s * max(r.n_stops - 1, 0)
                         for k, r in enumerate(self.routes)], dtype=float)

    def route_lengths_m(self) -> np.ndarray:
        ll = self.city.link_length
        return np.array([ll[self._checked_links(k)].sum() for k in range(len(self.routes))],
                        dtype=float)

    @cached_property
    def link_route_counts(self) -> np.ndarray:
        """(m,) number of routes using each undirected link (a route counts once per link)."""
        cnt = np.zeros(self.city.n_links, dtype=np.int64)
        for links in self.route_links:
            u = np.unique(links[links >= 0])
            cnt[u] += 1
        return cnt

    @cached_property
    def node_route_counts(self) -> np.ndarray:
        """(n,) number of routes stopping at each node (nodes only driven through do not count)."""
        cnt = np.zeros(self.city.n_nodes, dtype=np.int64)
        for r in self.routes:
            cnt[np.unique(np.asarray(r.stop_nodes, dtype=np.int64))] += 1
        return cnt

    @property
    def nodes_covered(self) -> int:
        """Nodes served by at least one route (stops; links driven count in edges_used)."""
        return int((self.node_route_counts > 0).sum())

    @property
    def edges_used(self) -> int:
        """Undirected road links run by at least one route."""
        return int((self.link_route_counts > 0).sum())

    @property
    def edges_shared(self) -> int:
        """Undirected road links run by two or more routes."""
        return int((self.link_route_counts > 1).sum())

    def to_json(self) -> list[dict]:
        """Each route as its stop sequence (ids), like the source file: for designed routes the
        whole walk; for existing ones only the published stops (`load_routes_json(...,
        check=False)` expands the gaps again)."""
        ids = self.city.node_ids
        return [{"name": r.name or f"route {k + 1}", "nodes": [ids[v] for v in r.stop_nodes]}
                for k, r in enumerate(self.routes)]


def _stop_mask(path, stops) -> tuple[bool, ...]:
    """Mark the positions of `path` that are the listed `stops` (in order; a subsequence)."""
    mask = []
    j = 0
    stops = list(stops)
    for v in path:
        hit = j < len(stops) and v == stops[j]
        mask.append(hit)
        j += hit
    if j != len(stops):
        raise RouteError("existing route: stops are not a subsequence of its path")
    return tuple(mask)


# ----------------------------------------------------------------------------------------------
# JSON I/O
# ----------------------------------------------------------------------------------------------
def load_routes_json(path, city: City, *, constraints: DesignConstraints | None = None,
                     check: bool = True) -> RouteNetwork:
    """Read `[{"name":..., "nodes":[ids...]}]` (ids str or int). Errors name file and line.

    With `check`, routes must be simple walks on the road graph (every node a stop: the rule
    for designed networks); with `constraints`, also the design limits (K routes, min..max
    nodes). Without `check` the file is read as a stop sequence, like an existing-routes file:
    non-adjacent consecutive stops are joined by the shortest road path, whose inserted nodes
    are not stops.
    """
    path = Path(path)
    routes = []
    lines = []
    for name, idx, line in read_route_file(path, city):
        lines.append(line)
        if check:
            routes.append(Route(tuple(idx), name))
        else:
            check_stop_sequence(city, name, idx, path, line)
            try:
                walk, mask = expand_stop_sequence(city, idx)
            except ValueError as exc:
                raise DataError(f"route {name!r}: {exc}", file=str(path), line=line) from None
            routes.append(Route(walk, name, stops=mask if len(walk) >= 2 else None))
    net = RouteNetwork(city, routes)
    if check:
        try:
            net.validate(constraints)
        except RouteError as exc:  # name the file, and the route's line where there is one
            line = lines[exc.route] if exc.route is not None else None
            where = f"{path}, line {line}" if line is not None else f"{path}"
            raise RouteError(f"{where}: {exc}", route=exc.route) from None
    return net


def save_routes_json(network: RouteNetwork, path) -> None:
    """Write the routes as ids; atomic (temp file in the same folder + os.replace)."""
    path = Path(path)
    atomic_write_text(path, json.dumps(network.to_json(), indent=1) + "\n")
