"""Designers: one interface, the paper's construction rules, seeded, valid networks."""

from __future__ import annotations

import numpy as np
import pytest

from env_helpers import hand_city
from transitnet.designers import DESIGNERS, DesignConfig, GAConfig, design, genetic_search
from transitnet.env import terminal_reward
from transitnet.errors import TransitnetError

HEURISTICS = ["random_walk", "greedy_demand", "greedy_shortest"]


def test_registry_names():
    assert {"real_world", "random_walk", "greedy_demand", "greedy_shortest",
            "genetic"} <= set(DESIGNERS)
    with pytest.raises(TransitnetError, match="unknown designer"):
        design("nope", hand_city())


@pytest.mark.parametrize("name", HEURISTICS)
@pytest.mark.parametrize("init", ["transit_center", "random"])
def test_heuristics_give_valid_seeded_networks(bloomington, name, init):
    cfg = DesignConfig(init=init)
    net = design(name, bloomington, cfg, seed=3)
    net.validate(bloomington.constraints)
    assert len(net) == 16 and all(2 <= len(r) <= 14 for r in net.routes)
    if init == "transit_center":
        assert all(r.nodes[0] == bloomington.transit_center for r in net.routes)
    again = design(name, bloomington, cfg, seed=3)
    assert [r.nodes for r in again.routes] == [r.nodes for r in net.routes]


def test_random_designs_differ_by_seed(bloomington):
    cfg = DesignConfig(init="random")
    a = design("random_walk", bloomington, cfg, seed=0)
    b = design("random_walk", bloomington, cfg, seed=1)
    assert [r.nodes for r in a.routes] != [r.nodes for r in b.routes]


def _sym(c):
    d = c.demand.copy()
    np.fill_diagonal(d, 0)
    return d + d.T


def test_greedy_demand_takes_the_argmax_each_step(bloomington):
    c = bloomington
    sym = _sym(c)
    for r in design("greedy_demand", c, DesignConfig(init="random"), seed=5).routes:
        nodes = list(r.nodes)
        for t in range(1, len(nodes)):
            cur = nodes[:t]
            cand = [v for v in c.neighbors[cur[-1]] if v not in cur]
            scores = {v: sym[v, cur].sum() for v in cand}
            assert scores[nodes[t]] == pytest.approx(max(scores.values()))


def test_greedy_shortest_takes_the_nearest_each_step(bloomington):
    c = bloomington
    for r in design("greedy_shortest", c, DesignConfig(init="random"), seed=5).routes:
        nodes = list(r.nodes)
        for t in range(1, len(nodes)):
            cur = nodes[:t]
            cand = [v for v in c.neighbors[cur[-1]] if v not in cur]
            dist = {v: c.link_length[c.link_id_matrix[cur[-1], v]] for v in cand}
            assert dist[nodes[t]] == pytest.approx(min(dist.values()))


def test_hand_city_greedy_demand_by_hand():
    # from centre 1: scores D1j + Dj1 for j in {0, 2, 4}: 8, 5, 4 -> 0; then from 0 (cur {1, 0}):
    # candidate 3: D31 + D13 + D30 + D03 = 0 + 0 + 2 + 2 = 4 -> 3; then 4 (only candidate)
    net = design("greedy_demand", hand_city(1, 4), DesignConfig(init="transit_center"), seed=0)
    assert net.routes[0].nodes == (1, 0, 3, 4)


def test_real_world_is_the_existing_network(bloomington):
    net = design("real_world", bloomington)
    assert len(net) == 16
    assert [r.nodes for r in net.routes] == [r.path for r in bloomington.existing_routes]
    with pytest.raises(TransitnetError, match="no existing routes"):
        design("real_world", hand_city())


def _acceptable(c, routes, tc=None):
    keys = {min(tuple(r), tuple(r)[::-1]) for r in routes}
    assert len(keys) == len(routes), "duplicate routes"
    owner = {}
    parent = list(range(len(routes)))

    def find(i):
        while parent[i] != i:
            i = parent[i]
        return i

    for i, r in enumerate(routes):
        for v in r:
            if v in owner:
                parent[find(i)] = find(owner[v])
            owner.setdefault(v, i)
    assert len({find(i) for i in range(len(routes))}) == 1, "transit network not connected"
    if tc is not None:
        assert all(tc in (r[0], r[-1]) for r in routes)


@pytest.mark.parametrize("init", ["transit_center", "random"])
def test_genetic_small_budget_is_valid_and_seeded(bloomington, init):
    cfg = DesignConfig(init=init, alpha=0.3, progress=False,
                       ga=GAConfig(time_budget_s=1e9, max_evaluations=60, population=10))
    res = genetic_search(bloomington, cfg, seed=2)
    assert res.evaluations == 60
    routes = [list(r) for r in res.routes]
    from transitnet.network.routes import RouteNetwork

    RouteNetwork(bloomington, routes).validate(bloomington.constraints)
    _acceptable(bloomington, routes, bloomington.transit_center if init == "transit_center" else None)
    # the best found is at least as good as the best seeding construction
    assert res.fitness >= max(res.seed_fitness.values()) - 1e-9
    v, _, _ = terminal_reward(bloomington, routes, alpha=0.3, mode="fast",
                              seed=cfg.ga.fitness_seed_offset + 2)
    assert v == pytest.approx(res.fitness)
    again = genetic_search(bloomington, cfg, seed=2)
    assert again.routes == res.routes and again.fitness == res.fitness


def test_genetic_runs_until_the_time_budget(bloomington):
    """Without an evaluation budget the search ends only once the time is spent (how soon after
    is a timing, measured in benchmarks, not asserted here)."""
    cfg = DesignConfig(init="random", progress=False, ga=GAConfig(time_budget_s=1.5, population=8))
    res = genetic_search(bloomington, cfg, seed=0)
    assert res.elapsed_s >= 1.5 and res.generations >= 1


def test_genetic_reports_each_generation_through_the_callback(bloomington):
    cfg = DesignConfig(init="random", progress=False,
                       ga=GAConfig(time_budget_s=1e9, max_evaluations=30, population=8))
    seen = []
    res = genetic_search(bloomington, cfg, seed=1, on_generation=seen.append)
    assert [s.generation for s in seen] == list(range(res.generations + 1))
    assert [(s.generation, s.evaluations, s.best_fitness) for s in seen] == res.history
    assert all(a.evaluations <= b.evaluations and a.best_fitness <= b.best_fitness
               and a.elapsed_s <= b.elapsed_s for a, b in zip(seen, seen[1:]))
    assert seen[-1].evaluations == res.evaluations == 30
    assert seen[-1].best_fitness == res.fitness
    # the callback only observes: the same search without it finds the same network
    again = genetic_search(bloomington, cfg, seed=1)
    assert again.routes == res.routes and again.history == res.history


def test_genetic_designer_with_progress_bar_gives_the_same_design(bloomington):
    ga = GAConfig(time_budget_s=1e9, max_evaluations=25, population=8)
    quiet = design("genetic", bloomington, DesignConfig(progress=False, ga=ga), seed=4)
    shown = design("genetic", bloomington, DesignConfig(progress=True, ga=ga), seed=4)
    assert [r.nodes for r in shown.routes] == [r.nodes for r in quiet.routes]
    quiet.validate(bloomington.constraints)


def test_genetic_tuning_values_are_used(bloomington):
    """Two GAConfig tuning fields changed: the same seed and budget search differently."""
    base = dict(time_budget_s=1e9, max_evaluations=40, population=10)
    cfg = DesignConfig(init="random", progress=False, ga=GAConfig(**base))
    ref = genetic_search(bloomington, cfg, seed=0)
    other = DesignConfig(init="random", progress=False,
                         ga=GAConfig(**base, extend_weight=0.0, trim_weight=0.5,
                                     min_grown_nodes=10))
    res = genetic_search(bloomington, other, seed=0)
    assert res.routes != ref.routes
    assert min(len(r) for r in res.routes) >= 2 and res.evaluations == 40


@pytest.mark.parametrize("kw, field", [
    (dict(population=1), "population"),
    (dict(elites=24), "elites"),
    (dict(tournament=0), "tournament"),
    (dict(max_evaluations=0), "max_evaluations"),
    (dict(time_budget_s=-1.0), "time_budget_s"),
    (dict(time_budget_s=float("inf")), "time_budget_s"),
    (dict(crossover_rate=1.5), "crossover_rate"),
    (dict(mutation_rate=float("nan")), "mutation_rate"),
    (dict(repeat_mutation_rate=1.0), "repeat_mutation_rate"),
    (dict(extend_weight=0.5), "mutation weights"),
    (dict(fill_demand_bias_min=0.8, fill_demand_bias_max=0.5), "fill_demand_bias_max"),
    (dict(child_attempts_per_slot=0), "child_attempts_per_slot"),
    (dict(route_attempts=2.5), "route_attempts"),
    (dict(min_grown_nodes=1), "min_grown_nodes"),
    (dict(demand_weight_floor=0.0), "demand_weight_floor"),
    (dict(reroute_jitter_min=2.0, reroute_jitter_max=1.0), "reroute_jitter_max"),
    (dict(fitness_seed_offset=-1), "fitness_seed_offset"),
])
def test_ga_config_rejects_bad_values(kw, field):
    with pytest.raises(TransitnetError, match=f"GAConfig.*{field}"):
        GAConfig(**kw)


@pytest.mark.slow
@pytest.mark.parametrize("alpha", [0.3, 1.0])
@pytest.mark.parametrize("init", ["transit_center", "random"])
def test_genetic_beats_every_greedy_baseline(bloomington, alpha, init):
    """Terminal reward R_final (fast evaluator, evaluation seed 0) of the GA design vs greedy."""
    cfg = DesignConfig(init=init, alpha=alpha, progress=False, ga=GAConfig(time_budget_s=60))
    score = {}
    for name in ("greedy_demand", "greedy_shortest", "genetic"):
        net = design(name, bloomington, cfg, seed=0)
        score[name], _, _ = terminal_reward(bloomington, net, alpha=alpha, mode="fast", seed=0)
    print(alpha, init, score)
    assert score["genetic"] > max(score["greedy_demand"], score["greedy_shortest"])


@pytest.mark.parametrize("name", HEURISTICS)
def test_heuristics_meet_min_nodes_on_mumford(city_named, name):
    """Mumford3 requires 12..25 nodes per route; dead ends below 12 are built again."""
    c = city_named("mumford3")
    assert c.constraints.min_nodes == 12
    for seed in range(2):
        net = design(name, c, DesignConfig(init="random"), seed=seed)
        net.validate(c.constraints)
        assert min(len(r) for r in net.routes) >= 12


def test_heuristic_that_cannot_reach_min_nodes_raises():
    from transitnet.data.city import DesignConstraints

    c = hand_city(2, 6)
    c.constraints = DesignConstraints(2, 7, 8)  # 7 nodes in a 6-node city: impossible
    for name in HEURISTICS:
        with pytest.raises(TransitnetError, match="short of L_min = 7"):
            design(name, c, DesignConfig(init="transit_center"), seed=0)


@pytest.mark.parametrize("name", HEURISTICS + ["genetic"])
def test_no_transit_centre_is_a_clear_error(name):
    c = hand_city()
    c.transit_center = None
    cfg = DesignConfig(init="transit_center", progress=False, ga=GAConfig(max_evaluations=2))
    with pytest.raises(TransitnetError, match="no transit centre"):
        design(name, c, cfg, seed=0)


def test_genetic_design_on_mandl_is_reproducible_and_valid(city_named):
    """The designer path (design("genetic")) on a second city: a fixed seed and evaluation budget
    give the same network twice, a feasible one, no worse than its best seeding construction."""
    mandl = city_named("mandl")
    cfg = DesignConfig(init="random", alpha=1.0, progress=False,
                       ga=GAConfig(time_budget_s=1e9, max_evaluations=30, population=8))
    a = design("genetic", mandl, cfg, seed=3)
    b = design("genetic", mandl, cfg, seed=3)
    assert [r.nodes for r in a.routes] == [r.nodes for r in b.routes]
    a.validate(mandl.constraints)
    _acceptable(mandl, [list(r.nodes) for r in a.routes])
    res = genetic_search(mandl, cfg, seed=3)
    assert [tuple(r.nodes) for r in a.routes] == res.routes
    assert res.fitness >= max(res.seed_fitness.values()) - 1e-9
    v, _, _ = terminal_reward(mandl, a, alpha=1.0, mode="fast", seed=cfg.ga.fitness_seed_offset + 3)
    assert v == pytest.approx(res.fitness)
