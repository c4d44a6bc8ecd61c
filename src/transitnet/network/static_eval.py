"""Static benchmark evaluation in the Mandl/Mumford convention (docs/model.md §14).

Each OD pair takes the journey minimising in-vehicle time + 5 min per transfer (no dwell, no
waiting; ties to fewer transfers). This is `plan_paths` with dwell 0 and penalty 300 s, so the
literature's numbers check the same path code the simulator uses.

The 5 min here is the benchmark's fixed convention, not a service setting: it does not follow
`ServiceSettings.transfer_penalty_s` (the simulated passengers' penalty), so the static numbers
stay comparable with the published ones whatever the simulation is configured with.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from numba import njit

from transitnet.data.city import City, DesignConstraints
from transitnet.errors import TransitnetError, plain_value
from transitnet.network.coverage import transit_components
from transitnet.network.paths import plan_paths
from transitnet.network.routes import RouteNetwork
from transitnet.network.service import ServiceSettings

MUMFORD_TRANSFER_PENALTY_S = 300.0
"""The literature's transfer penalty (Mandl 1979, Mumford 2013): 5 min per transfer."""


def static_evaluate(city: City, network: RouteNetwork, *,
                    transfer_penalty_s: float = MUMFORD_TRANSFER_PENALTY_S) -> dict:
    """ATT C_p (min, over demand with a path), d0/d1/d2/d_un (% of all demand), C_o (min)."""
    convention = ServiceSettings(dwell_s=0.0, transfer_penalty_s=transfer_penalty_s)
    plans = plan_paths(city, network, service=convention)
    vol = city.demand[plans.pairs[:, 0], plans.pairs[:, 1]]
    total = float(vol.sum())
    ok = plans.reachable
    served = float(vol[ok].sum())
    att = float((vol[ok] * plans.cost_s[ok]).sum() / served / 60.0) if served > 0 else float("nan")
    tr = plans.n_transfers

    def share(mask) -> float:
        return float(100.0 * vol[mask].sum() / total) if total > 0 else 0.0

    d0, d1, d2 = share(ok & (tr == 0)), share(ok & (tr == 1)), share(ok & (tr == 2))
    d_un = share(~ok | (tr > 2))
    return {
        "att_min": att,
        "d0": d0,
        "d1": d1,
        "d2": d2,
        "d_un": d_un,
        "route_time_min": float(network.route_times(convention.dwell_s).sum() / 60.0),
    }


# ----------------------------------------------------------------------------------------------
# The search evaluator: the same convention, fast enough to call thousands of times, with an
# incremental re-evaluation after a one-route change (issue 12).
# ----------------------------------------------------------------------------------------------

_TIE = 1e-6
"""Seconds within which two journey costs count as equal (then fewer boardings wins). Mumford's
times are whole minutes, so sums are exact; the path code's 1 ms per boarding gives the same
choices."""


@njit(cache=True)
def _better(c, g, c0, g0):
    return c < c0 - _TIE or (c <= c0 + _TIE and g < g0)


@njit(cache=True)
def _leg_matrix(n, nodes, starts, T, penalty):
    """Cost (in-vehicle + penalty, one leg) and boardings of the cheapest direct ride i -> j."""
    cost = np.full((n, n), np.inf)
    legs = np.zeros((n, n), dtype=np.int64)
    for i in range(n):
        cost[i, i] = 0.0
    for k in range(len(starts) - 1):
        s, e = starts[k], starts[k + 1]
        L = e - s
        cum = np.zeros(L)
        for p in range(1, L):
            cum[p] = cum[p - 1] + T[nodes[s + p - 1], nodes[s + p]]
        for a in range(L):
            u = nodes[s + a]
            for b in range(a + 1, L):
                v = nodes[s + b]
                c = cum[b] - cum[a] + penalty
                if c < cost[u, v]:
                    cost[u, v] = c
                    cost[v, u] = c
                    legs[u, v] = 1
                    legs[v, u] = 1
    return cost, legs


@njit(cache=True)
def _closure(cost, legs):
    """Floyd–Warshall in place, lexicographic on (cost, boardings)."""
    n = cost.shape[0]
    for k in range(n):
        for i in range(n):
            cik = cost[i, k]
            if cik == np.inf:
                continue
            gik = legs[i, k]
            for j in range(n):
                c = cik + cost[k, j]
                if _better(c, gik + legs[k, j], cost[i, j], legs[i, j]):
                    cost[i, j] = c
                    legs[i, j] = gik + legs[k, j]


@njit(cache=True)
def _with_route(cost, legs, route, T, penalty):
    """All-pairs journeys after adding `route` to a network whose closed journeys are (cost, legs).

    Exact: a journey that uses the new route first boards it at a and last leaves it at b, with
    base journeys before and after; between a and b any mix of the route and base journeys, which
    is the closure C of the route's L nodes (L³). Then new[i, j] = min(old, A[i, b] + old[b, j])
    with A = old[:, R] ⊗ C: n·L² + n²·L operations instead of Floyd–Warshall's n³.
    """
    n = cost.shape[0]
    L = len(route)
    cum = np.zeros(L)
    for p in range(1, L):
        cum[p] = cum[p - 1] + T[route[p - 1], route[p]]
    C = np.empty((L, L))
    G = np.empty((L, L), dtype=np.int64)
    for a in range(L):
        for b in range(L):
            C[a, b] = cost[route[a], route[b]]
            G[a, b] = legs[route[a], route[b]]
    for a in range(L):
        for b in range(L):
            if a != b:
                c = abs(cum[b] - cum[a]) + penalty
                if _better(c, 1, C[a, b], G[a, b]):
                    C[a, b] = c
                    G[a, b] = 1
    _closure(C, G)
    A = np.full((n, L), np.inf)
    AG = np.zeros((n, L), dtype=np.int64)
    for i in range(n):
        for a in range(L):
            cia = cost[i, route[a]]
            if cia == np.inf:
                continue
            gia = legs[i, route[a]]
            for b in range(L):
                c = cia + C[a, b]
                if _better(c, gia + G[a, b], A[i, b], AG[i, b]):
                    A[i, b] = c
                    AG[i, b] = gia + G[a, b]
    out = cost.copy()
    outg = legs.copy()
    for i in range(n):
        for b in range(L):
            aib = A[i, b]
            if aib == np.inf:
                continue
            gib = AG[i, b]
            rb = route[b]
            for j in range(n):
                c = aib + cost[rb, j]
                if _better(c, gib + legs[rb, j], out[i, j], outg[i, j]):
                    out[i, j] = c
                    outg[i, j] = gib + legs[rb, j]
    return out, outg


@dataclass(frozen=True)
class StaticCost:
    """One route set's numbers in the Mumford convention (the keys of `static_evaluate`)."""

    att_min: float  # C_p over the demand with a path (all demand when connected)
    d0: float
    d1: float
    d2: float
    d_un: float
    route_time_min: float  # C_o
    unserved_demand: float  # trips with no path (0 on a connected network)
    connected: bool = True  # every node reaches every other (all nodes covered, one network)

    def to_dict(self) -> dict:
        return {"att_min": self.att_min, "d0": self.d0, "d1": self.d1, "d2": self.d2,
                "d_un": self.d_un, "route_time_min": self.route_time_min}


@dataclass
class JourneyBase:
    """Closed journeys of a network with one route left out: `StaticEvaluator.with_route` adds
    any replacement for that route in n·L² + n²·L instead of a full n³ evaluation."""

    cost: np.ndarray
    legs: np.ndarray
    route_time_s: float  # Σ one-way times of the routes in the base


def _route_arrays(routes) -> tuple[np.ndarray, np.ndarray]:
    lens = [len(r) for r in routes]
    starts = np.zeros(len(lens) + 1, dtype=np.int64)
    starts[1:] = np.cumsum(lens)
    nodes = (np.concatenate([np.asarray(r, dtype=np.int64) for r in routes])
             if routes else np.zeros(0, dtype=np.int64))
    return nodes, starts


class StaticEvaluator:
    """`static_evaluate`'s numbers for route sets given as node-index sequences, without building
    a RouteNetwork: a Floyd–Warshall on the stop-to-stop leg matrix (numba), lexicographic on
    (journey cost, boardings) — the path code's tie rule. Every route node is a stop (designed
    networks); tests check it against `static_evaluate` on random and published route sets.
    """

    def __init__(self, city: City, *, transfer_penalty_s: float = MUMFORD_TRANSFER_PENALTY_S):
        self.city = city
        n = city.n_nodes
        self.n = n
        self.penalty = float(transfer_penalty_s)
        T = np.full((n, n), np.inf)
        u, v = city.link_ends[:, 0], city.link_ends[:, 1]
        T[u, v] = city.link_time
        T[v, u] = city.link_time
        self.T = T
        self.demand = np.asarray(city.demand, dtype=float)
        self.total = float(self.demand.sum())
        self.has_demand = self.demand > 0
        self.evaluations = 0

    # ----- journeys ---------------------------------------------------------------------------
    def journeys(self, routes) -> tuple[np.ndarray, np.ndarray]:
        nodes, starts = _route_arrays(routes)
        cost, legs = _leg_matrix(self.n, nodes, starts, self.T, self.penalty)
        _closure(cost, legs)
        return cost, legs

    def route_time_s(self, route) -> float:
        r = np.asarray(route, dtype=np.int64)
        return float(self.T[r[:-1], r[1:]].sum()) if len(r) > 1 else 0.0

    def _cost(self, cost, legs, route_time_s: float) -> StaticCost:
        self.evaluations += 1
        d = self.demand
        reach = np.isfinite(cost) & self.has_demand
        served = float(d[reach].sum())
        jt = np.where(reach, cost - self.penalty, 0.0)
        att = float((d * jt).sum() / served / 60.0) if served > 0 else math.nan
        tr = np.where(reach, legs - 1, -1)
        tot = self.total

        def share(mask) -> float:
            return float(100.0 * d[mask].sum() / tot) if tot > 0 else 0.0

        return StaticCost(att_min=att, d0=share(reach & (tr == 0)), d1=share(reach & (tr == 1)),
                          d2=share(reach & (tr == 2)),
                          d_un=share(self.has_demand & (~reach | (tr > 2))),
                          route_time_min=route_time_s / 60.0, unserved_demand=tot - served,
                          connected=bool(np.isfinite(cost).all()))

    def evaluate(self, routes) -> StaticCost:
        """Full evaluation of a route set (sequences of node indices)."""
        cost, legs = self.journeys(routes)
        return self._cost(cost, legs, sum(self.route_time_s(r) for r in routes))

    # ----- incremental ------------------------------------------------------------------------
    def base_without(self, routes, k: int) -> JourneyBase:
        """The journeys of `routes` without route k (one full evaluation's work, reused for every
        replacement of route k)."""
        rest = [r for i, r in enumerate(routes) if i != k]
        cost, legs = self.journeys(rest)
        return JourneyBase(cost, legs, sum(self.route_time_s(r) for r in rest))

    def with_route(self, base: JourneyBase, route) -> StaticCost:
        """The route set = base + `route`, evaluated incrementally (same numbers as `evaluate`)."""
        r = np.asarray(route, dtype=np.int64)
        cost, legs = _with_route(base.cost, base.legs, r, self.T, self.penalty)
        return self._cost(cost, legs, base.route_time_s + self.route_time_s(r))


# ----------------------------------------------------------------------------------------------
# Objective and constraints
# ----------------------------------------------------------------------------------------------
def passenger_reference_min(city: City) -> float:
    """C_p,ref: the demand-weighted shortest road time (min), Mumford's LB_pass (no transfers,
    no detours); no route set does better."""
    d = np.asarray(city.demand, dtype=float)
    st = city.shortest_time
    ok = d > 0
    return float((d[ok] * st[ok]).sum() / d[ok].sum() / 60.0)


def operator_reference_min(city: City) -> float:
    """C_o,ref: the sum of all road links' times (min), one way: the cost of running every road
    once. An instance constant of the same order as good operator solutions' C_o, so the two
    normalised terms are of comparable size."""
    return float(np.asarray(city.link_time, dtype=float).sum() / 60.0)


@dataclass(frozen=True)
class StaticObjective:
    """w·C_p/C_p,ref + (1 − w)·C_o/C_o,ref (minimised). w = 1: passenger; w = 0: operator; at
    those two ends the other term, × 1e-6, breaks ties (the literature compares the operator
    bests by their C_p at equal C_o). A disconnected set scores inf."""

    weight: float
    cp_ref: float
    co_ref: float

    @classmethod
    def for_city(cls, city: City, weight: float) -> "StaticObjective":
        if not (isinstance(weight, (int, float)) and 0.0 <= float(weight) <= 1.0):
            raise TransitnetError(f"objective weight must be in [0, 1], got {plain_value(weight)}")
        return cls(float(weight), passenger_reference_min(city), operator_reference_min(city))

    def __call__(self, c: StaticCost) -> float:
        if c.unserved_demand > 0 or not c.connected:
            return math.inf
        w = self.weight
        p, o = c.att_min / self.cp_ref, c.route_time_min / self.co_ref
        # at w = 1 or 0 the other term breaks ties (1e-6: it never outweighs a real difference)
        if w == 1.0:
            return p + 1e-6 * o
        if w == 0.0:
            return o + 1e-6 * p
        return w * p + (1.0 - w) * o


def constraint_violations(city: City, routes, constraints: DesignConstraints) -> list[str]:
    """Every broken rule of a designed route set (empty: feasible): exactly K routes, each a
    simple path on road links with L_min..L_max nodes, every node covered, one connected
    network. Routes are node-index sequences."""
    out: list[str] = []
    n = city.n_nodes
    ids = city.node_ids
    if len(routes) != constraints.n_routes:
        out.append(f"{len(routes)} routes; {city.name} requires {constraints.n_routes}")
    link = city.link_id_matrix
    in_range = []  # the routes whose nodes exist: they make the network's components
    for k, r in enumerate(routes):
        r = [int(v) for v in r]
        if any(not 0 <= v < n for v in r):
            out.append(f"route {k + 1}: node index out of range")
            continue
        if not constraints.min_nodes <= len(r) <= constraints.max_nodes:
            out.append(f"route {k + 1}: {len(r)} nodes; allowed "
                       f"{constraints.min_nodes}..{constraints.max_nodes}")
        if len(set(r)) != len(r):
            out.append(f"route {k + 1}: repeats a node (routes are simple paths)")
        for a, b in zip(r[:-1], r[1:]):
            if link[a, b] < 0:
                out.append(f"route {k + 1}: {ids[a]} and {ids[b]} share no road link")
                break
        in_range.append(r)
    label = transit_components(city, in_range)
    covered = label >= 0
    if not covered.all():
        miss = np.flatnonzero(~covered)
        out.append(f"{len(miss)} node(s) on no route, e.g. {ids[int(miss[0])]}")
    parts = len(np.unique(label[covered]))
    if parts > 1:
        out.append(f"route network falls into {parts} disconnected parts")
    return out
