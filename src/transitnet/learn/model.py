"""The GATv2 actor-critic of the paper (appendix "Policy Network") and its CPU-fast default.

A linear projection of the node features, a stack of GATv2 blocks (pre-layer-norm → GATv2Conv
with the edge features, heads averaged → tanh → dropout, plus a residual: identity when widths
match, a linear projection otherwise), then

- the actor: one MLP shared by all nodes scores every node (pointer-style); the environment's
  action mask restricts a softmax *per graph* (`masked_log_softmax_per_graph`, a segment
  softmax over the nodes of each graph of a batch, no padding);
- the critic: mean ‖ max pooling of the node embeddings per graph → MLP → one value per graph.

No layer depends on the number of nodes, so one set of parameters serves every city.

Graphs of a batch are stacked PyG style: node rows of all graphs one after another, `batch[i]`
the graph of node row i, edge indices offset by each graph's first row.
"""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass, fields

import torch
from torch import nn
from torch_geometric.nn import GATv2Conv, global_max_pool, global_mean_pool
from torch_geometric.utils import scatter

from transitnet.errors import TransitnetError
from transitnet.learn.ppo_math import running_moments

N_PROGRESS = 4  # (routes done / K, nodes of the current route / L_max, Ψ, ω): `episode_progress`
MASKED_LOGIT = -1.0e9
"""Logit given to masked nodes: exp() underflows to exactly 0, yet stays finite (no NaN in the
entropy's p·log p or its gradient, as −inf would give)."""


@dataclass(frozen=True)
class ModelConfig:
    """Every architecture setting of `ActorCritic` (saved with each policy)."""

    name: str = "default"
    node_features: int = 16
    edge_features: int = 2
    proj_channels: int = 32
    channels: tuple[int, ...] = (32, 32, 32)
    heads: tuple[int, ...] = (1, 1, 1)
    attn_dropout: tuple[float, ...] = (0.0, 0.0, 0.0)
    block_dropout: tuple[float, ...] = (0.0, 0.0, 0.0)  # on each block's output
    head_dropout: float = 0.0  # in the hidden layers of the actor and critic MLPs
    actor_hidden: tuple[int, ...] = (64, 64)
    critic_hidden: tuple[int, ...] = (64, 64)
    activation: str = "tanh"
    pre_layer_norm: bool = True
    # The structural saving (empty = off, the paper's model): the GATv2 stack sees only these
    # feature columns, which do not change during an episode, so for a batch of one city's states
    # it runs once per batch instead of once per state; the other (route-dependent) columns enter
    # a light per-node layer and `dynamic_rounds` rounds of neighbour-mean message passing.
    static_features: tuple[int, ...] = ()
    dynamic_channels: int = 32
    dynamic_rounds: int = 2
    # Standardise every node feature by running statistics over the training states (buffers
    # of the model, saved in the policy). The demand features are tiny in raw form (mean ~0.01,
    # std across states ~0.009 on Bloomington); without this the critic learned no value at all
    # (explained variance 0.00 after 3 epochs of value regression; 0.3 with it).
    normalize_inputs: bool = True
    # Time-aware critic: the value also sees the episode's progress (routes done / K, nodes of
    # the current route / L_max) and the network's Ψ and ω so far, which the node features do
    # not hold; the actor does not. The return-to-go is mostly (steps left) x (40Ψ − 20ω), so
    # without them the critic explained none of it (explained variance ≈ 0 over 120 episodes
    # on Bloomington, docs/model.md §15.5).
    critic_progress: bool = False
    # The scalings of the node and edge features the policy reads (`env.features.FEATURE_SETS`):
    # the paper's per-city ones (the shipped Bloomington policies) or the fixed ones of a policy
    # for many cities (issue 21). The environments of its training and designs use the same.
    features: str = "paper"

    def __post_init__(self):
        from transitnet.env.features import check_feature_set

        check_feature_set(self.features)
        n = len(self.channels)
        if n == 0:
            raise TransitnetError("ModelConfig: at least one GATv2 block is needed")
        for f in ("heads", "attn_dropout", "block_dropout"):
            if len(getattr(self, f)) != n:
                raise TransitnetError(f"ModelConfig: {f} has {len(getattr(self, f))} entries, "
                                      f"channels has {n}")
        if self.activation not in ACTIVATIONS:
            raise TransitnetError(f"ModelConfig: unknown activation {self.activation!r}; "
                                  f"choose one of {', '.join(ACTIVATIONS)}")
        if min(self.channels) < 1 or min(self.heads) < 1 or self.proj_channels < 1:
            raise TransitnetError("ModelConfig: channels, heads and proj_channels must be >= 1")
        # stated maxima (transitnet.data.limits), checked before any weight is allocated: a policy
        # file that claims 10^6 channels is refused here, not by an allocation of terabytes
        from transitnet.data.limits import (MAX_HEADS, MAX_LAYERS, MAX_PARAMETERS, MAX_WIDTH,
                                       check_count)

        for f in ("channels", "heads", "actor_hidden", "critic_hidden", "static_features"):
            check_count(f"ModelConfig: the number of {f} entries", len(getattr(self, f)),
                        0, MAX_LAYERS)
        for f in ("node_features", "edge_features", "proj_channels", "dynamic_channels"):
            check_count(f"ModelConfig.{f}", getattr(self, f), 1, MAX_WIDTH)
        check_count("ModelConfig.dynamic_rounds", self.dynamic_rounds, 0, MAX_LAYERS)
        for f in ("channels", "actor_hidden", "critic_hidden"):
            for v in getattr(self, f):
                check_count(f"ModelConfig.{f}", v, 1, MAX_WIDTH)
        for v in self.heads:
            check_count("ModelConfig.heads", v, 1, MAX_HEADS)
        widths = (self.proj_channels,) + tuple(self.channels)
        weights = sum(2 * h * a * b for h, a, b in zip(self.heads, widths, widths[1:]))
        for hidden in (self.actor_hidden, self.critic_hidden):
            sizes = (widths[-1] * 2,) + tuple(hidden) + (1,)
            weights += sum(a * b for a, b in zip(sizes, sizes[1:]))
        if weights > MAX_PARAMETERS:
            raise TransitnetError(f"ModelConfig: about {weights:,} weights, more than the "
                                  f"{MAX_PARAMETERS:,} a policy may have")
        bad = [c for c in self.static_features if not 0 <= c < self.node_features]
        if bad or len(set(self.static_features)) != len(self.static_features):
            raise TransitnetError(f"ModelConfig: static_features {list(self.static_features)} "
                                  f"must be distinct columns 0..{self.node_features - 1}")
        if len(self.static_features) == self.node_features:
            raise TransitnetError("ModelConfig: static_features leaves no route-dependent column")
        from transitnet.env.features import ALPHA_COLUMN, reads_alpha

        if reads_alpha(self.features) and ALPHA_COLUMN in self.static_features:
            raise TransitnetError(f"ModelConfig: column {ALPHA_COLUMN} (α) cannot be static: "
                                  f"states of one city may differ in α")

    @property
    def split(self) -> bool:
        """Whether the model uses the static/dynamic split (the structural saving)."""
        return bool(self.static_features)

    @property
    def dynamic_features(self) -> tuple[int, ...]:
        return tuple(c for c in range(self.node_features) if c not in self.static_features)

    @classmethod
    def named(cls, name: str) -> "ModelConfig":
        """`paper` (the paper's model), `default` (the CPU-fast model, see BENCHMARKS.md),
        `general` (its size-free features) or `general_alpha` (those and α)."""
        if name not in NAMED_MODELS:
            raise TransitnetError(f"unknown model {name!r}; choose one of {', '.join(NAMED_MODELS)}")
        return NAMED_MODELS[name]

    def to_dict(self) -> dict:
        d = asdict(self)
        return {k: list(v) if isinstance(v, tuple) else v for k, v in d.items()}

    @classmethod
    def from_dict(cls, d: dict) -> "ModelConfig":
        names = {f.name for f in fields(cls)}
        unknown = set(d) - names
        if unknown:
            raise TransitnetError(f"ModelConfig: unknown fields {sorted(unknown)}")
        return cls(**{k: tuple(v) if isinstance(v, list) else v for k, v in d.items()})


ACTIVATIONS = {"tanh": nn.Tanh, "relu": nn.ReLU}

NAMED_MODELS = {
    "paper": ModelConfig(
        name="paper", proj_channels=64, channels=(128, 128, 64, 64), heads=(8, 8, 4, 4),
        attn_dropout=(0.0, 0.05, 0.10, 0.10), block_dropout=(0.0, 0.05, 0.10, 0.10),
        actor_hidden=(256, 128, 64), critic_hidden=(256, 128, 64)),
    # CPU cost per graph grows with edges x sum(heads x channels): 96 here vs 2,560 for `paper`
    # (../shared/docs/learner-costs.md); and the GATv2 stack runs over the five static columns
    # (x, y, degree, d_out, d_in) once per batch. Chosen by measurement, see BENCHMARKS.md.
    "default": ModelConfig(static_features=(0, 1, 2, 3, 4), critic_progress=True),
    # the default architecture on the size-free features: one policy for many cities (issue 21)
    "general": ModelConfig(name="general", static_features=(0, 1, 2, 3, 4), critic_progress=True,
                           features="general"),
    # the same reading α as a 17th column: one policy for every modal split (issue 21). α is a
    # dynamic column (not in the GATv2 stack's static ones): a batch may mix α on one city
    "general_alpha": ModelConfig(name="general_alpha", node_features=17,
                                 static_features=(0, 1, 2, 3, 4), critic_progress=True,
                                 features="general_alpha"),
}


def _mlp(sizes, act, dropout: float) -> nn.Sequential:
    layers = []
    for a, b in zip(sizes[:-2], sizes[1:-1]):
        layers += [nn.Linear(a, b), act()]
        if dropout > 0:
            layers.append(nn.Dropout(dropout))
    layers.append(nn.Linear(sizes[-2], sizes[-1]))
    return nn.Sequential(*layers)


class GATv2Block(nn.Module):
    """Pre-LN → GATv2Conv (heads averaged, edge features) → activation → dropout, + residual."""

    def __init__(self, c_in: int, c_out: int, heads: int, attn_dropout: float,
                 block_dropout: float, edge_dim: int, act, pre_layer_norm: bool):
        super().__init__()
        self.norm = nn.LayerNorm(c_in) if pre_layer_norm else nn.Identity()
        self.conv = GATv2Conv(c_in, c_out, heads=heads, concat=False, dropout=attn_dropout,
                              edge_dim=edge_dim)
        self.act = act()
        self.drop = nn.Dropout(block_dropout) if block_dropout > 0 else nn.Identity()
        self.skip = nn.Identity() if c_in == c_out else nn.Linear(c_in, c_out, bias=False)

    def forward(self, h, edge_index, edge_attr):
        y = self.conv(self.norm(h), edge_index, edge_attr)
        return self.skip(h) + self.drop(self.act(y))


class ActorCritic(nn.Module):
    """Shared GATv2 backbone, per-node actor scores, per-graph critic value."""

    def __init__(self, cfg: ModelConfig):
        super().__init__()
        self.cfg = cfg
        act = ACTIVATIONS[cfg.activation]
        f = cfg.node_features
        self.register_buffer("input_mean", torch.zeros(f))
        self.register_buffer("input_var", torch.ones(f))
        self.register_buffer("input_count", torch.zeros((), dtype=torch.float64))
        n_in = len(cfg.static_features) if cfg.split else cfg.node_features
        self.proj = nn.Linear(n_in, cfg.proj_channels)
        widths = (cfg.proj_channels,) + tuple(cfg.channels)
        self.blocks = nn.ModuleList(
            GATv2Block(widths[i], widths[i + 1], cfg.heads[i], cfg.attn_dropout[i],
                       cfg.block_dropout[i], cfg.edge_features, act, cfg.pre_layer_norm)
            for i in range(len(cfg.channels)))
        d = widths[-1]
        if cfg.split:
            dc = cfg.dynamic_channels
            self.dyn_in = nn.Linear(len(cfg.dynamic_features) + d, dc)
            self.dyn_rounds = nn.ModuleList(nn.Linear(2 * dc, dc)
                                            for _ in range(cfg.dynamic_rounds))
            self.dyn_act = act()
            d = dc
            self.register_buffer("_static_idx", torch.tensor(cfg.static_features), persistent=False)
            self.register_buffer("_dynamic_idx", torch.tensor(cfg.dynamic_features),
                                 persistent=False)
        self.actor = _mlp((d,) + tuple(cfg.actor_hidden) + (1,), act, cfg.head_dropout)
        n_critic = 2 * d + (N_PROGRESS if cfg.critic_progress else 0)
        self.critic = _mlp((n_critic,) + tuple(cfg.critic_hidden) + (1,), act, cfg.head_dropout)
        self._init_weights()

    def _init_weights(self) -> None:
        """Orthogonal init of every weight matrix (gain √2, the CleanRL convention), zero
        biases; the actor's last layer with gain 0.01 (near-uniform first policy), the critic's
        with gain 1."""
        for mod in self.modules():
            w = getattr(mod, "weight", None)
            if isinstance(mod, nn.LayerNorm) or not isinstance(w, torch.Tensor) or w.dim() != 2:
                continue
            nn.init.orthogonal_(w, gain=math.sqrt(2))
            b = getattr(mod, "bias", None)
            if isinstance(b, torch.Tensor):
                nn.init.zeros_(b)
        nn.init.orthogonal_(self.actor[-1].weight, gain=0.01)
        nn.init.orthogonal_(self.critic[-1].weight, gain=1.0)

    @torch.no_grad()
    def update_input_stats(self, x) -> None:
        """Fold node-feature rows x (..., F) into the running mean/variance
        (`ppo_math.running_moments`, float64 accumulation)."""
        if not self.cfg.normalize_inputs or x.numel() == 0:
            return
        x = x.detach().to(torch.float64).reshape(-1, x.shape[-1])
        b_count = x.shape[0]
        b_mean, b_var = x.mean(0), x.var(0, unbiased=False)
        mean, var, count = running_moments(self.input_mean.double(), self.input_var.double(),
                                           self.input_count.item(), b_mean, b_var, b_count)
        self.input_mean.copy_(mean.to(self.input_mean.device, torch.float32))
        self.input_var.copy_(var.to(self.input_var.device, torch.float32))
        self.input_count.fill_(count)

    def normalize(self, x):
        if not self.cfg.normalize_inputs:
            return x
        return ((x - self.input_mean) / torch.sqrt(self.input_var + 1e-8)).clamp(-10.0, 10.0)

    def backbone(self, x, edge_index, edge_attr):
        """The GATv2 stack (over the static columns only when the model is split)."""
        if self.cfg.split:
            x = x.index_select(-1, self._static_idx)
        h = self.proj(x)
        for blk in self.blocks:
            h = blk(h, edge_index, edge_attr)
        return h

    def _dynamic(self, x, h_static, neighbour_mean):
        z = self.dyn_act(self.dyn_in(torch.cat([x.index_select(-1, self._dynamic_idx), h_static],
                                                dim=-1)))
        for lin in self.dyn_rounds:
            z = z + self.dyn_act(lin(torch.cat([z, neighbour_mean(z)], dim=-1)))
        return z

    def _value(self, pooled, progress):
        if self.cfg.critic_progress:
            if progress is None:
                progress = pooled.new_zeros((pooled.shape[0], N_PROGRESS))
            pooled = torch.cat([pooled, progress.to(pooled.dtype)], dim=-1)
        return self.critic(pooled).squeeze(-1)

    def _heads(self, h, batch, num_graphs, progress=None):
        logits = self.actor(h).squeeze(-1)
        pooled = torch.cat([global_mean_pool(h, batch, num_graphs),
                            global_max_pool(h, batch, num_graphs)], dim=-1)
        return logits, self._value(pooled, progress)

    def forward(self, x, edge_index, edge_attr, batch, num_graphs: int, progress=None):
        """Returns (node_logits (N_total,), values (num_graphs,)); logits are unmasked.

        Any batch of graphs (of any cities); see `forward_city` for the fast path of B states
        of one city."""
        x = self.normalize(x)
        h = self.backbone(x, edge_index, edge_attr)
        if self.cfg.split:
            src, dst = edge_index
            deg = torch.zeros(x.shape[0], dtype=h.dtype, device=h.device).index_add_(
                0, dst, torch.ones_like(dst, dtype=h.dtype))

            def neighbour_mean(z):
                s = torch.zeros_like(z).index_add_(0, dst, z.index_select(0, src))
                return s / deg.clamp_min(1.0).unsqueeze(-1)

            h = self._dynamic(x, h, neighbour_mean)
        return self._heads(h, batch, num_graphs, progress)

    def forward_city(self, x, graph, num_graphs: int, mask=None, static_embedding=None,
                     progress=None):
        """`forward` for `num_graphs` states of one city (`graph`: a `learn.graphs.CityGraph`),
        node rows stacked graph after graph. Same result; with the split model the GATv2 stack
        runs once (the static columns are the same in every state of a city; pass its output
        as `static_embedding` to reuse it while the parameters do not change, e.g. during a
        rollout), the neighbour means are one dense matmul with the city's mean-adjacency
        matrix, and given the action `mask` (b·n bool) only admissible nodes are scored (the
        others get `MASKED_LOGIT`, which the masked softmax gives them anyway)."""
        b, n = num_graphs, graph.n_nodes
        if not self.cfg.split:
            ei, ea, batch = graph.stacked(b)
            logits, values = self.forward(x, ei, ea, batch, b, progress)
            return (logits if mask is None else logits.masked_fill(~mask, MASKED_LOGIT)), values
        if static_embedding is None:
            static_embedding = self.static_embedding(x[:n], graph)
        x = self.normalize(x)
        h1 = static_embedding
        adj = graph.mean_adjacency()
        xb = x.view(b, n, -1)
        hb = h1.unsqueeze(0).expand(b, n, h1.shape[-1])
        z = self._dynamic(xb, hb, lambda z: torch.matmul(adj, z))  # (b, n, c)
        pooled = torch.cat([z.mean(dim=1), z.amax(dim=1)], dim=-1)
        values = self._value(pooled, progress)
        z = z.reshape(b * n, -1)
        if mask is None:
            return self.actor(z).squeeze(-1), values
        rows = mask.nonzero().squeeze(-1)
        logits = torch.full((b * n,), MASKED_LOGIT, dtype=z.dtype, device=z.device)
        logits = logits.index_put((rows,), self.actor(z.index_select(0, rows)).squeeze(-1))
        return logits, values

    def static_embedding(self, x_one, graph):
        """The GATv2 stack over one state's static columns (split model only; raw features)."""
        return self.backbone(self.normalize(x_one), graph.edge_index_dev, graph.edge_attr_dev)


def episode_progress(env) -> tuple[float, float, float, float]:
    """The critic's progress input for a `RouteDesignEnv`: (routes done / K, nodes / L_max, Ψ, ω)."""
    b = env.builder
    return (len(b.routes) / b.n_routes, len(b.current) / b.max_nodes,
            env.psi, env.omega)


def n_parameters(model: nn.Module) -> int:
    return sum(p.numel() for p in model.parameters())


def masked_log_softmax_per_graph(logits, mask, batch, num_graphs: int | None = None):
    """log π(node) per graph: a softmax over each graph's admissible nodes (segment softmax).

    Masked nodes get log-probability ≈ −1e9 (probability exactly 0); the probabilities equal
    `torch_geometric.utils.softmax` over the masked logits. Every graph needs one admissible node.
    """
    masked = logits.masked_fill(~mask, MASKED_LOGIT)
    if num_graphs is None:
        num_graphs = int(batch.max()) + 1 if batch.numel() else 0
    top = scatter(masked.detach(), batch, 0, dim_size=num_graphs, reduce="max")
    shifted = masked - top[batch]
    lse = scatter(shifted.exp(), batch, 0, dim_size=num_graphs, reduce="sum").log()
    return shifted - lse[batch]


def entropy_per_graph(logp, mask, batch, num_graphs: int):
    """Entropy of each graph's masked categorical (masked nodes contribute 0)."""
    plogp = torch.where(mask, logp.exp() * logp, torch.zeros_like(logp))
    return -scatter(plogp, batch, 0, dim_size=num_graphs, reduce="sum")
