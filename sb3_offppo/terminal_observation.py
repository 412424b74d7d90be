"""The original terminal observation of a truncated step under VecNormalize.

SB3 2.9.2's ``VecNormalize.step_wait`` replaces ``info["terminal_observation"]`` with ``normalize_obs`` of it: normalised
with that step's running statistics and clipped to ``[-clip_obs, clip_obs]``. ``unnormalize_obs`` inverts the first
but not the second, so a component beyond the clip cannot be recovered, and ``V(terminal_obs)`` would be computed on
a distorted state. OffPolicyPPO stores original observations and normalises them with the current statistics when it
samples, so it needs the terminal observation as the VecNormalize received it: the env directly below VecNormalize
copies it into ``info[ORIGINAL_TERMINAL_OBSERVATION_KEY]`` before VecNormalize normalises it (issue 41, item 10).
"""

from types import MethodType

from stable_baselines3.common.vec_env import VecEnv, VecNormalize
from stable_baselines3.common.vec_env.base_vec_env import VecEnvStepReturn

ORIGINAL_TERMINAL_OBSERVATION_KEY = "original_terminal_observation"


def step_wait(self: VecEnv) -> VecEnvStepReturn:
    """The env's own ``step_wait``, with each ``info["terminal_observation"]`` also under
    ``ORIGINAL_TERMINAL_OBSERVATION_KEY``. VecNormalize replaces the first key's value and leaves the array itself
    alone, so the second keeps the original without a copy."""
    obs, rewards, dones, infos = type(self).step_wait(self)
    for info in infos:
        if "terminal_observation" in info:
            info[ORIGINAL_TERMINAL_OBSERVATION_KEY] = info["terminal_observation"]
    return obs, rewards, dones, infos


def keep_original_terminal_observations(vec_normalize: VecNormalize) -> None:
    """Make the env directly below ``vec_normalize`` keep each terminal observation under
    ``ORIGINAL_TERMINAL_OBSERVATION_KEY`` (idempotent; OffPolicyPPO calls it at the start of every rollout, so an env
    given by ``set_env`` or ``VecNormalize.load`` gets it too).

    The env's ``step_wait`` is replaced on the instance (bound to it, so a deep copy steps its own envs) instead of
    a ``VecEnvWrapper`` being inserted: SB3's ``sync_envs_normalization`` (used by ``EvalCallback``) walks the
    training and evaluation chains level by level and rejects a training chain with a wrapper the evaluation env
    lacks. VecNormalize itself is left unchanged, so it pickles (``VecNormalize.save``) as before.
    """
    venv = vec_normalize.venv
    current = vars(venv).get("step_wait")
    if isinstance(current, MethodType) and current.__func__ is step_wait:
        return
    venv.step_wait = MethodType(step_wait, venv)  # type: ignore[method-assign]
