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

Two feature sets (`FEATURE_SETS`, docs/model.md §15.2.1). `"paper"` is the table above: every
scale is the city's own (min-max, the largest node's demand), the shipped Bloomington policies
read it. `"general"` keeps the 16 columns and their meaning but scales them so a value means
the same in a city of 50 or 800 nodes, for a policy trained on many cities (issue 21):

- degree: d / (d + 4) (a fixed constant, not the city's own maximum);
- d_out, d_in: a node's trips relative to the mean node (Σ_j D_ij · n / ΣD), squashed by
  s / (1 + s) (1/2 = an average node);
- sums over the route under construction (cols 5, 6, 9, 10): relative to the mean OD cell
  (Σ_{j∈V_cur} D_ij · n² / ΣD, about |V_cur| for average nodes), squashed by s / (1 + s);
- sums over V_core and V_cmp (cols 7, 8, 11, 12): the share of the node's own trips that go
  to (come from) those nodes, in [0, 1];
- edge features: length / (length + 1 km), speed / (speed + 15 m/s).
Positions stay min-max (a relative layout), the indicator columns are unchanged.

`"general_alpha"` is `"general"` plus a 17th column, the scenario's modal split α (the same in
every row): one policy for every α (issue 21), which the α of each training episode and of
each design tells what the network is for. The environment sets it (`FeatureState.alpha`, from
its own α and `reset(options={"alpha": …})`).
"""

from __future__ import annotations

import copy

import numpy as np

from transitnet.data.city import City

N_FEATURES = 16
FEATURE_SETS = ("paper", "general", "general_alpha")
"""The scalings of the 16 columns (module docstring): the paper's per-city ones, or fixed ones
that mean the same in every city; `general_alpha` adds α as column 16."""
ALPHA_COLUMN = 16
DEGREE_SCALE = 4.0
LENGTH_SCALE_M = 1000.0
SPEED_SCALE_MPS = 15.0
FEATURE_NAMES = (
    "x", "y", "degree", "d_out", "d_in",
    "a_cand_to_cur", "a_cand_from_cur", "a_core_to_core", "a_core_from_core",
    "a_all_to_cur", "a_all_from_cur", "a_all_to_cmp", "a_all_from_cmp",
    "in_current", "completed_fraction", "valid_next",
)


def n_features(feature_set: str) -> int:
    """Columns of X_t under a feature set: 16, or 17 with α."""
    return N_FEATURES + 1 if reads_alpha(feature_set) else N_FEATURES


def reads_alpha(feature_set: str) -> bool:
    """Whether a policy on this feature set sees the modal split α."""
    return check_feature_set(feature_set) == "general_alpha"


def _size_free(feature_set: str) -> bool:
    return check_feature_set(feature_set) in ("general", "general_alpha")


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


def squash(v: np.ndarray, scale: float = 1.0) -> np.ndarray:
    """v / (v + scale) for v >= 0: a fixed map of [0, ∞) onto [0, 1) (1/2 at `scale`)."""
    v = np.maximum(np.asarray(v, dtype=float), 0.0)
    return v / (v + scale)


def check_feature_set(feature_set: str) -> str:
    if feature_set not in FEATURE_SETS:
        from transitnet.errors import TransitnetError

        raise TransitnetError(f"unknown feature set {feature_set!r}; choose one of "
                              f"{', '.join(FEATURE_SETS)}")
    return feature_set


def edge_features(city: City, feature_set: str = "paper") -> np.ndarray:
    """(2m, 2) float32 (length, free-flow speed), rows in `city.directed_edges` order: min-max
    scaled (`paper`) or by fixed constants (`general`)."""
    if _size_free(feature_set):
        z = np.stack([squash(city.link_length, LENGTH_SCALE_M),
                      squash(city.link_speed, SPEED_SCALE_MPS)], axis=1)
    else:
        z = np.stack([minmax(city.link_length), minmax(city.link_speed)], axis=1)
    return np.concatenate([z, z]).astype(np.float32)


class FeatureState:
    """Incremental state behind X_t: route membership and demand sums over V_cur, V_cmp, V_core."""

    def __init__(self, city: City, feature_set: str = "paper", alpha: float = 0.3):
        self.city = city
        self.feature_set = check_feature_set(feature_set)
        self.size_free = _size_free(feature_set)
        self.n_columns = n_features(feature_set)
        self.alpha = float(alpha)  # column 16 of `general_alpha` (the env keeps it current)
        n = city.n_nodes
        d = np.array(city.demand, dtype=float)  # zero diagonal (City enforces it)
        self.static = np.zeros((n, 5), dtype=float)
        self.static[:, 0] = minmax(city.xy[:, 0])
        self.static[:, 1] = minmax(city.xy[:, 1])
        if self.size_free:
            total = float(d.sum())
            # demand in units of the mean OD cell: Σ over a set of m average nodes is about m
            self._dn = d * (n * n / total) if total > 0 else np.zeros_like(d)
            self._row_total = np.maximum(self._dn.sum(axis=1), 1e-12)  # Σ_j D_ij (same units)
            self._col_total = np.maximum(self._dn.sum(axis=0), 1e-12)
            self.static[:, 2] = squash(city.degree, DEGREE_SCALE)
            self.static[:, 3] = squash(self._dn.sum(axis=1) / n)  # 1 = the mean node
            self.static[:, 4] = squash(self._dn.sum(axis=0) / n)
        else:
            ref = demand_scale(d)
            self._dn = d / ref if ref > 0 else np.zeros_like(d)  # scaled demand
            self.static[:, 2] = minmax(city.degree)
            self.static[:, 3] = self._dn.sum(axis=1)
            self.static[:, 4] = self._dn.sum(axis=0)
        self._dn_t = np.ascontiguousarray(self._dn.T)
        self.reset()

    _SHARED = ("city", "feature_set", "size_free", "n_columns", "static", "_dn", "_row_total",
               "_col_total", "_dn_t")

    def clone(self) -> "FeatureState":
        """An independent copy of the episode's sums (the city's static arrays shared)."""
        new = copy.copy(self)
        for name, value in vars(self).items():
            if name not in self._SHARED and isinstance(value, np.ndarray):
                setattr(new, name, value.copy())
        return new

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
        """X_t as a fresh (n, 16) float32 array (17 with α) for the admissible set given by
        `cand_mask`."""
        n = self.city.n_nodes
        x = np.empty((n, self.n_columns), dtype=np.float64)
        x[:, 0:5] = self.static
        c = cand_mask.astype(np.float64)
        core = self.in_core.astype(np.float64)
        if self.size_free:
            to_cur, from_cur = squash(self.to_cur), squash(self.from_cur)
            to_core, from_core = self.to_core / self._row_total, self.from_core / self._col_total
            to_cmp, from_cmp = self.to_cmp / self._row_total, self.from_cmp / self._col_total
        else:
            to_cur, from_cur = self.to_cur, self.from_cur
            to_core, from_core, to_cmp, from_cmp = (self.to_core, self.from_core, self.to_cmp,
                                                    self.from_cmp)
        x[:, 5] = c * to_cur
        x[:, 6] = c * from_cur
        x[:, 7] = core * to_core
        x[:, 8] = core * from_core
        x[:, 9] = to_cur
        x[:, 10] = from_cur
        x[:, 11] = to_cmp
        x[:, 12] = from_cmp
        x[:, 13] = self.in_cur
        x[:, 14] = self.cmp_count / self.n_completed if self.n_completed else 0.0
        x[:, 15] = c
        if self.n_columns > N_FEATURES:
            x[:, ALPHA_COLUMN] = self.alpha
        np.clip(x, 0.0, 1.0, out=x)  # guards float round-off of the running sums
        return x.astype(np.float32)
