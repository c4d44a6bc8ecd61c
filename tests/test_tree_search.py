"""Policy-guided tree search (`learn.tree_search`, designer `mcts`, issue 22) and what it
stands on: cloning a construction state, and learned designs that obey L_min."""

from __future__ import annotations

from dataclasses import replace

import numpy as np
import pytest

from learned_policies import make_policy
from transitnet.data.city import DesignConstraints
from transitnet.designers import DesignConfig, design
from transitnet.designers.base import MCTSConfig
from transitnet.designers.genetic import lengthen_short_routes
from transitnet.designers.learned import learned_design, tree_search_design
from transitnet.env.design_env import RouteDesignEnv


@pytest.fixture(scope="module")
def policy(tmp_path_factory):
    return make_policy(tmp_path_factory.mktemp("pol") / "policy.pt", seed=3)


def _walk(env, rng, steps):
    for _ in range(steps):
        if env.builder.done:
            break
        cand = np.flatnonzero(env.builder.mask())
        env.step(int(cand[rng.integers(cand.size)]))


def test_a_clone_continues_like_the_original_and_leaves_it_alone(city_named):
    city = city_named("bloomington")
    env = RouteDesignEnv(city, init="random", simulate=False, feature_set="general")
    env.reset(seed=4)
    _walk(env, np.random.default_rng(0), 40)  # a few routes done, one half built
    before = (env.routes, env.current_route, env.psi, env.omega,
              env.features.matrix(env.builder.mask()).copy())
    twin = env.clone()
    _walk(twin, np.random.default_rng(1), 60)  # the copy moves on ...
    assert (env.routes, env.current_route, env.psi, env.omega) == before[:4]  # ... alone
    np.testing.assert_array_equal(env.features.matrix(env.builder.mask()), before[4])
    # two clones given the same actions stay identical to the end (random starts included)
    a, b = env.clone(), env.clone()
    rng = np.random.default_rng(7)
    while not a.builder.done:
        cand = np.flatnonzero(a.builder.mask())
        assert np.array_equal(cand, np.flatnonzero(b.builder.mask()))
        act = int(cand[rng.integers(cand.size)])
        oa, ra, *_ = a.step(act)
        ob, rb, *_ = b.step(act)
        np.testing.assert_array_equal(oa["x"], ob["x"])
        assert (ra == rb) or (np.isnan(ra) and np.isnan(rb))
    assert a.routes == b.routes and len(a.routes) == city.constraints.n_routes


def test_without_simulation_a_route_end_reports_no_sigma(city_named):
    env = RouteDesignEnv(city_named("mandl"), init="random", simulate=False)
    env.reset(seed=0)
    while True:
        cand = np.flatnonzero(env.builder.mask())
        _, r, term, _, info = env.step(int(cand[0]))
        if info["reward_kind"] == "final":
            assert np.isnan(r) and info["sigma"] is None and info["tau"] is None
            assert env.last_sim is None and env.simulation_s == 0.0
            break


def test_short_routes_are_grown_to_l_min_and_long_ones_kept(city_named):
    city = city_named("mumford0")  # ask for L_min 5 (its own is 2)
    cfg = DesignConfig(init="random", min_nodes=5)
    far = int(np.argmax(city.shortest_time[0]))
    long = tuple(int(v) for v in city.shortest_path(0, far))
    assert len(long) >= 5
    given = [(3, int(city.neighbors[3][0])), long, (10, int(city.neighbors[10][0]))]
    fixed, changed = lengthen_short_routes(city, cfg, given, seed=0)
    assert changed == 2 and fixed[1] == long
    assert all(5 <= len(r) <= city.constraints.max_nodes for r in fixed)
    for old, new in ((given[0], fixed[0]), (given[2], fixed[2])):
        if set(old) <= set(new):  # grown: the two nodes are still adjacent in it
            i, j = new.index(old[0]), new.index(old[1])
            assert abs(i - j) == 1
    from transitnet.network.routes import RouteNetwork

    RouteNetwork(city, fixed).validate(DesignConstraints(3, 5, city.constraints.max_nodes))
    assert lengthen_short_routes(city, cfg, given, seed=0)[0] == fixed  # seeded


def test_mcts_is_never_below_greedy_and_stays_in_budget(policy, city_named):
    city = city_named("mandl")
    cfg = DesignConfig(init="random", alpha=1.0, policy=str(policy), progress=False,
                       mcts=MCTSConfig(simulations_per_move=6, warmup_samples=3,
                                       max_evaluations=12))
    greedy_net, greedy = learned_design(city, cfg, 2, samples=1)
    net, info = tree_search_design(city, cfg, 2)
    assert info["simulations"] <= 12 and info["warmup_simulations"] == 3
    # the greedy episode is its first warm-up candidate, simulated with the same seed
    assert info["r_final"] >= greedy["r_final"] - 1e-9
    assert info["sim_seed"] == greedy["sim_seed"]
    net.validate(DesignConstraints(6, city.constraints.min_nodes, city.constraints.max_nodes))
    again, info2 = tree_search_design(city, cfg, 2)
    assert [r.nodes for r in again.routes] == [r.nodes for r in net.routes]
    assert info2["r_final"] == info["r_final"]
    assert [r.nodes for r in design("mcts", city, cfg, 2).routes] == \
        [r.nodes for r in net.routes]
    # the budget binds: one simulation is the greedy episode alone
    one, info1 = tree_search_design(city, replace(cfg, mcts=replace(cfg.mcts,
                                                                    max_evaluations=1)), 2)
    assert info1["simulations"] == 1
    assert [r.nodes for r in one.routes] == [r.nodes for r in greedy_net.routes]


def test_mcts_with_root_noise_is_seeded(policy, city_named):
    city = city_named("mandl")
    cfg = DesignConfig(init="random", alpha=0.3, policy=str(policy), progress=False,
                       mcts=MCTSConfig(simulations_per_move=4, warmup_samples=1,
                                       max_evaluations=8, dirichlet_alpha=0.3))
    a = tree_search_design(city, cfg, 5)[0]
    b = tree_search_design(city, cfg, 5)[0]
    assert [r.nodes for r in a.routes] == [r.nodes for r in b.routes]


def test_design_command_searches_at_a_budget(policy, tmp_path, data_dir):
    import json

    from typer.testing import CliRunner

    from transitnet.cli import app

    run = CliRunner().invoke
    base = ["design", "--city", "mandl", "--alpha", "0.3", "--init", "random", "--seed", "1"]
    res = run(app, base + ["--policy", str(policy), "--search", "mcts", "--sim-budget", "9",
                           "--out", str(tmp_path / "m.json"), "--json", str(tmp_path / "m.info")])
    assert res.exit_code == 0, res.output
    got = json.loads((tmp_path / "m.info").read_text())
    assert got["search"] == "mcts" and 1 <= got["design"]["simulations"] <= 9
    assert "policy-guided tree search" in res.output
    res = run(app, base + ["--search", "genetic", "--sim-budget", "30",
                           "--out", str(tmp_path / "g.json"), "--json", str(tmp_path / "g.info")])
    assert res.exit_code == 0, res.output
    got = json.loads((tmp_path / "g.info").read_text())
    assert got["policy"] is None and got["design"]["simulations"] == 30
    for extra, message in ((["--policy", str(policy), "--sim-budget", "9"], "give --search"),
                           (["--search", "genetic"], "needs --sim-budget"),
                           (["--search", "mcts", "--sim-budget", "9"], "--policy is needed"),
                           (["--policy", str(policy), "--search", "mcts", "--samples", "3"],
                            "give one"),
                           (["--search", "tabu", "--sim-budget", "9"], "unknown search 'tabu'")):
        bad = run(app, base + extra + ["--out", str(tmp_path / "x.json")])
        assert bad.exit_code == 2 and message in bad.output, (extra, bad.output)
        assert not (tmp_path / "x.json").exists()


def test_mcts_with_rollouts_spends_its_budget_and_no_more(policy, city_named):
    city = city_named("mandl")
    cfg = DesignConfig(init="random", alpha=1.0, policy=str(policy), progress=False,
                       mcts=MCTSConfig(simulations_per_move=4, warmup_samples=2,
                                       max_evaluations=15, rollout_mix=0.5))
    net, info = tree_search_design(city, cfg, 1)
    # every expanded leaf is rolled out to a complete network: the budget is used up
    assert info["simulations"] == 15
    again, info2 = tree_search_design(city, cfg, 1)
    assert [r.nodes for r in again.routes] == [r.nodes for r in net.routes]
    assert info2["r_final"] == info["r_final"] and info2["forwards"] == info["forwards"]
    wide = replace(cfg, mcts=replace(cfg.mcts, max_evaluations=None))
    assert tree_search_design(city, wide, 1)[1]["simulations"] >= 15


def test_simulations_per_move_spend_the_budget_by_hand():
    assert MCTSConfig(max_evaluations=2000).moves_for(16, 14) == 9  # round(2000 / 224)
    assert MCTSConfig(max_evaluations=100).moves_for(16, 14) == 4  # at least 4
    assert MCTSConfig(max_evaluations=10 ** 6).moves_for(16, 14) == 32  # at most 32
    assert MCTSConfig().moves_for(16, 14) == 16  # no budget
    assert MCTSConfig(max_evaluations=2000, rollout_mix=0.0).moves_for(16, 14) == 16
    assert MCTSConfig(max_evaluations=2000, simulations_per_move=3).moves_for(16, 14) == 3
