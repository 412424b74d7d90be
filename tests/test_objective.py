"""Eq. (12) as w * PPO-clip: identity with the paper's form, PPO on-policy, Lemma 1, weight diagnostics."""

import numpy as np
import pytest
import torch as th
from torch.distributions import Bernoulli, Categorical, Normal

from sb3_offppo.objective import (
    approximate_kl,
    clipped_surrogate,
    distribution_kl,
    effective_sample_size,
    effective_sample_size_by_group,
    importance_weights,
    normalize_advantages,
    weight_quantiles,
)

EPS = 0.2


def paper_eq12(log_pi: th.Tensor, log_pi_old: th.Tensor, log_mu: th.Tensor, A: th.Tensor, eps: float) -> th.Tensor:
    """Eq. (12) literally: min(r A, clip(r, l, h) A) with r = pi/mu, l, h = (pi_old/mu)(1 -+ eps)."""
    r = th.exp(log_pi - log_mu)
    scale = th.exp(log_pi_old - log_mu)
    low, high = scale * (1 - eps), scale * (1 + eps)
    return th.min(r * A, th.minimum(th.maximum(r, low), high) * A)


def ppo_clip(log_prob: th.Tensor, old_log_prob: th.Tensor, A: th.Tensor, eps: float) -> th.Tensor:
    """SB3 PPO.train's clipped surrogate, per sample (sign: to be maximised)."""
    ratio = th.exp(log_prob - old_log_prob)
    return th.min(A * ratio, A * th.clamp(ratio, 1 - eps, 1 + eps))


def random_batch(n: int = 4096, seed: int = 0, off_policy_scale: float = 1.0):
    g = th.Generator().manual_seed(seed)
    log_mu = th.randn(n, generator=g, dtype=th.float64) - 1.0
    log_pi_old = log_mu + off_policy_scale * th.randn(n, generator=g, dtype=th.float64)
    log_pi = log_pi_old + 0.3 * th.randn(n, generator=g, dtype=th.float64)
    A = th.randn(n, generator=g, dtype=th.float64)
    return log_pi, log_pi_old, log_mu, A


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_weighted_ppo_clip_equals_paper_eq12_values_and_gradients(seed: int) -> None:
    log_pi, log_pi_old, log_mu, A = random_batch(seed=seed)
    log_pi_a = log_pi.clone().requires_grad_(True)
    log_pi_b = log_pi.clone().requires_grad_(True)
    ours = clipped_surrogate(log_pi_a, log_pi_old, A, importance_weights(log_pi_old, log_mu), EPS)
    paper = paper_eq12(log_pi_b, log_pi_old, log_mu, A, EPS)
    th.testing.assert_close(ours, paper, rtol=1e-9, atol=1e-9)
    ours.sum().backward()
    paper.sum().backward()
    th.testing.assert_close(log_pi_a.grad, log_pi_b.grad, rtol=1e-9, atol=1e-9)


def test_on_policy_surrogate_is_ppo() -> None:
    """mu == pi_old: w == 1 and the per-sample surrogate is SB3 PPO's, bit for bit."""
    log_pi, log_pi_old, _, A = random_batch(seed=5)
    log_pi, log_pi_old, A = log_pi.float(), log_pi_old.float(), A.float()
    weights = importance_weights(log_pi_old, log_pi_old.clone())
    assert th.equal(weights, th.ones_like(weights))
    th.testing.assert_close(clipped_surrogate(log_pi, log_pi_old, A, weights, EPS), ppo_clip(log_pi, log_pi_old, A, EPS))


def test_stale_data_does_not_overflow() -> None:
    """pi/mu of e^200 would overflow float32; the log-space form never forms it."""
    log_mu = th.tensor([-200.0, -200.0])
    log_pi_old = th.tensor([0.0, 0.0])
    log_pi = th.tensor([0.05, -0.05], requires_grad=True)
    weights = importance_weights(log_pi_old, log_mu, weight_cap=10.0)
    assert th.equal(weights, th.tensor([10.0, 10.0]))
    out = clipped_surrogate(log_pi, log_pi_old, th.tensor([1.0, -1.0]), weights, EPS)
    out.sum().backward()
    assert th.isfinite(out).all() and th.isfinite(log_pi.grad).all()


@pytest.mark.parametrize("sign", [1.0, -1.0])
def test_lemma1_gradient_vanishes_outside_the_clip_region(sign: float) -> None:
    """A > 0: zero gradient once pi/pi_old > 1 + eps; A < 0: once pi/pi_old < 1 - eps. Nonzero inside."""
    log_pi_old = th.zeros(3, dtype=th.float64)
    log_mu = th.full((3,), -0.7, dtype=th.float64)  # w = e^0.7: stale data
    beyond = 1 + 1.5 * EPS if sign > 0 else 1 - 1.5 * EPS
    towards = 1 - 0.5 * EPS if sign > 0 else 1 + 0.5 * EPS  # the side where PPO's min keeps the gradient
    ratios = th.tensor([beyond, 1.0 + 0.05 * sign, towards], dtype=th.float64)
    log_pi = th.log(ratios).requires_grad_(True)
    A = th.full((3,), sign, dtype=th.float64)
    clipped_surrogate(log_pi, log_pi_old, A, importance_weights(log_pi_old, log_mu), EPS).sum().backward()
    grad = log_pi.grad
    assert grad is not None
    assert grad[0] == 0.0
    assert abs(grad[1]) > 0 and abs(grad[2]) > 0
    # Inside the clip region the gradient is w * ratio * A, the unclipped off-policy gradient.
    np.testing.assert_allclose(grad[1].item(), np.exp(0.7) * ratios[1].item() * sign)


def test_effective_sample_size() -> None:
    assert effective_sample_size(th.ones(10)).item() == pytest.approx(1.0)
    # One weight carries everything: ESS = 1/n.
    assert effective_sample_size(th.tensor([1.0, 0.0, 0.0, 0.0])).item() == pytest.approx(0.25)
    w = th.tensor([1.0, 2.0, 3.0])
    assert effective_sample_size(w).item() == pytest.approx(36 / (3 * 14))


def test_normalize_advantages_against_a_loop() -> None:
    gen = th.Generator().manual_seed(0)
    A = th.randn(32, generator=gen, dtype=th.float64) * 3 + 1
    w = th.exp(th.randn(32, generator=gen, dtype=th.float64))
    a, ws = A.tolist(), w.tolist()
    n = len(a)
    mean = sum(a) / n
    std = (sum((x - mean) ** 2 for x in a) / (n - 1)) ** 0.5  # SB3: torch's unbiased std
    weighted_mean = sum(wi * x for wi, x in zip(ws, a, strict=True)) / sum(ws)

    plain = normalize_advantages(A)
    th.testing.assert_close(plain, th.tensor([(x - mean) / (std + 1e-8) for x in a], dtype=th.float64))
    assert plain.sum().item() == pytest.approx(0.0, abs=1e-10)  # PPO: the minibatch's advantages sum to 0

    weighted = normalize_advantages(A, w)
    th.testing.assert_close(weighted, th.tensor([(x - weighted_mean) / (std + 1e-8) for x in a], dtype=th.float64))
    assert (w * weighted).sum().item() == pytest.approx(0.0, abs=1e-10)  # and here sum w A does
    assert abs((w * plain).sum().item()) > 1e-3  # which the plain mean does not give
    # On-policy weights (w = 1) give PPO's normalisation.
    th.testing.assert_close(normalize_advantages(A, th.ones_like(A)), plain)


def test_weight_quantiles() -> None:
    q = weight_quantiles(th.arange(101, dtype=th.float32))
    th.testing.assert_close(q, th.tensor([5.0, 50.0, 95.0]))


def test_distribution_kl_closed_forms() -> None:
    mu0, s0, mu1, s1 = th.tensor([[0.0, 1.0]]), th.tensor([[1.0, 0.5]]), th.tensor([[0.5, 1.0]]), th.tensor([[2.0, 0.5]])
    expected = (th.log(s1 / s0) + (s0**2 + (mu0 - mu1) ** 2) / (2 * s1**2) - 0.5).sum(dim=1)
    th.testing.assert_close(distribution_kl(Normal(mu0, s0), Normal(mu1, s1)), expected)

    p, q = th.tensor([[0.2, 0.8]]), th.tensor([[0.5, 0.5]])
    categorical = (p * th.log(p / q)).sum(dim=1)
    th.testing.assert_close(distribution_kl(Categorical(probs=p), Categorical(probs=q)), categorical)
    # MultiCategorical: independent factors add.
    th.testing.assert_close(
        distribution_kl([Categorical(probs=p), Categorical(probs=q)], [Categorical(probs=q), Categorical(probs=q)]),
        categorical,
    )
    b0, b1 = th.tensor([[0.2, 0.9]]), th.tensor([[0.5, 0.5]])
    bernoulli = (b0 * th.log(b0 / b1) + (1 - b0) * th.log((1 - b0) / (1 - b1))).sum(dim=1)
    th.testing.assert_close(distribution_kl(Bernoulli(probs=b0), Bernoulli(probs=b1)), bernoulli)


def test_weighted_approximate_kl_is_unbiased_for_actions_drawn_from_mu() -> None:
    """Issue 30, item 3: PPO's estimator averaged over actions from mu estimates KL(pi_old || pi) only
    on-policy; weighted by w = pi_old/mu it matches the closed form (torch's Normal KL) off-policy too."""
    th.manual_seed(0)
    mu, pi_old, pi = Normal(0.4, 1.3), Normal(0.0, 1.0), Normal(0.15, 0.9)
    actions = mu.sample((400_000,))
    log_pi, log_old, log_mu = pi.log_prob(actions), pi_old.log_prob(actions), mu.log_prob(actions)
    exact = float(th.distributions.kl_divergence(pi_old, pi))
    weighted = float(approximate_kl(log_pi, log_old, th.exp(log_old - log_mu)))
    unweighted = float(approximate_kl(log_pi, log_old))
    assert weighted == pytest.approx(exact, rel=0.02)
    assert abs(unweighted - exact) > 0.1 * exact  # the bias the weights remove
    # On-policy (w = 1, or no weights) it is PPO's estimator: mean((r - 1) - log r).
    ratio = th.exp(log_pi - log_old)
    assert float(approximate_kl(log_pi, log_old, th.ones_like(log_pi))) == pytest.approx(
        float(th.mean((ratio - 1) - th.log(ratio))), rel=1e-6
    )


def test_effective_sample_size_by_group_against_each_groups_own() -> None:
    th.manual_seed(0)
    weights = th.rand(50) * 3
    groups = th.randint(0, 3, (50,))
    by_group = effective_sample_size_by_group(weights, groups, 4)  # group 3 is empty
    for g in range(3):
        assert float(by_group[g]) == pytest.approx(float(effective_sample_size(weights[groups == g])), rel=1e-6)
    assert float(by_group[3]) == 1.0
