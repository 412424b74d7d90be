"""
RL Zoo (rl-zoo3) integration: ``--algo offppo`` and this package's hyperparameter files.

The zoo is not forked. :func:`register` adds OffPolicyPPO to the zoo's registries, which the
zoo reads at run time (``ALGOS`` for argparse's ``--algo`` choices and model classes,
``HYPERPARAMS_SAMPLER``/``HYPERPARAMS_CONVERTER`` for ``-optimize`` and ``--trial-id``), and
makes the zoo's ``train()`` build :class:`ExperimentManager` below, a subclass of the zoo's that
changes three things:

- the default hyperparameter file of ``--algo offppo``: ``hyperparams/offppo.yml`` shipped with this
  package. Every other algorithm (``ppo``, ``sac``, ``td3``, ...) reads the zoo's own file, as a zoo
  user expects; this package's paper-settings baselines (``ppo.yml``, ``sac.yml``, ``td3.yml``)
  are opt-in through ``-conf`` (:func:`baseline_file`). ``-conf`` still names any other file.
- the key ``replay_rollouts`` (OffPolicyPPO only) sizes the replay in rollouts:
  ``buffer_size = replay_rollouts * n_steps * n_envs``. Stored Optuna trials use it (see
  :mod:`sb3_offppo.zoo_sampler`), and it reads better than a transition count in a YAML entry.
- the key ``from_ppo`` (OffPolicyPPO only): the entry is a PPO entry converted by
  :func:`sb3_offppo.from_ppo_hyperparams`. Its value holds the rule's arguments and, optionally,
  ``ppo_file`` (default: the zoo's own ``ppo.yml``), whose entry for the env is converted; the
  entry's other keys and ``-params`` then override the converted values. So
  ``HalfCheetah-v4: {from_ppo: {replay_rollouts: 3}}`` trains the zoo's tuned PPO with reuse, and
  a user can point ``ppo_file`` at their own tuned PPO file.

:func:`train_main` and :func:`enjoy_main` are the zoo's ``train``/``enjoy`` after
:func:`register`, with ``--algo offppo`` as the default algorithm. They back the repository's
``train.py``/``enjoy.py``, the console scripts ``offppo-train``/``offppo-enjoy`` and
``python -m sb3_offppo.train``/``python -m sb3_offppo.enjoy``.
"""

import sys
from collections import OrderedDict
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import yaml

try:
    import rl_zoo3.enjoy
    import rl_zoo3.train
    from rl_zoo3.exp_manager import ExperimentManager as ZooExperimentManager
    from rl_zoo3.hyperparams_opt import HYPERPARAMS_CONVERTER, HYPERPARAMS_SAMPLER
    from rl_zoo3.utils import ALGOS
except ImportError as e:  # pragma: no cover - depends on the installed extras
    raise ImportError("The RL Zoo integration needs rl-zoo3 and its extras: pip install 'sb3-offppo[zoo]'") from e

from sb3_offppo import OffPolicyPPO
from sb3_offppo.ppo_conversion import from_ppo_hyperparams
from sb3_offppo.zoo_sampler import convert_offppo_params, resolve_replay_rollouts, sample_offppo_params

ALGO_NAME = "offppo"
#: This package's hyperparameter files (a link to the repository's top-level ``hyperparams/``).
HYPERPARAMS_DIR = Path(__file__).resolve().parent / "hyperparams"


#: The key of an OffPolicyPPO entry that converts a PPO entry (:func:`sb3_offppo.from_ppo_hyperparams`).
FROM_PPO_KEY = "from_ppo"
#: The rl-zoo3 package's own hyperparameter files (its tuned ``ppo.yml``, ...).
ZOO_HYPERPARAMS_DIR = Path(rl_zoo3.__file__).resolve().parent / "hyperparams"


def entry_for(entries: dict[str, Any], env_id: str, is_atari: bool = False) -> dict[str, Any] | None:
    """The entry the zoo would use for ``env_id``: the env's own, ``atari`` for an Atari env, or ``default``."""
    if env_id in entries:
        return dict(entries[env_id])
    if is_atari and "atari" in entries:
        return dict(entries["atari"])
    if "default" in entries:
        return dict(entries["default"])
    return None


def hyperparams_file(algo: str, env_id: str, is_atari: bool = False) -> Path | None:
    """
    The default hyperparameter file for ``algo`` on ``env_id``: this package's ``offppo.yml`` for
    ``offppo`` where it covers the env, ``None`` (the zoo's own file) for every other algorithm.

    A file covers an env when the zoo would find an entry in it: the env id itself, ``atari``
    for an Atari env, or ``default``.

    :param algo: zoo algorithm name (``offppo``, ``ppo``, ...)
    :param env_id: Gymnasium env id
    :param is_atari: whether the env is an Atari game
    :return: path of the YAML file, or ``None`` to let the zoo use its own file
    """
    if algo != ALGO_NAME:
        return None
    path = HYPERPARAMS_DIR / f"{algo}.yml"
    if not path.is_file():
        return None
    with open(path) as f:
        entries = yaml.safe_load(f) or {}
    return path if entry_for(entries, env_id, is_atari) is not None else None


def baseline_file(algo: str) -> Path:
    """
    This package's paper-settings file for a baseline (``ppo``, ``sac``, ``td3``), for ``-conf``:
    ``python train.py --algo ppo --env Hopper-v4 -conf hyperparams/ppo.yml`` (the repository's
    copy) is PPO with the paper's settings, which the paper-settings grids run.

    :param algo: zoo algorithm name
    :return: path of the YAML file shipped with this package
    """
    path = HYPERPARAMS_DIR / f"{algo}.yml"
    if algo == ALGO_NAME or not path.is_file():
        raise ValueError(f"algo {algo!r} has no paper-settings baseline file; those are ppo, sac and td3")
    return path


def convert_ppo_entry(hyperparams: dict[str, Any], env_id: str, is_atari: bool = False) -> dict[str, Any]:
    """
    An OffPolicyPPO entry with a ``from_ppo`` key, resolved: the PPO entry for ``env_id`` (from
    ``from_ppo['ppo_file']``, default the zoo's ``ppo.yml``) through
    :func:`sb3_offppo.from_ppo_hyperparams` with the other arguments of ``from_ppo``; the entry's
    other keys override the result. Entries without ``from_ppo`` are returned unchanged.

    :param hyperparams: the entry (after ``-params``), not modified
    :param env_id: Gymnasium env id
    :param is_atari: whether the env is an Atari game
    :return: the resolved entry
    """
    if FROM_PPO_KEY not in hyperparams:
        return dict(hyperparams)
    rest = dict(hyperparams)
    rule = rest.pop(FROM_PPO_KEY)
    if not isinstance(rule, dict):
        raise ValueError(f"{FROM_PPO_KEY} must be a mapping of from_ppo_hyperparams' arguments, got {rule!r}")
    rule = dict(rule)
    ppo_file = Path(rule.pop("ppo_file", ZOO_HYPERPARAMS_DIR / "ppo.yml"))
    with open(ppo_file) as f:
        ppo_entry = entry_for(yaml.safe_load(f) or {}, env_id, is_atari)
    if ppo_entry is None:
        raise ValueError(f"{FROM_PPO_KEY}: no PPO entry for {env_id} (nor a default) in {ppo_file}")
    converted = from_ppo_hyperparams(ppo_entry, **rule)
    converted.update(rest)
    return converted


class ExperimentManager(ZooExperimentManager):
    """
    The zoo's experiment manager, with this package's hyperparameter files as default and the
    ``replay_rollouts`` key. Arguments are the zoo's (see ``rl_zoo3.exp_manager``).
    """

    def __init__(self, *args: Any, **kwargs: Any) -> None:
        super().__init__(*args, **kwargs)
        if not kwargs.get("config"):
            ours = hyperparams_file(self.algo, self.env_name.gym_id, self._is_atari)
            if ours is not None:
                self.config = str(ours)

    def read_hyperparameters(self) -> tuple[dict[str, Any], dict[str, Any]]:
        hyperparams, saved_hyperparams = super().read_hyperparameters()
        if self.algo == ALGO_NAME and FROM_PPO_KEY in hyperparams:
            hyperparams = convert_ppo_entry(hyperparams, self.env_name.gym_id, self._is_atari)
            # config.yml records what was trained, the converted values
            saved_hyperparams = OrderedDict((key, hyperparams[key]) for key in sorted(hyperparams))
        return hyperparams, saved_hyperparams

    def _preprocess_hyperparams(self, hyperparams: dict[str, Any]) -> tuple[dict[str, Any], Any, Any, Any]:
        hyperparams, env_wrapper, callbacks, vec_env_wrapper = super()._preprocess_hyperparams(hyperparams)
        # self.n_envs is known from here on; OffPolicyPPO counts buffer_size over all envs
        if self.algo == ALGO_NAME:
            resolve_replay_rollouts(hyperparams, self.n_envs)
        return hyperparams, env_wrapper, callbacks, vec_env_wrapper


def register() -> None:
    """
    Make ``offppo`` an algorithm of the RL Zoo (idempotent).

    After this call the zoo's own ``rl_zoo3.train.train()``/``rl_zoo3.enjoy.enjoy()`` accept
    ``--algo offppo``, ``-optimize`` samples OffPolicyPPO's knobs, and training reads this
    package's hyperparameter files by default.
    """
    ALGOS[ALGO_NAME] = OffPolicyPPO
    HYPERPARAMS_SAMPLER[ALGO_NAME] = sample_offppo_params
    HYPERPARAMS_CONVERTER[ALGO_NAME] = convert_offppo_params
    # The zoo's train() looks the class up in its module namespace when it runs
    rl_zoo3.train.ExperimentManager = ExperimentManager  # type: ignore[misc]


def _run_with_default_algo(main: Any, argv: Sequence[str] | None) -> None:
    """
    Run a zoo ``main()`` that parses ``sys.argv``, with ``--algo offppo`` first in the line.

    argparse keeps the last value of an option, so an ``--algo`` the user gives wins.
    """
    register()
    user_args = list(sys.argv[1:] if argv is None else argv)
    saved_argv = sys.argv
    sys.argv = [saved_argv[0], "--algo", ALGO_NAME, *user_args]
    try:
        main()
    finally:
        sys.argv = saved_argv


def train_main(argv: Sequence[str] | None = None) -> None:
    """
    ``rl_zoo3.train`` with OffPolicyPPO registered (console script ``offppo-train``).

    :param argv: command-line arguments without the program name; ``None``: ``sys.argv[1:]``
    """
    _run_with_default_algo(rl_zoo3.train.train, argv)


def enjoy_main(argv: Sequence[str] | None = None) -> None:
    """
    ``rl_zoo3.enjoy`` with OffPolicyPPO registered (console script ``offppo-enjoy``).

    :param argv: command-line arguments without the program name; ``None``: ``sys.argv[1:]``
    """
    _run_with_default_algo(rl_zoo3.enjoy.enjoy, argv)
