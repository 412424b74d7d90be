"""V-trace targets (Espeholt et al., 2018, Eq. 1) as used by Off-Policy PPO (Algorithm 1).

Pure tensor math: no env, no buffer, no network. Every argument is time-major ``[T, B]``:
``T`` steps of ``B`` independent segments. Index ``t`` is the paper's ``j``.

Notation (paper / IMPALA):

- ``rho_t = min(rho_bar, pi_old(a_t|s_t) / mu(a_t|s_t))``
- ``c_t = lambda * min(c_bar, pi_old(a_t|s_t) / mu(a_t|s_t))``
- ``delta_t = rho_t * (r_t + gamma * V(s_{t+1}) - V(s_t))``
- ``v_t = V(s_t) + delta_t + gamma * c_t * (v_{t+1} - V(s_{t+1}))``

Episode ends inside a segment:

- a *terminated* step bootstraps 0 (``V(s_{t+1})`` is multiplied by 0) and cuts the trace;
- a *truncated* step (time limit) bootstraps ``V(terminal_obs)``, passed in ``next_values``,
  and cuts the trace too, because the next stored observation starts a new episode;
- the last step of a segment bootstraps from ``next_values[T-1]`` (the next stored
  observation's value) with nothing left to trace, i.e. ``v_T := V(s_T)``.
"""

from typing import NamedTuple

import torch as th


class VTraceReturns(NamedTuple):
    """Outputs of :func:`vtrace`, all ``[T, B]``.

    :param vs: V-trace targets ``v_t`` (regression targets of the value function).
    :param next_vs: ``v_{t+1}``: the V-trace target of the successor state; for a segment end or a
        truncation that is ``V(s_{t+1})``, for a termination it is irrelevant (discount 0).
    :param paper_advantages: the paper's advantage ``r_t + gamma * v_{t+1} - V(s_t)``
        (Algorithm 1), with ``gamma`` zeroed on terminations.
    :param gae_advantages: ``v_t - V(s_t)``, which equals GAE(lambda) when ``mu == pi_old``.
    :param clipped_rhos: ``rho_t`` (after truncation at ``rho_bar``).
    :param cs: ``c_t`` (including the factor ``lambda``).
    """

    vs: th.Tensor
    next_vs: th.Tensor
    paper_advantages: th.Tensor
    gae_advantages: th.Tensor
    clipped_rhos: th.Tensor
    cs: th.Tensor


def successor_values(
    values: th.Tensor,
    bootstrap_values: th.Tensor,
    terminal_values: th.Tensor,
    truncated_index: tuple[th.Tensor, th.Tensor],
) -> th.Tensor:
    """``next_values`` for :func:`vtrace`: the value of each step's true successor.

    :param values: ``[T, B]`` ``V(s_t)``.
    :param bootstrap_values: ``[B]`` value of the observation after each segment's last step.
    :param terminal_values: ``[n_truncated]`` ``V(terminal_obs)`` of the truncated steps.
    :param truncated_index: ``(t, b)`` indices of the truncated steps, each ``[n_truncated]``.
    :return: ``[T, B]``: ``V(s_{t+1})`` inside a segment, ``bootstrap_values`` at ``t = T - 1``,
        ``V(terminal_obs)`` where the step was truncated (terminated steps keep a value that
        :func:`vtrace` discounts to zero).
    """
    if bootstrap_values.shape != values.shape[1:]:
        raise ValueError(f"bootstrap_values must be [B] = {tuple(values.shape[1:])}, got {tuple(bootstrap_values.shape)}")
    next_values = th.empty_like(values)
    next_values[:-1] = values[1:]
    next_values[-1] = bootstrap_values
    if terminal_values.numel() > 0:
        next_values[truncated_index] = terminal_values
    return next_values


def vtrace(
    log_rhos: th.Tensor,
    rewards: th.Tensor,
    values: th.Tensor,
    next_values: th.Tensor,
    terminated: th.Tensor,
    truncated: th.Tensor,
    gamma: float,
    lambda_: float = 1.0,
    rho_bar: float = 1.0,
    c_bar: float = 1.0,
) -> VTraceReturns:
    """Compute V-trace targets and advantages over ``[T, B]`` segments.

    :param log_rhos: ``[T, B]`` ``log pi_old(a_t|s_t) - log mu(a_t|s_t)``.
    :param rewards: ``[T, B]`` ``r_t``.
    :param values: ``[T, B]`` ``V(s_t)`` with the current value network.
    :param next_values: ``[T, B]`` value of the true successor of step ``t``: ``V(s_{t+1})`` for
        an ordinary step (the caller may pass ``values[t + 1]``), ``V(terminal_obs)`` for a
        truncated step, anything finite for a terminated step, and the value of the next
        stored observation for ``t = T - 1``.
    :param terminated: ``[T, B]`` bool or 0/1: step ``t`` ended the episode in a terminal state.
    :param truncated: ``[T, B]`` bool or 0/1: step ``t`` ended the episode by a time limit.
    :param gamma: discount ``gamma`` in ``[0, 1]``.
    :param lambda_: trace decay ``lambda`` in ``[0, 1]`` (paper: 0.95).
    :param rho_bar: truncation level of ``rho`` (paper: 1).
    :param c_bar: truncation level of ``c`` (paper: 1).
    :return: :class:`VTraceReturns`.
    """
    shape = log_rhos.shape
    if log_rhos.dim() != 2:
        raise ValueError(f"log_rhos must be [T, B], got shape {tuple(shape)}")
    for name, tensor in (
        ("rewards", rewards),
        ("values", values),
        ("next_values", next_values),
        ("terminated", terminated),
        ("truncated", truncated),
    ):
        if tensor.shape != shape:
            raise ValueError(f"{name} must have the shape of log_rhos {tuple(shape)}, got {tuple(tensor.shape)}")
    if not 0.0 <= gamma <= 1.0:
        raise ValueError(f"gamma must be in [0, 1], got {gamma}")
    if not 0.0 <= lambda_ <= 1.0:
        raise ValueError(f"lambda_ must be in [0, 1], got {lambda_}")
    if rho_bar <= 0.0 or c_bar <= 0.0:
        raise ValueError(f"rho_bar and c_bar must be > 0, got rho_bar={rho_bar}, c_bar={c_bar}")

    dtype = values.dtype
    ratios = th.exp(log_rhos.to(dtype))
    clipped_rhos = th.clamp(ratios, max=rho_bar)
    cs = lambda_ * th.clamp(ratios, max=c_bar)
    not_terminated = 1.0 - terminated.to(dtype)
    # The trace continues into step t+1 only if step t ended no episode.
    not_done = not_terminated * (1.0 - truncated.to(dtype))
    discounts = gamma * not_terminated

    deltas = clipped_rhos * (rewards + discounts * next_values - values)

    # acc_t = v_t - V(s_t) = delta_t + gamma * c_t * not_done_t * acc_{t+1}, with acc_T = 0.
    # Backward loop over T only; B is vectorised.
    decay = gamma * cs * not_done
    acc = th.zeros_like(values)
    next_acc = th.zeros_like(values[0])
    for t in range(shape[0] - 1, -1, -1):
        next_acc = deltas[t] + decay[t] * next_acc
        acc[t] = next_acc

    vs = values + acc
    # v_{t+1} = V(s_{t+1}) + acc_{t+1} inside an episode; V(s_{t+1}) alone where the trace is cut.
    acc_next = th.zeros_like(acc)
    acc_next[:-1] = acc[1:]
    next_vs = next_values + not_done * acc_next
    paper_advantages = rewards + discounts * next_vs - values
    return VTraceReturns(
        vs=vs,
        next_vs=next_vs,
        paper_advantages=paper_advantages,
        gae_advantages=acc,
        clipped_rhos=clipped_rhos,
        cs=cs,
    )
