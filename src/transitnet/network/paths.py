"""Route-aware passenger path choice (docs/model.md §5), vectorised over all OD pairs.

A journey is a sequence of legs (board route k in direction d at one stop, alight at a later
stop); its cost is in-vehicle time (link free-flow times + dwell at the intermediate stops passed
through) + a transfer penalty per transfer (+ half the headway per boarding when headways are
known). Shortest paths on the (stop, route, direction) graph are exactly shortest paths on the
*leg graph*: stops are the nodes and every possible leg (k, d, board position, alight position)
is an edge of cost in-vehicle time + penalty + wait. Keeping, per stop pair, only the cheapest
leg makes a small stop-to-stop graph that one SciPy Dijkstra call solves from all origins at
once, and the predecessor arrays then give the legs directly (one step per leg, walked for all
pairs together).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy import sparse
from scipy.sparse import csgraph

from transitnet.data.city import City
from transitnet.network.routes import RouteNetwork
from transitnet.network.service import DEFAULT_SERVICE, ServiceSettings

TIE_EPS_S = 1e-3
"""Added to every boarding so that, between equal-cost journeys, fewer transfers wins.

Costs in the Mumford instances are whole minutes, so 1 ms per boarding never outweighs a real
difference; in cities with real-valued link times it changes a choice by at most ms.
"""


@dataclass
class LegCandidates:
    """Every leg a passenger could ride on the network, one row per (route, dir, board, alight)."""

    route: np.ndarray
    dir: np.ndarray
    board_pos: np.ndarray
    alight_pos: np.ndarray
    board_stop: np.ndarray
    alight_stop: np.ndarray
    in_vehicle_s: np.ndarray


def leg_candidates(city: City, network: RouteNetwork,
                   dwell_s: float = DEFAULT_SERVICE.dwell_s) -> LegCandidates:
    """All (route, direction, board position, alight position) legs with their in-vehicle time.

    Legs board and alight only at stop positions (an existing route's gap nodes are driven
    through). In-vehicle time from position a to b: Σ link times between them + dwell × (number
    of stops strictly between them). `dwell_s` is the one number of the `ServiceSettings` this
    needs (`plan_paths` passes `service.dwell_s`); its default is `DEFAULT_SERVICE`'s.
    """
    lt = city.link_time
    cols: dict[str, list[np.ndarray]] = {k: [] for k in
                                         ("route", "dir", "bp", "ap", "bs", "as", "ivt")}
    for k, r in enumerate(network.routes):
        L = len(r.nodes)
        if L < 2:
            continue
        nodes = np.asarray(r.nodes, dtype=np.int64)
        links = network._checked_links(k)
        cum = np.concatenate([[0.0], np.cumsum(lt[links])])
        stop = r.stop_mask
        n_before = np.concatenate([[0], np.cumsum(stop)])  # stops among positions < i
        a, b = np.triu_indices(L, k=1)  # a < b
        keep = stop[a] & stop[b]
        a, b = a[keep], b[keep]
        ivt = cum[b] - cum[a] + dwell_s * (n_before[b] - n_before[a + 1])
        for d, (bp, ap) in enumerate(((a, b), (b, a))):
            cols["route"].append(np.full(len(a), k, dtype=np.int64))
            cols["dir"].append(np.full(len(a), d, dtype=np.int64))
            cols["bp"].append(bp)
            cols["ap"].append(ap)
            cols["bs"].append(nodes[bp])
            cols["as"].append(nodes[ap])
            cols["ivt"].append(ivt)
    if not cols["route"]:
        e = np.zeros(0, dtype=np.int64)
        return LegCandidates(e, e, e, e, e, e, np.zeros(0))
    c = {k: np.concatenate(v) for k, v in cols.items()}
    return LegCandidates(c["route"], c["dir"], c["bp"].astype(np.int64), c["ap"].astype(np.int64),
                         c["bs"], c["as"], c["ivt"].astype(float))


@dataclass
class PathPlans:
    """Chosen journeys of a set of OD pairs, as flat arrays (no per-pair Python objects).

    Legs of pair q are rows pair_first_leg[q] .. pair_first_leg[q] + pair_n_legs[q] − 1 of the
    leg table, in travel order. Unreachable pairs have no legs, cost = inf, n_transfers = −1.
    """

    pairs: np.ndarray  # (p, 2) origin, destination node indices
    reachable: np.ndarray  # (p,) bool
    cost_s: np.ndarray  # (p,) in-vehicle + penalties (+ waits)
    in_vehicle_s: np.ndarray  # (p,)
    wait_s: np.ndarray  # (p,) Σ half-headways (0 without headways)
    n_transfers: np.ndarray  # (p,) int
    leg_pair: np.ndarray
    leg_route: np.ndarray
    leg_dir: np.ndarray  # 0: along route.nodes order, 1: reverse
    leg_board_stop: np.ndarray
    leg_alight_stop: np.ndarray
    leg_board_pos: np.ndarray
    leg_alight_pos: np.ndarray
    leg_in_vehicle_s: np.ndarray
    pair_first_leg: np.ndarray  # (p,)
    pair_n_legs: np.ndarray  # (p,)
    service: ServiceSettings  # the settings the journeys were chosen with (dwell, penalty)

    @property
    def n_pairs(self) -> int:
        return int(len(self.pairs))

    @property
    def n_legs(self) -> int:
        return int(len(self.leg_pair))

    def legs_of(self, q: int) -> list[dict]:
        """The legs of pair q as dicts (for inspection and tests, not for hot loops)."""
        s, n = int(self.pair_first_leg[q]), int(self.pair_n_legs[q])
        return [dict(route=int(self.leg_route[i]), dir=int(self.leg_dir[i]),
                     board_stop=int(self.leg_board_stop[i]),
                     alight_stop=int(self.leg_alight_stop[i]),
                     board_pos=int(self.leg_board_pos[i]), alight_pos=int(self.leg_alight_pos[i]),
                     in_vehicle_s=float(self.leg_in_vehicle_s[i])) for i in range(s, s + n)]


def plan_paths(city: City, network: RouteNetwork, *, service: ServiceSettings = DEFAULT_SERVICE,
               headways_s=None, pairs=None) -> PathPlans:
    """Shortest route-aware journeys for `pairs` (default: all OD pairs with demand).

    Costs use `service.dwell_s` and `service.transfer_penalty_s` (both validated >= 0 by
    `ServiceSettings`: Dijkstra needs non-negative edge costs).
    """
    if not isinstance(service, ServiceSettings):
        raise TypeError(f"service must be a ServiceSettings, got {type(service).__name__}")
    dwell_s, transfer_penalty_s = service.dwell_s, service.transfer_penalty_s
    n = city.n_nodes
    pairs = city.od_pairs if pairs is None else np.asarray(pairs, dtype=np.int64).reshape(-1, 2)
    pairs = np.asarray(pairs, dtype=np.int64)
    p = len(pairs)
    cand = leg_candidates(city, network, dwell_s)
    wait = np.zeros(max(network.n_routes, 1))
    if headways_s is not None:
        h = np.asarray(headways_s, dtype=float)
        if h.shape != (network.n_routes,):
            raise ValueError(f"headways_s must have one value per route ({network.n_routes})")
        if not np.all(h >= 0):  # inf (a route without service) is allowed, NaN is not
            raise ValueError(f"headways_s must be >= 0 seconds, got {h.tolist()}")
        wait = 0.5 * h
    edge_cost = cand.in_vehicle_s + transfer_penalty_s + TIE_EPS_S + wait[cand.route] \
        if len(cand.route) else np.zeros(0)
    ok = np.isfinite(edge_cost)
    sel = np.flatnonzero(ok)
    # keep the cheapest leg per (board stop, alight stop); stable sort keeps the lower route/dir
    key = cand.board_stop[sel] * n + cand.alight_stop[sel]
    order = np.lexsort((edge_cost[sel], key))
    sel, key = sel[order], key[order]
    first = np.ones(len(key), dtype=bool)
    first[1:] = key[1:] != key[:-1]
    best = sel[first]
    best_leg = np.full((n, n), -1, dtype=np.int64)
    best_leg[cand.board_stop[best], cand.alight_stop[best]] = best
    graph = sparse.csr_matrix((edge_cost[best], (cand.board_stop[best], cand.alight_stop[best])),
                              shape=(n, n))

    origins, row = np.unique(pairs[:, 0], return_inverse=True) if p else (np.zeros(0, int),
                                                                          np.zeros(0, int))
    dest = pairs[:, 1] if p else np.zeros(0, dtype=np.int64)
    if p and len(best):
        dist, pred = csgraph.dijkstra(graph, directed=True, indices=origins,
                                      return_predecessors=True)
        reachable = np.isfinite(dist[row, dest])
    else:
        pred = None
        reachable = np.zeros(p, dtype=bool)
    reachable |= pairs[:, 0] == dest if p else reachable

    # walk predecessors for all pairs at once, one leg per step
    ev_pair, ev_depth, ev_leg = [], [], []
    cur = dest.copy()
    active = np.flatnonzero(reachable & (cur != pairs[:, 0])) if p else np.zeros(0, int)
    depth = 0
    while active.size:
        prev = pred[row[active], cur[active]]
        ev_pair.append(active)
        ev_depth.append(np.full(active.size, depth))
        ev_leg.append(best_leg[prev, cur[active]])
        cur[active] = prev
        active = active[prev != pairs[active, 0]]
        depth += 1
        if depth > n:  # a predecessor cycle would be a bug; never loop forever
            raise RuntimeError("predecessor walk did not terminate")
    if ev_pair:
        lp = np.concatenate(ev_pair)
        ld = np.concatenate(ev_depth)
        li = np.concatenate(ev_leg)
        o = np.lexsort((-ld, lp))  # by pair, then travel order (deepest = first leg)
        lp, li = lp[o], li[o]
    else:
        lp = np.zeros(0, dtype=np.int64)
        li = np.zeros(0, dtype=np.int64)

    n_legs = np.bincount(lp, minlength=p).astype(np.int64)
    first_leg = np.concatenate([[0], np.cumsum(n_legs)[:-1]]).astype(np.int64) if p else \
        np.zeros(0, dtype=np.int64)
    leg_ivt = cand.in_vehicle_s[li] if li.size else np.zeros(0)
    leg_route = cand.route[li] if li.size else np.zeros(0, dtype=np.int64)
    ivt = np.bincount(lp, weights=leg_ivt, minlength=p)
    wsum = np.bincount(lp, weights=wait[leg_route] if li.size else None, minlength=p) \
        if li.size else np.zeros(p)
    n_tr = np.where(reachable, np.maximum(n_legs - 1, 0), -1)
    cost = np.where(reachable, ivt + transfer_penalty_s * np.maximum(n_legs - 1, 0) + wsum, np.inf)
    ivt = np.where(reachable, ivt, np.inf)
    wsum = np.where(reachable, wsum, np.inf)

    def take(a):
        return a[li] if li.size else np.zeros(0, dtype=a.dtype)

    return PathPlans(pairs=pairs, reachable=reachable, cost_s=cost, in_vehicle_s=ivt,
                     wait_s=wsum, n_transfers=n_tr.astype(np.int64), leg_pair=lp.astype(np.int64),
                     leg_route=take(cand.route), leg_dir=take(cand.dir),
                     leg_board_stop=take(cand.board_stop), leg_alight_stop=take(cand.alight_stop),
                     leg_board_pos=take(cand.board_pos), leg_alight_pos=take(cand.alight_pos),
                     leg_in_vehicle_s=leg_ivt.astype(float), pair_first_leg=first_leg,
                     pair_n_legs=n_legs, service=service)
