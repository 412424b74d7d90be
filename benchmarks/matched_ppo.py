"""SB3's PPO with OffPolicyPPO's mechanisms that are not reuse, for the fair comparisons of issue 27 (``ppo_matched``).

A change that is not reuse (adapting the learning rate from the measured policy change, bounding the log-std's
change per update) must be given to PPO too, so a gain is credited to reuse only if OffPolicyPPO beats PPO with the
same change. Nothing is copied: both classes take :class:`sb3_offppo.step_size.AdaptiveStepSizeMixin` and
:class:`sb3_offppo.std_bound.LogStdBoundMixin`, and this class only measures the update's policy change the way
OffPolicyPPO does (exact ``KL(pi_old || pi_new)`` and ``TV = 0.5 * mean(|pi/pi_old - 1|)`` over the rollout, where
``pi_old`` is the behaviour policy).
"""

from typing import Any

import numpy as np
import torch as th
from gymnasium import spaces
from stable_baselines3 import PPO

from sb3_offppo.objective import distribution_kl
from sb3_offppo.std_bound import LogStdBoundMixin
from sb3_offppo.step_size import AdaptiveStepSizeMixin


def rollout_states(buffer: Any, device: th.device | str = "cpu") -> Any:
    """The states of an SB3 ``RolloutBuffer`` (before ``get``), ``[n_steps, n_envs, *shape] -> [n_steps * n_envs,
    *shape]`` tensors (a dict of them for Dict observations); the benchmark callback's KL measurement reads them too."""
    obs: Any = buffer.observations
    if isinstance(obs, dict):
        return {k: th.as_tensor(v.reshape(-1, *v.shape[2:]), device=device) for k, v in obs.items()}
    return th.as_tensor(obs.reshape(-1, *obs.shape[2:]), device=device)


class MatchedPPO(AdaptiveStepSizeMixin, LogStdBoundMixin, PPO):
    """SB3 PPO plus ``lr_adaptation``, ``lr_target``, ``lr_adaptation_factor``, ``lr_bounds``,
    ``lr_adaptation_scope`` and ``log_std_change_limit``, with the meaning they have in
    :class:`sb3_offppo.OffPolicyPPO`. Every other argument is PPO's. With both off it is PPO exactly (the
    measurement reads the rollout buffer's arrays and draws no random numbers).

    ``last_update_stats`` holds the update's ``kl_pi_old_pi_new`` and ``tv`` (the benchmark runner records them
    in ``updates.csv``, as it does OffPolicyPPO's).
    """

    def __init__(
        self,
        *args: Any,
        lr_adaptation: str | None = None,
        lr_target: float | None = None,
        lr_adaptation_factor: float | None = None,
        lr_bounds: tuple[float, float] = (1e-6, 1e-2),
        lr_adaptation_scope: str = "all",
        log_std_change_limit: float | None = None,
        **kwargs: Any,
    ) -> None:
        # Before PPO's __init__: SB3's load builds the object with _init_setup_model=False, then restores the
        # saved attributes (lr_scale among them) over these.
        self._init_step_size(lr_adaptation, lr_target, lr_adaptation_factor, lr_bounds, lr_adaptation_scope)
        self._init_log_std_bound(log_std_change_limit)
        self.last_update_stats: dict[str, float] = {}
        super().__init__(*args, **kwargs)

    def _setup_model(self) -> None:
        super()._setup_model()
        self._setup_step_size()
        self._check_log_std_bound()

    def _excluded_save_params(self) -> list[str]:
        return [*super()._excluded_save_params(), "last_update_stats", *self._log_std_bound_excluded()]

    def _rollout_tensors(self) -> tuple[Any, th.Tensor, th.Tensor]:
        """States, actions and ``log pi_old`` of the rollout, flattened, read without ``RolloutBuffer.get``
        (which would draw a permutation from numpy's global RNG and change PPO's minibatches)."""
        buffer = self.rollout_buffer
        states = rollout_states(buffer, self.device)
        actions = th.as_tensor(buffer.actions.reshape(-1, buffer.actions.shape[-1]), device=self.device)
        if isinstance(self.action_space, spaces.Discrete):
            actions = actions.long().flatten()
        log_prob = th.as_tensor(np.asarray(buffer.log_probs).reshape(-1), device=self.device)
        return states, actions, log_prob

    def train(self) -> None:
        clip_range = float(self.clip_range(self._current_progress_remaining))  # type: ignore[operator]
        states, actions, old_log_prob = self._rollout_tensors()
        with th.no_grad():
            old_distribution = self.policy.get_distribution(states).distribution
        self._begin_log_std_bound()
        super().train()
        log_std_change = self._end_log_std_bound()
        with th.no_grad():
            new = self.policy.get_distribution(states)
            kl = float(distribution_kl(old_distribution, new.distribution).mean())
            ratio = th.exp(new.log_prob(actions) - old_log_prob)
            tv = float(0.5 * (ratio - 1).abs().mean())
        self.last_update_stats = {"kl_pi_old_pi_new": kl, "tv": tv}
        if log_std_change is not None:
            self.last_update_stats["log_std_change"] = log_std_change
            self.logger.record("train/log_std_change", log_std_change)
        self._adapt_step_size(kl, tv, clip_range)
