"""A learned route-set constructor for the literature's static objective (Mandl/Mumford; issue 12).

Why not the Bloomington policy: that one grows a route node by node and can end at a dead end
below L_min (Mumford1–3 need 10–12 nodes). Here a *step picks a whole route* from the
`RoutePool` (road shortest paths between two terminals, extended by further shortest paths to
reach L_min — the construction the strongest learned peers use), so a route is never stranded
short. An episode picks K routes one after another; every route after the first must touch the
network built so far, so the set is connected by construction (any connected set can be built
in such an order, so nothing is lost); `StaticSpace.repair` then covers nodes still uncovered.
The terminal reward is −objective (w·C_p/C_p,ref + (1 − w)·C_o/C_o,ref) of the repaired set.

The network: a GATv2 encoder (PyG `GATv2Conv`, the same blocks as `learn.model`) over the road
graph with static node features (demand from / to the node, position, degree, mean link time)
and the link time as edge feature. Its output does not change during an episode, so it runs
once per episode (once per set of weights when designing), not once per step. A candidate
route is scored by an MLP of (the mean embedding of its nodes, its static numbers: direct
demand, time, length) plus the *state*: the share of demand it would newly serve without a
transfer, the uncovered nodes it would cover, how many chosen routes already pass its nodes,
and the progress k/K. Softmax over the candidates that are allowed.

Training is REINFORCE with the batch-mean baseline (the reward is terminal only and an episode
is K ≤ 60 steps; a critic would add cost and no information the batch mean lacks), an entropy
bonus, Adam. It trains *on the instance it designs for*, inside the benchmark's budget (so the
reported wall time includes training): an instance is a fixed city, and per-instance training
is what the budget pays for; no policy trained on other cities is assumed.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
import torch
from torch import nn
from torch_geometric.nn import GATv2Conv

from transitnet.data.city import City, DesignConstraints
from transitnet.errors import TransitnetError



@dataclass(frozen=True)
class StaticPolicyConfig:
    """Architecture and training settings of the learned static constructor."""

    hidden: int = 64
    layers: int = 3
    heads: int = 4
    lr: float = 1e-3
    batch_episodes: int = 8
    """Episodes per update (the baseline is their mean reward)."""
    entropy_coef: float = 0.01
    temperature: float = 1.0
    """Sampling temperature when designing (training samples at 1)."""
    train_share: float = 0.6
    """Share of the designer's budget spent training; the rest samples (best-of-N)."""
    infeasible_penalty: float = 3.0
    """Reward −penalty for an episode whose set repair cannot make feasible (rare)."""

    def __post_init__(self):
        if self.hidden < 4 or self.hidden % self.heads:
            raise TransitnetError("StaticPolicyConfig.hidden must be >= 4 and a multiple of heads")
        if self.layers < 1 or self.batch_episodes < 2:
            raise TransitnetError("StaticPolicyConfig: layers >= 1, batch_episodes >= 2")
        if not 0.0 < self.train_share < 1.0:
            raise TransitnetError("StaticPolicyConfig.train_share must be in (0, 1)")


def node_features(city: City) -> np.ndarray:
    """Static per-node inputs: demand from and to the node (share of the largest), x and y
    (standardised), degree and mean incident link time (share of the largest)."""
    d = np.asarray(city.demand, dtype=float)
    out, inn = d.sum(1), d.sum(0)
    xy = np.asarray(city.xy, dtype=float)
    xy = (xy - xy.mean(0)) / np.maximum(xy.std(0), 1e-9)
    deg = city.degree.astype(float)
    src, _ = city.directed_edges
    sum_t = np.bincount(src, weights=np.tile(city.link_time, 2), minlength=city.n_nodes)
    mean_t = np.divide(sum_t, deg, out=np.zeros_like(sum_t), where=deg > 0)
    cols = [out / max(out.max(), 1e-9), inn / max(inn.max(), 1e-9), xy[:, 0], xy[:, 1],
            deg / max(deg.max(), 1.0), mean_t / max(mean_t.max(), 1e-9)]
    return np.stack(cols, axis=1).astype(np.float32)


N_NODE = 6
N_CAND_STATIC = 3  # direct demand share × K, time / max, nodes / L_max
N_CAND_STATE = 4  # newly direct-served share × K, newly covered / L_max, overlap, progress


class RouteChooser(nn.Module):
    """GATv2 encoder of the road graph + a scorer of candidate routes (see module docstring)."""

    def __init__(self, cfg: StaticPolicyConfig):
        super().__init__()
        h = cfg.hidden
        self.inp = nn.Linear(N_NODE, h)
        self.convs = nn.ModuleList(GATv2Conv(h, h // cfg.heads, heads=cfg.heads, edge_dim=1)
                                   for _ in range(cfg.layers))
        self.norms = nn.ModuleList(nn.LayerNorm(h) for _ in range(cfg.layers))
        self.cand = nn.Linear(h + N_CAND_STATIC, h)
        self.state = nn.Linear(N_CAND_STATE, h, bias=False)
        self.out = nn.Sequential(nn.Tanh(), nn.Linear(h, 1))

    def encode(self, x, edge_index, edge_attr):
        z = self.inp(x)
        for conv, norm in zip(self.convs, self.norms):
            z = z + torch.tanh(conv(norm(z), edge_index, edge_attr))
        return z

    def candidate_base(self, z, path_mean, cand_static):
        """The state-independent part of every candidate's first layer (once per episode)."""
        return self.cand(torch.cat([path_mean @ z, cand_static], dim=1))

    def logits(self, base, state):
        return self.out(base + self.state(state)).squeeze(-1)


class StaticProblem:
    """One instance as tensors: graph, pool paths, their static numbers and the demand."""

    def __init__(self, city: City, constraints: DesignConstraints, pool, weight: float):
        from transitnet.network.static_eval import StaticEvaluator, StaticObjective

        self.city, self.cons, self.pool = city, constraints, pool
        self.K = constraints.n_routes
        self.n = city.n_nodes
        self.x = torch.from_numpy(node_features(city))
        edges = city.directed_edges
        order = np.lexsort((edges[1], edges[0]))  # by source, then target
        edges = edges[:, order]
        t = np.tile(city.link_time, 2)[order].astype(np.float32)
        self.edge_index = torch.from_numpy(np.ascontiguousarray(edges)).long()
        self.edge_attr = torch.from_numpy(t / max(t.max(), 1e-9)).unsqueeze(1)
        M = pool.mask.astype(np.float32)
        self.MT = torch.from_numpy(np.ascontiguousarray(M.T))  # node × candidate
        lens = M.sum(1, keepdims=True)
        self.lens = torch.from_numpy(lens[:, 0])
        self.path_mean = torch.from_numpy(M / lens).to_sparse()
        d = np.asarray(city.demand, dtype=np.float32)
        self.total = float(d.sum())
        self.D = torch.from_numpy(d / self.total)
        self.gain0 = torch.from_numpy((pool.demand / self.total).astype(np.float32))
        self.cand_static = torch.from_numpy(np.stack([
            pool.demand / self.total * self.K, pool.time_s / pool.time_s.max(),
            M.sum(1) / constraints.max_nodes], axis=1).astype(np.float32))
        self.evaluator = StaticEvaluator(city)
        self.objective = StaticObjective.for_city(city, weight)


class EpisodeState:
    """What the scorer sees of a partial set; updated in place as routes are chosen. Every
    per-candidate number is kept incrementally from the chosen route's rows of Mᵀ (node ×
    candidate), so a step costs O(|route| · P), not O(n · P)."""

    def __init__(self, prob: StaticProblem, chosen=()):
        self.prob = prob
        P = len(prob.pool)
        self.U = prob.D.clone()  # demand share not yet served without a transfer
        self.gain = prob.gain0.clone()  # Σ of U over each candidate's node pairs
        self.covered = torch.zeros(prob.n, dtype=torch.bool)
        self.n_covered = torch.zeros(P)  # covered nodes on each candidate
        self.n_overlap = torch.zeros(P)  # Σ over its nodes of the routes through them
        self.taken = torch.zeros(P, dtype=torch.bool)
        self.k = 0
        for i in chosen:
            self.add(i)

    def add(self, i: int | None, route=None):
        """Add pool path i, or (i None) any `route` (a node sequence, pool path or not)."""
        p = self.prob
        if i is None:
            i = p.pool.index.get(tuple(route))
        r = torch.from_numpy(np.asarray(p.pool.paths[i] if route is None else route))
        Mr = p.MT[r]  # |r| × P
        A = self.U[r][:, r].T @ Mr  # A[j, c] = Σ_i U[i, j]·[i on c]
        self.gain = self.gain - (A * Mr).sum(0)
        self.U[r.unsqueeze(1), r.unsqueeze(0)] = 0.0
        new = r[~self.covered[r]]
        if len(new):
            self.n_covered += p.MT[new].sum(0)
        self.covered[r] = True
        self.n_overlap += Mr.sum(0)
        if i is not None:
            self.taken[i] = True
        self.k += 1

    def allowed(self) -> torch.Tensor:
        """Indices of the candidates a step may pick: not taken, and (after the first route)
        sharing a node with the network so far (so the set stays connected)."""
        ok = ~self.taken
        if self.k > 0:
            touch = ok & (self.n_covered > 0)
            if bool(touch.any()):
                ok = touch
        return torch.nonzero(ok).squeeze(1)

    def features(self, idx: torch.Tensor, k_total: int) -> torch.Tensor:
        p = self.prob
        lens = p.lens[idx]
        new_cov = lens - self.n_covered[idx]
        overlap = self.n_overlap[idx] / lens
        prog = torch.full_like(new_cov, self.k / k_total)
        return torch.stack([self.gain[idx].clamp_min(0) * p.K, new_cov / p.cons.max_nodes,
                            overlap, prog], dim=1)


def step_logits(model, base, state: EpisodeState, k_total: int, temperature: float = 1.0):
    """(candidate indices allowed at this step, their logits)."""
    idx = state.allowed()
    return idx, model.logits(base[idx], state.features(idx, k_total)) / temperature


def rollout(model, prob: StaticProblem, base, gen: torch.Generator, greedy: bool = False,
            temperature: float = 1.0):
    """Pool indices of K routes, sampled (or argmax), with the episode's Σ log-prob and
    Σ entropy (differentiable when `base` requires grad)."""
    st = EpisodeState(prob)
    acts = []
    logp = torch.zeros(())
    ent = torch.zeros(())
    for _ in range(prob.K):
        idx, lg = step_logits(model, base, st, prob.K, temperature)
        lp = torch.log_softmax(lg, 0)
        if greedy:
            j = int(torch.argmax(lg))
        else:
            j = int(torch.multinomial(lp.detach().exp(), 1, generator=gen))
        if base.requires_grad:
            logp = logp + lp[j]
            ent = ent - (lp.exp() * lp).sum()
        a = int(idx[j])
        acts.append(a)
        st.add(a)
    return acts, logp, ent


def finish(prob: StaticProblem, space, acts):
    """The repaired set of an episode and its cost (None, None when repair fails)."""
    routes = [prob.pool.paths[a] for a in acts]
    fixed = space.repair(routes)
    if fixed is None:
        return None, None
    return fixed, prob.evaluator.evaluate(fixed)


class ChooserTrainer:
    """The route chooser of one instance and its REINFORCE training (one `update()` = one
    batch of episodes), plus what designers ask of a trained chooser: greedy and sampled sets,
    and replacement routes for one slot of a set (`propose`, the GA's learned mutation).

    Its ops are small: one torch thread per process is fastest (BENCHMARKS.md), which the
    command sets (`torch.set_num_threads(1)`), not this class.
    """

    def __init__(self, city: City, constraints: DesignConstraints, weight: float, seed: int,
                 policy_cfg: StaticPolicyConfig, pool, space):
        torch.manual_seed(seed)
        self.cfg = policy_cfg
        self.gen = torch.Generator().manual_seed(seed)
        self.space = space
        self.prob = StaticProblem(city, constraints, pool, weight)
        self.model = RouteChooser(policy_cfg)
        self.opt = torch.optim.Adam(self.model.parameters(), lr=policy_cfg.lr)
        self.params = list(self.model.parameters())
        self.episodes = 0
        self.curve: list[tuple[int, float]] = []  # (episodes, mean objective of the batch)
        self._base = None

    def _score(self, acts):
        routes, cost = finish(self.prob, self.space, acts)
        f = self.prob.objective(cost) if cost is not None else math.inf
        return routes, cost, f

    def update(self) -> list[tuple]:
        """One batch of episodes and one Adam step; returns each episode's (routes, cost, f)."""
        cfg, model, prob = self.cfg, self.model, self.prob
        self._base = None
        out, rewards, g_logp, g_ent = [], [], [], []
        for _ in range(cfg.batch_episodes):
            # one pass per episode: sample with gradients, keep ∇Σlog p and ∇Σentropy; the
            # advantage (batch-mean baseline) weights them once the batch's rewards are known
            z = model.encode(prob.x, prob.edge_index, prob.edge_attr)
            base = model.candidate_base(z, prob.path_mean, prob.cand_static)
            acts, logp, ent = rollout(model, prob, base, self.gen)
            g_logp.append(torch.autograd.grad(logp, self.params, retain_graph=True,
                                              allow_unused=True))
            g_ent.append(torch.autograd.grad(ent, self.params, allow_unused=True))
            res = self._score(acts)
            out.append(res)
            rewards.append(-res[2] if math.isfinite(res[2]) else -cfg.infeasible_penalty)
        r = torch.tensor(rewards)
        self.curve.append((self.episodes + len(rewards), float(-r.mean())))
        adv = (r - r.mean()) / (r.std() + 1e-8)
        B = len(rewards)
        for q_i, q in enumerate(self.params):
            g = torch.zeros_like(q)
            for b in range(B):
                if g_logp[b][q_i] is not None:
                    g -= adv[b] * g_logp[b][q_i] / B
                if g_ent[b][q_i] is not None:
                    g -= cfg.entropy_coef * g_ent[b][q_i] / (B * prob.K)
            q.grad = g
        self.opt.step()
        self.episodes += B
        return out

    def base(self):
        """The candidates' state-independent scores of the current parameters (no grad)."""
        if self._base is None:
            with torch.no_grad():
                z = self.model.encode(self.prob.x, self.prob.edge_index, self.prob.edge_attr)
                self._base = self.model.candidate_base(z, self.prob.path_mean,
                                                       self.prob.cand_static)
        return self._base

    def design(self, greedy: bool, temperature: float = 1.0) -> tuple:
        """One set of the trained chooser: (routes, cost, f)."""
        with torch.no_grad():
            acts = rollout(self.model, self.prob, self.base(), self.gen, greedy=greedy,
                           temperature=temperature)[0]
        return self._score(acts)

    def propose(self, routes, k: int, m: int) -> list:
        """Up to m distinct pool routes for slot k of `routes`, drawn from the chooser's
        distribution given the other routes (as its last step: progress (K − 1)/K); a route
        already in the set is never proposed."""
        prob = self.prob
        with torch.no_grad():
            st = EpisodeState(prob)
            for j, r in enumerate(routes):
                if j != k:
                    st.add(None, r)
            st.k = prob.K - 1
            own = prob.pool.index.get(tuple(routes[k]))  # a proposal must change the slot
            if own is not None:
                st.taken[own] = True
            idx, lg = step_logits(self.model, self.base(), st, prob.K)
            if len(idx) == 0:
                return []
            n = min(m, len(idx))
            pick = torch.multinomial(torch.softmax(lg, 0), n, replacement=False,
                                     generator=self.gen)
        return [prob.pool.paths[int(idx[j])] for j in pick]
