"""A faster route through SB3's ``MlpPolicy`` (``ActorCriticPolicy``) for collection and gradient steps.

The numbers are SB3's: every forward op is the one SB3 2.9.2 and torch 2.13 run (``F.linear`` for each
``nn.Linear``, the activation, ``DiagGaussianDistribution``'s ``ones_like(mean) * exp(log_std)`` scale and
``torch.distributions.Normal``'s ``log_prob``/``entropy`` formulas, in their order), so actions, ``log mu``,
values, log-probabilities and their autograd gradients are bit for bit those of ``policy.get_distribution`` /
``policy.evaluate_actions`` (tests/test_fast_policy.py checks it), and the random stream is the same (one
``normal_`` per step, as ``Normal.rsample``). The one exception is by design: for a Gaussian policy a gradient
step's backward is written out (:meth:`MlpPolicyKernels.losses_and_gradients`: the losses are SB3's, the gradient
equals autograd's to rounding). What it leaves out is overhead: module ``__call__`` dispatch, the distribution objects
and their argument validation (two host syncs per construction and one per ``log_prob``), and, when acting,
autograd (detached weight views), an allocation per op (each layer writes into a buffer kept per batch size) and
torch's per-op cost on tiny tensors (the Gaussian head runs in numpy, whose ``+ - * /`` are IEEE-rounded exactly
as torch's).

It applies only where it is exactly SB3's computation: the class is ``ActorCriticPolicy`` itself, the
observation space a non-image ``Box`` through ``FlattenExtractor``, the extractor SB3's ``MlpExtractor`` of
``Linear`` layers and ``Tanh``/``ReLU`` activations, and no hooks. Anything else (a custom policy, CNN or
dict observations, other activations) keeps SB3's own methods. When acting, ``DiagGaussianDistribution`` and SB3's
Categorical, MultiCategorical, Bernoulli and gSDE heads sample as functions (the same draws and values as the
distribution objects); any other distribution takes SB3's head on the fast latent features.
"""

import math
from typing import Any, NamedTuple

import numpy as np
import torch as th
import torch.nn.functional as F
from gymnasium import spaces
from stable_baselines3.common.distributions import (
    BernoulliDistribution,
    CategoricalDistribution,
    DiagGaussianDistribution,
    MultiCategoricalDistribution,
    StateDependentNoiseDistribution,
    sum_independent_dims,
)
from stable_baselines3.common.policies import ActorCriticPolicy
from stable_baselines3.common.preprocessing import is_image_space
from stable_baselines3.common.torch_layers import FlattenExtractor, MlpExtractor
from torch import nn

LOG_SQRT_2PI = math.log(math.sqrt(2 * math.pi))
# The constant as float32 torch uses it with a float32 tensor (and numpy with a Python float, NEP 50).
_LOG_SQRT_2PI_F32 = np.float32(LOG_SQRT_2PI)
_ACTIVATIONS = {nn.Tanh: th.tanh, nn.ReLU: th.relu}
_ACTIVATIONS_INPLACE = {th.tanh: th.tanh_, th.relu: th.relu_}

# torch's own backward of each activation from its output: what autograd runs for it.
_ACTIVATION_BACKWARD = {
    th.tanh: th.ops.aten.tanh_backward.default,
    th.relu: lambda grad, output: th.ops.aten.threshold_backward.default(grad, output, 0),
}


def _has_hooks(module: nn.Module) -> bool:
    # Module hooks, forward and backward: either needs the module to be called.
    return any(
        m._forward_hooks or m._forward_pre_hooks or m._backward_hooks or m._backward_pre_hooks for m in module.modules()
    )


def _global_hooks() -> bool:
    from torch.nn.modules import module as module_globals

    return bool(
        module_globals._global_forward_hooks
        or module_globals._global_forward_pre_hooks
        or module_globals._global_backward_hooks
        or module_globals._global_backward_pre_hooks
    )


def _has_gradient_hooks(parameters: list[nn.Parameter]) -> bool:
    # Tensor hooks on a parameter's gradient: autograd calls them, a written-out backward would not.
    return any(param._backward_hooks or getattr(param, "_post_accumulate_grad_hooks", None) for param in parameters)


def _mlp_layers(sequential: nn.Module) -> list | None:
    """``[(Linear, activation function or None), ...]`` of an ``nn.Sequential`` of Linear and activations."""
    if not isinstance(sequential, nn.Sequential):
        return None
    layers: list = []
    for module in sequential:
        if type(module) is nn.Linear:
            layers.append([module, None])
        elif type(module) in _ACTIVATIONS and layers and layers[-1][1] is None:
            layers[-1][1] = _ACTIVATIONS[type(module)]
        else:
            return None
    return layers


def _forward(layers: list, x: th.Tensor) -> th.Tensor:
    for linear, activation in layers:
        x = F.linear(x, linear.weight, linear.bias)
        if activation is not None:
            x = activation(x)
    return x


def normal_log_prob(value: th.Tensor, loc: th.Tensor, scale: th.Tensor) -> th.Tensor:
    """``torch.distributions.Normal(loc, scale).log_prob(value)`` of torch 2.13, op for op, without the object."""
    return -((value - loc) ** 2) / (2 * scale**2) - scale.log() - LOG_SQRT_2PI


def categorical_sample(logits: th.Tensor) -> tuple[th.Tensor, th.Tensor]:
    """Actions ``[n]`` and log-probabilities ``[n]`` of ``Categorical(logits=logits).sample()`` and ``.log_prob``, op
    for op as torch 2.13 computes them (``logits - logsumexp``, ``softmax``, ``multinomial(probs, 1, True)``, a
    ``gather``): the same numbers and the same draw, without the object and its argument checks."""
    normalized = logits - logits.logsumexp(dim=-1, keepdim=True)
    actions = th.multinomial(F.softmax(normalized, dim=-1), 1, True).T.reshape(-1)
    return actions, normalized.gather(-1, actions.unsqueeze(-1)).squeeze(-1)


def _multi_categorical_sampler(action_dims: list[int]) -> Any:
    def sample(logits: th.Tensor) -> tuple[th.Tensor, th.Tensor]:
        """SB3's ``MultiCategoricalDistribution``: one :func:`categorical_sample` per split of the logits, drawn in
        order, actions stacked ``[n, len(action_dims)]`` and log-probabilities summed."""
        drawn = [categorical_sample(split) for split in th.split(logits, action_dims, dim=1)]
        actions = th.stack([actions for actions, _ in drawn], dim=1)
        return actions, th.stack([log_prob for _, log_prob in drawn], dim=1).sum(dim=1)

    return sample


def bernoulli_sample(logits: th.Tensor) -> tuple[th.Tensor, th.Tensor]:
    """SB3's ``BernoulliDistribution``: ``bernoulli(sigmoid(logits))`` and ``-binary_cross_entropy_with_logits``
    summed over the dims, as ``Bernoulli(logits=logits)``'s ``sample`` and ``log_prob`` (torch 2.13)."""
    actions = th.bernoulli(th.sigmoid(logits))
    return actions, (-F.binary_cross_entropy_with_logits(logits, actions, reduction="none")).sum(dim=1)


def _discrete_head(action_dist: Any) -> Any:
    """The sampling function for SB3's discrete distributions, ``None`` for any other."""
    if type(action_dist) is CategoricalDistribution:
        return categorical_sample
    if type(action_dist) is MultiCategoricalDistribution:
        return _multi_categorical_sampler(list(action_dist.action_dims))
    if type(action_dist) is BernoulliDistribution:
        return bernoulli_sample
    return None


def gaussian_log_prob(actions: np.ndarray, mean: np.ndarray, two_var: np.ndarray, log_scale: np.ndarray) -> np.ndarray:
    """``Normal(mean, scale).log_prob(actions)`` summed over the last (action) dim, as torch computes it in float32:
    ``-((a - loc) ** 2) / (2 var) - log(scale) - log(sqrt(2 pi))``, op for op as numpy ufuncs writing in place (half
    the time of the expression; numpy's ``+ - * /`` round as torch's). Elementwise, with one sum per row: the same
    numbers for one step ``[n_envs, d]`` or many stacked ``[steps, n_envs, d]``."""
    log_prob = np.subtract(actions, mean)
    np.multiply(log_prob, log_prob, out=log_prob)
    np.negative(log_prob, out=log_prob)
    np.divide(log_prob, two_var, out=log_prob)
    np.subtract(log_prob, log_scale, out=log_prob)
    np.subtract(log_prob, _LOG_SQRT_2PI_F32, out=log_prob)
    return np.add.reduce(log_prob, axis=-1)  # ndarray.sum without its Python wrapper


class DeferredGaussianLogProbs:
    """The log-probabilities of steps that :meth:`MlpPolicyKernels.act` sampled with ``defer=True``, under one
    rollout's scale, computed when they are needed (:meth:`pop`, called by the replay that holds the steps)."""

    def __init__(self, two_var: np.ndarray, log_scale: np.ndarray) -> None:
        self.two_var, self.log_scale = two_var, log_scale
        self.means: list[np.ndarray] = []
        self.actions: list[np.ndarray] = []

    def record(self, mean: np.ndarray, actions: np.ndarray) -> None:
        # The mean is act()'s buffer, overwritten at the next step: a copy. The actions are a new array already.
        self.means.append(mean.copy())
        self.actions.append(actions)

    def __len__(self) -> int:
        return len(self.means)

    def pop(self, n: int) -> np.ndarray:
        """``[n, n_envs]``: the log-probabilities of the ``n`` oldest recorded steps, which are then forgotten."""
        if not 0 < n <= len(self.means):
            raise ValueError(f"n must be in [1, {len(self.means)}] (the steps recorded), got {n}")
        means, actions = np.stack(self.means[:n]), np.stack(self.actions[:n])
        del self.means[:n], self.actions[:n]
        return gaussian_log_prob(actions, means, self.two_var, self.log_scale)


class MlpPolicyKernels:
    """The fast route for one policy; build it with :meth:`for_policy` (``None`` where it does not apply)."""

    def __init__(self, policy: ActorCriticPolicy, pi_layers: list, vf_layers: list) -> None:
        self.policy = policy
        self.pi_layers = pi_layers
        self.vf_layers = vf_layers
        # Modules, not their tensors: load_state_dict and .to() keep the modules and replace the values.
        self.action_net: nn.Linear = policy.action_net  # type: ignore[assignment]
        self.value_net: nn.Linear = policy.value_net  # type: ignore[assignment]
        self.gaussian = type(policy.action_dist) is DiagGaussianDistribution
        # Categorical, MultiCategorical, Bernoulli and gSDE heads sample without distribution objects too.
        linear_head = type(policy.action_net) is nn.Linear
        self.discrete_head = _discrete_head(policy.action_dist) if linear_head else None
        self.gsde = linear_head and type(policy.action_dist) is StateDependentNoiseDistribution
        self._compiled_step: Any = None  # compiled_losses_and_gradients(), made at its first use
        # OffPolicyPPO's sb3_offppo.flat_adam.FlatAdam for this policy's optimiser, kept between updates.
        self.flat_adam: Any = None
        # Set by refresh() before each rollout.
        self._scale = self._two_var = self._log_scale = np.empty(0, dtype=np.float32)
        self.deferred = DeferredGaussianLogProbs(self._two_var, self._log_scale)

    @classmethod
    def for_policy(cls, policy: nn.Module) -> "MlpPolicyKernels | None":
        if type(policy) is not ActorCriticPolicy:
            return None
        space = policy.observation_space
        if not isinstance(space, spaces.Box) or (policy.normalize_images and is_image_space(space)):
            return None
        if policy.share_features_extractor:
            extractors = [policy.features_extractor]
        else:
            extractors = [policy.pi_features_extractor, policy.vf_features_extractor]
        if any(type(extractor) is not FlattenExtractor for extractor in extractors):
            return None
        if type(policy.mlp_extractor) is not MlpExtractor or policy.squash_output:
            return None
        pi_layers = _mlp_layers(policy.mlp_extractor.policy_net)
        vf_layers = _mlp_layers(policy.mlp_extractor.value_net)
        if pi_layers is None or vf_layers is None or type(policy.value_net) is not nn.Linear:
            return None
        if type(policy.action_dist) is DiagGaussianDistribution and type(policy.action_net) is not nn.Linear:
            return None
        return cls(policy, pi_layers, vf_layers)

    def usable(self) -> bool:
        """Checked per rollout and per update: a module hook (forward or backward, on the policy's modules or
        global) registered since would not be called on this route."""
        return not (_has_hooks(self.policy) or _global_hooks())

    @staticmethod
    def _features(obs: th.Tensor) -> th.Tensor:
        # preprocess_obs of a non-image Box, then FlattenExtractor's nn.Flatten().
        return th.flatten(obs.float(), 1)

    # ----------------------------------------------------------------- acting
    def refresh(self) -> None:
        """Once per rollout: views of the actor's weights, transposed for ``mm`` (they follow the optimiser's
        in-place steps), and the Gaussian's scale from ``log_std`` (it changes only in updates)."""
        self._acting_layers = [
            (linear.weight.detach().t(), linear.bias.detach(), _ACTIVATIONS_INPLACE.get(activation))
            for linear, activation in self.pi_layers
        ]
        self._acting_head = (self.action_net.weight.detach().t(), self.action_net.bias.detach())
        self._on_cpu = self.policy.device.type == "cpu"  # policy.device walks the parameters: not per step
        self._acting_buffers: dict[int, tuple] = {}  # by batch size (n_envs), made at the first step
        if self.gsde:
            with th.inference_mode():
                distribution = self.policy.action_dist
                self._gsde_std_squared = distribution.get_std(self.policy.log_std) ** 2  # type: ignore[attr-defined]
        if self.gaussian:
            with th.inference_mode():
                scale = self.policy.log_std.exp()  # ones_like(mean) * exp(log_std): the same values per row
                self._scale = scale.numpy().copy()
                self._two_var = (2 * scale**2).numpy().copy()
                self._log_scale = scale.log().numpy().copy()
        # The steps of this rollout whose log-probabilities act(defer=True) leaves for later (this rollout's scale).
        self.deferred = DeferredGaussianLogProbs(self._two_var, self._log_scale)

    def defers_log_probs(self) -> bool:
        """Whether :meth:`act` can leave the log-probabilities to :attr:`deferred` (a Gaussian policy on the CPU)."""
        return self.gaussian and self._on_cpu

    def act(self, obs: np.ndarray, defer: bool = False) -> tuple[np.ndarray, np.ndarray | None]:
        """Sample actions of ``pi(.|obs)`` and their log-probabilities, as ``get_distribution(obs)``'s
        ``get_actions()`` and ``log_prob`` would (same values, same draws). Call :meth:`refresh` first.

        With ``defer`` (where :meth:`defers_log_probs`), the log-probabilities are ``None`` and the step is recorded
        in :attr:`deferred`, which computes them later for all its steps at once: the same ops on stacked arrays,
        so the same numbers, without seven numpy calls per step."""
        policy = self.policy
        if not self._on_cpu:
            return self._act_on_device(obs)
        if not (self.gaussian or self.gsde or self.discrete_head is not None):
            # Any other head: the latent here, SB3's distribution head on it. preprocess_obs (float) and
            # FlattenExtractor, in numpy: the same float32 values as torch's .float().
            features = np.asarray(obs).reshape(len(obs), -1).astype(np.float32)
            with th.inference_mode():
                distribution = policy._get_action_dist_from_latent(_forward(self.pi_layers, th.from_numpy(features)))
                actions = distribution.get_actions()
                return actions.numpy(), distribution.log_prob(actions).numpy()
        buffers = self._acting_buffers.get(len(obs))
        if buffers is None:
            buffers = self._acting_buffers[len(obs)] = self._make_acting_buffers(len(obs))
        features, features_np, mean_t, mean, noise_t, noise = buffers[:6]
        # preprocess_obs (float) and FlattenExtractor into the features buffer: astype's float32 values.
        np.copyto(features_np, np.asarray(obs).reshape(len(obs), -1), casting="unsafe")
        # No autograd to switch off: the weight views are detached, the buffers need no grad. F.linear's own
        # addmm into the layer's buffer and the activation in place: the same values, no allocation per step.
        hidden = features
        for (weight_t, bias, activation_), out in zip(self._acting_layers, buffers[6:], strict=True):
            th.addmm(bias, hidden, weight_t, out=out)
            if activation_ is not None:
                activation_(out)
            hidden = out
        th.addmm(self._acting_head[1], hidden, self._acting_head[0], out=mean_t)
        if self.discrete_head is not None:
            # The head's output is the logits: the distribution's sample and log_prob as functions, into new tensors.
            actions_t, log_prob_t = self.discrete_head(mean_t)
            return actions_t.numpy(), log_prob_t.numpy()
        if self.gsde:
            actions_t, log_prob_t = self._gsde_sample(hidden, mean_t)
            return actions_t.numpy(), log_prob_t.numpy()
        noise_t.normal_()  # Normal.rsample's draw, of the same size: the same numbers from the generator
        # loc + eps * scale, then (gaussian_log_prob) Normal.log_prob summed over the action dims. The results
        # are new arrays: the buffers are overwritten at the next step.
        sampled = np.add(mean, np.multiply(noise, self._scale))
        if defer:
            self.deferred.record(mean, sampled)
            return sampled, None
        return sampled, gaussian_log_prob(sampled, mean, self._two_var, self._log_scale)

    def _gsde_sample(self, latent: th.Tensor, mean: th.Tensor) -> tuple[th.Tensor, th.Tensor]:
        """SB3 2.9.2's ``StateDependentNoiseDistribution`` (no squashing: such a policy keeps SB3's methods), op for op:
        ``proba_distribution``'s ``Normal(mean, sqrt(latent**2 @ std**2 + eps))``, ``sample``'s ``mean +
        get_noise(latent)`` (SB3's own method: the exploration matrices of the last ``reset_noise``) and
        ``Normal.log_prob`` summed over the action dims; ``get_std(log_std) ** 2`` is taken once per rollout."""
        distribution = self.policy.action_dist
        with th.no_grad():  # the exploration matrices carry log_std's graph (rsample)
            variance = th.mm(latent**2, self._gsde_std_squared)
            scale = th.sqrt(variance + distribution.epsilon)  # type: ignore[attr-defined]
            actions = mean + distribution.get_noise(latent)  # type: ignore[attr-defined]
            log_prob = normal_log_prob(actions, mean, scale)
        return actions, log_prob.sum(dim=1)

    def _make_acting_buffers(self, n: int) -> tuple:
        """Tensors for one batch of ``n`` observations, each with its numpy view where numpy reads or writes it:
        features, mean, noise, then one per hidden layer."""
        first = self.pi_layers[0][0] if self.pi_layers else self.action_net
        features = th.empty((n, first.in_features), dtype=th.float32)  # the flattened observation
        action_dim = self.action_net.out_features
        mean, noise = th.empty((n, action_dim)), th.empty((n, action_dim))
        layers = [th.empty((n, linear.out_features)) for linear, _ in self.pi_layers]
        return (features, features.numpy(), mean, mean.numpy(), noise, noise.numpy(), *layers)

    def _act_on_device(self, obs: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Off the CPU: the latent on the device, then SB3's distribution head."""
        with th.inference_mode():
            features = self._features(th.as_tensor(obs, device=self.policy.device))
            distribution = self.policy._get_action_dist_from_latent(_forward(self.pi_layers, features))
            actions = distribution.get_actions()
            return actions.cpu().numpy(), distribution.log_prob(actions).cpu().numpy()

    # ------------------------------------------------------------- gradients
    def prepare_gradient_steps(self, parameters: list[nn.Parameter]) -> bool:
        """Once per update, before :meth:`losses_and_gradients`: the layers' transposed weight views (they follow
        the optimiser's in-place steps) and a ``.grad`` tensor for every parameter, which each step overwrites.
        ``False`` (use autograd) unless the policy is Gaussian, its parameters are exactly the ones this
        backward writes, all trainable (a frozen layer must keep no gradient), and no gradient hook is registered on
        a parameter (autograd would call it, this backward would not; module hooks switch the whole route off)."""
        if not self.gaussian:
            return False
        policy = self.policy
        self._pi_train = self._training_layers(self.pi_layers, self.action_net)
        self._vf_train = self._training_layers(self.vf_layers, self.value_net)
        written = [param for layers in (self._pi_train, self._vf_train) for layer in layers for param in layer[:2]]
        written.append(policy.log_std)
        if {id(param) for param in written} != {id(param) for param in parameters} or len(written) != len(parameters):
            return False
        if not all(param.requires_grad for param in parameters):
            return False
        if _has_gradient_hooks(parameters):
            return False
        for param in parameters:
            if param.grad is None:
                param.grad = th.zeros_like(param)
        return True

    @staticmethod
    def _training_layers(layers: list, head: nn.Linear) -> list:
        # (weight, bias, weight.t(), in-place activation, its backward): the hidden layers, then the head.
        rows = [
            (
                linear.weight,
                linear.bias,
                linear.weight.t(),
                _ACTIVATIONS_INPLACE.get(activation),
                _ACTIVATION_BACKWARD.get(activation),
            )
            for linear, activation in layers
        ]
        return [*rows, (head.weight, head.bias, head.weight.t(), None, None)]

    @staticmethod
    def _mlp_forward(layers: list, features: th.Tensor) -> tuple[list[th.Tensor], th.Tensor]:
        """``_forward`` plus the head (``F.linear``'s own ``addmm``, so the same values), keeping each layer's
        input; an activation runs in place, its output being what its backward needs."""
        inputs = []
        hidden = features
        for _, bias, weight_t, activation_, _ in layers:
            inputs.append(hidden)
            hidden = th.addmm(bias, hidden, weight_t)
            if activation_ is not None:
                activation_(hidden)
        return inputs, hidden

    @staticmethod
    def _mlp_backward(layers: list, inputs: list[th.Tensor], d_output: th.Tensor) -> None:
        """Backpropagate ``dL/d(output)`` through :meth:`_mlp_forward`'s layers into the parameters' ``.grad``
        (overwritten): per layer ``dW = dZ^T X``, ``db = sum(dZ)``, ``dX = dZ W``, and the activation's backward
        (torch's own ``tanh_backward``/``threshold_backward``, from the layer's output)."""
        d_z = d_output
        for index in range(len(layers) - 1, -1, -1):
            weight, bias = layers[index][:2]
            th.mm(d_z.t(), inputs[index], out=weight.grad)
            th.sum(d_z, 0, out=bias.grad)
            if index == 0:
                break
            d_z = th.mm(d_z, weight)
            # The activation of layer index - 1 produced inputs[index].
            previous_backward = layers[index - 1][4]
            if previous_backward is not None:
                d_z = previous_backward(d_z, inputs[index])

    def losses_and_gradients(
        self, data: "Minibatch", clip_range: float, clip_range_vf: float | None, vf_coef: float, ent_coef: float
    ) -> "MinibatchLosses":
        """One minibatch of a Gaussian policy: the losses OffPolicyPPO's gradient step logs, and the gradient of
        ``policy_loss + ent_coef * entropy_loss + vf_coef * value_loss`` written into every parameter's ``.grad``,
        by backpropagation written out instead of autograd (call :meth:`prepare_gradient_steps` first).

        The forward is SB3's ops (``F.linear``'s ``addmm``, :func:`gaussian_surrogate`, ``F.mse_loss``), so the
        losses and log-probabilities are those of ``evaluate_actions`` and ``clipped_surrogate``; the gradient
        equals autograd's to rounding (tests/test_fast_policy.py). The value clip's gradient passes where
        ``-clip_range_vf <= V - V_old <= clip_range_vf`` (clamp's inclusive bounds)."""
        log_std = self.policy.log_std
        obs, actions, old_log_prob, advantages, weights, returns, old_values, log_std_mask = data
        with th.no_grad():
            features = self._features(obs)
            pi_inputs, mean = self._mlp_forward(self._pi_train, features)
            vf_inputs, values = self._mlp_forward(self._vf_train, features)
            values = values.flatten()
            surrogate = gaussian_surrogate(mean, log_std, actions, old_log_prob, advantages, weights, clip_range)
            d_mean, d_log_std = gaussian_surrogate_backward(surrogate, log_std_mask=log_std_mask)

            if clip_range_vf is None:
                values_clipped = values
            else:
                change = values - old_values
                values_clipped = old_values + th.clamp(change, -clip_range_vf, clip_range_vf)
            value_loss = F.mse_loss(returns, values_clipped)
            d_values = (values_clipped - returns) * (2 * vf_coef / len(values))
            if clip_range_vf is not None:
                d_values = d_values * ((change >= -clip_range_vf) & (change <= clip_range_vf))

            # Every row has the same entropy (the std is state-independent): sum_d 0.5 + 0.5 log(2 pi) + log(std).
            entropy_loss = -(0.5 + 0.5 * math.log(2 * math.pi) + surrogate.log_scale).sum()
            if ent_coef != 0:
                loss = surrogate.loss + ent_coef * entropy_loss + vf_coef * value_loss
                d_log_std = d_log_std - ent_coef  # d(-entropy)/dlog_std = -1 per dimension
            else:
                loss = surrogate.loss + vf_coef * value_loss
            log_std.grad.copy_(d_log_std)  # type: ignore[union-attr]
            self._mlp_backward(self._pi_train, pi_inputs, d_mean)
            self._mlp_backward(self._vf_train, vf_inputs, d_values.unsqueeze(1))
        return MinibatchLosses(surrogate.loss, value_loss, entropy_loss, surrogate.log_prob, loss)

    def compiled_losses_and_gradients(self) -> Any:
        """:meth:`losses_and_gradients` through ``torch.compile`` (made once per kernels object; each new
        minibatch shape, or a new value of a float argument, compiles again). Its fused kernels round
        differently: the losses and gradients equal the eager step's to rounding, not bit for bit."""
        if self._compiled_step is None:
            # Dynamo's first use switches torch.distributions' argument validation off for the whole process
            # (torch 2.13, TorchPatcher.patch): put back what it was, so that SB3's route (other models, other
            # policies) still reports a distribution of NaN parameters.
            distribution = th.distributions.Distribution
            validate = distribution._validate_args
            self._compiled_step = th.compile(self.losses_and_gradients, dynamic=False)
            distribution.set_default_validate_args(validate)
        return self._compiled_step

    def evaluate_actions(
        self, obs: th.Tensor, actions: th.Tensor, entropy_with_grad: bool = True
    ) -> tuple[th.Tensor, th.Tensor, th.Tensor | None]:
        """``policy.evaluate_actions(obs, actions)``: values, log-probabilities and entropy, with grad (the
        entropy without it if ``entropy_with_grad`` is False: the loss then leaves it out)."""
        policy = self.policy
        features = self._features(obs)
        latent_pi = _forward(self.pi_layers, features)
        latent_vf = _forward(self.vf_layers, features)
        values = F.linear(latent_vf, self.value_net.weight, self.value_net.bias)
        if not self.gaussian:
            distribution = policy._get_action_dist_from_latent(latent_pi)
            return values, distribution.log_prob(actions), distribution.entropy()
        mean = F.linear(latent_pi, self.action_net.weight, self.action_net.bias)
        scale = th.ones_like(mean) * policy.log_std.exp()
        log_prob = normal_log_prob(actions, mean, scale)
        with th.set_grad_enabled(entropy_with_grad and th.is_grad_enabled()):
            entropy = 0.5 + 0.5 * math.log(2 * math.pi) + th.log(scale)
        return values, sum_independent_dims(log_prob), sum_independent_dims(entropy)


def with_fused_adam(policy_kwargs: dict, device: th.device) -> dict:
    """``policy_kwargs`` whose optimiser is SB3's default, ``Adam(eps=1e-5)``, with torch's fused kernel: one
    op per step instead of several per parameter (about 3x faster for the 64-64 MLPs here). It differs from
    the unfused Adam only by rounding (about 1e-7 after 200 steps). Left as given when the user chose an
    optimiser class or its kwargs, or on a device without the fused kernel."""
    if "optimizer_kwargs" in policy_kwargs or policy_kwargs.get("optimizer_class", th.optim.Adam) is not th.optim.Adam:
        return policy_kwargs
    if th.device(device).type not in ("cpu", "cuda"):
        return policy_kwargs
    # SB3's ActorCriticPolicy adds eps=1e-5 only when it gets no optimizer_kwargs: give it here.
    return {**policy_kwargs, "optimizer_kwargs": {"eps": 1e-5, "fused": True}}


class Minibatch(NamedTuple):
    """One gradient step's samples: observations (a tensor here; a dict of them for SB3's route), actions,
    ``log pi_old``, advantages, ``w``, value targets and the values at the start of the update; with
    ``log_std_samples="newest"``, 1 for each sample of the update's newest rollout and 0 for older ones (else
    ``None``)."""

    observations: Any
    actions: th.Tensor
    old_log_prob: th.Tensor
    advantages: th.Tensor
    weights: th.Tensor
    returns: th.Tensor
    old_values: th.Tensor
    log_std_mask: th.Tensor | None = None


class MinibatchLosses(NamedTuple):
    """What one gradient step logs: the three losses, the log-probabilities and their weighted sum."""

    policy_loss: th.Tensor
    value_loss: th.Tensor
    entropy_loss: th.Tensor
    log_prob: th.Tensor
    loss: th.Tensor


class GaussianSurrogate(NamedTuple):
    """:func:`gaussian_surrogate`'s loss and log-probabilities, and what :func:`gaussian_surrogate_backward` needs."""

    loss: th.Tensor
    log_prob: th.Tensor
    log_scale: th.Tensor
    d_log_prob: th.Tensor
    difference: th.Tensor
    variance: th.Tensor


def gaussian_surrogate(
    mean: th.Tensor,
    log_std: th.Tensor,
    actions: th.Tensor,
    old_log_prob: th.Tensor,
    advantages: th.Tensor,
    weights: th.Tensor,
    clip_range: float,
) -> GaussianSurrogate:
    """Eq. (12)'s policy loss ``-mean(w * min(ratio A, clip(ratio, 1 - eps, 1 + eps) A))`` of a diagonal Gaussian
    policy from its mean ``[n, d]`` and ``log_std`` ``[d]``, with the log-probabilities, and ``dL/dlog_pi``::

        dL/dlog_pi = -(1/n) w A ratio [ratio A <= clip(ratio) A]

    The indicator is torch's own gradient of ``min`` and ``clamp``: where the ratio is inside the bounds (``clamp``'s
    are inclusive) the two terms are equal and each gets half of a gradient that is 1 in total; outside, the
    unclipped term is the minimum or the gradient is 0; a tie outside the bounds needs ``A = 0``, where it is 0.

    The values are SB3's and torch's: ``DiagGaussianDistribution``'s scale ``ones_like(mean) * exp(log_std)``
    has the same value in every row, so its square and log are taken once per dimension (the same numbers),
    then ``Normal.log_prob`` summed over the dimensions and :func:`~sb3_offppo.objective.clipped_surrogate`'s ops
    in its order: the loss and log-probabilities are bit for bit those of ``evaluate_actions`` and the
    surrogate (tests/test_fast_policy.py)."""
    scale = log_std.exp()
    variance = scale * scale  # torch's x ** 2 is x * x (its pow kernel's exponent-2 case): the same numbers
    log_scale = scale.log()
    difference = actions - mean
    log_prob = sum_independent_dims(-(difference * difference) / (2 * variance) - log_scale - LOG_SQRT_2PI)
    # clipped_surrogate, op for op, keeping its terms for the gradient.
    ratio = th.exp(log_prob - old_log_prob)
    unclipped = advantages * ratio
    clipped = advantages * th.clamp(ratio, 1 - clip_range, 1 + clip_range)
    loss = -(weights * th.min(unclipped, clipped)).mean()
    # A zero tensor rather than the scalar 0.0: where() then makes no tensor of it per call.
    d_log_prob = th.where(unclipped <= clipped, unclipped, _zero_like(unclipped)) * weights * (-1 / len(ratio))
    return GaussianSurrogate(loss, log_prob, log_scale, d_log_prob, difference, variance)


_ZEROS: dict[tuple[th.dtype, th.device], th.Tensor] = {}


def _zero_like(tensor: th.Tensor) -> th.Tensor:
    """A kept 0-dim zero of ``tensor``'s dtype and device."""
    key = (tensor.dtype, tensor.device)
    zero = _ZEROS.get(key)
    if zero is None:
        zero = _ZEROS[key] = th.zeros((), dtype=tensor.dtype, device=tensor.device)
    return zero


def gaussian_surrogate_backward(
    surrogate: GaussianSurrogate, grad_log_prob: th.Tensor | None = None, log_std_mask: th.Tensor | None = None
) -> tuple[th.Tensor, th.Tensor]:
    """``dL/dmean`` ``[n, d]`` and ``dL/dlog_std`` ``[d]`` of :func:`gaussian_surrogate`'s loss (plus
    ``grad_log_prob``, the gradient of a later term through the log-probabilities, if given)::

        dlog_pi/dmean = (a - mean) / std^2,   dlog_pi/dlog_std = (a - mean)^2 / std^2 - 1 (summed over samples).

    With ``log_std_mask`` (``[n]``, 1 or 0 per sample: ``log_std_samples="newest"``) only the samples marked 1 reach
    ``dL/dlog_std``, which is then the mean over them instead of over all ``n``: the loss's gradient with ``log_std``
    detached in the other samples' log-probabilities, times ``n / (samples marked 1)`` (0 where none is marked).
    ``dL/dmean`` is unchanged."""
    upstream = surrogate.d_log_prob if grad_log_prob is None else surrogate.d_log_prob + grad_log_prob
    upstream = upstream.unsqueeze(1)
    scaled = upstream * surrogate.difference / surrogate.variance
    per_sample = scaled * surrogate.difference - upstream
    if log_std_mask is None:
        return scaled, per_sample.sum(0)
    marked = log_std_mask.sum().clamp(min=1)
    d_log_std = (per_sample * log_std_mask.unsqueeze(1)).sum(0) * (len(log_std_mask) / marked)
    return scaled, d_log_std


def clip_grad_norm_(parameters: list[th.Tensor], max_norm: float) -> None:
    """``torch.nn.utils.clip_grad_norm_(parameters, max_norm)`` on CPU/CUDA tensors of one dtype, op for op
    (torch 2.13's foreach path: ``_foreach_norm``, the norm of the norms, ``min(max_norm / (norm + 1e-6), 1)``,
    ``_foreach_mul_``) without its per-call grouping of tensors by device and dtype."""
    grads = [p.grad for p in parameters if p.grad is not None]
    if not grads:
        return
    total_norm = th.linalg.vector_norm(th.stack(th._foreach_norm(grads, 2.0)), 2.0)
    clip_coef = float(max_norm) / (total_norm + 1e-6)
    th._foreach_mul_(grads, th.clamp(clip_coef, max=1.0))


class FusedAdamStep:
    """``optimizer.step()`` of a fused ``torch.optim.Adam`` (torch 2.13), as its kernel calls only: the step counts
    ``+ 1`` and one ``torch._fused_adam_`` per parameter group on the same state tensors, with the same arguments as
    ``Adam.step``. What it leaves out is the per-step Python of ``Adam.step`` (grouping the parameters, reading
    their state, the profiler hooks): about 0.2 ms of a 1.8 ms gradient step here. The state stays the
    optimiser's, so ``state_dict`` and save/load see every step. Build it per update with :meth:`for_optimizer`,
    which returns ``None`` (use ``optimizer.step()``) unless it is exactly that case: every parameter group
    ``fused=True`` and plain Adam (no amsgrad, maximize, capturable, differentiable, decoupled weight decay, tensor
    lr or grad scaler), the state of every parameter already made by a first ``step()``, and no step hooks."""

    def __init__(self, groups: list[tuple[dict, list[dict]]]) -> None:
        self.groups = [
            (
                group["params"],
                [state["exp_avg"] for state in states],
                [state["exp_avg_sq"] for state in states],
                [state["step"] for state in states],
                fused_adam_kwargs(group),
            )
            for group, states in groups
        ]

    @classmethod
    def for_optimizer(cls, optimizer: th.optim.Optimizer) -> "FusedAdamStep | None":
        found = plain_fused_adam(optimizer)
        return None if found is None else cls(found)

    def step(self) -> bool:
        """One Adam step; ``False`` (nothing done) if a parameter has no gradient: then use ``optimizer.step()``."""
        grads = [[param.grad for param in params] for params, *_ in self.groups]
        if any(grad is None for group in grads for grad in group):
            return False
        # Adam.step's order: each group's step counts, then its kernel, group after group.
        for (params, exp_avgs, exp_avg_sqs, steps, kwargs), group_grads in zip(self.groups, grads, strict=True):
            th._foreach_add_(steps, 1)
            th._fused_adam_(params, group_grads, exp_avgs, exp_avg_sqs, [], steps, **kwargs)
        return True


def plain_fused_adam(optimizer: th.optim.Optimizer) -> list[tuple[dict, list[dict]]] | None:
    """``[(param group, per-parameter states)]`` of an optimiser whose ``step()`` is exactly one call of
    ``torch._fused_adam_`` per parameter group (torch 2.13): a plain ``torch.optim.Adam`` whose every group has
    ``fused=True``, no amsgrad, maximize, capturable, differentiable, decoupled weight decay, tensor lr or betas,
    no grad scaler or step hooks, and the state of every parameter made by a first ``step()``; ``None`` otherwise.
    Groups may differ in their learning rate and other settings (``lr_adaptation_scope="policy"`` gives the value
    function a group of its own)."""
    from torch.optim import optimizer as optimizer_globals

    if type(optimizer) is not th.optim.Adam or not optimizer.param_groups:
        return None
    if getattr(optimizer, "grad_scale", None) is not None or getattr(optimizer, "found_inf", None) is not None:
        return None
    hooks = (optimizer._optimizer_step_pre_hooks, optimizer._optimizer_step_post_hooks)
    global_hooks = (optimizer_globals._global_optimizer_pre_hooks, optimizer_globals._global_optimizer_post_hooks)
    if any(hooks) or any(global_hooks):
        return None
    found = []
    for group in optimizer.param_groups:
        plain = not any(
            group.get(key) for key in ("amsgrad", "maximize", "capturable", "differentiable", "decoupled_weight_decay")
        )
        if group.get("fused") is not True or not plain or isinstance(group["lr"], th.Tensor):
            return None
        if any(isinstance(beta, th.Tensor) for beta in group["betas"]):
            return None
        states = [optimizer.state.get(param, {}) for param in group["params"]]
        if not all("step" in state and "exp_avg" in state for state in states):
            return None
        found.append((group, states))
    return found


def fused_adam_kwargs(group: dict) -> dict:
    """The keyword arguments ``Adam.step`` passes ``torch._fused_adam_`` for a :func:`plain_fused_adam` group."""
    return dict(
        amsgrad=False,
        lr=group["lr"],
        beta1=group["betas"][0],
        beta2=group["betas"][1],
        weight_decay=group["weight_decay"],
        eps=group["eps"],
        maximize=False,
        grad_scale=None,
        found_inf=None,
    )
