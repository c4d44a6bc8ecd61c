"""Synthetic cities: seeded, road-like graphs with people, jobs and gravity demand.

For training one policy on many cities and for scale tests. Like the synthetic cities Holliday
and Dudek train their route-design policies on (random street-like graphs of several kinds), a
city here is a planar graph over points in the plane; unlike theirs, it carries what transitnet's
simulation needs of a real city — lengths in metres, free-flow speeds by road class, population
and jobs centres and a peak-hour OD matrix from the gravity model (`data.gravity`) — so the same
evaluator, environment and designers run on it unchanged. Three kinds:

- `grid`: a perturbed grid (≈ 400 m blocks, nodes jittered by 15 % of a block), some streets
  removed at random (never disconnecting the city); every fourth street an arterial;
- `radial`: ring-and-spoke (rings ≈ 500 m apart, nodes on a ring ≈ 450 m apart, each joined to
  the nearest node of the ring inside it); spokes and the outermost ring arterial;
- `organic`: points drawn around a few centres with a minimum spacing of 150 m, joined by their
  relative-neighbourhood graph (planar, connected, degree ≈ 2.5) plus 40 % of the remaining
  Gabriel-graph edges (degree ≈ 3, as street networks have); the longer half of the backbone
  arterial.

Road length = straight distance × a detour factor in [1.05, 1.25]; speeds 50 km/h (arterial) and
30 km/h (local). Population: ≈ 1,000 inhabitants per node, denser near the centres; jobs
concentrated in the centre (the transit centre is the node with the most jobs) and the secondary
centres. Demand: the gravity model with a mean car trip of `gravity.default_mean_trip_s` (15 min, or
three quarters of the mean shortest time in a smaller city), `PEAK_SHARE_OF_POPULATION` of the inhabitants per peak hour, drawn as whole trips
(multinomial, seeded). Constraints: `DesignConstraints.for_size`.
"""

from __future__ import annotations

import math

import numpy as np
from scipy import sparse
from scipy.sparse import csgraph
from scipy.spatial import Delaunay, cKDTree

from transitnet.data.city import City, DesignConstraints
from transitnet.data.gravity import PEAK_SHARE_OF_POPULATION, default_mean_trip_s, gravity_demand
from transitnet.errors import TransitnetError

KINDS = ("grid", "radial", "organic")
MIN_NODES, MAX_NODES = 20, 2000
ARTERIAL_MPS, LOCAL_MPS = 50 / 3.6, 30 / 3.6
PEOPLE_PER_NODE = 1000.0


def _grid(n: int, rng) -> tuple[np.ndarray, list, set]:
    block = 400.0
    side = math.ceil(math.sqrt(n * 1.3)) + 1
    ij = np.array([(i, j) for i in range(side) for j in range(side)], dtype=float)
    centre = (side - 1) / 2
    keep = np.argsort(np.hypot(ij[:, 0] - centre, ij[:, 1] - centre), kind="stable")[:n]
    ij = ij[keep]
    pos = {tuple(p): k for k, p in enumerate(ij.astype(int))}
    edges, arterial = [], set()
    for (i, j), k in pos.items():
        for di, dj in ((1, 0), (0, 1)):
            other = pos.get((i + di, j + dj))
            if other is not None:
                edges.append((k, other))
                line = j if di else i  # the street the link lies on
                if line % 4 == 0:
                    arterial.add((min(k, other), max(k, other)))
    xy = ij * block + rng.uniform(-0.15, 0.15, ij.shape) * block
    edges = _drop_some(n, edges, rng, share=0.12, keep=arterial)
    return xy, edges, arterial


def _radial(n: int, rng) -> tuple[np.ndarray, list, set]:
    ring_gap, spacing = 500.0, 450.0
    pts, rings = [(0.0, 0.0)], [([0], True)]
    r = 0
    while len(pts) < n:
        r += 1
        m = max(6, round(2 * math.pi * r * ring_gap / spacing))
        phase = rng.uniform(0, 2 * math.pi)
        ring = []
        for k in range(m):
            if len(pts) >= n:
                break
            a = phase + 2 * math.pi * k / m
            rad = (r + rng.uniform(-0.05, 0.05)) * ring_gap
            pts.append((rad * math.cos(a), rad * math.sin(a)))
            ring.append(len(pts) - 1)
        rings.append((ring, len(ring) == m))
    xy = np.array(pts)
    edges, arterial = [], set()
    for q, (ring, complete) in enumerate(rings[1:], start=1):
        pairs = list(zip(ring, ring[1:])) + ([(ring[-1], ring[0])] if complete else [])
        for a, b in pairs:
            edges.append((a, b))
            if complete and q == len(rings) - 1 or q % 3 == 0:
                arterial.add((min(a, b), max(a, b)))
        inner = np.array(rings[q - 1][0])
        tree = cKDTree(xy[inner])
        for k, a in enumerate(ring):
            if k % 2 and not (k == len(ring) - 1 and not complete):
                continue  # a spoke from every other node (and the end of a partial ring)
            b = int(inner[tree.query(xy[a])[1]])
            edges.append((a, b))
            arterial.add((min(a, b), max(a, b)))
    return xy, edges, arterial


def _organic(n: int, rng) -> tuple[np.ndarray, list, set]:
    min_gap = 150.0
    radius = math.sqrt(n) * 260.0
    centres = np.vstack([[0.0, 0.0], rng.normal(0, radius / 2.2, (max(2, n // 150), 2))])
    pts: list = []
    grid: dict = {}
    cell = min_gap
    tries = 0
    while len(pts) < n:
        tries += 1
        if tries > 400 * n:
            raise TransitnetError("synthetic city: could not place the nodes (internal)")
        c = centres[rng.integers(len(centres))] if rng.random() < 0.7 else np.zeros(2)
        spread = radius / (3.0 if rng.random() < 0.7 else 1.2)
        p = c + rng.normal(0, spread, 2)
        if math.hypot(p[0], p[1]) > 1.3 * radius:  # no outliers far out in the country
            continue
        gx, gy = int(p[0] // cell), int(p[1] // cell)
        near = [q for dx in (-1, 0, 1) for dy in (-1, 0, 1) for q in grid.get((gx + dx, gy + dy), ())]
        if any(math.hypot(p[0] - pts[q][0], p[1] - pts[q][1]) < min_gap for q in near):
            continue
        grid.setdefault((gx, gy), []).append(len(pts))
        pts.append((float(p[0]), float(p[1])))
    xy = np.array(pts)
    tri = Delaunay(xy)
    cand = {tuple(sorted((int(s[a]), int(s[b])))) for s in tri.simplices
            for a, b in ((0, 1), (1, 2), (0, 2))}
    cand = sorted(cand)
    tree = cKDTree(xy)
    rng_edges, gabriel = [], []
    for a, b in cand:
        d = float(np.hypot(*(xy[a] - xy[b])))
        mid = (xy[a] + xy[b]) / 2
        near = tree.query_ball_point(mid, d / 2 * (1 - 1e-9))  # Gabriel: empty diameter disc
        if any(q not in (a, b) for q in near):
            continue
        lune = tree.query_ball_point(xy[a], d * (1 - 1e-9))  # RNG: empty lune
        if any(q not in (a, b) and np.hypot(*(xy[q] - xy[b])) < d for q in lune):
            gabriel.append((a, b))
        else:
            rng_edges.append((a, b))
    extra = [e for e in gabriel if rng.random() < 0.4]
    lengths = {e: float(np.hypot(*(xy[e[0]] - xy[e[1]]))) for e in rng_edges}
    median = float(np.median(list(lengths.values()))) if lengths else 0.0
    arterial = {e for e, d in lengths.items() if d > median}
    # no road across the empty land between outlying points (`_connect` rejoins what this cuts)
    longest = max(2000.0, 4.0 * median)
    edges = [e for e in rng_edges + extra
             if float(np.hypot(*(xy[e[0]] - xy[e[1]]))) <= longest]
    return xy, edges, arterial


def _drop_some(n, edges, rng, *, share, keep):
    """Remove about `share` of the edges at random, never one that would disconnect the graph
    or leave a node with fewer than two links, never one of `keep`."""
    edges = list(edges)
    order = rng.permutation(len(edges))
    alive = np.ones(len(edges), dtype=bool)
    deg = np.bincount(np.array(edges).ravel(), minlength=n)
    target = int(share * len(edges))
    removed = 0
    for k in order:
        if removed >= target:
            break
        a, b = edges[k]
        if (min(a, b), max(a, b)) in keep or deg[a] <= 2 or deg[b] <= 2:
            continue
        alive[k] = False
        if _components(n, [e for e, ok in zip(edges, alive) if ok])[0] > 1:
            alive[k] = True
            continue
        deg[a] -= 1
        deg[b] -= 1
        removed += 1
    return [e for e, ok in zip(edges, alive) if ok]


def _components(n, edges) -> tuple[int, np.ndarray]:
    """(number of connected parts, label of each node) of the undirected graph `edges`."""
    e = np.array(edges, dtype=np.int64).reshape(-1, 2)
    g = sparse.coo_matrix((np.ones(len(e)), (e[:, 0], e[:, 1])), shape=(n, n))
    return csgraph.connected_components(g, directed=False)


def _people_and_jobs(xy: np.ndarray, rng) -> tuple[np.ndarray, np.ndarray]:
    centre = xy.mean(axis=0)
    d = np.hypot(*(xy - centre).T)
    scale = max(float(np.percentile(d, 90)), 1.0)
    subs = xy[rng.choice(len(xy), size=min(len(xy), max(2, len(xy) // 120)), replace=False)]
    dsub = np.min(np.hypot(xy[:, None, 0] - subs[None, :, 0], xy[:, None, 1] - subs[None, :, 1]),
                  axis=1)
    density = 0.4 + np.exp(-d / (0.6 * scale)) + 0.5 * np.exp(-dsub / (0.25 * scale))
    pop = density * rng.uniform(0.7, 1.3, len(xy))
    pop = pop / pop.mean() * PEOPLE_PER_NODE
    jobs = 3.0 * np.exp(-d / (0.2 * scale)) + np.exp(-dsub / (0.15 * scale)) + 0.05
    jobs = jobs * rng.uniform(0.7, 1.3, len(xy))
    return pop, jobs / jobs.sum() * pop.sum() * 0.5


def generate_city(n_nodes: int, seed: int = 0, kind: str = "organic", *,
                  name: str | None = None) -> City:
    """A synthetic `City` of `n_nodes` nodes (20..2,000), reproducible from (n, seed, kind)."""
    if kind not in KINDS:
        raise TransitnetError(f"--kind: unknown kind {kind!r}; choose one of {', '.join(KINDS)}")
    if isinstance(n_nodes, bool) or not isinstance(n_nodes, (int, np.integer)) \
            or not MIN_NODES <= n_nodes <= MAX_NODES:
        raise TransitnetError(f"--nodes must be a whole number in {MIN_NODES}..{MAX_NODES}, "
                              f"got {n_nodes!r}")
    rng = np.random.default_rng([int(seed), KINDS.index(kind), int(n_nodes)])
    n = int(n_nodes)
    xy, edges, arterial = {"grid": _grid, "radial": _radial, "organic": _organic}[kind](n, rng)
    edges = sorted({(min(a, b), max(a, b)) for a, b in edges if a != b})
    edges = _connect(xy, edges)
    ends = np.array(edges, dtype=np.int64)
    straight = np.hypot(*(xy[ends[:, 0]] - xy[ends[:, 1]]).T)
    length = np.maximum(straight * rng.uniform(1.05, 1.25, len(ends)), 1.0)
    speed = np.array([ARTERIAL_MPS if e in arterial else LOCAL_MPS for e in edges])
    xy = xy - xy.min(axis=0) + 1000.0  # positive metres, like projected coordinates
    road = dict(name=name or f"synthetic-{kind}-{n}-s{seed}",
                node_ids=[str(i + 1) for i in range(n)], xy=xy, link_ends=ends,
                link_length=length, link_speed=speed,
                link_names=[f"l{k + 1}" for k in range(len(ends))],
                constraints=DesignConstraints.for_size(n), source=f"generated:{kind}:{n}:{seed}")
    cost = City(**road, demand=np.zeros((n, n))).shortest_time
    pop, jobs = _people_and_jobs(xy, rng)
    mean_trip = default_mean_trip_s(cost)
    total = PEAK_SHARE_OF_POPULATION * float(pop.sum())
    expected, _ = gravity_demand(pop, jobs, cost, total=total, mean_trip_s=mean_trip)
    trips = rng.multinomial(int(round(total)), expected.ravel() / expected.sum())
    return City(**road, demand=trips.reshape(n, n).astype(float),
                transit_center=int(np.argmax(jobs)))


def _connect(xy: np.ndarray, edges: list) -> list:
    """Join every part of the graph to the largest by its shortest straight link."""
    n = len(xy)
    while True:
        k, lab = _components(n, edges)
        if k == 1:
            return edges
        main = np.bincount(lab).argmax()
        inside, outside = np.flatnonzero(lab == main), np.flatnonzero(lab != main)
        d, j = cKDTree(xy[inside]).query(xy[outside])
        q = int(np.argmin(d))
        a, b = int(outside[q]), int(inside[j[q]])
        edges = sorted(set(edges) | {(min(a, b), max(a, b))})
