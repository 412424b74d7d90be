"""The gradient-norm clip and fused Adam step of a written-out gradient step, on one flat buffer per quantity.

A 64-64 ``MlpPolicy`` has 13 parameter tensors. ``clip_grad_norm_`` and ``Adam.step`` loop over them on the CPU
(torch 2.13's ``_foreach_norm``, ``_foreach_mul_``, ``_foreach_add_`` and ``_fused_adam_`` run one kernel per tensor,
each with its own dispatch, ``to`` and ``item``): about 60 small ops per minibatch of 32, more time than the
arithmetic. :class:`FlatAdam` makes every parameter, its ``.grad``, and its Adam state (``exp_avg``, ``exp_avg_sq``,
``step``) a view of one contiguous tensor each, so the clip is one norm and one multiply and the step one
``_fused_adam_`` call on one tensor.

The parameters stay the policy's ``nn.Parameter`` objects and the state stays the optimiser's (``state_dict``,
save/load and a user's own ``optimizer.step()`` see every step). Adam is elementwise, so its step on the flat
tensor is bit for bit its step per parameter. The clip's norm is taken over all gradients at once instead of as
the norm of the per-tensor norms: equal to rounding (about 1e-7 relative), the clip coefficient and multiply as
``torch.nn.utils.clip_grad_norm_``'s. Whatever replaces a tensor (``optimizer.load_state_dict``, ``.to``, a new
``.data``) breaks a view; :meth:`FlatAdam.for_optimizer` checks the views at every update and lays them out
again from the current values where one is broken.
"""

import numpy as np
import torch as th
from torch import nn

from sb3_offppo.fast_policy import fused_adam_kwargs, plain_fused_adam


class FlatAdam:
    """One Adam optimiser's parameters, gradients and state as views of flat tensors; build it with
    :meth:`for_optimizer` once per update (``None``: use ``clip_grad_norm_`` and ``optimizer.step()``).

    The parameter groups lie one after the other, so each group is one contiguous slice and its step one
    ``_fused_adam_`` call with that group's settings (as ``Adam.step`` makes one call per group)."""

    def __init__(self, groups: list[tuple[dict, list[dict]]]) -> None:
        params, states = _flattened(groups)
        self.params = params
        self.sizes = [param.numel() for param in params]
        total = sum(self.sizes)
        template = params[0]
        self.param = th.empty(total, dtype=template.dtype, device=template.device)
        self.grad = th.zeros_like(self.param)
        self.exp_avg = th.empty_like(self.param)
        self.exp_avg_sq = th.empty_like(self.param)
        self.steps = th.stack([state["step"].detach().reshape(()) for state in states]).to(states[0]["step"].dtype)
        offset = 0
        for index, (param, state, size) in enumerate(zip(params, states, self.sizes, strict=True)):
            part = slice(offset, offset + size)
            with th.no_grad():
                self.param[part].copy_(param.detach().reshape(-1))
                self.exp_avg[part].copy_(state["exp_avg"].reshape(-1))
                self.exp_avg_sq[part].copy_(state["exp_avg_sq"].reshape(-1))
                if param.grad is not None:
                    self.grad[part].copy_(param.grad.reshape(-1))
            # The same Parameter object, now a view: the optimiser's state keys and the modules keep it.
            param.data = self.param[part].view(param.shape)
            param.grad = self.grad[part].view(param.shape)
            state["exp_avg"] = self.exp_avg[part].view(param.shape)
            state["exp_avg_sq"] = self.exp_avg_sq[part].view(param.shape)
            state["step"] = self.steps[index]
            offset += size
        self._step_count = self.steps[0]  # every entry is the same count: the kernel reads one
        # Each group's slice: its parameters' sizes, in the order laid out above.
        self._group_counts = [len(group["params"]) for group, _ in groups]
        bounds = np.cumsum([0, *self.sizes])
        self._group_views = []
        first = 0
        for count in self._group_counts:
            part = slice(int(bounds[first]), int(bounds[first + count]))
            self._group_views.append((self.param[part], self.grad[part], self.exp_avg[part], self.exp_avg_sq[part]))
            first += count
        self.kwargs = [fused_adam_kwargs(group) for group, _ in groups]
        self._on_cpu = template.device.type == "cpu" and template.dtype == th.float32

    @classmethod
    def for_optimizer(cls, optimizer: th.optim.Optimizer, current: "FlatAdam | None" = None) -> "FlatAdam | None":
        """``current`` if its views still hold (with the groups' learning rates of now), else a new layout; ``None``
        unless the optimiser's step is exactly one fused Adam kernel call per group (:func:`plain_fused_adam`), its
        parameters share dtype and device and need gradients, and their step counts are equal (one update has
        stepped all)."""
        found = plain_fused_adam(optimizer)
        if found is None:
            return None
        params, states = _flattened(found)
        if not params or not all(param.requires_grad for param in params):
            return None
        if len({(param.dtype, param.device) for param in params}) != 1:
            return None
        same_groups = current is not None and current._group_counts == [len(group["params"]) for group, _ in found]
        if current is not None and same_groups and current._holds(params, states):
            current.kwargs = [fused_adam_kwargs(group) for group, _ in found]
            return current
        steps = [state["step"] for state in states]
        if not all(isinstance(step, th.Tensor) and step.numel() == 1 for step in steps):
            return None
        if len({float(step) for step in steps}) != 1:
            return None
        return cls(found)

    def _holds(self, params: list[nn.Parameter], states: list[dict]) -> bool:
        """Whether every parameter, gradient and state tensor is still its view of this layout."""
        if len(params) != len(self.params) or any(a is not b for a, b in zip(params, self.params, strict=True)):
            return False
        item = self.param.element_size()
        offset = 0
        for index, (param, state, size) in enumerate(zip(params, states, self.sizes, strict=True)):
            views = (
                (param, self.param),
                (param.grad, self.grad),
                (state.get("exp_avg"), self.exp_avg),
                (state.get("exp_avg_sq"), self.exp_avg_sq),
            )
            for tensor, flat in views:
                if tensor is None or tensor.numel() != size or not tensor.is_contiguous():
                    return False
                if tensor.data_ptr() != flat.data_ptr() + item * offset:
                    return False
            step = state.get("step")
            if not isinstance(step, th.Tensor) or step.data_ptr() != self.steps.data_ptr() + index * self.steps.element_size():
                return False
            offset += size
        return True

    def clip_grad_norm_(self, max_norm: float) -> None:
        """``torch.nn.utils.clip_grad_norm_(params, max_norm)``'s coefficient ``min(max_norm / (norm + 1e-6), 1)``
        and multiply, with the norm over the flat gradient. On the CPU the coefficient is worked out on the host in
        float32 with torch's ops (``norm + 1e-6``, ``reciprocal``, ``* max_norm``: the same numbers), and a
        coefficient of 1 multiplies nothing (``x * 1 == x``); elsewhere it stays on the device (no sync)."""
        total_norm = th.linalg.vector_norm(self.grad, 2.0)
        if not self._on_cpu:
            clip_coef = float(max_norm) / (total_norm + 1e-6)
            self.grad.mul_(th.clamp(clip_coef, max=1.0))
            return
        denominator = np.float32(total_norm.item()) + np.float32(1e-6)
        clip_coef = (np.float32(1.0) / denominator) * np.float32(max_norm)
        if clip_coef < 1.0:
            self.grad.mul_(float(clip_coef))

    def step(self) -> None:
        """One Adam step of every parameter: the step counts ``+ 1`` and one ``_fused_adam_`` call per group."""
        self.steps.add_(1)
        for (param, grad, exp_avg, exp_avg_sq), kwargs in zip(self._group_views, self.kwargs, strict=True):
            th._fused_adam_([param], [grad], [exp_avg], [exp_avg_sq], [], [self._step_count], **kwargs)


def _flattened(groups: list[tuple[dict, list[dict]]]) -> tuple[list[nn.Parameter], list[dict]]:
    """The parameters and their states of :func:`plain_fused_adam`'s groups, group after group."""
    return [param for group, _ in groups for param in group["params"]], [state for _, states in groups for state in states]
