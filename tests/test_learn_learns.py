"""It learns: a few hundred PPO episodes on a small city beat a uniformly random masked policy
by a clear margin (fixed seeds; the margin is ~3x on the return, checked over seeds 0-2)."""

from __future__ import annotations

import numpy as np
import pytest

from learn_helpers import corridor_city, one_torch_thread, random_policy_returns  # noqa: F401
from transitnet.learn.decode import design_with_policy
from transitnet.learn.ppo import PPOConfig, train

pytestmark = pytest.mark.usefixtures("one_torch_thread")  # as the commands run it


def test_trained_greedy_policy_beats_random(tmp_path):
    city = corridor_city()
    rand_ret, rand_final = random_policy_returns(city, init="transit_center", alpha=1.0,
                                                 episodes=30)
    cfg = PPOConfig(city="corridor4", alpha=1.0, init="transit_center", episodes=200, seed=0,
                    n_envs=8, rollout_steps=64, minibatch_size=16, update_epochs=4)
    res = train(cfg, tmp_path / "run", city=city, tensorboard=False)
    assert res.episodes >= 200
    ret, final = [], []
    for s in range(3):
        _, info = design_with_policy(res.model, city, alpha=1.0, init="transit_center", seed=s)
        assert info["short_routes"] == 0
        ret.append(info["episode_return"])
        final.append(info["r_final"])
    # measured: random 35 / 16.7, trained (seeds 0-2) 119-126 / 29-35
    assert np.mean(ret) > 2.0 * rand_ret.mean()
    assert np.mean(final) > rand_final.mean() + 8.0
    assert (tmp_path / "run" / "policy.pt").exists() and (tmp_path / "run" / "curve.png").exists()
