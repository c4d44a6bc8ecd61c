"""The arithmetic of PPO (`learn.ppo`) as small pure functions, each tested on hand-computed
values (tests/test_learn_ppo_math.py):

- `running_moments`: the one running mean/variance update (parallel form), used by the reward
  normaliser here and by the policy's input statistics (`ActorCritic.update_input_stats`);
- `RunningMeanStd`, `RewardNormalizer`: online reward scaling by the std of the discounted
  return (the order of SB3's `VecNormalize`, see its docstring);
- `compute_gae`: generalised advantage estimates of one rollout;
- `policy_terms`, `ppo_loss`: the clipped surrogate, value and entropy loss of a minibatch;
- `gumbel_argmax`: the one sampler of a categorical from log-probabilities (training rollouts
  and best-of-N decoding draw with it).

Nothing here knows about environments, models or files; the float operations are the ones the
trainer has always run, in the same order (a trained policy is bit for bit the same).
"""

from __future__ import annotations

import math
from typing import NamedTuple

import numpy as np
import torch


def running_moments(mean, var, count, b_mean, b_var, b_count):
    """(mean, var, count) after folding in a batch with moments (b_mean, b_var, b_count): the
    parallel update of Chan et al. (population variances). With `count == 0` the result is the
    batch's own moments. Works on floats and on tensors (element-wise) alike."""
    if count == 0:
        return b_mean, b_var, b_count
    tot = count + b_count
    delta = b_mean - mean
    mean = mean + delta * b_count / tot
    var = (var * count + b_var * b_count + delta ** 2 * count * b_count / tot) / tot
    return mean, var, tot


class RunningMeanStd:
    """Running mean and variance of a scalar stream (float64), started as SB3's and
    Gymnasium's are: mean 0, variance 1, a pseudo-count of 1e-4."""

    def __init__(self):
        self.mean, self.var, self.count = 0.0, 1.0, 1e-4

    def update(self, x: np.ndarray) -> None:
        x = np.asarray(x, dtype=np.float64)
        self.mean, self.var, self.count = running_moments(
            self.mean, self.var, self.count, float(x.mean()), float(x.var()), x.size)


class RewardNormalizer:
    """r / sqrt(var(discounted return) + 1e-8), the return tracked per env.

    The order is that of Stable-Baselines3's `VecNormalize.step_wait`: the return first takes
    this step's reward (`return = γ · return + r`), the running variance is updated with it,
    the reward is scaled, and only then is the return of an env whose episode ended set to 0.
    (Gymnasium's `NormalizeReward` differs: it zeroes the return *before* adding the reward
    of a step that ends an episode, `return = γ · return · (1 − terminated) + r`.) Unlike SB3
    the scaled reward is not clipped (SB3: to ±10). `enabled=False` returns the raw rewards."""

    def __init__(self, n_envs: int, gamma: float, enabled: bool = True):
        self.gamma, self.enabled = gamma, enabled
        self.returns = np.zeros(n_envs)
        self.rms = RunningMeanStd()

    def __call__(self, rewards: np.ndarray, dones: np.ndarray) -> np.ndarray:
        if not self.enabled:
            return rewards.astype(np.float32)
        self.returns = self.returns * self.gamma + rewards
        self.rms.update(self.returns)
        self.returns[dones] = 0.0
        return (rewards / math.sqrt(self.rms.var + 1e-8)).astype(np.float32)

    def state(self) -> dict:
        return {"returns": self.returns.tolist(), "mean": self.rms.mean, "var": self.rms.var,
                "count": self.rms.count}

    def load(self, s: dict) -> None:
        self.returns = np.array(s["returns"], dtype=np.float64)
        self.rms.mean, self.rms.var, self.rms.count = s["mean"], s["var"], s["count"]


def compute_gae(rewards, values, dones, next_value, gamma: float, gae_lambda: float):
    """Advantages (T, B) of a rollout of T steps of B envs by GAE(γ, λ).

    `rewards`, `values`, `dones` are (T, B): the reward of step t, the value of the state it
    was taken in, and 1 where step t ended its episode (the next state is then a new episode's
    first, and nothing flows back across the boundary). `next_value` (B,) is the value of the
    state after the last step (the bootstrap). The returns (value targets) are
    `advantages + values`."""
    T = rewards.shape[0]
    advantages = torch.zeros(rewards.shape)
    last_gae = torch.zeros(rewards.shape[1:])
    for t in reversed(range(T)):
        nonterminal = 1.0 - dones[t]
        v_next = next_value if t == T - 1 else values[t + 1]
        delta = rewards[t] + gamma * v_next * nonterminal - values[t]
        last_gae = delta + gamma * gae_lambda * nonterminal * last_gae
        advantages[t] = last_gae
    return advantages


def policy_terms(logp_all: torch.Tensor, mask: torch.Tensor, actions: torch.Tensor):
    """(log π(action), entropy) per row of (k, n) masked log-probabilities; masked nodes
    contribute nothing to the entropy."""
    new_logp = logp_all.gather(1, actions[:, None]).squeeze(1)
    p_all = logp_all.exp()
    entropy = -(torch.where(mask, p_all * logp_all, torch.zeros_like(p_all))).sum(1)
    return new_logp, entropy


class PPOLoss(NamedTuple):
    loss: torch.Tensor  # policy loss − ent_coef · entropy + vf_coef · value loss
    policy_loss: torch.Tensor
    value_loss: torch.Tensor
    entropy: torch.Tensor  # the minibatch mean
    ratio: torch.Tensor  # π_new / π_old per sample
    log_ratio: torch.Tensor


def ppo_loss(new_logp, old_logp, entropy, new_value, advantages, returns, *, clip_coef: float,
             ent_coef: float, vf_coef: float, norm_adv: bool = True) -> PPOLoss:
    """The clipped PPO loss of one minibatch of k samples.

    policy loss = mean(max(−A·r, −A·clip(r, 1 − ε, 1 + ε))) with r = exp(log π_new − log π_old)
    and A the advantages, standardised within the minibatch (A − mean) / (std + 1e-8) when
    `norm_adv` and k > 1 (std: the unbiased one); value loss = ½ mean((V − R)²), unclipped;
    entropy bonus = mean entropy."""
    log_ratio = new_logp - old_logp
    ratio = log_ratio.exp()
    adv = advantages
    if norm_adv and adv.shape[0] > 1:
        adv = (adv - adv.mean()) / (adv.std() + 1e-8)
    pg_loss = torch.max(-adv * ratio,
                        -adv * torch.clamp(ratio, 1 - clip_coef, 1 + clip_coef)).mean()
    v_loss = 0.5 * ((new_value - returns) ** 2).mean()
    ent = entropy.mean()
    loss = pg_loss - ent_coef * ent + vf_coef * v_loss
    return PPOLoss(loss, pg_loss, v_loss, ent, ratio, log_ratio)


def gumbel_argmax(logp: torch.Tensor, gen: torch.Generator) -> torch.Tensor:
    """One sample per row of (b, n) log-probabilities: argmax(log p − log(−log u)), u uniform
    drawn on the CPU from `gen` (so a seed gives the same draws on any device; masked nodes,
    log p ≈ −1e9, are never drawn)."""
    u = torch.rand(logp.shape, generator=gen, device="cpu").to(logp.device)
    return (logp - torch.log(-torch.log(u.clamp_min(1e-20)))).argmax(dim=1)


def explained_variance(values: torch.Tensor, returns: torch.Tensor) -> float:
    """1 − Var(returns − values) / Var(returns) (unbiased variances): how much of the return
    the critic explains (1 perfect, 0 no better than a constant); NaN when the returns do not
    vary."""
    var_y = float(returns.var())
    return float("nan") if var_y == 0 else 1.0 - float((returns - values).var()) / var_y
