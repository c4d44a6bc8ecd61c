"""Batches of one city's design states as stacked PyG tensors, built cheaply.

The road graph of a city is fixed during training and decoding; only the node features and the
action mask change from step to step. So the stacked edge list, edge features and `batch`
vector of B copies of the graph are built once per batch size and reused: a batch of B
observations costs one `torch.from_numpy` of the (B·n, 16) feature rows and masks (no
`torch_geometric.data.Batch.from_data_list`, which rebuilds all of it every step).
"""

from __future__ import annotations

import numpy as np
import torch


class CityGraph:
    """The fixed structure of one city's graph and its stacked copies for B graphs."""

    def __init__(self, edge_index: np.ndarray, edge_attr: np.ndarray, n_nodes: int,
                 device: str | torch.device = "cpu"):
        self.n_nodes = int(n_nodes)
        self.device = torch.device(device)
        self.edge_index = torch.as_tensor(np.asarray(edge_index, dtype=np.int64))
        self.edge_attr = torch.as_tensor(np.asarray(edge_attr, dtype=np.float32))
        self._cache: dict[int, tuple[torch.Tensor, torch.Tensor, torch.Tensor]] = {}
        self.edge_index_dev = self.edge_index.to(self.device)
        self.edge_attr_dev = self.edge_attr.to(self.device)
        self._adj = None

    def mean_adjacency(self) -> torch.Tensor:
        """(n, n) dense matrix A with A[i, j] = 1/indeg(i) for each edge j → i (row 0 if none)."""
        if self._adj is None:
            n = self.n_nodes
            src, dst = self.edge_index
            a = torch.zeros(n, n, dtype=torch.float32)
            a.index_put_((dst, src), torch.ones(src.shape[0]), accumulate=True)
            a = a / a.sum(dim=1, keepdim=True).clamp_min(1.0)
            self._adj = a.to(self.device)
        return self._adj

    @classmethod
    def from_env(cls, env, device="cpu") -> "CityGraph":
        return cls(env.edge_index, env.edge_attr, env.city.n_nodes, device)

    def stacked(self, b: int):
        """(edge_index, edge_attr, batch) of b copies of the graph, on the device (cached)."""
        if b not in self._cache:
            n, e = self.n_nodes, self.edge_index.shape[1]
            offs = (torch.arange(b, dtype=torch.int64) * n).repeat_interleave(e)
            ei = self.edge_index.repeat(1, b) + offs
            ea = self.edge_attr.repeat(b, 1)
            batch = torch.arange(b, dtype=torch.int64).repeat_interleave(n)
            self._cache[b] = (ei.to(self.device), ea.to(self.device), batch.to(self.device))
        return self._cache[b]

    def forward(self, model, x: torch.Tensor, b: int, mask=None, static_embedding=None,
                progress=None):
        """model on b states of this city -> (logits (b·n,), values (b,)) (`forward_city`)."""
        return model.forward_city(x, self, b, mask=mask, static_embedding=static_embedding,
                                  progress=progress)
