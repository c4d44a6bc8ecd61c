"""The GATv2 actor-critic: shapes, size-independent parameters, the per-graph masked softmax."""

from __future__ import annotations

import numpy as np
import pytest
import torch
from hypothesis import given, settings, strategies as st
from torch_geometric.utils import softmax as pyg_softmax

from env_helpers import hand_city
from transitnet.env import RouteDesignEnv
from transitnet.errors import TransitnetError
from transitnet.learn.graphs import CityGraph
from transitnet.learn.model import (MASKED_LOGIT, ActorCritic, ModelConfig, entropy_per_graph,
                                    masked_log_softmax_per_graph, n_parameters)


def _graph_inputs(env, b):
    obs, _ = env.reset(seed=0)
    g = CityGraph.from_env(env)
    x = torch.from_numpy(np.concatenate([obs["x"]] * b))
    return g, x


@pytest.mark.parametrize("name", ["default", "paper"])
def test_forward_shapes_and_size_independent_parameters(name, bloomington):
    torch.manual_seed(0)
    m = ActorCritic(ModelConfig.named(name)).eval()
    shapes, size = {k: v.shape for k, v in m.state_dict().items()}, n_parameters(m)
    for city, b in ((hand_city(2, 3), 3), (bloomington, 2)):
        env = RouteDesignEnv(city, init="transit_center", alpha=0.3)
        g, x = _graph_inputs(env, b)
        logits, values = g.forward(m, x, b)
        assert logits.shape == (b * city.n_nodes,)
        assert values.shape == (b,)
        assert torch.isfinite(logits).all() and torch.isfinite(values).all()
        # one model runs a 6-node and a 143-node city with the parameters it was built with
        # (no lazily sized layer, nothing that depends on n)
        assert {k: v.shape for k, v in m.state_dict().items()} == shapes
        assert n_parameters(m) == size


def test_paper_model_architecture():
    cfg = ModelConfig.named("paper")
    m = ActorCritic(cfg)
    assert m.proj.in_features == 16 and m.proj.out_features == 64
    assert [blk.conv.heads for blk in m.blocks] == [8, 8, 4, 4]
    assert [blk.conv.out_channels for blk in m.blocks] == [128, 128, 64, 64]
    assert all(blk.conv.concat is False for blk in m.blocks)
    assert [blk.conv.dropout for blk in m.blocks] == [0.0, 0.05, 0.10, 0.10]
    skips = [type(blk.skip).__name__ for blk in m.blocks]
    assert skips == ["Linear", "Identity", "Linear", "Identity"]
    assert [l.out_features for l in m.actor if isinstance(l, torch.nn.Linear)] == [256, 128, 64, 1]
    assert m.critic[0].in_features == 128  # mean ‖ max of 64-channel embeddings
    # orthogonal init: W Wᵀ = gain² I for a wide weight matrix
    w = m.actor[2].weight  # 128 x 256
    assert torch.allclose(w @ w.T, 2.0 * torch.eye(128), atol=1e-4)


def test_model_config_round_trip_and_checks():
    cfg = ModelConfig.named("paper")
    assert ModelConfig.from_dict(cfg.to_dict()) == cfg
    with pytest.raises(TransitnetError, match="heads"):
        ModelConfig(channels=(8, 8), heads=(1,), attn_dropout=(0, 0), block_dropout=(0, 0))
    with pytest.raises(TransitnetError, match="unknown model"):
        ModelConfig.named("huge")


def test_masked_softmax_hand_example():
    logits = torch.tensor([1.0, 2.0, 3.0, 0.0, 5.0])
    mask = torch.tensor([True, False, True, True, False])
    batch = torch.tensor([0, 0, 0, 1, 1])
    logp = masked_log_softmax_per_graph(logits, mask, batch, 2)
    p = logp.exp()
    e1, e3 = np.exp(1.0), np.exp(3.0)
    assert p.tolist() == pytest.approx([e1 / (e1 + e3), 0.0, e3 / (e1 + e3), 1.0, 0.0], abs=1e-6)
    assert torch.isfinite(logp).all()
    ent = entropy_per_graph(logp, mask, batch, 2)
    q = e1 / (e1 + e3)
    assert ent.tolist() == pytest.approx([-(q * np.log(q) + (1 - q) * np.log(1 - q)), 0.0], abs=1e-6)


@settings(max_examples=60, deadline=None)
@given(sizes=st.lists(st.integers(1, 7), min_size=1, max_size=5), data=st.data())
def test_masked_softmax_properties(sizes, data):
    batch = torch.tensor(np.repeat(np.arange(len(sizes)), sizes))
    n = int(sum(sizes))
    logits = torch.tensor(data.draw(st.lists(st.floats(-30, 30), min_size=n, max_size=n)),
                          dtype=torch.float32, requires_grad=True)
    mask_list = []
    for s in sizes:
        m = data.draw(st.lists(st.booleans(), min_size=s, max_size=s))
        m[data.draw(st.integers(0, s - 1))] = True  # every graph has an admissible node
        mask_list += m
    mask = torch.tensor(mask_list)
    logp = masked_log_softmax_per_graph(logits, mask, batch, len(sizes))
    p = logp.exp()
    assert (p[~mask] == 0).all()
    sums = torch.zeros(len(sizes)).index_add_(0, batch, p)
    assert torch.allclose(sums, torch.ones(len(sizes)), atol=1e-5)
    ref = pyg_softmax(logits.masked_fill(~mask, float("-inf")), batch, num_nodes=n)
    assert torch.allclose(p, ref, atol=1e-5)
    # the entropy and its gradient stay finite (no 0·log 0 = NaN)
    ent = entropy_per_graph(logp, mask, batch, len(sizes)).sum()
    ent.backward()
    assert torch.isfinite(logits.grad).all()
    assert (logits.grad[~mask] == 0).all()


@pytest.mark.parametrize("name", ["default", "paper"])
def test_city_fast_path_equals_generic_forward(name, bloomington):
    """forward_city (static GATv2 once per batch, dense neighbour means) == forward."""
    torch.manual_seed(1)
    m = ActorCritic(ModelConfig.named(name)).eval()
    env = RouteDesignEnv(bloomington, init="random", alpha=0.3)
    obs, _ = env.reset(seed=1)
    rng = np.random.default_rng(1)
    xs = []
    for _ in range(4):  # four different states of one episode
        xs.append(obs["x"])
        obs, *_ = env.step(int(rng.choice(np.flatnonzero(obs["action_mask"]))))
    g = CityGraph.from_env(env)
    x = torch.from_numpy(np.concatenate(xs))
    ei, ea, batch = g.stacked(4)
    l1, v1 = m(x, ei, ea, batch, 4)
    l2, v2 = g.forward(m, x, 4)
    assert torch.allclose(l1, l2, atol=1e-5) and torch.allclose(v1, v2, atol=1e-5)
    assert not torch.allclose(v1[0], v1[3])  # the states differ, so do their values
    # scoring only the admissible nodes, and reusing the static embedding, change nothing
    mask = torch.rand(4 * g.n_nodes, generator=torch.Generator().manual_seed(0)) > 0.7
    emb = m.static_embedding(x[:g.n_nodes], g) if m.cfg.split else None
    l3, v3 = g.forward(m, x, 4, mask=mask, static_embedding=emb)
    assert torch.allclose(l3[mask], l1[mask], atol=1e-5) and (l3[~mask] == MASKED_LOGIT).all()
    assert torch.allclose(v3, v1, atol=1e-5)


def test_dense_log_softmax_equals_segment_version():
    from transitnet.learn.ppo import masked_log_softmax_dense

    g = torch.Generator().manual_seed(0)
    logits = torch.randn(3, 7, generator=g)
    mask = torch.rand(3, 7, generator=g) > 0.5
    mask[:, 0] = True
    batch = torch.arange(3).repeat_interleave(7)
    seg = masked_log_softmax_per_graph(logits.reshape(-1), mask.reshape(-1), batch, 3)
    dense = masked_log_softmax_dense(logits, mask)
    assert torch.allclose(seg.exp(), dense.exp().reshape(-1), atol=1e-6)
    assert torch.allclose(seg[mask.reshape(-1)], dense[mask], atol=1e-5)


def test_the_learner_reads_the_env_through_public_attributes():
    """psi / omega (the progress input), edge_index / edge_attr (the graph) and simulation_s
    (the trainer's time split): no private attribute, nothing patched."""
    env = RouteDesignEnv(hand_city(2, 3), init="random", alpha=1.0)
    obs, info = env.reset(seed=0)
    assert np.array_equal(env.edge_index, obs["edge_index"])
    assert np.array_equal(env.edge_attr, obs["edge_attr"])
    assert (env.psi, env.omega) == (info["psi"], info["omega"]) and env.simulation_s == 0.0
    g = CityGraph.from_env(env)
    assert torch.equal(g.edge_index, torch.from_numpy(obs["edge_index"]))
    while True:
        obs, _, term, _, info = env.step(int(np.flatnonzero(obs["action_mask"])[0]))
        if info["route_ended"]:
            break
    assert env.simulation_s > 0.0 and (env.psi, env.omega) == (info["psi"], info["omega"])
    assert "_simulate" not in vars(env)


def test_time_aware_critic_sees_progress_and_actor_does_not():
    from dataclasses import replace

    from transitnet.learn.model import episode_progress

    torch.manual_seed(2)
    cfg = replace(ModelConfig.named("default"), critic_progress=True)
    m = ActorCritic(cfg).eval()
    env = RouteDesignEnv(hand_city(3, 4), init="transit_center", alpha=1.0)
    obs, _ = env.reset(seed=0)
    obs, *_ = env.step(int(np.flatnonzero(obs["action_mask"])[0]))
    routes_done, nodes, psi, omega = episode_progress(env)
    assert (routes_done, nodes) == (0.0, 2 / 4)
    assert (psi, omega) == (env.psi, env.omega) and 0 < psi <= 1
    g = CityGraph.from_env(env)
    x = torch.from_numpy(obs["x"])
    l0, v0 = g.forward(m, x, 1, progress=torch.tensor([[0.0, 0.5, psi, omega]]))
    l1, v1 = g.forward(m, x, 1, progress=torch.tensor([[0.9, 0.5, psi, omega]]))
    assert torch.equal(l0, l1) and not torch.allclose(v0, v1)
    ei, ea, batch = g.stacked(1)
    l2, v2 = m(x, ei, ea, batch, 1, progress=torch.tensor([[0.9, 0.5, psi, omega]]))
    assert torch.allclose(v1, v2, atol=1e-5) and torch.allclose(l1, l2, atol=1e-5)
