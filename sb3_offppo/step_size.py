"""Step-size control from the measured policy change of each update (issue 27, item 1).

Pure rule, no torch: after an update the algorithm measures how far the policy moved and the rule
rescales the learning rate for the next update. Unlike PPO's ``target_kl`` early stop it keeps every
epoch and only shrinks (or grows) the step. Two published rules:

- ``"kl"``: the rule of rl_games' ``AdaptiveScheduler``, rsl_rl's PPO and skrl's ``KLAdaptiveLR`` (after
  Heess et al. 2017, Schulman et al. 2017): with the measured ``KL(pi_old || pi_new)`` of the update,
  divide the rate by ``factor`` (1.5) when ``KL > 2 * target`` and multiply it by ``factor`` when
  ``KL < target / 2``. Those libraries apply it after every minibatch; here it runs once per update, on
  the exact KL that :class:`~sb3_offppo.OffPolicyPPO` already computes over the update's states.
- ``"tv"``: GePPO's rule (Queeney et al., NeurIPS 2021; jqueeney/geppo ``GePPO._update``): with the
  total-variation estimate ``TV = 0.5 * mean(w * |pi/pi_old - 1|)`` (``w = pi_old/mu``), divide the rate by
  ``factor`` (1.03) when ``TV > target`` and multiply it when ``TV < target / 2``. GePPO's target is half
  its clip range, ``eps / 2``.

The algorithm holds a multiplier of the user's learning-rate schedule, ``lr = schedule(progress) * scale``,
so schedules keep working; the effective rate is clamped to ``[min_lr, max_lr]`` where it is used (rl_games' bounds
1e-6 and 1e-2 by default). The multiplier moves only as the measure says, and not past the point where the rate meets
a bound; the bounds never move it themselves. (Until 0.4.0 it was clamped to ``[min_lr, max_lr] / schedule``, so a
schedule falling below ``min_lr`` lifted it without limit even while every update asked for a smaller step, and the
next ``learn()`` started at the upper bound: issue 41, item 8.) The multiplier is training state: it is saved with
the model and survives ``load``.

Which parameters the rule scales (``lr_adaptation_scope``): ``"all"``, SB3's one optimiser for the policy and the
value function (rl_games' and rsl_rl's choice); or ``"policy"``, GePPO's, whose critic has an optimiser of its own
at a fixed rate (jqueeney/geppo ``GePPO._ac_setup``: ``critic_lr`` 3e-4, only ``actor_optimizer``'s rate adapts).
Here ``"policy"`` puts the value function's parameters (``value_net``, the ``mlp_extractor``'s ``value_net`` and a
separate ``vf_features_extractor``) in a parameter group of their own, which follows the schedule unscaled; a
shared features extractor stays with the policy. One optimiser and one gradient clip over both, as in SB3.
"""

import dataclasses
import math
from typing import Any

import numpy as np
from stable_baselines3.common.utils import update_learning_rate

STEP_SIZE_MEASURES = ("kl", "tv")
STEP_SIZE_SCOPES = ("all", "policy")
# The key of a parameter group whose rate the rule leaves at the schedule's (saved in the optimiser's state_dict).
LR_ADAPTED = "lr_adapted"
DEFAULT_FACTORS = {"kl": 1.5, "tv": 1.03}
DEFAULT_KL_TARGET = 0.01
# How the saved lr_scale was moved (saved with the model as _lr_scale_rule): 1, until 0.4.0, clamped to
# [min_lr, max_lr] / schedule after every update; 2, by the measure only (AdaptiveStepSize.next_scale).
LR_SCALE_RULE = 2


@dataclasses.dataclass(frozen=True)
class AdaptiveStepSize:
    """The rule that moves the learning-rate multiplier (the multiplier itself is the algorithm's state).

    :param measure: ``"kl"`` or ``"tv"`` (see the module docstring).
    :param factor: the multiplicative step of the rule (> 1); ``None``: 1.5 for ``"kl"``, 1.03 for ``"tv"``.
    :param min_lr: lower bound of the effective learning rate.
    :param max_lr: upper bound of the effective learning rate.
    """

    measure: str
    factor: float | None = None
    min_lr: float = 1e-6
    max_lr: float = 1e-2

    def __post_init__(self) -> None:
        if self.measure not in STEP_SIZE_MEASURES:
            raise ValueError(f"lr_adaptation must be one of {STEP_SIZE_MEASURES} or None, got {self.measure!r}")
        if self.factor is None:
            object.__setattr__(self, "factor", DEFAULT_FACTORS[self.measure])
        if not _is_number(self.factor) or not self.factor > 1:  # type: ignore[operator]
            raise ValueError(f"lr_adaptation_factor must be a finite number > 1, got {self.factor!r}")
        for name, value in (("lr_bounds[0]", self.min_lr), ("lr_bounds[1]", self.max_lr)):
            if not _is_number(value) or value <= 0:
                raise ValueError(f"{name} must be a finite number > 0, got {value!r}")
        if self.min_lr > self.max_lr:
            raise ValueError(f"lr_bounds must be (low, high) with low <= high, got ({self.min_lr}, {self.max_lr})")

    def band(self, target: float) -> tuple[float, float]:
        """``(lower, upper)`` for ``target``: below ``lower`` the step grows, above ``upper`` it shrinks."""
        if self.measure == "kl":
            return target / 2, 2 * target
        return target / 2, target

    def learning_rate(self, scheduled_lr: float, scale: float) -> float:
        """The rate an update uses: the schedule's value times the multiplier, within the bounds."""
        return min(max(scheduled_lr * scale, self.min_lr), self.max_lr)

    def next_scale(self, scale: float, change: float, target: float, scheduled_lr: float) -> float:
        """The multiplier after an update whose measured policy change was ``change``.

        Above the band it shrinks by ``factor``, below it grows by ``factor``, but not past the point where the rate
        ``scheduled_lr * scale`` meets the bound it moves towards, and not at all once the rate is at or beyond that
        bound (a step there would change nothing but the saved multiplier: no wind-up). The bounds never move it
        against the measure: a schedule that falls below ``min_lr`` leaves it where it is, the rate held at
        ``min_lr`` by :meth:`learning_rate`. A non-finite ``change`` keeps the multiplier (the algorithm reports the
        divergence).
        """
        if not math.isfinite(change):
            return scale
        lower, upper = self.band(target)
        assert self.factor is not None
        rate = scheduled_lr * scale  # before the clamp of learning_rate
        if change > upper and rate > self.min_lr:
            return max(scale / self.factor, self.min_lr / scheduled_lr)
        if change < lower and rate < self.max_lr:
            return scale * self.factor if scheduled_lr <= 0 else min(scale * self.factor, self.max_lr / scheduled_lr)
        return scale


def _is_real(value: Any) -> bool:
    """A real number, numpy's scalars included (as PPO takes them); not a bool. It may be ``nan`` or ``inf``."""
    return isinstance(value, (int, float, np.integer, np.floating)) and not isinstance(value, (bool, np.bool_))


def _is_number(value: Any) -> bool:
    """A finite real number, numpy's scalars included (as PPO takes them); not a bool."""
    return _is_real(value) and math.isfinite(value)


class AdaptiveStepSizeMixin:
    """Adds ``lr_adaptation`` to an SB3 on-policy algorithm: the one piece OffPolicyPPO and the benchmarks'
    matched PPO share, so both follow the same rule.

    The host class calls :meth:`_init_step_size` in its ``__init__`` and :meth:`_adapt_step_size` at the end of
    ``train()`` with the update's measured KL and TV. It overrides SB3's ``_update_learning_rate`` (SB3 2.9.2
    ``BaseAlgorithm._update_learning_rate``; what differs: the schedule's value is multiplied by ``lr_scale``, and a
    parameter group marked ``lr_adapted: False`` keeps the schedule's value). The host's ``_setup_model`` calls
    :meth:`_setup_step_size` after it builds the policy.
    ``lr_scale`` is a plain attribute, so SB3's ``save`` stores it and ``load`` restores it.
    """

    lr_schedule: Any
    logger: Any
    policy: Any
    _current_progress_remaining: float

    def _init_step_size(
        self,
        lr_adaptation: str | None,
        lr_target: float | None,
        lr_adaptation_factor: float | None,
        lr_bounds: tuple[float, float],
        lr_adaptation_scope: str = "all",
    ) -> None:
        self.lr_adaptation = lr_adaptation
        self.lr_target = lr_target
        self.lr_adaptation_factor = lr_adaptation_factor
        self.lr_bounds = lr_bounds
        self.lr_adaptation_scope = lr_adaptation_scope
        self._check_step_size_arguments()
        # Training state, not a hyperparameter: saved with the model and restored by load.
        self.lr_scale = 1.0

    def _check_step_size_arguments(self) -> None:
        """Raise ``ValueError`` naming the argument that is out of range; keep numpy numbers as Python floats.
        Run by ``__init__`` and again at setup: SB3's ``load`` sets its keyword arguments after ``__init__``."""
        if self.lr_adaptation_scope not in STEP_SIZE_SCOPES:
            raise ValueError(f"lr_adaptation_scope must be one of {STEP_SIZE_SCOPES}, got {self.lr_adaptation_scope!r}")
        if self.lr_adaptation_scope != "all" and self.lr_adaptation is None:
            raise ValueError("lr_adaptation_scope='policy' needs lr_adaptation ('kl' or 'tv')")
        if self.lr_adaptation is not None:
            if self.lr_target is not None and (not _is_number(self.lr_target) or self.lr_target <= 0):
                raise ValueError(f"lr_target must be a finite number > 0 or None, got {self.lr_target!r}")
            if not isinstance(self.lr_bounds, (tuple, list)) or len(self.lr_bounds) != 2:
                raise ValueError(f"lr_bounds must be a pair (low, high), got {self.lr_bounds!r}")
            # Built here only to validate; _step_size_rule rebuilds it (a frozen dataclass is cheap).
            AdaptiveStepSize(self.lr_adaptation, self.lr_adaptation_factor, float(self.lr_bounds[0]), float(self.lr_bounds[1]))
        elif self.lr_target is not None or self.lr_adaptation_factor is not None:
            raise ValueError("lr_target and lr_adaptation_factor need lr_adaptation ('kl' or 'tv')")
        if self.lr_target is not None:
            self.lr_target = float(self.lr_target)
        if self.lr_adaptation_factor is not None:
            self.lr_adaptation_factor = float(self.lr_adaptation_factor)
        if isinstance(self.lr_bounds, (tuple, list)) and len(self.lr_bounds) == 2:  # unused without lr_adaptation
            self.lr_bounds = (self.lr_bounds[0], self.lr_bounds[1])

    def _step_size_rule(self) -> AdaptiveStepSize | None:
        if self.lr_adaptation is None:
            return None
        low, high = self.lr_bounds
        return AdaptiveStepSize(self.lr_adaptation, self.lr_adaptation_factor, float(low), float(high))

    def _setup_step_size(self) -> None:
        """After the host's ``_setup_model`` has built the policy (SB3's ``load`` runs it after restoring the saved
        attributes, and before the optimiser's state): bring a saved ``lr_scale`` to the current rule, then group
        the parameters."""
        self._check_step_size_arguments()
        self._upgrade_lr_scale()
        self._group_step_size_parameters()

    def _upgrade_lr_scale(self) -> None:
        """A model saved under rule 1 (until 0.4.0; it has no ``_lr_scale_rule``) may hold an ``lr_scale`` that the
        lower bound lifted without limit once the schedule fell below it; what the measure had brought it to is
        lost. Where its rate sat at the lower bound, the multiplier is capped at 1: the next ``learn()`` starts at
        no more than the schedule's rate (a new schedule run, ``reset_num_timesteps=True``), and at the same
        bound where it continues the schedule. Any other saved multiplier, and every one of a new model, is kept."""
        rule = self._step_size_rule()
        if getattr(self, "_lr_scale_rule", 1) < LR_SCALE_RULE and rule is not None and self.lr_scale > 1.0:
            scheduled = self.lr_schedule(self._current_progress_remaining)
            if scheduled * self.lr_scale <= rule.min_lr * (1 + 1e-9):
                self.lr_scale = 1.0
        # Set here, not in _init_step_size: SB3's load builds the object (running __init__) before it restores the
        # saved attributes, so only a file that has the key keeps it past this point.
        self._lr_scale_rule = LR_SCALE_RULE

    def _group_step_size_parameters(self) -> None:
        """With ``lr_adaptation_scope="policy"``, after the policy is built (the host's ``_setup_model``): rebuild
        its optimiser with the value function's parameters in a group of their own, which the rule leaves at the
        schedule's rate. SB3's ``load`` calls ``_setup_model`` before it loads the optimiser's state, so a saved
        model gets the same two groups back."""
        if self.lr_adaptation_scope == "all":
            return
        policy = self.policy
        modules = [getattr(policy, "value_net", None), getattr(getattr(policy, "mlp_extractor", None), "value_net", None)]
        if not getattr(policy, "share_features_extractor", True):
            modules.append(getattr(policy, "vf_features_extractor", None))
        value_ids = {id(param) for module in modules if module is not None for param in module.parameters()}
        parameters = list(policy.parameters())
        value = [param for param in parameters if id(param) in value_ids]
        rest = [param for param in parameters if id(param) not in value_ids]
        if not value or not rest:
            raise ValueError(
                "lr_adaptation_scope='policy' needs a policy whose value function has parameters of its own "
                f"(value_net, as SB3's ActorCriticPolicy), got {type(policy).__name__}"
            )
        groups = [{"params": rest}, {"params": value, LR_ADAPTED: False}]
        policy.optimizer = policy.optimizer_class(groups, lr=self.lr_schedule(1), **policy.optimizer_kwargs)

    def _update_learning_rate(self, optimizers: Any) -> None:
        scheduled = self.lr_schedule(self._current_progress_remaining)
        rule = self._step_size_rule()
        learning_rate = scheduled if rule is None else rule.learning_rate(scheduled, self.lr_scale)
        self.logger.record("train/learning_rate", learning_rate)
        if rule is not None:
            self.logger.record("train/lr_scale", self.lr_scale)
        if self.lr_adaptation_scope != "all":
            self.logger.record("train/value_learning_rate", scheduled)
        for optimizer in optimizers if isinstance(optimizers, list) else [optimizers]:
            update_learning_rate(optimizer, learning_rate)
            for group in optimizer.param_groups:
                if not group.get(LR_ADAPTED, True):
                    group["lr"] = scheduled

    def _adapt_step_size(self, kl: float, tv: float, clip_range: float) -> None:
        """After an update: move ``lr_scale`` by the rule (``"kl"`` reads ``kl``, ``"tv"`` reads ``tv``).

        ``lr_target=None`` means 0.01 for ``"kl"`` (rsl_rl's desired KL) and ``clip_range / 2`` for ``"tv"``
        (GePPO's ``eps / 2``)."""
        rule = self._step_size_rule()
        if rule is None:
            return
        if self.lr_target is not None:
            target = self.lr_target
        else:
            target = DEFAULT_KL_TARGET if rule.measure == "kl" else clip_range / 2
        change = kl if rule.measure == "kl" else tv
        scheduled = self.lr_schedule(self._current_progress_remaining)
        self.lr_scale = rule.next_scale(self.lr_scale, change, target, scheduled)
