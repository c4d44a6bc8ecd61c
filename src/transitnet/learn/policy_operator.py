"""The policy as an operator of the genetic algorithm (designer `learned_genetic`, issue 22).

Holliday et al.'s neural evolutionary algorithm uses a learned policy inside an evolutionary
search: here the policy (1) fills the head of the first population with whole networks it
decodes (the first greedy, the rest sampled) and (2), as a mutation some of the time, rebuilds
one route given the others — the environment starts from the partial network of the other
K − 1 routes (`RouteDesignEnv.reset(options={"routes": …})`) and the policy builds the missing
one, seeing the others as completed routes, as in training. No simulation happens here (the
environment runs with `simulate=False`): every simulation is the GA's fitness evaluation, so
the GA's budget counts them all.
"""

from __future__ import annotations

import numpy as np
import torch

from transitnet.env.design_env import RouteDesignEnv
from transitnet.learn.model import ActorCritic
from transitnet.learn.policy_value import PolicyValue
from transitnet.learn.ppo_math import gumbel_argmax


class PolicyOperator:
    """Whole networks and single routes from a policy, seeded (`seed`)."""

    def __init__(self, model: ActorCritic, city, *, alpha: float, init: str, seed: int,
                 mask_rule: str = "paper", n_routes=None, max_nodes=None, min_nodes=None):
        self.model = model
        self.env = RouteDesignEnv(city, init=init, alpha=alpha, sim_mode="fast",
                                  mask_rule=mask_rule, feature_set=model.cfg.features,
                                  simulate=False, n_routes=n_routes, max_nodes=max_nodes,
                                  min_nodes=min_nodes)
        self.pv = PolicyValue(model, self.env)
        self.gen = torch.Generator().manual_seed(int(seed))
        self.rng = np.random.default_rng([int(seed), 0x0DE])
        self.rebuilds = 0

    def _choose(self, greedy: bool) -> int:
        logp, _, _ = self.pv([self.env])
        if greedy:
            return int(np.argmax(logp[0]))
        return int(gumbel_argmax(torch.from_numpy(logp), self.gen)[0])

    def _episode(self, greedy: bool, routes=()) -> list[tuple[int, ...]]:
        was = self.model.training
        self.model.eval()
        try:
            self.env.reset(seed=int(self.rng.integers(2**31)),
                           options={"routes": list(routes)} if routes else None)
            while not self.env.builder.done:
                self.env.step(self._choose(greedy))
        finally:
            self.model.train(was)
        return [tuple(int(v) for v in r) for r in self.env.builder.routes]

    def networks(self, n: int) -> list[list[tuple[int, ...]]]:
        """`n` whole networks: the greedy one, then `n − 1` sampled."""
        return [self._episode(greedy=(i == 0)) for i in range(int(n))]

    def rebuild(self, routes, index: int) -> tuple[int, ...]:
        """Route `index` of `routes` built anew by the policy (sampled), the others kept."""
        others = [r for i, r in enumerate(routes) if i != int(index)]
        self.rebuilds += 1
        return self._episode(greedy=False, routes=others)[-1]
