"""Learning checks: a broken OffPolicyPPO does not reach these returns in these budgets.

Random policies score about 22 on CartPole-v1 and about -1200 on Pendulum-v1. Every seed must
pass, and the off-policy machinery is in play: the replay holds 2 rollouts (the default) and the
updates draw older data too.
Whether reuse helps is a benchmark question (benchmarks/), not a test.
"""

import pytest
import torch as th
from stable_baselines3.common.env_util import make_vec_env
from stable_baselines3.common.evaluation import evaluate_policy

from sb3_offppo import OffPolicyPPO

pytestmark = pytest.mark.slow


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_cartpole_learns(seed: int) -> None:
    th.set_num_threads(1)
    env = make_vec_env("CartPole-v1", n_envs=8, seed=seed)
    model = OffPolicyPPO(
        "MlpPolicy", env, n_steps=32, batch_size=256, n_epochs=20, gamma=0.98, gae_lambda=0.8, learning_rate=1e-3, seed=seed
    )
    model.learn(25_000)
    # Segments start uniformly in a 2-rollout replay: the last update used data older than the newest rollout.
    assert model.last_update_stats["data_age"] > 0
    mean_return, _ = evaluate_policy(model, make_vec_env("CartPole-v1", n_envs=1, seed=100 + seed), n_eval_episodes=10)
    assert mean_return >= 200, f"seed {seed}: mean return {mean_return}"


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_pendulum_learns(seed: int) -> None:
    th.set_num_threads(1)
    env = make_vec_env("Pendulum-v1", n_envs=4, seed=seed)
    model = OffPolicyPPO(
        "MlpPolicy",
        env,
        n_steps=256,
        batch_size=64,
        gamma=0.9,
        learning_rate=1e-3,
        use_sde=True,
        sde_sample_freq=4,
        seed=seed,
    )
    model.learn(40_000)
    mean_return, _ = evaluate_policy(model, make_vec_env("Pendulum-v1", n_envs=1, seed=100 + seed), n_eval_episodes=10)
    assert mean_return >= -500, f"seed {seed}: mean return {mean_return}"
