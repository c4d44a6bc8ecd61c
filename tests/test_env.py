"""The design environment: API, masks, rewards, episodes, determinism, env checker."""

from __future__ import annotations

import warnings

import gymnasium as gym
import numpy as np
import pytest
from hypothesis import given, settings, strategies as st

from env_helpers import DEMAND, LINKS, hand_city
from transitnet.env import ENV_ID, InvalidActionError, RewardConfig, RouteDesignEnv
from transitnet.errors import TransitnetError
from transitnet.network.routes import RouteNetwork

TOTAL = DEMAND.sum()  # 42


def _neighbours(i):
    return {v for u, v in LINKS if u == i} | {u for u, v in LINKS if v == i}


def test_env_checker_passes():
    from gymnasium.utils.env_checker import check_env

    env = gym.make(ENV_ID, city=hand_city(3, 4), invalid_action="ignore", alpha=1.0)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        check_env(env.unwrapped)


def test_masked_action_raises_clear_error():
    env = RouteDesignEnv(hand_city(), alpha=1.0)
    obs, _ = env.reset(seed=0)
    with pytest.raises(InvalidActionError, match="not an admissible next node"):
        env.step(3)  # node 3 is not adjacent to the transit centre 1
    with pytest.raises(ValueError):
        env.step(99)
    assert isinstance(InvalidActionError("x"), TransitnetError)
    # the failed steps changed nothing
    obs2, *_ = env.step(0)
    assert env.current_route == [1, 0]


def test_ignore_mode_is_a_no_op():
    env = RouteDesignEnv(hand_city(), alpha=1.0, invalid_action="ignore")
    obs, _ = env.reset(seed=0)
    obs2, r, term, trunc, info = env.step(3)
    assert info["invalid_action"] and r == 0.0 and not term
    np.testing.assert_array_equal(obs["x"], obs2["x"])


def test_step_after_episode_end_raises():
    env = RouteDesignEnv(hand_city(1, 2), alpha=1.0)
    env.reset(seed=0)
    _, _, term, _, _ = env.step(0)
    assert term
    with pytest.raises(InvalidActionError, match="episode is over"):
        env.step(0)


def test_partial_rewards_and_info_by_hand():
    env = RouteDesignEnv(hand_city(2, 3), alpha=1.0)
    env.reset(seed=0)
    _, r, _, _, info = env.step(2)  # partial route 1-2: Ψ = (D12 + D21)/42, ω = 0
    assert info["reward_kind"] == "partial" and info["sigma"] is None
    assert info["psi"] == pytest.approx(5 / TOTAL) and info["omega"] == 0.0
    assert r == pytest.approx(40 * 5 / TOTAL)
    _, r, _, _, info = env.step(5)  # route 1-2-5 reaches L_max = 3: terminal reward
    assert info["reward_kind"] == "final" and info["penalty"] == 0.0
    # component {1,2,5}: D12 D21 D25 D52 = 4 + 1 + 6 + 3
    assert info["psi"] == pytest.approx(14 / TOTAL)
    assert 0.0 <= info["sigma"] <= 1.0 and 0.0 <= info["tau"] <= 1.0
    assert r == pytest.approx(30 * info["psi"] + 15 * info["sigma"] - 15 * info["tau"])
    _, r, _, _, info = env.step(4)  # 1-2-5 done + partial 1-4: component {1,2,4,5}
    assert info["psi"] == pytest.approx(24 / TOTAL)
    assert info["omega"] == 0.0  # no link shared
    assert r == pytest.approx(40 * 24 / TOTAL)


def test_overlap_and_custom_coefficients():
    cfg = RewardConfig(beta0=1.0, beta1=2.0)
    env = RouteDesignEnv(hand_city(2, 3), alpha=1.0, reward=cfg)
    env.reset(seed=0)
    env.step(2)
    env.step(5)  # route 1-2-5
    _, r, _, _, info = env.step(2)  # partial 1-2 shares link 1-2: c = 2 on 1 of 2 links
    assert info["omega"] == pytest.approx(0.5)
    assert r == pytest.approx(1.0 * info["psi"] - 2.0 * 0.5)


def test_dead_end_ends_route_with_penalty():
    # 1 -> 0 -> 3 -> 4 -> 5 -> 2: every neighbour of 2 is on the route: automatic end at 6 nodes
    env = RouteDesignEnv(hand_city(2, 14), alpha=1.0)
    env.reset(seed=0)
    for a in (0, 3, 4, 5):
        _, _, _, _, info = env.step(a)
        assert info["reward_kind"] == "partial"
    _, r, term, _, info = env.step(2)
    assert info["route_ended"] and info["route_length"] == 6 and not term
    assert info["penalty"] == pytest.approx(15 * (1 - 6 / 14))
    expect = 30 * info["psi"] + 15 * info["sigma"] - 15 * info["tau"] - 10 * info["omega"]
    assert r == pytest.approx(expect - info["penalty"])
    assert env.current_route == [1]  # the next route started at the transit centre


def test_no_transit_centre_or_isolated_centre_is_rejected():
    c = hand_city()
    c.transit_center = None
    with pytest.raises(TransitnetError, match="no transit centre"):
        RouteDesignEnv(c)
    RouteDesignEnv(c, init="random")  # fine


def _with_isolated_node():
    """The hand city plus node 6 with no road link (a disconnected city)."""
    from transitnet.data.city import City

    c = hand_city(4, 3)
    d = np.zeros((7, 7))
    d[:6, :6] = c.demand
    d[6, 1] = d[1, 6] = 5.0
    return City(name="grid7", node_ids=c.node_ids + ["lonely"],
                xy=np.vstack([c.xy, [[500.0, 500.0]]]), link_ends=c.link_ends,
                link_length=c.link_length, link_speed=c.link_speed, demand=d,
                link_names=c.link_names, transit_center=6, constraints=c.constraints)


def test_dead_start_is_impossible():
    c = _with_isolated_node()
    with pytest.raises(TransitnetError, match="dead start"):
        RouteDesignEnv(c, init="transit_center")
    env = RouteDesignEnv(c, init="random", alpha=1.0)
    for seed in range(30):  # random starts never pick the node without links
        obs, info = env.reset(seed=seed)
        assert info["start_node"] != 6 and obs["action_mask"].any()


def _random_episode(env, seed, policy_seed):
    obs, info = env.reset(seed=seed)
    rng = np.random.default_rng(policy_seed)
    trace, done = [], False
    while not done:
        a = int(rng.choice(np.flatnonzero(obs["action_mask"])))
        obs, r, done, trunc, info = env.step(a)
        trace.append((a, r, info["reward_kind"]))
        assert not trunc
    return trace, env.routes


@pytest.mark.parametrize("init", ["transit_center", "random"])
def test_bloomington_episode_yields_k_valid_routes(bloomington, init):
    env = RouteDesignEnv(bloomington, init=init, alpha=0.3)
    assert env.n_routes == 16 and env.max_nodes == 14
    trace, routes = _random_episode(env, seed=3, policy_seed=4)
    assert len(routes) == 16
    net = RouteNetwork(bloomington, routes).validate(bloomington.constraints)
    assert len(net) == 16
    if init == "transit_center":
        assert all(r[0] == bloomington.transit_center for r in routes)
    assert sum(k == "final" for _, _, k in trace) == 16
    assert len(trace) == sum(len(r) - 1 for r in routes)


def test_seeded_runs_repeat_exactly(bloomington):
    env1 = RouteDesignEnv(bloomington, init="random", alpha=1.0)
    env2 = RouteDesignEnv(bloomington, init="random", alpha=1.0)
    a = _random_episode(env1, seed=11, policy_seed=5)
    b = _random_episode(env2, seed=11, policy_seed=5)
    assert a == b
    c = _random_episode(env1, seed=12, policy_seed=5)
    assert c[1] != a[1]


@settings(max_examples=40, deadline=None)
@given(init=st.sampled_from(["transit_center", "random"]), seed=st.integers(0, 10_000),
       picks=st.lists(st.integers(0, 10_000), min_size=1, max_size=40),
       k=st.integers(1, 4), lmax=st.integers(2, 6))
def test_mask_is_unvisited_neighbours_of_frontier(init, seed, picks, k, lmax):
    """Property: the mask is exactly the unvisited neighbours of the frontier, masked actions
    are rejected without changing the state, and every finished route is valid."""
    env = RouteDesignEnv(hand_city(k, lmax), init=init, alpha=1.0)
    obs, _ = env.reset(seed=seed)
    for p in picks:
        cur = env.current_route
        want = _neighbours(cur[-1]) - set(cur)
        mask = obs["action_mask"]
        assert set(np.flatnonzero(mask)) == want
        np.testing.assert_array_equal(obs["x"][:, 15], mask)
        bad = sorted(set(range(6)) - want)
        if bad:
            with pytest.raises(InvalidActionError):
                env.step(bad[p % len(bad)])
            assert env.current_route == cur
        good = sorted(want)
        obs, _, term, _, info = env.step(good[p % len(good)])
        if info["route_ended"]:
            r = info["route"]
            assert 2 <= len(r) <= lmax and len(set(r)) == len(r)
            assert all(b in _neighbours(a) for a, b in zip(r, r[1:]))
            assert len(r) == lmax or not (_neighbours(r[-1]) - set(r))
        if term:
            assert len(env.routes) == k
            assert not obs["action_mask"].any()
            break


def test_tau_uses_everyone_who_boarded(bloomington):
    """τ (docs/model.md §15.3) averages wait + in-vehicle time over all who boarded, transfers in progress too."""
    import numpy as np

    from transitnet.env.reward import sigma_tau
    from transitnet.network import RouteNetwork
    from transitnet.sim import evaluate

    res, _, state = evaluate(bloomington, RouteNetwork.existing(bloomington), alpha=1.0,
                             mode="fast", seed=0, return_state=True)
    boarded = state.p_nboard > 0
    expect = float((state.p_wait[boarded] + state.p_ivt[boarded]).mean())
    assert res.boarded_travel_time_s == pytest.approx(expect)
    # there are boarded passengers who are neither completed nor on board (waiting to transfer),
    # so this differs from the travel-time metric over completed + ongoing
    assert res.boarded > res.completed + res.ongoing
    sigma, tau = sigma_tau(res)
    assert tau == pytest.approx(min(expect / 3600.0, 1.0))
    assert sigma == pytest.approx(res.boarded / res.generated)
    assert np.isfinite(tau)


def _min_city(min_nodes: int, max_nodes: int, n_routes: int = 3):
    from transitnet.data.city import DesignConstraints

    c = hand_city(n_routes, max_nodes)
    c.constraints = DesignConstraints(n_routes, min_nodes, max_nodes)
    return c


def test_route_below_min_nodes_is_reported():
    """L_min > 2: the paper's construction still ends a route at a dead end; info says so."""
    env = RouteDesignEnv(_min_city(5, 6), alpha=1.0)
    assert env.min_nodes == 5
    _, info = env.reset(seed=0)
    assert info["below_min_nodes"] is False
    for a in (4, 5):
        _, _, _, _, info = env.step(a)
        assert not info["route_ended"] and info["below_min_nodes"] is False
    _, _, _, _, info = env.step(2)  # 1-4-5-2: every neighbour of 2 is on the route
    assert info["route_ended"] and info["route_length"] == 4
    assert info["below_min_nodes"] is True
    for a in (0, 3, 4, 5):  # 1-0-3-4-5 reaches 5 nodes, then 2 ends it at 6 = L_max
        env.step(a)
    _, _, _, _, info = env.step(2)
    assert info["route_ended"] and info["route_length"] == 6
    assert info["below_min_nodes"] is False
    # an explicit min_nodes overrides the city's; L_min > L_max is refused
    assert RouteDesignEnv(_min_city(5, 6), min_nodes=3).min_nodes == 3
    with pytest.raises(TransitnetError, match="exceeds max_nodes"):
        RouteDesignEnv(_min_city(5, 6), max_nodes=4)


def test_build_with_policy_redoes_short_routes_or_says_why():
    from transitnet.env import RouteBuilder, build_with_policy

    c = _min_city(5, 6, n_routes=4)
    # a random walk from centre 1 dead-ends at 4 nodes on some routes (1-4-5-2, 1-4-3-0, ...)
    lengths = []
    for seed in range(20):
        b = RouteBuilder(c, init="transit_center")
        routes = build_with_policy(b, np.random.default_rng(seed),
                                   lambda b, cand, rng: int(cand[rng.integers(cand.size)]))
        assert len(routes) == 4
        RouteNetwork(c, routes).validate(c.constraints)
        lengths += [len(r) for r in routes]
    assert min(lengths) >= 5
    # always taking the highest index: 1-4-5-2 every time, which can never reach 5 nodes
    b = RouteBuilder(c, init="transit_center")
    with pytest.raises(TransitnetError, match="short of L_min = 5"):
        build_with_policy(b, np.random.default_rng(0), lambda b, cand, rng: int(cand.max()),
                          max_tries=10)


def test_reward_can_be_recomputed_from_the_simulate_json(bloomington):
    """The JSON of `simulate` carries every input of R_final (σ, τ's travel time, Ψ, ω)."""
    from transitnet.env.reward import RewardConfig, terminal_reward
    from transitnet.network import RouteNetwork
    from transitnet.sim import evaluate

    net = RouteNetwork.existing(bloomington)
    j = evaluate(bloomington, net, alpha=0.3, mode="fast", seed=0).to_json()
    want, _, _ = terminal_reward(bloomington, net, alpha=0.3, mode="fast", seed=0)
    tau = min(j["boarded_travel_time_min"] * 60 / 3600.0, 1.0)
    got = RewardConfig().final(j["psi"], j["service_rate"] / 100, tau, j["omega"])
    assert got == pytest.approx(want, rel=1e-12)


def test_fresh_first_by_hand():
    """fresh_first on the 2x3 grid from the transit centre 1 (routes of ≤ 3 nodes): route 1 is
    1-0-3; route 2 starts at 1 again, where 0 is served and 2, 4 are fresh: only 2 and 4 are
    admissible. Then from 4 (neighbours 1 visited, 3 served, 5 fresh): only 5."""
    env = RouteDesignEnv(hand_city(3, 3), init="transit_center", alpha=1.0, mask_rule="fresh_first")
    obs, _ = env.reset(seed=0)
    assert set(np.flatnonzero(obs["action_mask"])) == {0, 2, 4}  # nothing served yet
    env.step(0)
    obs, _, _, _, info = env.step(3)
    assert info["route"] == [1, 0, 3]
    assert set(np.flatnonzero(obs["action_mask"])) == {2, 4}
    obs, *_ = env.step(4)
    assert set(np.flatnonzero(obs["action_mask"])) == {5}
    with pytest.raises(InvalidActionError):
        env.step(3)  # served: outside the mask


def test_fresh_first_falls_back_when_no_fresh_neighbour():
    """Every neighbour of the frontier served: all unvisited neighbours are admissible again, so a
    route never dead-ends earlier than under the paper's mask."""
    env = RouteDesignEnv(hand_city(3, 3), init="transit_center", alpha=1.0, mask_rule="fresh_first")
    env.reset(seed=0)
    for a in (0, 3, 2, 5, 4):  # routes 1-0-3, 1-2-5, then route 3 starts at 1 (0, 2, 4 ...)
        obs, _, _, _, info = env.step(a)
    assert env.routes[:2] == [(1, 0, 3), (1, 2, 5)]
    assert env.current_route == [1, 4]
    assert set(np.flatnonzero(obs["action_mask"])) == {3, 5}  # both served, both admissible


def test_unknown_mask_rule_is_refused():
    with pytest.raises(TransitnetError, match="mask rule"):
        RouteDesignEnv(hand_city(), mask_rule="greedy")


@settings(max_examples=40, deadline=None)
@given(init=st.sampled_from(["transit_center", "random"]), seed=st.integers(0, 10_000),
       picks=st.lists(st.integers(0, 10_000), min_size=1, max_size=40),
       k=st.integers(1, 4), lmax=st.integers(2, 6))
def test_fresh_first_mask_property(init, seed, picks, k, lmax):
    """Property: under fresh_first the mask is the fresh unvisited neighbours of the frontier when
    there are any, else all unvisited neighbours; routes end exactly where the paper's would."""
    env = RouteDesignEnv(hand_city(k, lmax), init=init, alpha=1.0, mask_rule="fresh_first")
    obs, _ = env.reset(seed=seed)
    for p in picks:
        cur = env.current_route
        served = {v for r in env.routes for v in r}
        unvisited = _neighbours(cur[-1]) - set(cur)
        want = (unvisited - served) or unvisited
        assert set(np.flatnonzero(obs["action_mask"])) == want
        good = sorted(want)
        obs, _, term, _, info = env.step(good[p % len(good)])
        if info["route_ended"]:
            r = info["route"]
            assert len(r) == lmax or not (_neighbours(r[-1]) - set(r))
        if term:
            break
