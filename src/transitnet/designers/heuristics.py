"""The paper's baselines (§4.2): real-world routes and three constructive heuristics.

The constructive heuristics run the environment's construction rules (`RouteBuilder`: same K,
L_max, start rule, admissible set and automatic termination) and differ only in how they pick
the next node among the admissible candidates C_t:

- `random_walk`: uniformly at random;
- `greedy_demand`: argmax of s(i) = Σ_{j∈r_k} (D_ij + D_ji), the demand between the candidate
  and the nodes already on the current route;
- `greedy_shortest`: the candidate whose link from the frontier is shortest (metres).

Every route has at least L_min nodes (`DesignConfig.min_nodes`, the city's constraint unless
given): a route that dead-ends shorter is built again (see `construction.build_with_policy`), and
a clear `TransitnetError` is raised when a rule cannot reach L_min, so a designer never returns a
network that breaks the city's constraints. With L_min = 2 (Bloomington) this never triggers.

Ties are broken uniformly at random with the designer's seed, which also draws the random starts.
With `init="transit_center"` the greedy rules look only at the current route, so every route
starting at the centre follows the same deterministic choices wherever scores are untied: that is
the baselines as the paper defines them.
"""

from __future__ import annotations

import numpy as np

from transitnet.data.city import City
from transitnet.designers.base import DesignConfig, register
from transitnet.env.construction import RouteBuilder, build_with_policy
from transitnet.errors import TransitnetError


def _pick_max(scores: np.ndarray, cand: np.ndarray, rng: np.random.Generator) -> int:
    best = np.flatnonzero(scores >= scores.max() - 1e-12 * max(1.0, abs(scores.max())))
    return int(cand[best[rng.integers(best.size)]] if best.size > 1 else cand[best[0]])


def choose_random(builder: RouteBuilder, cand: np.ndarray, rng: np.random.Generator) -> int:
    return int(cand[rng.integers(cand.size)])


def make_choose_demand(city: City):
    d = city.demand  # zero diagonal (City enforces it)
    sym = d + d.T

    def choose(builder: RouteBuilder, cand: np.ndarray, rng: np.random.Generator) -> int:
        cur = np.asarray(builder.current, dtype=np.int64)
        scores = sym[np.ix_(cand, cur)].sum(axis=1)
        return _pick_max(scores, cand, rng)

    return choose


def make_choose_shortest(city: City):
    lid, length = city.link_id_matrix, np.asarray(city.link_length, dtype=float)

    def choose(builder: RouteBuilder, cand: np.ndarray, rng: np.random.Generator) -> int:
        scores = -length[lid[builder.frontier, cand]]
        return _pick_max(scores, cand, rng)

    return choose


def construct(city: City, config: DesignConfig, seed: int, choose):
    """Routes (node tuples) from one run of the construction with `choose`."""
    cfg = config.resolved(city)
    builder = RouteBuilder(city, n_routes=cfg.n_routes, max_nodes=cfg.max_nodes, init=cfg.init,
                           min_nodes=cfg.min_nodes)
    return build_with_policy(builder, np.random.default_rng(seed), choose)


def _network(city: City, routes):
    from transitnet.network.routes import Route, RouteNetwork

    return RouteNetwork(city, [Route(r, f"route {k + 1}") for k, r in enumerate(routes)])


@register("real_world")
def real_world(city: City, config: DesignConfig, seed: int):
    """The city's existing routes (the road walks the buses drive); config and seed unused."""
    from transitnet.network.routes import RouteNetwork

    if not city.existing_routes:
        raise TransitnetError(f"{city.name} has no existing routes (existing_routes.json)")
    return RouteNetwork.existing(city)


@register("random_walk")
def random_walk(city: City, config: DesignConfig, seed: int):
    return _network(city, construct(city, config, seed, choose_random))


@register("greedy_demand")
def greedy_demand(city: City, config: DesignConfig, seed: int):
    return _network(city, construct(city, config, seed, make_choose_demand(city)))


@register("greedy_shortest")
def greedy_shortest(city: City, config: DesignConfig, seed: int):
    return _network(city, construct(city, config, seed, make_choose_shortest(city)))
