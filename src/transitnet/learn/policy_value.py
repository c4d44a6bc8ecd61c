"""One batched policy-value forward on construction states of one city, for the searches that
steer by the policy (`tree_search`, `policy_operator`): the masked log-probabilities of every
node and the critic's value (with the episode-progress input it was trained with)."""

from __future__ import annotations

import numpy as np
import torch

from transitnet.learn.graphs import CityGraph
from transitnet.learn.model import ActorCritic, episode_progress, masked_log_softmax_per_graph


class PolicyValue:
    """`pv(envs)` → (log π (b × n, −1e9-ish where masked), values (b,)) of `RouteDesignEnv`
    states of one city; the split model's static embedding is computed once (the parameters
    do not change during a search); `forwards` counts the states scored."""

    def __init__(self, model: ActorCritic, env):
        self.model = model
        self.graph = CityGraph.from_env(env)
        self._static = None
        self.forwards = 0

    @torch.no_grad()
    def __call__(self, envs) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """(log-probabilities (b, n), values (b,), masks (b, n) bool)."""
        b, n = len(envs), self.graph.n_nodes
        masks = np.stack([e.builder.mask() for e in envs])
        x = np.concatenate([e.features.matrix(m) for e, m in zip(envs, masks)]).astype(np.float32)
        xt, mt = torch.from_numpy(x), torch.from_numpy(masks.reshape(-1))
        if self._static is None and self.model.cfg.split:
            self._static = self.model.static_embedding(xt[:n], self.graph)
        prog = torch.tensor([episode_progress(e) for e in envs], dtype=torch.float32)
        logits, values = self.graph.forward(self.model, xt, b, mask=mt,
                                            static_embedding=self._static, progress=prog)
        _, _, batch = self.graph.stacked(b)
        logp = masked_log_softmax_per_graph(logits, mt, batch, b).view(b, n)
        self.forwards += b
        return logp.numpy(), values.view(-1).numpy(), masks
