"""A bound on how far one update may move a Gaussian policy's log-std (issue 27, item 4).

Under reuse the policy's std shrinks faster than PPO's (``narrowing_*`` grids), and a narrow Gaussian turns the
same parameter step into a larger KL. MPO and V-MPO (Abdolmaleki et al. 2018; Song et al. 2019) keep the mean's
and the covariance's change apart, each with its own trust region. This is the simplest such split: the clipped
surrogate still bounds the change of the whole distribution, and in addition the state-independent ``log_std``
parameter (SB3's DiagGaussian, or gSDE's) is projected after every optimiser step into
``[log_std_old - limit, log_std_old + limit]``, ``log_std_old`` being its value at the start of the update. The std
can then change by at most a factor ``exp(limit)`` per update, whatever the learning rate.

The projection runs as an optimiser step hook (``Optimizer.register_step_post_hook``), so it needs no copy of the
host algorithm's training loop: OffPolicyPPO and the benchmarks' matched PPO share this mixin.
"""

from typing import Any

import torch as th

from sb3_offppo.step_size import _is_number


class LogStdBoundMixin:
    """Adds ``log_std_change_limit`` to an SB3 on-policy algorithm. The host calls :meth:`_init_log_std_bound` in
    ``__init__``, :meth:`_begin_log_std_bound` at the start of ``train()`` and :meth:`_end_log_std_bound` at its end
    (which returns the update's largest change of ``log_std``, for ``train/log_std_change``)."""

    policy: Any

    def _init_log_std_bound(self, log_std_change_limit: float | None) -> None:
        self.log_std_change_limit = log_std_change_limit
        self._check_log_std_change_limit()
        self._log_std_anchor: th.Tensor | None = None
        self._log_std_hook: Any = None
        self._log_std_hooked_optimizer: Any = None

    def _check_log_std_change_limit(self) -> None:
        """Raise ``ValueError`` unless the limit is None or a finite number > 0 (numpy's too, kept as a float). Run by
        ``__init__`` and again at setup: SB3's ``load`` sets its keyword arguments after ``__init__``."""
        value = self.log_std_change_limit
        if value is None:
            return
        if not _is_number(value) or value <= 0:
            raise ValueError(f"log_std_change_limit must be a finite number > 0 or None, got {value!r}")
        self.log_std_change_limit = float(value)

    def _check_log_std_bound(self) -> None:
        """Raise ``ValueError`` if the limit is out of range, or set but the policy has no ``log_std`` parameter (run
        at setup)."""
        self._check_log_std_change_limit()
        if self.log_std_change_limit is not None and not isinstance(getattr(self.policy, "log_std", None), th.nn.Parameter):
            raise ValueError(
                "log_std_change_limit needs a policy with a state-independent log_std parameter (a Gaussian policy on "
                f"Box actions, or gSDE); {type(self.policy).__name__} has none"
            )

    def _project_log_std(self, optimizer: Any, args: Any, kwargs: Any) -> None:
        anchor = self._log_std_anchor
        if anchor is None:
            return
        limit = self.log_std_change_limit
        assert limit is not None
        with th.no_grad():
            log_std = self.policy.log_std
            log_std.copy_(th.clamp(log_std, min=anchor - limit, max=anchor + limit))

    def _begin_log_std_bound(self) -> None:
        if self.log_std_change_limit is None:
            return
        optimizer = self.policy.optimizer
        # The optimizer is rebuilt by load and by a new policy: hook the one in use, once.
        if self._log_std_hooked_optimizer is not optimizer:
            if self._log_std_hook is not None:
                self._log_std_hook.remove()
            self._log_std_hook = optimizer.register_step_post_hook(self._project_log_std)
            self._log_std_hooked_optimizer = optimizer
        self._log_std_anchor = self.policy.log_std.detach().clone()

    def _end_log_std_bound(self) -> float | None:
        anchor = self._log_std_anchor
        self._log_std_anchor = None
        if anchor is None:
            return None
        return float((self.policy.log_std.detach() - anchor).abs().max())

    def _log_std_bound_excluded(self) -> list[str]:
        """Attributes SB3's ``save`` must not store (a tensor and hook handles of this process)."""
        return ["_log_std_anchor", "_log_std_hook", "_log_std_hooked_optimizer"]
