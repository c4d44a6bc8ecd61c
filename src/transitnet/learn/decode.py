"""Design a route network with a trained policy, in the environment it was trained in.

`samples=1` decodes greedily: at every step the admissible node with the highest score.
`samples=N>1` draws N networks from the policy (seeded; the N episodes run together, one batched
forward per step) and keeps the best by the fast evaluator's terminal reward R_final (ties: the
lowest sample index). Every network costs K fast simulations (one per route end, as in training).
"""

from __future__ import annotations

import numpy as np
import torch

from transitnet.env.design_env import RouteDesignEnv
from transitnet.env.reward import RewardConfig
from transitnet.errors import TransitnetError
from transitnet.learn.graphs import CityGraph
from transitnet.learn.model import ActorCritic, masked_log_softmax_per_graph
from transitnet.learn.ppo_math import gumbel_argmax

CHUNK = 64  # episodes per batched forward (memory stays small for any N)


def sample_seeds(seed: int, samples: int) -> list[int]:
    """Environment seeds of the samples: `seed` itself when greedy, else derived per sample."""
    if samples == 1:
        return [int(seed)]
    ss = np.random.SeedSequence([int(seed), 0x5EED])
    return [int(s) for s in ss.generate_state(samples, dtype=np.uint32)]


def _run_episodes(model, envs, seeds, graph: CityGraph, greedy: bool, gen, device):
    """Run one episode in each env together; returns per-env (final info, return, short routes)."""
    b = len(envs)
    n = graph.n_nodes
    obs = [env.reset(seed=s)[0] for env, s in zip(envs, seeds)]
    done = np.zeros(b, dtype=bool)
    returns = np.zeros(b)
    short = np.zeros(b, dtype=int)
    last = [None] * b
    x = np.zeros((b, n, obs[0]["x"].shape[1]), dtype=np.float32)
    mask = np.zeros((b, n), dtype=bool)
    while not done.all():
        for i, o in enumerate(obs):
            if not done[i]:
                x[i] = o["x"]
                mask[i] = o["action_mask"].astype(bool)
        with torch.no_grad():
            xt = torch.from_numpy(x.reshape(b * n, -1)).to(device)
            mt = torch.from_numpy(mask.reshape(b * n)).to(device)
            logits, _ = graph.forward(model, xt, b)
            _, _, batch = graph.stacked(b)
            logp = masked_log_softmax_per_graph(logits, mt, batch, b).view(b, n)
            if greedy:
                act = logp.argmax(dim=1)
            else:
                act = gumbel_argmax(logp, gen)
        act = act.cpu().numpy()
        for i, env in enumerate(envs):
            if done[i]:
                continue
            a = int(act[i])
            if not mask[i, a]:
                raise TransitnetError(f"policy chose masked node {a} (internal error)")
            o, r, term, trunc, info = env.step(a)
            returns[i] += r
            short[i] += bool(info.get("below_min_nodes"))
            obs[i] = o
            if term or trunc:
                done[i] = True
                last[i] = info
    return last, returns, short


def design_with_policy(policy, city, *, alpha, init, seed=0, samples=1, sim_config=None,
                       reward_config=None, sim_seed: int = 0, device="cpu", mask_rule=None):
    """(RouteNetwork, info): the policy's greedy network, or the best of `samples` sampled ones.

    `policy` is a `LoadedPolicy` or an `ActorCritic`. info: sample (index chosen), r_final,
    psi, omega, sigma, tau, episode_return, short_routes (routes below L_min), samples,
    fast_simulations (all samples together), greedy, env_seed, r_finals (every sample's),
    mask_rule. `mask_rule` None: the rule the policy was trained with (its file's PPO settings;
    "paper" for a bare ActorCritic).
    """
    model = policy.model if hasattr(policy, "model_config") else policy
    if not isinstance(model, ActorCritic):
        raise TransitnetError(f"policy must be a LoadedPolicy or ActorCritic, got {type(policy).__name__}")
    if mask_rule is None:
        meta = getattr(policy, "meta", None) or {}
        mask_rule = (meta.get("ppo") or {}).get("mask_rule", "paper")
    samples = int(samples)
    if samples < 1:
        raise TransitnetError(f"samples must be at least 1, got {samples}")
    reward_config = reward_config or RewardConfig()
    was_training = model.training
    model.eval()
    dev = torch.device(device)
    model.to(dev)
    greedy = samples == 1
    seeds = sample_seeds(seed, samples)
    gen = torch.Generator().manual_seed(int(seed))
    best = None
    graph = None
    fast_sims = 0
    r_finals = []
    try:
        for start in range(0, samples, CHUNK):
            chunk = seeds[start:start + CHUNK]
            envs = [RouteDesignEnv(city, init=init, alpha=alpha, sim_mode="fast", sim_seed=sim_seed,
                                   sim_config=sim_config, reward=reward_config, mask_rule=mask_rule,
                                   feature_set=model.cfg.features)  # the features it learned on
                    for _ in chunk]
            if graph is None:
                graph = CityGraph.from_env(envs[0], dev)
            last, returns, short = _run_episodes(model, envs, chunk, graph, greedy, gen, dev)
            for j, env in enumerate(envs):
                info = last[j]
                fast_sims += len(env.routes)
                r_final = reward_config.final(info["psi"], info["sigma"], info["tau"], info["omega"])
                r_finals.append(float(r_final))
                # valid networks (no route below L_min) first, then the highest R_final
                key = (short[j] == 0, r_final)
                if best is None or key > best[0]:
                    best = (key, start + j, env.network(), info, float(returns[j]), int(short[j]),
                            r_final)
    finally:
        model.train(was_training)
    _, idx, net, info, ret, n_short, r_final = best
    return net, {
        "sample": idx, "r_final": float(r_final), "psi": float(info["psi"]),
        "omega": float(info["omega"]), "sigma": float(info["sigma"]), "tau": float(info["tau"]),
        "episode_return": ret, "short_routes": n_short, "samples": samples,
        "fast_simulations": fast_sims, "greedy": greedy, "env_seed": seeds[idx],
        "r_finals": r_finals, "mask_rule": mask_rule,
    }
