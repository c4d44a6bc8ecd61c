"""The learned designers: a trained GATv2 policy (`transitnet.learn`) builds the network.

- `learned`: greedy decoding (argmax at every step) — one episode, K fast simulations, all at
  route ends as in training (they do not change the routes: the policy sees no simulation);
- `mcts`: policy-guided tree search (`learn.tree_search`, settings `DesignConfig.mcts`): PUCT
  on the policy's priors, the critic's value at the leaves, one fast simulation per complete
  network it reaches (at most `mcts.max_evaluations`), the best evaluated network returned;
- `learned_genetic`: the genetic algorithm (`DesignConfig.ga`, its budget) with the policy as
  seeder of the first population and, for a share of the children, as the mutation that
  rebuilds one route given the others (`learn.policy_operator`, `DesignConfig.learned_ga`);
- `learned_best_of_n`: N networks sampled from the policy, the best by the fast evaluator's
  R_final kept (`DesignConfig.samples` = N, required). Cost per design: N episodes = N × K fast
  simulations (the K-th of each is the complete network's R_final). To give it no more
  simulations than the genetic designer's budget of E evaluations per design, choose
  N = ⌊E / K⌋ (Bloomington, K = 16: E = 500 → N = 31).

Which policy: `DesignConfig.policy` (a shipped name, a policy.pt or a RUN_DIR) for every
configuration, else `DesignConfig.policies` (DIR/<city>-a<α>-<init>/policy.pt), else the policy
shipped for the city, α and init — a clear error otherwise. One call does all of it:
`transitnet.learn.shipped.open_policy` (resolve, hash, load, check the city, fit the
constraints).

Simulations that select among samples use the genetic designer's rule for its fitness seed
(`ga.fitness_seed_offset + design seed`), never the seed the experiments evaluate with, so
best-of-N is judged out of sample like the genetic designer.
"""

from __future__ import annotations

from transitnet.data.city import City
from transitnet.designers.base import DesignConfig, register
from transitnet.errors import TransitnetError


def load_policy_file(path):
    """(LoadedPolicy, SHA-256) of a policy file: `learn.shipped.read_policy`, the loading step
    of `open_policy` (for callers that check a file before the city is read)."""
    from transitnet.learn.shipped import read_policy

    return read_policy(path)


def _open_policy(city: City, config: DesignConfig, policy_path=None):
    """(OpenedPolicy, mask rule it was trained with) of the configuration's policy (or
    `policy_path`), checked against the city and fitted to the constraints."""
    from transitnet.learn.shipped import open_policy

    r = config.resolved(city)
    opened = open_policy(policy_path if policy_path is not None else config.policy, city=city,
                         alpha=config.alpha, init=config.init, policies_dir=config.policies,
                         constraints=(r.n_routes, r.min_nodes, r.max_nodes))
    meta = getattr(opened.loaded, "meta", None) or {}
    return opened, (meta.get("ppo") or {}).get("mask_rule", "paper")


def learned_design(city: City, config: DesignConfig, seed: int, *, samples: int = 1,
                   policy_path=None):
    """(RouteNetwork, info) of one learned design; info adds policy, policy_sha256 and
    sim_seed (the selection simulations' seed) to `design_with_policy`'s info. `policy_path`
    (a policy.pt) overrides the configuration's policy."""
    from transitnet.learn.decode import design_with_policy

    opened, _ = _open_policy(city, config, policy_path)
    sim_seed = int(config.ga.fitness_seed_offset) + int(seed)
    net, info = design_with_policy(opened.loaded, opened.city, alpha=config.alpha,
                                   init=config.init, seed=int(seed), samples=int(samples),
                                   sim_config=config.sim_config, reward_config=config.reward,
                                   sim_seed=sim_seed)
    net, info["lengthened_routes"] = _obey_min_nodes(city, config, net, seed)
    info.update(policy=str(opened.path), policy_sha256=opened.sha256, sim_seed=sim_seed,
                simulations=int(info["fast_simulations"]))
    net.design_info = {"simulations": info["simulations"]}
    return net, info


def _obey_min_nodes(city: City, config: DesignConfig, net, seed: int):
    """(network on `city`, routes changed): routes below L_min lengthened
    (`genetic.lengthen_short_routes`); the R_final in info stays the policy's own network's."""
    from transitnet.designers.genetic import lengthen_short_routes
    from transitnet.network.routes import RouteNetwork

    routes, changed = lengthen_short_routes(city, config, [r.nodes for r in net.routes], seed)
    if changed:
        return RouteNetwork(city, routes), changed
    return (net if net.city is city else RouteNetwork(city, net.routes)), 0


def tree_search_design(city: City, config: DesignConfig, seed: int):
    """(RouteNetwork, info) of one `mcts` design (info: r_final, simulations, moves, forwards,
    policy, policy_sha256, sim_seed)."""
    from transitnet.learn.tree_search import TreeSearch

    opened, mask_rule = _open_policy(city, config)
    sim_seed = int(config.ga.fitness_seed_offset) + int(seed)
    search = TreeSearch(opened.loaded.model, opened.city, alpha=config.alpha, init=config.init,
                        seed=int(seed), sim_seed=sim_seed, config=config.mcts,
                        sim_config=config.sim_config, reward=config.reward,
                        mask_rule=mask_rule)
    net, info = search.run()
    net, info["lengthened_routes"] = _obey_min_nodes(city, config, net, seed)
    info.update(policy=str(opened.path), policy_sha256=opened.sha256, sim_seed=sim_seed)
    net.design_info = {"simulations": int(info["simulations"]), "forwards": int(info["forwards"]),
                       "moves": int(info["moves"]),
                       "simulations_per_move": int(info["simulations_per_move"])}
    return net, info


def learned_genetic_design(city: City, config: DesignConfig, seed: int):
    """(RouteNetwork, info) of one `learned_genetic` design: the genetic algorithm with the
    policy as seeder and route-rebuilding mutation (`learn.policy_operator`)."""
    from transitnet.designers.genetic import genetic_network
    from transitnet.learn.policy_operator import PolicyOperator

    opened, mask_rule = _open_policy(city, config)
    op = PolicyOperator(opened.loaded.model, opened.city, alpha=config.alpha, init=config.init,
                        seed=int(seed), mask_rule=mask_rule)
    net, res = genetic_network(city, config, seed, operator=op)
    net.design_info["policy_rebuilds"] = int(op.rebuilds)
    info = {"r_final": float(res.fitness), **net.design_info,
            "seed_fitness": dict(res.seed_fitness), "forwards": int(op.pv.forwards),
            "policy": str(opened.path),
            "policy_sha256": opened.sha256}
    return net, info


@register("learned_genetic")
def learned_genetic(city: City, config: DesignConfig, seed: int):
    """The genetic algorithm steered by the configuration's policy."""
    return learned_genetic_design(city, config, seed)[0]


@register("mcts")
def mcts(city: City, config: DesignConfig, seed: int):
    """Policy-guided tree search with the configuration's policy."""
    return tree_search_design(city, config, seed)[0]


@register("learned")
def learned(city: City, config: DesignConfig, seed: int):
    """Greedy decoding of the configuration's policy."""
    return learned_design(city, config, seed, samples=1)[0]


@register("learned_best_of_n")
def learned_best_of_n(city: City, config: DesignConfig, seed: int):
    """The best of `config.samples` networks sampled from the configuration's policy."""
    if config.samples is None:
        raise TransitnetError("learned_best_of_n needs the number of samples N (DesignConfig."
                              "samples, --learned-samples N); N = ⌊E / K⌋ gives it no more fast "
                              "simulations than a genetic budget of E evaluations")
    return learned_design(city, config, seed, samples=config.samples)[0]
