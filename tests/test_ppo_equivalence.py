"""A replay of one rollout is PPO (same data, same targets, same update) where the advantage is GAE's: ``"gae"``, or the
paper's with ``gae_lambda=1`` (the class docstring's conditions)."""

from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np
import pytest
import torch as th
from stable_baselines3 import PPO
from stable_baselines3.common.env_util import make_vec_env
from stable_baselines3.common.vec_env import VecNormalize

from sb3_offppo import OffPolicyPPO

REPO = Path(__file__).resolve().parents[1]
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


def _first_advantages(gae_lambda: float, advantage: str) -> tuple[np.ndarray, np.ndarray]:
    """PPO's advantages of its first rollout and the ones OffPolicyPPO's first update uses, on the same data."""
    settings = {**SETTINGS, "gae_lambda": gae_lambda}
    ppo = PPO("MlpPolicy", "Pendulum-v1", **settings).learn(SETTINGS["n_steps"])
    offppo = OffPolicyPPO(
        "MlpPolicy", "Pendulum-v1", buffer_size=SETTINGS["n_steps"], advantage=advantage, **{**MECHANISMS_OFF, **settings}
    )
    recorded = []
    recompute = offppo._recompute_targets

    def recording(data):  # type: ignore[no-untyped-def]
        batch = recompute(data)
        recorded.append(batch.advantages.numpy().copy())
        return batch

    offppo._recompute_targets = recording  # type: ignore[method-assign]
    offppo.learn(SETTINGS["n_steps"])
    return ppo.rollout_buffer.advantages.reshape(-1), recorded[0]


@pytest.mark.parametrize(
    ("advantage", "gae_lambda", "same"), [("gae", 0.95, True), ("paper", 1.0, True), ("paper", 0.95, False)]
)
def test_the_papers_advantage_is_gaes_on_one_rollout_only_at_lambda_1(advantage: str, gae_lambda: float, same: bool) -> None:
    """Issue 41, item 9: on-policy, the paper's A_t = r_t + gamma v_{t+1} - V(s_t) is
    delta_t + gamma (v_{t+1} - V(s_{t+1})) and GAE's is delta_t + gamma lambda (v_{t+1} - V(s_{t+1})): equal at
    lambda = 1 only, so the default advantage="paper" at PPO's lambda 0.95 is not PPO even on one rollout."""
    ppo_advantages, offppo_advantages = _first_advantages(gae_lambda, advantage)
    difference = float(np.abs(ppo_advantages - offppo_advantages).max())
    if same:
        assert difference < 1e-4
    else:
        assert difference > 0.1 * float(ppo_advantages.std())  # a tenth of the scale normalisation divides by


def _after_two_updates(
    ppo_kwargs: dict, make_env: Callable[[], Any] = lambda: "Pendulum-v1", **offppo_kwargs: object
) -> tuple[PPO, OffPolicyPPO]:
    """PPO and OffPolicyPPO with a one-rollout replay, each after two collections and updates on ``make_env()``."""
    # Sequentially: the global RNGs are shared, and each constructor re-seeds them.
    settings = {**SETTINGS, **ppo_kwargs}
    ppo = PPO("MlpPolicy", make_env(), **settings).learn(2 * settings["n_steps"])
    offppo = OffPolicyPPO(
        "MlpPolicy", make_env(), buffer_size=settings["n_steps"], **{**MECHANISMS_OFF, **settings, **offppo_kwargs}
    )
    return ppo, offppo.learn(2 * settings["n_steps"])


@pytest.mark.parametrize(
    ("advantage", "gae_lambda", "sampling"),
    [("gae", 0.95, "stratified"), ("gae", 0.95, "uniform"), ("paper", 1.0, "all"), ("paper", 1.0, "stratified")],
)
def test_the_identity_holds_for_gaes_advantage_and_every_k_per_rollout_sampling(
    advantage: str, gae_lambda: float, sampling: str
) -> None:
    """Issue 41, item 9: the conditions the class docstring gives. "stratified" and "uniform" (segment_length =
    n_steps) draw the one rollout whole, as "all" does (the first test's default)."""
    ppo, offppo = _after_two_updates({"gae_lambda": gae_lambda}, advantage=advantage, sampling=sampling)
    for a, b in zip(ppo.policy.parameters(), offppo.policy.parameters(), strict=True):
        np.testing.assert_allclose(a.detach().numpy(), b.detach().numpy(), atol=1e-5)


def _pendulum_vecnormalize(frozen: bool) -> VecNormalize:
    env = VecNormalize(make_vec_env("Pendulum-v1", n_envs=1, seed=3), gamma=SETTINGS["gamma"])
    if frozen:  # statistics far from the identity, fixed for the whole run
        env.training = False
        env.obs_rms.mean, env.obs_rms.var = np.array([0.2, -0.1, 0.5]), np.array([0.5, 0.4, 4.0])
        env.ret_rms.var = np.array(30.0)
    return env


@pytest.mark.parametrize("normalize", [None, "frozen", "updating"])
def test_the_identity_holds_across_a_truncation_and_under_fixed_vecnormalize_statistics(normalize: str | None) -> None:
    """Rollouts of 256 steps cross Pendulum's 200-step time limit: OffPolicyPPO bootstraps the truncated step from
    the stored terminal observation inside V-trace, PPO adds ``gamma * V(terminal_obs)`` to its reward, and both
    give the same update. Under VecNormalize with fixed statistics too: the replay's original observations and
    rewards, normalised at the update, are PPO's. With statistics that move during the rollout they part (9e-3
    here): PPO normalises each step with the statistics of its collection, the replay with those of the update
    (the documented difference; benchmarks/grids/zoo_swimmer.yml measures what it does on Swimmer)."""
    env = (lambda: "Pendulum-v1") if normalize is None else (lambda: _pendulum_vecnormalize(normalize == "frozen"))
    ppo, offppo = _after_two_updates({"n_steps": 256, "batch_size": 64}, make_env=env, advantage="gae")
    assert offppo.replay_buffer.truncated.sum() == 1  # the second rollout (steps 256-511) holds step 400's time limit
    gap = max(
        float((a.detach() - b.detach()).abs().max())
        for a, b in zip(ppo.policy.parameters(), offppo.policy.parameters(), strict=True)
    )
    if normalize == "updating":
        assert gap > 1e-4
    else:
        assert gap < 1e-5


def test_with_several_envs_the_same_data_makes_other_minibatches() -> None:
    """The one-env condition: with 2 envs both collect the same first rollout (tests/test_offppo.py's rollout_buffer
    test), but OffPolicyPPO flattens it time-major and PPO's RolloutBuffer env-major, so the same permutation draws
    other minibatches and the networks part (4e-3 here, against 3e-8 with one env)."""
    settings = {**SETTINGS, "env": make_vec_env("Pendulum-v1", n_envs=2, seed=1)}
    ppo = PPO("MlpPolicy", **settings).learn(2 * 2 * SETTINGS["n_steps"])
    settings["env"] = make_vec_env("Pendulum-v1", n_envs=2, seed=1)
    offppo = OffPolicyPPO("MlpPolicy", buffer_size=2 * SETTINGS["n_steps"], advantage="gae", **MECHANISMS_OFF, **settings)
    offppo.learn(2 * 2 * SETTINGS["n_steps"])
    pairs = zip(ppo.policy.parameters(), offppo.policy.parameters(), strict=True)
    assert max(float((a - b).detach().abs().max()) for a, b in pairs) > 1e-4


def test_the_docstring_and_the_docs_state_the_identitys_conditions() -> None:
    """Issue 41, item 9: the class docstring said "with a replay of one rollout (and lr_adaptation=None) it is PPO",
    which the default advantage="paper" is not (above). Both it and the docs' algorithm page name each condition."""
    conditions = ('advantage="gae"', "gae_lambda=1", "buffer_size=n_steps * n_envs", "lr_adaptation=None")
    conditions += ('"newest_plus_uniform"', "segment_length=n_steps", "weight_cap", "one env")
    for text in (OffPolicyPPO.__doc__ or "", (REPO / "docs" / "offppo.md").read_text(encoding="utf-8")):
        flat = " ".join(text.split())
        assert all(condition in flat for condition in conditions), [c for c in conditions if c not in flat]
