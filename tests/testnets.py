"""Seeded random-walk route networks for the tests, the fast-vs-UXsim agreement check and the
benchmarks (which put tests/ on their path).

(The design helpers have their own `random_walk` designer; this one only needs to be small,
seeded and valid: K routes, each a simple walk of up to `max_nodes` nodes from a random start.)
"""

from __future__ import annotations

import numpy as np


def random_walk_routes(city, seed: int, n_routes: int = 16, max_nodes: int = 14,
                       min_nodes: int = 2) -> list[tuple[int, ...]]:
    rng = np.random.default_rng(np.random.SeedSequence([int(seed), 0x5EED]))
    nbrs = city.neighbors
    routes = []
    while len(routes) < n_routes:
        route = [int(rng.integers(city.n_nodes))]
        seen = {route[0]}
        while len(route) < max_nodes:
            cand = [int(v) for v in nbrs[route[-1]] if int(v) not in seen]
            if not cand:
                break
            v = cand[int(rng.integers(len(cand)))]
            route.append(v)
            seen.add(v)
        if len(route) >= min_nodes:
            routes.append(tuple(route))
    return routes


def random_walk_network(city, seed: int, n_routes: int = 16, max_nodes: int = 14):
    from transitnet.network.routes import RouteNetwork

    routes = random_walk_routes(city, seed, n_routes, max_nodes)
    return RouteNetwork(city, routes)
