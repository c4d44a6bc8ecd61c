"""A small synthetic city where a good route is easy to learn and a random one is poor.

A 4 × 4 grid (200 m links, 10 m/s); all demand (30 trips/h per OD pair) lies within the top row
{0, 1, 2, 3} and within the right column {3, 7, 11, 15}; the transit centre is node 5, next to
the top row. K = 2 routes of at most 5 nodes: the best networks run along the top row and down
the right column; a random walk from node 5 mostly wanders through nodes without demand.
"""

from __future__ import annotations

import numpy as np
import pytest
import torch

from transitnet.data.city import City, DesignConstraints
from transitnet.env import RouteDesignEnv


def corridor_city(k: int = 4, n_routes: int = 2, max_nodes: int = 5) -> City:
    n = k * k
    xy = np.array([[200.0 * (i % k), 200.0 * (i // k)] for i in range(n)])
    links = []
    for i in range(n):
        r, c = divmod(i, k)
        if c + 1 < k:
            links.append((i, i + 1))
        if r + 1 < k:
            links.append((i, i + k))
    demand = np.zeros((n, n))
    for group in (list(range(k)), [k - 1 + k * r for r in range(k)]):
        for a in group:
            for b in group:
                if a != b:
                    demand[a, b] = 30.0
    return City(name=f"corridor{k}", node_ids=[f"g{i}" for i in range(n)], xy=xy,
                link_ends=np.array(links, dtype=np.int64), link_length=np.full(len(links), 200.0),
                link_speed=np.full(len(links), 10.0), demand=demand,
                link_names=[f"l{j}" for j in range(len(links))], transit_center=5,
                constraints=DesignConstraints(n_routes, 2, max_nodes))


def random_policy_returns(city, *, init: str, alpha: float, episodes: int, seed: int = 123):
    """(episode returns, R_final values) of a uniformly random masked policy."""
    env = RouteDesignEnv(city, init=init, alpha=alpha)
    rng = np.random.default_rng(seed)
    returns, finals = [], []
    for e in range(episodes):
        obs, _ = env.reset(seed=1000 + e)
        total = 0.0
        while True:
            a = int(rng.choice(np.flatnonzero(obs["action_mask"])))
            obs, r, term, _, info = env.step(a)
            total += r
            if term:
                break
        returns.append(total)
        finals.append(env.reward_config.final(info["psi"], info["sigma"], info["tau"],
                                              info["omega"]))
    return np.array(returns), np.array(finals)


@pytest.fixture
def one_torch_thread():
    """One torch thread for the test, as the commands set it (`transitnet train` calls
    `torch.set_num_threads(1)`; the trainer itself leaves the thread count alone)."""
    before = torch.get_num_threads()
    torch.set_num_threads(1)
    yield
    torch.set_num_threads(before)
