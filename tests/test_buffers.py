"""The behaviour-aware replay: FIFO wrap-around, segments, truncation data, VecNormalize, Dict observations."""

import pickle

import gymnasium as gym
import numpy as np
import pytest
from gymnasium import spaces
from stable_baselines3.common.vec_env import DummyVecEnv, VecNormalize

from sb3_offppo.buffers import BehaviourReplayBuffer

OBS = spaces.Box(-np.inf, np.inf, (2,), np.float32)
ACT = spaces.Box(-1, 1, (1,), np.float32)


def fill(buffer: BehaviourReplayBuffer, n: int, start: int = 0, truncate_at: tuple[int, ...] = ()) -> None:
    """Write steps whose observation encodes (time, env): obs = [t, env]; reward = 10 t + env."""
    n_envs = buffer.n_envs
    for t in range(start, start + n):
        obs = np.array([[t, e] for e in range(n_envs)], dtype=np.float32)
        next_obs = np.array([[t + 1, e] for e in range(n_envs)], dtype=np.float32)
        truncated = np.array([t in truncate_at] * n_envs)
        terminal = [np.array([t + 0.5, e], dtype=np.float32) if truncated[e] else None for e in range(n_envs)]
        buffer.add(
            obs,
            np.full((n_envs, 1), t, dtype=np.float32),
            10.0 * t + np.arange(n_envs),
            np.full(n_envs, -t, dtype=np.float32),
            np.zeros(n_envs, bool),
            truncated,
            terminal,
            next_obs,
            rollout_id=t // 4,
        )


def test_fifo_wraps_around_and_keeps_time_order() -> None:
    buffer = BehaviourReplayBuffer(6 * 2, OBS, ACT, n_envs=2)
    assert buffer.capacity == 6
    fill(buffer, 10)  # steps 0..9; the replay keeps 4..9
    assert buffer.full and buffer.size() == 6
    segments = buffer.sample_segments(np.array([0, 0]), np.array([0, 1]), length=6, current_rollout=2)
    times = segments.observations[..., 0].numpy()
    np.testing.assert_array_equal(times, np.tile(np.arange(4, 10)[:, None], (1, 2)))
    np.testing.assert_array_equal(segments.observations[..., 1].numpy()[0], [0, 1])
    np.testing.assert_array_equal(segments.rewards.numpy()[:, 1], 10.0 * np.arange(4, 10) + 1)
    np.testing.assert_array_equal(segments.behaviour_log_probs.numpy()[:, 0], -np.arange(4, 10))
    # The successor of the newest step is the env's current observation.
    np.testing.assert_array_equal(segments.bootstrap_observations.numpy(), [[10, 0], [10, 1]])
    np.testing.assert_array_equal(segments.ages.numpy()[:, 0], 2 - np.arange(4, 10) // 4)


def test_segments_never_cross_the_write_head_or_columns() -> None:
    buffer = BehaviourReplayBuffer(8 * 3, OBS, ACT, n_envs=3)
    fill(buffer, 13)  # wrapped: oldest stored time is 5
    np.random.seed(0)
    for _ in range(50):
        starts, envs = buffer.segment_starts_uniform(length=3, n_per_env=4)
        seg = buffer.sample_segments(starts, envs, length=3, current_rollout=3)
        times = seg.observations[..., 0].numpy()
        columns = seg.observations[..., 1].numpy()
        # Consecutive times inside every segment (no jump across the head), one column per segment.
        np.testing.assert_array_equal(np.diff(times, axis=0), 1.0)
        assert (columns == columns[0]).all()
        np.testing.assert_array_equal(seg.bootstrap_observations.numpy()[:, 0], times[-1] + 1)
        assert times.min() >= 5 and times.max() <= 12
    # Every column gets the same number of segments.
    np.testing.assert_array_equal(np.bincount(envs), [4, 4, 4])
    with pytest.raises(ValueError, match="segments must lie within"):
        buffer.sample_segments(np.array([6]), np.array([0]), length=3, current_rollout=3)


def test_newest_segments_tile_the_last_rollout() -> None:
    buffer = BehaviourReplayBuffer(10, OBS, ACT, n_envs=1)
    fill(buffer, 14)
    starts, envs = buffer.segment_starts_newest(length=2, n_steps=4)
    seg = buffer.sample_segments(starts, envs, length=2, current_rollout=3)
    np.testing.assert_array_equal(np.sort(seg.observations[..., 0].numpy().ravel()), [10, 11, 12, 13])


def test_truncation_keeps_terminal_observation_until_overwritten() -> None:
    buffer = BehaviourReplayBuffer(5, OBS, ACT, n_envs=1)
    fill(buffer, 5, truncate_at=(2,))
    seg = buffer.sample_segments(np.array([0]), np.array([0]), length=5, current_rollout=1)
    np.testing.assert_array_equal(seg.truncated.numpy()[:, 0], [0, 0, 1, 0, 0])
    assert seg.truncated_index[0].tolist() == [2]
    np.testing.assert_array_equal(seg.terminal_observations.numpy(), [[2.5, 0]])
    fill(buffer, 3, start=5)  # overwrites times 0..2
    assert buffer.terminal_observations == {}
    seg = buffer.sample_segments(np.array([0]), np.array([0]), length=5, current_rollout=1)
    assert seg.truncated.sum() == 0 and seg.terminal_observations.shape == (0, 2)


def test_stream_break_cuts_the_newest_step() -> None:
    buffer = BehaviourReplayBuffer(8, OBS, ACT, n_envs=2)
    fill(buffer, 3)
    # Column 0 continues from the stored successor, column 1 was reset elsewhere.
    assert buffer.mark_stream_break(np.array([[3, 0], [99, 99]], dtype=np.float32)) == 1
    assert not buffer.truncated[2, 0] and buffer.truncated[2, 1]
    np.testing.assert_array_equal(buffer.terminal_observations[(2, 1)], [3, 1])
    assert buffer.mark_stream_break(np.array([[3, 0], [99, 99]], dtype=np.float32)) == 0


def test_vecnormalize_stores_raw_and_normalises_at_sampling_time() -> None:
    venv = VecNormalize(DummyVecEnv([lambda: gym.make("Pendulum-v1")]), gamma=0.9)
    venv.seed(0)
    buffer = BehaviourReplayBuffer(50, venv.observation_space, venv.action_space, n_envs=1)
    venv.reset()
    raw_obs = venv.get_original_obs()
    for _ in range(40):
        action = np.array([[0.5]], dtype=np.float32)
        venv.step(action)
        buffer.add(
            raw_obs,
            action,
            venv.get_original_reward(),
            np.zeros(1),
            np.zeros(1, bool),
            np.zeros(1, bool),
            [None],
            venv.get_original_obs(),
            0,
        )
        raw_obs = venv.get_original_obs()
    stored_obs = buffer.observations[:40, 0].copy()
    stored_rewards = buffer.rewards[:40, 0].copy()
    # Stored are the env's own numbers: Pendulum's cos/sin lie in [-1, 1], rewards in [-16.3, 0].
    assert np.abs(stored_obs[:, :2]).max() <= 1.0 + 1e-6 and (stored_rewards <= 0).all()
    seg = buffer.sample_segments(np.array([0]), np.array([0]), length=40, current_rollout=0, env=venv)
    np.testing.assert_allclose(seg.observations.numpy()[:, 0], venv.normalize_obs(stored_obs), rtol=1e-5, atol=1e-6)
    np.testing.assert_allclose(seg.rewards.numpy()[:, 0], venv.normalize_reward(stored_rewards), rtol=1e-5)
    # New statistics change what sampling returns, not what is stored.
    venv.obs_rms.mean += 1.0
    later = buffer.sample_segments(np.array([0]), np.array([0]), length=40, current_rollout=0, env=venv)
    np.testing.assert_array_equal(buffer.observations[:40, 0], stored_obs)
    assert not np.allclose(later.observations.numpy(), seg.observations.numpy())


def test_dict_observations() -> None:
    obs_space = spaces.Dict({"image": spaces.Box(0, 255, (3, 4, 4), np.uint8), "vec": spaces.Box(-1, 1, (2,))})
    buffer = BehaviourReplayBuffer(12, obs_space, spaces.Discrete(3), n_envs=2)
    for t in range(8):
        obs = {"image": np.full((2, 3, 4, 4), t, np.uint8), "vec": np.full((2, 2), t / 10, np.float32)}
        nxt = {"image": np.full((2, 3, 4, 4), t + 1, np.uint8), "vec": np.full((2, 2), (t + 1) / 10, np.float32)}
        truncated = np.array([t == 3, False])
        terminal = [{"image": np.full((3, 4, 4), 200, np.uint8), "vec": np.zeros(2, np.float32)} if t == 3 else None, None]
        buffer.add(obs, np.array([t % 3, 1]), np.ones(2), np.zeros(2), np.zeros(2, bool), truncated, terminal, nxt, 0)
    assert buffer.observations["image"].dtype == np.uint8
    seg = buffer.sample_segments(np.array([0, 0]), np.array([0, 1]), length=6, current_rollout=0)
    assert seg.observations["image"].shape == (6, 2, 3, 4, 4)
    np.testing.assert_array_equal(seg.observations["image"][:, 0, 0, 0, 0].numpy(), np.arange(2, 8))
    np.testing.assert_array_equal(seg.bootstrap_observations["image"][:, 0, 0, 0].numpy(), [8, 8])
    assert seg.terminal_observations["image"].shape == (1, 3, 4, 4)
    assert int(seg.terminal_observations["image"][0, 0, 0, 0]) == 200
    np.testing.assert_array_equal(seg.actions[:, 0, 0].numpy(), np.arange(2, 8) % 3)


def test_bad_sizes() -> None:
    with pytest.raises(ValueError, match="buffer_size"):
        BehaviourReplayBuffer(1, OBS, ACT, n_envs=2)
    buffer = BehaviourReplayBuffer(4, OBS, ACT, n_envs=1)
    fill(buffer, 2)
    with pytest.raises(ValueError, match="segment length"):
        buffer.segment_starts_uniform(length=3, n_per_env=1)


@pytest.mark.parametrize("rollouts", [2, 4])
def test_k_uniform_samples_per_update_use_each_transition_once_in_expectation(rollouts: int) -> None:
    """Why sampling='uniform' reuses no more data than PPO (docs, algorithm page, "Defaults"): each update draws
    K = n_steps steps of the replay as one segment at a uniform start and each rollout adds K, so
    a transition is used in exactly one update in expectation, wherever it sits in its rollout and
    whatever the replay size. Counted here on the real buffer over many updates."""
    n_steps, n_updates = 8, 4000
    buffer = BehaviourReplayBuffer(rollouts * n_steps, OBS, ACT, n_envs=1)
    np.random.seed(0)
    uses = np.zeros(n_updates * n_steps)
    for update in range(n_updates):
        fill(buffer, n_steps, start=update * n_steps)
        starts, envs = buffer.segment_starts_uniform(length=n_steps, n_per_env=1)
        segment = buffer.sample_segments(starts, envs, length=n_steps, current_rollout=update)
        np.add.at(uses, segment.observations[:, 0, 0].numpy().astype(int), 1)
    # Transitions that spent their whole life in the replay (not the first or last few rollouts).
    lived = uses[rollouts * n_steps : (n_updates - rollouts) * n_steps].reshape(-1, n_steps)
    np.testing.assert_allclose(lived.mean(axis=0), 1.0, atol=0.06)  # every position in the rollout
    assert lived.max() <= rollouts and lived.min() == 0  # used 0..rollouts times, 1 on average


@pytest.mark.parametrize(("rollouts", "n_envs", "length"), [(2, 1, 4), (3, 2, 2), (4, 1, 2), (3, 1, 8)])
def test_stratified_segments_use_every_transition_exactly_once(rollouts: int, n_envs: int, length: int) -> None:
    """sampling='stratified' (issue 30, item 2): every transition that stays its whole time in the replay is
    used in exactly one update, every full update takes one rollout's worth of steps per env, and the ages
    are spread as the groups say (np.array_split: 8 steps in blocks of 8 over 3 ages is one block at age 0)."""
    n_steps, n_updates = 8, 60
    buffer = BehaviourReplayBuffer(rollouts * n_steps * n_envs, OBS, ACT, n_envs=n_envs)
    np.random.seed(1)
    uses = np.zeros((n_updates * n_steps, n_envs), dtype=int)
    for update in range(n_updates):
        fill(buffer, n_steps, start=update * n_steps)
        starts, envs = buffer.segment_starts_stratified(length, n_steps, rollouts)
        segment = buffer.sample_segments(starts, envs, length=length, current_rollout=update)
        times = segment.observations[..., 0].numpy().astype(int)
        columns = segment.observations[..., 1].numpy().astype(int)
        np.add.at(uses, (times, columns), 1)
        if update >= rollouts:
            assert times.size == n_steps * n_envs  # K per update
    lived = uses[rollouts * n_steps : (n_updates - rollouts) * n_steps]
    np.testing.assert_array_equal(lived, 1)
    assert len(buffer.block_orders) <= rollouts  # orders of rollouts that left the replay are dropped


def test_stratified_segments_draw_nothing_for_a_one_rollout_replay() -> None:
    """A one-rollout replay is PPO's data; drawing no random numbers keeps PPO's minibatch stream."""
    buffer = BehaviourReplayBuffer(8, OBS, ACT, n_envs=1)
    fill(buffer, 8)
    np.random.seed(3)
    state = np.random.get_state()[1].copy()
    starts, _ = buffer.segment_starts_stratified(4, 8, 1)
    np.testing.assert_array_equal(np.sort(starts), [0, 4])
    np.testing.assert_array_equal(np.random.get_state()[1], state)


def test_stratified_block_orders_survive_pickling_and_old_replays_still_sample() -> None:
    import pickle

    buffer = BehaviourReplayBuffer(16, OBS, ACT, n_envs=1)
    fill(buffer, 8)
    np.random.seed(0)
    first, _ = buffer.segment_starts_stratified(2, 8, 2)
    restored = pickle.loads(pickle.dumps(buffer))
    fill(buffer, 8, start=8)
    fill(restored, 8, start=8)
    np.random.seed(5)
    a, _ = buffer.segment_starts_stratified(2, 8, 2)
    np.random.seed(5)
    b, _ = restored.segment_starts_stratified(2, 8, 2)
    np.testing.assert_array_equal(a, b)
    # The rollout of the first update is now one rollout old: its other half is used, none of the first.
    old = a[a < 8]
    assert set(old.tolist()).isdisjoint(first.tolist()) and len(old) == len(first) == 2
    del restored.__dict__["block_orders"]  # a replay pickled before the attribute existed
    starts, _ = restored.segment_starts_stratified(2, 8, 2)
    assert len(starts) == 4


def test_stratified_segment_length_must_divide_the_rollout() -> None:
    buffer = BehaviourReplayBuffer(16, OBS, ACT, n_envs=1)
    fill(buffer, 8)
    with pytest.raises(ValueError, match="segment length"):
        buffer.segment_starts_stratified(3, 8, 2)


class _LogMuSource:
    """Stands in for the acting route's deferred log mu: step t's log mu is -t, handed out oldest first."""

    def __init__(self, n_envs: int) -> None:
        self.n_envs, self.recorded, self.popped = n_envs, [], 0

    def record(self, t: int) -> None:
        self.recorded.append(np.full(self.n_envs, -t, dtype=np.float32))

    def pop(self, n: int) -> np.ndarray:
        out, self.recorded = np.stack(self.recorded[:n]), self.recorded[n:]
        self.popped += 1
        return out


def fill_deferred(buffer: BehaviourReplayBuffer, source: _LogMuSource, n: int, start: int = 0) -> None:
    """fill()'s steps, with log mu left to ``source``."""
    n_envs = buffer.n_envs
    for t in range(start, start + n):
        source.record(t)
        obs = np.array([[t, e] for e in range(n_envs)], dtype=np.float32)
        buffer.add(
            obs,
            np.full((n_envs, 1), t, dtype=np.float32),
            10.0 * t + np.arange(n_envs),
            None,
            np.zeros(n_envs, bool),
            np.zeros(n_envs, bool),
            [None] * n_envs,
            obs + np.array([1, 0], dtype=np.float32),
            rollout_id=t // 4,
        )


def test_deferred_log_mu_is_nan_until_flushed_then_the_sources() -> None:
    buffer = BehaviourReplayBuffer(8 * 2, OBS, ACT, n_envs=2)
    with pytest.raises(ValueError, match="behaviour_log_prob is None"):
        fill_deferred(buffer, _LogMuSource(2), 1)
    buffer = BehaviourReplayBuffer(8 * 2, OBS, ACT, n_envs=2)
    fill(buffer, 2)  # log mu given
    source = _LogMuSource(2)
    buffer.defer_log_probs(source)
    fill_deferred(buffer, source, 3, start=2)
    assert np.isnan(buffer.behaviour_log_probs[2:5]).all()  # never a stale or made-up value
    np.testing.assert_array_equal(buffer.behaviour_log_probs[:2, 0], [0, -1])
    buffer.flush_log_probs()
    np.testing.assert_array_equal(buffer.behaviour_log_probs[:5], -np.tile(np.arange(5)[:, None], (1, 2)))
    buffer.flush_log_probs()  # nothing pending: nothing done
    assert source.popped == 1
    # Sampling writes them first.
    fill_deferred(buffer, source, 2, start=5)
    segments = buffer.sample_segments(np.array([0]), np.array([1]), length=7, current_rollout=1)
    np.testing.assert_array_equal(segments.behaviour_log_probs.numpy()[:, 0], -np.arange(7))


def test_deferred_rows_are_flushed_before_the_ring_overwrites_them() -> None:
    buffer = BehaviourReplayBuffer(4, OBS, ACT, n_envs=1)
    source = _LogMuSource(1)
    buffer.defer_log_probs(source)
    fill_deferred(buffer, source, 10)  # 10 steps through 4 rows, never flushed by hand
    buffer.flush_log_probs()
    segments = buffer.sample_segments(np.array([0]), np.array([0]), length=4, current_rollout=2)
    np.testing.assert_array_equal(segments.observations[..., 0].numpy()[:, 0], np.arange(6, 10))
    np.testing.assert_array_equal(segments.behaviour_log_probs.numpy()[:, 0], -np.arange(6, 10))


def test_a_pickled_replay_holds_every_log_mu_and_old_pickles_still_load() -> None:
    buffer = BehaviourReplayBuffer(8, OBS, ACT, n_envs=1)
    source = _LogMuSource(1)
    buffer.defer_log_probs(source)
    fill_deferred(buffer, source, 5)
    copy = pickle.loads(pickle.dumps(buffer))
    np.testing.assert_array_equal(copy.behaviour_log_probs[:5, 0], -np.arange(5))
    np.testing.assert_array_equal(buffer.behaviour_log_probs[:5, 0], -np.arange(5))  # flushed, not only copied
    with pytest.raises(ValueError, match="behaviour_log_prob is None"):  # the source is not pickled
        fill_deferred(copy, _LogMuSource(1), 1, start=5)
    # A replay pickled before deferred log mu existed: no such attributes in its state.
    state = BehaviourReplayBuffer(8, OBS, ACT, n_envs=1).__getstate__()
    del state["_deferred"], state["_deferred_rows"]
    old = BehaviourReplayBuffer.__new__(BehaviourReplayBuffer)
    old.__setstate__(state)
    fill(old, 3)
    old.flush_log_probs()
    np.testing.assert_array_equal(old.behaviour_log_probs[:3, 0], [0, -1, -2])
