"""The `City`: road graph, OD demand, existing routes and design constraints.

Everything downstream (route rules, simulation, the design environment) works on node *indices*
0..n-1; node *ids* (the strings of the dataset files) appear only at the edges of the system
(loading, CLI output, route files). Derived data that never changes for a city (adjacency,
link lookup, all-pairs shortest times, demand marginals) is computed once, vectorised with
SciPy csgraph, and cached on the instance.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from functools import cached_property

import numpy as np
from scipy import sparse
from scipy.sparse import csgraph

from transitnet.errors import TransitnetError, plain_value

DEFAULT_SPEED_MPS = 13.89
"""Free-flow speed used when links.csv has no speed column (docs/model.md §2)."""

# Plausibility limits of the loaders: a value outside them is a unit or typing error, and
# left in it would make a simulation meaningless or exhaust memory (1e9 trips/h of one pair).
MIN_LINK_LENGTH_M = 1.0
MAX_LINK_LENGTH_M = 100_000.0
"""Link lengths outside 1 m .. 100 km are refused (Mumford: link time × the nominal speed)."""
MIN_SPEED_MPS = 1.0
MAX_SPEED_MPS = 70.0
"""Free-flow speeds outside 1 .. 70 m/s (3.6 .. 252 km/h) are refused."""
MAX_COORD_M = 1e8
"""Node coordinates beyond ±100,000 km are refused (UTM values stay below 10,000 km)."""
MAX_OD_VOLUME = 100_000.0
"""Trips per hour of one OD pair above this are refused (a freeway lane carries ~2,000 veh/h)."""


@dataclass(frozen=True)
class DesignConstraints:
    """Constraints on *designed* route networks (existing routes are not held to them)."""

    n_routes: int = 16
    min_nodes: int = 2
    max_nodes: int = 14

    def __post_init__(self):
        for name in ("n_routes", "min_nodes", "max_nodes"):
            v = getattr(self, name)
            if isinstance(v, bool) or not isinstance(v, (int, np.integer)) or v < 1:
                raise ValueError(f"{name} must be a whole number >= 1, got {plain_value(v)}")
        if self.min_nodes > self.max_nodes:
            raise ValueError(f"min_nodes {self.min_nodes} exceeds max_nodes {self.max_nodes}")

    @classmethod
    def for_size(cls, n_nodes: int) -> "DesignConstraints":
        """The size rule for a city with no stated constraints (docs/model.md §2): Bloomington's
        16 routes × 2–14 nodes at 143 nodes, scaled by √n — K = max(4, round(1.3 √n)),
        L_max = max(4, round(√n) + 2), L_min = 2 — so that K · L_max stays ≈ 1.4–1.6 × n (from 30
        nodes up) and
        the routes can reach every node of a city of any size (16 × 14 for every city would
        cover at most a quarter of a 1,000-node one)."""
        root = math.sqrt(max(int(n_nodes), 1))
        return cls(n_routes=max(4, round(1.3 * root)), min_nodes=2,
                   max_nodes=max(4, round(root) + 2))


@dataclass(frozen=True)
class ExistingRoute:
    """A route as published: its stop sequence and the road walk the bus drives.

    `stops` are node indices as listed in the file; `path` is the same sequence with gaps between
    non-adjacent consecutive stops filled by the shortest road path (docs/model.md §2).
    """

    name: str
    stops: tuple[int, ...]
    path: tuple[int, ...]
    source: str | None = None
    """The file and line the route was read from ("existing_routes.json, line 4"), so that a
    rule the filled-in road walk breaks later is reported where the user can fix it."""


@dataclass(eq=False)
class City:
    """A city: undirected road graph with link lengths/speeds, hourly OD demand, routes."""

    name: str
    node_ids: list[str]
    xy: np.ndarray  # (n, 2) metres
    link_ends: np.ndarray  # (m, 2) int node indices, undirected, each link once
    link_length: np.ndarray  # (m,) metres
    link_speed: np.ndarray  # (m,) m/s
    demand: np.ndarray  # (n, n) trips per hour, zero diagonal
    link_names: list[str] = field(default_factory=list)
    link_time_override: np.ndarray | None = None  # (m,) seconds, when the source gives times
    existing_routes: list[ExistingRoute] = field(default_factory=list)
    transit_center: int | None = None
    constraints: DesignConstraints = field(default_factory=DesignConstraints)
    warnings: list[str] = field(default_factory=list)
    source: str = ""
    source_files: list[str] = field(default_factory=list)
    """The files the city was read from (so that no command writes its output over them)."""
    crs: str | None = None
    """Coordinate reference system of `xy` (e.g. "EPSG:32616", UTM zone 16N), from the registry
    or city.json's "crs"; None: plain x/y (maps without a basemap, GTFS needs `--crs`)."""
    timezone: str | None = None
    """IANA time zone of the city (GTFS agency_timezone), e.g. "America/Indiana/Indianapolis"."""

    def __post_init__(self):
        # the zero diagonal is a promise every module relies on (nobody travels to where they
        # are): enforced here, once, and reported when a source broke it
        demand = np.asarray(self.demand, dtype=float)
        n = len(self.node_ids)
        if demand.shape != (n, n):
            raise ValueError(f"demand must be a ({n}, {n}) matrix, got shape {demand.shape}")
        n_diag = int(np.count_nonzero(np.diagonal(demand)))
        if n_diag:
            demand = demand.copy()
            np.fill_diagonal(demand, 0.0)
            self.warnings.append(f"demand: {n_diag} non-zero diagonal entries (trips from a "
                                 f"node to itself) set to 0")
        self.demand = demand

    # ----- sizes -----------------------------------------------------------------------------
    @property
    def n_nodes(self) -> int:
        return len(self.node_ids)

    @property
    def n_links(self) -> int:
        return int(self.link_ends.shape[0])

    @cached_property
    def index_of(self) -> dict[str, int]:
        """Node id (string) -> node index."""
        return {nid: i for i, nid in enumerate(self.node_ids)}

    def ids(self, indices) -> list[str]:
        """Node indices -> node ids."""
        return [self.node_ids[int(i)] for i in indices]

    # ----- links -----------------------------------------------------------------------------
    @cached_property
    def link_time(self) -> np.ndarray:
        """Free-flow travel time of each link in seconds."""
        if self.link_time_override is not None:
            return np.asarray(self.link_time_override, dtype=float)
        return self.link_length / self.link_speed

    @cached_property
    def link_id_matrix(self) -> np.ndarray:
        """(n, n) int array: link index joining i and j (both orders), -1 where none."""
        n = self.n_nodes
        mat = np.full((n, n), -1, dtype=np.int64)
        u, v = self.link_ends[:, 0], self.link_ends[:, 1]
        idx = np.arange(self.n_links)
        mat[u, v] = idx
        mat[v, u] = idx
        return mat

    @cached_property
    def adjacency(self) -> sparse.csr_matrix:
        """Symmetric CSR matrix of free-flow link times (seconds)."""
        n = self.n_nodes
        u, v = self.link_ends[:, 0], self.link_ends[:, 1]
        t = self.link_time
        return sparse.csr_matrix(
            (np.concatenate([t, t]), (np.concatenate([u, v]), np.concatenate([v, u]))), shape=(n, n)
        )

    @cached_property
    def neighbors(self) -> list[np.ndarray]:
        """Sorted neighbour indices of every node."""
        a = self.adjacency
        return [np.sort(a.indices[a.indptr[i] : a.indptr[i + 1]]) for i in range(self.n_nodes)]

    @cached_property
    def degree(self) -> np.ndarray:
        return np.diff(self.adjacency.indptr)

    @cached_property
    def directed_edges(self) -> np.ndarray:
        """(2, 2m) directed edge index: each undirected link as (u,v) then (v,u)."""
        u, v = self.link_ends[:, 0], self.link_ends[:, 1]
        return np.stack([np.concatenate([u, v]), np.concatenate([v, u])])

    def are_adjacent(self, i: int, j: int) -> bool:
        return bool(self.link_id_matrix[i, j] >= 0)

    # ----- shortest paths --------------------------------------------------------------------
    @cached_property
    def _shortest(self) -> tuple[np.ndarray, np.ndarray]:
        dist, pred = csgraph.shortest_path(self.adjacency, method="D", directed=False,
                                           return_predecessors=True)
        return dist, pred

    @property
    def shortest_time(self) -> np.ndarray:
        """(n, n) all-pairs free-flow shortest road travel times in seconds."""
        return self._shortest[0]

    def shortest_path(self, i: int, j: int) -> list[int]:
        """Node indices of the free-flow shortest road path from i to j (inclusive)."""
        pred = self._shortest[1]
        if i == j:
            return [i]
        if pred[i, j] < 0:
            raise ValueError(f"no road path between {self.node_ids[i]} and {self.node_ids[j]}")
        path = [j]
        while path[-1] != i:
            path.append(int(pred[i, path[-1]]))
        return path[::-1]

    # ----- demand ----------------------------------------------------------------------------
    @property
    def total_demand(self) -> float:
        return float(self.demand.sum())

    @cached_property
    def origin_totals(self) -> np.ndarray:
        return self.demand.sum(axis=1)

    @cached_property
    def destination_totals(self) -> np.ndarray:
        return self.demand.sum(axis=0)

    @cached_property
    def od_pairs(self) -> np.ndarray:
        """(p, 2) int array of OD pairs with positive demand (sparse view of `demand`)."""
        return np.argwhere(self.demand > 0)

    @cached_property
    def od_volume(self) -> np.ndarray:
        """Demand of each row of `od_pairs`, trips per hour."""
        p = self.od_pairs
        return self.demand[p[:, 0], p[:, 1]]

    def summary(self) -> dict:
        """Facts a user checks first; the keys of `transitnet city show --json`."""
        o, d = self.origin_totals, self.destination_totals
        io, jd = int(np.argmax(o)), int(np.argmax(d))
        return {
            "name": self.name,
            "nodes": self.n_nodes,
            "links": self.n_links,
            "od_pairs": int(len(self.od_pairs)),
            "total_demand": float(self.total_demand),
            "max_origin": {"node": self.node_ids[io], "demand": float(o[io])},
            "max_destination": {"node": self.node_ids[jd], "demand": float(d[jd])},
            "routes": len(self.existing_routes),
            "transit_center": None if self.transit_center is None else self.node_ids[self.transit_center],
            "constraints": {
                "n_routes": self.constraints.n_routes,
                "min_nodes": self.constraints.min_nodes,
                "max_nodes": self.constraints.max_nodes,
            },
            "warnings": list(self.warnings),
        }

    def content_key(self) -> str:
        """A hash of everything a simulation reads from the city (node count and positions,
        links, their lengths, speeds and time overrides, the demand matrix), for keying caches
        by content rather than by object identity: `city.demand *= 3` gives a new key. Cheap
        (one SHA-1 pass over the arrays, ~0.1 ms for Bloomington; a fingerprint, not a
        security measure — SHA-1 is the fastest hashlib digest here), so the simulator calls it
        on every evaluation. When the content has changed since the last call, the derived
        values cached on the instance (OD pairs and volumes, shortest times, link lookups …)
        are dropped (on the first call too: the content they came from is unknown), so that
        they are recomputed from the new content."""
        import hashlib

        h = hashlib.sha1()
        h.update(str(self.n_nodes).encode())
        for a in (self.xy, self.link_ends, self.link_length, self.link_speed, self.demand,
                  self.link_time_override):
            if a is None:
                h.update(b"-")
                continue
            a = np.ascontiguousarray(a)
            h.update(f"{a.dtype.str}{a.shape}".encode())
            h.update(a.reshape(-1).view(np.uint8) if a.size else b"")
        key = h.hexdigest()
        last = self.__dict__.get("_content_key_seen")
        if last != key:
            for name, attr in vars(type(self)).items():
                if isinstance(attr, cached_property):
                    self.__dict__.pop(name, None)
        self.__dict__["_content_key_seen"] = key
        return key


def require_demand(c) -> None:
    """An evaluation of a city without demand would report zeros (or NaN) as if measured."""
    if not (c.demand > 0).any():
        raise TransitnetError(f"city {c.name} has no demand (no OD pair with a positive volume "
                              f"in {c.source or 'its data'}): nothing to evaluate")
