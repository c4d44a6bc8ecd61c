"""The route-design MDP as a Gymnasium environment (paper §3.2, docs/model.md §15).

One episode builds a network of K routes node by node (see `construction`). Each step appends
one node (the action, a node index) to the route under construction:

- a step that does not end the route earns R_partial = β0 Ψ − β1 ω (Ψ, ω over the completed
  routes plus the partial route, from the incremental trackers);
- a step that ends the route (it reached L_max nodes, or its frontier has no admissible
  neighbour left) earns R_final = β3 Ψ + β4 σ − β5 τ − β6 ω from a simulation of all routes
  built so far, minus β2 (1 − |r_k|/L_max) when the route is shorter than L_max. The next route
  then starts by itself (transit centre or a seeded random node); after K routes the episode
  terminates.

`info` reports the parts of every reward: psi, omega, sigma, tau (None on partial steps, where
there is no simulation), penalty, reward_kind ("partial" | "final"), and where the construction
stands. Rewards are not normalised here (that is the learner's job).

Observation (a Dict): `x` node features (n × 16 float32, see `features`), `edge_index` directed
edge list (2 × 2m int64), `edge_attr` (2m × 2 float32: length, free-flow speed, min-max scaled)
and `action_mask` (n int8). A masked action raises `InvalidActionError` (a `TransitnetError`
and a `ValueError`); with `invalid_action="ignore"` it is instead a no-op with reward 0 and
`info["invalid_action"] = True`, for tools that sample the raw action space without the mask
(Gymnasium's env checker does).

Routes below L_min: a route ends at a dead end however short (paper §3.2), so in a city that
requires more than 2 nodes per route (`min_nodes`, the city's constraint unless given; Mumford:
10..12) an episode can build a route shorter than that. The environment does not change the
construction; it reports it: `info["below_min_nodes"]` is True on the step that ends such a route
(False on every other step), and `env.network()` then fails `validate(city.constraints)`. The
short-route penalty β2 (1 − |r_k|/L_max) is the learner's incentive to avoid it.

Dead starts cannot happen (see `construction`): random starts are drawn from nodes that have a
road link, and a transit centre without one is rejected at construction.
"""

from __future__ import annotations

import copy
import math
import time
import warnings
from functools import lru_cache

import gymnasium as gym
import numpy as np
from gymnasium import spaces

from transitnet.data.city import City
from transitnet.env.construction import INITS, InvalidActionError, RouteBuilder
from transitnet.env.features import FeatureState, edge_features, n_features
from transitnet.env.reward import RewardConfig, sigma_tau
from transitnet.errors import TransitnetError
from transitnet.sim.scenario import validate_scenario

INVALID_ACTION_MODES = ("raise", "ignore")


@lru_cache(maxsize=8)
def _load_named_city(name: str) -> City:
    from transitnet.data import load_city

    with warnings.catch_warnings():
        warnings.simplefilter("ignore", UserWarning)
        return load_city(name)


def resolve_city(city) -> City:
    """A City, or a registry name / city folder to load.

    A name is read from disk once per process, but every call gets its own deep copy: a caller
    that changes its city (`city.demand *= 3`) must not change the city of every other
    environment and worker that named the same dataset.
    """
    if isinstance(city, City):
        return city
    if isinstance(city, str):
        from transitnet.data.loaders import emit_data_warnings

        loaded = copy.deepcopy(_load_named_city(city))
        emit_data_warnings(loaded)  # every caller hears of the repairs (the CLI says them once)
        return loaded
    raise TransitnetError(f"city must be a City or a dataset name/folder, got {type(city).__name__}")


class RouteDesignEnv(gym.Env):
    """Design K bus routes node by node; terminal reward from a simulation after each route.

    Parameters: `city` (City or dataset name), `n_routes` K, `max_nodes` L_max and `min_nodes`
    L_min (default: the city's design constraints, K = 16, L_max = 14, L_min = 2 on Bloomington;
    L_min is only reported, see the module docstring), `init` ("transit_center" | "random"), `alpha` (modal
    split of the simulations), `sim_mode` ("fast" | "uxsim"), `sim_seed` (the simulations' seed,
    fixed so a network always earns the same reward), `sim_config` (a `transitnet.sim.SimConfig`),
    `reward` (RewardConfig), `invalid_action` ("raise" | "ignore"), `mask_rule` ("paper" |
    "fresh_first", see `construction`), `feature_set` ("paper" | "general", see `features`),
    `simulate` (False: no route-end simulation; a route end then earns NaN and reports σ, τ as
    None, for searches that score complete networks themselves and count their simulations).
    """

    metadata = {"render_modes": []}

    def __init__(self, city="bloomington", *, n_routes: int | None = None,
                 max_nodes: int | None = None, min_nodes: int | None = None,
                 init: str = "transit_center", alpha: float = 0.3, sim_mode: str = "fast",
                 sim_seed: int = 0, sim_config=None, reward: RewardConfig | None = None,
                 invalid_action: str = "raise", render_mode: str | None = None,
                 mask_rule: str = "paper", feature_set: str = "paper",
                 simulate: bool = True):
        super().__init__()
        if init not in INITS:
            raise TransitnetError(f"unknown init {init!r}; choose one of {', '.join(INITS)}")
        if invalid_action not in INVALID_ACTION_MODES:
            raise TransitnetError(f"invalid_action must be 'raise' or 'ignore', got {invalid_action!r}")
        # the simulations' scenario, checked by the one rule every entry point uses
        alpha, sim_seed, sim_mode, _ = validate_scenario(
            alpha, sim_seed, sim_mode, getattr(sim_config, "uxsim_engine", "python"))
        if render_mode is not None:
            raise TransitnetError("RouteDesignEnv has no render modes")
        self.city = resolve_city(city)
        self.builder = RouteBuilder(self.city, n_routes=n_routes, max_nodes=max_nodes, init=init,
                                    min_nodes=min_nodes, mask_rule=mask_rule)
        self.mask_rule = self.builder.mask_rule
        self.n_routes = self.builder.n_routes
        budget = getattr(sim_config, "fleet_budget", None)
        if budget is not None and budget < self.n_routes:  # the last routes could never run
            raise TransitnetError(f"fleet budget {budget} is below the {self.n_routes} routes "
                                  f"to design (every route needs a vehicle)")
        self.max_nodes = self.builder.max_nodes
        self.min_nodes = self.builder.min_nodes
        self.init = init
        self.alpha = float(alpha)
        self.sim_mode = sim_mode
        self.sim_seed = int(sim_seed)
        self.sim_config = sim_config
        self.reward_config = reward or RewardConfig()
        self.invalid_action = invalid_action
        self.simulate = bool(simulate)
        self.render_mode = None

        c = self.city
        n, m2 = c.n_nodes, 2 * c.n_links
        self._edge_index = np.asarray(c.directed_edges, dtype=np.int64)
        self._edge_attr = edge_features(c, feature_set)
        self.features = FeatureState(c, feature_set, self.alpha)
        self.feature_set = feature_set
        self.observation_space = spaces.Dict({
            "x": spaces.Box(0.0, 1.0, shape=(n, n_features(feature_set)), dtype=np.float32),
            "edge_index": spaces.Box(0, max(n - 1, 0), shape=(2, m2), dtype=np.int64),
            "edge_attr": spaces.Box(0.0, 1.0, shape=(m2, 2), dtype=np.float32),
            "action_mask": spaces.MultiBinary(n),
        })
        self.action_space = spaces.Discrete(n)
        self._coverage = None
        self._overlap = None
        self._started = False
        self.last_sim = None  # SimulationResult of the latest route end
        self.simulation_s = 0.0  # wall time of every route-end simulation so far (timings)

    # ----- helpers ---------------------------------------------------------------------------
    @property
    def routes(self) -> list[tuple[int, ...]]:
        """Completed routes so far (node-index tuples)."""
        return list(self.builder.routes)

    @property
    def current_route(self) -> list[int]:
        return list(self.builder.current)

    @property
    def psi(self) -> float:
        """Ψ (demand coverage) of the routes so far, the route under construction included."""
        return float(self._coverage.value)

    @property
    def omega(self) -> float:
        """ω (route overlap) of the routes so far, the route under construction included."""
        return float(self._overlap.value)

    @property
    def edge_index(self) -> np.ndarray:
        """The directed edge list (2 × 2m int64) of every observation (read-only by contract)."""
        return self._edge_index

    @property
    def edge_attr(self) -> np.ndarray:
        """The edge features (2m × 2 float32) of every observation (read-only by contract)."""
        return self._edge_attr

    def clone(self) -> "RouteDesignEnv":
        """An independent copy of the episode so far, for tree search: stepping the copy leaves
        this one unchanged. The city, graph and static features are shared (read-only), the
        construction, trackers, features and random state copied."""
        if not self._started:
            raise TransitnetError("clone() before reset()")
        new = copy.copy(self)
        new._np_random = copy.deepcopy(self.np_random)
        new.builder = self.builder.clone(new._np_random)
        new.features = self.features.clone()
        new._coverage, new._overlap = self._coverage.copy(), self._overlap.copy()
        new.last_sim = None
        return new

    def action_masks(self) -> np.ndarray:
        """Current mask as bool (the sb3-contrib MaskablePPO convention)."""
        return self.builder.mask()

    def network(self):
        """The completed routes as a `RouteNetwork`."""
        from transitnet.network.routes import RouteNetwork

        return RouteNetwork(self.city, self.builder.routes)

    def _obs(self, mask: np.ndarray) -> dict:
        return {
            "x": self.features.matrix(mask),
            "edge_index": self._edge_index.copy(),
            "edge_attr": self._edge_attr.copy(),
            "action_mask": mask.astype(np.int8),
        }

    def _begin_route(self, start: int) -> None:
        self.features.add_current(start)
        self._coverage.start_route(start)
        self._overlap.start_route(start)

    def _base_info(self) -> dict:
        return {
            "psi": float(self._coverage.value),
            "omega": float(self._overlap.value),
            "sigma": None,
            "tau": None,
            "penalty": 0.0,
            "reward_kind": "none",
            "route_index": len(self.builder.routes),
            "route_length": len(self.builder.current),
            "route_ended": False,
            "below_min_nodes": False,
            "routes_done": len(self.builder.routes),
            "invalid_action": False,
        }

    # ----- Gymnasium API ---------------------------------------------------------------------
    def reset(self, *, seed: int | None = None, options: dict | None = None):
        """A new episode; `options={"routes": [...]}` starts from a partial network (those
        routes built, the rest of K to build: a policy then completes or rebuilds a network);
        `options={"alpha": a}` sets the modal split of this and later episodes (one env serves a
        training run that mixes α; the α feature of `general_alpha` follows it)."""
        if options and "alpha" in options:
            from transitnet.network.service import validate_alpha

            self.alpha = float(validate_alpha(options["alpha"]))
            self.features.alpha = self.alpha
        super().reset(seed=seed)
        from transitnet.network.coverage import CoverageTracker, OverlapTracker

        self._started = False  # until this reset has succeeded (a refused partial network)
        self.features.reset()
        self._coverage = CoverageTracker(self.city)
        self._overlap = OverlapTracker(self.city)
        built = self._partial_routes(options)
        start = self.builder.reset(self.np_random, built)  # refuses K or more routes first
        for r in built:  # a partial network: its routes count as built and completed
            self._coverage.add_route(r)
            self._overlap.add_route(r)
            for v in r:
                self.features.add_current(v)
            self.features.complete_route(r)
        self._begin_route(start)
        self._started = True
        self.last_sim = None
        info = self._base_info()
        info["start_node"] = int(start)
        return self._obs(self.builder.mask()), info

    def _partial_routes(self, options) -> list[tuple[int, ...]]:
        """`reset(options={"routes": [...]})`: routes already built (node indices), each a
        simple path of the road graph within L_max; the episode builds the rest of K."""
        routes = (options or {}).get("routes") or []
        if not routes:
            return []
        from transitnet.network.routes import Route, RouteNetwork
        from transitnet.data.city import DesignConstraints

        rs = [tuple(int(v) for v in r) for r in routes]  # their count: `builder.reset` checks
        RouteNetwork(self.city, [Route(r) for r in rs]).validate(
            DesignConstraints(len(rs), 2, self.max_nodes))
        return rs

    def step(self, action):
        if not self._started:
            raise InvalidActionError("call reset() before step()")
        try:
            a = int(action)
        except (TypeError, ValueError):
            raise InvalidActionError(f"action must be a node index, got {action!r}") from None
        if self.builder.done:
            raise InvalidActionError("the episode is over (all routes are built); call reset()")
        mask = self.builder.mask()
        if not (0 <= a < mask.size and mask[a]):
            if self.invalid_action == "ignore":
                info = self._base_info()
                info["invalid_action"] = True
                return self._obs(mask), 0.0, False, False, info
            self.builder.add(a)  # raises InvalidActionError with the admissible set
        k = len(self.builder.routes)
        ended, finished, next_start = self.builder.add(a)
        self._coverage.extend(a)
        self._overlap.extend(a)
        cfg = self.reward_config
        if not ended:
            self.features.add_current(a)
            info = self._base_info()
            info["reward_kind"] = "partial"
            reward = cfg.partial(info["psi"], info["omega"])
        else:
            self._coverage.end_route()
            self._overlap.end_route()
            psi, omega = float(self._coverage.value), float(self._overlap.value)
            penalty = cfg.short_penalty(len(finished), self.max_nodes)
            if self.simulate:
                t0 = time.perf_counter()
                sigma, tau = self._simulate()
                self.simulation_s += time.perf_counter() - t0
                reward = cfg.final(psi, sigma, tau, omega) - penalty
            else:  # a search that scores complete networks itself
                sigma = tau = None
                reward = math.nan
            self.features.complete_route(finished)
            if next_start is not None:
                self._begin_route(next_start)
            info = self._base_info()
            info.update(psi=psi, omega=omega, sigma=sigma, tau=tau, penalty=penalty,
                        reward_kind="final", route_index=k, route_length=len(finished),
                        route_ended=True, route=[int(v) for v in finished],
                        below_min_nodes=self.builder.short_of_min(finished))
            if next_start is not None:
                info["start_node"] = int(next_start)
        terminated = self.builder.done
        return self._obs(self.builder.mask()), float(reward), terminated, False, info

    def _simulate(self) -> tuple[float, float]:
        from transitnet.network.routes import RouteNetwork
        from transitnet.sim import evaluate

        net = RouteNetwork(self.city, self.builder.routes)
        kwargs = {} if self.sim_config is None else {"config": self.sim_config}
        res = evaluate(self.city, net, alpha=self.alpha, mode=self.sim_mode, seed=self.sim_seed,
                       **kwargs)
        self.last_sim = res
        return sigma_tau(res)
