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
from transitnet.learn.graphs import CityGraph
from transitnet.learn.model import ActorCritic, masked_log_softmax_per_graph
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
        self.graph = CityGraph.from_env(self.env)
        self.gen = torch.Generator().manual_seed(int(seed))
        self.rng = np.random.default_rng([int(seed), 0x0DE])
        self._static = None
        self.rebuilds = 0

    @torch.no_grad()
    def _choose(self, obs, greedy: bool) -> int:
        n = self.graph.n_nodes
        x = torch.from_numpy(np.asarray(obs["x"], dtype=np.float32))
        mask = torch.from_numpy(np.asarray(obs["action_mask"], dtype=bool))
        if self._static is None and self.model.cfg.split:
            self._static = self.model.static_embedding(x, self.graph)
        logits, _ = self.graph.forward(self.model, x, 1, mask=mask,
                                       static_embedding=self._static)
        _, _, batch = self.graph.stacked(1)
        logp = masked_log_softmax_per_graph(logits, mask, batch, 1).view(1, n)
        return int(logp.argmax()) if greedy else int(gumbel_argmax(logp, self.gen)[0])

    def _episode(self, greedy: bool, routes=()) -> list[tuple[int, ...]]:
        was = self.model.training
        self.model.eval()
        try:
            obs, _ = self.env.reset(seed=int(self.rng.integers(2**31)),
                                    options={"routes": list(routes)} if routes else None)
            while not self.env.builder.done:
                obs, *_ = self.env.step(self._choose(obs, greedy))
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
