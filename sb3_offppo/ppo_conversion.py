"""One written rule that turns a tuned PPO entry (rl-zoo3's format) into an OffPolicyPPO entry with reuse (issue 39).

A user with a PPO that works on their task (rl-zoo3's ``hyperparams/ppo.yml``, or their own Optuna result) keeps
everything that entry tunes and adds reuse on top. :func:`from_ppo_hyperparams` is that rule:

- every key of the entry reaches OffPolicyPPO unchanged (``normalize``, ``n_envs``, ``policy``, ``policy_kwargs``
  with its ``log_std_init``/``ortho_init``/network, ``n_steps``, ``gamma``, ``gae_lambda``, ``learning_rate``,
  ``n_epochs``, ``ent_coef``, ``vf_coef``, ``max_grad_norm``, ``clip_range_vf``, ``target_kl``, ...), except the
  three the reuse geometry rescales, ``batch_size``, ``clip_range`` and (by default) ``n_epochs``;
- a key the entry leaves out gets **SB3 PPO's** default, read from ``PPO.__init__``'s signature, not OffPolicyPPO's
  (whose defaults are the reuse configuration: ``n_steps`` 512, ``batch_size`` 48, ``clip_range`` 0.1, ...), so an
  entry such as the zoo's Ant-v4 one (``normalize: true`` and nothing else) means the same PPO on both sides;
- the replay keeps the last ``replay_rollouts`` rollouts, and an update uses every stored sample
  (``sampling="all"``, as GePPO);
- ``minibatches="fixed_count"`` (GePPO's: 32 minibatches per epoch whatever the data size) keeps PPO's number of
  minibatches per epoch, so ``batch_size`` grows by ``replay_rollouts``: the same gradient steps per epoch as the
  PPO entry, each on ``replay_rollouts`` times as many samples (with the default ``epochs="per_sample"``, an update
  has ``R`` times fewer epochs, so ``R`` times fewer gradient steps); ``"fixed_size"`` keeps PPO's ``batch_size``
  (``replay_rollouts`` times the gradient steps per epoch);
- ``epochs="per_sample"`` (the default) runs ``round(n_epochs / R)`` epochs per update, so a sample, used by the
  ``R`` updates of its stay in the replay, gets about PPO's ``n_epochs`` passes; ``"per_update"`` runs PPO's
  ``n_epochs`` in every update (``R`` times PPO's passes per sample, which made the zoo's Ant entry fall);
- ``clip_scale`` multiplies the clip range: by default ``1.0``, PPO's clip range as it is; ``"geppo"`` is GePPO's
  ``2 / (R + 1)`` (R = ``replay_rollouts``), which keeps the total policy change per sample over its life in the
  replay at PPO's, and on the zoo's entries learned no faster than PPO (zoo_screen); ``"geppo_cap"`` lowers
  only a clip above GePPO's for PPO's default 0.2 (0.1 at R = 3), so an entry's tuned 0.1 stays (zoo_screen7);
- ``advantage`` is GAE's by default (on V-trace's values), the paper's one-step advantage on request;
- the step size is the entry's own (``lr_adaptation=None``) unless a rule is named; with ``"tv"`` or ``"kl"``,
  ``lr_bounds`` is ``(lr_floor * lr, lr_ceiling * lr)`` around the entry's initial rate ``lr``. By default the
  factors give every entry the room OffPolicyPPO's own bounds (rl_games' 1e-6 and 1e-2) give SB3's default rate
  3e-4: 1/300 to 100/3 times ``lr``, so the rule can lower the rate as well as raise it, and a ``"lin_x"``
  schedule keeps falling. (The rate is clamped to the bounds where it is used, so a floor at ``lr`` itself would
  hold the schedule at its start and leave the rule no way down.)

Every OffPolicyPPO choice the rule makes is written into the result, so a later class default cannot change what a
converted entry trains. The result is again a zoo entry (strings for ``policy_kwargs``, ``"lin_x"`` schedules), for
``hyperparams/offppo.yml``, the zoo's ``-conf`` or :func:`benchmarks.envs.preprocess_hyperparams`.
"""

import inspect
import math
from collections.abc import Mapping
from typing import Any

from stable_baselines3 import PPO

from sb3_offppo.offppo import ADVANTAGE_MODES, OffPolicyPPO

#: The keys of a zoo entry that are not constructor arguments (the zoo's ExperimentManager reads them).
ZOO_ONLY_KEYS = frozenset(
    {
        "n_timesteps",
        "n_envs",
        "normalize",
        "policy",
        "env_wrapper",
        "vec_env_wrapper",
        "frame_stack",
        "callback",
        "env_kwargs",
        "monitor_kwargs",
        "normalize_kwargs",
    }
)
#: PPO's constructor arguments that the rule fills in with SB3 PPO's default when the entry leaves them out:
#: those whose OffPolicyPPO default differs from PPO's, or that the rule reads.
PPO_DEFAULTED_KEYS = (
    "n_steps",
    "batch_size",
    "n_epochs",
    "learning_rate",
    "gamma",
    "gae_lambda",
    "clip_range",
    "ent_coef",
    "vf_coef",
    "max_grad_norm",
)
MINIBATCH_RULES = ("fixed_count", "fixed_size")
CLIP_SCALES = ("geppo", "geppo_cap")
EPOCH_RULES = ("per_update", "per_sample")


def ppo_defaults() -> dict[str, Any]:
    """SB3 PPO's defaults of :data:`PPO_DEFAULTED_KEYS`, read from the installed ``PPO.__init__``."""
    parameters = inspect.signature(PPO.__init__).parameters
    return {key: parameters[key].default for key in PPO_DEFAULTED_KEYS}


def _initial_rate(value: Any, name: str) -> float:
    """The start of a zoo schedule (a number or ``"lin_<x>"``), or a ValueError naming ``name``, the entry's key."""
    text = value[len("lin_") :] if isinstance(value, str) and value.startswith("lin_") else value
    try:
        if isinstance(text, bool):
            raise TypeError
        return float(text)
    except (TypeError, ValueError):
        raise ValueError(f"{name} must be a number or a 'lin_<x>' schedule, got {value!r}") from None


def _scale_schedule(value: Any, factor: float, name: str) -> Any:
    """A zoo schedule (a number or ``"lin_<x>"``) times ``factor``, in the same form."""
    if isinstance(value, str) and not value.startswith("lin_"):
        raise ValueError(f"{name} must be a number or a 'lin_<x>' schedule, got {value!r}")
    scaled = _initial_rate(value, name) * factor
    return f"lin_{scaled:.10g}" if isinstance(value, str) else scaled


def _positive_int(entry: Mapping[str, Any], key: str) -> int:
    """An entry's integer setting (a YAML int, or a float or string holding one), or a ValueError naming the key."""
    value = entry[key]
    try:
        if isinstance(value, bool):
            raise TypeError
        number = float(value)
    except (TypeError, ValueError):
        number = math.nan
    if not (number.is_integer() and number >= 1):
        raise ValueError(f"{key} must be a positive integer, got {value!r}")
    return int(number)


def offppo_lr_bounds() -> tuple[float, float]:
    """OffPolicyPPO's default ``lr_bounds`` (rl_games' 1e-6, 1e-2), read from the installed signature."""
    low, high = inspect.signature(OffPolicyPPO.__init__).parameters["lr_bounds"].default
    return float(low), float(high)


def default_lr_factors() -> tuple[float, float]:
    """``lr_floor`` and ``lr_ceiling``'s defaults: :func:`offppo_lr_bounds` over SB3 PPO's default rate (3e-4), read
    from the installed signature."""
    low, high = offppo_lr_bounds()
    rate = float(ppo_defaults()["learning_rate"])
    return low / rate, high / rate


def from_ppo_hyperparams(
    entry: Mapping[str, Any],
    replay_rollouts: int = 3,
    minibatches: str = "fixed_count",
    clip_scale: str | float = 1.0,
    lr_adaptation: str | None = None,
    lr_floor: float | None = None,
    lr_ceiling: float | None = None,
    advantage: str = "gae",
    epochs: str = "per_sample",
) -> dict[str, Any]:
    """
    An OffPolicyPPO zoo entry that keeps everything a tuned PPO entry sets and adds reuse (module docstring). The
    defaults: 3 rollouts, PPO's minibatch count and clip range, the entry's rate and GAE's advantage (zoo_screen's
    choice, ``benchmarks/results/zoo_screen/notes.md``), and PPO's passes per sample (``epochs="per_sample"``, the
    later screens' choice). zoo_confirm's held-out seeds 3-4 made it the default by the grid's second amendment
    (``benchmarks/grids/zoo_confirm.yml``): ahead of the zoo's PPO on Hopper, HalfCheetah and Ant, not on Walker2d's
    final or on Swimmer. With ``epochs="per_update"``, the earlier default, the zoo's Ant entry falls (3 of 3 seeds
    at 1M).

    :param entry: a PPO entry in rl-zoo3's format (``hyperparams/ppo.yml``'s value for one env); not modified
    :param replay_rollouts: ``R``, the rollouts the replay keeps (>= 1)
    :param minibatches: ``"fixed_count"`` (PPO's minibatches per epoch, each ``R`` times as large) or
        ``"fixed_size"`` (PPO's minibatch size)
    :param clip_scale: a positive number that multiplies PPO's clip range (``1.0``: PPO's as it is), ``"geppo"``
        (``2 / (R + 1)``), or ``"geppo_cap"``: PPO's clip range, but at most GePPO's for SB3 PPO's default clip,
        ``0.2 * 2 / (R + 1)`` (an entry tuned to a smaller clip keeps it; a ``"lin_x"`` schedule is scaled whole by
        the factor that caps its initial value)
    :param lr_adaptation: ``None`` (the entry's rate schedule as it is), ``"tv"`` or ``"kl"``
        (:mod:`sb3_offppo.step_size`)
    :param lr_floor: with a rule, the lower bound of the adapted rate as a multiple of the entry's initial rate;
        ``None``: OffPolicyPPO's lower bound over SB3 PPO's default rate (1e-6 / 3e-4)
    :param lr_ceiling: with a rule, the upper bound, as a multiple of the entry's initial rate; ``None``: the
        upper bound over the same rate (1e-2 / 3e-4)
    :param advantage: OffPolicyPPO's ``advantage``: ``"gae"`` (GAE on the V-trace values, so the entry's tuned
        ``gae_lambda`` means what it meant for PPO) or ``"paper"`` (the paper's one-step V-trace advantage)
    :param epochs: ``"per_update"`` (PPO's ``n_epochs`` in every update, so a sample, in ``R`` updates, gets ``R``
        times PPO's passes) or ``"per_sample"`` (``max(1, round(n_epochs / R))`` per update: about PPO's passes per
        sample over its stay in the replay, and ``R`` times fewer gradient steps per update with ``"fixed_count"``)
    :return: the OffPolicyPPO entry, with ``replay_rollouts`` (the zoo integration's key) and every reuse choice
    """
    if not isinstance(entry, Mapping):
        raise ValueError(f"entry must be a mapping (a zoo PPO entry), got {type(entry).__name__}")
    if isinstance(replay_rollouts, bool) or not isinstance(replay_rollouts, int) or replay_rollouts < 1:
        raise ValueError(f"replay_rollouts must be an int >= 1, got {replay_rollouts!r}")
    if minibatches not in MINIBATCH_RULES:
        raise ValueError(f"minibatches must be one of {MINIBATCH_RULES}, got {minibatches!r}")
    if isinstance(clip_scale, str):
        if clip_scale not in CLIP_SCALES:
            raise ValueError(f"clip_scale must be 'geppo', 'geppo_cap' or a positive number, got {clip_scale!r}")
    elif isinstance(clip_scale, bool) or not isinstance(clip_scale, (int, float)) or not clip_scale > 0:
        raise ValueError(f"clip_scale must be 'geppo', 'geppo_cap' or a positive number, got {clip_scale!r}")
    if epochs not in EPOCH_RULES:
        raise ValueError(f"epochs must be one of {EPOCH_RULES}, got {epochs!r}")
    if lr_adaptation not in (None, "tv", "kl"):
        raise ValueError(f"lr_adaptation must be None, 'tv' or 'kl', got {lr_adaptation!r}")
    if advantage not in ADVANTAGE_MODES:
        raise ValueError(f"advantage must be one of {ADVANTAGE_MODES}, got {advantage!r}")
    default_floor, default_ceiling = default_lr_factors()
    lr_floor = default_floor if lr_floor is None else lr_floor
    lr_ceiling = default_ceiling if lr_ceiling is None else lr_ceiling
    for name, factor in (("lr_floor", lr_floor), ("lr_ceiling", lr_ceiling)):
        if isinstance(factor, bool) or not isinstance(factor, (int, float)) or not math.isfinite(factor):
            raise ValueError(f"{name} must be a finite number or None, got {factor!r}")
    if not 0 < lr_floor <= lr_ceiling:
        raise ValueError(f"lr_floor and lr_ceiling must satisfy 0 < lr_floor <= lr_ceiling, got {lr_floor}, {lr_ceiling}")
    if "buffer_size" in entry or "replay_rollouts" in entry:
        raise ValueError("entry already sizes a replay (buffer_size/replay_rollouts): it is not a PPO entry")

    result = dict(entry)
    for key, default in ppo_defaults().items():
        result.setdefault(key, default)
    if minibatches == "fixed_count":
        result["batch_size"] = _positive_int(result, "batch_size") * replay_rollouts
    if epochs == "per_sample":
        result["n_epochs"] = max(1, round(_positive_int(result, "n_epochs") / replay_rollouts))
    geppo_factor = 2.0 / (replay_rollouts + 1)
    if clip_scale == "geppo":
        clip_factor = geppo_factor
    elif clip_scale == "geppo_cap":
        cap = float(ppo_defaults()["clip_range"]) * geppo_factor
        clip_factor = min(1.0, cap / _initial_rate(result["clip_range"], "clip_range"))
    else:
        clip_factor = float(clip_scale)
    result["clip_range"] = _scale_schedule(result["clip_range"], clip_factor, "clip_range")
    result.update(
        replay_rollouts=replay_rollouts,
        sampling="all",
        segment_length=None,
        advantage=advantage,
        weight_cap=None,
        advantage_normalization="unweighted",
        lr_adaptation=lr_adaptation,
        lr_target=None,
        lr_adaptation_factor=None,
        lr_adaptation_scope="all",
        log_std_change_limit=None,
        log_std_samples="all",
        min_rollout_ess=None,
    )
    rate = _initial_rate(result["learning_rate"], "learning_rate")
    # Without a rule the bounds are unused; they are still written so the entry pins every choice.
    result["lr_bounds"] = [lr_floor * rate, lr_ceiling * rate] if lr_adaptation is not None else list(offppo_lr_bounds())
    return result
