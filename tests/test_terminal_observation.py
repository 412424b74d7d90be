"""Terminal observations of truncated steps under VecNormalize (issue 41, item 10): the replay keeps the original
one, also where VecNormalize's ``clip_obs`` cut its normalised copy in ``info["terminal_observation"]``."""

import copy
import pickle

import gymnasium as gym
import numpy as np
from gymnasium import spaces
from stable_baselines3.common.vec_env import DummyVecEnv, VecNormalize, sync_envs_normalization

from sb3_offppo import OffPolicyPPO
from sb3_offppo.terminal_observation import ORIGINAL_TERMINAL_OBSERVATION_KEY, keep_original_terminal_observations

EPISODE = 8
TERMINAL_OBS = np.array([1000.0, -0.5], dtype=np.float32)


class FarTerminalEnv(gym.Env):
    """Observations ``[0.01 t, 0.1]`` on steps before the last; the last step of each ``EPISODE``-step episode is
    truncated with observation ``TERMINAL_OBS``, whose first component normalises to far beyond ``clip_obs`` (the
    running statistics never see it: VecNormalize updates them with the reset observation that replaces it)."""

    observation_space = spaces.Box(-np.inf, np.inf, shape=(2,), dtype=np.float32)
    action_space = spaces.Box(-1.0, 1.0, shape=(1,), dtype=np.float32)

    def __init__(self) -> None:
        self.t = 0

    def _obs(self) -> np.ndarray:
        return np.array([0.01 * self.t, 0.1], dtype=np.float32)

    def reset(self, *, seed: int | None = None, options: dict | None = None) -> tuple[np.ndarray, dict]:
        super().reset(seed=seed)
        self.t = 0
        return self._obs(), {}

    def step(self, action: np.ndarray) -> tuple[np.ndarray, float, bool, bool, dict]:
        self.t += 1
        truncated = self.t == EPISODE
        obs = TERMINAL_OBS.copy() if truncated else self._obs()
        return obs, float(-np.abs(action).sum()), False, truncated, {}


def make_env(**normalize_kwargs: float) -> VecNormalize:
    return VecNormalize(DummyVecEnv([FarTerminalEnv, FarTerminalEnv]), **normalize_kwargs)


def test_replay_keeps_terminal_observation_beyond_the_clip() -> None:
    env = make_env(clip_obs=10.0)
    model = OffPolicyPPO("MlpPolicy", env, n_steps=2 * EPISODE, batch_size=16, n_epochs=1, seed=0)
    model.learn(2 * 2 * 2 * EPISODE)  # 2 rollouts of 2 episodes in each of 2 envs
    stored = model.replay_buffer.terminal_observations
    assert len(stored) == 2 * 2 * 2
    # Without the original kept, the replay holds unnormalize_obs(clip(normalize_obs(TERMINAL_OBS))): first
    # component about 0.27, not 1000.
    for obs in stored.values():
        np.testing.assert_array_equal(obs, TERMINAL_OBS)
    # The update normalises it with the current statistics, as every stored observation.
    batch = model.replay_buffer.sample_segments(np.array([0]), np.array([0]), 2 * EPISODE, current_rollout=1, env=env)
    np.testing.assert_allclose(batch.terminal_observations.numpy(), env.normalize_obs(np.stack([TERMINAL_OBS] * 2)))


def test_original_terminal_observation_in_infos_and_idempotent() -> None:
    env = make_env(clip_obs=10.0)
    keep_original_terminal_observations(env)
    keep_original_terminal_observations(env)
    env.reset()
    for _ in range(EPISODE):
        _, _, dones, infos = env.step(np.zeros((2, 1), dtype=np.float32))
    assert dones.all()
    for info in infos:
        np.testing.assert_array_equal(info[ORIGINAL_TERMINAL_OBSERVATION_KEY], TERMINAL_OBS)
        assert info["terminal_observation"][0] == 10.0  # VecNormalize's own copy: normalised and clipped


def test_eval_sync_and_pickling_unaffected() -> None:
    """The env chain is unchanged: SB3's ``sync_envs_normalization`` (EvalCallback) walks the training and eval
    chains level by level and would reject a wrapper the eval env lacks; VecNormalize pickles as before."""
    env, eval_env = make_env(), make_env()
    OffPolicyPPO("MlpPolicy", env, n_steps=EPISODE, batch_size=16, n_epochs=1, seed=0).learn(EPISODE)
    assert type(env.venv) is DummyVecEnv
    sync_envs_normalization(env, eval_env)
    np.testing.assert_array_equal(eval_env.obs_rms.mean, env.obs_rms.mean)
    restored = pickle.loads(pickle.dumps(env))
    assert "step_wait" not in vars(restored) and restored.venv is None
    # A copy of the env below keeps the original terminal observation and steps its own envs.
    below = copy.deepcopy(env.venv)
    below.reset()
    for _ in range(EPISODE):
        _, _, _, infos = below.step(np.zeros((2, 1), dtype=np.float32))
    assert all(ORIGINAL_TERMINAL_OBSERVATION_KEY in info for info in infos)
    below.step(np.zeros((2, 1), dtype=np.float32))
    assert below.envs[0].t == 1 and env.venv.envs[0].t == 0
