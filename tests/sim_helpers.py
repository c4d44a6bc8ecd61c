"""Small cities for the simulation tests (built directly, no files)."""

from __future__ import annotations

import numpy as np

from transitnet.data.city import City


def line_city(n: int = 4, link_m: float = 600.0, speed: float = 10.0, demand=None) -> City:
    """Nodes 0..n-1 on a line, equal links (600 m at 10 m/s = 60 s, on UXsim's 5 s grid)."""
    ends = np.c_[np.arange(n - 1), np.arange(1, n)]
    dem = np.zeros((n, n))
    for (o, d), v in (demand or {}).items():
        dem[o, d] = v
    return City(name=f"line{n}", node_ids=[str(i) for i in range(n)],
                xy=np.c_[np.arange(n) * link_m, np.zeros(n)], link_ends=ends,
                link_length=np.full(n - 1, link_m), link_speed=np.full(n - 1, speed), demand=dem)


def random_city(seed: int, n: int, extra_edges: int, demand_density: float = 0.4,
                max_demand: float = 120.0) -> City:
    """A connected random city: a random spanning tree plus extra edges, random lengths and
    speeds, sparse random demand."""
    rng = np.random.default_rng(seed)
    edges = set()
    order = rng.permutation(n)
    for i in range(1, n):
        j = int(order[rng.integers(i)])
        a, b = sorted((int(order[i]), j))
        edges.add((a, b))
    for _ in range(extra_edges):
        a, b = sorted(int(x) for x in rng.choice(n, 2, replace=False))
        edges.add((a, b))
    ends = np.array(sorted(edges), dtype=np.int64)
    m = len(ends)
    length = rng.uniform(80.0, 1500.0, m).round(1)
    speed = rng.uniform(8.0, 15.0, m).round(2)
    demand = rng.uniform(1.0, max_demand, (n, n)).round(1)
    demand[rng.random((n, n)) > demand_density] = 0.0
    np.fill_diagonal(demand, 0.0)
    if demand.sum() == 0:
        demand[ends[0, 0], ends[0, 1]] = 10.0
    xy = rng.uniform(0, 5000, (n, 2))
    return City(name=f"rand{seed}", node_ids=[f"n{i}" for i in range(n)], xy=xy, link_ends=ends,
                link_length=length, link_speed=speed, demand=demand)


def events_in_time_order(ev: np.ndarray) -> np.ndarray:
    """A bus event log (`TransitState.bus_event_log`) sorted by time, then vehicle, then kind,
    so that the logs of two movers can be compared row by row."""
    return np.sort(ev, order=["t", "bus", "kind"])
