"""Designing with a policy: greedy and best-of-N decoding in the training environment."""

from __future__ import annotations

import torch

from env_helpers import hand_city
from transitnet.env.reward import terminal_reward
from transitnet.learn import ActorCritic, ModelConfig
from transitnet.learn.decode import design_with_policy


def _model(seed=0):
    torch.manual_seed(seed)
    return ActorCritic(ModelConfig.named("default"))


def test_greedy_is_deterministic_and_valid():
    city = hand_city(3, 4)
    m = _model()
    net1, info1 = design_with_policy(m, city, alpha=1.0, init="random", seed=5)
    net2, info2 = design_with_policy(m, city, alpha=1.0, init="random", seed=5)
    assert net1.routes == net2.routes and info1 == info2
    assert len(net1.routes) == 3 and all(2 <= len(r) <= 4 for r in net1.routes)
    assert info1["greedy"] and info1["samples"] == 1 and info1["fast_simulations"] == 3
    value, _, _ = terminal_reward(city, net1, alpha=1.0)
    assert abs(value - info1["r_final"]) < 1e-9  # R_final of the network, from the evaluator


def test_best_of_n_picks_the_highest_r_final():
    city = hand_city(3, 4)
    m = _model(1)
    net, info = design_with_policy(m, city, alpha=1.0, init="random", seed=2, samples=6)
    assert info["samples"] == 6 and info["fast_simulations"] == 18 and not info["greedy"]
    assert len(info["r_finals"]) == 6 and len(set(info["r_finals"])) > 1  # samples differ
    assert info["r_final"] == max(info["r_finals"])
    assert info["r_finals"].index(info["r_final"]) == info["sample"]
    value, _, _ = terminal_reward(city, net, alpha=1.0)
    assert abs(value - info["r_final"]) < 1e-9
    net2, info2 = design_with_policy(m, city, alpha=1.0, init="random", seed=2, samples=6)
    assert net2.routes == net.routes and info2 == info  # seeded
    _, info3 = design_with_policy(m, city, alpha=1.0, init="random", seed=3, samples=6)
    assert info3["r_finals"] != info["r_finals"]
