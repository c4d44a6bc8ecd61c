"""A small hand-built city for the design-environment tests.

    0 —— 1 —— 2        x = 100·col, y = 100·row; transit centre = node 1
    |    |    |
    3 —— 4 —— 5
"""

from __future__ import annotations

import numpy as np

from transitnet.data.city import City, DesignConstraints

LINKS = [(0, 1), (1, 2), (0, 3), (1, 4), (2, 5), (3, 4), (4, 5)]
LENGTHS = [100.0, 200.0, 100.0, 150.0, 100.0, 100.0, 300.0]
SPEEDS = [10.0, 10.0, 20.0, 10.0, 15.0, 10.0, 10.0]
DEMAND = np.array([
    [0, 5, 0, 2, 0, 1],
    [3, 0, 4, 0, 2, 0],
    [0, 1, 0, 0, 0, 6],
    [2, 0, 0, 0, 3, 0],
    [0, 2, 0, 1, 0, 4],
    [1, 0, 3, 0, 2, 0],
], dtype=float)
# row sums 8 9 7 5 7 6, column sums 6 8 7 3 7 11 -> reference 11; total 42


def hand_city(n_routes: int = 2, max_nodes: int = 3) -> City:
    xy = np.array([[100.0 * (i % 3), 100.0 * (i // 3)] for i in range(6)])
    return City(
        name="grid6", node_ids=[f"n{i}" for i in range(6)], xy=xy,
        link_ends=np.array(LINKS, dtype=np.int64), link_length=np.array(LENGTHS),
        link_speed=np.array(SPEEDS), demand=DEMAND.copy(),
        link_names=[f"l{k}" for k in range(len(LINKS))], transit_center=1,
        constraints=DesignConstraints(n_routes, 2, max_nodes))
