"""Small hand-drawn cities for the network tests (built directly, no files)."""

from __future__ import annotations

import numpy as np

from transitnet.data.city import City, DesignConstraints


def toy_city() -> City:
    """Six nodes, link times in seconds (length = 10 × time, speed 10 m/s):

        A --100-- B --100-- C --100-- D
                  |         |
                  50        50
                  |         |
                  E --100-- F

    Demand (trips/h): A→D 40, A→F 20, E→D 10, D→A 30, E→F 25 (total 125).
    """
    ids = ["A", "B", "C", "D", "E", "F"]
    ends = np.array([[0, 1], [1, 2], [2, 3], [1, 4], [4, 5], [2, 5]])
    times = np.array([100.0, 100.0, 100.0, 50.0, 100.0, 50.0])
    demand = np.zeros((6, 6))
    for (o, d), v in {("A", "D"): 40, ("A", "F"): 20, ("E", "D"): 10, ("D", "A"): 30,
                      ("E", "F"): 25}.items():
        demand[ids.index(o), ids.index(d)] = v
    xy = np.array([[0, 0], [1, 0], [2, 0], [3, 0], [1, -1], [2, -1]], dtype=float) * 1000
    return City(name="toy", node_ids=ids, xy=xy, link_ends=ends, link_length=times * 10.0,
                link_speed=np.full(6, 10.0), demand=demand, link_names=[f"l{i}" for i in range(6)],
                constraints=DesignConstraints(2, 2, 4))


def grid_city(rows: int = 4, cols: int = 5, seed: int = 0) -> City:
    """A rows×cols grid with varied link times and integer demand (exact float sums)."""
    rng = np.random.default_rng(seed)
    n = rows * cols
    ends = []
    for r in range(rows):
        for c in range(cols):
            i = r * cols + c
            if c + 1 < cols:
                ends.append((i, i + 1))
            if r + 1 < rows:
                ends.append((i, i + cols))
    ends = np.array(ends)
    times = rng.integers(30, 200, len(ends)).astype(float)
    demand = rng.integers(0, 20, (n, n)).astype(float)
    demand[rng.random((n, n)) < 0.4] = 0.0
    np.fill_diagonal(demand, 0.0)
    xy = np.array([[c * 500.0, r * 500.0] for r in range(rows) for c in range(cols)])
    return City(name="grid", node_ids=[str(i + 1) for i in range(n)], xy=xy, link_ends=ends,
                link_length=times * 10.0, link_speed=np.full(len(ends), 10.0), demand=demand,
                link_names=[f"l{i}" for i in range(len(ends))],
                constraints=DesignConstraints(4, 2, 8))


def random_walk(city: City, start: int, choices: list[int]) -> list[int]:
    """A simple walk: from `start`, take neighbour choices[i] mod (#unvisited neighbours)."""
    walk = [start % city.n_nodes]
    seen = {walk[0]}
    for ch in choices:
        nb = [int(v) for v in city.neighbors[walk[-1]] if int(v) not in seen]
        if not nb:
            break
        v = nb[ch % len(nb)]
        walk.append(v)
        seen.add(v)
    return walk
