"""Behaviour-aware replay memory for Off-Policy PPO (paper Algorithm 1, "replay memory R").

Layout is time-major ``(time, env)``: ``capacity`` rows of ``n_envs`` columns, written FIFO one
row per environment step. Each column is one continuous stream of its env across rollouts, so
the successor of row ``i`` in column ``e`` is row ``i + 1`` of the same column, or, for the newest
row, :attr:`BehaviourReplayBuffer.next_observations` (the env's current observation). Where an
episode ended, the successor belongs to a new episode; the flags and the stored terminal
observation of truncated steps tell V-trace what to bootstrap from (docs/math.md, "V-trace targets").

Stored per step: the observation (the *original* one under VecNormalize), the sampled action
before clipping to the action bounds (the one whose log-probability was taken), the original
reward, ``log mu(a|s)``, ``terminated``, ``truncated``, and the index of the rollout that
collected it (for the data-age diagnostic). Observations and rewards are normalised at
sampling time with the statistics of that moment, as SB3's off-policy replay buffers do.
"""

import warnings
from typing import Any, NamedTuple, Protocol

import numpy as np
import torch as th
from gymnasium import spaces
from stable_baselines3.common.preprocessing import get_action_dim, get_obs_shape
from stable_baselines3.common.type_aliases import TensorDict
from stable_baselines3.common.vec_env import VecNormalize

Observation = np.ndarray | dict[str, np.ndarray]


class ReplaySegments(NamedTuple):
    """Contiguous segments drawn from the replay, time-major ``[L, B]`` (``L`` steps, ``B`` segments).

    :param observations: ``[L, B, *obs_shape]`` ``s_t`` (normalised with the current statistics).
    :param actions: ``[L, B, action_dim]`` stored (unclipped) actions ``a_t``.
    :param rewards: ``[L, B]`` ``r_t`` (normalised with the current statistics).
    :param behaviour_log_probs: ``[L, B]`` ``log mu(a_t|s_t)``.
    :param terminated: ``[L, B]`` float 0/1.
    :param truncated: ``[L, B]`` float 0/1.
    :param bootstrap_observations: ``[B, *obs_shape]`` the successor of each segment's last step.
    :param terminal_observations: ``[n_truncated, *obs_shape]`` terminal observations of the
        truncated steps, in the order of ``truncated_index``.
    :param truncated_index: ``(t, b)`` index arrays of the truncated steps.
    :param ages: ``[L, B]`` how many rollouts ago each step was collected (0 = newest).
    """

    observations: th.Tensor | TensorDict
    actions: th.Tensor
    rewards: th.Tensor
    behaviour_log_probs: th.Tensor
    terminated: th.Tensor
    truncated: th.Tensor
    bootstrap_observations: th.Tensor | TensorDict
    terminal_observations: th.Tensor | TensorDict
    truncated_index: tuple[np.ndarray, np.ndarray]
    ages: th.Tensor


def _storage_dtype(space: spaces.Space) -> np.dtype:
    # Float observations are kept in float32 (as SB3's RolloutBuffer does): MuJoCo returns
    # float64 and doubling the replay's memory buys nothing for float32 networks.
    dtype = np.dtype(space.dtype)
    return np.dtype(np.float32) if np.issubdtype(dtype, np.floating) else dtype


class DeferredLogProbs(Protocol):
    """What computes the log mu of rows added without it (sb3_offppo/fast_policy.py's acting route)."""

    def pop(self, n: int) -> np.ndarray: ...


class BehaviourReplayBuffer:
    """FIFO replay of ``(s, a, r, log mu, terminated, truncated)`` in ``(time, env)`` layout.

    :param buffer_size: capacity in transitions summed over envs (SB3's convention); each env
        column holds ``buffer_size // n_envs`` steps.
    :param observation_space: Box, Discrete, MultiDiscrete, MultiBinary, or a Dict of those.
    :param action_space: the action space.
    :param device: where sampled tensors go.
    :param n_envs: number of parallel envs (columns).
    """

    def __init__(
        self,
        buffer_size: int,
        observation_space: spaces.Space,
        action_space: spaces.Space,
        device: th.device | str = "cpu",
        n_envs: int = 1,
    ):
        if n_envs < 1:
            raise ValueError(f"n_envs must be >= 1, got {n_envs}")
        if buffer_size < n_envs:
            raise ValueError(f"buffer_size must be >= n_envs ({n_envs}) so that each env keeps a step, got {buffer_size}")
        self.observation_space = observation_space
        self.action_space = action_space
        self.device = th.device(device)
        self.n_envs = n_envs
        self.capacity = buffer_size // n_envs
        self.action_dim = get_action_dim(action_space)

        self.observations = self._allocate_observations(self.capacity)
        self.actions = np.zeros((self.capacity, n_envs, self.action_dim), dtype=np.float32)
        self.rewards = np.zeros((self.capacity, n_envs), dtype=np.float32)
        self.behaviour_log_probs = np.zeros((self.capacity, n_envs), dtype=np.float32)
        self.terminated = np.zeros((self.capacity, n_envs), dtype=bool)
        self.truncated = np.zeros((self.capacity, n_envs), dtype=bool)
        self.rollout_ids = np.zeros(self.capacity, dtype=np.int64)
        # Terminal observations are only needed for truncated steps, which are rare: a dict keyed
        # by (row, env) instead of a second observation array of the replay's size.
        self.terminal_observations: dict[tuple[int, int], Observation] = {}
        # Successor of the newest row of each column (the env's observation after the last step).
        self.next_observations: Observation | None = None
        # segment_starts_stratified: per rollout id, each env's order of that rollout's blocks (drawn once).
        self.block_orders: dict[int, np.ndarray] = {}
        self.pos = 0
        self.full = False
        # Rows added without their log mu, and what computes it (defer_log_probs): not pickled, flushed first.
        self._deferred: DeferredLogProbs | None = None
        self._deferred_rows: list[int] = []

    def __getstate__(self) -> dict[str, Any]:
        # A pickled replay (save_replay_buffer, a checkpoint, a deep copy) holds every row's log mu.
        self.flush_log_probs()
        state = self.__dict__.copy()
        state["_deferred"], state["_deferred_rows"] = None, []
        return state

    def __setstate__(self, state: dict[str, Any]) -> None:
        self.__dict__.update(state)
        # Replays pickled before deferred log mu existed.
        self.__dict__.setdefault("_deferred", None)
        self.__dict__.setdefault("_deferred_rows", [])

    # ------------------------------------------------------------------ storage helpers
    def _allocate_observations(self, rows: int) -> Observation:
        if isinstance(self.observation_space, spaces.Dict):
            return {
                key: np.zeros((rows, self.n_envs, *get_obs_shape(subspace)), dtype=_storage_dtype(subspace))
                for key, subspace in self.observation_space.spaces.items()
            }
        shape = get_obs_shape(self.observation_space)
        return np.zeros((rows, self.n_envs, *shape), dtype=_storage_dtype(self.observation_space))

    def _reshape_obs(self, obs: Observation, leading: tuple[int, ...]) -> Observation:
        """Reshape a batch of observations to ``leading + obs_shape`` (Discrete obs arrive flat)."""
        if isinstance(self.observation_space, spaces.Dict):
            assert isinstance(obs, dict)
            return {
                key: np.asarray(obs[key]).reshape(*leading, *get_obs_shape(subspace))
                for key, subspace in self.observation_space.spaces.items()
            }
        return np.asarray(obs).reshape(*leading, *get_obs_shape(self.observation_space))

    @staticmethod
    def _take(obs: Observation, index: Any) -> Observation:
        if isinstance(obs, dict):
            return {key: value[index] for key, value in obs.items()}
        return obs[index]

    @staticmethod
    def _stack(observations: list[Observation]) -> Observation:
        if observations and isinstance(observations[0], dict):
            return {key: np.stack([o[key] for o in observations]) for key in observations[0]}  # type: ignore[index]
        return np.stack(observations)  # type: ignore[arg-type]

    def size(self) -> int:
        """Number of stored steps per env column."""
        return self.capacity if self.full else self.pos

    def newest_rollout_steps(self, rollout_id: int) -> int:
        """How many of the newest rows (steps per env) rollout ``rollout_id`` collected: 0 unless it collected the
        newest row."""
        size = self.size()
        ids = self.rollout_ids[(self._oldest_row() + np.arange(size)) % self.capacity]  # oldest first
        others = np.flatnonzero(ids != rollout_id)
        return int(size - (others[-1] + 1 if others.size else 0))

    def renumber_rollouts(self, newest_id: int) -> None:
        """Shift every stored rollout id (and :attr:`block_orders`' keys) by one offset, so that the newest row's
        rollout gets ``newest_id``; a replay with nothing stored is left as it is. The ids' differences, and so
        the data ages, stay what they were."""
        if self.size() == 0:
            return
        shift = newest_id - int(self.rollout_ids[self._newest_row()])
        if shift == 0:
            return
        self.rollout_ids += shift
        orders = getattr(self, "block_orders", None)  # a replay pickled before this attribute existed
        if orders:
            self.block_orders = {rollout_id + shift: order for rollout_id, order in orders.items()}

    def _oldest_row(self) -> int:
        return self.pos if self.full else 0

    def _newest_row(self) -> int:
        return (self.pos - 1) % self.capacity

    # ------------------------------------------------------------------ writing
    def add(
        self,
        obs: Observation,
        action: np.ndarray,
        reward: np.ndarray,
        behaviour_log_prob: np.ndarray | None,
        terminated: np.ndarray,
        truncated: np.ndarray,
        terminal_observations: list[Observation | None],
        next_obs: Observation,
        rollout_id: int,
    ) -> None:
        """Store one step of every env (one row).

        :param obs: ``[n_envs, *obs_shape]`` ``s_t`` (original, un-normalised).
        :param action: ``[n_envs, action_dim]`` (or ``[n_envs]``) sampled, unclipped ``a_t``.
        :param reward: ``[n_envs]`` original ``r_t``.
        :param behaviour_log_prob: ``[n_envs]`` ``log mu(a_t|s_t)``; ``None``: computed later by the source
            given to :meth:`defer_log_probs` (the row holds NaN until :meth:`flush_log_probs`).
        :param terminated: ``[n_envs]`` bool.
        :param truncated: ``[n_envs]`` bool.
        :param terminal_observations: per env, the terminal observation of a truncated step, else None.
        :param next_obs: ``[n_envs, *obs_shape]`` the env's observation after the step (for a done
            env, the first observation of its next episode).
        :param rollout_id: index of the rollout that collected the step.
        """
        row = self.pos
        stored = self._reshape_obs(obs, (self.n_envs,))
        if isinstance(self.observations, dict):
            assert isinstance(stored, dict)
            for key in self.observations:
                self.observations[key][row] = stored[key]
        else:
            self.observations[row] = stored
        self.actions[row] = np.asarray(action).reshape(self.n_envs, self.action_dim)
        self.rewards[row] = np.asarray(reward).reshape(self.n_envs)
        if behaviour_log_prob is None:
            if self._deferred is None:
                raise ValueError("behaviour_log_prob is None, but no deferred log mu was set (defer_log_probs)")
            if len(self._deferred_rows) == self.capacity:  # the oldest deferred row is about to be overwritten
                self.flush_log_probs()
            self.behaviour_log_probs[row] = np.nan  # until flush_log_probs: never a stale value
            self._deferred_rows.append(row)
        else:
            self.behaviour_log_probs[row] = np.asarray(behaviour_log_prob).reshape(self.n_envs)
        self.terminated[row] = np.asarray(terminated).reshape(self.n_envs)
        self.truncated[row] = np.asarray(truncated).reshape(self.n_envs)
        self.rollout_ids[row] = rollout_id
        for env_idx in range(self.n_envs):
            self.terminal_observations.pop((row, env_idx), None)
            terminal_obs = terminal_observations[env_idx]
            if self.truncated[row, env_idx]:
                if terminal_obs is None:
                    raise ValueError(f"env {env_idx} was truncated but no terminal observation was given")
                self.terminal_observations[(row, env_idx)] = self._reshape_obs(terminal_obs, ())
        self.next_observations = self._copy_obs(self._reshape_obs(next_obs, (self.n_envs,)))
        self.pos = (self.pos + 1) % self.capacity
        if self.pos == 0:
            self.full = True

    def defer_log_probs(self, source: "DeferredLogProbs | None") -> None:
        """Rows added from now on with ``behaviour_log_prob=None`` take their log mu from ``source``, whose
        ``pop(n)`` gives the ``[n, n_envs]`` log mu of its ``n`` oldest steps, in the order they were added.
        Rows deferred to an earlier source are flushed first; ``None`` stops deferring."""
        self.flush_log_probs()
        self._deferred = source

    def flush_log_probs(self) -> None:
        """Write the log mu of every row added without it (a no-op when there is none)."""
        rows = self._deferred_rows
        if rows:
            assert self._deferred is not None
            self.behaviour_log_probs[rows] = self._deferred.pop(len(rows))
            self._deferred_rows = []

    @staticmethod
    def _copy_obs(obs: Observation) -> Observation:
        if isinstance(obs, dict):
            return {key: np.array(value, copy=True) for key, value in obs.items()}
        return np.array(obs, copy=True)

    def mark_stream_break(self, current_obs: Observation) -> int:
        """Cut each column whose env no longer continues from the stored successor.

        Called before collecting: if the env was reset or replaced since the last stored step
        (``learn(reset_num_timesteps=...)``, ``set_env``, a loaded replay), the next stored
        observation would not be the successor of the newest stored step. That step is then
        marked truncated, with its true successor as terminal observation, so V-trace
        bootstraps from it and cuts the trace, exactly as at a time limit.

        :param current_obs: ``[n_envs, *obs_shape]`` the env's current (original) observation.
        :return: the number of columns that were cut.
        """
        if self.size() == 0 or self.next_observations is None:
            return 0
        current = self._reshape_obs(current_obs, (self.n_envs,))
        row = self._newest_row()
        n_cut = 0
        for env_idx in range(self.n_envs):
            if self.terminated[row, env_idx] or self.truncated[row, env_idx]:
                continue
            stored = self._take(self.next_observations, env_idx)
            now = self._take(current, env_idx)
            if isinstance(stored, dict):
                assert isinstance(now, dict)
                same = all(np.array_equal(stored[key], now[key]) for key in stored)
            else:
                assert isinstance(now, np.ndarray)
                same = np.array_equal(stored, now)
            if not same:
                self.truncated[row, env_idx] = True
                self.terminal_observations[(row, env_idx)] = self._copy_obs(stored)
                n_cut += 1
        return n_cut

    # ------------------------------------------------------------------ reading
    def segment_starts_uniform(self, length: int, n_per_env: int) -> tuple[np.ndarray, np.ndarray]:
        """``n_per_env`` segment starts per column, uniform over ``[0, size - length]`` (logical time, oldest = 0).

        :return: ``(starts, env_indices)``, each ``[n_envs * n_per_env]``.
        """
        size = self.size()
        if not 1 <= length <= size:
            raise ValueError(f"segment length must be in [1, {size}] (stored steps per env), got {length}")
        if size == length:
            # One possible start: draw nothing, so the RNG stream matches PPO's (one-rollout replay).
            starts = np.zeros((self.n_envs, n_per_env), dtype=np.int64)
        else:
            starts = np.random.randint(0, size - length + 1, size=(self.n_envs, n_per_env))
        env_indices = np.repeat(np.arange(self.n_envs), n_per_env).reshape(self.n_envs, n_per_env)
        return starts.reshape(-1), env_indices.reshape(-1)

    def segment_starts_stratified(self, length: int, rollout_steps: int, n_ages: int) -> tuple[np.ndarray, np.ndarray]:
        """Starts of the segments that use every stored transition in exactly one update.

        Each rollout (the ``rollout_steps`` rows of a column collected together; the newest rollout is the
        newest ``rollout_steps`` rows, so every rollout must have all its rows: OffPolicyPPO completes a rollout that
        a callback stopped before it samples again) is cut into blocks of ``length``. When a rollout is first sampled, a
        permutation of its blocks is drawn for each env and kept in :attr:`block_orders` (saved with the
        replay); it splits the blocks into ``n_ages`` groups (``np.array_split``: sizes differ by at most one,
        the larger first). Group ``j`` is used in the update at which the rollout is ``j`` rollouts old. Over
        its stay in an ``n_ages``-rollout replay every block is used in exactly one update, and every update
        uses one group of each age: ``rollout_steps`` rows per env (fewer while the replay fills), about
        ``rollout_steps / n_ages`` of each age, as uniform sampling does in expectation.

        :param length: block (segment) length; must divide ``rollout_steps``.
        :param rollout_steps: rows per rollout (``n_steps``).
        :param n_ages: rollouts the replay holds (``capacity // rollout_steps``).
        :return: ``(starts, env_indices)`` in logical time (0 = oldest stored step).
        """
        if length < 1 or rollout_steps % length != 0:
            raise ValueError(f"segment length must divide the rollout's {rollout_steps} steps, got {length}")
        if n_ages < 1:
            raise ValueError(f"n_ages must be >= 1, got {n_ages}")
        n_blocks = rollout_steps // length
        bounds = np.cumsum([0, *(len(group) for group in np.array_split(np.arange(n_blocks), n_ages))])
        size = self.size()
        orders = getattr(self, "block_orders", None)  # a replay pickled before this attribute existed
        if orders is None:
            orders = self.block_orders = {}
        starts: list[np.ndarray] = []
        env_indices: list[np.ndarray] = []
        live_ids = set()
        for age in range(n_ages):
            first = size - (age + 1) * rollout_steps  # logical start of the rollout that is `age` old
            if first < 0:
                break
            rollout_id = int(self.rollout_ids[(self._oldest_row() + first) % self.capacity])
            live_ids.add(rollout_id)
            if rollout_id not in orders:
                # No draw where there is nothing to order, so a one-rollout replay keeps PPO's random stream.
                if n_ages == 1 or n_blocks == 1:
                    orders[rollout_id] = np.tile(np.arange(n_blocks), (self.n_envs, 1))
                else:
                    orders[rollout_id] = np.stack([np.random.permutation(n_blocks) for _ in range(self.n_envs)])
            blocks = orders[rollout_id][:, bounds[age] : bounds[age + 1]]  # [n_envs, this age's group]
            starts.append((first + blocks * length).reshape(-1))
            env_indices.append(np.repeat(np.arange(self.n_envs), blocks.shape[1]))
        for stale in set(orders) - live_ids:
            del orders[stale]
        if not starts:
            raise ValueError(f"the replay holds {size} steps per env, fewer than one rollout of {rollout_steps}")
        return np.concatenate(starts).astype(np.int64), np.concatenate(env_indices)

    def segment_starts_newest(self, length: int, n_steps: int) -> tuple[np.ndarray, np.ndarray]:
        """Starts of the ``n_steps // length`` segments that tile the newest ``n_steps`` steps of each column."""
        size = self.size()
        if n_steps > size or n_steps % length != 0:
            raise ValueError(f"cannot tile the newest {n_steps} of {size} steps with segments of {length}")
        per_env = np.arange(size - n_steps, size, length)
        starts = np.tile(per_env, self.n_envs)
        env_indices = np.repeat(np.arange(self.n_envs), len(per_env))
        return starts, env_indices

    def sample_segments(
        self,
        starts: np.ndarray,
        env_indices: np.ndarray,
        length: int,
        current_rollout: int,
        env: VecNormalize | None = None,
        normalize_observations: bool = True,
    ) -> ReplaySegments:
        """Gather segments ``[start, start + length)`` of the given columns as ``[L, B]`` tensors.

        :param starts: ``[B]`` logical start times (0 = oldest stored step).
        :param env_indices: ``[B]`` env column of each segment.
        :param length: ``L``.
        :param current_rollout: index of the newest rollout, for ``ages``.
        :param env: VecNormalize whose current statistics normalise observations and rewards.
        :param normalize_observations: with ``env``, whether the stored observations are its original ones (to be
            normalised now) or already the policy's (stored as it saw them); rewards are normalised either way.
        """
        self.flush_log_probs()
        size = self.size()
        if np.any(starts < 0) or np.any(starts + length > size):
            raise ValueError(f"segments must lie within the {size} stored steps per env")
        oldest = self._oldest_row()
        logical = starts[None, :] + np.arange(length)[:, None]  # [L, B]
        rows = (oldest + logical) % self.capacity  # [L, B]
        cols = np.broadcast_to(env_indices[None, :], rows.shape)  # [L, B]

        observations = self._take(self.observations, (rows, cols))  # [L, B, *obs_shape]
        # Successor of each segment's last step: the next stored row, or the env's current obs.
        end = starts + length  # [B] logical index of the successor
        assert self.next_observations is not None
        inside = end < size
        bootstrap = self._take(self.next_observations, env_indices)  # [B, *obs_shape], copy
        if np.any(inside):
            inside_rows = (oldest + end[inside]) % self.capacity
            stored_next = self._take(self.observations, (inside_rows, env_indices[inside]))
            if isinstance(bootstrap, dict):
                assert isinstance(stored_next, dict)
                for key in bootstrap:
                    bootstrap[key][inside] = stored_next[key]
            else:
                bootstrap[inside] = stored_next

        truncated = self.truncated[rows, cols]  # [L, B]
        t_index, b_index = np.nonzero(truncated)
        terminal_list = [
            self.terminal_observations[(int(rows[t, b]), int(cols[t, b]))] for t, b in zip(t_index, b_index, strict=True)
        ]
        if terminal_list:
            terminal = self._stack(terminal_list)
        else:
            terminal = self._take(self._allocate_observations(0), (slice(None), 0))  # [0, *obs_shape]

        rewards = self.rewards[rows, cols]
        if env is not None:
            if normalize_observations:
                observations = env.normalize_obs(observations)
                bootstrap = env.normalize_obs(bootstrap)
                if terminal_list:
                    terminal = env.normalize_obs(terminal)
            rewards = env.normalize_reward(rewards).astype(np.float32)

        ages = current_rollout - self.rollout_ids[rows]
        return ReplaySegments(
            observations=self._to_torch_obs(observations),
            actions=self._to_torch(self.actions[rows, cols]),
            rewards=self._to_torch(rewards),
            behaviour_log_probs=self._to_torch(self.behaviour_log_probs[rows, cols]),
            terminated=self._to_torch(self.terminated[rows, cols].astype(np.float32)),
            truncated=self._to_torch(truncated.astype(np.float32)),
            bootstrap_observations=self._to_torch_obs(bootstrap),
            terminal_observations=self._to_torch_obs(terminal),
            truncated_index=(t_index, b_index),
            ages=self._to_torch(ages.astype(np.float32)),
        )

    def _to_torch(self, array: np.ndarray) -> th.Tensor:
        return th.as_tensor(np.ascontiguousarray(array), device=self.device)

    def _to_torch_obs(self, obs: Observation) -> th.Tensor | TensorDict:
        if isinstance(obs, dict):
            return {key: self._to_torch(value) for key, value in obs.items()}
        return self._to_torch(obs)

    # ------------------------------------------------------------------ persistence checks
    def check_compatible(self, other: "BehaviourReplayBuffer") -> None:
        """Raise ``ValueError`` if ``other`` cannot replace this buffer (spaces, envs, capacity)."""
        if other.observation_space != self.observation_space:
            raise ValueError(
                f"replay observation space {other.observation_space} differs from the model's {self.observation_space}"
            )
        if other.action_space != self.action_space:
            raise ValueError(f"replay action space {other.action_space} differs from the model's {self.action_space}")
        if other.n_envs != self.n_envs:
            raise ValueError(f"replay has {other.n_envs} env columns, the model's env has {self.n_envs}")
        if other.capacity != self.capacity:
            warnings.warn(
                f"loaded replay holds {other.capacity} steps per env, the model was configured for {self.capacity}; "
                "keeping the loaded capacity"
            )


class NewestRollout:
    """The replay's newest rollout in the fields of SB3's ``RolloutBuffer``, for code written for PPO: what
    ``OffPolicyPPO.rollout_buffer`` returns (callbacks that read ``model.rollout_buffer`` in ``_on_rollout_end``).

    Read-only copies of the rows that rollout collected, ``[pos, n_envs, ...]`` as a ``RolloutBuffer``'s first
    ``pos`` rows (all ``buffer_size = n_steps`` of them once it is complete): ``observations``, ``actions`` (sampled,
    before the clip to the action bounds, as PPO stores them), ``rewards``, ``log_probs`` (``log mu``, PPO's
    ``log_probs``) and ``episode_starts``; ``size()``, ``pos``, ``full``, ``buffer_size``, ``n_envs`` and the spaces.
    Where PPO's differ: under VecNormalize the rewards and (where no wrapper above it changes the observation
    space: ``OffPolicyPPO._original_observations_env``) the observations are the original ones (the replay keeps
    those; PPO's are normalised), and a truncated step's reward is the env's (PPO adds ``gamma * V(terminal_obs)``).
    ``values``, ``returns``, ``advantages`` and ``get()`` do not exist: OffPolicyPPO computes values, V-trace targets
    and advantages at each update, for the data it draws from the whole replay; reading them raises
    ``AttributeError`` saying so, as does any other ``RolloutBuffer`` attribute.

    :param replay: the replay memory.
    :param rollout_id: the newest rollout's index.
    :param n_steps: steps per env of a rollout (``buffer_size``).
    :param first_episode_starts: ``[n_envs]`` whether the rollout's first observations start an episode (PPO's
        ``_last_episode_starts`` when the rollout began); ``None``: read from the replay's row before it, or all
        ``True`` where the replay holds none.
    """

    FIELDS = ("observations", "actions", "rewards", "log_probs", "episode_starts")
    _COMPUTED_AT_UPDATE = frozenset({"values", "returns", "advantages", "get", "compute_returns_and_advantage"})

    def __init__(
        self, replay: BehaviourReplayBuffer, rollout_id: int, n_steps: int, first_episode_starts: np.ndarray | None
    ) -> None:
        self._replay = replay
        self._first_episode_starts = first_episode_starts
        self.buffer_size = n_steps
        self.n_envs = replay.n_envs
        self.observation_space, self.action_space = replay.observation_space, replay.action_space
        self.obs_shape = get_obs_shape(replay.observation_space)
        self.action_dim = replay.action_dim
        self.device = replay.device
        self.pos = replay.newest_rollout_steps(rollout_id)
        self.full = self.pos == n_steps
        size = replay.size()
        self._rows = (replay._oldest_row() + np.arange(size - self.pos, size)) % replay.capacity  # [pos] oldest first
        self._previous_row = (self._rows[0] - 1) % replay.capacity if 0 < self.pos < size else None

    def size(self) -> int:
        """Rows per env collected so far (SB3's ``BaseBuffer.size``)."""
        return self.pos

    @property
    def observations(self) -> Observation:
        return self._replay._take(self._replay.observations, self._rows)

    @property
    def actions(self) -> np.ndarray:
        return self._replay.actions[self._rows]

    @property
    def rewards(self) -> np.ndarray:
        return self._replay.rewards[self._rows]

    @property
    def log_probs(self) -> np.ndarray:
        self._replay.flush_log_probs()  # rows whose log mu is computed for the whole rollout at once
        return self._replay.behaviour_log_probs[self._rows]

    @property
    def episode_starts(self) -> np.ndarray:
        """``[pos, n_envs]`` float 0/1: whether row ``t``'s observation starts an episode (the step before ended one)."""
        replay = self._replay
        done = replay.terminated[self._rows] | replay.truncated[self._rows]
        starts = np.ones((self.pos, self.n_envs), dtype=np.float32)
        starts[1:] = done[:-1]
        if self.pos and self._first_episode_starts is not None:
            starts[0] = self._first_episode_starts
        elif self._previous_row is not None:
            starts[0] = replay.terminated[self._previous_row] | replay.truncated[self._previous_row]
        return starts

    def __getattr__(self, name: str) -> Any:
        # Only for names the object lacks (Python looks here last); private and dunder names fail plainly.
        if name.startswith("_"):
            raise AttributeError(name)
        if name in self._COMPUTED_AT_UPDATE:
            raise AttributeError(
                f"OffPolicyPPO's rollout_buffer has no {name!r}: values, V-trace targets and advantages are computed "
                "at each update, for the data it draws from the whole replay (model.replay_buffer), with the networks "
                "of that moment; the update's statistics are in model.last_update_stats"
            )
        raise AttributeError(
            f"OffPolicyPPO's rollout_buffer has no {name!r}: it is a read-only view of the newest rollout in the replay "
            f"(model.replay_buffer), with {', '.join(self.FIELDS)}, size(), pos, full, buffer_size and n_envs"
        )
