"""The rollout of PPO training: the environments (one per slot, replaced when its next
episode is on another city), the buffers of one rollout, the sampling steps and the states of
a minibatch.

A run on many cities (`learn.training_cities`) has envs of different cities in one rollout:
observations are (n, F) for each city's n, so they are kept per transition, and every forward
stacks the states of one city (`groups`: one group, the whole batch, when the run has one
city: the arithmetic of a one-city run is unchanged).
"""

from __future__ import annotations

import time

import numpy as np
import torch

from transitnet.env.reward import RewardConfig
from transitnet.errors import TransitnetError
from transitnet.learn.graphs import CityGraph
from transitnet.learn.model import MASKED_LOGIT, N_PROGRESS, episode_progress
from transitnet.learn.ppo_math import gumbel_argmax


def episode_seed(seed: int, env_index: int, episode: int) -> int:
    """The reset seed of env `env_index`'s `episode`-th episode (independent streams)."""
    return int(np.random.SeedSequence([int(seed), int(env_index), int(episode)])
               .generate_state(1, dtype=np.uint32)[0])


def masked_log_softmax_dense(logits: torch.Tensor, mask: torch.Tensor) -> torch.Tensor:
    """(b, n) log-probabilities over each row's admissible nodes: the per-graph softmax of
    `model.masked_log_softmax_per_graph` for b graphs of one city (same n), without scatter."""
    return torch.log_softmax(logits.masked_fill(~mask, MASKED_LOGIT), dim=1)


def episode_alpha(alphas: tuple, index: int, episode: int) -> float:
    """The α of env `index`'s episode `episode` in a run that mixes α (`train --alpha
    0.3,1.0`): the choices in turn, shifted by the env, so that every rollout holds each α in
    about equal parts and the schedule is a pure function of (env, episode): a resume replays it."""
    return float(alphas[(int(index) + int(episode)) % len(alphas)])


class EnvSlot:
    """One environment of the rollout and the bookkeeping that makes resume exact.

    `cities` (a `TrainingCities` or `OneCity`) says which city each episode is on and
    `make_env(city)` builds its environment; an env whose next episode is on another city is
    replaced at that reset."""

    def __init__(self, cities, make_env, index: int, seed: int, alphas: tuple = ()):
        self.cities, self.make_env, self.index, self.seed = cities, make_env, index, seed
        self.alphas = tuple(float(a) for a in alphas)  # a run mixing α: `episode_alpha`
        self.episode = 0  # episodes started by this env
        self.actions: list[int] = []  # of the unfinished episode
        self.ep_return = 0.0
        self.obs = None
        self.key = None
        self.env = None
        self.simulation_before_s = 0.0  # simulation time of the envs this slot replaced
        self._use_city(self.cities.key_for(0))

    def _use_city(self, key) -> None:
        if key != self.key:
            if self.env is not None:
                self.simulation_before_s += self.env.simulation_s
            self.env = self.make_env(self.cities.city(key))
            self.key = key

    @property
    def simulation_s(self) -> float:
        return self.simulation_before_s + self.env.simulation_s

    @property
    def city_label(self) -> str:
        label = self.cities.label(self.key)
        return f"{label}@alpha={self.env.alpha:g}" if self.alphas else label

    def reset(self) -> None:
        self._use_city(self.cities.key_for(self.episode))
        options = ({"alpha": episode_alpha(self.alphas, self.index, self.episode)}
                   if self.alphas else None)
        self.obs, _ = self.env.reset(seed=episode_seed(self.seed, self.index, self.episode),
                                     options=options)
        self.actions = []
        self.ep_return = 0.0

    def replay(self, episode: int, actions: list[int], ep_return: float) -> None:
        """Rebuild the unfinished episode of a checkpoint (deterministic given seed + actions)."""
        self.episode = episode
        self.reset()
        for a in actions:
            self.obs, _, term, trunc, _ = self.env.step(a)
            if term or trunc:
                raise TransitnetError("checkpoint: replayed episode ended early (corrupt checkpoint)")
        self.actions = list(actions)
        self.ep_return = float(ep_return)

    def state(self) -> dict:
        return {"episode": self.episode, "actions": list(self.actions), "ep_return": self.ep_return}


class Rollout:
    """The buffers of one rollout: T steps of B envs. An env's observation is (n, F) for its
    city's n, so node features and masks are kept per transition (`x[t][b]`, `mask[t][b]`)
    with the city's key (`key[t][b]`); the rest are (T, B) tensors."""

    def __init__(self, T: int, B: int):
        self.T, self.B = T, B
        self.x: list[list] = [[None] * B for _ in range(T)]
        self.mask: list[list] = [[None] * B for _ in range(T)]
        self.key: list[list] = [[None] * B for _ in range(T)]
        self.prog = torch.zeros((T, B, N_PROGRESS))  # the critic's progress input (if it uses it)
        self.act = torch.zeros((T, B), dtype=torch.int64)
        self.logp = torch.zeros((T, B))
        self.val = torch.zeros((T, B))
        self.rew = torch.zeros((T, B))  # normalised
        self.done = torch.zeros((T, B))  # 1 where the step ended its episode


class CityGraphs:
    """The `CityGraph` of each city an env holds (built on first use; the others dropped
    after each update)."""

    def __init__(self, device):
        self.device = device
        self._graphs: dict = {}

    def of(self, slot: EnvSlot) -> CityGraph:
        if slot.key not in self._graphs:
            self._graphs[slot.key] = CityGraph.from_env(slot.env, self.device)
        return self._graphs[slot.key]

    def __getitem__(self, key) -> CityGraph:
        return self._graphs[key]

    def __contains__(self, key) -> bool:
        return key in self._graphs

    def add_missing(self, key_rows, make_env) -> None:
        """The graph of every city in `key_rows` (a rollout's keys) not held yet, built from
        `make_env(key)` (a driver whose envs live in rollout workers)."""
        for row in key_rows:
            for key in row:
                if key not in self._graphs:
                    self._graphs[key] = CityGraph.from_env(make_env(key), self.device)

    def keep(self, keys) -> None:
        for k in [k for k in self._graphs if k not in keys]:
            del self._graphs[k]


def groups(keys) -> dict:
    """Positions of each key, keys in order of first appearance (one group for one city)."""
    positions: dict = {}
    for i, k in enumerate(keys):
        positions.setdefault(k, []).append(i)
    return positions


def episode_stats(ep_return: float, info: dict, reward: RewardConfig) -> dict:
    """What the metrics keep of a finished episode (its last step's info)."""
    return {"return": ep_return,
            "r_final": reward.final(info["psi"], info["sigma"], info["tau"], info["omega"]),
            "psi": info["psi"], "omega": info["omega"], "sigma": info["sigma"],
            "tau": info["tau"]}


def collect_rollout(model, graphs: CityGraphs, slots, gen, normalizer, reward, recent,
                     buf: Rollout, device, timings, ended: list) -> tuple[int, dict]:
    """Fill `buf` with T steps of every env (sampled from the eval-mode model, rewards
    normalised; a finished episode goes to `recent` and `ended` and its env is reset). The
    envs of one city are stacked into one forward (all of them when the run has one city).
    Returns (episodes finished, the static embedding of each city for the split model,
    reused for the bootstrap value)."""
    T, B = buf.T, buf.B
    model.eval()
    static_emb: dict = {}  # the static GATv2 embedding: parameters are fixed during a rollout
    finished = 0
    for t in range(T):
        action = torch.zeros(B, dtype=torch.int64)
        prog = torch.tensor([episode_progress(s.env) for s in slots], dtype=torch.float32)
        t0 = time.perf_counter()
        for key, pos in groups([s.key for s in slots]).items():
            graph, k = graphs.of(slots[pos[0]]), len(pos)
            n = graph.n_nodes
            x = torch.from_numpy(np.stack([slots[i].obs["x"] for i in pos]))
            mask = torch.from_numpy(np.stack([slots[i].obs["action_mask"] for i in pos])
                                    .astype(bool))
            p = prog if k == B else prog[pos]
            with torch.no_grad():
                xd, md = x.view(k * n, x.shape[-1]).to(device), mask.to(device)
                if model.cfg.split and key not in static_emb:
                    static_emb[key] = model.static_embedding(xd[:n], graph)
                logits, value = graph.forward(model, xd, k, mask=md.view(k * n),
                                              static_embedding=static_emb.get(key),
                                              progress=p.to(device))
                logp_all = masked_log_softmax_dense(logits.view(k, n), md).cpu()
                a = gumbel_argmax(logp_all, gen)
            assert bool(mask[torch.arange(k), a].all()), "sampled a masked action"
            for j, i in enumerate(pos):
                buf.x[t][i], buf.mask[t][i], buf.key[t][i] = x[j], mask[j], key
            pos_t = torch.as_tensor(pos)
            action[pos_t] = a
            buf.logp[t, pos_t] = logp_all.gather(1, a[:, None]).squeeze(1)
            buf.val[t, pos_t] = value.cpu()
        timings["rollout_forward_s"] += time.perf_counter() - t0
        buf.act[t], buf.prog[t] = action, prog
        t0 = time.perf_counter()
        rewards, dones = np.zeros(B), np.zeros(B, dtype=bool)
        for i, slot in enumerate(slots):
            a = int(action[i])
            slot.obs, r, term, trunc, info = slot.env.step(a)
            slot.actions.append(a)
            slot.ep_return += r
            rewards[i], dones[i] = r, term or trunc
            if dones[i]:
                stats = episode_stats(slot.ep_return, info, reward)
                recent.append(stats)
                ended.append({"city": slot.city_label, **stats})
                finished += 1
                slot.episode += 1
                slot.reset()
        timings["env_step_s"] += time.perf_counter() - t0
        buf.rew[t] = torch.from_numpy(normalizer(rewards, dones))
        buf.done[t] = torch.from_numpy(dones.astype(np.float32))
    return finished, static_emb


def bootstrap_value(model, graphs: CityGraphs, slots, static_emb: dict, device) -> torch.Tensor:
    """The critic's value (B,) of every env's current observation (after the rollout)."""
    B = len(slots)
    values = torch.zeros(B)
    prog_next = torch.tensor([episode_progress(s.env) for s in slots], dtype=torch.float32)
    with torch.no_grad():
        for key, pos in groups([s.key for s in slots]).items():
            graph, k = graphs.of(slots[pos[0]]), len(pos)
            x_next = torch.from_numpy(np.stack([slots[i].obs["x"] for i in pos]))
            p = prog_next if k == B else prog_next[pos]
            _, v = graph.forward(model, x_next.view(k * graph.n_nodes, -1).to(device), k,
                                 static_embedding=static_emb.get(key), progress=p.to(device))
            values[torch.as_tensor(pos)] = v.cpu()
    return values


def minibatch(buf: Rollout, graphs: CityGraphs, idx: torch.Tensor):
    """The states of flat transitions `idx` (t·B + b): (x, mask) stacked when they are of one
    city and `graph` its CityGraph, else `graph` is the list of per-city groups that
    `ppo_losses` takes (x, mask None)."""
    B = buf.B
    cells = [divmod(int(i), B) for i in idx]
    keys = [buf.key[t][b] for t, b in cells]
    by_city = groups(keys)

    def stack(pos):
        return (torch.stack([buf.x[cells[j][0]][cells[j][1]] for j in pos]),
                torch.stack([buf.mask[cells[j][0]][cells[j][1]] for j in pos]))

    if len(by_city) == 1:
        x, mask = stack(range(len(cells)))
        return graphs[keys[0]], x, mask
    return ([(graphs[k], torch.as_tensor(pos), *stack(pos)) for k, pos in by_city.items()],
            None, None)
