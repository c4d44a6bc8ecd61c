"""The design environment: the paper's route-design MDP as a Gymnasium environment.

`gymnasium.make("transitnet/RouteDesign-v0", city="bloomington", init="random", alpha=1.0)`
or `RouteDesignEnv(...)` directly. `RouteBuilder` holds the construction rules shared with the
heuristic designers; `RewardConfig` the coefficients β0..β6.
"""

import gymnasium as _gym

from transitnet.env.construction import INITS, InvalidActionError, RouteBuilder, build_with_policy
from transitnet.env.design_env import RouteDesignEnv, resolve_city
from transitnet.env.features import FEATURE_NAMES, N_FEATURES, FeatureState, edge_features
from transitnet.env.reward import RewardConfig, sigma_tau, terminal_reward

ENV_ID = "transitnet/RouteDesign-v0"

if ENV_ID not in _gym.registry:
    _gym.register(id=ENV_ID, entry_point="transitnet.env.design_env:RouteDesignEnv",
                  disable_env_checker=False)

__all__ = ["ENV_ID", "RouteDesignEnv", "RouteBuilder", "InvalidActionError", "RewardConfig",
           "FeatureState", "FEATURE_NAMES", "N_FEATURES", "INITS", "edge_features",
           "terminal_reward", "sigma_tau", "build_with_policy", "resolve_city"]
