"""The learned route chooser on the static objective (issue 12): its incremental state equals a
recomputation from scratch, its sets are feasible and re-evaluate to their numbers, the same seed
gives the same sets, training lowers the objective, and the GA with it as an operator works."""

from __future__ import annotations

import math

import numpy as np
import pytest
import torch

from transitnet.designers.static_learned import learned_genetic, learned_static
from transitnet.designers.static_moves import StaticSpace
from transitnet.designers.static_pool import RoutePool
from transitnet.designers.static_search import StaticSearchConfig
from transitnet.learn.static_policy import (ChooserTrainer, EpisodeState, StaticPolicyConfig,
                                            StaticProblem, node_features)
from transitnet.network import RouteNetwork, static_evaluate
from transitnet.network.static_eval import constraint_violations

@pytest.mark.parametrize("name", ["mandl", "mumford1"])
def test_incremental_state_equals_recomputation(city_named, name):
    c = city_named(name)
    pool = RoutePool(c, c.constraints)
    prob = StaticProblem(c, c.constraints, pool, 1.0)
    rng = np.random.default_rng(1)
    chosen = [int(i) for i in rng.choice(len(pool), size=4, replace=False)]
    extra = list(pool.paths[0])[::-1]  # a route added by its nodes (not its pool index)
    st = EpisodeState(prob, chosen)
    st.add(None, extra)
    routes = [pool.paths[i] for i in chosen] + [tuple(extra)]
    d = np.asarray(c.demand, dtype=float) / c.demand.sum()
    served = np.zeros_like(d, dtype=bool)
    cover = np.zeros(c.n_nodes)
    for r in routes:
        served[np.ix_(r, r)] = True
        cover[list(r)] += 1
    u = np.where(served, 0.0, d)
    for i in range(0, len(pool), max(1, len(pool) // 300)):
        p = np.asarray(pool.paths[i])
        assert float(st.gain[i]) == pytest.approx(u[np.ix_(p, p)].sum(), abs=1e-5)
        assert float(st.n_covered[i]) == (cover[p] > 0).sum()
        assert float(st.n_overlap[i]) == cover[p].sum()
    assert st.taken[chosen].all() and int(st.taken.sum()) == 4 + (tuple(extra) in pool.index)
    allowed = st.allowed().numpy()
    assert not st.taken[allowed].any()
    assert all((cover[list(pool.paths[i])] > 0).any() for i in allowed)


def test_node_features_are_bounded(city_named):
    x = node_features(city_named("mumford0"))
    assert x.shape == (30, 6) and np.isfinite(x).all()
    assert x[:, [0, 1, 4, 5]].max() == pytest.approx(1.0) and x[:, [0, 1, 4, 5]].min() >= 0


def test_training_lowers_the_objective_on_mandl(city_named):
    c = city_named("mandl")
    pool = RoutePool(c, c.constraints, seed=0)
    space = StaticSpace(c, c.constraints, 1.0, np.random.default_rng(0), pool)
    tr = ChooserTrainer(c, c.constraints, 1.0, 0, StaticPolicyConfig(), pool, space)
    torch.set_num_threads(1)
    for _ in range(60):
        tr.update()
    first = np.mean([f for _, f in tr.curve[:5]])
    last = np.mean([f for _, f in tr.curve[-5:]])
    assert last < first - 0.02, (first, last)
    routes = [tuple(r) for r in space.random_set()]
    props = tr.propose(routes, 2, 5)
    assert 1 <= len(props) <= 5 and len(set(props)) == len(props)
    assert not set(props) & set(routes)
    assert all(p in pool.index for p in props)


def test_learned_static_is_seeded_feasible_and_reevaluates(city_named):
    c = city_named("mandl")
    cfg = StaticSearchConfig(weight=1.0, time_budget_s=None, max_evaluations=400)
    a = learned_static(c, c.constraints, cfg, seed=2)
    b = learned_static(c, c.constraints, cfg, seed=2)
    assert a.routes == b.routes and a.greedy_routes == b.greedy_routes
    assert a.evaluations >= 400 and a.train_episodes >= 0.6 * 400 - 8
    for routes, cost in ((a.routes, a.cost), (a.greedy_routes, a.greedy_cost)):
        assert constraint_violations(c, routes, c.constraints) == []
        ref = static_evaluate(c, RouteNetwork(c, routes))
        assert cost.att_min == pytest.approx(ref["att_min"], abs=1e-9)
    assert a.objective <= a.greedy_objective
    assert a.cost.att_min < 11.5  # random feasible Mandl sets are at 12–14


def test_learned_genetic_is_feasible_and_seeded(city_named):
    c = city_named("mandl")
    cfg = StaticSearchConfig(weight=1.0, time_budget_s=None, max_evaluations=1500)
    a = learned_genetic(c, c.constraints, cfg, seed=1)
    b = learned_genetic(c, c.constraints, cfg, seed=1)
    assert a.routes == b.routes
    assert constraint_violations(c, a.routes, c.constraints) == []
    ref = static_evaluate(c, RouteNetwork(c, a.routes))
    assert a.cost.att_min == pytest.approx(ref["att_min"], abs=1e-9)
    assert math.isfinite(a.objective) and a.evaluations >= 1500
