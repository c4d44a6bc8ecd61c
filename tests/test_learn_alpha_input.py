"""One policy for several modal splits (issue 21): the `general_alpha` feature set (α as a 17th
node column), `train --alpha 0.3,1.0`, its α schedule, its exact resume and its refusals."""

from __future__ import annotations

import csv

import numpy as np
import pytest
import torch
from typer.testing import CliRunner

from learn_helpers import one_torch_thread  # noqa: F401  (fixture)
from transitnet.cli import app
from transitnet.data.synthetic import generate_city
from transitnet.env import RouteDesignEnv
from transitnet.env.features import ALPHA_COLUMN, n_features, reads_alpha
from transitnet.errors import TransitnetError
from transitnet.experiments.training import parse_alpha_option, train_in_folder
from transitnet.learn import load_policy
from transitnet.learn.model import ActorCritic, ModelConfig
from transitnet.learn.ppo import PPOConfig
from transitnet.learn.rollout import episode_alpha

runner = CliRunner()
pytestmark = pytest.mark.usefixtures("one_torch_thread")

MIXED = PPOConfig(city="", cities="generated:20-30", alpha=0.3, alphas="0.3,1", init="random",
                  episodes=12, n_envs=2, rollout_steps=16, minibatch_size=8, update_epochs=2,
                  checkpoint_every=2, episodes_per_city=2, seed=5, model="general_alpha")


def _same(m1, m2):
    s1, s2 = m1.state_dict(), m2.state_dict()
    return s1.keys() == s2.keys() and all(torch.equal(s1[k], s2[k]) for k in s1)


def test_the_alpha_column_is_the_envs_alpha_and_the_rest_are_the_general_features():
    city = generate_city(30, 7, "grid")
    assert (n_features("paper"), n_features("general"), n_features("general_alpha")) == (16, 16, 17)
    assert reads_alpha("general_alpha") and not reads_alpha("general")
    plain = RouteDesignEnv(city, init="random", alpha=0.3, feature_set="general")
    with_a = RouteDesignEnv(city, init="random", alpha=0.3, feature_set="general_alpha")
    assert with_a.observation_space["x"].shape == (30, 17)
    o1, _ = plain.reset(seed=4)
    o2, _ = with_a.reset(seed=4)
    assert np.array_equal(o1["x"], o2["x"][:, :16])
    assert np.allclose(o2["x"][:, ALPHA_COLUMN], 0.3)
    for _ in range(3):  # the column stays α while the route grows
        a = int(np.flatnonzero(o2["action_mask"])[0])
        o1, *_ = plain.step(a)
        o2, *_ = with_a.step(a)
    assert np.array_equal(o1["x"], o2["x"][:, :16]) and np.allclose(o2["x"][:, 16], 0.3)
    # reset(options={"alpha"}) sets the simulations' α and the column, and keeps it
    o2, _ = with_a.reset(seed=4, options={"alpha": 1.0})
    assert with_a.alpha == 1.0 and np.allclose(o2["x"][:, ALPHA_COLUMN], 1.0)
    o2, _ = with_a.reset(seed=4)
    assert with_a.alpha == 1.0 and np.allclose(o2["x"][:, ALPHA_COLUMN], 1.0)
    assert with_a.clone().features.alpha == 1.0
    with pytest.raises(TransitnetError, match="alpha must lie in"):
        with_a.reset(seed=4, options={"alpha": 1.5})


def test_the_reward_follows_the_episodes_alpha():
    """The same network earns the reward of its α: an env switched to α = 1 by reset gives
    the R_final of an env made at α = 1."""
    city = generate_city(25, 3, "radial")

    def final_reward(env, **reset):
        obs, _ = env.reset(seed=2, **reset)
        rng = np.random.default_rng(0)
        total = 0.0
        while True:
            a = int(rng.choice(np.flatnonzero(obs["action_mask"])))
            obs, r, term, trunc, info = env.step(a)
            total += r
            if term or trunc:
                return total

    made_at_1 = RouteDesignEnv(city, init="random", alpha=1.0, feature_set="general_alpha")
    switched = RouteDesignEnv(city, init="random", alpha=0.3, feature_set="general_alpha")
    at_03 = RouteDesignEnv(city, init="random", alpha=0.3, feature_set="general_alpha")
    r1 = final_reward(made_at_1)
    assert final_reward(switched, options={"alpha": 1.0}) == pytest.approx(r1, abs=1e-9)
    assert final_reward(at_03) != pytest.approx(r1, abs=1e-6)


def test_each_envs_episodes_take_the_alphas_in_turn():
    a = (0.3, 1.0)
    assert [episode_alpha(a, 0, e) for e in range(4)] == [0.3, 1.0, 0.3, 1.0]
    assert [episode_alpha(a, 1, e) for e in range(4)] == [1.0, 0.3, 1.0, 0.3]
    # at any episode index, half of 8 envs are on each α
    for e in range(5):
        assert sorted(episode_alpha(a, i, e) for i in range(8)) == [0.3] * 4 + [1.0] * 4
    assert [episode_alpha((0.2, 0.5, 1.0), 2, e) for e in range(3)] == [1.0, 0.2, 0.5]


def test_the_alpha_option_and_its_refusals():
    assert parse_alpha_option("0.3") == (0.3, "")
    assert parse_alpha_option(" 0.3 , 1.0") == (0.3, "0.3,1")
    assert MIXED.alpha_choices == (0.3, 1.0) and PPOConfig().alpha_choices == ()
    for text, msg in (("0.3,0", "alpha must lie in"), ("0.3,,1", "alpha must be a number"),
                      ("x", "alpha must be a number"), ("", "alpha must be a number"),
                      ("0.3,nan", "alpha must lie in"), ("0.5,0.50", "two or more different"),
                      (",".join(["0.5"] * 17), "at most 16 values, got 17"),
                      ("0.3," * 200_000, "at most 16 values")):
        with pytest.raises(TransitnetError, match=msg) as err:
            parse_alpha_option(text)
        assert len(str(err.value)) < 300  # the option is shown cut, whatever its size
    base = MIXED.to_dict()
    for change, msg in (({"model": "general"}, "--model general_alpha"),
                        ({"alphas": "0.3,0.3", "alpha": 0.3}, "two or more different"),
                        ({"alpha": 1.0}, "must be the first of alphas"),
                        ({"alphas": "0.3,2"}, "alpha must lie in")):
        with pytest.raises(TransitnetError, match=msg):
            PPOConfig(**{**base, **change})
    with pytest.raises(TransitnetError, match="cannot be static"):
        ModelConfig(features="general_alpha", node_features=17, static_features=(0, 16))


def test_a_run_mixing_alpha_resumes_exactly_and_reports_each_alpha(tmp_path):
    full = train_in_folder(MIXED, tmp_path / "full", tensorboard=False)
    part = train_in_folder(MIXED, tmp_path / "part", tensorboard=False, stop_after_updates=3)
    assert part.updates == 3
    resumed = train_in_folder(MIXED, tmp_path / "part", tensorboard=False, resume=True)
    assert resumed.updates == full.updates and _same(full.model, resumed.model)
    text = {k: (tmp_path / k / "city_metrics.csv").read_text() for k in ("full", "part")}
    assert text["full"] == text["part"]
    labels = {r["city"] for r in csv.DictReader(text["full"].splitlines())}
    assert {lab.rsplit("@", 1)[1] for lab in labels} == {"alpha=0.3", "alpha=1"}
    pol = load_policy(tmp_path / "full" / "policy.pt")
    assert pol.model_config.features == "general_alpha" and pol.meta["alpha"] == "0.3,1"
    # the policy designs at either α, reading the design's α
    for alpha in (0.3, 1.0):
        env = RouteDesignEnv(generate_city(22, 9, "organic"), init="random", alpha=alpha,
                             feature_set="general_alpha")
        obs, _ = env.reset(seed=0)
        assert obs["x"].shape[1] == pol.model_config.node_features == 17
        assert np.allclose(obs["x"][:, 16], alpha)
    assert ActorCritic(ModelConfig.named("general_alpha")).proj.in_features == 5


def test_train_cli_mixes_alpha_and_refuses_a_model_without_it(tmp_path):
    out = tmp_path / "run"
    res = runner.invoke(app, ["train", "--cities", "generated:20-24", "--alpha", "0.3,1.0",
                              "--init", "random", "--episodes", "4", "--model", "general_alpha",
                              "--envs", "2", "--rollout-steps", "16", "--minibatch-size", "8",
                              "--update-epochs", "1", "--out", str(out)])
    assert res.exit_code == 0, res.output
    command = (out / "config.json").read_text()
    assert "--alpha 0.3,1 " in command and "--model general_alpha" in command
    bad = runner.invoke(app, ["train", "--cities", "generated:20-24", "--alpha", "0.3,1.0",
                              "--init", "random", "--episodes", "4", "--model", "general",
                              "--out", str(tmp_path / "bad")])
    assert bad.exit_code == 2 and "--model general_alpha" in bad.output
    assert "Traceback" not in bad.output and not (tmp_path / "bad").exists()


def test_a_policy_file_whose_width_is_not_its_feature_sets_is_refused(tmp_path):
    from learned_policies import TINY, make_policy
    from transitnet.learn.policy_file import PolicyError

    p = make_policy(tmp_path / "p.pt", config=ModelConfig(**{
        **TINY.to_dict(), "features": "general_alpha", "node_features": 16}))
    with pytest.raises(PolicyError, match="16 node and 2 edge features; its feature set "
                                          "'general_alpha' has 17 and 2"):
        load_policy(p)
