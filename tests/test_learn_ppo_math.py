"""The PPO arithmetic of `learn.ppo_math` against values computed by hand (the arithmetic is
written out next to each expectation)."""

from __future__ import annotations

import math
from fractions import Fraction

import numpy as np
import pytest
import torch

from transitnet.learn.model import MASKED_LOGIT
from transitnet.learn.ppo_math import (RewardNormalizer, RunningMeanStd, compute_gae,
                                       explained_variance, gumbel_argmax, policy_terms,
                                       ppo_loss, running_moments)


# ----- GAE ------------------------------------------------------------------------------------
def test_gae_of_a_three_step_rollout_with_a_done_in_the_middle():
    # env 0: steps 0, 1, 2; step 1 ends its episode (done = 1), so step 2 starts a new one
    # env 1: no episode end; bootstrapped from next_value at the end
    rewards = torch.tensor([[1.0, 0.0], [2.0, 0.0], [3.0, 1.0]])
    values = torch.tensor([[0.5, 0.0], [1.0, 0.0], [1.5, 0.0]])
    dones = torch.tensor([[0.0, 0.0], [1.0, 0.0], [0.0, 0.0]])
    next_value = torch.tensor([2.0, 4.0])
    adv = compute_gae(rewards, values, dones, next_value, 0.5, 0.5)
    # env 0, γ = λ = 0.5, backwards:
    #   t = 2: δ = 3 + 0.5·2.0·1 − 1.5 = 2.5                   A = 2.5
    #   t = 1: done, so nothing of t = 2 flows back:
    #          δ = 2 + 0.5·1.5·0 − 1.0 = 1.0                   A = 1.0 + 0.25·0·2.5 = 1.0
    #   t = 0: δ = 1 + 0.5·1.0·1 − 0.5 = 1.0                   A = 1.0 + 0.25·1·1.0 = 1.25
    assert adv[:, 0].tolist() == [1.25, 1.0, 2.5]
    # env 1: t = 2: δ = 1 + 0.5·4 − 0 = 3, A = 3; t = 1: δ = 0, A = 0.25·3 = 0.75;
    #        t = 0: δ = 0, A = 0.25·0.75 = 0.1875
    assert adv[:, 1].tolist() == [0.1875, 0.75, 3.0]
    # returns (value targets) = A + V: env 0: 1.75, 2.0, 4.0
    assert (adv + values)[:, 0].tolist() == [1.75, 2.0, 4.0]


def test_gae_with_lambda_one_is_the_discounted_return_minus_the_value():
    # λ = 1, γ = 0.5, one episode of 3 steps ending at the last one (no bootstrap):
    # returns 1 + 0.5·(1 + 0.5·1) = 1.75, 1.5, 1; values 0 → A = the returns
    r = torch.ones((3, 1))
    adv = compute_gae(r, torch.zeros((3, 1)), torch.tensor([[0.0], [0.0], [1.0]]),
                      torch.tensor([100.0]), 0.5, 1.0)
    assert adv[:, 0].tolist() == [1.75, 1.5, 1.0]


# ----- the running moments and the reward normaliser ------------------------------------------
def test_running_moments_merge_two_samples_exactly():
    # {1, 3}: mean 2, variance 1 (population); {4, 6}: mean 5, variance 1
    # merged: tot = 4, δ = 3, mean = 2 + 3·2/4 = 3.5,
    #         var = (1·2 + 1·2 + 3²·2·2/4) / 4 = 13/4 = 3.25 = var{1, 3, 4, 6}
    assert running_moments(2.0, 1.0, 2, 5.0, 1.0, 2) == (3.5, 3.25, 4)
    assert np.var([1, 3, 4, 6]) == 3.25
    # nothing seen yet: the batch's own moments (no division by a zero count)
    assert running_moments(0.0, 1.0, 0, 5.0, 1.0, 2) == (5.0, 1.0, 2)
    # the same update element-wise on tensors (the policy's input statistics)
    m, v, c = running_moments(torch.tensor([2.0, 0.0], dtype=torch.float64),
                              torch.tensor([1.0, 0.0], dtype=torch.float64), 2.0,
                              torch.tensor([5.0, 2.0], dtype=torch.float64),
                              torch.tensor([1.0, 0.0], dtype=torch.float64), 2)
    # second column: {0, 0} and {2, 2}: mean 1, var 1
    assert m.tolist() == [3.5, 1.0] and v.tolist() == [3.25, 1.0] and c == 4.0


def test_running_mean_std_starts_like_sb3():
    rms = RunningMeanStd()
    assert (rms.mean, rms.var, rms.count) == (0.0, 1.0, 1e-4)
    rms.update(np.array([1.0, 3.0]))
    # pooled with the pseudo-sample (weight 1e-4, mean 0, variance 1): n = 2.0001,
    # mean = 4 / 2.0001, var = (1e-4·(1 + mean²) + Σ (x − mean)²) / 2.0001
    n = 2.0001
    mean = 4 / n
    var = (1e-4 * (1 + mean ** 2) + (1 - mean) ** 2 + (3 - mean) ** 2) / n
    assert rms.count == pytest.approx(n) and rms.mean == pytest.approx(mean, rel=1e-12)
    assert rms.var == pytest.approx(var, rel=1e-12)


def _pooled_var(xs):
    """The variance the running statistics should hold after the returns `xs` (exact
    fractions): the pseudo-sample of weight 1e-4 (mean 0, variance 1) pooled with xs."""
    c0 = Fraction(1, 10 ** 4)
    n = len(xs) + c0
    m = sum(map(Fraction, xs)) / n
    return float((c0 * (1 + m ** 2) + sum((Fraction(x) - m) ** 2 for x in xs)) / n)


def test_reward_normaliser_follows_sb3_vecnormalize_order():
    """One env, γ = 0.5, rewards 2, 4, 2 with the episode ending at the second step.

    SB3 order (this one): the return takes the reward, the statistics take the return, the
    reward is scaled, then the return of a finished episode is zeroed:
        step 1: G = 0·0.5 + 2 = 2                statistics over {2}
        step 2: G = 2·0.5 + 4 = 5, then G = 0    statistics over {2, 5}
        step 3: G = 0·0.5 + 2 = 2                statistics over {2, 5, 2}
    (Gymnasium's NormalizeReward would zero first at the done step: G = 4, then 0.5·4 + 2 = 4,
    statistics over {2, 4, 4}.)  Each reward is divided by sqrt(var + 1e-8), with var after
    this step's update: var{2} ≈ 0.00049991 → 2 / 0.022359 ≈ 89.450; var{2, 5} ≈ 2.25055 →
    4 / 1.50018 ≈ 2.66634; var{2, 5, 2} ≈ 2.00027 → 2 / 1.41431 ≈ 1.41412."""
    norm = RewardNormalizer(1, gamma=0.5)
    out = [norm(np.array([r]), np.array([d]))[0]
           for r, d in ((2.0, False), (4.0, True), (2.0, False))]
    assert out[0] == pytest.approx(89.44987, rel=1e-5)
    assert out[1] == pytest.approx(2.666341, rel=1e-5)
    assert out[2] == pytest.approx(1.414119, rel=1e-5)
    returns = [2, 5, 2]
    expected = [r / math.sqrt(_pooled_var(returns[:k]) + 1e-8)
                for k, r in zip((1, 2, 3), (2, 4, 2))]
    assert out == pytest.approx(expected, rel=1e-6)
    assert norm.rms.var == pytest.approx(_pooled_var([2, 5, 2]), rel=1e-9)
    assert norm.rms.var != pytest.approx(_pooled_var([2, 4, 4]), rel=1e-3)  # not Gymnasium's
    assert norm.returns.tolist() == [2.0] and out[0].dtype == np.float32
    # the state round-trips (checkpoints), and disabled means raw rewards
    again = RewardNormalizer(1, gamma=0.5)
    again.load(norm.state())
    assert again.state() == norm.state()
    off = RewardNormalizer(1, gamma=0.5, enabled=False)
    assert off(np.array([3.0]), np.array([False])).tolist() == [3.0]


# ----- the clipped loss -----------------------------------------------------------------------
def _masked_logp(probs):
    p = torch.tensor(probs, dtype=torch.float32)
    mask = p > 0
    return torch.where(mask, p.log(), torch.full_like(p, MASKED_LOGIT)), mask


def test_policy_terms_log_prob_and_entropy():
    logp_all, mask = _masked_logp([[0.5, 0.5, 0.0], [0.25, 0.75, 0.0]])
    new_logp, entropy = policy_terms(logp_all, mask, torch.tensor([1, 0]))
    assert new_logp.tolist() == pytest.approx([math.log(0.5), math.log(0.25)])
    # H = −Σ p ln p over the admissible nodes: ln 2 = 0.693147;
    #     0.25·ln 4 + 0.75·ln(4/3) = 0.346574 + 0.215762 = 0.562335
    assert entropy.tolist() == pytest.approx([0.693147, 0.562335], abs=1e-6)


def _loss(norm_adv, adv=(1.0, -1.0)):
    return ppo_loss(torch.tensor([math.log(1.5), math.log(0.5)]), torch.zeros(2),
                    torch.tensor([0.5, 1.0]), torch.tensor([1.0, 2.0]),
                    torch.tensor(adv), torch.tensor([0.0, 4.0]), clip_coef=0.2,
                    ent_coef=0.02, vf_coef=0.5, norm_adv=norm_adv)


def test_clipped_loss_by_hand():
    out = _loss(norm_adv=False)
    # ratios r = exp(ln 1.5 − 0) = 1.5 and 0.5; ε = 0.2 clips them to 1.2 and 0.8
    assert out.ratio.tolist() == pytest.approx([1.5, 0.5])
    assert out.log_ratio.tolist() == pytest.approx([math.log(1.5), math.log(0.5)])
    # sample 1, A = +1: max(−1·1.5, −1·1.2) = −1.2 (the clip stops the gain)
    # sample 2, A = −1: max(+1·0.5, +1·0.8) = 0.8 (the clip keeps the penalty)
    # policy loss = (−1.2 + 0.8) / 2 = −0.2
    assert float(out.policy_loss) == pytest.approx(-0.2)
    # value loss = ½ · mean((1 − 0)², (2 − 4)²) = ½ · 2.5 = 1.25; entropy = mean(0.5, 1) = 0.75
    assert float(out.value_loss) == pytest.approx(1.25)
    assert float(out.entropy) == pytest.approx(0.75)
    # loss = −0.2 − 0.02·0.75 + 0.5·1.25 = −0.2 − 0.015 + 0.625 = 0.41
    assert float(out.loss) == pytest.approx(0.41)


def test_advantages_are_standardised_per_minibatch():
    # A = (1, −1): mean 0, unbiased std √2 → A' = ±1/(√2 + 1e-8) = ±a, a ≈ 0.7071068;
    # policy loss = (max(−1.5a, −1.2a) + max(0.5a, 0.8a)) / 2 = (−1.2a + 0.8a) / 2 = −0.2a
    a = 1 / (math.sqrt(2) + 1e-8)
    assert float(_loss(norm_adv=True).policy_loss) == pytest.approx(-0.2 * a, rel=1e-6)
    # scaling the advantages changes nothing once they are standardised
    assert float(_loss(norm_adv=True, adv=(10.0, -10.0)).policy_loss) == pytest.approx(
        -0.2 * a, rel=1e-6)
    # a minibatch of one is not standardised (its std is undefined)
    one = ppo_loss(torch.tensor([math.log(1.5)]), torch.zeros(1), torch.ones(1), torch.ones(1),
                   torch.tensor([2.0]), torch.ones(1), clip_coef=0.2, ent_coef=0.0,
                   vf_coef=0.0, norm_adv=True)
    assert float(one.policy_loss) == pytest.approx(-2.0 * 1.2)  # max(−2·1.5, −2·1.2)


def test_explained_variance():
    ret = torch.tensor([1.0, 2.0, 3.0])
    assert explained_variance(ret, ret) == 1.0
    assert explained_variance(torch.zeros(3), ret) == 0.0  # 1 − var(ret)/var(ret)
    # residuals (0, 0, −1): unbiased variance ((1/3)²·2 + (2/3)²)/2 = 1/3; var(ret) = 1
    assert explained_variance(torch.tensor([1.0, 2.0, 4.0]), ret) == pytest.approx(2 / 3)
    assert math.isnan(explained_variance(ret, torch.ones(3)))


# ----- the sampler ----------------------------------------------------------------------------
def test_gumbel_argmax_samples_the_distribution_and_never_a_masked_node():
    logp, _ = _masked_logp([[0.2, 0.8, 0.0]] * 20000)
    a = gumbel_argmax(logp, torch.Generator().manual_seed(0))
    assert not (a == 2).any()
    assert float((a == 1).float().mean()) == pytest.approx(0.8, abs=0.01)
    # seeded: the same generator state gives the same draws
    b = gumbel_argmax(logp, torch.Generator().manual_seed(0))
    assert torch.equal(a, b)


def test_gumbel_argmax_is_the_trainers_old_formula_bit_for_bit():
    # the rollout used argmax(log p + g) with g = −log(−log u); decoding argmax(log p − log(−log
    # u)): IEEE subtraction is addition of the negation, so both are the same sample
    g = torch.Generator().manual_seed(3)
    logp = torch.log_softmax(torch.randn(64, 9, generator=g), dim=1)
    old_gen, new_gen = torch.Generator().manual_seed(5), torch.Generator().manual_seed(5)
    gumbel = -torch.log(-torch.log(torch.rand((64, 9), generator=old_gen).clamp_min(1e-20)))
    assert torch.equal((logp + gumbel).argmax(dim=1), gumbel_argmax(logp, new_gen))
