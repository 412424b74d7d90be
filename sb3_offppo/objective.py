"""The clipped surrogate of Off-Policy PPO (paper Eq. 12) and diagnostics of its weights.

Pure tensor math. Eq. (12) per sample is

    min(r A, clip(r, l, h) A),  r = pi/mu,  l = (pi_old/mu)(1 - eps),  h = (pi_old/mu)(1 + eps).

With ``w = pi_old/mu > 0`` and ``ratio = pi/pi_old`` we have ``r = w * ratio``, ``l = w(1 - eps)``
and ``h = w(1 + eps)``, and ``w > 0`` factors out of the min and the clip, hence (docs/math.md, Eq. (12))

    min(r A, clip(r, l, h) A) = w * min(ratio A, clip(ratio, 1 - eps, 1 + eps) A),

which is PPO's clipped surrogate weighted by the detached importance weight ``w``. ``w`` comes
from log-probabilities (``exp(log pi_old - log mu)``) so no huge ``pi/mu`` is ever formed, and
when ``mu == pi_old`` the objective is PPO's exactly.
"""

import torch as th
from stable_baselines3.common.distributions import sum_independent_dims
from torch.distributions import Distribution, kl_divergence

TorchDistribution = Distribution | list[Distribution]


def importance_weights(old_log_prob: th.Tensor, behaviour_log_prob: th.Tensor, weight_cap: float | None = None) -> th.Tensor:
    """``w = pi_old(a|s) / mu(a|s)``, optionally truncated at ``weight_cap`` (IMPALA-style ``min(w, w_bar)``).

    :param old_log_prob: ``log pi_old(a|s)``: the policy at the start of the update.
    :param behaviour_log_prob: ``log mu(a|s)``: the policy that collected the action.
    :param weight_cap: ``w_bar``; ``None`` keeps the paper's untruncated weight.
    :return: ``w``, detached, same shape as the inputs.
    """
    weights = th.exp((old_log_prob - behaviour_log_prob).detach())
    if weight_cap is not None:
        weights = th.clamp(weights, max=weight_cap)
    return weights


def clipped_surrogate(
    log_prob: th.Tensor,
    old_log_prob: th.Tensor,
    advantages: th.Tensor,
    weights: th.Tensor,
    clip_range: float,
) -> th.Tensor:
    """Per-sample Eq. (12): ``w * min(ratio A, clip(ratio, 1 - eps, 1 + eps) A)`` (to be maximised).

    :param log_prob: ``log pi(a|s)`` with gradient (the policy being optimised).
    :param old_log_prob: ``log pi_old(a|s)``, no gradient.
    :param advantages: ``A_{pi_old}(s, a)``.
    :param weights: ``w = pi_old/mu`` from :func:`importance_weights` (detached).
    :param clip_range: ``eps`` > 0.
    :return: per-sample surrogate, same shape as ``log_prob``.
    """
    ratio = th.exp(log_prob - old_log_prob)
    surrogate_1 = advantages * ratio
    surrogate_2 = advantages * th.clamp(ratio, 1 - clip_range, 1 + clip_range)
    return weights * th.min(surrogate_1, surrogate_2)


def approximate_kl(log_prob: th.Tensor, old_log_prob: th.Tensor, weights: th.Tensor | None = None) -> th.Tensor:
    """Estimate of ``KL(pi_old || pi)`` from actions drawn from ``mu``: ``mean(w * ((ratio - 1) - log ratio))``.

    ``(ratio - 1) - log ratio`` with ``ratio = pi/pi_old`` is PPO's estimator (SB3 issue #417, Schulman's "k3"):
    unbiased, and never negative, for actions drawn from ``pi_old``. Replayed actions come from ``mu``;
    weighting each term by ``w = pi_old/mu`` makes the mean unbiased again (importance sampling).
    ``weights=None`` (or ``w == 1``, on-policy) is PPO's estimator exactly.

    :param log_prob: ``log pi(a|s)``.
    :param old_log_prob: ``log pi_old(a|s)``.
    :param weights: ``w = pi_old(a|s) / mu(a|s)``, untruncated, or ``None``.
    :return: scalar.
    """
    return approximate_kl_terms(log_prob, old_log_prob, weights).mean()


def approximate_kl_terms(log_prob: th.Tensor, old_log_prob: th.Tensor, weights: th.Tensor | None = None) -> th.Tensor:
    """The per-sample terms ``w * ((ratio - 1) - log ratio)`` whose mean is :func:`approximate_kl`."""
    log_ratio = log_prob - old_log_prob
    terms = (th.exp(log_ratio) - 1) - log_ratio
    return terms if weights is None else weights * terms


def normalize_advantages(advantages: th.Tensor, weights: th.Tensor | None = None) -> th.Tensor:
    """Per-minibatch advantage normalisation: ``(A - m) / (std(A) + 1e-8)``.

    ``weights=None``: SB3 PPO's, ``m`` the plain mean. It makes the minibatch's advantages sum to
    zero, so no part of PPO's step merely raises the likelihood of the minibatch's own actions.
    Eq. (12) weights each sample by ``w``, so the sum that matters there is ``sum w (A - m)``, which the
    plain mean leaves non-zero when ``w`` is not constant. With ``weights`` given, ``m`` is the
    importance-weighted mean ``sum w A / sum w``, which makes ``sum w (A - m)`` zero again; ``w == 1``
    gives PPO's normalisation (up to rounding). The scale stays SB3's plain std (a step-size convention that
    Adam mostly absorbs), so a few large weights cannot shrink it towards zero.

    :param advantages: ``[n]`` advantages of one minibatch, ``n >= 2``, or ``[m, n]``: m minibatches at once.
    :param weights: detached ``w = pi_old/mu`` (after ``weight_cap``) of the same shape, or ``None``.
    :return: normalised advantages, each row on its own.
    """
    if weights is None:
        centre = advantages.mean(dim=-1, keepdim=True)
    else:
        total = weights.sum(dim=-1, keepdim=True).clamp(min=th.finfo(weights.dtype).tiny)
        centre = (weights * advantages).sum(dim=-1, keepdim=True) / total
    return (advantages - centre) / (advantages.std(dim=-1, keepdim=True) + 1e-8)


def split_minibatches(values: th.Tensor, batch_size: int) -> tuple[th.Tensor, th.Tensor]:
    """An epoch's ``values`` in minibatch order as the full minibatches, ``[n // batch_size, batch_size]``, and the
    shorter last one (empty if ``batch_size`` divides ``n``)."""
    n_full = (len(values) // batch_size) * batch_size
    return values[:n_full].reshape(-1, batch_size), values[n_full:]


def normalize_advantages_by_minibatch(advantages: th.Tensor, batch_size: int, weights: th.Tensor | None = None) -> th.Tensor:
    """:func:`normalize_advantages` of each consecutive minibatch of ``batch_size`` of an epoch in minibatch order,
    all full minibatches in one pass; the last may be shorter, and one of a single sample is left as it is (as SB3's
    PPO does: no std of one sample, SB3 issue #325).

    :param advantages: ``[n]`` in minibatch order.
    :param batch_size: ``M``.
    :param weights: ``[n]`` or ``None``, as for :func:`normalize_advantages`.
    :return: ``[n]``.
    """
    if batch_size == 1:
        return advantages
    rows, tail = split_minibatches(advantages, batch_size)
    row_weights, tail_weights = (None, None) if weights is None else split_minibatches(weights, batch_size)
    parts = []
    if len(rows) > 0:
        parts.append(normalize_advantages(rows, row_weights).reshape(-1))
    if len(tail) > 1:
        parts.append(normalize_advantages(tail, tail_weights))
    elif len(tail) == 1:
        parts.append(tail)
    return th.cat(parts)


def minibatch_means(values: th.Tensor, batch_size: int) -> th.Tensor:
    """The mean of each consecutive run of ``batch_size`` values (the last run may be shorter): per-minibatch
    statistics of an epoch whose values are stored in minibatch order."""
    rows, tail = split_minibatches(values, batch_size)
    means = [rows.mean(dim=1)]
    if len(tail) > 0:
        means.append(tail.mean().reshape(1))
    return th.cat(means)


def effective_sample_size(weights: th.Tensor) -> th.Tensor:
    """Normalised effective sample size ``(sum w)^2 / (n * sum w^2)`` in ``(0, 1]``; 1 means on-policy."""
    n = weights.numel()
    return weights.sum() ** 2 / (n * (weights**2).sum()).clamp(min=th.finfo(weights.dtype).tiny)


def effective_sample_size_by_group(weights: th.Tensor, groups: th.Tensor, n_groups: int) -> th.Tensor:
    """:func:`effective_sample_size` of each group's weights (e.g. each stored rollout, by age); 1 for an empty group.

    :param weights: ``[n]`` weights ``w``.
    :param groups: ``[n]`` integer group of each weight, in ``[0, n_groups)``.
    :return: ``[n_groups]``.
    """
    groups = groups.long()
    sums = th.zeros(n_groups, dtype=weights.dtype, device=weights.device).index_add_(0, groups, weights)
    squares = th.zeros_like(sums).index_add_(0, groups, weights**2)
    counts = th.zeros_like(sums).index_add_(0, groups, th.ones_like(weights))
    ess = sums**2 / (counts * squares).clamp(min=th.finfo(weights.dtype).tiny)
    return th.where(counts > 0, ess, th.ones_like(ess))


def weight_quantiles(weights: th.Tensor, quantiles: tuple[float, ...] = (0.05, 0.5, 0.95)) -> th.Tensor:
    """Quantiles of ``w`` (computed on at most 2^24 samples, torch.quantile's limit)."""
    flat = weights.flatten()
    if flat.numel() > 2**24:
        flat = flat[th.randperm(flat.numel(), device=flat.device)[: 2**24]]
    return th.quantile(flat, th.tensor(quantiles, dtype=flat.dtype, device=flat.device))


def distribution_kl(old: TorchDistribution, new: TorchDistribution) -> th.Tensor:
    """Exact per-state ``KL(pi_old(.|s) || pi_new(.|s))`` for every SB3 action distribution.

    Takes the torch distributions (``sb3_distribution.distribution``: SB3 reuses one
    ``Distribution`` object per policy, so keep the torch object, not the SB3 wrapper).
    Diagonal Gaussian and gSDE (a Normal per action dimension), Categorical, MultiCategorical
    (a list of independent Categoricals) and Bernoulli: the KL of a product distribution is the
    sum of the factors' KLs. This is the quantity of the paper's Figure 3.

    :return: ``[n_states]``.
    """
    if isinstance(old, list):
        assert isinstance(new, list)
        return th.stack([kl_divergence(o, n) for o, n in zip(old, new, strict=True)], dim=1).sum(dim=1)
    assert not isinstance(new, list)
    kl = kl_divergence(old, new)
    return sum_independent_dims(kl) if kl.dim() > 1 else kl
