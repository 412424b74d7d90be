"""Issue 28: the fast route through SB3's MlpPolicy (sb3_offppo/fast_policy.py) gives SB3's numbers.

References are SB3's own methods (``policy.get_distribution``, ``policy.evaluate_actions``,
``torch.nn.utils.clip_grad_norm_``), autograd, and OffPolicyPPO with the route switched off. Acting and
``evaluate_actions`` run the same ops in the same order, so on one machine they are bit for bit equal
(measured); the assertions allow 1e-6 so that a BLAS that rounds a batch-1 ``mm`` differently from ``F.linear``
still passes. A Gaussian policy's gradient steps backpropagate by hand (``losses_and_gradients``): the losses are
autograd route's, the gradients equal to rounding.
"""

import pathlib

import gymnasium as gym
import numpy as np
import pytest
import torch as th
from gymnasium import spaces
from stable_baselines3.common.callbacks import BaseCallback
from stable_baselines3.common.env_util import make_vec_env
from stable_baselines3.common.policies import ActorCriticPolicy
from stable_baselines3.common.torch_layers import FlattenExtractor
from stable_baselines3.common.utils import obs_as_tensor

from sb3_offppo import OffPolicyPPO
from sb3_offppo.fast_policy import (
    DeferredGaussianLogProbs,
    FusedAdamStep,
    Minibatch,
    MlpPolicyKernels,
    clip_grad_norm_,
    gaussian_log_prob,
    gaussian_surrogate,
    gaussian_surrogate_backward,
    with_fused_adam,
)
from sb3_offppo.objective import (
    clipped_surrogate,
    minibatch_means,
    normalize_advantages,
    normalize_advantages_by_minibatch,
)

TOL = dict(rtol=0, atol=1e-6)


class _BoxObsEnv(gym.Env):
    """A vector observation with any action space (SB3's identity envs observe their action space)."""

    def __init__(self, action_space: spaces.Space) -> None:
        self.observation_space = spaces.Box(-5, 5, (3,), np.float32)
        self.action_space = action_space
        self._t = 0

    def _obs(self) -> np.ndarray:
        return self.np_random.uniform(-5, 5, 3).astype(np.float32)  # the env's seeded generator

    def reset(self, *, seed: int | None = None, options: dict | None = None):
        super().reset(seed=seed)
        self._t = 0
        return self._obs(), {}

    def step(self, action):
        self._t += 1
        reward = float(np.sum(action)) / 10
        return self._obs(), reward, False, self._t >= 20, {}


CASES = {
    "gaussian": ("Pendulum-v1", {}),
    "multicategorical": (lambda: _BoxObsEnv(spaces.MultiDiscrete([3, 2, 4])), {}),
    "bernoulli": (lambda: _BoxObsEnv(spaces.MultiBinary(3)), {}),
    "gaussian_relu_wide": ("Pendulum-v1", {"policy_kwargs": {"activation_fn": th.nn.ReLU, "net_arch": [32, 16]}}),
    "gaussian_separate_extractors": ("Pendulum-v1", {"policy_kwargs": {"share_features_extractor": False}}),
    "gsde": ("Pendulum-v1", {"use_sde": True}),
    "gsde_expln_shared_std": ("Pendulum-v1", {"use_sde": True, "policy_kwargs": {"use_expln": True, "full_std": False}}),
    "categorical": ("CartPole-v1", {}),
}


def _model(case: str, n_envs: int = 1, **kwargs) -> OffPolicyPPO:
    env_id, case_kwargs = CASES[case]

    settings = {"n_steps": 64, "batch_size": 16, "seed": 0, **case_kwargs, **kwargs}
    return OffPolicyPPO("MlpPolicy", make_vec_env(env_id, n_envs=n_envs, seed=0), **settings)


@pytest.mark.parametrize("case", sorted(CASES))
@pytest.mark.parametrize("n_envs", [1, 3])
def test_acting_gives_sb3s_actions_and_log_probs_from_the_same_draws(case: str, n_envs: int) -> None:
    model = _model(case, n_envs)
    kernels = model._fast_policy()
    assert kernels is not None
    policy = model.policy
    policy.set_training_mode(False)
    if model.use_sde:
        policy.reset_noise(n_envs)
    # Move the weights off their initialisation so every term matters.
    with th.no_grad():
        for param in policy.parameters():
            param.add_(0.3 * th.randn_like(param))
    kernels.refresh()
    rng = np.random.default_rng(1)
    for _ in range(50):
        obs = (rng.standard_normal((n_envs, *model.observation_space.shape)) * 2).astype(np.float32)
        state = th.random.get_rng_state()
        with th.no_grad():
            distribution = policy.get_distribution(obs_as_tensor(obs, model.device))
            expected_actions = distribution.get_actions()
            expected_log_prob = distribution.log_prob(expected_actions)
        expected_state = th.random.get_rng_state()
        th.random.set_rng_state(state)
        actions, log_prob = kernels.act(obs)
        # The same random stream: the same draws taken, none more.
        assert th.equal(th.random.get_rng_state(), expected_state)
        np.testing.assert_allclose(actions, expected_actions.numpy(), **TOL)
        np.testing.assert_allclose(log_prob, expected_log_prob.numpy(), **TOL)
        assert actions.dtype == expected_actions.numpy().dtype and log_prob.shape == (n_envs,)


@pytest.mark.parametrize("net_arch", [[64, 64], []])
def test_acting_returns_new_arrays_that_the_next_step_leaves_alone(net_arch: list[int]) -> None:
    """The Gaussian route writes each layer into a buffer kept per batch size; what it returns must not be one."""
    model = _model("gaussian", n_envs=3, policy_kwargs={"net_arch": net_arch})
    kernels = model._fast_policy()
    kernels.refresh()
    first_obs = np.ones((3, 3), np.float32)
    actions, log_prob = kernels.act(first_obs)
    kept = actions.copy(), log_prob.copy()
    th.manual_seed(0)
    kernels.act(-first_obs)
    kernels.act(first_obs[:1])  # another batch size: its own buffers
    assert np.array_equal(actions, kept[0]) and np.array_equal(log_prob, kept[1])
    with th.no_grad():  # and the draw after a step is SB3's draw
        th.manual_seed(0)
        expected = model.policy.get_distribution(th.as_tensor(-first_obs)).get_actions().numpy()
    th.manual_seed(0)
    np.testing.assert_allclose(kernels.act(-first_obs)[0], expected, **TOL)


@pytest.mark.parametrize("case", sorted(CASES))
@pytest.mark.parametrize("entropy_with_grad", [True, False])
def test_evaluate_actions_gives_sb3s_values_log_probs_entropy_and_gradients(case: str, entropy_with_grad: bool) -> None:
    model = _model(case)
    kernels = model._fast_policy()
    assert kernels is not None
    policy = model.policy
    if model.use_sde:
        policy.reset_noise(1)
    obs = th.randn(40, *model.observation_space.shape)
    with th.no_grad():
        actions = policy.get_distribution(obs).get_actions()

    def loss_and_grads(evaluate) -> tuple[list[th.Tensor], list[th.Tensor]]:
        policy.optimizer.zero_grad()
        values, log_prob, entropy = evaluate(obs, actions)
        loss = values.square().mean() - log_prob.mean()
        if entropy_with_grad and entropy is not None:
            loss = loss - 0.1 * entropy.mean()
        loss.backward()
        outputs = [values.detach(), log_prob.detach()] + ([] if entropy is None else [entropy.detach()])
        return outputs, [p.grad.clone() if p.grad is not None else th.zeros_like(p) for p in policy.parameters()]

    expected, expected_grads = loss_and_grads(policy.evaluate_actions)
    got, grads = loss_and_grads(lambda o, a: kernels.evaluate_actions(o, a, entropy_with_grad=entropy_with_grad))
    for a, b in zip(got, expected, strict=True):
        th.testing.assert_close(a, b, **TOL)
    for a, b in zip(grads, expected_grads, strict=True):
        th.testing.assert_close(a, b, **TOL)


@pytest.mark.parametrize(
    "case, kwargs",
    [
        ("gaussian", {}),
        ("gaussian", {"sampling": "all", "buffer_size": 192, "clip_range_vf": 0.2, "ent_coef": 0.01}),
        ("gaussian", {"advantage_normalization": "weighted", "batch_size": 20}),
        ("gaussian", {"target_kl": 1e-6}),  # early stop: the check needs the KL before each step
        ("gsde", {}),
        ("gsde", {"sde_sample_freq": 4, "n_envs": 2}),  # noise resampled mid-rollout; one matrix per env
        ("categorical", {"ent_coef": 0.01}),
        ("multicategorical", {}),
        ("bernoulli", {}),
    ],
)
def test_learning_with_the_fast_route_matches_learning_without_it(case: str, kwargs: dict) -> None:
    """Whole learn() calls: collection (log mu), the gradient steps and their statistics, against SB3's methods."""
    models = []
    for fast in (True, False):
        model = _model(case, **kwargs)
        model.use_fast_policy = fast
        model.learn(192)
        assert (model._fast_policy() is not None) is fast
        models.append(model)
    fast_model, reference = models
    replay_size = reference.replay_buffer.size()
    np.testing.assert_allclose(
        fast_model.replay_buffer.behaviour_log_probs[:replay_size],
        reference.replay_buffer.behaviour_log_probs[:replay_size],
        **TOL,
    )
    for a, b in zip(fast_model.policy.parameters(), reference.policy.parameters(), strict=True):
        th.testing.assert_close(a, b, rtol=0, atol=1e-5)
    # A Gaussian policy's backward is written out (losses_and_gradients), so parameters differ by rounding; the
    # KL estimates (differences of nearly equal terms) carry that at about 1e-4 of their size.
    for key in ("approx_kl", "clip_fraction", "policy_gradient_loss", "value_loss", "entropy_loss", "kl_pi_old_pi_new"):
        assert fast_model.last_update_stats[key] == pytest.approx(reference.last_update_stats[key], rel=1e-3, abs=1e-6)


class _CustomPolicy(ActorCriticPolicy):
    """A user's subclass: the route does not know what it changed, so SB3's methods must run."""


class _ScaledFlatten(FlattenExtractor):
    def forward(self, observations: th.Tensor) -> th.Tensor:
        return 2 * super().forward(observations)


class _DictEnv(gym.Env):
    observation_space = spaces.Dict({"x": spaces.Box(-1, 1, (2,), np.float32)})
    action_space = spaces.Box(-1, 1, (1,), np.float32)

    def reset(self, *, seed=None, options=None):
        super().reset(seed=seed)
        return {"x": np.zeros(2, np.float32)}, {}

    def step(self, action):
        # A reward that depends on the action, so the updates have a gradient to follow.
        x = self.np_random.uniform(-1, 1, 2).astype(np.float32)
        return {"x": x}, float(np.clip(action, -1, 1)[0]), False, False, {}


@pytest.mark.parametrize(
    "make",
    [
        lambda: OffPolicyPPO(_CustomPolicy, "Pendulum-v1", n_steps=64, batch_size=16),
        lambda: OffPolicyPPO(
            "MlpPolicy", "Pendulum-v1", n_steps=64, batch_size=16, policy_kwargs={"activation_fn": th.nn.ELU}
        ),
        lambda: OffPolicyPPO(
            "MlpPolicy", "Pendulum-v1", n_steps=64, batch_size=16, policy_kwargs={"features_extractor_class": _ScaledFlatten}
        ),
        lambda: OffPolicyPPO("MultiInputPolicy", _DictEnv(), n_steps=64, batch_size=16),
    ],
    ids=["subclass", "elu", "custom_extractor", "dict_obs"],
)
def test_policies_the_route_does_not_know_keep_sb3s_methods_and_still_learn(make) -> None:
    model = make()
    assert model._fast_policy() is None
    before = [p.detach().clone() for p in model.policy.parameters()]
    model.learn(128)
    assert model.last_update_stats["n_samples"] > 0
    after = list(model.policy.parameters())
    assert all(th.isfinite(p).all() for p in after)
    assert any(not th.equal(a, b) for a, b in zip(before, after, strict=True))  # the updates moved the networks


def test_a_hook_on_the_policy_switches_the_route_off_so_the_hook_runs() -> None:
    model = _model("gaussian")
    assert model._fast_policy() is not None
    calls: list[int] = []
    handle = model.policy.action_net.register_forward_hook(lambda module, args, output: calls.append(1))
    assert model._fast_policy() is None
    model.learn(64)
    assert calls  # SB3's methods ran, with the hook
    handle.remove()
    assert model._fast_policy() is not None


def test_clip_grad_norm_is_torchs_op_for_op() -> None:
    generator = th.Generator().manual_seed(0)
    for scale in (1e-3, 1.0, 50.0):
        params = [th.nn.Parameter(th.zeros(shape)) for shape in ((64, 11), (64,), (3,), (1,))]
        copies = [th.nn.Parameter(th.zeros_like(p)) for p in params]
        for p, q in zip(params, copies, strict=True):
            p.grad = scale * th.randn(p.shape, generator=generator)
            q.grad = p.grad.clone()
        unclipped = [p.grad.clone() for p in params]
        norm_before = float(th.linalg.vector_norm(th.cat([g.flatten() for g in unclipped])))
        clip_grad_norm_(params, 0.5)
        th.nn.utils.clip_grad_norm_(copies, 0.5)
        for p, q in zip(params, copies, strict=True):
            assert th.equal(p.grad, q.grad)
        # Large gradients (scale 1 and 50: norms near 28 and 1400) come out with norm 0.5; small ones (scale 1e-3,
        # norm below 0.5) are left as they were, bit for bit.
        norm = float(th.linalg.vector_norm(th.cat([p.grad.flatten() for p in params])))
        if scale >= 1:
            assert norm_before > 0.5 and norm == pytest.approx(0.5, rel=1e-5)
        else:
            assert norm_before < 0.5 and all(th.equal(p.grad, g) for p, g in zip(params, unclipped, strict=True))


def test_default_optimiser_is_sb3s_adam_with_the_fused_kernel_and_the_users_choice_is_kept(tmp_path: pathlib.Path) -> None:
    model = OffPolicyPPO("MlpPolicy", "Pendulum-v1", n_steps=64, batch_size=16, seed=0)
    group = model.policy.optimizer.param_groups[0]
    assert isinstance(model.policy.optimizer, th.optim.Adam) and group["fused"] is True and group["eps"] == 1e-5
    model.learn(128)
    model.save(tmp_path / "model.zip")
    loaded = OffPolicyPPO.load(tmp_path / "model.zip")
    assert loaded.policy.optimizer.param_groups[0]["fused"] is True
    for a, b in zip(model.policy.parameters(), loaded.policy.parameters(), strict=True):
        assert th.equal(a, b)
    loaded.set_env(model.get_env())
    loaded.learn(64, reset_num_timesteps=False)
    # The user's optimiser settings and class are left alone.
    assert with_fused_adam({"optimizer_kwargs": {"eps": 1e-8}}, th.device("cpu")) == {"optimizer_kwargs": {"eps": 1e-8}}
    assert with_fused_adam({"optimizer_class": th.optim.SGD}, th.device("cpu")) == {"optimizer_class": th.optim.SGD}
    user = OffPolicyPPO("MlpPolicy", "Pendulum-v1", n_steps=64, policy_kwargs={"optimizer_kwargs": {"eps": 1e-7}})
    assert user.policy.optimizer.param_groups[0]["fused"] is None and user.policy.optimizer.param_groups[0]["eps"] == 1e-7


def test_fused_adam_differs_from_sb3s_adam_only_by_rounding() -> None:
    runs = []
    for kwargs in ({}, {"policy_kwargs": {"optimizer_kwargs": {"eps": 1e-5}}}):
        model = OffPolicyPPO("MlpPolicy", "Pendulum-v1", n_steps=64, batch_size=16, seed=0, **kwargs)
        model.learn(256)
        runs.append(list(model.policy.parameters()))
    assert runs[0][0].shape == runs[1][0].shape
    for a, b in zip(*runs, strict=True):
        th.testing.assert_close(a, b, rtol=0, atol=1e-5)


def test_the_route_is_rebuilt_for_a_new_policy_and_not_saved(tmp_path: pathlib.Path) -> None:
    model = _model("gaussian")
    kernels = model._fast_policy()
    assert isinstance(kernels, MlpPolicyKernels) and kernels.policy is model.policy
    model.save(tmp_path / "model.zip")
    loaded = OffPolicyPPO.load(tmp_path / "model.zip")
    assert loaded._fast_policy() is not None and loaded._fast_policy().policy is loaded.policy


@pytest.mark.parametrize("batch_size, n", [(8, 64), (8, 61), (8, 57), (1, 5), (16, 10)])
@pytest.mark.parametrize("weighted", [False, True])
def test_normalising_every_minibatch_at_once_equals_normalising_each(batch_size: int, n: int, weighted: bool) -> None:
    generator = th.Generator().manual_seed(n)
    advantages = 5 * th.randn(n, generator=generator) + 2
    weights = th.rand(n, generator=generator) * 3 if weighted else None
    got = normalize_advantages_by_minibatch(advantages, batch_size, weights)
    for start in range(0, n, batch_size):
        part = slice(start, start + batch_size)
        chunk = advantages[part]
        # SB3 leaves a minibatch of one sample as it is (SB3 issue #325).
        expected = chunk if len(chunk) == 1 else normalize_advantages(chunk, None if weights is None else weights[part])
        th.testing.assert_close(got[part], expected, rtol=0, atol=1e-6)


@pytest.mark.parametrize("batch_size, n", [(8, 64), (8, 61), (10, 7)])
def test_minibatch_means_are_the_means_of_each_minibatch(batch_size: int, n: int) -> None:
    values = th.randn(n, generator=th.Generator().manual_seed(0))
    expected = th.stack([values[s : s + batch_size].mean() for s in range(0, n, batch_size)])
    th.testing.assert_close(minibatch_means(values, batch_size), expected, rtol=0, atol=1e-7)


def _adam(params: list[th.nn.Parameter], **kwargs) -> th.optim.Adam:
    return th.optim.Adam(params, lr=3e-4, eps=1e-5, **kwargs)


def test_fused_adam_step_is_the_optimisers_step_bit_for_bit() -> None:
    generator = th.Generator().manual_seed(0)
    shapes = ((64, 11), (64,), (3, 64), (3,))
    params_a = [th.nn.Parameter(th.randn(shape, generator=generator)) for shape in shapes]
    params_b = [th.nn.Parameter(p.detach().clone()) for p in params_a]
    optimizer_a, optimizer_b = _adam(params_a, fused=True), _adam(params_b, fused=True)
    assert FusedAdamStep.for_optimizer(optimizer_b) is None  # no state before the first step
    step = None
    for i in range(60):
        for p, q in zip(params_a, params_b, strict=True):
            p.grad = th.randn(p.shape, generator=generator)
            q.grad = p.grad.clone()
        optimizer_a.step()
        if step is None:
            optimizer_b.step()
            step = FusedAdamStep.for_optimizer(optimizer_b)
            assert step is not None
        else:
            assert step.step()
        if i == 30:  # a new learning rate between updates (lr_adaptation, schedules): read when it is built
            for optimizer in (optimizer_a, optimizer_b):
                optimizer.param_groups[0]["lr"] = 1e-3
            step = FusedAdamStep.for_optimizer(optimizer_b)
    for p, q in zip(params_a, params_b, strict=True):
        assert th.equal(p, q)
    state_a, state_b = optimizer_a.state_dict()["state"], optimizer_b.state_dict()["state"]
    for key in state_a:
        for name in ("step", "exp_avg", "exp_avg_sq"):
            assert th.equal(state_a[key][name], state_b[key][name])
    # A parameter without a gradient: nothing done, the caller uses optimizer.step().
    params_b[0].grad = None
    assert step is not None and not step.step()


@pytest.mark.parametrize(
    "make",
    [
        lambda ps: _adam(ps),  # not fused
        lambda ps: _adam(ps, fused=True, amsgrad=True),
        lambda ps: th.optim.AdamW(ps, fused=True),
        lambda ps: th.optim.SGD(ps, lr=0.1),
    ],
    ids=["unfused", "amsgrad", "adamw", "sgd"],
)
def test_fused_adam_step_is_only_used_where_it_is_exactly_adams_step(make) -> None:
    params = [th.nn.Parameter(th.randn(4))]
    optimizer = make(params)
    params[0].grad = th.ones(4)
    optimizer.step()
    assert FusedAdamStep.for_optimizer(optimizer) is None


def test_fused_adam_step_steps_aside_for_optimiser_hooks() -> None:
    params = [th.nn.Parameter(th.randn(4))]
    optimizer = _adam(params, fused=True)
    params[0].grad = th.ones(4)
    optimizer.step()
    assert FusedAdamStep.for_optimizer(optimizer) is not None
    handle = optimizer.register_step_post_hook(lambda opt, args, kwargs: None)
    assert FusedAdamStep.for_optimizer(optimizer) is None
    handle.remove()
    assert FusedAdamStep.for_optimizer(optimizer) is not None


@pytest.mark.parametrize("case", ["categorical", "gsde"])
def test_learning_with_the_adam_kernel_call_matches_optimizer_step(case: str, monkeypatch: pytest.MonkeyPatch) -> None:
    # Policies off the written-out route: there the fused Adam's kernel call takes the steps (on the written-out
    # route FlatAdam does, test_flat_adam.py). A spy shows it did, then the same learning without it.
    import sb3_offppo.offppo as offppo_module

    taken: list[bool] = []
    kernel_step = offppo_module.FusedAdamStep.step

    def spy(self: FusedAdamStep) -> bool:
        taken.append(kernel_step(self))
        return taken[-1]

    monkeypatch.setattr(offppo_module.FusedAdamStep, "step", spy)
    fast = _model(case, sampling="all", buffer_size=192)
    fast.learn(192)
    assert taken and all(taken)  # every step after the optimiser's first (its state exists from then on)
    monkeypatch.setattr(offppo_module.FusedAdamStep, "for_optimizer", classmethod(lambda cls, optimizer: None))
    taken.clear()
    reference = _model(case, sampling="all", buffer_size=192)
    reference.learn(192)
    assert not taken
    for a, b in zip(fast.policy.parameters(), reference.policy.parameters(), strict=True):
        assert th.equal(a, b)


def _autograd_reference(mean, log_std, actions, old_log_prob, advantages, weights, clip_range):
    """The same loss through torch's Normal and clipped_surrogate, differentiated by autograd."""
    distribution = th.distributions.Normal(mean, th.ones_like(mean) * log_std.exp())
    log_prob = distribution.log_prob(actions).sum(dim=1)
    return -clipped_surrogate(log_prob, old_log_prob, advantages, weights, clip_range).mean(), log_prob


def _surrogate_inputs(n: int, dtype: th.dtype, seed: int, ties: bool = False):
    generator = th.Generator().manual_seed(seed)
    mean = th.randn(n, 3, generator=generator, dtype=dtype, requires_grad=True)
    log_std = (0.3 * th.randn(3, generator=generator, dtype=dtype)).requires_grad_()
    actions = th.randn(n, 3, generator=generator, dtype=dtype)
    with th.no_grad():
        log_prob = th.distributions.Normal(mean, log_std.exp()).log_prob(actions).sum(1)
    # ratios spread over both sides of the clip range (and exactly 1 with ties: inside, where both terms tie).
    old_log_prob = log_prob if ties else log_prob + 0.4 * th.randn(n, generator=generator, dtype=dtype)
    advantages = th.randn(n, generator=generator, dtype=dtype)
    if ties:
        advantages[::4] = 0.0
    weights = th.rand(n, generator=generator, dtype=dtype) * 2
    return mean, log_std, actions, old_log_prob, advantages, weights


@pytest.mark.parametrize("ties", [False, True])
def test_gaussian_surrogate_matches_autograd_of_normal_and_clipped_surrogate(ties: bool) -> None:
    for seed in range(5):
        inputs = _surrogate_inputs(64, th.float32, seed, ties)
        surrogate = gaussian_surrogate(*(x.detach() for x in inputs), 0.2)
        expected_loss, expected_log_prob = _autograd_reference(*inputs, 0.2)
        # The forward is SB3's ops: the same numbers.
        assert th.equal(surrogate.loss, expected_loss) and th.equal(surrogate.log_prob, expected_log_prob)
        grads = gaussian_surrogate_backward(surrogate)
        expected = th.autograd.grad(expected_loss, inputs[:2], retain_graph=True)
        for a, b in zip(grads, expected, strict=True):
            th.testing.assert_close(a, b, rtol=1e-5, atol=1e-7)
        # With the gradient of a later term through the log-probabilities as well.
        extra = 0.6 * expected_log_prob.detach() / len(expected_log_prob)  # d(0.3 mean(log_prob^2))/dlog_prob
        mixed = gaussian_surrogate_backward(surrogate, extra)
        mixed_expected = th.autograd.grad(expected_loss + 0.3 * expected_log_prob.square().mean(), inputs[:2])
        for a, b in zip(mixed, mixed_expected, strict=True):
            th.testing.assert_close(a, b, rtol=1e-5, atol=1e-7)


class _WrittenOutSurrogate(th.autograd.Function):
    """The written-out gradient as an autograd node, so that ``gradcheck`` can compare it with finite differences."""

    @staticmethod
    def forward(ctx, mean, log_std, actions, old_log_prob, advantages, weights):  # type: ignore[no-untyped-def]
        surrogate = gaussian_surrogate(mean, log_std, actions, old_log_prob, advantages, weights, 0.2)
        ctx.surrogate = surrogate
        return surrogate.loss

    @staticmethod
    def backward(ctx, grad_loss):  # type: ignore[no-untyped-def]
        d_mean, d_log_std = gaussian_surrogate_backward(ctx.surrogate)
        return d_mean * grad_loss, d_log_std * grad_loss, None, None, None, None


def test_gaussian_surrogate_backward_passes_gradcheck() -> None:
    mean, log_std, actions, old_log_prob, advantages, weights = _surrogate_inputs(12, th.float64, 0)
    # No ratio within rounding of a clip bound, where the loss has a kink and finite differences disagree.
    ratio = th.exp(th.distributions.Normal(mean, log_std.exp()).log_prob(actions).sum(1) - old_log_prob).detach()
    assert ((ratio - 0.8).abs() > 1e-3).all() and ((ratio - 1.2).abs() > 1e-3).all()
    assert ((ratio < 0.8) | (ratio > 1.2)).any() and ((ratio > 0.8) & (ratio < 1.2)).any()  # both sides of the clip

    def function(mean: th.Tensor, log_std: th.Tensor) -> th.Tensor:
        return _WrittenOutSurrogate.apply(mean, log_std, actions, old_log_prob, advantages, weights)

    assert th.autograd.gradcheck(function, (mean, log_std))


WRITTEN_OUT_CASES = {
    "tanh_64_64": ("gaussian", {}),
    "relu_32_16": ("gaussian_relu_wide", {}),
    "separate_extractors": ("gaussian_separate_extractors", {}),
    "three_layers": ("gaussian", {"policy_kwargs": {"net_arch": [16, 24, 8]}}),
    "no_hidden_layer": ("gaussian", {"policy_kwargs": {"net_arch": []}}),
    "value_clip_and_entropy": ("gaussian", {"clip_range_vf": 0.05, "ent_coef": 0.01}),
}


@pytest.mark.parametrize("name", sorted(WRITTEN_OUT_CASES))
def test_written_out_backward_gives_autograds_losses_and_gradients(name: str) -> None:
    """MlpPolicyKernels.losses_and_gradients against OffPolicyPPO's autograd route (SB3's evaluate_actions,
    clipped_surrogate, F.mse_loss, loss.backward()) on the same minibatch: the losses and log-probabilities equal,
    every parameter's gradient equal to rounding."""
    case, kwargs = WRITTEN_OUT_CASES[name]
    model = _model(case, **kwargs)
    model.learn(64)  # a trained log_std and networks, not the initial ones
    policy = model.policy
    kernels = model._fast_policy()
    parameters = list(policy.parameters())
    assert kernels is not None and kernels.prepare_gradient_steps(parameters)
    generator = th.Generator().manual_seed(1)
    n = 40
    obs = th.randn(n, *model.observation_space.shape, generator=generator)
    with th.no_grad():
        actions = policy.get_distribution(obs).get_actions()
        old_log_prob = policy.evaluate_actions(obs, actions)[1] + 0.3 * th.randn(n, generator=generator)
        old_values = policy.predict_values(obs).flatten() + 0.1 * th.randn(n, generator=generator)
    advantages = th.randn(n, generator=generator)
    weights = 2 * th.rand(n, generator=generator)
    returns = th.randn(n, generator=generator)
    clip_range, clip_range_vf = 0.2, model.clip_range_vf(1.0) if model.clip_range_vf is not None else None
    data = Minibatch(obs, actions, old_log_prob, advantages, weights, returns, old_values)
    if clip_range_vf is not None:  # some values inside the value clip, some outside
        change = (policy.predict_values(obs).flatten() - old_values).abs()
        assert (change < clip_range_vf).any() and (change > clip_range_vf).any()

    got = kernels.losses_and_gradients(data, clip_range, clip_range_vf, model.vf_coef, model.ent_coef)
    grads = [p.grad.clone() for p in parameters]
    policy.optimizer.zero_grad()
    expected = model._minibatch_losses(policy.evaluate_actions, data, clip_range, clip_range_vf, model.ent_coef != 0)
    expected[-1].backward()
    for key, a, b in zip(got._fields, got, expected, strict=True):
        rtol = 1e-6 if key in ("entropy_loss", "loss") else 0  # the entropy as one row's, not the mean of n equal
        th.testing.assert_close(a, b.detach(), rtol=rtol, atol=0, msg=key)
    for param, a in zip(parameters, grads, strict=True):
        th.testing.assert_close(a, param.grad, rtol=1e-5, atol=1e-7)
    assert all(g.abs().sum() > 0 for g in grads)


def test_written_out_backward_steps_aside_for_frozen_parameters_and_other_distributions() -> None:
    """Autograd leaves a frozen parameter without gradient (Adam skips it); the written-out backward would write
    one, so it steps aside; as it does for a distribution it does not know."""
    model = _model("gaussian")
    model.policy.value_net.weight.requires_grad_(False)
    frozen = model.policy.value_net.weight.detach().clone()
    assert not model._fast_policy().prepare_gradient_steps(list(model.policy.parameters()))
    model.learn(128)
    assert th.equal(model.policy.value_net.weight, frozen)
    categorical = _model("categorical")
    assert not categorical._fast_policy().prepare_gradient_steps(list(categorical.policy.parameters()))


@pytest.mark.parametrize("kind", ["tensor", "post_accumulate", "module_backward"])
def test_written_out_backward_steps_aside_for_backward_hooks_so_they_run(kind: str) -> None:
    model = _model("gaussian")
    calls: list[int] = []
    weight = model.policy.action_net.weight
    if kind == "tensor":
        handle = weight.register_hook(lambda grad: calls.append(1))
    elif kind == "post_accumulate":
        handle = weight.register_post_accumulate_grad_hook(lambda param: calls.append(1))
    else:
        handle = model.policy.value_net.register_full_backward_hook(lambda module, grad_in, grad_out: calls.append(1))
    if kind == "module_backward":  # the module must be called: SB3's methods for everything
        assert model._fast_policy() is None
    else:
        assert not model._fast_policy().prepare_gradient_steps(list(model.policy.parameters()))
    model.learn(64)
    assert calls  # autograd ran the gradient steps, with the hook
    handle.remove()
    assert model._fast_policy().prepare_gradient_steps(list(model.policy.parameters()))


def test_the_compiled_gradient_step_learns_as_the_eager_one_and_saves(tmp_path: pathlib.Path) -> None:
    """compile_gradient_step: losses_and_gradients through torch.compile gives the eager step's learning to
    rounding, and the compiled function is not part of what a model saves."""
    models = []
    for compiled in (False, True):
        model = _model("gaussian", sampling="all", buffer_size=192, clip_range_vf=0.2)
        model.compile_gradient_step = compiled
        model.learn(192)
        models.append(model)
    eager, compiled_model = models
    assert compiled_model._kernels._compiled_step is not None and eager._kernels._compiled_step is None
    # Compiling left torch.distributions' argument validation as it was (dynamo switches it off process-wide).
    assert th.distributions.Distribution._validate_args is True
    for a, b in zip(compiled_model.policy.parameters(), eager.policy.parameters(), strict=True):
        th.testing.assert_close(a, b, rtol=0, atol=1e-5)
    for key in ("approx_kl", "clip_fraction", "policy_gradient_loss", "value_loss", "kl_pi_old_pi_new"):
        assert compiled_model.last_update_stats[key] == pytest.approx(eager.last_update_stats[key], rel=1e-3, abs=1e-6)
    compiled_model.save(tmp_path / "model.zip")
    loaded = OffPolicyPPO.load(tmp_path / "model.zip")
    for a, b in zip(loaded.policy.parameters(), compiled_model.policy.parameters(), strict=True):
        assert th.equal(a, b)


@pytest.mark.parametrize("action_dim, n_envs", [(1, 1), (3, 2), (8, 1), (17, 3)])
def test_deferred_log_probs_are_the_per_step_ones_bit_for_bit(action_dim: int, n_envs: int) -> None:
    rng = np.random.default_rng(action_dim)
    scale = np.exp(0.3 * rng.standard_normal(action_dim)).astype(np.float32)
    two_var, log_scale = (2 * scale * scale).astype(np.float32), np.log(scale).astype(np.float32)
    means = [rng.standard_normal((n_envs, action_dim)).astype(np.float32) for _ in range(50)]
    actions = [m + scale * rng.standard_normal((n_envs, action_dim)).astype(np.float32) for m in means]
    per_step = [gaussian_log_prob(a, m, two_var, log_scale) for a, m in zip(actions, means, strict=True)]
    deferred = DeferredGaussianLogProbs(two_var, log_scale)
    buffer = np.empty_like(means[0])
    for mean, action in zip(means, actions, strict=True):
        buffer[:] = mean  # act()'s mean buffer: overwritten at the next step, so record() must copy it
        deferred.record(buffer, action)
    buffer[:] = np.nan
    assert len(deferred) == 50
    got = np.concatenate([deferred.pop(20), deferred.pop(30)])
    assert got.shape == (50, n_envs) and got.dtype == np.float32
    np.testing.assert_array_equal(got, np.stack(per_step))
    # And torch's Normal.log_prob, summed over the action dims.
    expected = th.distributions.Normal(th.as_tensor(np.stack(means)), th.as_tensor(scale)).log_prob(
        th.as_tensor(np.stack(actions))
    )
    np.testing.assert_allclose(got, expected.sum(-1).numpy(), rtol=0, atol=1e-5)
    with pytest.raises(ValueError, match="n must be in"):
        deferred.pop(1)


def test_deferred_log_mu_gives_the_replay_and_the_updates_of_per_step_log_mu(monkeypatch: pytest.MonkeyPatch) -> None:
    deferred = _model("gaussian", n_envs=2)
    deferred.learn(256)
    assert deferred._fast_policy().defers_log_probs()
    monkeypatch.setattr(MlpPolicyKernels, "defers_log_probs", lambda self: False)
    per_step = _model("gaussian", n_envs=2)
    per_step.learn(256)
    np.testing.assert_array_equal(deferred.replay_buffer.behaviour_log_probs, per_step.replay_buffer.behaviour_log_probs)
    assert np.isfinite(deferred.replay_buffer.behaviour_log_probs).all()
    for a, b in zip(deferred.policy.parameters(), per_step.policy.parameters(), strict=True):
        assert th.equal(a, b)


class _SaveReplayAtStep(BaseCallback):
    """Saves the replay in the middle of a rollout, then stops training (or raises) a few steps later."""

    def __init__(self, path: pathlib.Path, end: str) -> None:
        super().__init__()
        self.path, self.end = path, end

    def _on_step(self) -> bool:
        if self.n_calls == 40:  # the first rollout (64 steps) has stored 40 of its steps
            self.model.save_replay_buffer(self.path)
        if self.n_calls == 50:
            if self.end == "raise":
                raise RuntimeError("a callback failed")
            return False
        return True


@pytest.mark.parametrize("end", ["stop", "raise"])
def test_a_replay_saved_or_left_mid_rollout_has_every_log_mu(tmp_path: pathlib.Path, end: str) -> None:
    model = _model("gaussian")
    callback = _SaveReplayAtStep(tmp_path / "replay.pkl", end)
    if end == "raise":
        with pytest.raises(RuntimeError, match="a callback failed"):
            model.learn(256, callback=callback)
    else:
        model.learn(256, callback=callback)
    replay = model.replay_buffer
    assert replay.size() == 50 and np.isfinite(replay.behaviour_log_probs[:50]).all()
    saved = OffPolicyPPO("MlpPolicy", "Pendulum-v1", n_steps=64, batch_size=16)
    saved.load_replay_buffer(tmp_path / "replay.pkl", truncate_last_traj=False)
    assert saved.replay_buffer.size() == 40
    np.testing.assert_array_equal(saved.replay_buffer.behaviour_log_probs[:40], replay.behaviour_log_probs[:40])
    # They are the policy's log-probabilities of the stored actions (that rollout's policy: the first update
    # happened at step 64, after these steps).
    reference = _model("gaussian")
    reference.use_fast_policy = False
    reference.learn(40)
    np.testing.assert_allclose(replay.behaviour_log_probs[:40], reference.replay_buffer.behaviour_log_probs[:40], **TOL)
