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


def test_the_critic_calibration_is_the_ridge_fit_of_all_rows_added_so_far():
    from transitnet.learn.tree_search import _Calibration

    rng = np.random.default_rng(0)
    cal = _Calibration(ridge=1e-3)
    rows, ys = [], []
    for ep in range(5):  # episodes of different lengths and outcomes
        st = [(float(v), float(p)) for v, p in rng.uniform(-1, 1, size=(3 + ep, 2))]
        r = float(rng.uniform(20, 40))
        cal.add(st, r)
        rows += st
        ys += [r] * len(st)
    v, p = np.array(rows).T
    x = np.stack([np.ones_like(v), v, p, v * p], axis=1)
    a = x.T @ x + 1e-3 * len(ys) * np.diag([0.0, 1.0, 1.0, 1.0])
    coef = np.linalg.solve(a, x.T @ np.array(ys))
    np.testing.assert_allclose(cal.coef, coef, rtol=1e-9, atol=1e-9)
    assert cal(0.5, 0.25) == pytest.approx(coef @ [1, 0.5, 0.25, 0.125])
    cal.add([], 99.0)  # an episode whose states were all known adds nothing
    np.testing.assert_allclose(cal.coef, coef, rtol=1e-9, atol=1e-9)


def _search(policy, city, **mcts):
    from transitnet.designers.learned import _open_policy
    from transitnet.learn.tree_search import TreeSearch

    cfg = DesignConfig(init="random", alpha=0.3, policy=str(policy), progress=False)
    opened, mask_rule = _open_policy(city, cfg)
    ts = TreeSearch(opened.loaded.model, opened.city, alpha=0.3, init="random", seed=3,
                    sim_seed=1003, config=MCTSConfig(**mcts), mask_rule=mask_rule)
    ts.model.eval()
    ts.env.reset(seed=3)
    return ts


def _greedy_completion(ts, env):
    env = env.clone()
    while not env.builder.done:
        logp, _, _ = ts.pv([env])
        env.step(int(np.argmax(logp[0])))
    return tuple(tuple(r) for r in env.builder.routes)


def test_a_rollout_that_meets_an_earlier_greedy_path_takes_its_network(policy, city_named):
    from transitnet.learn.tree_search import _Node

    ts = _search(policy, city_named("mandl"))
    ts._episode(greedy=True)  # the greedy episode: every state on it knows its completion
    greedy_key = next(iter(ts.evaluated))
    # a leaf on the greedy path, 5 steps in: its rollout needs no forward and no simulation
    env, t = ts.env.clone(), ts._trie
    for _ in range(5):
        logp, _, _ = ts.pv([env])
        a = int(np.argmax(logp[0]))
        env.step(a)
        t = t.child(a)
    assert t.result is not None and t.result[0] == greedy_key
    forwards, sims = ts.pv.forwards, ts.simulations
    on_path = _Node(prior=1.0, env=env, trie=t, step=5)
    assert ts._rollouts([on_path]) == [ts.evaluated[greedy_key]]
    assert (ts.pv.forwards, ts.simulations) == (forwards, sims)
    # a leaf off the path: its rollout is the policy's greedy completion of it, computed
    off = ts.env.clone()
    cand = np.flatnonzero(off.builder.mask())
    logp, _, _ = ts.pv([off])
    a = int(cand[np.argsort(logp[0][cand])[0]])  # the least likely first node
    off.step(a)
    expected = _greedy_completion(ts, off)
    leaf = _Node(prior=1.0, env=off, trie=ts._trie.child(a), step=1)
    (r,) = ts._rollouts([leaf])
    assert r == ts.evaluated[expected] and ts.simulations == sims + (expected != greedy_key)
    assert leaf.trie.result[0] == expected  # ... and now known to the next rollout


def test_one_round_expands_distinct_leaves_in_batched_waves(policy, city_named):
    from transitnet.learn.tree_search import _Node

    ts = _search(policy, city_named("mandl"), rollout_mix=0.0)
    ts._episode(greedy=True)
    root = _Node(prior=1.0, env=ts.env.clone(), trie=ts._trie)
    ts._expand([root])
    calls = []
    orig = ts.pv.__call__

    class Counting:
        forwards = 0

        def __call__(self, envs):
            calls.append(len(envs))
            return orig(envs)

    ts.pv = Counting()
    ts._round(root, 12)

    def expanded(node):
        return [c for c in node.children.values() if c.env is not None] + \
            [g for c in node.children.values() for g in expanded(c)]

    got = expanded(root)
    assert len(got) == 12 and len({id(n) for n in got}) == 12
    assert not any(n.pending for n in got)
    assert root.visits == 12 == sum(c.visits for c in root.children.values())  # 12 descents
    assert sum(calls) == 12 and len(calls) < 12  # batched: fewer forwards than leaves
    # virtual losses are all undone: a node's visits are its own backup and its children's
    for n in got:
        assert n.visits == 1 + sum(c.visits for c in n.children.values())


def test_under_a_fleet_budget_every_search_scores_the_budgeted_network(policy, city_named):
    """The winner is what the budget rewards: the R_final a search reports for its design is
    the fast R_final of that network held to the fleet budget (not the unbudgeted one)."""
    from transitnet.env.reward import terminal_reward
    from transitnet.sim import SimConfig

    city = city_named("mandl")
    tight = SimConfig(fleet_budget=6)
    cfg = DesignConfig(init="random", alpha=1.0, policy=str(policy), progress=False,
                       sim_config=tight,
                       mcts=MCTSConfig(simulations_per_move=4, warmup_samples=2,
                                       max_evaluations=20))
    for net, info in (tree_search_design(city, cfg, 0),
                      learned_design(city, cfg, 0, samples=3)):
        seed = info["sim_seed"]
        budgeted = terminal_reward(city, net, alpha=1.0, seed=seed, sim_config=tight)
        free = terminal_reward(city, net, alpha=1.0, seed=seed)
        assert budgeted[2].fleet_size <= 6 < free[2].fleet_size
        assert info["r_final"] == pytest.approx(float(budgeted[0]))
        assert float(free[0]) != pytest.approx(float(budgeted[0]))


def test_mcts_roots_its_tree_at_the_best_start_draw(policy, city_named):
    """With random starts and `start_draws` D, the D draws' greedy networks are simulated and
    the tree grows from the best one's draw; the design is never below any of them."""
    from transitnet.designers.learned import _open_policy
    from transitnet.learn.decode import design_with_policy
    from transitnet.learn.tree_search import TreeSearch

    city = city_named("mandl")
    cfg = DesignConfig(init="random", alpha=1.0, policy=str(policy), progress=False,
                       mcts=MCTSConfig(simulations_per_move=4, warmup_samples=1,
                                       max_evaluations=40, start_draws=3))
    opened, mask_rule = _open_policy(city, cfg)
    ts = TreeSearch(opened.loaded.model, opened.city, alpha=1.0, init="random", seed=2,
                    sim_seed=1002, config=cfg.mcts, mask_rule=mask_rule)
    net, info = ts.run()
    seeds = [2] + [int(x) for x in np.random.SeedSequence([2, 0xD1A7]).generate_state(2)]
    greedy = {s: design_with_policy(opened.loaded, opened.city, alpha=1.0, init="random",
                                    seed=s, samples=1, sim_seed=1002)[1]["r_final"]
              for s in seeds}
    assert info["root_seed"] == max(seeds, key=lambda s: (greedy[s], -seeds.index(s)))
    assert info["r_final"] >= max(greedy.values()) - 1e-9
    assert info["warmup_simulations"] <= 3
    # one draw is the design seed's own: the search as without the setting
    one = replace(cfg, mcts=replace(cfg.mcts, start_draws=1))
    plain = replace(cfg, mcts=MCTSConfig(simulations_per_move=4, warmup_samples=1,
                                         max_evaluations=40))
    a, info_a = tree_search_design(city, one, 2)
    b, info_b = tree_search_design(city, plain, 2)
    assert [r.nodes for r in a.routes] == [r.nodes for r in b.routes]
    assert info_a["root_seed"] == 2 and info_a["forwards"] == info_b["forwards"]
