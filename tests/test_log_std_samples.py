"""``log_std_samples="newest"``: the Gaussian policy's ``log_std`` learns from the update's newest rollout only.

The reference for the gradient is autograd on the clipped surrogate with ``log_std`` detached in the older samples'
log-probabilities (``torch.distributions.Normal``, not the written-out backward under test)."""

import numpy as np
import pytest
import torch as th

from sb3_offppo import OffPolicyPPO
from sb3_offppo.fast_policy import Minibatch

SMALL = {"n_steps": 32, "batch_size": 16, "n_epochs": 2, "seed": 0, "device": "cpu"}


def _minibatch(model: OffPolicyPPO, mask: th.Tensor) -> Minibatch:
    policy = model.policy
    generator = th.Generator().manual_seed(3)
    n = len(mask)
    obs = th.randn(n, *model.observation_space.shape, generator=generator)
    with th.no_grad():
        actions = policy.get_distribution(obs).get_actions()
        old_log_prob = policy.evaluate_actions(obs, actions)[1] + 0.3 * th.randn(n, generator=generator)
        old_values = policy.predict_values(obs).flatten()
    advantages = th.randn(n, generator=generator)
    weights = 2 * th.rand(n, generator=generator)
    returns = th.randn(n, generator=generator)
    return Minibatch(obs, actions, old_log_prob, advantages, weights, returns, old_values, mask)


def test_newest_log_std_gradient_is_the_surrogates_with_older_samples_log_std_detached() -> None:
    model = OffPolicyPPO("MlpPolicy", "Pendulum-v1", log_std_samples="newest", **SMALL)
    model.learn(64)
    policy = model.policy
    kernels = model._fast_policy()
    assert kernels is not None and kernels.prepare_gradient_steps(list(policy.parameters()))
    mask = th.tensor([1.0, 0.0, 0.0, 1.0, 0.0, 1.0, 0.0, 0.0, 0.0, 1.0, 0.0, 0.0])
    data = _minibatch(model, mask)
    clip_range = 0.2
    kernels.losses_and_gradients(data, clip_range, None, model.vf_coef, 0.0)
    got_log_std = policy.log_std.grad.clone()
    got_action_net = policy.action_net.weight.grad.clone()

    for param in policy.parameters():
        param.grad = None
    mean = policy.get_distribution(data.observations).distribution.loc  # with the graph of the actor
    log_std = policy.log_std.expand_as(mean)
    log_std = th.where(mask.bool().unsqueeze(1), log_std, log_std.detach())
    log_prob = th.distributions.Normal(mean, log_std.exp()).log_prob(data.actions).sum(1)
    ratio = th.exp(log_prob - data.old_log_prob)
    surrogate = th.min(ratio * data.advantages, th.clamp(ratio, 1 - clip_range, 1 + clip_range) * data.advantages)
    (-(data.weights * surrogate).mean()).backward()
    expected_log_std = policy.log_std.grad * (len(mask) / mask.sum())

    th.testing.assert_close(got_log_std, expected_log_std, rtol=1e-5, atol=1e-7)
    # The mean's gradient is the whole minibatch's, as with log_std_samples="all".
    th.testing.assert_close(got_action_net, policy.action_net.weight.grad, rtol=1e-5, atol=1e-7)
    assert got_log_std.abs().sum() > 0


def test_newest_log_std_gradient_ignores_the_older_samples_and_is_zero_without_newest_ones() -> None:
    model = OffPolicyPPO("MlpPolicy", "Pendulum-v1", log_std_samples="newest", **SMALL)
    policy = model.policy
    kernels = model._fast_policy()
    assert kernels.prepare_gradient_steps(list(policy.parameters()))
    mask = th.tensor([1.0, 1.0, 0.0, 0.0, 0.0, 0.0])
    data = _minibatch(model, mask)
    kernels.losses_and_gradients(data, 0.2, None, model.vf_coef, 0.0)
    before = policy.log_std.grad.clone()
    # Other actions and advantages on the older samples: the same log_std gradient.
    older = ~mask.bool()
    changed = data._replace(
        actions=th.where(older.unsqueeze(1), data.actions + 1.5, data.actions),
        advantages=th.where(older, -3 * data.advantages, data.advantages),
    )
    kernels.losses_and_gradients(changed, 0.2, None, model.vf_coef, 0.0)
    th.testing.assert_close(policy.log_std.grad, before, rtol=1e-6, atol=1e-8)
    kernels.losses_and_gradients(data._replace(log_std_mask=th.zeros(6)), 0.2, None, model.vf_coef, 0.0)
    assert th.equal(policy.log_std.grad, th.zeros_like(policy.log_std))


def test_newest_is_all_when_the_replay_holds_one_rollout() -> None:
    """Every sample is the newest rollout's: the mask is all ones and the scale n/n is 1, the same training."""
    models = []
    for mode in ("all", "newest"):  # one after the other: each seeds the global RNGs its minibatches draw from
        models.append(OffPolicyPPO("MlpPolicy", "Pendulum-v1", buffer_size=32, log_std_samples=mode, **SMALL))
        models[-1].learn(128)
    for a, b in zip(models[0].policy.parameters(), models[1].policy.parameters(), strict=True):
        assert th.equal(a, b)


def test_newest_changes_log_std_under_reuse_and_keeps_the_setting_through_save_and_load(tmp_path) -> None:
    models = []
    initial_weights = []
    for mode in ("all", "newest"):
        models.append(OffPolicyPPO("MlpPolicy", "Pendulum-v1", log_std_samples=mode, **SMALL))
        initial_weights.append(models[-1].policy.action_net.weight.detach().clone())
        models[-1].learn(160)  # five rollouts into a 3-rollout replay
    assert not th.equal(models[0].policy.log_std, models[1].policy.log_std)
    # The mean is trained on the whole replay either way: its networks move in both.
    for model, initial in zip(models, initial_weights, strict=True):
        assert not th.equal(model.policy.action_net.weight, initial)
    models[1].save(tmp_path / "model.zip")
    loaded = OffPolicyPPO.load(tmp_path / "model.zip", env=models[1].get_env())
    assert loaded.log_std_samples == "newest"
    loaded.learn(32, reset_num_timesteps=False)
    assert np.isfinite(loaded.policy.log_std.detach().numpy()).all()


@pytest.mark.parametrize(
    ("env_id", "kwargs"),
    [
        ("CartPole-v1", {}),  # no log_std
        ("Pendulum-v1", {"use_sde": True}),  # gSDE's log_std is a matrix the backward does not write
    ],
)
def test_newest_without_the_written_out_route_is_a_value_error(env_id: str, kwargs: dict) -> None:
    with pytest.raises(ValueError, match="log_std_samples='newest' needs"):
        OffPolicyPPO("MlpPolicy", env_id, log_std_samples="newest", **kwargs)


def test_newest_on_sb3s_autograd_route_is_a_value_error(monkeypatch) -> None:
    monkeypatch.setattr(OffPolicyPPO, "use_fast_policy", False)
    with pytest.raises(ValueError, match="log_std_samples='newest' needs"):
        OffPolicyPPO("MlpPolicy", "Pendulum-v1", log_std_samples="newest")


def test_newest_with_a_frozen_parameter_is_a_value_error_at_the_update() -> None:
    model = OffPolicyPPO("MlpPolicy", "Pendulum-v1", log_std_samples="newest", **SMALL)
    model.policy.value_net.weight.requires_grad_(False)
    with pytest.raises(ValueError, match="written-out gradient route"):
        model.learn(64)


@pytest.mark.parametrize("value", ["oldest", None, 1])
def test_log_std_samples_must_be_a_known_mode(value) -> None:
    with pytest.raises(ValueError, match="log_std_samples must be one of"):
        OffPolicyPPO("MlpPolicy", "Pendulum-v1", log_std_samples=value)
