"""Optuna search space for OffPolicyPPO, in the RL Zoo's sampler/converter format.

The zoo (``rl_zoo3.hyperparams_opt``) keeps two registries keyed by algorithm name:
``HYPERPARAMS_SAMPLER[algo](trial, n_actions, n_envs, additional_args)`` draws one trial's
hyperparameters for ``-optimize``, and ``HYPERPARAMS_CONVERTER[algo](params)`` turns a stored
trial's raw Optuna params back into hyperparameters for ``--storage S --study-name N --trial-id I``.
:func:`sb3_offppo.zoo.register` puts the two functions below into them.

What is searched: the knobs OffPolicyPPO adds to PPO (how much data the replay keeps, how an
update draws from it, the cap on the importance weight) and those the paper fixes for it
(lambda, clip range, learning rate, rollout length K and minibatch size M). gamma, the number of
epochs and the network stay as the YAML entry sets them, so a study compares replay settings
under the paper's protocol rather than re-tuning PPO.

The replay size is searched in rollouts (1 rollout is PPO's data, the paper leaves it open)
and stored in the trial as ``replay_rollouts``; the transitions it means depend on ``n_steps``
and ``n_envs``. The sampler knows both and returns ``buffer_size``; the converter does not know
``n_envs`` and returns ``replay_rollouts``, which the zoo integration turns into
``buffer_size = replay_rollouts * n_steps * n_envs`` once the env count is known.
"""

import inspect
from typing import Any

import optuna

from sb3_offppo.offppo import OffPolicyPPO

# Choices, kept as module constants so tests and users can see the search space.
N_STEPS_POW = (8, 11)  # K = 2**8 = 256 ... 2**11 = 2048 steps per env and rollout; paper: 1024
BATCH_SIZE_POW = (5, 8)  # M = 32 ... 256; paper: 32. 256 <= the smallest K, so M <= K * n_envs
REPLAY_ROLLOUTS = (1, 2, 3, 4, 8)  # replay capacity in rollouts; OffPolicyPPO's default is 3 (2 before 0.4)
SAMPLING = ("stratified", "uniform", "newest_plus_uniform", "all")
ONE_MINUS_GAE_LAMBDA = (0.001, 0.2)  # lambda in [0.8, 0.999], log-uniform in 1 - lambda; paper: 0.95
CLIP_RANGE = (0.1, 0.2, 0.3)
WEIGHT_CAP = (None, 2.0, 5.0, 20.0)  # None: the paper's uncapped w = pi_old / mu
LEARNING_RATE = (3e-5, 3e-3)  # log-uniform; paper: 3e-4


def convert_offppo_params(sampled_params: dict[str, Any]) -> dict[str, Any]:
    """
    Turn raw Optuna params of an OffPolicyPPO trial into zoo hyperparameters.

    :param sampled_params: ``trial.params`` as :func:`sample_offppo_params` suggested them
    :return: hyperparameters; the replay size stays ``replay_rollouts`` (see the module docstring)
    """
    hyperparams = dict(sampled_params)
    for name in ("n_steps", "batch_size"):
        if f"{name}_pow" in hyperparams:
            hyperparams[name] = 2 ** hyperparams.pop(f"{name}_pow")
    if "one_minus_gae_lambda" in hyperparams:
        hyperparams["gae_lambda"] = 1.0 - hyperparams.pop("one_minus_gae_lambda")
    return hyperparams


def replay_buffer_size(replay_rollouts: int, n_steps: int | None, n_envs: int) -> int:
    """
    OffPolicyPPO's ``buffer_size`` (transitions summed over envs) for a capacity in rollouts.

    :param replay_rollouts: how many rollouts of ``n_steps`` steps per env the replay keeps
    :param n_steps: rollout length per env (the paper's K); ``None``: OffPolicyPPO's default
    :param n_envs: number of parallel envs
    :return: ``replay_rollouts * n_steps * n_envs``
    """
    if int(replay_rollouts) < 1:
        raise ValueError(f"replay_rollouts must be an integer >= 1, got {replay_rollouts!r}")
    if n_steps is None:
        n_steps = inspect.signature(OffPolicyPPO.__init__).parameters["n_steps"].default
    return int(replay_rollouts) * int(n_steps) * int(n_envs)


def resolve_replay_rollouts(hyperparams: dict[str, Any], n_envs: int) -> None:
    """
    Replace the key ``replay_rollouts`` of ``hyperparams`` by the ``buffer_size`` it means, in place.

    :param hyperparams: zoo hyperparameters of an OffPolicyPPO run (YAML entry plus overrides)
    :param n_envs: number of parallel envs of the run
    :raises ValueError: if ``buffer_size`` is given too: the two name the same capacity, and
        silently keeping one of them would train with a replay size the user did not ask for
    """
    if hyperparams.get("replay_rollouts") is None:  # absent, or None: buffer_size (or its default) decides
        hyperparams.pop("replay_rollouts", None)
        return
    if hyperparams.get("buffer_size") is not None:
        raise ValueError(
            f"replay_rollouts={hyperparams['replay_rollouts']!r} and buffer_size={hyperparams['buffer_size']!r} "
            "both set the replay size: give one of them (to override a buffer_size of the YAML entry, "
            "set buffer_size to None, e.g. --hyperparams buffer_size:None replay_rollouts:4)"
        )
    hyperparams["buffer_size"] = replay_buffer_size(hyperparams.pop("replay_rollouts"), hyperparams.get("n_steps"), n_envs)


def sample_offppo_params(trial: optuna.Trial, n_actions: int, n_envs: int, additional_args: dict) -> dict[str, Any]:
    """
    Sampler for OffPolicyPPO hyperparameters (``HYPERPARAMS_SAMPLER["offppo"]``).

    :param trial: the Optuna trial to draw from
    :param n_actions: action dimension (unused: no action noise in OffPolicyPPO)
    :param n_envs: number of parallel envs of the study, to size the replay
    :param additional_args: zoo extras (HER settings; unused)
    :return: keyword arguments for ``OffPolicyPPO``
    """
    sampled_params: dict[str, Any] = {
        "n_steps_pow": trial.suggest_int("n_steps_pow", *N_STEPS_POW),
        "batch_size_pow": trial.suggest_int("batch_size_pow", *BATCH_SIZE_POW),
        "replay_rollouts": trial.suggest_categorical("replay_rollouts", REPLAY_ROLLOUTS),
        "sampling": trial.suggest_categorical("sampling", SAMPLING),
        "one_minus_gae_lambda": trial.suggest_float("one_minus_gae_lambda", *ONE_MINUS_GAE_LAMBDA, log=True),
        "clip_range": trial.suggest_categorical("clip_range", CLIP_RANGE),
        "weight_cap": trial.suggest_categorical("weight_cap", WEIGHT_CAP),
        "learning_rate": trial.suggest_float("learning_rate", *LEARNING_RATE, log=True),
    }
    hyperparams = convert_offppo_params(sampled_params)
    hyperparams["buffer_size"] = replay_buffer_size(hyperparams.pop("replay_rollouts"), hyperparams["n_steps"], n_envs)
    # Display the true values in the study, as the zoo's own samplers do
    for key in ("n_steps", "batch_size", "gae_lambda", "buffer_size"):
        trial.set_user_attr(key, hyperparams[key])
    return hyperparams
