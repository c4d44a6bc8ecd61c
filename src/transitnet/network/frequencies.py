"""Segment loads, max-load frequencies, the fleet budget, fleet size and bus trips (docs/model.md §6–§7).

Loads are assigned along the same route-aware journeys the simulator uses (`plan_paths`), with
α·D trips/h and no wait term (headways are what we are computing). Per-leg loads are spread over
the leg's segments with a difference array per (route, direction) block and one cumulative sum,
so there is no Python loop over OD pairs or legs.

Every function takes the service settings (capacity, δ, frequency bounds, dwell, transfer
penalty, horizon) as one `ServiceSettings` (keyword `service`, default `DEFAULT_SERVICE`), so the
frequencies, the fleet and the simulation of one scenario cannot use different values.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, replace

import numpy as np

from transitnet.data.city import City
from transitnet.network.paths import PathPlans, plan_paths
from transitnet.network.routes import RouteNetwork
from transitnet.network.service import (DEFAULT_SERVICE, ServiceSettings, SettingsError,
                                        validate_alpha)

_ROUND_EPS = 1e-9  # ceil(2.0000000001) must be 2: loads are float sums


@dataclass
class SegmentLoads:
    """Passenger flows (trips/h) on the network's segments.

    `directed` (2m,) is the load per directed road link in `city.directed_edges` order (link l
    as link_ends[l] at l, reversed at l + m), summed over all routes. `route_segment` is the
    on-board load of each route, direction and segment: block (k, d) starts at
    `block_start[k, d]` and holds len(route k) − 1 values, segment q joining positions q, q+1.
    `route_segment_edge` is the directed link of each of those entries.
    """

    directed: np.ndarray
    route_segment: np.ndarray
    route_segment_edge: np.ndarray
    block_start: np.ndarray  # (K, 2)
    routes_per_link: np.ndarray  # (m,)

    def per_route_share(self) -> np.ndarray:
        """Directed load divided by the number of routes serving the (undirected) link."""
        m = len(self.routes_per_link)
        cnt = np.concatenate([self.routes_per_link, self.routes_per_link]).astype(float)
        return np.divide(self.directed, cnt, out=np.zeros(2 * m), where=cnt > 0)


def _route_segment_layout(city: City, network: RouteNetwork):
    """Block offsets and directed link id of every (route, direction, segment) entry."""
    m = city.n_links
    ends = city.link_ends
    K = network.n_routes
    block_start = np.zeros((K, 2), dtype=np.int64)
    edges = []
    off = 0
    for k, r in enumerate(network.routes):
        nodes = np.asarray(r.nodes, dtype=np.int64)
        links = network._checked_links(k)
        fwd = np.where(ends[links, 0] == nodes[:-1], links, links + m)  # travelling q -> q+1
        rev = np.where(fwd >= m, fwd - m, fwd + m)
        block_start[k, 0] = off
        edges.append(fwd)
        off += len(links)
        block_start[k, 1] = off
        edges.append(rev)
        off += len(links)
    seg_edge = np.concatenate(edges) if edges else np.zeros(0, dtype=np.int64)
    return block_start, seg_edge


def segment_loads(city: City, network: RouteNetwork, plans: PathPlans,
                  volume: np.ndarray | None = None, *, alpha: float = 1.0) -> SegmentLoads:
    """Load every segment with `volume` (trips/h per pair; default α × demand of the pair)."""
    if volume is None:
        volume = alpha * city.demand[plans.pairs[:, 0], plans.pairs[:, 1]]
    volume = np.where(plans.reachable, np.asarray(volume, dtype=float), 0.0)
    block_start, seg_edge = _route_segment_layout(city, network)
    G = len(seg_edge)
    v = volume[plans.leg_pair]
    lo = np.minimum(plans.leg_board_pos, plans.leg_alight_pos)
    hi = np.maximum(plans.leg_board_pos, plans.leg_alight_pos)
    base = block_start[plans.leg_route, plans.leg_dir]
    # segments lo..hi-1 of the block (forward: board lo, alight hi; reverse: board hi, alight lo)
    diff = np.bincount(base + lo, weights=v, minlength=G + 1)[: G + 1] \
        - np.bincount(base + hi, weights=v, minlength=G + 1)[: G + 1]
    route_seg = np.cumsum(diff)[:G]
    route_seg[np.abs(route_seg) < 1e-9 * max(1.0, float(np.abs(v).sum()))] = 0.0
    m = city.n_links
    directed = np.bincount(seg_edge, weights=route_seg, minlength=2 * m)
    return SegmentLoads(directed=directed, route_segment=route_seg, route_segment_edge=seg_edge,
                        block_start=block_start, routes_per_link=network.link_route_counts.copy())


@dataclass
class FrequencyResult:
    """Frequencies of a network, buses/h per direction: the max-load rule's whole numbers, or,
    when the fleet budget bound (`budget_frequencies`), vehicles × 3600 / cycle (floats)."""

    freq: np.ndarray  # (K,) int (max-load rule) or float (set by the fleet budget)
    q_max: np.ndarray  # (K,) trips/h, the route's critical segment load share
    loads: SegmentLoads
    plans: PathPlans
    alpha: float
    service: ServiceSettings  # capacity C, load factor δ, f_min, f_max, dwell, penalty used
    vehicles: np.ndarray | None = None
    """(K,) vehicles per route, set by `budget_frequencies` (None from `max_load_frequencies`:
    `vehicles_per_route` of `freq`)."""
    max_load_freq: np.ndarray | None = None
    """The max-load frequencies the budget step started from (None: it changed nothing)."""

    @property
    def budget_bound(self) -> bool:
        """True when the fleet budget took vehicles away."""
        return self.max_load_freq is not None

    @property
    def headways_s(self) -> np.ndarray:
        return 3600.0 / self.freq


def max_load_frequencies(city: City, network: RouteNetwork, alpha: float, *,
                         service: ServiceSettings = DEFAULT_SERVICE, plans: PathPlans | None = None
                         ) -> FrequencyResult:
    """f_k = clamp(ceil(Q_k / (δ·C)), f_min, f_max); Q_k = max over route k's segments, both
    directions, of (directed link load / routes serving the link).

    C, δ, f_min, f_max come from `service`; so do the dwell and transfer penalty of the path
    plans (made here unless `plans`, which must have been chosen with the same two values, is
    given). α must lie in (0, 1] (`validate_alpha`).
    """
    alpha = validate_alpha(alpha)
    if not isinstance(service, ServiceSettings):
        raise TypeError(f"service must be a ServiceSettings, got {type(service).__name__}")
    if plans is None:
        plans = plan_paths(city, network, service=service)
    elif (plans.service.dwell_s, plans.service.transfer_penalty_s) != \
            (service.dwell_s, service.transfer_penalty_s):
        raise ValueError("plans were chosen with another dwell/transfer penalty than `service`")
    loads = segment_loads(city, network, plans, alpha=alpha)
    share = loads.per_route_share()
    K = network.n_routes
    q = np.zeros(K)
    if len(loads.route_segment_edge):
        seg_share = share[loads.route_segment_edge]
        seg_route = np.repeat(np.arange(K), 2 * np.array([max(len(r.nodes) - 1, 0)
                                                          for r in network.routes]))
        np.maximum.at(q, seg_route, seg_share)
    delta, capacity = float(service.load_factor), float(service.capacity)
    freq = np.clip(np.ceil(q / (delta * capacity) - _ROUND_EPS), service.f_min,
                   service.f_max).astype(np.int64)
    return FrequencyResult(freq=freq, q_max=q, loads=loads, plans=plans, alpha=alpha,
                           service=service)


def _checked_freq(network: RouteNetwork, freq) -> np.ndarray:
    f = np.asarray(freq, dtype=float)
    if f.shape != (network.n_routes,):
        raise ValueError(f"need one frequency per route ({network.n_routes}), got shape {f.shape}")
    if not np.all(np.isfinite(f) & (f >= 0)):
        raise ValueError(f"every frequency must be finite and >= 0 buses/h, got {f.tolist()}")
    return f


def cycle_times_s(city: City, network: RouteNetwork, *,
                  service: ServiceSettings = DEFAULT_SERVICE) -> np.ndarray:
    """Round-trip time of each route: 2 × (Σ link free-flow times + dwell × (stops − 1))."""
    return 2.0 * network.route_times(service.dwell_s)


def vehicles_per_route(city: City, network: RouteNetwork, freq, *,
                       service: ServiceSettings = DEFAULT_SERVICE) -> np.ndarray:
    """ceil(f_k · cycle_k / 3600): the buses needed to hold headway 3600/f_k round the cycle."""
    f = _checked_freq(network, freq)
    cycle = cycle_times_s(city, network, service=service)
    return np.ceil(f * cycle / 3600.0 - _ROUND_EPS).astype(np.int64)


def fleet_size(city: City, network: RouteNetwork, freq, *,
               service: ServiceSettings = DEFAULT_SERVICE) -> int:
    return int(vehicles_per_route(city, network, freq, service=service).sum())


def bus_trips(city: City, network: RouteNetwork, freq, *,
              service: ServiceSettings = DEFAULT_SERVICE) -> int:
    """Buses dispatched over the horizon H = `service.horizon_s` (the reference's "fleet"): per
    route and direction, departures at t = 0, h, 2h, … strictly before H, i.e. ceil(f_k·H/3600)."""
    f = _checked_freq(network, freq)
    per_dir = np.ceil(f * service.horizon_s / 3600.0 - _ROUND_EPS)
    return int(2 * per_dir.sum())


def headways_from_freq(freq) -> np.ndarray:
    f = np.asarray(freq, dtype=float)
    return np.divide(3600.0, f, out=np.full(f.shape, math.inf), where=f > 0)


# ----------------------------------------------------------------------------------------------
# the fleet budget
# ----------------------------------------------------------------------------------------------
class FleetBudgetError(SettingsError):
    """A fleet budget the network cannot run (fewer vehicles than routes)."""


def route_boardings(city: City, fr: FrequencyResult) -> np.ndarray:
    """(K,) boardings per hour of each route under the max-load assignment (α·D trips/h along
    the route-aware journeys, one boarding per leg, so a transfer counts on both routes)."""
    plans = fr.plans
    K = fr.freq.shape[0]
    volume = fr.alpha * city.demand[plans.pairs[:, 0], plans.pairs[:, 1]]
    volume = np.where(plans.reachable, volume, 0.0)
    if not len(plans.leg_pair):
        return np.zeros(K)
    return np.bincount(plans.leg_route, weights=volume[plans.leg_pair], minlength=K)[:K]


def reallocate_fleet(vehicles, cycle_s, riders, budget: int, f_max: float) -> np.ndarray:
    """Vehicles per route after taking `vehicles.sum() - budget` of them away, one at a time,
    each from the route whose riders lose least: the route with the smallest
    passenger-weighted added wait P_k · (h_k(n_k − 1) − h_k(n_k)) / 2, where P_k is the route's
    boardings per hour, h_k(n) = max(cycle_k / n, 3600 / f_max) its headway with n vehicles
    and h/2 the mean wait of passengers arriving at random. Every route keeps ≥ 1 vehicle; ties
    go to the lower route index.

    Why this rule: it minimises the total expected wait Σ_k P_k · h_k(n_k) / 2 under the fleet
    budget Σ_k n_k ≤ B (and n_k ≤ the max-load fleet of route k) — the classic objective of
    budget-constrained frequency setting, whose continuous optimum is the square-root rule
    f_k ∝ √(P_k / cycle_k) (Furth & Wilson 1981, "Setting frequencies on bus routes: theory and
    practice", Transportation Research Record 818). The objective is separable and convex in
    n_k (cycle/n is convex), so removing the cheapest vehicle one at a time is exactly optimal
    (marginal analysis; Fox 1966, "Discrete optimization via marginal analysis", Management
    Science 13(3)). It ignores crowding: a route may be left above the load factor δ, and the
    simulation then shows the passengers a full bus leaves behind.

    Vectorised: a route's removal costs rise as it loses vehicles, so the one-at-a-time greedy
    removes exactly the `excess` cheapest of all (route, n → n−1) steps, ordered by (cost,
    route, n descending).
    """
    n0 = np.asarray(vehicles, dtype=np.int64)
    K = n0.shape[0]
    excess = int(n0.sum()) - int(budget)
    if excess <= 0:
        return n0.copy()
    if budget < K:
        raise FleetBudgetError(f"fleet budget {budget} is below the number of routes ({K}): "
                               f"every route needs at least one vehicle")
    cycle = np.asarray(cycle_s, dtype=float)
    steps = np.maximum(n0 - 1, 0)  # removable vehicles of each route
    k = np.repeat(np.arange(K), steps)
    first = np.cumsum(steps) - steps
    n = n0[k] - (np.arange(k.shape[0]) - first[k])  # the step takes route k from n to n − 1
    h_min = 3600.0 / float(f_max)
    added = np.maximum(cycle[k] / (n - 1), h_min) - np.maximum(cycle[k] / n, h_min)
    cost = np.asarray(riders, dtype=float)[k] * added / 2.0
    order = np.lexsort((-n, k, cost))[:excess]
    return n0 - np.bincount(k[order], minlength=K)


def budget_frequencies(city: City, network: RouteNetwork, alpha: float, *,
                       service: ServiceSettings = DEFAULT_SERVICE,
                       plans: PathPlans | None = None) -> FrequencyResult:
    """The frequency step under the fleet budget B = `service.fleet_budget` (docs/model.md §6).

    The max-load frequencies come first. With no budget, or when their fleet (Σ_k
    ceil(f_k · cycle_k / 3600)) is at most B, they stand unchanged (`vehicles` filled in,
    `max_load_freq` None). Otherwise vehicles are taken away by `reallocate_fleet` until the
    fleet is B, and every route's frequency follows from its vehicles:
    f_k = min(n_k · 3600 / cycle_k, f_max) — the headway cycle_k / n_k the evenly spread
    vehicles actually run (`sim.fleet`). B below the number of routes is a `FleetBudgetError`.
    """
    fr = max_load_frequencies(city, network, alpha, service=service, plans=plans)
    vehicles = np.maximum(vehicles_per_route(city, network, fr.freq, service=service), 1)
    budget = service.fleet_budget
    K = network.n_routes
    if budget is not None and budget < K:
        raise FleetBudgetError(f"fleet budget {budget} is below the number of routes ({K}): "
                               f"every route needs at least one vehicle")
    if budget is None or int(vehicles.sum()) <= budget:
        return replace(fr, vehicles=vehicles)
    cycle = cycle_times_s(city, network, service=service)
    kept = reallocate_fleet(vehicles, cycle, route_boardings(city, fr), int(budget), service.f_max)
    freq = np.minimum(kept * 3600.0 / cycle, float(service.f_max))
    return replace(fr, freq=freq, vehicles=kept, max_load_freq=fr.freq)
