"""A replay of one rollout with the GAE-like advantage is PPO: same data, same targets, same update."""

import numpy as np
import pytest
import torch as th
from stable_baselines3 import PPO

from sb3_offppo import OffPolicyPPO

SETTINGS = dict(n_steps=64, batch_size=16, n_epochs=3, learning_rate=3e-4, gamma=0.99, gae_lambda=0.95, clip_range=0.2, seed=3)
# OffPolicyPPO's mechanisms beyond the paper's, switched off (0.4's defaults adapt the step size).
MECHANISMS_OFF = dict(lr_adaptation=None, log_std_change_limit=None, min_rollout_ess=None, weight_cap=None)


@pytest.mark.parametrize("env_id", ["Pendulum-v1", "CartPole-v1"])
def test_one_rollout_replay_reproduces_ppo_update(env_id: str) -> None:
    # Sequentially: the global RNGs are shared, and each constructor re-seeds them.
    ppo = PPO("MlpPolicy", env_id, **SETTINGS)
    ppo_initial = [p.detach().clone() for p in ppo.policy.parameters()]
    ppo.learn(2 * SETTINGS["n_steps"])
    offppo = OffPolicyPPO("MlpPolicy", env_id, buffer_size=SETTINGS["n_steps"], advantage="gae", **MECHANISMS_OFF, **SETTINGS)
    for a, b in zip(ppo_initial, offppo.policy.parameters(), strict=True):
        assert th.equal(a, b), "same seed must build the same networks"
    offppo.learn(2 * SETTINGS["n_steps"])
    # Two collections and updates later, both algorithms still hold the same parameters: the
    # rollouts matched action for action and the updates minibatch for minibatch.
    for a, b in zip(ppo.policy.parameters(), offppo.policy.parameters(), strict=True):
        np.testing.assert_allclose(a.detach().numpy(), b.detach().numpy(), atol=1e-5)
    moved = max((a - b.detach()).abs().max().item() for a, b in zip(ppo_initial, offppo.policy.parameters(), strict=True))
    assert moved > 1e-4, "the updates must have changed the networks for the comparison to mean anything"
    assert offppo.last_update_stats["ess"] == pytest.approx(1.0, abs=1e-6)
