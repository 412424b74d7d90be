"""Issue 28: the clip and Adam step on flat buffers (sb3_offppo/flat_adam.py) are torch's, on the policy's own tensors.

References: ``torch.optim.Adam(fused=True).step()`` on separate tensors (bit for bit: Adam is elementwise) and
``torch.nn.utils.clip_grad_norm_`` (to rounding: one norm over all gradients instead of the norm of the norms).
"""

import io
import pathlib

import numpy as np
import pytest
import torch as th
from stable_baselines3.common.env_util import make_vec_env
from stable_baselines3.common.logger import configure

import sb3_offppo.offppo as offppo_module
from sb3_offppo import OffPolicyPPO
from sb3_offppo.flat_adam import FlatAdam

SHAPES = ((64, 11), (64,), (3, 64), (3,), (1,))


def _pair(seed: int = 0) -> tuple[list[th.nn.Parameter], list[th.nn.Parameter], th.Generator]:
    generator = th.Generator().manual_seed(seed)
    params_a = [th.nn.Parameter(th.randn(shape, generator=generator)) for shape in SHAPES]
    params_b = [th.nn.Parameter(p.detach().clone()) for p in params_a]
    return params_a, params_b, generator


def _adam(params: list[th.nn.Parameter], **kwargs) -> th.optim.Adam:
    return th.optim.Adam(params, lr=3e-4, eps=1e-5, **{"fused": True, **kwargs})


def _set_grads(params_a, params_b, generator, scale: float = 1.0) -> None:
    for p, q in zip(params_a, params_b, strict=True):
        grad = scale * th.randn(p.shape, generator=generator)
        p.grad = grad.clone()
        if q.grad is None:
            q.grad = grad.clone()
        else:
            q.grad.copy_(grad)  # in place, as the written-out backward writes it: the flat view stays


def _assert_same_state(optimizer_a: th.optim.Optimizer, optimizer_b: th.optim.Optimizer) -> None:
    state_a, state_b = optimizer_a.state_dict()["state"], optimizer_b.state_dict()["state"]
    assert state_a.keys() == state_b.keys()
    for key in state_a:
        for name in ("step", "exp_avg", "exp_avg_sq"):
            assert th.equal(state_a[key][name], state_b[key][name]), (key, name)


def test_flat_step_is_the_optimisers_step_bit_for_bit() -> None:
    params_a, params_b, generator = _pair()
    optimizer_a, optimizer_b = _adam(params_a), _adam(params_b)
    assert FlatAdam.for_optimizer(optimizer_b) is None  # no state before the first step
    _set_grads(params_a, params_b, generator)
    optimizer_a.step()
    optimizer_b.step()
    before = [p.detach().clone() for p in params_b]
    flat = FlatAdam.for_optimizer(optimizer_b)
    assert flat is not None
    # Laying out moves nothing the user sees: the same Parameter objects and values, the optimiser's state.
    assert all(p is q for p, q in zip(flat.params, params_b, strict=True))
    assert all(th.equal(p, q) for p, q in zip(params_b, before, strict=True))
    _assert_same_state(optimizer_a, optimizer_b)
    for i in range(60):
        _set_grads(params_a, params_b, generator)
        optimizer_a.step()
        flat.step()
        if i == 30:  # a new learning rate between updates (lr_adaptation, schedules): read at each update
            for optimizer in (optimizer_a, optimizer_b):
                optimizer.param_groups[0]["lr"] = 1e-3
        again = FlatAdam.for_optimizer(optimizer_b, flat)
        assert again is flat  # the views hold: the same layout, not a new one
    for p, q in zip(params_a, params_b, strict=True):
        assert th.equal(p, q)
    _assert_same_state(optimizer_a, optimizer_b)
    # The optimiser's own step on the views goes on from the same state.
    _set_grads(params_a, params_b, generator)
    optimizer_a.step()
    optimizer_b.step()
    for p, q in zip(params_a, params_b, strict=True):
        assert th.equal(p, q)


def test_flat_step_of_two_groups_is_the_optimisers_step_bit_for_bit() -> None:
    # lr_adaptation_scope="policy": the value function's group at another rate. The groups lie one after the other.
    params_a, params_b, generator = _pair(3)

    def two_groups(params: list[th.nn.Parameter]) -> th.optim.Adam:
        return th.optim.Adam(
            [{"params": params[1:4]}, {"params": [params[0], params[4]], "lr": 1e-3, "lr_adapted": False}],
            lr=3e-4,
            eps=1e-5,
            fused=True,
        )

    optimizer_a, optimizer_b = two_groups(params_a), two_groups(params_b)
    _set_grads(params_a, params_b, generator)
    optimizer_a.step()
    optimizer_b.step()
    flat = FlatAdam.for_optimizer(optimizer_b)
    assert flat is not None and len(flat.kwargs) == 2
    for i in range(40):
        _set_grads(params_a, params_b, generator)
        optimizer_a.step()
        flat.step()
        if i == 20:  # the rule moves one group's rate only
            for optimizer in (optimizer_a, optimizer_b):
                optimizer.param_groups[0]["lr"] = 5e-5
        assert FlatAdam.for_optimizer(optimizer_b, flat) is flat
    for p, q in zip(params_a, params_b, strict=True):
        assert th.equal(p, q)
    _assert_same_state(optimizer_a, optimizer_b)


@pytest.mark.parametrize("scale", [1e-3, 1.0, 50.0])
def test_flat_clip_is_torchs_clip_to_rounding(scale: float) -> None:
    params_a, params_b, generator = _pair(1)
    optimizer_b = _adam(params_b)
    _set_grads(params_a, params_b, generator)
    optimizer_b.step()
    flat = FlatAdam.for_optimizer(optimizer_b)
    assert flat is not None
    _set_grads(params_a, params_b, generator, scale)
    unclipped = [p.grad.clone() for p in params_b]
    th.nn.utils.clip_grad_norm_(params_a, 0.5)
    flat.clip_grad_norm_(0.5)
    for p, q in zip(params_a, params_b, strict=True):
        th.testing.assert_close(q.grad, p.grad, rtol=1e-6, atol=0)
    norm = float(th.linalg.vector_norm(th.cat([p.grad.flatten() for p in params_b])))
    if scale >= 1:  # norms of about 65 and 3200
        assert norm == pytest.approx(0.5, rel=1e-5)
    else:  # a norm of about 0.07, below max_norm: left exactly as it was
        assert all(th.equal(p.grad, g) for p, g in zip(params_b, unclipped, strict=True))


def test_a_replaced_tensor_is_laid_out_again_from_its_values() -> None:
    params_a, params_b, generator = _pair(2)
    optimizer_a, optimizer_b = _adam(params_a), _adam(params_b)
    _set_grads(params_a, params_b, generator)
    optimizer_a.step()
    optimizer_b.step()
    flat = FlatAdam.for_optimizer(optimizer_b)
    assert flat is not None
    # load_state_dict replaces every state tensor; a new .data replaces a parameter's storage.
    buffer = io.BytesIO()
    th.save(optimizer_b.state_dict(), buffer)
    buffer.seek(0)
    optimizer_b.load_state_dict(th.load(buffer))
    params_b[2].data = params_b[2].data.clone()
    for _ in range(3):
        _set_grads(params_a, params_b, generator)
        optimizer_a.step()
        renewed = FlatAdam.for_optimizer(optimizer_b, flat)
        assert renewed is not None and renewed is not flat
        renewed.step()
        for p, q in zip(params_a, params_b, strict=True):
            assert th.equal(p, q)
        _assert_same_state(optimizer_a, optimizer_b)
        params_b[0].data = params_b[0].data.clone()
        flat = renewed


@pytest.mark.parametrize(
    "make",
    [
        lambda ps: _adam(ps, fused=None),
        lambda ps: _adam(ps, amsgrad=True),
        lambda ps: th.optim.AdamW(ps, fused=True),
        lambda ps: th.optim.SGD(ps, lr=0.1),
    ],
    ids=["unfused", "amsgrad", "adamw", "sgd"],
)
def test_flat_adam_is_only_used_where_it_is_exactly_adams_step(make) -> None:
    params = [th.nn.Parameter(th.randn(4)), th.nn.Parameter(th.randn(2))]
    optimizer = make(params)
    for p in params:
        p.grad = th.ones_like(p)
    optimizer.step()
    assert FlatAdam.for_optimizer(optimizer) is None


def test_flat_adam_steps_aside_for_frozen_parameters_uneven_steps_and_hooks() -> None:
    params = [th.nn.Parameter(th.randn(4)), th.nn.Parameter(th.randn(2))]
    optimizer = _adam(params)
    for p in params:
        p.grad = th.ones_like(p)
    optimizer.step()
    assert FlatAdam.for_optimizer(optimizer) is not None
    optimizer.state[params[1]]["step"] += 1  # a parameter stepped alone
    assert FlatAdam.for_optimizer(optimizer) is None
    optimizer.state[params[1]]["step"] -= 1
    handle = optimizer.register_step_pre_hook(lambda opt, args, kwargs: None)
    assert FlatAdam.for_optimizer(optimizer) is None
    handle.remove()
    params[0].requires_grad_(False)
    assert FlatAdam.for_optimizer(optimizer) is None


def _model(**kwargs) -> OffPolicyPPO:
    env = make_vec_env("Pendulum-v1", n_envs=1, seed=0)
    return OffPolicyPPO("MlpPolicy", env, **{"n_steps": 64, "batch_size": 16, "seed": 0, **kwargs})


def test_learning_on_the_flat_layout_matches_learning_without_it(monkeypatch: pytest.MonkeyPatch) -> None:
    flat = _model(sampling="all", buffer_size=192)
    flat.learn(192)
    assert flat._fast_policy().flat_adam is not None
    monkeypatch.setattr(offppo_module.FlatAdam, "for_optimizer", classmethod(lambda cls, *args: None))
    reference = _model(sampling="all", buffer_size=192)
    reference.learn(192)
    assert reference._fast_policy().flat_adam is None
    # Only the clip's norm rounds differently.
    for a, b in zip(flat.policy.parameters(), reference.policy.parameters(), strict=True):
        th.testing.assert_close(a, b, rtol=0, atol=1e-5)


def test_a_saved_and_loaded_model_updates_as_the_one_that_goes_on(tmp_path: pathlib.Path) -> None:
    model = _model(sampling="all", buffer_size=192, lr_adaptation="tv")
    model.learn(192)
    model.save(tmp_path / "model.zip")
    model.save_replay_buffer(tmp_path / "replay.pkl")
    loaded = OffPolicyPPO.load(tmp_path / "model.zip", env=model.get_env())
    loaded.load_replay_buffer(tmp_path / "replay.pkl")
    loaded.set_logger(configure(None, []))
    # A model that trained on its own layout, then takes the saved parameters: set_parameters copies into the
    # parameters' views but gives the optimiser new state tensors, which its next update must lay out again.
    other = _model(sampling="all", buffer_size=192, lr_adaptation="tv", seed=5)
    other.learn(192)
    other.set_parameters(str(tmp_path / "model.zip"))
    other.load_replay_buffer(tmp_path / "replay.pkl")
    other.lr_scale = loaded.lr_scale  # what the TV rule had reached (state saved with the model, not in the policy)
    for run in (model, loaded, other):
        np.random.seed(1)
        th.manual_seed(1)
        run.train()
        run.train()
    assert loaded._fast_policy().flat_adam is not None
    for run in (loaded, other):
        for a, b in zip(model.policy.parameters(), run.policy.parameters(), strict=True):
            assert th.equal(a, b)
        _assert_same_state(model.policy.optimizer, run.policy.optimizer)
