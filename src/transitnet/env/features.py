"""Node and edge features of the design state (paper §3.2 "State", docs/model.md §15.2).

Columns of X_t (n × 16, float32), in the paper's six groups:

====  ===================  ==========================================================
col   name                 definition (D = OD demand, trips/h; ref = demand scale)
====  ===================  ==========================================================
0     x                    min-max scaled x coordinate
1     y                    min-max scaled y coordinate
2     degree               min-max scaled road degree
3     d_out                Σ_j D_ij / ref
4     d_in                 Σ_j D_ji / ref
5     a_cand_to_cur        1{i∈C_t} Σ_{j∈V_cur} D_ij / ref
6     a_cand_from_cur      1{i∈C_t} Σ_{j∈V_cur} D_ji / ref
7     a_core_to_core       1{i∈V_core} Σ_{j∈V_core} D_ij / ref
8     a_core_from_core     1{i∈V_core} Σ_{j∈V_core} D_ji / ref
9     a_all_to_cur         Σ_{j∈V_cur} D_ij / ref
10    a_all_from_cur       Σ_{j∈V_cur} D_ji / ref
11    a_all_to_cmp         Σ_{j∈V_cmp} D_ij / ref
12    a_all_from_cmp       Σ_{j∈V_cmp} D_ji / ref
13    in_current           1{i∈V_cur}
14    completed_fraction   (# completed routes containing i) / (# completed routes); 0 if none
15    valid_next           1{i∈C_t}
====  ===================  ==========================================================

V_cur = nodes of the route under construction, V_cmp = union of completed routes' nodes,
V_core = V_cur ∪ V_cmp, C_t = admissible next nodes. ref = max(max row sum, max column sum) of
D, so every demand term lies in [0, 1]. Min-max scaling maps a constant feature to 0; a city with
no demand has all demand terms 0. Edge features: (length, free-flow speed) of each directed
edge, min-max scaled over the links (constant → 0).

`FeatureState` keeps the demand sums up to date incrementally (O(n) per added node), so a
feature matrix costs a few vector operations per step.
"""

from __future__ import annotations

import numpy as np

from transitnet.data.city import City

N_FEATURES = 16
FEATURE_NAMES = (
    "x", "y", "degree", "d_out", "d_in",
    "a_cand_to_cur", "a_cand_from_cur", "a_core_to_core", "a_core_from_core",
    "a_all_to_cur", "a_all_from_cur", "a_all_to_cmp", "a_all_from_cmp",
    "in_current", "completed_fraction", "valid_next",
)


def minmax(v: np.ndarray) -> np.ndarray:
    """Scale to [0, 1] by the array's own bounds; a constant array maps to 0."""
    v = np.asarray(v, dtype=float)
    if v.size == 0:
        return v.copy()
    lo, hi = float(v.min()), float(v.max())
    if not hi > lo:
        return np.zeros_like(v)
    return (v - lo) / (hi - lo)


def demand_scale(demand: np.ndarray) -> float:
    """max(max_i Σ_j D_ij, max_j Σ_i D_ij): the global reference of the demand features."""
    d = np.asarray(demand, dtype=float)
    if d.size == 0:
        return 0.0
    return float(max(d.sum(axis=1).max(), d.sum(axis=0).max()))


def edge_features(city: City) -> np.ndarray:
    """(2m, 2) float32 (length, free-flow speed), min-max scaled, rows in `city.directed_edges` order."""
    z = np.stack([minmax(city.link_length), minmax(city.link_speed)], axis=1)
    return np.concatenate([z, z]).astype(np.float32)


class FeatureState:
    """Incremental state behind X_t: route membership and demand sums over V_cur, V_cmp, V_core."""

    def __init__(self, city: City):
        self.city = city
        n = city.n_nodes
        d = np.array(city.demand, dtype=float)  # zero diagonal (City enforces it)
        ref = demand_scale(d)
        self._dn = d / ref if ref > 0 else np.zeros_like(d)  # scaled demand
        self._dn_t = np.ascontiguousarray(self._dn.T)
        self.static = np.zeros((n, 5), dtype=float)
        self.static[:, 0] = minmax(city.xy[:, 0])
        self.static[:, 1] = minmax(city.xy[:, 1])
        self.static[:, 2] = minmax(city.degree)
        self.static[:, 3] = self._dn.sum(axis=1)
        self.static[:, 4] = self._dn.sum(axis=0)
        self.reset()

    def reset(self) -> None:
        n = self.city.n_nodes
        self.in_cur = np.zeros(n, dtype=bool)
        self.in_cmp = np.zeros(n, dtype=bool)
        self.in_core = np.zeros(n, dtype=bool)
        self.cmp_count = np.zeros(n, dtype=np.int64)
        self.n_completed = 0
        # s_to[x][i] = Σ_{j∈x} D_ij (scaled), s_from[x][i] = Σ_{j∈x} D_ji
        self.to_cur = np.zeros(n)
        self.from_cur = np.zeros(n)
        self.to_cmp = np.zeros(n)
        self.from_cmp = np.zeros(n)
        self.to_core = np.zeros(n)
        self.from_core = np.zeros(n)

    # column j of D is row j of D^T (contiguous)
    def add_current(self, v: int) -> None:
        """Node v joins the route under construction."""
        if self.in_cur[v]:
            return
        self.in_cur[v] = True
        self.to_cur += self._dn_t[v]
        self.from_cur += self._dn[v]
        if not self.in_core[v]:
            self.in_core[v] = True
            self.to_core += self._dn_t[v]
            self.from_core += self._dn[v]

    def complete_route(self, nodes) -> None:
        """The route under construction (nodes) is finished: V_cmp ∪= nodes, V_cur = ∅."""
        nodes = np.unique(np.asarray(nodes, dtype=np.int64))
        new = nodes[~self.in_cmp[nodes]]
        if new.size:
            self.in_cmp[new] = True
            self.to_cmp += self._dn_t[new].sum(axis=0)
            self.from_cmp += self._dn[new].sum(axis=0)
            fresh = new[~self.in_core[new]]  # normally empty: route nodes are already in core
            if fresh.size:
                self.in_core[fresh] = True
                self.to_core += self._dn_t[fresh].sum(axis=0)
                self.from_core += self._dn[fresh].sum(axis=0)
        self.cmp_count[nodes] += 1
        self.n_completed += 1
        self.in_cur[:] = False
        self.to_cur[:] = 0.0
        self.from_cur[:] = 0.0

    def matrix(self, cand_mask: np.ndarray) -> np.ndarray:
        """X_t as a fresh (n, 16) float32 array for the admissible set given by `cand_mask`."""
        n = self.city.n_nodes
        x = np.empty((n, N_FEATURES), dtype=np.float64)
        x[:, 0:5] = self.static
        c = cand_mask.astype(np.float64)
        core = self.in_core.astype(np.float64)
        x[:, 5] = c * self.to_cur
        x[:, 6] = c * self.from_cur
        x[:, 7] = core * self.to_core
        x[:, 8] = core * self.from_core
        x[:, 9] = self.to_cur
        x[:, 10] = self.from_cur
        x[:, 11] = self.to_cmp
        x[:, 12] = self.from_cmp
        x[:, 13] = self.in_cur
        x[:, 14] = self.cmp_count / self.n_completed if self.n_completed else 0.0
        x[:, 15] = c
        np.clip(x, 0.0, 1.0, out=x)  # guards float round-off of the running sums
        return x.astype(np.float32)
