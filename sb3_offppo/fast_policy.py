"""A faster route through SB3's ``MlpPolicy`` (``ActorCriticPolicy``) for collection and gradient steps.

The numbers are SB3's: every forward op is the one SB3 2.9.2 and torch 2.13 run (``F.linear`` for each
``nn.Linear``, the activation, ``DiagGaussianDistribution``'s ``ones_like(mean) * exp(log_std)`` scale and
``torch.distributions.Normal``'s ``log_prob``/``entropy`` formulas, in their order), so actions, ``log mu``,
values, log-probabilities and their autograd gradients are bit for bit those of ``policy.get_distribution`` /
``policy.evaluate_actions`` (tests/test_fast_policy.py checks it), and the random stream is the same (one
``normal_`` per step, as ``Normal.rsample``). The one exception is by design: for a Gaussian policy the gradient
steps take Eq. (12)'s loss as one node whose gradient is written out (:class:`GaussianSurrogateLoss`), equal to
autograd's to rounding. What it leaves out is overhead: module ``__call__`` dispatch, the distribution objects
and their argument validation (two host syncs per construction and one per ``log_prob``), and, when acting,
autograd (``inference_mode``) and torch's per-op cost on tiny tensors (the Gaussian head runs in numpy, whose
``+ - * /`` are IEEE-rounded exactly as torch's).

It applies only where it is exactly SB3's computation: the class is ``ActorCriticPolicy`` itself, the
observation space a non-image ``Box`` through ``FlattenExtractor``, the extractor SB3's ``MlpExtractor`` of
``Linear`` layers and ``Tanh``/``ReLU`` activations, and no hooks. Anything else (a custom policy, CNN or
dict observations, other activations) keeps SB3's own methods. The Gaussian head is used for
``DiagGaussianDistribution``; other distributions (gSDE, Categorical, MultiCategorical, Bernoulli) take SB3's
head on the fast latent features.
"""

import math

import numpy as np
import torch as th
import torch.nn.functional as F
from gymnasium import spaces
from stable_baselines3.common.distributions import DiagGaussianDistribution, sum_independent_dims
from stable_baselines3.common.policies import ActorCriticPolicy
from stable_baselines3.common.preprocessing import is_image_space
from stable_baselines3.common.torch_layers import FlattenExtractor, MlpExtractor
from torch import nn

from sb3_offppo.objective import clipped_surrogate

LOG_SQRT_2PI = math.log(math.sqrt(2 * math.pi))
# The constant as float32 torch uses it with a float32 tensor (and numpy with a Python float, NEP 50).
_LOG_SQRT_2PI_F32 = np.float32(LOG_SQRT_2PI)
_ACTIVATIONS = {nn.Tanh: th.tanh, nn.ReLU: th.relu}
_ACTIVATIONS_INPLACE = {th.tanh: th.tanh_, th.relu: th.relu_}


def _has_hooks(module: nn.Module) -> bool:
    return any(m._forward_hooks or m._forward_pre_hooks for m in module.modules())


def _global_hooks() -> bool:
    from torch.nn.modules import module as module_globals

    return bool(module_globals._global_forward_hooks or module_globals._global_forward_pre_hooks)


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
        # Set by refresh() before each rollout.
        self._scale = self._two_var = self._log_scale = np.empty(0, dtype=np.float32)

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
        """Checked per rollout and per update: a hook registered since would not be called on this route."""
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
        if self.gaussian:
            with th.inference_mode():
                scale = self.policy.log_std.exp()  # ones_like(mean) * exp(log_std): the same values per row
                self._scale = scale.numpy().copy()
                self._two_var = (2 * scale**2).numpy().copy()
                self._log_scale = scale.log().numpy().copy()

    def act(self, obs: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Sample actions of ``pi(.|obs)`` and their log-probabilities, as ``get_distribution(obs)``'s
        ``get_actions()`` and ``log_prob`` would (same values, same draws). Call :meth:`refresh` first."""
        policy = self.policy
        if not self._on_cpu:
            return self._act_on_device(obs)
        # preprocess_obs (float) and FlattenExtractor, in numpy: the same float32 values as torch's .float().
        features = np.asarray(obs).reshape(len(obs), -1).astype(np.float32)
        with th.inference_mode():
            # F.linear as mm + in-place bias and activation: fewer dispatches for a batch of n_envs.
            hidden = th.from_numpy(features)
            for weight_t, bias, activation_ in self._acting_layers:
                hidden = th.mm(hidden, weight_t)
                hidden += bias
                if activation_ is not None:
                    activation_(hidden)
            if not self.gaussian:
                distribution = policy._get_action_dist_from_latent(hidden)
                actions = distribution.get_actions()
                return actions.numpy(), distribution.log_prob(actions).numpy()
            mean_t = th.mm(hidden, self._acting_head[0])
            mean_t += self._acting_head[1]
            noise_t = th.empty(mean_t.shape, dtype=mean_t.dtype).normal_()  # Normal.rsample's draw
        mean, noise = mean_t.numpy(), noise_t.numpy()
        # loc + eps * scale, then Normal.log_prob's -((a - loc) ** 2) / (2 var) - log(scale) - log(sqrt(2 pi)),
        # summed over the action dims; as ufuncs writing in place (half the time of the expression).
        sampled = np.add(mean, np.multiply(noise, self._scale))
        log_prob = np.subtract(sampled, mean)
        np.multiply(log_prob, log_prob, out=log_prob)
        np.negative(log_prob, out=log_prob)
        np.divide(log_prob, self._two_var, out=log_prob)
        np.subtract(log_prob, self._log_scale, out=log_prob)
        np.subtract(log_prob, _LOG_SQRT_2PI_F32, out=log_prob)
        return sampled, log_prob.sum(axis=1)

    def _act_on_device(self, obs: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Off the CPU: the latent on the device, then SB3's distribution head."""
        with th.inference_mode():
            features = self._features(th.as_tensor(obs, device=self.policy.device))
            distribution = self.policy._get_action_dist_from_latent(_forward(self.pi_layers, features))
            actions = distribution.get_actions()
            return actions.cpu().numpy(), distribution.log_prob(actions).cpu().numpy()

    # ------------------------------------------------------------- gradients
    def evaluate_with_policy_loss(
        self,
        obs: th.Tensor,
        actions: th.Tensor,
        old_log_prob: th.Tensor,
        advantages: th.Tensor,
        weights: th.Tensor,
        clip_range: float,
        entropy_with_grad: bool = True,
    ) -> tuple[th.Tensor, th.Tensor, th.Tensor, th.Tensor]:
        """Values, Eq. (12)'s policy loss (:class:`GaussianSurrogateLoss`), log-probabilities and entropy of a
        Gaussian policy: :meth:`evaluate_actions` and ``-clipped_surrogate(...).mean()`` in one."""
        policy = self.policy
        features = self._features(obs)
        values = F.linear(_forward(self.vf_layers, features), self.value_net.weight, self.value_net.bias)
        mean = F.linear(_forward(self.pi_layers, features), self.action_net.weight, self.action_net.bias)
        policy_loss, log_prob = GaussianSurrogateLoss.apply(
            mean, policy.log_std, actions, old_log_prob, advantages, weights, clip_range
        )
        with th.set_grad_enabled(entropy_with_grad and th.is_grad_enabled()):
            scale = th.ones_like(mean) * policy.log_std.exp()
            entropy = sum_independent_dims(0.5 + 0.5 * math.log(2 * math.pi) + th.log(scale))
        return values, policy_loss, log_prob, entropy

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
        log_scale = scale.log()
        log_prob = -((actions - mean) ** 2) / (2 * scale**2) - log_scale - LOG_SQRT_2PI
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


class GaussianSurrogateLoss(th.autograd.Function):
    """Eq. (12)'s policy loss ``-mean(w * min(ratio A, clip(ratio, 1 - eps, 1 + eps) A))`` of a diagonal Gaussian
    policy, from its mean and ``log_std``, as one autograd node with the gradient written out.

    Forward: SB3's and torch's own ops in their order (``DiagGaussianDistribution``'s scale, ``Normal.log_prob``
    summed over the action dims, then :func:`~sb3_offppo.objective.clipped_surrogate`), so the log-probabilities
    and the loss are bit for bit those of ``evaluate_actions`` and the surrogate. Backward, instead of the ~20
    nodes autograd records for them (tested against autograd, and with ``gradcheck`` in float64)::

        dL/dlog_pi = -(1/n) w A ratio g,  g = 1 where ratio A < clip(ratio) A, [1 - eps <= ratio <= 1 + eps]
                     where it is above, and the mean of both at a tie (torch.min's and clamp's own rules);
        dlog_pi/dmean = (a - mean) / std^2,   dlog_pi/dlog_std = (a - mean)^2 / std^2 - 1 (summed over samples).

    Returns the loss and the log-probabilities (which carry a gradient too, if a later term uses them).
    """

    @staticmethod
    def forward(  # type: ignore[override]
        ctx: th.autograd.function.FunctionCtx,
        mean: th.Tensor,
        log_std: th.Tensor,
        actions: th.Tensor,
        old_log_prob: th.Tensor,
        advantages: th.Tensor,
        weights: th.Tensor,
        clip_range: float,
    ) -> tuple[th.Tensor, th.Tensor]:
        """The loss and ``log pi(a|s)``; saves ``dL/dlog_pi``, ``a - mean`` and ``std^2`` for the backward."""
        scale = th.ones_like(mean) * log_std.exp()
        variance = scale**2
        difference = actions - mean
        log_prob = sum_independent_dims(-(difference**2) / (2 * variance) - scale.log() - LOG_SQRT_2PI)
        loss = -clipped_surrogate(log_prob, old_log_prob, advantages, weights, clip_range).mean()
        ratio = th.exp(log_prob - old_log_prob)
        unclipped, clipped = advantages * ratio, advantages * th.clamp(ratio, 1 - clip_range, 1 + clip_range)
        inside = ((ratio >= 1 - clip_range) & (ratio <= 1 + clip_range)).to(ratio.dtype)
        share = th.where(unclipped < clipped, 1.0, th.where(unclipped > clipped, inside, 0.5 * (1 + inside)))
        d_log_prob = -(weights * unclipped * share) / len(ratio)
        ctx.save_for_backward(d_log_prob, difference, variance)
        ctx.log_std_shape = log_std.shape  # type: ignore[attr-defined]
        return loss, log_prob

    @staticmethod
    def backward(  # type: ignore[override]
        ctx: th.autograd.function.FunctionCtx, grad_loss: th.Tensor, grad_log_prob: th.Tensor | None
    ) -> tuple[th.Tensor, th.Tensor, None, None, None, None, None]:
        """Gradients for ``mean`` and ``log_std`` (the other inputs take none)."""
        d_log_prob, difference, variance = ctx.saved_tensors  # type: ignore[attr-defined]
        upstream = d_log_prob * grad_loss
        if grad_log_prob is not None:
            upstream = upstream + grad_log_prob
        upstream = upstream.unsqueeze(1)
        d_mean = upstream * difference / variance
        d_log_std = (upstream * (difference**2 / variance - 1)).sum(0).reshape(ctx.log_std_shape)  # type: ignore[attr-defined]
        return d_mean, d_log_std, None, None, None, None, None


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
    """``optimizer.step()`` of a fused ``torch.optim.Adam`` (torch 2.13), as its kernel call only: the step counts
    ``+ 1`` and ``torch._fused_adam_`` on the same state tensors, with the same arguments as ``Adam.step``. What it
    leaves out is the per-step Python of ``Adam.step`` (grouping the parameters, reading their state, the
    profiler hooks): about 0.2 ms of a 1.8 ms gradient step here. The state stays the optimiser's, so
    ``state_dict`` and save/load see every step. Build it per update with :meth:`for_optimizer`, which returns
    ``None`` (use ``optimizer.step()``) unless it is exactly that case: one parameter group, ``fused=True``, plain
    Adam (no amsgrad, maximize, capturable, differentiable, decoupled weight decay, tensor lr or grad scaler), the
    state of every parameter already made by a first ``step()``, and no step hooks."""

    def __init__(self, group: dict, states: list[dict]) -> None:
        self.params = group["params"]
        self.exp_avgs = [state["exp_avg"] for state in states]
        self.exp_avg_sqs = [state["exp_avg_sq"] for state in states]
        self.steps = [state["step"] for state in states]
        self.kwargs = dict(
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

    @classmethod
    def for_optimizer(cls, optimizer: th.optim.Optimizer) -> "FusedAdamStep | None":
        from torch.optim import optimizer as optimizer_globals

        if type(optimizer) is not th.optim.Adam or len(optimizer.param_groups) != 1:
            return None
        group = optimizer.param_groups[0]
        plain = not any(
            group.get(key) for key in ("amsgrad", "maximize", "capturable", "differentiable", "decoupled_weight_decay")
        )
        if group.get("fused") is not True or not plain or isinstance(group["lr"], th.Tensor):
            return None
        if any(isinstance(beta, th.Tensor) for beta in group["betas"]):
            return None
        if getattr(optimizer, "grad_scale", None) is not None or getattr(optimizer, "found_inf", None) is not None:
            return None
        hooks = (optimizer._optimizer_step_pre_hooks, optimizer._optimizer_step_post_hooks)
        global_hooks = (optimizer_globals._global_optimizer_pre_hooks, optimizer_globals._global_optimizer_post_hooks)
        if any(hooks) or any(global_hooks):
            return None
        states = [optimizer.state.get(param, {}) for param in group["params"]]
        if not all("step" in state and "exp_avg" in state for state in states):
            return None
        return cls(group, states)

    def step(self) -> bool:
        """One Adam step; ``False`` (nothing done) if a parameter has no gradient: then use ``optimizer.step()``."""
        grads = [param.grad for param in self.params]
        if any(grad is None for grad in grads):
            return False
        th._foreach_add_(self.steps, 1)
        th._fused_adam_(self.params, grads, self.exp_avgs, self.exp_avg_sqs, [], self.steps, **self.kwargs)
        return True
