"""Node/edge features of the design state, hand-computed on a 6-node city (all 16 columns)."""

from __future__ import annotations

import numpy as np
import pytest

from env_helpers import hand_city
from transitnet.env import FEATURE_NAMES, N_FEATURES, RouteDesignEnv

R = 11.0  # demand reference: max(max row sum 9, max column sum 11)

# static columns 0..4: x, y, degree (min-max), d_out, d_in (/ R)
STATIC = np.array([
    [0.0, 0.0, 0.0, 8 / R, 6 / R],
    [0.5, 0.0, 1.0, 9 / R, 8 / R],
    [1.0, 0.0, 0.0, 7 / R, 7 / R],
    [0.0, 1.0, 0.0, 5 / R, 3 / R],
    [0.5, 1.0, 1.0, 7 / R, 7 / R],
    [1.0, 1.0, 0.0, 6 / R, 11 / R],
])


def expected(cand_to, cand_from, core_to, core_from, all_to_cur, all_from_cur, to_cmp,
             from_cmp, in_cur, cmp_frac, valid):
    dyn = np.column_stack([np.array(v, dtype=float) / R for v in
                           (cand_to, cand_from, core_to, core_from, all_to_cur, all_from_cur,
                            to_cmp, from_cmp)]
                          + [np.array(v, dtype=float) for v in (in_cur, cmp_frac, valid)])
    return np.hstack([STATIC, dyn])


# Scripted episode: K=2, L_max=3, both routes start at the transit centre (node 1).
#   reset            cur {1}           cmp {}          C {0,2,4}
#   step 2           cur {1,2}         cmp {}          C {5}
#   step 5  (end r1 = 1-2-5; r2 starts at 1)  cur {1}  cmp {1,2,5}  C {0,2,4}
#   step 4           cur {1,4}         cmp {1,2,5}     C {3,5}
#   step 3  (end r2 = 1-4-3; episode over)    cur {}   cmp {1,2,3,4,5}
EXPECTED = [
    expected([5, 0, 1, 0, 2, 0], [3, 0, 4, 0, 2, 0], [0] * 6, [0] * 6,
             [5, 0, 1, 0, 2, 0], [3, 0, 4, 0, 2, 0], [0] * 6, [0] * 6,
             [0, 1, 0, 0, 0, 0], [0] * 6, [1, 0, 1, 0, 1, 0]),
    expected([0, 0, 0, 0, 0, 3], [0, 0, 0, 0, 0, 6], [0, 4, 1, 0, 0, 0], [0, 1, 4, 0, 0, 0],
             [5, 4, 1, 0, 2, 3], [3, 1, 4, 0, 2, 6], [0] * 6, [0] * 6,
             [0, 1, 1, 0, 0, 0], [0] * 6, [0, 0, 0, 0, 0, 1]),
    expected([5, 0, 1, 0, 2, 0], [3, 0, 4, 0, 2, 0], [0, 4, 7, 0, 0, 3], [0, 1, 7, 0, 0, 6],
             [5, 0, 1, 0, 2, 0], [3, 0, 4, 0, 2, 0], [6, 4, 7, 0, 6, 3], [4, 1, 7, 0, 4, 6],
             [0, 1, 0, 0, 0, 0], [0, 1, 1, 0, 0, 1], [1, 0, 1, 0, 1, 0]),
    expected([0, 0, 0, 3, 0, 2], [0, 0, 0, 1, 0, 4], [0, 6, 7, 0, 6, 5], [0, 3, 7, 0, 4, 10],
             [5, 2, 1, 3, 2, 2], [3, 2, 4, 1, 2, 4], [6, 4, 7, 0, 6, 3], [4, 1, 7, 0, 4, 6],
             [0, 1, 0, 0, 1, 0], [0, 1, 1, 0, 0, 1], [0, 0, 0, 1, 0, 1]),
    expected([0] * 6, [0] * 6, [0, 6, 7, 3, 7, 5], [0, 3, 7, 1, 7, 10],
             [0] * 6, [0] * 6, [8, 6, 7, 3, 7, 5], [6, 3, 7, 1, 7, 10],
             [0] * 6, [0, 1, 0.5, 0.5, 0.5, 0.5], [0] * 6),
]
ACTIONS = [2, 5, 4, 3]


@pytest.fixture
def env():
    return RouteDesignEnv(hand_city(n_routes=2, max_nodes=3), init="transit_center", alpha=1.0)


def test_feature_names_label_every_observation_column(env):
    """One distinct name per column of the observation the environment hands out (the paper's
    16 columns are checked one by one in the scripted episode below)."""
    obs, _ = env.reset(seed=0)
    assert len(set(FEATURE_NAMES)) == len(FEATURE_NAMES) == N_FEATURES
    assert obs["x"].shape[1] == env.observation_space["x"].shape[1] == len(FEATURE_NAMES)


def test_scripted_episode_features_every_column(env):
    obs, _ = env.reset(seed=0)
    observations = [obs]
    for a in ACTIONS:
        obs, _, terminated, truncated, _ = env.step(a)
        observations.append(obs)
    assert terminated and not truncated
    assert env.routes == [(1, 2, 5), (1, 4, 3)]
    for t, (obs, want) in enumerate(zip(observations, EXPECTED)):
        x = obs["x"]
        assert x.dtype == np.float32 and x.shape == (6, 16)
        for col in range(16):
            np.testing.assert_allclose(x[:, col], want[:, col], atol=1e-6,
                                       err_msg=f"t={t} column {col} ({FEATURE_NAMES[col]})")
        np.testing.assert_array_equal(obs["action_mask"], want[:, 15].astype(np.int8))
        assert obs["action_mask"].dtype == np.int8


def test_edge_index_and_edge_features(env):
    obs, _ = env.reset(seed=0)
    ei = obs["edge_index"]
    assert ei.dtype == np.int64 and ei.shape == (2, 14)
    links = [(0, 1), (1, 2), (0, 3), (1, 4), (2, 5), (3, 4), (4, 5)]
    assert [tuple(e) for e in ei.T] == links + [(v, u) for u, v in links]
    length = [0.0, 0.5, 0.0, 0.25, 0.0, 0.0, 1.0]  # (l - 100) / 200
    speed = [0.0, 0.0, 1.0, 0.0, 0.5, 0.0, 0.0]  # (s - 10) / 10
    z = obs["edge_attr"]
    assert z.dtype == np.float32 and z.shape == (14, 2)
    np.testing.assert_allclose(z[:, 0], length + length, atol=1e-7)
    np.testing.assert_allclose(z[:, 1], speed + speed, atol=1e-7)


def test_constant_features_scale_to_zero():
    c = hand_city()
    c.link_speed = np.full(7, 12.0)  # constant speed
    c.xy = np.column_stack([np.full(6, 5.0), c.xy[:, 1]])  # constant x
    e = RouteDesignEnv(c, alpha=1.0)
    obs, _ = e.reset(seed=0)
    assert np.all(obs["x"][:, 0] == 0.0)
    assert np.all(obs["edge_attr"][:, 1] == 0.0)


def test_no_demand_city_has_zero_demand_features():
    c = hand_city()
    c.demand = np.zeros((6, 6))
    e = RouteDesignEnv(c, alpha=1.0)
    obs, _ = e.reset(seed=0)
    assert np.all(obs["x"][:, 3:13] == 0.0)


# ----- the size-free feature set of the general policies (issue 21) ---------------------------
N, TOTAL = 6, 42.0  # the hand city: 6 nodes, 42 trips (row sums 8 9 7 5 7 6, columns 6 8 7 3 7 11)
ROW = np.array([8, 9, 7, 5, 7, 6], dtype=float)
COL = np.array([6, 8, 7, 3, 7, 11], dtype=float)
DEGREE = np.array([2, 3, 2, 2, 3, 2], dtype=float)
LENGTH_M = np.array([100, 200, 100, 150, 100, 100, 300], dtype=float)
SPEED_MPS = np.array([10, 10, 20, 10, 15, 10, 10], dtype=float)


def squash(v):
    return v / (1.0 + v)


def general_expected(paper: np.ndarray) -> np.ndarray:
    """The general features of a state from its paper features (whose demand columns are the
    raw sums / R): sums over the current route in mean-OD-cell units (n² / ΣD), squashed;
    sums over V_core and V_cmp as shares of the node's own row / column total."""
    raw = paper[:, 5:13] * R
    cell = N * N / TOTAL
    g = paper.copy()
    g[:, 2] = DEGREE / (DEGREE + 4)
    g[:, 3] = squash(ROW * N / TOTAL)
    g[:, 4] = squash(COL * N / TOTAL)
    g[:, 5], g[:, 6] = squash(raw[:, 0] * cell), squash(raw[:, 1] * cell)
    g[:, 7], g[:, 8] = raw[:, 2] / ROW, raw[:, 3] / COL
    g[:, 9], g[:, 10] = squash(raw[:, 4] * cell), squash(raw[:, 5] * cell)
    g[:, 11], g[:, 12] = raw[:, 6] / ROW, raw[:, 7] / COL
    return g


def test_general_features_of_the_scripted_episode_every_column():
    env = RouteDesignEnv(hand_city(n_routes=2, max_nodes=3), init="transit_center", alpha=1.0,
                         feature_set="general")
    obs, _ = env.reset(seed=0)
    observations = [obs]
    for a in ACTIONS:
        obs, *_ = env.step(a)
        observations.append(obs)
    for t, (obs, paper) in enumerate(zip(observations, EXPECTED)):
        want = general_expected(paper)
        for col in range(16):
            np.testing.assert_allclose(obs["x"][:, col], want[:, col], atol=1e-6,
                                       err_msg=f"t={t} column {col} ({FEATURE_NAMES[col]})")
    # the hand values of two cells, written out: node 0's trips to V_cmp = {1,2,3,4,5} at
    # the end are all 8 of its 8 (share 1); d_out of node 1 = 9 · 6 / 42 = 9/7 -> 9/16
    assert observations[-1]["x"][0, 11] == pytest.approx(1.0)
    assert observations[0]["x"][1, 3] == pytest.approx(9 / 16)
    z = observations[0]["edge_attr"]
    np.testing.assert_allclose(z[:7, 0], LENGTH_M / (LENGTH_M + 1000), atol=1e-7)
    np.testing.assert_allclose(z[:7, 1], SPEED_MPS / (SPEED_MPS + 15), atol=1e-7)


def test_general_features_do_not_change_when_demand_is_scaled():
    """A city with every trip × 7 (a daily matrix instead of a peak hour) looks the same to the
    general policy; the paper's features are scale-free in demand too, but not in size."""
    a, b = hand_city(), hand_city()
    b.demand = b.demand * 7.0
    for c in (a, b):
        c.constraints = a.constraints
    xa = RouteDesignEnv(a, alpha=1.0, feature_set="general").reset(seed=3)[0]["x"]
    xb = RouteDesignEnv(b, alpha=1.0, feature_set="general").reset(seed=3)[0]["x"]
    np.testing.assert_allclose(xa, xb, atol=1e-6)


def test_an_unknown_feature_set_is_one_error():
    from transitnet.errors import TransitnetError

    with pytest.raises(TransitnetError, match="unknown feature set 'size_free'"):
        RouteDesignEnv(hand_city(), alpha=1.0, feature_set="size_free")
