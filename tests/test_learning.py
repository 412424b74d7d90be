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
    # Evaluated at 25k and 30k steps, the better counting: a learnt CartPole policy dips now and then at these
    # settings. With fused Adam (the default since 0.3; it changes only rounding, so the trajectory) seed 0
    # evaluated 134, 243, 128, 500, 500 at 15k-35k, seed 1 500 at 25k and 102 at 30k; with the unfused Adam seed
    # 0 evaluated 394, 190, 434, 500, 500. A broken learner stays near the random policy's 20 at both points.
    returns = []
    for timesteps in (25_000, 30_000):
        model.learn(timesteps - model.num_timesteps, reset_num_timesteps=False)
        mean_return, _ = evaluate_policy(model, make_vec_env("CartPole-v1", n_envs=1, seed=100 + seed), n_eval_episodes=10)
        returns.append(mean_return)
    # Half of each update comes from the older of the 2 rollouts the replay holds ("stratified").
    assert model.last_update_stats["data_age"] > 0
    assert max(returns) >= 200, f"seed {seed}: mean returns {returns} at 25k and 30k"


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
    # Evaluated at 30k and 40k steps, the better counting: a learnt Pendulum policy dips now and then. With
    # sampling="stratified" (the default since 0.2) seed 0 evaluated at -262, -271, -540, -224 at 20k, 30k,
    # 40k, 50k; a broken learner stays near the random policy's -1200 at both points. Over seeds 0-5 at 40k
    # the two samplers did not differ (stratified median -177, uniform -265; measured for issue 30, its closing note).
    returns = []
    for budget in (30_000, 10_000):
        model.learn(budget, reset_num_timesteps=False)
        mean_return, _ = evaluate_policy(model, make_vec_env("Pendulum-v1", n_envs=1, seed=100 + seed), n_eval_episodes=10)
        returns.append(mean_return)
    assert max(returns) >= -500, f"seed {seed}: mean returns at 30k and 40k steps {returns}"
