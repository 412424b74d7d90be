"""Off-Policy PPO (Meng et al., AAAI 2023) on top of Stable-Baselines3's on-policy machinery."""

import functools
import io
import pathlib
import warnings
from typing import Any, ClassVar, NamedTuple, TypeVar

import numpy as np
import torch as th
from gymnasium import spaces
from stable_baselines3.common.buffers import RolloutBuffer
from stable_baselines3.common.callbacks import BaseCallback
from stable_baselines3.common.on_policy_algorithm import OnPolicyAlgorithm
from stable_baselines3.common.policies import ActorCriticCnnPolicy, ActorCriticPolicy, BasePolicy, MultiInputActorCriticPolicy
from stable_baselines3.common.save_util import load_from_pkl, load_from_zip_file, save_to_pkl
from stable_baselines3.common.type_aliases import GymEnv, MaybeCallback, Schedule, TensorDict
from stable_baselines3.common.utils import FloatSchedule, explained_variance, obs_as_tensor
from stable_baselines3.common.vec_env import VecEnv, VecNormalize
from torch.nn import functional as F

from sb3_offppo.buffers import BehaviourReplayBuffer, NewestRollout, Observation, ReplaySegments
from sb3_offppo.fast_policy import FusedAdamStep, Minibatch, MinibatchLosses, MlpPolicyKernels, with_fused_adam
from sb3_offppo.fast_policy import clip_grad_norm_ as fast_clip_grad_norm_
from sb3_offppo.flat_adam import FlatAdam
from sb3_offppo.objective import (
    TorchDistribution,
    approximate_kl,
    approximate_kl_terms,
    clipped_surrogate,
    distribution_kl,
    effective_sample_size,
    effective_sample_size_by_group,
    importance_weights,
    minibatch_means,
    normalize_advantages_by_minibatch,
    weight_quantiles,
)
from sb3_offppo.std_bound import LogStdBoundMixin
from sb3_offppo.step_size import AdaptiveStepSizeMixin, _is_number, _is_real
from sb3_offppo.terminal_observation import ORIGINAL_TERMINAL_OBSERVATION_KEY, keep_original_terminal_observations
from sb3_offppo.vtrace import successor_values, vtrace

SelfOffPolicyPPO = TypeVar("SelfOffPolicyPPO", bound="OffPolicyPPO")


class UpdateBatch(NamedTuple):
    """The update's data ``T_{0:K}``, flattened to ``[N]`` (``N = L * B``), with what was recomputed for it.

    :param observations: ``[N, *obs_shape]`` states ``s_j``.
    :param actions: stored actions ``a_j`` (long ``[N]`` for Discrete, else ``[N, action_dim]``).
    :param old_log_prob: ``[N]`` ``log pi_old(a_j|s_j)``.
    :param old_values: ``[N]`` ``V_w(s_j)`` at the start of the update.
    :param returns: ``[N]`` V-trace targets ``v_j``.
    :param advantages: ``[N]`` ``A_j`` (the paper's or the GAE-like form).
    :param weights: ``[N]`` ``w_j = pi_old/mu`` (capped if ``weight_cap``).
    :param old_distribution: ``pi_old(.|s_j)`` (torch distribution), for the exact KL after the update.
    :param log_rhos: ``[L, B]`` ``log(pi_old/mu)`` before any truncation (flat ``[N]`` once
        ``min_rollout_ess`` has left samples out).
    :param ages: ``[L, B]`` age of each step in rollouts (flat ``[N]`` likewise).
    """

    observations: th.Tensor | TensorDict
    actions: th.Tensor
    old_log_prob: th.Tensor
    old_values: th.Tensor
    returns: th.Tensor
    advantages: th.Tensor
    weights: th.Tensor
    old_distribution: TorchDistribution
    log_rhos: th.Tensor
    ages: th.Tensor


class TrainingDivergedError(FloatingPointError):
    """An update left the policy or value network with NaN/Inf parameters (the run has diverged).

    Raised by :meth:`OffPolicyPPO.train` with the update and timestep at which it happened and the
    previous update's off-policy statistics, instead of the error torch raises later when it builds a
    distribution from NaN parameters."""


SAMPLING_MODES = ("stratified", "uniform", "newest_plus_uniform", "all")
ADVANTAGE_MODES = ("paper", "gae")
LOG_STD_SAMPLES = ("all", "newest")
ADVANTAGE_NORMALIZATIONS = ("unweighted", "weighted")
# Parameters added after the first release, with the value that models saved before them were trained
# with: ``load`` gives a file without the key this value, whatever the parameter's default is now.
# Also parameters whose default changed in 0.4 where a file might lack them: ``lr_adaptation`` (0.4's default
# "tv"; models before the step-size rule trained without one) and the replay size that ``buffer_size=None``
# stands for (``_default_replay_rollouts``: 2 rollouts until 0.4, 3 since).
LEGACY_VALUES: dict[str, Any] = {"advantage_normalization": "unweighted", "lr_adaptation": None, "_default_replay_rollouts": 2}
# The defaults since 0.4 are the recommended reuse configuration (benchmarks/grids/reuse_confirm.yml's
# offppo_reuse, above PPO with and without the same step-size rule on all five MuJoCo tasks it was confirmed on):
# rollouts of 512, a replay of 3 rollouts, every stored sample in every update, PPO's clip range 0.2 scaled by
# GePPO's 2 / (R + 1) for R = 3 rollouts, 48-sample minibatches and GePPO's TV step-size rule.
DEFAULT_REPLAY_ROLLOUTS = 3


def stratified_segment_length(n_steps: int, n_rollouts: int) -> int:
    """Default segment length of ``sampling="stratified"``: the largest divisor of ``n_steps`` that cuts a rollout
    into at least one block per rollout the replay holds (``n_steps / n_rollouts`` when it divides)."""
    limit = max(n_steps // n_rollouts, 1)
    return max(d for d in range(1, limit + 1) if n_steps % d == 0)


def _check_float(name: str, value: Any, low: float, high: float, low_open: bool = False, finite: bool = True) -> None:
    """Raise ``ValueError`` unless ``value`` is a number (numpy's too, as PPO takes them) in ``[low, high]``
    (``(low, high]`` if ``low_open``); ``finite=False`` admits ``inf`` where ``high`` is ``inf`` (no clipping, no
    truncation, no early stop: what PPO's ``max_grad_norm`` and ``target_kl`` accept)."""
    if callable(value):
        return  # schedules are checked when evaluated by SB3
    ok = _is_number(value) if finite else _is_real(value) and not np.isnan(value)
    ok = ok and (value > low if low_open else value >= low) and value <= high
    if not ok:
        bracket = "(" if low_open else "["
        top = f"{high}]" if high < np.inf or not finite else f"{high})"
        raise ValueError(f"{name} must be a {'finite ' if finite else ''}number in {bracket}{low}, {top}, got {value!r}")


def _check_int(name: str, value: Any, low: int) -> None:
    if isinstance(value, (bool, np.bool_)) or not isinstance(value, (int, np.integer)) or value < low:
        raise ValueError(f"{name} must be an integer >= {low}, got {value!r}")


def _buffer_size_for_envs(data: dict[str, Any], n_envs: int) -> dict[str, int]:
    """``{"buffer_size": ...}`` for a saved model (``data``) loaded with ``n_envs`` envs: the saved size rescaled to
    the same steps per env (so the same rollouts, the replay's ``M``), where it was set and ``n_envs`` differs from
    the saved one; else ``{}``. PPO's ``load`` takes another number of envs; a transition count fixed for the
    saved one would hold more or fewer rollouts, or less than one."""
    saved_size, saved_envs = data.get("buffer_size"), data.get("n_envs")
    if saved_size is None or not saved_envs or saved_envs == n_envs:
        return {}
    return {"buffer_size": int(saved_size) // int(saved_envs) * n_envs}


class CallbackLocals(dict):
    """``learn()``'s locals as callbacks read them (``self.locals``, which ``update_locals`` fills with the collection
    loop's at each step). A key that PPO's ``collect_rollouts`` has and this one does not raises a ``KeyError`` that
    says why and what to use: a callback written for PPO learns where it stands."""

    NOT_COLLECTED = {
        "values": "OffPolicyPPO computes no value at collection (values and targets are computed at each update, over "
        "the replay); V of an observation: self.model.policy.predict_values(obs_as_tensor(obs, self.model.device))",
        "terminal_value": "OffPolicyPPO folds no gamma * V(terminal_obs) into the rewards: it stores a truncated "
        "step's terminal observation and bootstraps from it at the update",
        "obs_tensor": "the fast route for an MlpPolicy builds none; the observations acted on are the model's "
        "_last_obs before the step (self.locals['new_obs'] after it)",
        "done": "PPO's loop variable over the envs; the step's flags are self.locals['dones']",
    }

    def __missing__(self, key: Any) -> Any:
        if key in self.NOT_COLLECTED:
            raise KeyError(f"{key!r} is not in OffPolicyPPO's locals: {self.NOT_COLLECTED[key]}")
        raise KeyError(key)


#: Arguments that numpy scalars may give (they pass the checks, as PPO takes them), kept as Python numbers: torch's
#: ``split`` rejects a numpy batch size.
INT_ARGUMENTS = ("n_steps", "batch_size", "n_epochs", "segment_length", "buffer_size")
FLOAT_ARGUMENTS = (
    "gamma",
    "gae_lambda",
    "ent_coef",
    "vf_coef",
    "max_grad_norm",
    "target_kl",
    "rho_bar",
    "c_bar",
    "weight_cap",
    "min_rollout_ess",
    "learning_rate",
    "clip_range",
    "clip_range_vf",
)


class OffPolicyPPO(AdaptiveStepSizeMixin, LogStdBoundMixin, OnPolicyAlgorithm):
    """
    Off-Policy Proximal Policy Optimization (Off-Policy PPO).

    PPO that reuses old data: a replay memory keeps each transition with ``log mu(a|s)`` of the
    policy that collected it; every update draws contiguous segments from it, recomputes
    ``log pi_old`` and values with the current networks, corrects the value targets with
    V-trace, and maximises the clipped surrogate of Eq. (12), whose bounds are PPO's scaled by
    ``w = pi_old/mu``. Computed as ``w * PPO-clip(pi/pi_old)`` (identical, and never forms a
    huge ``pi/mu``).

    When it is SB3's PPO (with the same arguments, to float rounding; ``tests/test_ppo_equivalence.py``): with one
    env (with ``n_envs`` > 1 the update lays the data out time-major where PPO's ``RolloutBuffer`` is env-major, so
    the same permutation makes other minibatches: updates alike in distribution, not in numbers), a
    replay of one rollout (``buffer_size=n_steps * n_envs``, so ``w = 1`` in every update), an update that takes
    that rollout whole (``sampling`` ``"all"``, ``"stratified"``, or ``"uniform"`` with ``segment_length=n_steps``;
    not ``"newest_plus_uniform"``), GAE's advantage, and the mechanisms PPO lacks off (``lr_adaptation=None``,
    ``log_std_change_limit=None``, ``weight_cap`` ``None`` or >= 1, ``rho_bar`` and ``c_bar`` >= 1). GAE's advantage
    is ``advantage="gae"``, or the default ``advantage="paper"`` at ``gae_lambda=1`` only: on-policy the paper's
    ``A_t = delta_t + gamma * (v_{t+1} - V(s_{t+1}))`` and GAE(lambda)'s ``delta_t + gamma * lambda * (v_{t+1} -
    V(s_{t+1}))`` differ unless ``lambda = 1``. Truncations inside a rollout keep the identity; under VecNormalize it
    holds while the statistics are fixed (updating ones normalise the replay at the update, PPO's data at collection).
    The defaults are none of this (a 3-rollout replay, ``"tv"``, and
    ``n_steps``, ``batch_size``, ``clip_range`` other than PPO's).

    Paper: Meng, Zheng, Pan, Yin, "Off-Policy Proximal Policy Optimization", AAAI 2023 (Algorithm 1, Eq. 12)
    Code: this package; SB3's PPO (https://github.com/DLR-RM/stable-baselines3) for the shared parts.

    :param policy: The policy model to use (MlpPolicy, CnnPolicy, MultiInputPolicy, ...)
    :param env: The environment to learn from (if registered in Gym, can be str)
    :param learning_rate: The learning rate ``alpha``, it can be a function of the current
        progress remaining (from 1 to 0)
    :param n_steps: ``K``: steps collected per env per update (rollout length; default 512, GePPO's smaller
        rollouts; the paper's is 1024, PPO's 2048)
    :param batch_size: ``M``: minibatch size (default 48; the paper's 32, PPO's 64)
    :param n_epochs: ``N``: epochs over the update's data
    :param gamma: Discount factor ``gamma``
    :param gae_lambda: Trace-decay ``lambda`` of V-trace (``c_t = lambda * min(c_bar, pi_old/mu)``);
        on-policy data with ``rho_bar = c_bar = 1`` makes V-trace GAE(lambda), hence PPO's name.
    :param clip_range: ``epsilon`` of Eq. (12), a number or a schedule of the progress remaining. The default 0.1 is
        PPO's 0.2 scaled by GePPO's ``2 / (R + 1)`` for the default replay of ``R = 3`` rollouts, so that the total
        policy change per sample matches PPO's; scale it with the replay if you change ``buffer_size``.
    :param clip_range_vf: Clipping of the value function around its values at the start of the
        update, as in PPO (``None``: no clipping). Depends on the reward scaling.
    :param normalize_advantage: Normalise the advantages per minibatch, as PPO does
    :param advantage_normalization: How ``normalize_advantage`` centres them: ``"unweighted"``
        (SB3 PPO's plain minibatch mean) or ``"weighted"`` (the mean weighted by ``w = pi_old/mu``,
        so that ``sum w A`` over the minibatch is zero, as ``sum A`` is in PPO;
        :func:`sb3_offppo.objective.normalize_advantages`). The two agree on on-policy data.
    :param ent_coef: Entropy coefficient for the loss calculation
    :param vf_coef: Value function coefficient for the loss calculation
    :param max_grad_norm: The maximum value for the gradient clipping
    :param use_sde: Whether to use generalized State Dependent Exploration (gSDE)
    :param sde_sample_freq: Sample a new noise matrix every n steps when using gSDE
        (-1: only at the beginning of the rollout)
    :param target_kl: Stop the update's epochs early once the approximate KL between
        ``pi_old`` and ``pi`` exceeds ``1.5 * target_kl``, as PPO does (``None``: no limit)
    :param lr_adaptation: Step-size control from each update's measured policy change
        (:mod:`sb3_offppo.step_size`): ``"kl"`` (rl_games/rsl_rl's rule on the exact ``KL(pi_old || pi_new)``:
        the rate is divided by ``lr_adaptation_factor`` above ``2 * lr_target`` and multiplied below
        ``lr_target / 2``), ``"tv"`` (GePPO's rule on ``TV = 0.5 * mean(w * |pi/pi_old - 1|)``, with the untruncated
        ``w = pi_old/mu`` whatever ``weight_cap``: divided above ``lr_target``, multiplied below ``lr_target / 2``;
        the default), or ``None`` (the schedule as given). Unlike
        ``target_kl`` it keeps every epoch. The current multiplier is logged as ``train/lr_scale`` and saved.
        With ``lr_adaptation_scope="all"`` it scales SB3's one rate for the policy and the value function.
    :param lr_target: The measure's target (``None``: 0.01 for ``"kl"``, ``clip_range / 2`` for ``"tv"``)
    :param lr_adaptation_factor: The rule's factor (> 1; ``None``: 1.5 for ``"kl"``, 1.03 for ``"tv"``)
    :param lr_bounds: ``(low, high)`` bounds of the adapted learning rate (rl_games': 1e-6, 1e-2). The rate is
        clamped to them where it is used; the multiplier stops where the rate meets them, and a schedule that falls
        below ``low`` holds the rate there without lifting the multiplier, so a continued ``learn()`` starts from
        what the rule reached (a model saved by 0.4.0 whose rate sat at ``low`` loads with ``lr_scale`` at most 1,
        the schedule's own rate: :mod:`sb3_offppo.step_size`)
    :param lr_adaptation_scope: Which parameters the rule's rate applies to: ``"all"`` (SB3's one optimizer rate
        for the policy and the value function, as rl_games and rsl_rl) or ``"policy"`` (GePPO's: the value
        function's parameters get a parameter group of their own that follows the learning-rate schedule
        unscaled, logged as ``train/value_learning_rate``; GePPO's critic has a fixed 3e-4). SB3's ``PPO.load``
        cannot read a model saved with ``"policy"`` (two optimiser groups): load it with ``OffPolicyPPO.load`` and
        copy ``model.policy.state_dict()`` into a PPO's ``policy``
    :param log_std_change_limit: Bound on the change of the Gaussian policy's ``log_std`` parameter per update
        (:mod:`sb3_offppo.std_bound`): after every optimiser step it is projected into ``log_std_old +- limit``, so
        the std changes by at most ``exp(limit)`` per update (``None``: no bound). Box actions only.
    :param log_std_samples: Which samples the Gaussian policy's state-independent ``log_std`` learns from: ``"all"``
        (every sample of the update, as the mean) or ``"newest"`` (only the update's newest rollout, on which
        ``w = 1``: its gradient is the mean over those samples, PPO's estimate on the same fresh data, while the
        mean and the value function learn from the whole replay). Under reuse the std narrows with the age of the
        data (grids ``narrowing_cause``, ``narrowing_age``, ``zoo_confirm``); ``"newest"`` tests that. Needs the
        written-out route of a diagonal-Gaussian ``MlpPolicy`` (:mod:`sb3_offppo.fast_policy`).
    :param min_rollout_ess: ESS-aware staleness: an update leaves out every stored rollout whose normalised
        effective sample size of ``w = pi_old/mu`` (:func:`sb3_offppo.objective.effective_sample_size`) is below
        this level (in ``(0, 1]``; ``None``: FIFO position alone decides). The newest rollout (``w = 1``) is never
        left out. Logged: ``train/stale_fraction`` (samples left out) and ``train/min_rollout_ess``.
    :param buffer_size: Capacity ``|R|`` of the replay memory in transitions summed over envs
        (SB3's convention for replay buffers); at least one rollout, ``n_steps * n_envs``.
        ``None``: 3 rollouts, ``3 * n_steps * n_envs`` (2 before 0.4; a model saved then keeps its 2).
    :param sampling: Which data ``T_{0:K}`` an update uses: ``"all"`` (the default since 0.4: everything stored,
        as GePPO does, so each transition is in ``R`` updates at up to ``R`` times PPO's gradient steps per update),
        ``"stratified"`` (the default in 0.2 and 0.3: ``K = n_steps * n_envs`` samples, as Algorithm 1 has it,
        drawn so that every stored transition is used in exactly one update:
        each rollout is cut into blocks of ``segment_length``, and a random order drawn once per rollout
        assigns each block the age at which it is used; every update takes about ``K / R`` samples of each of
        the ``R`` stored rollouts; a rollout that a callback stopped is completed by the next collection, which
        then takes only the steps it lacks, so that this holds across the stop too), ``"uniform"``
        (``n_steps / segment_length`` segments per env at uniform
        positions in the replay, ``K`` samples: each transition is used once in expectation, but about 17%
        of them never, in a 2-rollout replay; the default of 0.1 and main.yml's pin), or
        ``"newest_plus_uniform"`` (the newest rollout plus as many uniformly drawn steps: ``2K``). ``"all"``
        alone, at the paper's settings, diverged (KL per update growing to NaN); with the default clip range,
        rollout length and step-size rule it did not in 25 runs of 1M steps (docs, algorithm page, "Defaults").
    :param segment_length: Length of the V-trace segments for ``"stratified"``, ``"uniform"`` and
        ``"newest_plus_uniform"`` (``None``: ``n_steps / R`` for ``"stratified"``, or the largest divisor of ``n_steps``
        below it, and ``n_steps`` otherwise); must divide ``n_steps``. ``"all"`` traces each env's whole column.
    :param rho_bar: ``rho_bar``, truncation of ``rho_t = min(rho_bar, pi_old/mu)`` (paper: 1)
    :param c_bar: ``c_bar``, truncation of ``c_t = lambda * min(c_bar, pi_old/mu)`` (paper: 1)
    :param weight_cap: Optional ``w_bar``: the surrogate uses ``min(w, w_bar)`` (``None``: the
        paper's untruncated ``w``)
    :param advantage: ``"paper"``: ``A_j = r_j + gamma * v_{j+1} - V(s_j)`` (Algorithm 1);
        ``"gae"``: ``A_j = v_j - V(s_j)`` (GAE(lambda) on-policy)
    :param stats_window_size: Window size for the rollout logging, specifying the number of episodes to average
        the reported success rate, mean episode length, and mean reward over
    :param tensorboard_log: the log location for tensorboard (if None, no logging)
    :param policy_kwargs: additional arguments to be passed to the policy on creation
    :param verbose: Verbosity level: 0 for no output, 1 for info messages (such as device or wrappers used), 2 for
        debug messages
    :param seed: Seed for the pseudo random generators
    :param device: Device (cpu, cuda, ...) on which the code should be run.
        Setting it to auto, the code will be run on the GPU if possible.
    :param rollout_buffer_class: PPO's argument, accepted only as ``None``: the data lives in the replay
        (``buffer_size``, ``sampling``), ``BehaviourReplayBuffer``, which keeps what V-trace needs
    :param rollout_buffer_kwargs: likewise ``None`` only
    :param _init_setup_model: Whether or not to build the network at the creation of the instance
    """

    policy_aliases: ClassVar[dict[str, type[BasePolicy]]] = {
        "MlpPolicy": ActorCriticPolicy,
        "CnnPolicy": ActorCriticCnnPolicy,
        "MultiInputPolicy": MultiInputActorCriticPolicy,
    }
    replay_buffer: BehaviourReplayBuffer
    # The bit-identical fast route through SB3's MlpPolicy (sb3_offppo/fast_policy.py) where it applies;
    # False runs SB3's policy methods everywhere (the tests compare the two).
    use_fast_policy: bool = True
    # Opt-in: a Gaussian MlpPolicy's gradient step (MlpPolicyKernels.losses_and_gradients) through
    # torch.compile. About 1.2 times as fast per step (0.34 against 0.40 ms on an AMD EPYC; docs, algorithm page),
    # after a compile of ~20 s per minibatch shape;
    # losses and gradients then equal the eager step's to rounding, no longer bit for bit. Saved with the model
    # (a loaded model compiles again); the compiled function is not.
    compile_gradient_step: bool = False
    # Whether the warning of _original_observations_env was given (once per model).
    _warned_stale_normalization: bool = False

    def __init__(
        self,
        policy: str | type[ActorCriticPolicy],
        env: GymEnv | str,
        learning_rate: float | Schedule = 3e-4,
        n_steps: int = 512,
        batch_size: int = 48,
        n_epochs: int = 10,
        gamma: float = 0.99,
        gae_lambda: float = 0.95,
        clip_range: float | Schedule = 0.1,
        clip_range_vf: float | Schedule | None = None,
        normalize_advantage: bool = True,
        advantage_normalization: str = "unweighted",
        ent_coef: float = 0.0,
        vf_coef: float = 0.5,
        max_grad_norm: float = 0.5,
        use_sde: bool = False,
        sde_sample_freq: int = -1,
        rollout_buffer_class: type | None = None,
        rollout_buffer_kwargs: dict[str, Any] | None = None,
        target_kl: float | None = None,
        lr_adaptation: str | None = "tv",
        lr_target: float | None = None,
        lr_adaptation_factor: float | None = None,
        lr_bounds: tuple[float, float] = (1e-6, 1e-2),
        lr_adaptation_scope: str = "all",
        log_std_change_limit: float | None = None,
        log_std_samples: str = "all",
        min_rollout_ess: float | None = None,
        buffer_size: int | None = None,
        sampling: str = "all",
        segment_length: int | None = None,
        rho_bar: float = 1.0,
        c_bar: float = 1.0,
        weight_cap: float | None = None,
        advantage: str = "paper",
        stats_window_size: int = 100,
        tensorboard_log: str | None = None,
        policy_kwargs: dict[str, Any] | None = None,
        verbose: int = 0,
        seed: int | None = None,
        device: th.device | str = "auto",
        _init_setup_model: bool = True,
    ):
        for name, value in (("rollout_buffer_class", rollout_buffer_class), ("rollout_buffer_kwargs", rollout_buffer_kwargs)):
            if value is not None:
                raise ValueError(
                    f"{name} is PPO's; OffPolicyPPO keeps its data in its own replay (BehaviourReplayBuffer, with the "
                    f"behaviour log-probabilities V-trace needs): size it with buffer_size and choose what an update "
                    f"uses with sampling, got {name}={value!r}"
                )
        super().__init__(
            policy,
            env,
            learning_rate=learning_rate,
            n_steps=n_steps,
            gamma=gamma,
            gae_lambda=gae_lambda,
            ent_coef=ent_coef,
            vf_coef=vf_coef,
            max_grad_norm=max_grad_norm,
            use_sde=use_sde,
            sde_sample_freq=sde_sample_freq,
            stats_window_size=stats_window_size,
            tensorboard_log=tensorboard_log,
            policy_kwargs=policy_kwargs,
            verbose=verbose,
            device=device,
            seed=seed,
            _init_setup_model=False,
            # Spaces are checked below with a ValueError instead of SB3's assertion.
            supported_action_spaces=None,
        )
        self.batch_size = batch_size
        self.n_epochs = n_epochs
        self.clip_range = clip_range
        self.clip_range_vf = clip_range_vf
        self.normalize_advantage = normalize_advantage
        self.advantage_normalization = advantage_normalization
        self.target_kl = target_kl
        self._init_step_size(lr_adaptation, lr_target, lr_adaptation_factor, lr_bounds, lr_adaptation_scope)
        self._init_log_std_bound(log_std_change_limit)
        self.log_std_samples = log_std_samples
        self.min_rollout_ess = min_rollout_ess
        self.buffer_size = buffer_size
        # What buffer_size=None means, saved with the model: a file from before 0.4 loads its 2 (LEGACY_VALUES).
        self._default_replay_rollouts = DEFAULT_REPLAY_ROLLOUTS
        self.sampling = sampling
        self.segment_length = segment_length
        self.rho_bar = rho_bar
        self.c_bar = c_bar
        self.weight_cap = weight_cap
        self.advantage = advantage
        # Rollouts collected so far: the "time" of the replay, for the data-age diagnostic.
        self._n_rollouts = 0
        # The id of the rollout being collected, until its collection returns (collect_rollouts); None otherwise.
        self._stopped_rollout: int | None = None
        # Whether the newest rollout's first observations start an episode (rollout_buffer.episode_starts).
        self._rollout_episode_starts: np.ndarray | None = None
        # Diagnostics of the last update (also logged as train/<key>).
        self.last_update_stats: dict[str, float] = {}
        self._validate_arguments(loading=False)

        if _init_setup_model:
            self._setup_model()

    # ------------------------------------------------------------------ validation
    def _validate_arguments(self, loading: bool = True) -> None:
        """Check every argument that needs no env; raise ``ValueError`` naming it and its range.

        :param loading: run by ``_setup_model``, which SB3's ``load`` calls after it has set the file's values and
            its keyword arguments: then a ``learning_rate`` of 0 is taken, which rl-zoo3's ``enjoy.py`` gives (in
            ``custom_objects``) to a model it loads to run, not to train. A new model needs a rate > 0.
        """
        _check_int("n_steps", self.n_steps, 1)
        _check_int("batch_size", self.batch_size, 1)
        _check_int("n_epochs", self.n_epochs, 1)
        _check_float("learning_rate", self.learning_rate, 0.0, np.inf, low_open=not loading)
        _check_float("gamma", self.gamma, 0.0, 1.0)
        _check_float("gae_lambda", self.gae_lambda, 0.0, 1.0)
        _check_float("clip_range", self.clip_range, 0.0, np.inf, low_open=True)
        if self.clip_range_vf is not None:
            _check_float("clip_range_vf", self.clip_range_vf, 0.0, np.inf, low_open=True)
        _check_float("ent_coef", self.ent_coef, 0.0, np.inf)
        _check_float("vf_coef", self.vf_coef, 0.0, np.inf)
        _check_float("max_grad_norm", self.max_grad_norm, 0.0, np.inf, low_open=True, finite=False)
        if self.target_kl is not None:
            _check_float("target_kl", self.target_kl, 0.0, np.inf, low_open=True, finite=False)
        _check_float("rho_bar", self.rho_bar, 0.0, np.inf, low_open=True, finite=False)
        _check_float("c_bar", self.c_bar, 0.0, np.inf, low_open=True, finite=False)
        if self.weight_cap is not None:
            _check_float("weight_cap", self.weight_cap, 0.0, np.inf, low_open=True, finite=False)
        if self.sampling not in SAMPLING_MODES:
            raise ValueError(f"sampling must be one of {SAMPLING_MODES}, got {self.sampling!r}")
        if self.log_std_samples not in LOG_STD_SAMPLES:
            raise ValueError(f"log_std_samples must be one of {LOG_STD_SAMPLES}, got {self.log_std_samples!r}")
        if self.advantage not in ADVANTAGE_MODES:
            raise ValueError(f"advantage must be one of {ADVANTAGE_MODES}, got {self.advantage!r}")
        if self.advantage_normalization not in ADVANTAGE_NORMALIZATIONS:
            raise ValueError(
                f"advantage_normalization must be one of {ADVANTAGE_NORMALIZATIONS}, got {self.advantage_normalization!r}"
            )
        if self.segment_length is not None:
            _check_int("segment_length", self.segment_length, 1)
            if self.n_steps % self.segment_length != 0:
                raise ValueError(
                    f"segment_length must divide n_steps={self.n_steps} (so an update uses K = n_steps * n_envs samples), "
                    f"got {self.segment_length}"
                )
        if self.normalize_advantage and self.batch_size < 2:
            raise ValueError("batch_size must be >= 2 with normalize_advantage=True (the std of one advantage is 0)")
        if self.buffer_size is not None:
            _check_int("buffer_size", self.buffer_size, 1)
        if self.min_rollout_ess is not None:
            _check_float("min_rollout_ess", self.min_rollout_ess, 0.0, 1.0, low_open=True)
        for name in INT_ARGUMENTS:
            if isinstance(getattr(self, name), np.integer):
                setattr(self, name, int(getattr(self, name)))
        for name in FLOAT_ARGUMENTS:
            if isinstance(getattr(self, name), (np.integer, np.floating)) and not isinstance(getattr(self, name), float):
                setattr(self, name, float(getattr(self, name)))

    def _validate_env_arguments(self) -> None:
        """Checks that need the spaces and the number of envs (run when the model is built)."""
        supported_actions = (spaces.Box, spaces.Discrete, spaces.MultiDiscrete, spaces.MultiBinary)
        if not isinstance(self.action_space, supported_actions):
            raise ValueError(
                f"action space {self.action_space} is not supported; OffPolicyPPO supports "
                f"{', '.join(s.__name__ for s in supported_actions)}"
            )
        supported_obs = (spaces.Box, spaces.Discrete, spaces.MultiDiscrete, spaces.MultiBinary)
        if isinstance(self.observation_space, spaces.Dict):
            for key, subspace in self.observation_space.spaces.items():
                if not isinstance(subspace, supported_obs):
                    raise ValueError(
                        f"observation space {key!r} of the Dict ({subspace}) is not supported (nested spaces are not)"
                    )
        elif not isinstance(self.observation_space, supported_obs):
            raise ValueError(f"observation space {self.observation_space} is not supported")
        rollout = self.n_steps * self.n_envs
        if self.normalize_advantage and rollout < 2:
            raise ValueError(f"n_steps * n_envs must be >= 2 with normalize_advantage=True, got {rollout}")
        # With sampling="all" an update takes everything stored, up to the replay's capacity: a minibatch may be
        # larger than one rollout (a PPO entry's batch_size times M, from_ppo_hyperparams), and the first updates,
        # with less stored, take their data in one minibatch, as PPO does when batch_size exceeds its rollout.
        capacity = self.buffer_size if self.buffer_size is not None else self._default_replay_rollouts * rollout
        self._check_replay_capacity(capacity, "buffer_size")

    def _check_replay_capacity(self, capacity: int, name: str) -> None:
        """Raise ``ValueError`` unless a replay of ``capacity`` transitions (``name``: ``buffer_size``, or a loaded
        replay's) holds one rollout and, with ``sampling="all"``, one minibatch."""
        rollout = self.n_steps * self.n_envs
        if capacity < rollout:
            raise ValueError(f"{name} must be >= one rollout, n_steps * n_envs = {rollout} transitions, got {capacity}")
        update_samples = capacity if self.sampling == "all" else rollout
        if self.batch_size > update_samples:
            one_update = "the samples of one update, n_steps * n_envs"
            what = f"the replay's capacity, {name}" if self.sampling == "all" else one_update
            raise ValueError(f"batch_size must be <= {what} = {update_samples}, got {self.batch_size}")

    # ------------------------------------------------------------------ model
    def _setup_model(self) -> None:
        # SB3 2.9.2 OnPolicyAlgorithm._setup_model, with the replay memory instead of a RolloutBuffer.
        # Checked again here, not only in __init__: SB3's load sets its keyword arguments after __init__.
        self._validate_arguments()
        self._validate_env_arguments()
        self._setup_lr_schedule()
        self.set_random_seed(self.seed)
        self.replay_buffer = self._make_replay_buffer()
        self.policy_kwargs = with_fused_adam(self.policy_kwargs, self.device)
        self.policy = self.policy_class(  # type: ignore[assignment]
            self.observation_space, self.action_space, self.lr_schedule, use_sde=self.use_sde, **self.policy_kwargs
        )
        self.policy = self.policy.to(self.device)
        self._setup_step_size()
        self._check_log_std_bound()
        self._check_log_std_samples()
        self._maybe_recommend_cpu()
        # Schedules for policy/value clipping, as in PPO._setup_model.
        self.clip_range = FloatSchedule(self.clip_range)
        if self.clip_range_vf is not None:
            self.clip_range_vf = FloatSchedule(self.clip_range_vf)

    def _check_log_std_samples(self) -> None:
        """``log_std_samples="newest"`` is written into the Gaussian backward of sb3_offppo/fast_policy.py only:
        raise ``ValueError`` at setup where the model would not take that route."""
        if self.log_std_samples == "all":
            return
        kernels = self._fast_policy()
        if kernels is None or not kernels.gaussian:
            raise ValueError(
                f"log_std_samples={self.log_std_samples!r} needs a diagonal-Gaussian MlpPolicy on Box actions "
                f"without gSDE, on the fast route (use_fast_policy=True); {type(self.policy).__name__} with "
                f"{type(self.policy.action_dist).__name__} does not take it: use log_std_samples='all'"
            )

    def _make_replay_buffer(self) -> BehaviourReplayBuffer:
        rollouts = self._default_replay_rollouts
        capacity = self.buffer_size if self.buffer_size is not None else rollouts * self.n_steps * self.n_envs
        return BehaviourReplayBuffer(
            capacity, self.observation_space, self.action_space, device=self.device, n_envs=self.n_envs
        )

    # OnPolicyAlgorithm declares a writeable RolloutBuffer attribute; here it is a read-only view of another type.
    @property
    def rollout_buffer(self) -> NewestRollout:  # type: ignore[override]
        """The newest rollout in the fields of SB3's ``RolloutBuffer`` (observations, actions, rewards, log_probs,
        episode_starts), for code written for PPO, such as a callback that reads ``model.rollout_buffer`` in
        ``_on_rollout_end``: a read-only view of the replay (:class:`~sb3_offppo.buffers.NewestRollout`, which says
        where it differs from PPO's). It has no values, returns or advantages (computed at each update, over the
        replay: reading them raises ``AttributeError`` saying so). The replay itself is ``replay_buffer``."""
        return NewestRollout(self.replay_buffer, self._n_rollouts - 1, self.n_steps, self._rollout_episode_starts)

    def _replay_rollouts(self) -> int:
        """Whole rollouts the replay holds (a loaded replay may differ from the configured ``buffer_size``)."""
        return max(self.replay_buffer.capacity // self.n_steps, 1)

    @property
    def replay_segment_length(self) -> int:
        """The V-trace segment length: ``segment_length``, else ``n_steps / replay rollouts`` for ``"stratified"``
        (one block of each rollout per update) and ``n_steps`` for the other modes."""
        if self.segment_length is not None:
            return self.segment_length
        if self.sampling == "stratified":
            return stratified_segment_length(self.n_steps, self._replay_rollouts())
        return self.n_steps

    # ------------------------------------------------------------------ replay persistence
    def save_replay_buffer(self, path: str | pathlib.Path | io.BufferedIOBase) -> None:
        """Save the replay memory (pickle), as SB3's off-policy algorithms do."""
        save_to_pkl(path, self.replay_buffer, self.verbose)

    def load_replay_buffer(self, path: str | pathlib.Path | io.BufferedIOBase, truncate_last_traj: bool = True) -> None:
        """Load a replay saved by :meth:`save_replay_buffer`.

        The file is checked before anything is replaced: a corrupted or foreign file raises
        ``ValueError`` and leaves the current replay untouched. Where the env does not continue
        the stored stream, the next collection cuts it (see ``mark_stream_break``). A replay smaller
        than one rollout (or, with ``sampling="all"``, than ``batch_size``) raises ``ValueError``, as
        ``buffer_size`` does. Its rollouts are renumbered so that its newest is the model's last one
        (``data_age`` counts from there); a replay saved together with its model keeps its numbers.

        :param path: file or stream written by :meth:`save_replay_buffer`
        :param truncate_last_traj: ignored; SB3's ``OffPolicyAlgorithm`` signature (which the RL
            Zoo calls), where it concerns HER's episodes only
        """
        try:
            loaded = load_from_pkl(path, self.verbose)
        except FileNotFoundError:
            raise  # as SB3's load_replay_buffer
        except Exception as error:
            raise ValueError(f"could not read a replay buffer from {path!r}: {error}") from error
        if not isinstance(loaded, BehaviourReplayBuffer):
            raise ValueError(f"{path!r} holds a {type(loaded).__name__}, not a BehaviourReplayBuffer saved by OffPolicyPPO")
        self.replay_buffer.check_compatible(loaded)
        self._check_replay_capacity(loaded.capacity * loaded.n_envs, "the loaded replay's capacity")
        # Its rollouts count from the model's: a replay saved at another point than the model (a best_model with
        # the latest replay) or by another model (a warm start) would otherwise give data ages below 0 or that
        # no rollout of this model had. Renumbered so that its newest is the model's last rollout; a replay saved
        # with its model (a checkpoint) already is, and keeps its ids.
        loaded.renumber_rollouts(self._n_rollouts - 1)
        loaded.device = self.device
        self.replay_buffer = loaded

    @classmethod
    def load(
        cls: type[SelfOffPolicyPPO],
        path: str | pathlib.Path | io.BufferedIOBase,
        env: GymEnv | None = None,
        device: th.device | str = "auto",
        custom_objects: dict[str, Any] | None = None,
        print_system_info: bool = False,
        force_reset: bool = True,
        **kwargs: Any,
    ) -> SelfOffPolicyPPO:
        """SB3's ``load``, after checking that ``path`` holds an OffPolicyPPO model.

        A PPO (or SAC, ...) file would otherwise load with this class's default replay settings,
        or fail deep inside with a message about something else; a damaged file raises
        ``ValueError`` too. Arguments are SB3's ``BaseAlgorithm.load``'s; ``kwargs`` are checked as
        the constructor checks them. With an ``env`` of another number of envs than the model's
        (as PPO's ``load`` allows), a saved ``buffer_size`` is rescaled to keep the replay's steps
        per env, so it holds as many rollouts as before; a ``buffer_size`` in ``kwargs`` is kept.
        """
        start = path.tell() if isinstance(path, io.BufferedIOBase) else None
        try:
            data, _, _ = load_from_zip_file(path, custom_objects=custom_objects, device="cpu")
        except FileNotFoundError:
            raise  # as SB3's load: code that catches it to start a new model keeps working
        except Exception as error:
            raise ValueError(f"could not read an OffPolicyPPO model from {path!r}: {error}") from error
        missing = [key for key in ("sampling", "rho_bar", "advantage", "_n_rollouts") if key not in (data or {})]
        if missing:
            raise ValueError(
                f"{path!r} was not saved by OffPolicyPPO (it has no {', '.join(missing)}). To start OffPolicyPPO from "
                "a PPO model's weights, build one with the same policy and spaces and call "
                "model.set_parameters(path)"
            )
        if isinstance(path, io.BufferedIOBase) and start is not None:
            path.seek(start)
        # SB3 builds the model with this class's defaults and overrides them with the file's data; a key
        # the file lacks would silently take today's default, not the value the model was trained with.
        legacy = {key: value for key, value in LEGACY_VALUES.items() if key not in (data or {}) and key not in kwargs}
        assert data is not None  # the check above raised otherwise
        if env is not None:
            # Wrapped as SB3's load wraps it (which then leaves it as it is), to know its number of envs.
            env = cls._wrap_env(env, data["verbose"])
            kwargs = {**_buffer_size_for_envs(data, env.num_envs), **kwargs}
        return super().load(
            path,
            env=env,
            device=device,
            custom_objects=custom_objects,
            print_system_info=print_system_info,
            force_reset=force_reset,
            **legacy,
            **kwargs,
        )

    def _excluded_save_params(self) -> list[str]:
        # The replay is saved separately (save_replay_buffer), as in SB3's off-policy algorithms.
        return [*super()._excluded_save_params(), "last_update_stats", "_kernels", *self._log_std_bound_excluded()]

    def _fast_policy(self) -> MlpPolicyKernels | None:
        """The bit-identical fast route through an ``MlpPolicy`` (sb3_offppo/fast_policy.py), or ``None`` where
        the policy is not exactly SB3's MlpPolicy (then SB3's own methods run)."""
        if not self.use_fast_policy:
            return None
        kernels = getattr(self, "_kernels", None)
        if kernels is None or kernels.policy is not self.policy:
            kernels = self._kernels = MlpPolicyKernels.for_policy(self.policy)
        return kernels if kernels is not None and kernels.usable() else None

    # ------------------------------------------------------------------ collection
    def collect_rollouts(
        self,
        env: VecEnv,
        callback: BaseCallback,
        rollout_buffer: RolloutBuffer | BehaviourReplayBuffer,
        n_rollout_steps: int,
    ) -> bool:
        """Collect ``n_rollout_steps`` steps per env with the current policy (the behaviour policy
        ``mu`` of these steps) into the replay memory (Algorithm 1, "Collect data").

        Follows SB3 2.9.2 ``OnPolicyAlgorithm.collect_rollouts``. What differs:
        - only the actor runs (no value is needed at collection: values are recomputed at update);
        - stored: the unclipped action, ``log mu``, terminated and truncated separately, the
          terminal observation of truncated steps, and under VecNormalize the original rewards and, where no
          wrapper above it changes the observation space (``_original_observations_env``), the original
          observations (terminal ones too: ``terminal_observation.py``); no ``gamma * V(terminal_obs)``
          is folded into rewards;
        - the step is stored before ``callback.on_step()``, so a callback that stops training
          leaves a replay consistent with the env; with ``sampling="stratified"`` the next call completes
          the stopped rollout (``_stopped_rollout_steps``) instead of starting a new one;
        - non-finite observations or rewards raise ``ValueError``.
        """
        if not isinstance(rollout_buffer, BehaviourReplayBuffer):
            raise TypeError("OffPolicyPPO collects into its BehaviourReplayBuffer")
        assert self._last_obs is not None, "No previous observation was provided"
        # Switch to eval mode (this affects batch norm / dropout)
        self.policy.set_training_mode(False)

        vec_normalize = self.get_vec_normalize_env()
        # Its original observations, where the replay keeps them (normalised at each update); None otherwise.
        original_obs_env = self._original_observations_env()
        if original_obs_env is not None:
            # VecNormalize clips the terminal observations it passes on: keep the original ones (terminal_observation.py).
            keep_original_terminal_observations(original_obs_env)
        last_original_obs = original_obs_env.get_original_obs() if original_obs_env is not None else self._last_obs
        # The env may have been reset or replaced since the replay's newest step: cut the stream there.
        rollout_buffer.mark_stream_break(last_original_obs)  # type: ignore[arg-type]
        # A rollout that a callback (or an exception) stopped is completed instead of followed by a new one, where
        # "stratified" needs every rollout whole (issue 41, item 3); then n_steps starts at the steps it holds.
        n_steps = self._stopped_rollout_steps(rollout_buffer)
        rollout_id = self._n_rollouts - 1 if n_steps > 0 else self._n_rollouts
        # Sample new weights for the state dependent exploration
        if self.use_sde:
            self.policy.reset_noise(env.num_envs)
        kernels = self._fast_policy()
        if kernels is not None:
            kernels.refresh()
        # A Gaussian MlpPolicy's log mu is computed for the whole rollout at once (the same numbers): the replay
        # holds NaN in the rollout's rows until then, and writes them before anything reads or pickles it.
        defer = kernels is not None and kernels.defers_log_probs()
        if defer:
            rollout_buffer.defer_log_probs(kernels.deferred)  # type: ignore[union-attr]

        callback.on_rollout_start()
        # Counted only after on_rollout_start, where a callback may save the model (the benchmark runner
        # checkpoints there): a model saved then resumes with this rollout's id, not the next one.
        if rollout_id == self._n_rollouts:
            self._n_rollouts += 1
            self._rollout_episode_starts = np.array(self._last_episode_starts, dtype=bool)
        # Until the rollout has all its steps: a stop or an exception below leaves it marked.
        self._stopped_rollout = rollout_id

        try:
            while n_steps < n_rollout_steps:
                if self.use_sde and self.sde_sample_freq > 0 and n_steps % self.sde_sample_freq == 0:
                    # Sample a new noise matrix
                    self.policy.reset_noise(env.num_envs)

                if kernels is not None:
                    actions, log_probs = kernels.act(self._last_obs, defer)  # type: ignore[arg-type]
                else:
                    with th.no_grad():
                        obs_tensor = obs_as_tensor(self._last_obs, self.device)  # type: ignore[arg-type]
                        distribution = self.policy.get_distribution(obs_tensor)
                        actions_tensor = distribution.get_actions()
                        log_probs = distribution.log_prob(actions_tensor).cpu().numpy()
                    actions = actions_tensor.cpu().numpy()

                # Rescale and perform action
                clipped_actions = actions
                if isinstance(self.action_space, spaces.Box):
                    # The env gets the action in its space's shape, as SB3's policy.forward gives it; the replay
                    # keeps the flat sample, the one log mu was taken of.
                    clipped_actions = actions.reshape(-1, *self.action_space.shape)
                    if self.policy.squash_output:
                        clipped_actions = self.policy.unscale_action(clipped_actions)
                    else:
                        # Clip to the bounds for the env only: the replay keeps the sampled action,
                        # whose log-probability log mu is the one stored.
                        # np.clip's values through two ufuncs, without its Python wrappers (about 10 us a step).
                        low, high = self.action_space.low, self.action_space.high
                        clipped_actions = np.minimum(np.maximum(clipped_actions, low), high)

                new_obs, rewards, dones, infos = env.step(clipped_actions)
                self.num_timesteps += env.num_envs

                new_original_obs: Any = original_obs_env.get_original_obs() if original_obs_env is not None else new_obs
                original_rewards = vec_normalize.get_original_reward() if vec_normalize is not None else rewards
                self._check_finite(new_original_obs, original_rewards)

                truncated = np.array(
                    [bool(done and info.get("TimeLimit.truncated", False)) for done, info in zip(dones, infos, strict=True)],
                    dtype=bool,
                )
                terminated = np.asarray(dones, dtype=bool) & ~truncated
                terminal_observations: list[Observation | None] = [None] * env.num_envs
                for idx in np.flatnonzero(truncated):
                    terminal_obs = infos[idx].get("terminal_observation")
                    if terminal_obs is None:
                        # No terminal observation to bootstrap from: treat as a termination.
                        truncated[idx], terminated[idx] = False, True
                        continue
                    if original_obs_env is not None:
                        terminal_obs = infos[idx][ORIGINAL_TERMINAL_OBSERVATION_KEY]
                    terminal_observations[idx] = terminal_obs

                rollout_buffer.add(
                    last_original_obs,  # type: ignore[arg-type]
                    actions,
                    original_rewards,
                    log_probs,
                    terminated,
                    truncated,
                    terminal_observations,
                    next_obs=new_original_obs,  # type: ignore[arg-type]
                    rollout_id=rollout_id,
                )
                self._last_obs = new_obs  # type: ignore[assignment]
                self._last_episode_starts = dones
                last_original_obs = new_original_obs

                # Give access to local variables
                callback.update_locals(locals())
                if not callback.on_step():
                    return False

                self._update_info_buffer(infos, dones)
                n_steps += 1
        finally:
            # However the loop ends (done, a callback's stop, an exception), every row gets its log mu.
            rollout_buffer.flush_log_probs()
        self._stopped_rollout = None

        # At the rollout's end a callback written for PPO reads self.locals["rollout_buffer"] as the rollout just
        # collected: the view model.rollout_buffer gives, not the whole replay (within the loop the local is the
        # replay, kept so as not to build a view every step).
        callback.update_locals({**locals(), "rollout_buffer": self.rollout_buffer})
        callback.on_rollout_end()
        return True

    def _stopped_rollout_steps(self, replay: BehaviourReplayBuffer) -> int:
        """The steps per env that the replay holds of the newest rollout, if a callback's stop or an exception ended
        its collection (``_stopped_rollout``, saved with the model; then no update has used it, even when it stopped
        at its last step) and ``sampling="stratified"`` draws from more than one rollout; else 0 (a new rollout).

        "stratified" reads each rollout as the ``n_steps`` rows counted back from the newest row: a rollout left
        short would shift every older one, so that an update uses some blocks twice and others never. Completed,
        the stopped rollout is one rollout again, collected in two parts (perhaps with a reset between, which
        ``mark_stream_break`` cuts), and every transition is still used in exactly one update. In a one-rollout
        replay nothing needs it: the next rollout overwrites the stopped one, which no update used, as PPO's next
        rollout replaces its rollout buffer."""
        stopped = self._stopped_rollout
        if stopped is None or stopped != self._n_rollouts - 1 or self.sampling != "stratified" or self._replay_rollouts() == 1:
            return 0
        return replay.newest_rollout_steps(stopped)

    def _check_finite(self, obs: Any, rewards: np.ndarray) -> None:
        if not np.isfinite(rewards).all():
            bad = np.flatnonzero(~np.isfinite(rewards))
            raise ValueError(
                f"env returned a non-finite reward {rewards[bad]} for env index {bad.tolist()} at step "
                f"{self.num_timesteps}; OffPolicyPPO does not train on NaN/Inf (VecCheckNan finds the source)"
            )
        values = obs.values() if isinstance(obs, dict) else [obs]
        for array in values:
            array = np.asarray(array)
            if array.dtype.kind == "f" and not np.isfinite(array).all():
                raise ValueError(
                    f"env returned a non-finite observation at step {self.num_timesteps}; "
                    "OffPolicyPPO does not train on NaN/Inf (VecCheckNan finds the source)"
                )

    # ------------------------------------------------------------------ update
    def _sample_update_data(self) -> ReplaySegments:
        """Draw the update's data ``T_{0:K}`` from the replay as ``[L, B]`` segments."""
        replay = self.replay_buffer
        if self.sampling == "all":
            length = replay.size()
            starts, env_indices = np.zeros(replay.n_envs, dtype=np.int64), np.arange(replay.n_envs)
        elif self.sampling == "stratified":
            length = self.replay_segment_length
            starts, env_indices = replay.segment_starts_stratified(length, self.n_steps, self._replay_rollouts())
        else:
            length = self.replay_segment_length
            n_per_env = self.n_steps // length
            starts, env_indices = replay.segment_starts_uniform(length, n_per_env)
            if self.sampling == "newest_plus_uniform":
                newest_starts, newest_envs = replay.segment_starts_newest(length, self.n_steps)
                starts = np.concatenate([newest_starts, starts])
                env_indices = np.concatenate([newest_envs, env_indices])
        return replay.sample_segments(
            starts,
            env_indices,
            length,
            current_rollout=self._n_rollouts - 1,
            env=self.get_vec_normalize_env(),
            normalize_observations=self._original_observations_env() is not None,
        )

    def _original_observations_env(self) -> VecNormalize | None:
        """The VecNormalize whose original observations the replay keeps, to normalise them at each update with the
        statistics of then; ``None`` where it keeps the observations the policy saw.

        The original observations are the model's only where no wrapper above VecNormalize changes the observation
        space. VecTransposeImage (which SB3 adds over a VecNormalize of images) and VecFrameStack (rl-zoo3 stacks
        over its VecNormalize) do: their originals are HWC or single frames, not what the policy acts on. There the
        replay keeps the policy's observations, normalised with the statistics of their collection, as PPO's rollout
        buffer does (rewards are still stored original and normalised at each update). SB3's off-policy algorithms
        store the originals whatever the order and fail on it (SB3 issues #693, #819)."""
        vec_normalize = self.get_vec_normalize_env()
        if vec_normalize is None or vec_normalize.observation_space == self.observation_space:
            return vec_normalize
        if vec_normalize.norm_obs and not self._warned_stale_normalization:
            warnings.warn(
                "VecNormalize sits below a wrapper that changes the observation space (VecFrameStack or "
                "VecTransposeImage): the replay keeps the observations as the policy saw them, normalised with the "
                "statistics of their collection time, not renormalised at each update. For the latter, wrap "
                "VecNormalize outermost: VecNormalize(VecFrameStack(venv, n)).",
                stacklevel=2,
            )
            self._warned_stale_normalization = True
        return None

    @staticmethod
    def _flatten_obs(obs: th.Tensor | TensorDict, leading: int) -> th.Tensor | TensorDict:
        """``[L, B, *shape] -> [L * B, *shape]``."""
        if isinstance(obs, dict):
            return {key: value.reshape(leading, *value.shape[2:]) for key, value in obs.items()}
        return obs.reshape(leading, *obs.shape[2:])

    def _split_obs(self, obs: th.Tensor | TensorDict) -> list[th.Tensor] | list[TensorDict]:
        """``obs`` (a tensor or dict of them) split into minibatches of ``batch_size`` along the first dim."""
        if isinstance(obs, dict):
            parts = {key: th.split(value, self.batch_size) for key, value in obs.items()}
            return [dict(zip(parts, values, strict=True)) for values in zip(*parts.values(), strict=True)]
        return list(th.split(obs, self.batch_size))

    @staticmethod
    def _index_obs(obs: th.Tensor | TensorDict, index: th.Tensor | slice) -> th.Tensor | TensorDict:
        if isinstance(obs, dict):
            return {key: value[index] for key, value in obs.items()}
        return obs[index]

    def _prepare_actions(self, actions: th.Tensor) -> th.Tensor:
        if isinstance(self.action_space, spaces.Discrete):
            # Convert discrete action from float to long, as PPO.train does
            return actions.long().flatten()
        return actions

    def train(self) -> None:
        """Update policy and value networks on data drawn from the replay (Algorithm 1, "Update networks")."""
        # Update optimizer learning rate
        self._update_learning_rate(self.policy.optimizer)
        clip_range: float = self.clip_range(self._current_progress_remaining)  # type: ignore[operator]
        clip_range_vf: float | None = None
        if self.clip_range_vf is not None:
            clip_range_vf = self.clip_range_vf(self._current_progress_remaining)  # type: ignore[operator]

        try:
            # Sample T_{0:K} from the replay memory R as contiguous [L, B] segments.
            data = self._sample_update_data()
            # No grad, current networks: log pi_old, values, V-trace targets, advantages, w. In eval mode, the
            # mode log mu was taken in (as SB3 PPO's old_log_prob): with dropout or BatchNorm, train mode would
            # make w != 1 on the newest data and move BatchNorm's statistics over the whole replay.
            self.policy.set_training_mode(False)
            batch = self._recompute_targets(data)
            batch, extra_stats = self._leave_out_stale_rollouts(batch)
            # Switch to train mode (this affects batch norm / dropout)
            self.policy.set_training_mode(True)
            # N epochs of minibatches of M on Eq. (12) and the value regression.
            self._begin_log_std_bound()
            losses, loss = self._gradient_steps(batch, clip_range, clip_range_vf)
            log_std_change = self._end_log_std_bound()
            if log_std_change is not None:
                extra_stats["log_std_change"] = log_std_change
        except ValueError as error:
            # NaN parameters surface mid-update as torch's "invalid values" of a distribution.
            if self._parameters_finite():
                raise
            raise self._diverged_error() from error
        # One host sync per update (not per minibatch): stop at the update that diverged.
        if not self._parameters_finite():
            raise self._diverged_error()
        self._log_update(batch, losses, loss, clip_range, clip_range_vf, extra_stats)
        stats = self.last_update_stats
        self._adapt_step_size(stats["kl_pi_old_pi_new"], stats["tv"], clip_range)

    def _parameters_finite(self) -> bool:
        return bool(th.stack([th.isfinite(param).all() for param in self.policy.parameters()]).all())

    def _diverged_error(self) -> TrainingDivergedError:
        keys = ("kl_pi_old_pi_new", "approx_kl", "ess", "weight_max", "value_loss")
        previous = ", ".join(f"{key}={self.last_update_stats[key]:.4g}" for key in keys if key in self.last_update_stats)
        return TrainingDivergedError(
            f"OffPolicyPPO diverged: the update after rollout {self._n_rollouts} (timestep {self.num_timesteps}) "
            "left non-finite network parameters. "
            f"Previous update: {previous or 'none'}. A large KL per update or a small ESS before this point means "
            "the updates moved too far from the behaviour data: try target_kl, weight_cap, a smaller replay "
            "(buffer_size), sampling='uniform', or a lower learning_rate."
        )

    def _recompute_targets(self, data: ReplaySegments) -> UpdateBatch:
        """Everything the gradient steps need, computed once with the networks as they are now
        (``pi_old``, ``V_w``) and no grad. Nothing from collection time is reused but ``log mu``."""
        length, n_segments = data.rewards.shape
        n_samples = length * n_segments
        observations = self._flatten_obs(data.observations, n_samples)
        actions = self._prepare_actions(data.actions.reshape(n_samples, -1))
        with th.no_grad():
            sb3_distribution = self.policy.get_distribution(observations)
            old_log_prob = sb3_distribution.log_prob(actions)
            # The torch object, not SB3's wrapper: the policy reuses the wrapper for pi_new.
            old_distribution = sb3_distribution.distribution
            # V(s_t), V of each segment's successor, V(terminal_obs) of truncated steps.
            values = self.policy.predict_values(observations).reshape(length, n_segments)
            bootstrap_values = self.policy.predict_values(data.bootstrap_observations).flatten()
            t_index, b_index = (th.as_tensor(index, device=self.device) for index in data.truncated_index)
            terminal_values = (
                self.policy.predict_values(data.terminal_observations).flatten() if len(t_index) > 0 else values.new_zeros(0)
            )
            next_values = successor_values(values, bootstrap_values, terminal_values, (t_index, b_index))

            behaviour_log_prob = data.behaviour_log_probs.reshape(n_samples)
            log_rhos = (old_log_prob - behaviour_log_prob).reshape(length, n_segments)
            # V-trace targets v_j and the advantage (Algorithm 1).
            targets = vtrace(
                log_rhos,
                data.rewards,
                values,
                next_values,
                data.terminated,
                data.truncated,
                gamma=self.gamma,
                lambda_=self.gae_lambda,
                rho_bar=self.rho_bar,
                c_bar=self.c_bar,
            )
            advantages = targets.paper_advantages if self.advantage == "paper" else targets.gae_advantages
            # w = pi_old/mu, once per update and detached (Eq. 12 = w * PPO-clip).
            weights = importance_weights(old_log_prob, behaviour_log_prob, self.weight_cap)
        return UpdateBatch(
            observations=observations,
            actions=actions,
            old_log_prob=old_log_prob,
            old_values=values.reshape(n_samples),
            returns=targets.vs.reshape(n_samples),
            advantages=advantages.reshape(n_samples),
            weights=weights,
            old_distribution=old_distribution,
            log_rhos=log_rhos,
            ages=data.ages,
        )

    def _leave_out_stale_rollouts(self, batch: UpdateBatch) -> tuple[UpdateBatch, dict[str, float]]:
        """``min_rollout_ess``: drop the samples of every stored rollout whose ESS of ``w`` is below the level;
        return the batch and its ``stale_fraction`` and ``min_rollout_ess`` (nothing when the level is off).

        V-trace has already run on the whole segments (its targets stay those of the full data); only the
        gradient steps and the diagnostics see fewer samples. The ESS is that of the untruncated ``w``."""
        if self.min_rollout_ess is None:
            return batch, {}
        ages = batch.ages.reshape(-1).long()
        n_ages = int(ages.max()) + 1
        with th.no_grad():
            ess = effective_sample_size_by_group(th.exp(batch.log_rhos.reshape(-1)), ages, n_ages)
            keep = ess[ages] >= self.min_rollout_ess
            keep |= ages == 0  # the newest rollout is on-policy: never stale
        stats = {"stale_fraction": float(1 - keep.float().mean()), "min_rollout_ess": float(ess.min())}
        if bool(keep.all()):
            return batch, stats
        index = th.nonzero(keep).flatten()
        observations = self._index_obs(batch.observations, index)
        with th.no_grad():
            old_distribution = self.policy.get_distribution(observations).distribution
        kept = UpdateBatch(
            observations=observations,
            actions=batch.actions[index],
            old_log_prob=batch.old_log_prob[index],
            old_values=batch.old_values[index],
            returns=batch.returns[index],
            advantages=batch.advantages[index],
            weights=batch.weights[index],
            old_distribution=old_distribution,
            log_rhos=batch.log_rhos.reshape(-1)[index],
            ages=batch.ages.reshape(-1)[index],
        )
        return kept, stats

    def _gradient_steps(
        self, batch: UpdateBatch, clip_range: float, clip_range_vf: float | None
    ) -> tuple[dict[str, list[th.Tensor]], th.Tensor]:
        """N epochs over shuffled minibatches of M (Algorithm 1's inner loops), as in SB3 2.9.2
        ``PPO.train``; what differs: the surrogate carries ``w``, the value targets are V-trace's,
        the advantages may be centred on their ``w``-weighted mean (``advantage_normalization``).
        For speed (the same numbers): each epoch's data is gathered once in minibatch order, so a
        minibatch is a slice; an ``MlpPolicy`` takes the fast route of sb3_offppo/fast_policy.py (for a
        Gaussian one, the backward written out instead of autograd: the same losses, gradients equal to
        rounding); the approximate KL and clip fraction are computed per minibatch but after the epoch,
        from the minibatches' detached log-probabilities, in a few ops instead of a few per minibatch; no
        host sync per step unless ``target_kl`` needs the KL before each step."""
        n_samples = batch.returns.shape[0]
        losses: dict[str, list[th.Tensor]] = {
            key: [] for key in ("entropy_loss", "policy_gradient_loss", "value_loss", "approx_kl", "clip_fraction")
        }
        continue_training = True
        loss = th.zeros(())
        centre_on_weighted_mean = self.advantage_normalization == "weighted"
        kernels = self._fast_policy()
        # Untruncated w = pi_old/mu for the KL estimate: weight_cap shapes the objective, not the measurement.
        kl_weights = th.exp(batch.log_rhos.reshape(n_samples))
        parameters = list(self.policy.parameters())  # once, not a module walk per step
        # torch's, or the same ops without its grouping by device and dtype for an MlpPolicy (one of each).
        clip_grad_norm_ = fast_clip_grad_norm_ if kernels is not None else th.nn.utils.clip_grad_norm_
        # A fused Adam's step as its kernel call (sb3_offppo/fast_policy.py), where it is exactly that.
        adam_step = FusedAdamStep.for_optimizer(self.policy.optimizer) if kernels is not None else None
        # ent_coef = 0 (SB3's default and the paper's): the entropy term adds exact zeros to the loss and its
        # gradient, so it is computed for the log only, outside the graph (the same parameters bit for bit).
        entropy_in_graph = self.ent_coef != 0
        # A diagonal Gaussian MlpPolicy: the losses and their gradient with the backward written out, no autograd.
        written_out = kernels is not None and kernels.prepare_gradient_steps(parameters)
        if self.log_std_samples != "all" and not written_out:
            raise ValueError(
                f"log_std_samples={self.log_std_samples!r} needs the written-out gradient route, and this update "
                "cannot take it (a frozen parameter, a hook on the policy, or a parameter it does not write): use "
                "log_std_samples='all'"
            )
        # The written-out route overwrites each .grad in place, so the gradients, parameters and Adam state can be
        # views of one flat tensor each: the clip and the Adam step as a few ops instead of a few per tensor.
        flat_adam = None
        if written_out:
            flat_adam = self._flat_adam(kernels, parameters)  # type: ignore[arg-type]
            losses_and_gradients = (
                kernels.compiled_losses_and_gradients()  # type: ignore[union-attr]
                if self.compile_gradient_step
                else kernels.losses_and_gradients  # type: ignore[union-attr]
            )
        evaluate_actions = (
            functools.partial(kernels.evaluate_actions, entropy_with_grad=entropy_in_graph)
            if kernels is not None
            else self.policy.evaluate_actions
        )
        per_sample: tuple[th.Tensor, ...] = (
            batch.actions,
            batch.old_log_prob,
            batch.advantages,
            batch.weights,
            batch.returns,
            batch.old_values,
            kl_weights,
        )
        if self.log_std_samples == "newest":
            # 1 on the newest rollout (age 0, w = 1), 0 on older ones: only the former reach log_std's gradient.
            per_sample = (*per_sample, (batch.ages.reshape(n_samples) == 0).to(batch.returns.dtype))
        for epoch in range(self.n_epochs):
            # Shuffle T_{0:K} into D_{0:K} and walk it in minibatches of M. numpy's global RNG, as
            # SB3's RolloutBuffer.get, so a one-rollout replay reproduces PPO's minibatches.
            permutation = th.as_tensor(np.random.permutation(n_samples), device=self.device)
            observations = self._index_obs(batch.observations, permutation)
            actions, old_log_prob, advantages, weights, returns, old_values, epoch_kl_weights, *log_std_mask = (
                tensor[permutation] for tensor in per_sample
            )
            if self.normalize_advantage:
                # Each minibatch's advantages normalised on their own, as per step in PPO, all at once.
                advantages = normalize_advantages_by_minibatch(
                    advantages, self.batch_size, weights if centre_on_weighted_mean else None
                )
            # The epoch's minibatches as views, split once per epoch rather than sliced per step.
            minibatches = zip(
                self._split_obs(observations),
                *(th.split(tensor, self.batch_size) for tensor in (actions, old_log_prob, advantages)),
                *(th.split(tensor, self.batch_size) for tensor in (weights, returns, old_values, *log_std_mask)),
                strict=True,
            )
            # The epoch's log pi, detached, in minibatch order: its statistics after the epoch.
            epoch_log_probs: list[th.Tensor] = []
            for start, fields in zip(range(0, n_samples, self.batch_size), minibatches, strict=True):
                data = Minibatch(*fields)
                if written_out:
                    # Computed without autograd: nothing to detach.
                    step = losses_and_gradients(data, clip_range, clip_range_vf, self.vf_coef, self.ent_coef)
                    policy_loss, value_loss, entropy_loss, log_prob, loss = step
                else:
                    step = self._minibatch_losses(evaluate_actions, data, clip_range, clip_range_vf, entropy_in_graph)
                    loss = step.loss  # backpropagated below
                    policy_loss, value_loss, entropy_loss, log_prob = (tensor.detach() for tensor in step[:4])

                losses["policy_gradient_loss"].append(policy_loss)
                losses["value_loss"].append(value_loss)
                losses["entropy_loss"].append(entropy_loss)
                epoch_log_probs.append(log_prob)

                if self.target_kl is not None:
                    with th.no_grad():
                        # PPO's estimator of KL(pi_old || pi) (SB3 issue #417), weighted by w: the actions come
                        # from mu, not pi_old.
                        minibatch = slice(start, start + self.batch_size)
                        approx_kl = approximate_kl(log_prob, old_log_prob[minibatch], epoch_kl_weights[minibatch])
                    if approx_kl.item() > 1.5 * self.target_kl:
                        continue_training = False
                        if self.verbose >= 1:
                            print(f"Early stopping at step {epoch} due to reaching max kl: {approx_kl.item():.2f}")
                        break

                if not written_out:
                    self.policy.optimizer.zero_grad()
                    loss.backward()
                if flat_adam is not None:
                    flat_adam.clip_grad_norm_(self.max_grad_norm)
                    flat_adam.step()
                else:
                    clip_grad_norm_(parameters, self.max_grad_norm)
                    if adam_step is None or not adam_step.step():
                        self.policy.optimizer.step()
                        # The optimiser's state exists after its first step: from then on its kernel alone (on
                        # the flat layout for the written-out route).
                        adam_step = FusedAdamStep.for_optimizer(self.policy.optimizer) if kernels is not None else None
                        if written_out:
                            flat_adam = self._flat_adam(kernels, parameters)  # type: ignore[arg-type]

            # Per-minibatch approximate KL and clip fraction of this epoch (the minibatches seen, the one that
            # stopped it included), as SB3's PPO appends them at each step. PPO reports the last epoch's KL.
            with th.no_grad():
                epoch_log_prob = th.cat(epoch_log_probs)
                seen = slice(0, len(epoch_log_prob))
                log_ratio_terms = approximate_kl_terms(epoch_log_prob, old_log_prob[seen], epoch_kl_weights[seen])
                ratio = th.exp(epoch_log_prob - old_log_prob[seen])
                clipped = (th.abs(ratio - 1) > clip_range).float()
                losses["approx_kl"] = list(minibatch_means(log_ratio_terms, self.batch_size))
                losses["clip_fraction"].extend(minibatch_means(clipped, self.batch_size))

            self._n_updates += 1
            if not continue_training:
                break
        return losses, loss

    def _flat_adam(self, kernels: MlpPolicyKernels, parameters: list[th.nn.Parameter]) -> FlatAdam | None:
        """The optimiser on its flat layout (sb3_offppo/flat_adam.py), kept on ``kernels`` between updates, or
        ``None``. Laying it out anew moves the parameters' storage, so then the written-out route's weight views
        are taken again; a layout kept from the last update leaves them as they are."""
        previous = kernels.flat_adam
        kernels.flat_adam = FlatAdam.for_optimizer(self.policy.optimizer, previous)
        if kernels.flat_adam not in (None, previous) and not kernels.prepare_gradient_steps(parameters):
            return None
        return kernels.flat_adam

    def _minibatch_losses(
        self,
        evaluate_actions: Any,
        data: Minibatch,
        clip_range: float,
        clip_range_vf: float | None,
        entropy_in_graph: bool,
    ) -> MinibatchLosses:
        """One minibatch's policy, value and entropy losses, ``log pi`` and the loss to backpropagate with autograd,
        as SB3 2.9.2 ``PPO.train``'s step computes them; what differs: the surrogate carries ``w`` (Eq. 12) and the
        value targets are V-trace's. The route for policies that ``MlpPolicyKernels.losses_and_gradients`` does
        not cover."""
        values_pred, log_prob, entropy = evaluate_actions(data.observations, data.actions)
        # Eq. (12), maximised: w * min(ratio A, clip(ratio, 1 - eps, 1 + eps) A).
        policy_loss = -clipped_surrogate(log_prob, data.old_log_prob, data.advantages, data.weights, clip_range).mean()
        values_pred = values_pred.flatten()
        if clip_range_vf is None:
            values_clipped = values_pred
        else:
            # Clip the difference to the values at the start of the update, as PPO does.
            values_clipped = data.old_values + th.clamp(values_pred - data.old_values, -clip_range_vf, clip_range_vf)
        # Regress V_w(s) on the V-trace targets (MSE).
        value_loss = F.mse_loss(data.returns, values_clipped)
        # Entropy loss favours exploration; approximate it when no analytical form exists.
        entropy_loss = -th.mean(-log_prob) if entropy is None else -th.mean(entropy)
        if entropy_in_graph:
            loss = policy_loss + self.ent_coef * entropy_loss + self.vf_coef * value_loss
        else:
            loss = policy_loss + self.vf_coef * value_loss
        return MinibatchLosses(policy_loss, value_loss, entropy_loss, log_prob, loss)

    def _log_update(
        self,
        batch: UpdateBatch,
        losses: dict[str, list[th.Tensor]],
        loss: th.Tensor,
        clip_range: float,
        clip_range_vf: float | None,
        extra_stats: dict[str, float],
    ) -> None:
        """Log PPO's ``train/*`` keys with PPO's meaning, plus how off-policy the update was and ``extra_stats``
        (the optional mechanisms' own keys: ``stale_fraction``, ``min_rollout_ess``, ``log_std_change``)."""
        # pi_new as it will act, in the mode pi_old was computed in.
        self.policy.set_training_mode(False)
        with th.no_grad():
            # Exact KL(pi_old || pi_new) on the update's states, after the update (paper Figure 3).
            new_distribution = self.policy.get_distribution(batch.observations)
            kl_old_new = distribution_kl(batch.old_distribution, new_distribution.distribution).mean()
            # Every measurement of how off-policy the data is uses the untruncated w = pi_old/mu (issue 41, item 7):
            # weight_cap shapes the objective, not what is measured. GePPO's total-variation estimate
            # 0.5 * mean(|pi/mu - pi_old/mu|) = 0.5 * mean(w |pi/pi_old - 1|), which the step-size rule reads, the
            # approximate KL's weights, and the ESS and quantiles of w logged here.
            weights = th.exp(batch.log_rhos.reshape(-1))
            new_ratio = th.exp(new_distribution.log_prob(batch.actions) - batch.old_log_prob)
            total_variation = 0.5 * (weights * (new_ratio - 1).abs()).mean()
            quantiles = weight_quantiles(weights)
            stats_tensors = {
                # Means over the update's minibatches (approx_kl: over the last epoch's, as PPO).
                **{key: th.stack(values).mean() for key, values in losses.items() if values},
                "kl_pi_old_pi_new": kl_old_new,
                "tv": total_variation,
                "ess": effective_sample_size(weights),
                "weight_q05": quantiles[0],
                "weight_q50": quantiles[1],
                "weight_q95": quantiles[2],
                "weight_max": weights.max(),
                # Fraction of samples whose w the surrogate truncated at weight_cap (0 without one).
                "weight_cap_fraction": (batch.weights < weights).float().mean(),
                "data_age": batch.ages.mean(),
                # Fraction of steps whose rho_t was truncated: pi_old/mu > rho_bar.
                "rho_clip_fraction": (batch.log_rhos > np.log(self.rho_bar)).float().mean(),
            }
        stats = {key: float(value) for key, value in stats_tensors.items()}
        stats.update(extra_stats)
        stats["explained_variance"] = float(explained_variance(batch.old_values.cpu().numpy(), batch.returns.cpu().numpy()))
        stats["n_samples"] = float(batch.returns.shape[0])
        self.last_update_stats = stats
        for key, value in stats.items():
            self.logger.record(f"train/{key}", value)
        self.logger.record("train/loss", loss.item())
        if hasattr(self.policy, "log_std"):
            self.logger.record("train/std", th.exp(self.policy.log_std).mean().item())
        self.logger.record("train/n_updates", self._n_updates, exclude="tensorboard")
        self.logger.record("train/clip_range", clip_range)
        if clip_range_vf is not None:
            self.logger.record("train/clip_range_vf", clip_range_vf)

    def learn(
        self: SelfOffPolicyPPO,
        total_timesteps: int,
        callback: MaybeCallback = None,
        log_interval: int = 1,
        tb_log_name: str = "OffPolicyPPO",
        reset_num_timesteps: bool = True,
        progress_bar: bool = False,
    ) -> SelfOffPolicyPPO:
        # SB3 2.9.2 OnPolicyAlgorithm.learn; what differs: the replay memory is passed to collect_rollouts (there is
        # no RolloutBuffer: rollout_buffer is a view of the replay), and the callbacks' locals are a CallbackLocals.
        iteration = 0

        total_timesteps, callback = self._setup_learn(
            total_timesteps,
            callback,
            reset_num_timesteps,
            tb_log_name,
            progress_bar,
        )

        callback.on_training_start(CallbackLocals(locals()), globals())

        assert self.env is not None

        while self.num_timesteps < total_timesteps:
            continue_training = self.collect_rollouts(self.env, callback, self.replay_buffer, n_rollout_steps=self.n_steps)

            if not continue_training:
                break

            iteration += 1
            self._update_current_progress_remaining(self.num_timesteps, total_timesteps)

            # Display training infos
            if log_interval is not None and iteration % log_interval == 0:
                assert self.ep_info_buffer is not None
                self.dump_logs(iteration)

            self.train()

        callback.on_training_end()

        return self
