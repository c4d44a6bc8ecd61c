"""Segment loads, max-load frequencies, fleet size and bus trips (spec §2).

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
from dataclasses import dataclass

import numpy as np

from transitnet.data.city import City
from transitnet.network.paths import PathPlans, plan_paths
from transitnet.network.routes import RouteNetwork
from transitnet.network.service import DEFAULT_SERVICE, ServiceSettings, validate_alpha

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
    """Max-load frequencies of a network. `freq` is buses/h per direction (int)."""

    freq: np.ndarray  # (K,) int
    q_max: np.ndarray  # (K,) trips/h, the route's critical segment load share
    loads: SegmentLoads
    plans: PathPlans
    alpha: float
    service: ServiceSettings  # capacity C, load factor δ, f_min, f_max, dwell, penalty used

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
