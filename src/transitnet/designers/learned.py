"""The learned designers: a trained GATv2 policy (`transitnet.learn`) builds the network.

- `learned`: greedy decoding (argmax at every step) — one episode, K fast simulations, all at
  route ends as in training (they do not change the routes: the policy sees no simulation);
- `learned_best_of_n`: N networks sampled from the policy, the best by the fast evaluator's
  R_final kept (`DesignConfig.samples` = N, required). Cost per design: N episodes = N × K fast
  simulations (the K-th of each is the complete network's R_final). To give it no more
  simulations than the genetic designer's budget of E evaluations per design, choose
  N = ⌊E / K⌋ (Bloomington, K = 16: E = 500 → N = 31).

Which policy (`transitnet.learn.shipped.policy_for`): `DesignConfig.policy` (a shipped name, a
policy.pt or a RUN_DIR) for every configuration, else `DesignConfig.policies` (DIR/<city>-a<α>-
<init>/policy.pt), else the policy shipped for the city, α and init — a clear error otherwise.

Simulations that select among samples use the genetic designer's rule for its fitness seed
(`ga.fitness_seed_offset + design seed`), never the seed the experiments evaluate with, so
best-of-N is judged out of sample like the genetic designer.
"""

from __future__ import annotations

import copy
import zipfile
from functools import lru_cache
from pathlib import Path

from transitnet.data.city import City, DesignConstraints
from transitnet.designers.base import DesignConfig, register
from transitnet.errors import TransitnetError


@lru_cache(maxsize=8)
def _load(path: str, sha256: str):
    from transitnet.learn.policy_file import load_policy

    return load_policy(path)


def load_policy_file(path):
    """The LoadedPolicy at `path` (cached per file content; PolicyError is one line)."""
    from transitnet.learn.policy_file import PolicyError
    from transitnet.learn.shipped import policy_sha256

    try:
        sha = policy_sha256(path)
    except FileNotFoundError:
        raise PolicyError(f"{path}: policy file not found") from None
    except IsADirectoryError:
        raise PolicyError(f"{path}: is a folder, not a policy file") from None
    if not zipfile.is_zipfile(path):  # torch.save writes a zip archive with its index at the end
        size = Path(path).stat().st_size
        raise PolicyError(f"{path}: not a policy file ({'empty' if size == 0 else f'{size} bytes'}"
                          f", not the archive torch.save writes: damaged, cut short or another "
                          f"kind of file)")
    return _load(str(path), sha), sha


def resolve_config_policy(city: City, config: DesignConfig):
    """The policy file a learned design of `city` with `config` uses (see module docstring)."""
    from transitnet.learn.shipped import policy_for

    return policy_for(city.name, config.alpha, config.init, policy=config.policy,
                      policies_dir=config.policies)


def _with_constraints(city: City, config: DesignConfig) -> City:
    """The city with K, L_min, L_max of `config` (the environment reads the city's)."""
    r = config.resolved(city)
    cons = DesignConstraints(r.n_routes, r.min_nodes, r.max_nodes)
    if cons == city.constraints:
        return city
    c = copy.copy(city)
    c.constraints = cons
    return c


def check_city_readable(city: City) -> None:
    """A city the policy can read: nodes with road links (the graph the GNN walks)."""
    if city.n_nodes < 2 or city.n_links < 1:
        raise TransitnetError(f"city {city.name}: a policy needs a road graph with links, got "
                              f"{city.n_nodes} node(s) and {city.n_links} link(s)")


def learned_design(city: City, config: DesignConfig, seed: int, *, samples: int = 1,
                   policy_path=None):
    """(RouteNetwork, info) of one learned design; info adds policy, policy_sha256 and
    sim_seed (the selection simulations' seed) to `design_with_policy`'s info."""
    from transitnet.learn.decode import design_with_policy

    path = policy_path if policy_path is not None else resolve_config_policy(city, config)
    policy, sha = load_policy_file(path)
    check_city_readable(city)
    sim_seed = int(config.ga.fitness_seed_offset) + int(seed)
    net, info = design_with_policy(policy, _with_constraints(city, config), alpha=config.alpha,
                                   init=config.init, seed=int(seed), samples=int(samples),
                                   sim_config=config.sim_config, reward_config=config.reward,
                                   sim_seed=sim_seed)
    if net.city is not city:  # routes on the caller's City object
        from transitnet.network.routes import RouteNetwork

        net = RouteNetwork(city, net.routes)
    info.update(policy=str(path), policy_sha256=sha, sim_seed=sim_seed)
    return net, info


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
