"""The replay under VecNormalize (issue 39, item 3): raw observations and rewards stored, normalised with the current
statistics at each update; a model saved with its statistics and its replay continues exactly as if uninterrupted."""

import pathlib
import random
import warnings
from typing import Any

import gymnasium as gym
import numpy as np
import pytest
import torch as th
from gymnasium import spaces
from stable_baselines3.common.callbacks import BaseCallback
from stable_baselines3.common.env_util import make_vec_env
from stable_baselines3.common.vec_env import VecFrameStack, VecNormalize, VecTransposeImage

from sb3_offppo import OffPolicyPPO

# 3 rollouts of 64 steps in the replay, every stored sample in every update (the reuse configuration, small).
SETTINGS = dict(n_steps=64, batch_size=48, n_epochs=2, buffer_size=3 * 64, seed=0, device="cpu")


def normalized_env(seed: int) -> VecNormalize:
    return VecNormalize(make_vec_env("Pendulum-v1", n_envs=2, seed=seed), gamma=0.99)


def rng_state() -> dict[str, Any]:
    return {"python": random.getstate(), "numpy": np.random.get_state(), "torch": th.get_rng_state()}


def set_rng_state(state: dict[str, Any]) -> None:
    random.setstate(state["python"])
    np.random.set_state(state["numpy"])
    th.set_rng_state(state["torch"])


def test_replay_stores_raw_data_and_updates_normalise_it_with_the_current_statistics(
    monkeypatch: pytest.MonkeyPatch,
) -> None:
    env = normalized_env(seed=1)
    model = OffPolicyPPO("MlpPolicy", env, **SETTINGS)
    updates: list[Any] = []
    recompute = model._recompute_targets

    def spy(data: Any) -> Any:
        updates.append(data)  # what the update trains on
        return recompute(data)

    monkeypatch.setattr(model, "_recompute_targets", spy)
    model.learn(2 * 64 * 2)
    replay = model.replay_buffer
    rows = (replay._oldest_row() + np.arange(replay.size())) % replay.capacity  # oldest first, as sampling="all"
    stored, stored_rewards = replay.observations[rows], replay.rewards[rows]
    # Pendulum's raw observations are cos, sin in [-1, 1] and the angular velocity in [-8, 8]; normalised ones are
    # centred on the running mean: the stored ones are the raw ones.
    assert np.all(np.abs(stored[..., :2]) <= 1.0 + 1e-6) and np.abs(stored[..., 2]).max() > 1.0
    assert np.all(stored_rewards <= 0.0)  # Pendulum's raw rewards are costs, <= 0
    # The last update ran after the last env step, so with the statistics as they are now: VecNormalize's formulas
    # written out (obs: centred and scaled by obs_rms, clipped at clip_obs; rewards: scaled by ret_rms).
    expected_obs = np.clip((stored - env.obs_rms.mean) / np.sqrt(env.obs_rms.var + env.epsilon), -env.clip_obs, env.clip_obs)
    expected_rewards = np.clip(stored_rewards / np.sqrt(env.ret_rms.var + env.epsilon), -env.clip_reward, env.clip_reward)
    np.testing.assert_allclose(updates[-1].observations.numpy(), expected_obs, rtol=1e-5, atol=1e-6)
    np.testing.assert_allclose(updates[-1].rewards.numpy(), expected_rewards, rtol=1e-5, atol=1e-6)
    assert not np.allclose(expected_obs, stored)  # the statistics moved the data: the check can tell them apart
    env.close()


@pytest.mark.parametrize("fast_policy", [False, True])
def test_model_saved_with_its_statistics_and_replay_continues_exactly(
    fast_policy: bool, tmp_path: pathlib.Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    """Bit for bit on SB3's policy route. The fast route (sb3_offppo/fast_policy.py) computes on the flat-Adam layout,
    whose parameter views a loaded model only gets at its first update: its matrix products then round differently
    in the last bit (about 3e-8 here), so there the continued run equals the uninterrupted one to rounding."""
    monkeypatch.setattr(OffPolicyPPO, "use_fast_policy", fast_policy)
    exact = not fast_policy

    def assert_same(actual: Any, expected: Any) -> None:
        if exact:
            np.testing.assert_array_equal(actual, expected)
        else:
            np.testing.assert_allclose(actual, expected, rtol=1e-5, atol=1e-6)

    # The uninterrupted run: 5 rollouts
    uninterrupted_env = normalized_env(seed=7)
    uninterrupted = OffPolicyPPO("MlpPolicy", uninterrupted_env, **SETTINGS).learn(5 * 64 * 2)

    # The same run stopped after 3 rollouts: model, replay, statistics and RNG state saved, everything deleted
    env = normalized_env(seed=7)
    model = OffPolicyPPO("MlpPolicy", env, **SETTINGS).learn(3 * 64 * 2)
    model.save(tmp_path / "model.zip")
    model.save_replay_buffer(tmp_path / "replay.pkl")
    env.save(str(tmp_path / "vecnormalize.pkl"))
    rng = rng_state()
    # SB3's VecNormalize does not save its running discounted return of the episodes in progress (__getstate__
    # drops it; load() starts it at zero, right for the fresh episodes the runner's resume starts). These episodes
    # go on, so it is carried over by hand.
    returns = env.returns.copy()
    raw_env = env.venv  # the episodes go on where they were (the runner resets instead: statistically the same)
    del model, env

    loaded_env = VecNormalize.load(str(tmp_path / "vecnormalize.pkl"), raw_env)
    loaded_env.returns = returns
    # force_reset=False: the model keeps its last observation, so the episodes in progress go on (SB3's default
    # resets the env on load)
    loaded = OffPolicyPPO.load(tmp_path / "model.zip", env=loaded_env, device="cpu", force_reset=False)
    loaded.load_replay_buffer(tmp_path / "replay.pkl")
    set_rng_state(rng)  # load() reseeds the generators from the saved seed, as SB3's does
    loaded.learn(2 * 64 * 2, reset_num_timesteps=False)

    assert loaded.num_timesteps == uninterrupted.num_timesteps == 5 * 64 * 2
    for key, value in uninterrupted.policy.state_dict().items():
        assert_same(loaded.policy.state_dict()[key].numpy(), value.numpy())
    assert_same(loaded.replay_buffer.observations, uninterrupted.replay_buffer.observations)
    assert_same(loaded.replay_buffer.behaviour_log_probs, uninterrupted.replay_buffer.behaviour_log_probs)
    assert_same(loaded.replay_buffer.rewards, uninterrupted.replay_buffer.rewards)
    for name in ("obs_rms", "ret_rms"):
        stats, expected = getattr(loaded_env, name), getattr(uninterrupted_env, name)
        assert_same(stats.mean, expected.mean)
        assert_same(stats.var, expected.var)
        assert stats.count == expected.count
    assert_same(loaded.lr_scale, uninterrupted.lr_scale)
    loaded_env.close()
    uninterrupted_env.close()


class _ChannelImages(gym.Env):
    """36x36 HWC images whose channel c is 50 * (c + 1) everywhere but one moving pixel: a stored image whose channel
    axis were scrambled would show other values in a channel."""

    observation_space = spaces.Box(0, 255, (36, 36, 3), np.uint8)
    action_space = spaces.Discrete(2)

    def _obs(self) -> np.ndarray:
        image = np.broadcast_to(np.array([50, 100, 150], np.uint8), (36, 36, 3)).copy()
        image[self._t % 36, 0, :] = 255
        return image

    def reset(self, *, seed: int | None = None, options: dict | None = None) -> tuple[np.ndarray, dict]:
        super().reset(seed=seed)
        self._t = 0
        return self._obs(), {}

    def step(self, action: int) -> tuple[np.ndarray, float, bool, bool, dict]:
        self._t += 1
        return self._obs(), float(action), False, self._t >= 20, {}


class _SeenObservations(BaseCallback):
    """The observation each step's transition starts from, as the policy acted on it."""

    def __init__(self) -> None:
        super().__init__()
        self.seen: list[np.ndarray] = []

    def _on_rollout_start(self) -> None:
        self.pending = np.array(self.model._last_obs)

    def _on_step(self) -> bool:
        self.seen.append(self.pending)
        self.pending = np.array(self.locals["new_obs"])
        return True


def test_images_under_vecnormalize_are_stored_as_the_policy_saw_them() -> None:
    # SB3 wraps VecTransposeImage over the user's VecNormalize: VecNormalize's originals are HWC, the policy's CHW.
    env = VecNormalize(make_vec_env(_ChannelImages, n_envs=1, seed=0), norm_obs=False)
    model = OffPolicyPPO("CnnPolicy", env, n_steps=32, batch_size=16, n_epochs=1, buffer_size=64, seed=0)
    assert isinstance(model.get_env(), VecTransposeImage)
    seen = _SeenObservations()
    model.learn(64, callback=seen)
    stored = model.replay_buffer.observations[:64, 0]  # [steps, C, H, W]
    np.testing.assert_array_equal(stored, np.stack(seen.seen)[:, 0])
    for channel, value in enumerate((50, 100, 150)):
        assert set(np.unique(stored[:, channel])) == {value, 255}


def test_frames_stacked_over_vecnormalize_are_stored_as_the_policy_saw_them_with_a_warning() -> None:
    # rl-zoo3's order: VecNormalize, then VecFrameStack over it. The originals are single frames, the policy's four.
    env = VecFrameStack(VecNormalize(make_vec_env("Pendulum-v1", n_envs=2, seed=0), gamma=0.99), n_stack=4)
    model = OffPolicyPPO("MlpPolicy", env, n_steps=32, batch_size=16, n_epochs=1, buffer_size=3 * 64, seed=0)
    seen = _SeenObservations()
    with pytest.warns(UserWarning, match="VecNormalize outermost"):
        model.learn(3 * 64, callback=seen)
    replay = model.replay_buffer
    rows = (replay._oldest_row() + np.arange(replay.size())) % replay.capacity
    np.testing.assert_array_equal(replay.observations[rows], np.stack(seen.seen))
    assert replay.observations.shape[-1] == 12 and np.isfinite(model.last_update_stats["value_loss"])
    # VecNormalize outermost keeps the originals, renormalised at each update, and does not warn.
    outer = VecNormalize(VecFrameStack(make_vec_env("Pendulum-v1", n_envs=2, seed=0), n_stack=4), gamma=0.99)
    with warnings.catch_warnings():
        warnings.simplefilter("error", UserWarning)
        kept = OffPolicyPPO("MlpPolicy", outer, n_steps=32, batch_size=16, n_epochs=1, seed=0).learn(64)
    assert kept._original_observations_env() is outer
