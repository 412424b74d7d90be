"""SB3's per-algorithm test patterns for OffPolicyPPO: spaces, envs, callbacks, persistence, bad input."""

import io
import pathlib
import pickle
from typing import Any

import gymnasium as gym
import numpy as np
import pytest
import torch as th
from gymnasium import spaces
from stable_baselines3.common.callbacks import (
    BaseCallback,
    CallbackList,
    CheckpointCallback,
    EvalCallback,
    StopTrainingOnMaxEpisodes,
)
from stable_baselines3.common.env_util import make_vec_env
from stable_baselines3.common.envs import (
    FakeImageEnv,
    IdentityEnv,
    IdentityEnvBox,
    IdentityEnvMultiBinary,
    IdentityEnvMultiDiscrete,
    SimpleMultiObsEnv,
)
from stable_baselines3.common.evaluation import evaluate_policy
from stable_baselines3.common.torch_layers import BaseFeaturesExtractor
from stable_baselines3.common.vec_env import DummyVecEnv, SubprocVecEnv, VecNormalize

from sb3_offppo import OffPolicyPPO, TrainingDivergedError
from sb3_offppo.offppo import CallbackLocals

SMALL = dict(n_steps=32, batch_size=16, n_epochs=2, seed=0)
DATA = pathlib.Path(__file__).resolve().parent / "data"
PPO_TRAIN_KEYS = {
    "train/entropy_loss",
    "train/policy_gradient_loss",
    "train/value_loss",
    "train/approx_kl",
    "train/clip_fraction",
    "train/loss",
    "train/explained_variance",
    "train/n_updates",
    "train/clip_range",
}
OFF_POLICY_KEYS = {
    "train/kl_pi_old_pi_new",
    "train/ess",
    "train/weight_q05",
    "train/weight_q50",
    "train/weight_q95",
    "train/weight_max",
    "train/data_age",
    "train/rho_clip_fraction",
}


@pytest.mark.parametrize(
    "env",
    [
        IdentityEnv(4),
        IdentityEnvBox(),
        IdentityEnvMultiDiscrete(3),
        IdentityEnvMultiBinary(3),
    ],
    ids=["discrete", "box", "multidiscrete", "multibinary"],
)
def test_every_action_space_trains_off_policy(env: gym.Env) -> None:
    model = OffPolicyPPO("MlpPolicy", env, buffer_size=96, **SMALL).learn(160)
    stats = model.last_update_stats
    # By the last update the replay holds older rollouts: data age > 0, weights differ from 1. (The ESS
    # of weights within 1e-3 of 1 can round to 1.0 in float32, hence <= 1.)
    assert stats["data_age"] > 0
    assert stats["weight_max"] > 1.0 and 0 < stats["ess"] <= 1.0
    assert stats["kl_pi_old_pi_new"] > 0
    assert set(model.logger.name_to_value) >= PPO_TRAIN_KEYS | OFF_POLICY_KEYS


def _policy_params(model: OffPolicyPPO) -> list[th.Tensor]:
    return [p.detach().clone() for p in model.policy.parameters()]


def _moved(before: list[th.Tensor], model: OffPolicyPPO) -> bool:
    """Some parameter changed, and every one is finite: the updates trained the networks."""
    after = list(model.policy.parameters())
    assert all(th.isfinite(p).all() for p in after)
    return any(not th.equal(a, b) for a, b in zip(before, after, strict=True))


def test_image_and_dict_observations() -> None:
    image_env = FakeImageEnv(screen_height=36, screen_width=36, n_channels=1)
    image = OffPolicyPPO("CnnPolicy", image_env, policy_kwargs=dict(features_extractor_kwargs=dict(features_dim=16)), **SMALL)
    before = _policy_params(image)
    image.learn(64)
    # Images are stored as they come (uint8, channel first after SB3's transpose), one row per step.
    stored = image.replay_buffer.observations
    assert stored.dtype == np.uint8 and stored.shape[1:] == (1, 1, 36, 36)
    assert image.last_update_stats["n_samples"] > 0 and _moved(before, image)
    dict_env = SimpleMultiObsEnv(random_start=True)
    model = OffPolicyPPO("MultiInputPolicy", dict_env, **SMALL)
    before = _policy_params(model)
    model.learn(96)
    assert isinstance(model.replay_buffer.observations, dict)
    assert model.replay_buffer.observations["img"].dtype == np.uint8
    assert model.last_update_stats["n_samples"] > 0 and _moved(before, model)


@pytest.mark.parametrize("vec_env_cls", [DummyVecEnv, SubprocVecEnv])
def test_several_envs(vec_env_cls: type) -> None:
    env = make_vec_env("CartPole-v1", n_envs=2, seed=0, vec_env_cls=vec_env_cls)
    model = OffPolicyPPO("MlpPolicy", env, buffer_size=4 * 2 * 32, **SMALL).learn(3 * 2 * 32)
    assert model.num_timesteps == 192
    assert model.replay_buffer.size() == 96 and model.replay_buffer.n_envs == 2
    env.close()


def test_vecnormalize_replay_holds_original_data() -> None:
    env = VecNormalize(make_vec_env("Pendulum-v1", n_envs=2, seed=1), gamma=0.99)
    model = OffPolicyPPO("MlpPolicy", env, gamma=0.99, **SMALL).learn(128)
    stored = model.replay_buffer.observations
    # Original Pendulum observations: cos, sin in [-1, 1]; normalised ones would leave that range.
    assert np.abs(stored[..., :2]).max() <= 1.0 + 1e-6
    assert (model.replay_buffer.rewards <= 0).all()
    assert np.isfinite(model.last_update_stats["value_loss"])


class CountingCallback(BaseCallback):
    def __init__(self) -> None:
        super().__init__()
        self.steps = self.rollout_starts = self.rollout_ends = self.training_starts = self.training_ends = 0

    def _on_training_start(self) -> None:
        self.training_starts += 1

    def _on_rollout_start(self) -> None:
        self.rollout_starts += 1

    def _on_step(self) -> bool:
        self.steps += 1
        return True

    def _on_rollout_end(self) -> None:
        self.rollout_ends += 1

    def _on_training_end(self) -> None:
        self.training_ends += 1


def test_callback_counts_and_sb3_callbacks(tmp_path: pathlib.Path) -> None:
    env = make_vec_env("CartPole-v1", n_envs=2, seed=0)
    counter = CountingCallback()
    eval_cb = EvalCallback(
        make_vec_env("CartPole-v1", n_envs=1, seed=1), eval_freq=32, n_eval_episodes=2, log_path=str(tmp_path)
    )
    checkpoint = CheckpointCallback(save_freq=64, save_path=str(tmp_path / "ckpt"))
    model = OffPolicyPPO("MlpPolicy", env, **SMALL)
    model.learn(4 * 64, callback=[counter, eval_cb, checkpoint], progress_bar=True)
    assert counter.steps == 4 * 32  # on_step once per vectorised step
    assert counter.rollout_starts == counter.rollout_ends == 4
    assert counter.training_starts == counter.training_ends == 1
    assert (tmp_path / "evaluations.npz").exists()
    assert len(list((tmp_path / "ckpt").glob("*.zip"))) == 2


def test_stop_training_callback_leaves_a_consistent_replay() -> None:
    env = make_vec_env("CartPole-v1", n_envs=1, seed=0)
    stop = StopTrainingOnMaxEpisodes(max_episodes=2)
    model = OffPolicyPPO("MlpPolicy", env, **SMALL).learn(10_000, callback=stop)
    assert model.num_timesteps < 10_000
    # Every env step taken was stored (the stop came after storing).
    assert model.replay_buffer.size() == min(model.num_timesteps, model.replay_buffer.capacity)
    model.learn(64, reset_num_timesteps=False)


def test_tensorboard_and_reset_num_timesteps(tmp_path: pathlib.Path) -> None:
    model = OffPolicyPPO("MlpPolicy", "CartPole-v1", tensorboard_log=str(tmp_path), **SMALL)
    model.learn(64, tb_log_name="run")
    model.learn(64, tb_log_name="run", reset_num_timesteps=False)
    assert model.num_timesteps == 128
    assert list(tmp_path.glob("run_1/events.out.tfevents.*"))


def test_new_learn_call_cuts_the_replay_stream() -> None:
    model = OffPolicyPPO("MlpPolicy", "Pendulum-v1", buffer_size=128, **SMALL).learn(64)
    newest = (model.replay_buffer.pos - 1) % model.replay_buffer.capacity
    assert not model.replay_buffer.truncated[newest, 0]
    model.learn(32)  # reset_num_timesteps=True resets the env: the stored stream ends there
    assert model.replay_buffer.truncated[newest, 0]
    assert (newest, 0) in model.replay_buffer.terminal_observations


def test_save_load_parity(tmp_path: pathlib.Path) -> None:
    model = OffPolicyPPO(
        "MlpPolicy", "Pendulum-v1", sampling="newest_plus_uniform", weight_cap=5.0, advantage_normalization="weighted", **SMALL
    ).learn(96)
    obs = np.stack([model.observation_space.sample() for _ in range(20)])
    expected, _ = model.predict(obs, deterministic=True)
    model.save(tmp_path / "model.zip")
    loaded = OffPolicyPPO.load(tmp_path / "model.zip")  # no env
    actions, _ = loaded.predict(obs, deterministic=True)
    np.testing.assert_array_equal(actions, expected)
    assert (loaded.sampling, loaded.weight_cap, loaded.n_steps) == ("newest_plus_uniform", 5.0, 32)
    assert loaded.advantage_normalization == "weighted"
    loaded.set_env(make_vec_env("Pendulum-v1", n_envs=1, seed=3))
    loaded.learn(64, reset_num_timesteps=False)
    assert loaded.num_timesteps == 96 + 64


def test_model_saved_before_advantage_normalization_loads_with_the_plain_mean(tmp_path: pathlib.Path) -> None:
    model = OffPolicyPPO("MlpPolicy", "Pendulum-v1", advantage_normalization="weighted", **SMALL)
    del model.advantage_normalization  # what a file saved before the parameter existed lacks
    model.save(tmp_path / "old.zip")
    loaded = OffPolicyPPO.load(tmp_path / "old.zip", env=make_vec_env("Pendulum-v1", n_envs=1, seed=3))
    assert loaded.advantage_normalization == "unweighted"  # the behaviour the file was trained with
    loaded.learn(64)
    with open(tmp_path / "old.zip", "rb") as stream:  # a stream, as SB3's load accepts
        assert OffPolicyPPO.load(stream).advantage_normalization == "unweighted"
    # An explicit argument still overrides, as SB3's load's kwargs do.
    assert OffPolicyPPO.load(tmp_path / "old.zip", advantage_normalization="weighted").advantage_normalization == "weighted"


def test_model_saved_by_0_3_loads_with_the_settings_it_was_trained_with() -> None:
    # tests/data/offppo_0.3.0_pendulum.zip: saved by sb3_offppo 0.3.0 (OffPolicyPPO("MlpPolicy", "Pendulum-v1",
    # n_steps=32, batch_size=16, n_epochs=2, seed=0, policy_kwargs=dict(net_arch=[8])).learn(96)), every replay and
    # step-size choice at 0.3's default. 0.4's defaults differ in each of them; the file must keep its own.
    env = make_vec_env("Pendulum-v1", n_envs=1, seed=3)
    loaded = OffPolicyPPO.load(DATA / "offppo_0.3.0_pendulum.zip", env=env)
    assert (loaded.sampling, loaded.lr_adaptation, loaded.buffer_size, loaded.clip_range(1.0)) == (
        "stratified",
        None,
        None,
        0.2,
    )
    assert loaded.replay_buffer.capacity == 2 * 32  # buffer_size=None meant 2 rollouts in 0.3 (3 since 0.4)
    obs = np.linspace(-1, 1, 9).reshape(3, 3).astype(np.float32)
    actions, _ = loaded.predict(obs, deterministic=True)  # what 0.3.0 predicted before saving
    np.testing.assert_allclose(actions[:, 0], [0.000726024154573679, -0.005425307899713516, -0.00939329992979765], rtol=1e-6)
    loaded.learn(64, reset_num_timesteps=False)
    assert loaded.lr_scale == 1.0 and loaded.replay_buffer.capacity == 64
    # Saved again by 0.4, it keeps the 2 rollouts; a new model's None means 3.
    buffer = io.BytesIO()
    loaded.save(buffer)
    buffer.seek(0)
    assert OffPolicyPPO.load(buffer, env=env).replay_buffer.capacity == 64
    assert OffPolicyPPO("MlpPolicy", env, **SMALL).replay_buffer.capacity == 3 * 32


def test_model_saved_before_the_step_size_rule_loads_without_one(tmp_path: pathlib.Path) -> None:
    model = OffPolicyPPO("MlpPolicy", "Pendulum-v1", lr_adaptation=None, **SMALL)
    del model.lr_adaptation  # what a file saved before the parameter existed lacks
    model.save(tmp_path / "old.zip")
    assert OffPolicyPPO.load(tmp_path / "old.zip").lr_adaptation is None  # not 0.4's default "tv"
    assert OffPolicyPPO.load(tmp_path / "old.zip", lr_adaptation="kl").lr_adaptation == "kl"


def test_replay_buffer_round_trip_and_bad_files(tmp_path: pathlib.Path) -> None:
    model = OffPolicyPPO("MlpPolicy", "CartPole-v1", buffer_size=4 * 32, **SMALL).learn(96)
    model.save_replay_buffer(tmp_path / "replay.pkl")
    model.save(tmp_path / "model.zip")

    resumed = OffPolicyPPO.load(tmp_path / "model.zip", env=make_vec_env("CartPole-v1", n_envs=1, seed=5))
    resumed.load_replay_buffer(tmp_path / "replay.pkl")
    np.testing.assert_array_equal(resumed.replay_buffer.observations, model.replay_buffer.observations)
    assert resumed.replay_buffer.size() == 96
    resumed.learn(32, reset_num_timesteps=False)
    assert resumed.replay_buffer.size() == 128
    assert resumed.last_update_stats["data_age"] > 0

    before = resumed.replay_buffer
    (tmp_path / "garbage.pkl").write_bytes(b"not a pickle at all")
    with pytest.raises(ValueError, match="could not read a replay buffer"):
        resumed.load_replay_buffer(tmp_path / "garbage.pkl")
    with open(tmp_path / "foreign.pkl", "wb") as file:
        pickle.dump({"a": 1}, file)
    with pytest.raises(ValueError, match="not a BehaviourReplayBuffer"):
        resumed.load_replay_buffer(tmp_path / "foreign.pkl")
    other = OffPolicyPPO("MlpPolicy", "Pendulum-v1", **SMALL).learn(32)
    other.save_replay_buffer(tmp_path / "pendulum.pkl")
    with pytest.raises(ValueError, match="observation space"):
        resumed.load_replay_buffer(tmp_path / "pendulum.pkl")
    assert resumed.replay_buffer is before


def test_corrupted_or_foreign_model_file_raises(tmp_path: pathlib.Path) -> None:
    (tmp_path / "bad.zip").write_bytes(b"PK\x03\x04 broken")
    with pytest.raises(ValueError, match="could not read an OffPolicyPPO model"):
        OffPolicyPPO.load(tmp_path / "bad.zip")
    from stable_baselines3 import PPO

    ppo = PPO("MlpPolicy", "Pendulum-v1", n_steps=32, batch_size=16, seed=0).learn(64)
    ppo.save(tmp_path / "ppo.zip")
    with pytest.raises(ValueError, match=r"not saved by OffPolicyPPO.*set_parameters"):
        OffPolicyPPO.load(tmp_path / "ppo.zip")
    # The route the message names: PPO's weights in an OffPolicyPPO with the same policy act as PPO does.
    started = OffPolicyPPO("MlpPolicy", "Pendulum-v1", **SMALL)
    started.set_parameters(str(tmp_path / "ppo.zip"))
    observations = np.random.default_rng(0).uniform(-1, 1, (8, 3)).astype(np.float32)
    np.testing.assert_array_equal(
        started.predict(observations, deterministic=True)[0], ppo.predict(observations, deterministic=True)[0]
    )
    # A missing file is SB3's FileNotFoundError, for the model and the replay alike.
    with pytest.raises(FileNotFoundError):
        OffPolicyPPO.load(tmp_path / "no_such_model.zip")
    with pytest.raises(FileNotFoundError):
        started.load_replay_buffer(tmp_path / "no_such_replay.pkl")
    # A model saved to a stream loads from that stream.
    import io

    buffer = io.BytesIO()
    OffPolicyPPO("MlpPolicy", "Pendulum-v1", **SMALL).save(buffer)
    buffer.seek(0)
    assert OffPolicyPPO.load(buffer).n_steps == 32


def test_same_seed_same_result() -> None:
    def train() -> list[th.Tensor]:
        model = OffPolicyPPO("MlpPolicy", "Pendulum-v1", buffer_size=96, **SMALL).learn(160)
        return [p.detach().clone() for p in model.policy.parameters()]

    for a, b in zip(train(), train(), strict=True):
        assert th.equal(a, b)


def test_gsde_actions_within_bounds_and_replay_keeps_unclipped() -> None:
    model = OffPolicyPPO("MlpPolicy", "Pendulum-v1", use_sde=True, sde_sample_freq=4, **SMALL).learn(96)
    space = model.action_space
    obs = np.stack([space.sample() * 0 + model.observation_space.sample() for _ in range(50)])
    actions, _ = model.predict(obs, deterministic=False)
    assert np.all(actions >= space.low) and np.all(actions <= space.high)
    log_std = OffPolicyPPO("MlpPolicy", "Pendulum-v1", policy_kwargs=dict(log_std_init=1.0), **SMALL).learn(32)
    # With std e^1 some sampled actions exceed Pendulum's [-2, 2]; the replay keeps them as sampled.
    assert np.abs(log_std.replay_buffer.actions[:32]).max() > 2.0


def test_identity_env_is_solved() -> None:
    env = IdentityEnv(4, ep_length=32)
    model = OffPolicyPPO("MlpPolicy", env, n_steps=128, batch_size=32, learning_rate=3e-3, seed=1)
    model.learn(6_000)
    mean_reward, _ = evaluate_policy(model, env, n_eval_episodes=10, deterministic=True)
    assert mean_reward >= 0.9 * 32


@pytest.mark.parametrize(
    "kwargs, name",
    [
        (dict(n_steps=0), "n_steps"),
        (dict(batch_size=0), "batch_size"),
        (dict(n_epochs=0), "n_epochs"),
        (dict(batch_size=64, n_steps=32, sampling="stratified"), "batch_size"),  # above one update's samples
        (dict(batch_size=97, n_steps=32), "batch_size"),  # "all": above the replay's capacity (3 rollouts)
        (dict(buffer_size=16, n_steps=32), "buffer_size"),
        (dict(clip_range=0.0), "clip_range"),
        (dict(clip_range=-0.1), "clip_range"),
        (dict(clip_range_vf=0.0), "clip_range_vf"),
        (dict(gae_lambda=1.2), "gae_lambda"),
        (dict(gamma=-0.1), "gamma"),
        (dict(rho_bar=0.0), "rho_bar"),
        (dict(c_bar=-1.0), "c_bar"),
        (dict(weight_cap=0.0), "weight_cap"),
        (dict(sampling="random"), "sampling"),
        (dict(advantage="td"), "advantage"),
        (dict(advantage_normalization="mean"), "advantage_normalization"),
        (dict(segment_length=5, n_steps=32), "segment_length"),
        (dict(batch_size=1, n_steps=32), "batch_size"),
        (dict(learning_rate=-1.0), "learning_rate"),
        (dict(target_kl=0.0), "target_kl"),
        (dict(lr_adaptation="entropy"), "lr_adaptation"),
        (dict(lr_adaptation="kl", lr_adaptation_factor=1.0), "lr_adaptation_factor"),
        (dict(lr_adaptation="kl", lr_target=-0.01), "lr_target"),
        (dict(lr_adaptation="tv", lr_bounds=(1e-2, 1e-6)), "lr_bounds"),
        (dict(lr_adaptation="tv", lr_bounds=(0.0, 1e-2)), "lr_bounds"),
        (dict(lr_adaptation=None, lr_target=0.01), "lr_target"),  # a target without a rule to use it
        (dict(lr_adaptation="tv", lr_target=0.0), "lr_target"),  # the default rule
        (dict(gamma=float("nan")), "gamma"),
        (dict(learning_rate=float("inf")), "learning_rate"),
        (dict(clip_range=float("inf")), "clip_range"),
        (dict(max_grad_norm=float("nan")), "max_grad_norm"),  # inf is allowed there (no clipping), nan is not
        (dict(batch_size=np.bool_(True)), "batch_size"),
        (dict(n_epochs=np.float64(2.0)), "n_epochs"),
        (dict(rollout_buffer_class=object), "rollout_buffer_class.*buffer_size"),  # PPO's: says what to use instead
        (dict(rollout_buffer_kwargs={}), "rollout_buffer_kwargs"),
    ],
)
def test_bad_arguments_raise_value_error_naming_the_parameter(kwargs: dict, name: str) -> None:
    params = {**dict(n_steps=32, batch_size=16), **kwargs}
    with pytest.raises(ValueError, match=name):
        OffPolicyPPO("MlpPolicy", "CartPole-v1", **params)


def test_numpy_numbers_are_taken_as_ppo_takes_them() -> None:
    # numpy scalars (a grid or an Optuna sampler gives them) train as the same Python numbers do.
    numpy_args = dict(n_steps=np.int64(32), batch_size=np.int32(16), n_epochs=np.int64(2), gamma=np.float32(0.99))
    python_args = dict(n_steps=32, batch_size=16, n_epochs=2, gamma=float(np.float32(0.99)))
    # The step-size rule's and the log-std bound's numbers too.
    rule = dict(lr_target=np.float32(0.02), lr_adaptation_factor=np.float32(1.5), log_std_change_limit=np.float32(0.1))
    numpy_args.update(lr_adaptation="tv", **rule)
    python_args.update(lr_adaptation="tv", **{name: float(value) for name, value in rule.items()})
    models = [OffPolicyPPO("MlpPolicy", "Pendulum-v1", seed=0, **args).learn(96) for args in (numpy_args, python_args)]
    assert type(models[0].batch_size) is int and type(models[0].gamma) is float
    assert all(type(getattr(models[0], name)) is float for name in rule)
    assert models[0].lr_scale != 1.0  # the rule acted
    for a, b in zip(models[0].policy.parameters(), models[1].policy.parameters(), strict=True):
        assert th.equal(a, b)


def test_infinite_bounds_mean_no_clip_no_truncation_and_no_early_stop() -> None:
    # inf where PPO takes it (max_grad_norm, target_kl) and where it means no truncation (rho_bar, c_bar,
    # weight_cap): the same training as bounds no value reaches (1e10) and no target_kl or cap at all.
    infinite = dict(max_grad_norm=np.inf, target_kl=np.inf, rho_bar=np.inf, c_bar=np.inf, weight_cap=np.inf)
    unreached = dict(max_grad_norm=1e10, target_kl=None, rho_bar=1e10, c_bar=1e10, weight_cap=None)
    models = [OffPolicyPPO("MlpPolicy", "Pendulum-v1", **SMALL, **args).learn(160) for args in (infinite, unreached)]
    assert models[0].last_update_stats["data_age"] > 0  # replayed data: the weights are not all 1
    for a, b in zip(models[0].policy.parameters(), models[1].policy.parameters(), strict=True):
        assert th.equal(a, b)


def test_unsupported_spaces_raise_value_error() -> None:
    class TupleActionEnv(gym.Env):
        observation_space = spaces.Box(-1, 1, (2,))
        action_space = spaces.Tuple((spaces.Discrete(2), spaces.Discrete(2)))

    with pytest.raises(ValueError, match="action space"):
        OffPolicyPPO("MlpPolicy", TupleActionEnv(), **SMALL)


class NaNEnv(gym.Env):
    observation_space = spaces.Box(-1, 1, (2,), np.float32)
    action_space = spaces.Discrete(2)

    def __init__(self, bad: str) -> None:
        self.bad, self.t = bad, 0

    def reset(self, *, seed: int | None = None, options: dict | None = None):
        super().reset(seed=seed)
        self.t = 0
        return np.zeros(2, np.float32), {}

    def step(self, action):
        self.t += 1
        obs = np.zeros(2, np.float32)
        reward = 0.0
        if self.t == 5:
            if self.bad == "obs":
                obs[0] = np.nan
            else:
                reward = np.inf
        return obs, reward, False, False, {}


@pytest.mark.parametrize("bad", ["obs", "reward"])
def test_non_finite_env_data_raises(bad: str) -> None:
    model = OffPolicyPPO("MlpPolicy", NaNEnv(bad), **SMALL)
    with pytest.raises(ValueError, match="non-finite"):
        model.learn(64)


@pytest.mark.parametrize("nan_at_step", [1, 4])
@pytest.mark.parametrize("fast_route", [True, False])
def test_divergence_raises_at_the_update_that_diverged(nan_at_step: int, fast_route: bool) -> None:
    """A NaN gradient (standing in for an exploding update) must stop training with our error at the
    update where it happened. Through SB3's methods, at gradient step 1 of 4 torch's distribution check fires
    at the next minibatch; at step 4, the last of the update, only the end-of-update check can see it. The
    fast route builds no distribution objects: the end-of-update check sees both."""
    # 2 epochs x 2 minibatches per update: "uniform" draws K = 32 samples from the first update on.
    model = OffPolicyPPO("MlpPolicy", "Pendulum-v1", sampling="uniform", **SMALL)
    model.use_fast_policy = fast_route
    calls = []

    def poison(grad: th.Tensor) -> th.Tensor:
        calls.append(1)
        return grad * float("nan") if len(calls) == nan_at_step else grad

    model.policy.action_net.weight.register_hook(poison)
    with pytest.raises(TrainingDivergedError, match=r"rollout 1 \(timestep 32\)") as info:
        model.learn(96)
    assert isinstance(info.value, FloatingPointError)
    # Mid-update (SB3's methods) the cause is torch's error about the distribution's parameters; else none.
    assert isinstance(info.value.__cause__, ValueError) == (nan_at_step < 4 and not fast_route)
    assert model.num_timesteps == 32


def test_finite_update_after_diverged_check_keeps_training() -> None:
    model = OffPolicyPPO("MlpPolicy", "Pendulum-v1", **SMALL).learn(96)
    assert model._parameters_finite() and model._n_rollouts == 3


def test_load_with_other_number_of_envs_builds_a_matching_replay(tmp_path: pathlib.Path) -> None:
    OffPolicyPPO("MlpPolicy", "CartPole-v1", **SMALL).learn(32).save(tmp_path / "m.zip")
    model = OffPolicyPPO.load(tmp_path / "m.zip", env=make_vec_env("CartPole-v1", n_envs=2))
    assert model.replay_buffer.n_envs == 2 and model.replay_buffer.size() == 0
    model.learn(64)
    assert model.replay_buffer.size() == 32


def test_load_with_other_number_of_envs_keeps_the_replays_rollouts(tmp_path: pathlib.Path) -> None:
    """A buffer_size set for the saved n_envs is rescaled to the same steps per env, so the replay keeps its M
    rollouts (PPO's load takes another n_envs); one given to load is kept."""
    OffPolicyPPO("MlpPolicy", "CartPole-v1", buffer_size=3 * 32, **SMALL).learn(32).save(tmp_path / "one.zip")
    four = OffPolicyPPO.load(tmp_path / "one.zip", env=make_vec_env("CartPole-v1", n_envs=4))
    assert four.buffer_size == 3 * 32 * 4 and four._replay_rollouts() == 3  # unscaled: below one rollout, ValueError
    four.learn(4 * 32)
    assert four.replay_buffer.size() == 32 and four.replay_buffer.n_envs == 4
    four.save(tmp_path / "four.zip")
    one = OffPolicyPPO.load(tmp_path / "four.zip", env=make_vec_env("CartPole-v1", n_envs=1))
    assert one.buffer_size == 3 * 32 and one._replay_rollouts() == 3  # unscaled: 12 rollouts
    given = OffPolicyPPO.load(tmp_path / "four.zip", env=make_vec_env("CartPole-v1", n_envs=1), buffer_size=5 * 32)
    assert given._replay_rollouts() == 5
    same = OffPolicyPPO.load(tmp_path / "four.zip", env=make_vec_env("CartPole-v1", n_envs=4))
    assert same.buffer_size == 3 * 32 * 4
    assert OffPolicyPPO.load(tmp_path / "four.zip").buffer_size == 3 * 32 * 4  # no env: as saved


@pytest.mark.parametrize(
    ("kwargs", "match"),
    [
        ({"sampling": "stratifed"}, "sampling must be one of"),
        ({"n_epochs": 0}, "n_epochs must be an integer >= 1"),
        ({"clip_range": -0.1}, "clip_range must be"),
        ({"segment_length": 7}, "segment_length must divide n_steps"),
        ({"batch_size": 0}, "batch_size must be an integer >= 1"),
        ({"lr_adaptation": "tv", "lr_target": -1.0}, "lr_target must be a finite number > 0"),
        ({"log_std_change_limit": 0.0}, "log_std_change_limit must be a finite number > 0"),
    ],
)
def test_load_checks_its_keyword_arguments_as_the_constructor_does(
    tmp_path: pathlib.Path, kwargs: dict[str, Any], match: str
) -> None:
    OffPolicyPPO("MlpPolicy", "Pendulum-v1", **SMALL).save(tmp_path / "m.zip")
    with pytest.raises(ValueError, match=match):
        OffPolicyPPO("MlpPolicy", "Pendulum-v1", **{**SMALL, **kwargs})
    with pytest.raises(ValueError, match=match):
        OffPolicyPPO.load(tmp_path / "m.zip", env=make_vec_env("Pendulum-v1", n_envs=1), **kwargs)


def test_loaded_replay_is_renumbered_to_the_models_rollouts(tmp_path: pathlib.Path) -> None:
    """A replay from a later point or another model gets ages from the model's own counter: never below 0, and
    min_rollout_ess indexes them; a replay saved with its model keeps its ids."""
    source = OffPolicyPPO("MlpPolicy", "Pendulum-v1", buffer_size=3 * 32, **SMALL).learn(6 * 32)
    source.save_replay_buffer(tmp_path / "replay.pkl")
    source.save(tmp_path / "model.zip")
    assert sorted(set(source.replay_buffer.rollout_ids.tolist())) == [3, 4, 5]
    for sampling, min_rollout_ess in (("all", None), ("stratified", None), ("all", 0.5)):
        fresh = OffPolicyPPO(
            "MlpPolicy", "Pendulum-v1", buffer_size=3 * 32, sampling=sampling, min_rollout_ess=min_rollout_ess, **SMALL
        )
        fresh.load_replay_buffer(tmp_path / "replay.pkl")
        assert sorted(set(fresh.replay_buffer.rollout_ids.tolist())) == [-3, -2, -1]
        fresh.learn(32)  # before the fix: data age -3 (stratified -2.25), and an IndexError with min_rollout_ess
        assert fresh.last_update_stats["data_age"] >= 0
        # Rollouts 0, -1 and -2 stored (ages 0, 1, 2): "all" takes a third of its samples from each; "stratified"
        # splits each rollout's 4 blocks of 8 steps (32 / 3 rollouts, rounded to a divisor) 2, 1, 1 over the ages.
        if min_rollout_ess is None:
            expected_age = {"all": 1.0, "stratified": (0 + 0 + 1 + 2) / 4}[sampling]
            assert fresh.last_update_stats["data_age"] == pytest.approx(expected_age)
    with_model = OffPolicyPPO.load(tmp_path / "model.zip", env=make_vec_env("Pendulum-v1", n_envs=1))
    with_model.load_replay_buffer(tmp_path / "replay.pkl")
    np.testing.assert_array_equal(with_model.replay_buffer.rollout_ids, source.replay_buffer.rollout_ids)


def test_stratified_block_orders_follow_the_renumbered_rollouts() -> None:
    model = OffPolicyPPO("MlpPolicy", "Pendulum-v1", buffer_size=3 * 32, sampling="stratified", **SMALL).learn(4 * 32)
    replay = model.replay_buffer
    orders = {key: value.copy() for key, value in replay.block_orders.items()}
    assert orders and all(key >= 0 for key in orders)
    replay.renumber_rollouts(-1)
    assert set(replay.block_orders) == {key - 4 for key in orders}
    for key, order in orders.items():
        np.testing.assert_array_equal(replay.block_orders[key - 4], order)


def test_loaded_replay_smaller_than_one_rollout_raises_and_keeps_the_replay(tmp_path: pathlib.Path) -> None:
    OffPolicyPPO("MlpPolicy", "Pendulum-v1", buffer_size=3 * 32, **SMALL).learn(96).save_replay_buffer(tmp_path / "replay.pkl")
    larger = OffPolicyPPO("MlpPolicy", "Pendulum-v1", **{**SMALL, "n_steps": 128, "batch_size": 32})
    before = larger.replay_buffer
    with pytest.raises(ValueError, match=r"the loaded replay's capacity must be >= one rollout.* = 128 transitions, got 96"):
        larger.load_replay_buffer(tmp_path / "replay.pkl")
    big_batch = OffPolicyPPO("MlpPolicy", "Pendulum-v1", buffer_size=8 * 32, sampling="all", **{**SMALL, "batch_size": 128})
    with pytest.raises(ValueError, match="batch_size must be <= the replay's capacity, the loaded replay's capacity = 96"):
        big_batch.load_replay_buffer(tmp_path / "replay.pkl")
    assert larger.replay_buffer is before


def test_small_buffer_size_error_names_buffer_size() -> None:
    with pytest.raises(ValueError, match=r"buffer_size must be >= one rollout, n_steps \* n_envs = 32 transitions, got 10"):
        OffPolicyPPO("MlpPolicy", "Pendulum-v1", buffer_size=10, **SMALL)


@pytest.mark.parametrize("sampling", ["stratified", "uniform", "newest_plus_uniform", "all"])
@pytest.mark.parametrize("advantage", ["paper", "gae"])
def test_every_sampling_mode_with_either_advantage_trains_on_its_sample_count(sampling: str, advantage: str) -> None:
    model = OffPolicyPPO(
        "MlpPolicy", "Pendulum-v1", buffer_size=96, sampling=sampling, segment_length=16, advantage=advantage, **SMALL
    ).learn(4 * 32)
    expected = {"stratified": 32, "uniform": 32, "newest_plus_uniform": 64, "all": 96}[sampling]
    assert model.last_update_stats["n_samples"] == expected


@pytest.mark.parametrize("mode", ["unweighted", "weighted"])
def test_advantage_normalization_receives_the_behaviour_weights(mode: str, monkeypatch: pytest.MonkeyPatch) -> None:
    import sb3_offppo.offppo as offppo_module

    calls: list[tuple[int, th.Tensor | None]] = []
    original = offppo_module.normalize_advantages_by_minibatch

    def recording(advantages: th.Tensor, batch_size: int, weights: th.Tensor | None = None) -> th.Tensor:
        calls.append((batch_size, weights))
        return original(advantages, batch_size, weights)

    monkeypatch.setattr(offppo_module, "normalize_advantages_by_minibatch", recording)
    model = OffPolicyPPO(
        "MlpPolicy", "Pendulum-v1", buffer_size=96, sampling="uniform", advantage_normalization=mode, **SMALL
    ).learn(4 * 32)
    # One call per epoch (_n_updates counts epochs, as in SB3), normalising its 2 minibatches of 16 each on its own.
    assert len(calls) == model._n_updates and all(batch_size == 16 for batch_size, _ in calls)
    if mode == "unweighted":
        assert all(weights is None for _, weights in calls)
    else:
        assert all(weights is not None and weights.shape == (32,) for _, weights in calls)
        # Past the first update the replay holds older rollouts, so the weights are not all 1.
        assert any(not th.allclose(weights, th.ones_like(weights)) for _, weights in calls if weights is not None)


def test_schedules_and_target_kl() -> None:
    from stable_baselines3.common.utils import LinearSchedule

    model = OffPolicyPPO(
        "MlpPolicy",
        "Pendulum-v1",
        learning_rate=LinearSchedule(1e-3, 1e-4, 1.0),
        clip_range=LinearSchedule(0.3, 0.1, 1.0),
        clip_range_vf=0.5,
        **SMALL,
    ).learn(128)
    assert model.logger.name_to_value["train/clip_range"] < 0.3
    assert model.logger.name_to_value["train/clip_range_vf"] == 0.5
    # A tiny KL budget stops each update in its first epoch (PPO's rule: approx_kl > 1.5 target_kl).
    eager = OffPolicyPPO(
        "MlpPolicy", "Pendulum-v1", learning_rate=1e-2, target_kl=1e-9, sampling="uniform", **{**SMALL, "n_epochs": 5}
    )
    eager.learn(128)
    assert eager._n_updates == 4  # one (interrupted) epoch per update instead of five


class MatrixActionEnv(gym.Env):
    """Box actions of shape (2, 2): the env asserts it receives them in that shape, as SB3's PPO gives them."""

    observation_space = spaces.Box(-1, 1, (3,), np.float32)
    action_space = spaces.Box(-1, 1, (2, 2), np.float32)

    def reset(self, *, seed: int | None = None, options: dict | None = None) -> tuple[np.ndarray, dict]:
        super().reset(seed=seed)
        self.t = 0
        return np.zeros(3, np.float32), {}

    def step(self, action: np.ndarray) -> tuple[np.ndarray, float, bool, bool, dict]:
        assert action.shape == (2, 2), action.shape
        assert np.all(np.abs(action) <= 1)
        self.t += 1
        return np.full(3, self.t / 20, np.float32), -float(np.sum(action**2)), self.t >= 20, False, {}


def test_multi_dimensional_box_actions_reach_the_env_in_their_shape() -> None:
    """Issue 30, item 1: the flat [n_envs, 4] sample must go to the env as [n_envs, 2, 2]; the replay keeps it
    flat with its log mu, so w = pi_old/mu is 1 on the newest data."""
    from stable_baselines3 import PPO

    PPO("MlpPolicy", MatrixActionEnv(), n_steps=32, batch_size=16, n_epochs=1, seed=0).learn(64)  # the env is valid
    model = OffPolicyPPO("MlpPolicy", MatrixActionEnv(), buffer_size=32, **SMALL).learn(64)
    assert model.replay_buffer.actions.shape == (32, 1, 4)
    assert model.last_update_stats["weight_max"] == pytest.approx(1.0, abs=1e-5)
    action, _ = model.predict(np.zeros(3, np.float32))
    assert action.shape == (2, 2)


class DropoutExtractor(BaseFeaturesExtractor):
    """Dropout on the observations: a policy whose train and eval modes differ."""

    def __init__(self, observation_space: spaces.Box) -> None:
        super().__init__(observation_space, features_dim=int(np.prod(observation_space.shape)))
        self.dropout = th.nn.Dropout(0.5)

    def forward(self, observations: th.Tensor) -> th.Tensor:
        return self.dropout(th.flatten(observations, 1))


def test_pi_old_is_recomputed_in_the_mode_mu_was_taken_in() -> None:
    """Issue 30, item 4: log mu is taken in eval mode at collection, so log pi_old must be too; in train mode
    dropout made w != 1 on the newest data of a one-rollout replay."""
    model = OffPolicyPPO(
        "MlpPolicy", "Pendulum-v1", buffer_size=32, policy_kwargs=dict(features_extractor_class=DropoutExtractor), **SMALL
    ).learn(32)
    stats = model.last_update_stats
    assert stats["weight_q05"] == pytest.approx(1.0, abs=1e-5) and stats["weight_max"] == pytest.approx(1.0, abs=1e-5)
    assert stats["kl_pi_old_pi_new"] > 0  # the update moved the policy; its KL is measured in eval mode too


class SaveAtRolloutStart(BaseCallback):
    """Saves model and replay where the benchmark runner checkpoints: at the start of rollout ``at`` (1-based)."""

    def __init__(self, directory: pathlib.Path, at: int) -> None:
        super().__init__()
        self.directory, self.at, self.count = directory, at, 0

    def _on_rollout_start(self) -> None:
        self.count += 1
        if self.count == self.at:
            self.model.save(self.directory / "model.zip")
            self.model.save_replay_buffer(self.directory / "replay.pkl")  # type: ignore[attr-defined]

    def _on_step(self) -> bool:
        return True


def test_a_model_saved_at_rollout_start_resumes_with_consecutive_rollout_ids(tmp_path: pathlib.Path) -> None:
    """Issue 30, item 5: the rollout counter moved before on_rollout_start, so a checkpoint taken there resumed
    one rollout ahead and the replay's data_age read one rollout too old."""
    # A 2-rollout replay drawn "stratified" (0.3's defaults), whose data age the last line knows.
    stratified = dict(SMALL, buffer_size=2 * 32, sampling="stratified")
    OffPolicyPPO("MlpPolicy", "Pendulum-v1", **stratified).learn(3 * 32, callback=SaveAtRolloutStart(tmp_path, at=3))
    model = OffPolicyPPO.load(tmp_path / "model.zip", env=make_vec_env("Pendulum-v1", n_envs=1, seed=5))
    model.load_replay_buffer(tmp_path / "replay.pkl")
    assert model._n_rollouts == 2
    np.testing.assert_array_equal(np.unique(model.replay_buffer.rollout_ids), [0, 1])
    model.learn(32, reset_num_timesteps=False)
    np.testing.assert_array_equal(np.unique(model.replay_buffer.rollout_ids), [1, 2])
    # The 2-rollout replay holds ages 0 and 1 only; "stratified" takes half of each.
    assert model.last_update_stats["data_age"] == pytest.approx(0.5)


def test_lr_adaptation_moves_the_rate_and_survives_save_and_load(tmp_path: pathlib.Path) -> None:
    """A target no update can meet divides the rate by the factor after every update; the multiplier is state."""
    model = OffPolicyPPO("MlpPolicy", "Pendulum-v1", lr_adaptation="kl", lr_target=1e-12, **SMALL).learn(3 * 32)
    assert model.lr_scale == pytest.approx(1.5**-3)
    # The third update ran with the rate left by the first two, and logged it.
    assert model.policy.optimizer.param_groups[0]["lr"] == pytest.approx(3e-4 * 1.5**-2)
    assert model.logger.name_to_value["train/learning_rate"] == pytest.approx(3e-4 * 1.5**-2)
    assert model.logger.name_to_value["train/lr_scale"] == pytest.approx(1.5**-2)
    model.save(tmp_path / "m.zip")
    loaded = OffPolicyPPO.load(tmp_path / "m.zip", env=make_vec_env("Pendulum-v1", n_envs=1, seed=1))
    assert loaded.lr_scale == pytest.approx(1.5**-3) and loaded.lr_adaptation == "kl"
    loaded.learn(32, reset_num_timesteps=False)
    assert loaded.policy.optimizer.param_groups[0]["lr"] == pytest.approx(3e-4 * 1.5**-3)
    # lr_adaptation=None: the schedule as given.
    plain = OffPolicyPPO("MlpPolicy", "Pendulum-v1", lr_adaptation=None, **SMALL).learn(64)
    assert plain.lr_scale == 1.0 and plain.policy.optimizer.param_groups[0]["lr"] == 3e-4


@pytest.mark.parametrize("weight_cap", [None, 1.0])
def test_total_variation_matches_geppos_form(weight_cap: float | None) -> None:
    """train/tv is GePPO's 0.5 * mean(|pi/mu - pi_old/mu|) over the update's data, recomputed here from the
    replay's arrays with a copy of the policy taken before the update; the ESS and quantiles of w likewise. With
    weight_cap too (issue 41, item 7): the cap shapes the surrogate, not the measurements (the step-size rule reads
    the TV), and train/weight_cap_fraction says how often it bit."""
    import copy

    model = OffPolicyPPO("MlpPolicy", "Pendulum-v1", buffer_size=64, sampling="all", weight_cap=weight_cap, **SMALL)
    model.learn(96)
    old_policy = copy.deepcopy(model.policy)
    model.train()
    replay = model.replay_buffer
    order = (np.arange(replay.size()) + replay._oldest_row()) % replay.capacity
    obs = th.as_tensor(replay.observations[order, 0])
    actions = th.as_tensor(replay.actions[order, 0])
    log_mu = th.as_tensor(replay.behaviour_log_probs[order, 0])
    with th.no_grad():
        old_policy.set_training_mode(False)
        model.policy.set_training_mode(False)
        log_old = old_policy.get_distribution(obs).log_prob(actions)
        log_new = model.policy.get_distribution(obs).log_prob(actions)
    expected = 0.5 * th.mean(th.abs(th.exp(log_new - log_mu) - th.exp(log_old - log_mu)))
    stats = model.last_update_stats
    assert stats["tv"] == pytest.approx(float(expected), rel=1e-4)
    # The ESS and quantiles of w are of the untruncated w too, whatever the cap.
    w = th.exp(log_old - log_mu).double()
    assert stats["ess"] == pytest.approx(float(w.sum() ** 2 / (len(w) * (w**2).sum())), rel=1e-4)
    assert stats["weight_max"] == pytest.approx(float(w.max()), rel=1e-4)
    assert stats["weight_q50"] == pytest.approx(float(w.quantile(0.5)), rel=1e-4)
    if weight_cap is None:
        assert stats["weight_cap_fraction"] == 0.0
    else:
        assert stats["weight_max"] > weight_cap  # the cap bit: the surrogate's w were truncated
        assert stats["weight_cap_fraction"] == pytest.approx(float((w > weight_cap).double().mean()), abs=1e-6)
        assert 0 < stats["weight_cap_fraction"] < 1


def test_logged_approx_kl_is_the_last_epochs_mean_as_the_readme_says(monkeypatch: pytest.MonkeyPatch) -> None:
    """Issue 30, item 6: train/approx_kl is the mean over the last epoch's minibatches (PPO's convention), of the
    w-weighted estimator (item 3); train/clip_fraction the mean over all minibatches. The reference is computed
    here from what each gradient step saw (recorded at the surrogate), not by the code under test."""
    import sb3_offppo.offppo as offppo_module

    seen: list[tuple[th.Tensor, th.Tensor, th.Tensor]] = []
    original = offppo_module.clipped_surrogate

    def recording(log_prob: th.Tensor, old_log_prob: th.Tensor, advantages: th.Tensor, weights: th.Tensor, clip: float):
        seen.append((log_prob.detach().clone(), old_log_prob.clone(), weights.clone()))
        return original(log_prob, old_log_prob, advantages, weights, clip)

    import sb3_offppo.fast_policy as fast_policy_module

    original_gaussian = fast_policy_module.gaussian_surrogate

    def recording_gaussian(mean, log_std, actions, old_log_prob, advantages, weights, clip):  # type: ignore[no-untyped-def]
        surrogate = original_gaussian(mean, log_std, actions, old_log_prob, advantages, weights, clip)
        seen.append((surrogate.log_prob.clone(), old_log_prob.clone(), weights.clone()))
        return surrogate

    monkeypatch.setattr(offppo_module, "clipped_surrogate", recording)
    monkeypatch.setattr(fast_policy_module, "gaussian_surrogate", recording_gaussian)  # the Gaussian route's
    model = OffPolicyPPO(
        "MlpPolicy", "Pendulum-v1", buffer_size=64, n_steps=32, batch_size=12, n_epochs=3, sampling="all", seed=0
    )
    model.learn(64)
    # The second update: the whole replay, 64 samples in minibatches of 12 (five of 12 and one of 4), 3 epochs.
    steps = seen[-18:]
    assert [len(s[0]) for s in steps[:6]] == [12, 12, 12, 12, 12, 4]

    def k3(log_prob: th.Tensor, old: th.Tensor, weights: th.Tensor) -> float:
        # weight_cap is None: the weights the surrogate got are the untruncated w.
        log_ratio = log_prob - old
        return float(th.mean(weights * ((th.exp(log_ratio) - 1) - log_ratio)))

    expected_kl = np.mean([k3(*s) for s in steps[-6:]])
    expected_clip = np.mean([float(th.mean((th.abs(th.exp(lp - old) - 1) > 0.2).float())) for lp, old, _ in steps])
    assert model.last_update_stats["approx_kl"] == pytest.approx(expected_kl, rel=1e-5)
    assert model.last_update_stats["clip_fraction"] == pytest.approx(expected_clip, abs=1e-7)
    assert expected_kl > 0


def test_log_std_change_limit_bounds_each_updates_change_of_the_std(tmp_path: pathlib.Path) -> None:
    """Issue 27, item 4: with a large learning rate the log-std moves far in one update; with the bound it moves at
    most the limit from where the update started, in every update, and the bound survives save and load."""
    # PPO's clip range and no step-size rule (0.4's defaults, 0.1 and "tv", would hold the std back themselves).
    fast = dict(SMALL, learning_rate=3e-2, clip_range=0.2, lr_adaptation=None)
    free = OffPolicyPPO("MlpPolicy", "Pendulum-v1", **fast)
    start = free.policy.log_std.detach().clone()
    free.learn(32)
    assert float((free.policy.log_std.detach() - start).abs().max()) > 0.05
    bounded = OffPolicyPPO("MlpPolicy", "Pendulum-v1", log_std_change_limit=0.01, **fast)
    for _ in range(3):
        before = bounded.policy.log_std.detach().clone()
        bounded.learn(32, reset_num_timesteps=False)
        change = float((bounded.policy.log_std.detach() - before).abs().max())
        assert change <= 0.01 + 1e-6
        assert bounded.last_update_stats["log_std_change"] == pytest.approx(change, abs=1e-7)
    assert bounded.logger.name_to_value["train/log_std_change"] == pytest.approx(change, abs=1e-7)
    bounded.save(tmp_path / "m.zip")
    loaded = OffPolicyPPO.load(tmp_path / "m.zip", env=make_vec_env("Pendulum-v1", n_envs=1, seed=2))
    loaded.learning_rate = 3e-2
    loaded._setup_lr_schedule()
    before = loaded.policy.log_std.detach().clone()
    loaded.learn(32, reset_num_timesteps=False)
    assert float((loaded.policy.log_std.detach() - before).abs().max()) <= 0.01 + 1e-6
    with pytest.raises(ValueError, match="log_std_change_limit"):
        OffPolicyPPO("MlpPolicy", "CartPole-v1", log_std_change_limit=0.01, **SMALL)
    with pytest.raises(ValueError, match="log_std_change_limit"):
        OffPolicyPPO("MlpPolicy", "Pendulum-v1", log_std_change_limit=-1.0, **SMALL)


def test_min_rollout_ess_leaves_out_the_stale_rollouts_only() -> None:
    """Issue 27, item 3: an update leaves out every stored rollout whose ESS of w is below the level, never the
    newest; at level 1 every older rollout (ESS < 1 once the policy moved) is left out, at a tiny level none."""
    settings = dict(SMALL, learning_rate=3e-3)
    strict = OffPolicyPPO("MlpPolicy", "Pendulum-v1", buffer_size=96, sampling="all", min_rollout_ess=1.0, **settings)
    strict.learn(4 * 32)
    stats = strict.last_update_stats
    assert stats["min_rollout_ess"] < 1.0
    assert stats["stale_fraction"] == pytest.approx(2 / 3)  # of 3 stored rollouts, only the newest is kept
    assert stats["n_samples"] == 32 and stats["data_age"] == 0.0
    lenient = OffPolicyPPO("MlpPolicy", "Pendulum-v1", buffer_size=96, sampling="all", min_rollout_ess=1e-9, **settings)
    lenient.learn(4 * 32)
    assert lenient.last_update_stats["stale_fraction"] == 0.0 and lenient.last_update_stats["n_samples"] == 96
    with pytest.raises(ValueError, match="min_rollout_ess"):
        OffPolicyPPO("MlpPolicy", "Pendulum-v1", min_rollout_ess=1.5, **SMALL)


class CounterEnv(gym.Env):
    """Observes a counter that every reset and step advances (from ``offset``), so each transition is told apart by
    its stored observation; ``acted`` lists the observations the agent acted on, in order (the stored ones)."""

    observation_space = spaces.Box(-np.inf, np.inf, (1,), np.float32)
    action_space = spaces.Box(-1, 1, (1,), np.float32)

    def __init__(self, offset: int = 0) -> None:
        self.t = offset
        self.acted: list[int] = []

    def reset(self, *, seed: int | None = None, options: dict | None = None) -> tuple[np.ndarray, dict]:
        super().reset(seed=seed)
        self.t += 1
        return np.array([self.t], np.float32), {}

    def step(self, action: np.ndarray) -> tuple[np.ndarray, float, bool, bool, dict]:
        self.acted.append(self.t)
        self.t += 1
        return np.array([self.t], np.float32), 0.0, False, False, {}


class StopAtStep(BaseCallback):
    """Stops ``learn()`` at its ``at``-th env step."""

    def __init__(self, at: int) -> None:
        super().__init__()
        self.at = at

    def _on_step(self) -> bool:
        return self.n_calls < self.at


@pytest.mark.parametrize("n_envs", [1, 2])
def test_stratified_uses_every_transition_once_across_a_stopped_rollout(n_envs: int, monkeypatch: pytest.MonkeyPatch) -> None:
    """Issue 41, item 3: a callback that stops learn() mid-rollout (and one that stops it at a rollout's last step)
    leaves the stratified blocks aligned: counted from the observations each update drew, every transition that
    stayed its whole time in the 3-rollout replay is used in exactly one update."""
    n_steps, rollouts = 8, 3
    envs = [CounterEnv(offset=100_000 * index) for index in range(n_envs)]
    env = DummyVecEnv([lambda env=env: env for env in envs])  # type: ignore[misc]
    settings = dict(n_steps=n_steps, batch_size=8, n_epochs=1, seed=0, policy_kwargs=dict(net_arch=[8]))
    model = OffPolicyPPO("MlpPolicy", env, buffer_size=rollouts * n_steps * n_envs, sampling="stratified", **settings)
    uses: dict[int, int] = {}
    sample_segments = model.replay_buffer.sample_segments

    def counting(*args, **kwargs):  # type: ignore[no-untyped-def]
        segments = sample_segments(*args, **kwargs)
        for value in segments.observations.reshape(-1).numpy().astype(int).tolist():
            uses[value] = uses.get(value, 0) + 1
        return segments

    monkeypatch.setattr(model.replay_buffer, "sample_segments", counting)
    model.learn(4 * n_steps * n_envs)
    model.learn(10_000, callback=StopAtStep(3))  # 3 of the 5th rollout's 8 steps
    model.learn(10_000, callback=StopAtStep(5 + 8))  # its other 5, then a whole rollout, stopped at the last step
    model.learn(model.num_timesteps + 6 * n_steps * n_envs, reset_num_timesteps=False)
    for column in envs:
        acted = column.acted
        assert len(acted) % n_steps == 0  # the stopped rollouts were completed, not started anew
        lived = acted[rollouts * n_steps : len(acted) - rollouts * n_steps]
        assert len(lived) >= 6 * n_steps
        counts = [uses.get(value, 0) for value in lived]
        assert counts == [1] * len(lived), [(value, count) for value, count in zip(lived, counts, strict=True) if count != 1]


class ReadsRolloutBuffer(BaseCallback):
    """A callback written for SB3's PPO: at each rollout's end it reads ``model.rollout_buffer`` (``seen``) and
    ``self.locals["rollout_buffer"]`` (``seen_in_locals``), which are the same buffer in PPO."""

    FIELDS = ("observations", "actions", "rewards", "log_probs", "episode_starts")

    def __init__(self) -> None:
        super().__init__()
        self.seen: list[dict] = []
        self.seen_in_locals: list[dict] = []

    @classmethod
    def read(cls, buffer: Any) -> dict:
        seen = {name: np.array(getattr(buffer, name), copy=True) for name in cls.FIELDS}
        seen.update(size=buffer.size(), buffer_size=buffer.buffer_size, n_envs=buffer.n_envs, full=buffer.full)
        return seen

    def _on_rollout_end(self) -> None:
        self.seen.append(self.read(self.model.rollout_buffer))  # type: ignore[attr-defined]
        self.seen_in_locals.append(self.read(self.locals["rollout_buffer"]))

    def _on_step(self) -> bool:
        return True


@pytest.mark.parametrize(("env_id", "n_envs"), [("CartPole-v1", 1), ("Pendulum-v1", 1), ("CartPole-v1", 2)])
def test_rollout_buffer_holds_the_rollout_as_ppos_does(env_id: str, n_envs: int) -> None:
    """Issue 41, item 11: model.rollout_buffer, read in _on_rollout_end, holds the rollout just collected in the
    fields of SB3's RolloutBuffer, with PPO's values: on the same trajectory (a one-rollout replay with PPO's settings
    collects what PPO collects, tests/test_ppo_equivalence.py; with several envs only until the first update) they
    equal PPO's buffer's, episode starts included."""
    from stable_baselines3 import PPO

    settings = dict(n_steps=64, batch_size=16, n_epochs=2, clip_range=0.2, seed=3)
    ppo_reader, offppo_reader = ReadsRolloutBuffer(), ReadsRolloutBuffer()
    total = 3 * 64 * n_envs
    PPO("MlpPolicy", make_vec_env(env_id, n_envs=n_envs, seed=1), **settings).learn(total, callback=ppo_reader)
    off = dict(buffer_size=64 * n_envs, advantage="gae", lr_adaptation=None, **settings)
    OffPolicyPPO("MlpPolicy", make_vec_env(env_id, n_envs=n_envs, seed=1), **off).learn(total, callback=offppo_reader)
    assert len(offppo_reader.seen) == len(ppo_reader.seen) == 3
    if env_id == "CartPole-v1":
        assert any(seen["episode_starts"][1:].any() for seen in ppo_reader.seen)  # episodes ended inside a rollout
    same_trajectory = 3 if n_envs == 1 else 1
    for seen in (offppo_reader.seen, offppo_reader.seen_in_locals):
        for expected, got in zip(ppo_reader.seen[:same_trajectory], seen, strict=False):
            assert (got["size"], got["buffer_size"], got["n_envs"], got["full"]) == (64, 64, n_envs, True)
            for name in ReadsRolloutBuffer.FIELDS:
                assert got[name].shape == expected[name].shape, name
                np.testing.assert_allclose(got[name], expected[name], rtol=1e-5, atol=1e-6, err_msg=name)


def test_rollout_buffer_of_a_longer_replay_is_its_newest_rollout_and_says_what_it_lacks() -> None:
    reader = ReadsRolloutBuffer()
    model = OffPolicyPPO("MlpPolicy", "Pendulum-v1", buffer_size=3 * 32, **SMALL).learn(4 * 32, callback=reader)
    replay, newest = model.replay_buffer, (np.arange(32) + model.replay_buffer.pos - 32) % 96
    for name, stored in [("observations", replay.observations), ("actions", replay.actions), ("rewards", replay.rewards)]:
        np.testing.assert_array_equal(reader.seen[-1][name], stored[newest])
    np.testing.assert_array_equal(reader.seen[-1]["log_probs"], replay.behaviour_log_probs[newest])
    for name in ("values", "returns", "advantages", "get"):
        with pytest.raises(AttributeError, match=r"replay_buffer.*last_update_stats"):
            getattr(model.rollout_buffer, name)
    with pytest.raises(AttributeError, match="replay_buffer"):
        model.rollout_buffer.reset()


@pytest.mark.parametrize("key", ["values", "terminal_value", "obs_tensor", "done"])
def test_a_callback_reading_a_ppo_local_that_offppo_lacks_learns_what_to_use(key: str) -> None:
    class ReadsPPOLocals(BaseCallback):
        def _on_step(self) -> bool:
            assert self.locals["rewards"].shape == (1,) and "infos" in self.locals  # what both have
            self.locals[key]
            return True

    model = OffPolicyPPO("MlpPolicy", "Pendulum-v1", **SMALL)
    with pytest.raises(KeyError, match=rf"'{key}' is not in OffPolicyPPO's locals: "):
        model.learn(32, callback=CallbackList([ReadsPPOLocals()]))  # through a CallbackList: the same dict
    with pytest.raises(KeyError, match=r"^'no_such_key'$"):  # any other key: the plain KeyError
        CallbackLocals()["no_such_key"]
