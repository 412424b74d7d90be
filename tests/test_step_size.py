"""lr_adaptation's rules against written-out references, and the matched PPO that shares them (issue 27, item 1)."""

import itertools
import pathlib
from typing import Any

import numpy as np
import pytest
import torch as th
from stable_baselines3 import PPO
from stable_baselines3.common.callbacks import BaseCallback

import sb3_offppo.offppo as offppo_module
from benchmarks.matched_ppo import MatchedPPO
from sb3_offppo import OffPolicyPPO
from sb3_offppo.step_size import AdaptiveStepSize


def rl_games_rule(lr: float, kl: float, threshold: float, min_lr: float = 1e-6, max_lr: float = 1e-2) -> float:
    """rl_games' AdaptiveScheduler.update, written out: on the absolute rate, factor 1.5."""
    if kl > 2.0 * threshold:
        lr = max(lr / 1.5, min_lr)
    if kl < 0.5 * threshold:
        lr = min(lr * 1.5, max_lr)
    return lr


def geppo_rule(lr: float, tv: float, eps: float, factor: float = 0.03) -> float:
    """GePPO._update's adaptlr branch, written out with adapt_maxthresh 1 and adapt_minthresh 0.5 (TV above eps/2:
    divide, below eps/4: multiply) and adapt_factor 0.03."""
    if tv > 1.0 * 0.5 * eps:
        return lr / (1 + factor)
    if tv < 0.5 * 0.5 * eps:
        return lr * (1 + factor)
    return lr


def test_kl_rule_follows_rl_games_on_a_sequence_of_updates() -> None:
    rule = AdaptiveStepSize("kl")
    rng = np.random.default_rng(0)
    base, scale, reference = 3e-4, 1.0, 3e-4
    for kl in rng.lognormal(np.log(0.01), 1.5, size=200):
        scale = rule.next_scale(scale, float(kl), 0.01, base)
        reference = rl_games_rule(reference, float(kl), 0.01)
        assert rule.learning_rate(base, scale) == pytest.approx(reference, rel=1e-9)


def test_tv_rule_follows_geppo_on_a_sequence_of_updates() -> None:
    rule = AdaptiveStepSize("tv")
    rng = np.random.default_rng(1)
    base, scale, reference, eps = 3e-4, 1.0, 3e-4, 0.1
    for tv in rng.uniform(0.0, 0.1, size=200):
        scale = rule.next_scale(scale, float(tv), eps / 2, base)
        reference = geppo_rule(reference, float(tv), eps)
        assert rule.learning_rate(base, scale) == pytest.approx(reference, rel=1e-9)


def test_the_multiplier_stops_at_the_bounds_and_ignores_non_finite_measures() -> None:
    rule = AdaptiveStepSize("kl", factor=2.0, min_lr=1e-4, max_lr=1e-3)
    scale = 1.0
    for _ in range(10):
        scale = rule.next_scale(scale, 0.0, 0.01, 3e-4)  # far below target: grow
    assert rule.learning_rate(3e-4, scale) == pytest.approx(1e-3)
    # It did not wind up past the bound: one shrinking step leaves the bound at once.
    scale = rule.next_scale(scale, 1.0, 0.01, 3e-4)
    assert rule.learning_rate(3e-4, scale) == pytest.approx(5e-4)
    assert rule.next_scale(scale, float("nan"), 0.01, 3e-4) == scale


def test_the_multiplier_moves_only_as_the_measure_says_whatever_the_schedule() -> None:
    """Issue 41, item 8: a schedule that falls below the lower bound pins the rate at the bound without lifting the
    multiplier (an update above the target never grows it, one below never shrinks it); the rate is clamped where
    it is used."""
    rule = AdaptiveStepSize("tv", factor=2.0, min_lr=1e-4, max_lr=1e-2)
    scale = 0.5
    for scheduled in (1e-4, 1e-5, 1e-6, 1e-8, 0.0):  # a lin_ schedule on its way to 0
        assert rule.next_scale(scale, 1.0, 0.01, scheduled) == scale  # above target: the rate already sits at the floor
        assert rule.learning_rate(scheduled, scale) == 1e-4
    assert rule.next_scale(scale, 0.0, 0.01, 1e-5) == 1.0  # below target: it grows, one factor per update
    # Above target with the rate above the floor: it shrinks, at most to where the rate meets the floor.
    assert rule.next_scale(1.0, 1.0, 0.01, 3e-4) == 0.5
    assert rule.next_scale(0.5, 1.0, 0.01, 3e-4) == pytest.approx(1e-4 / 3e-4)
    # Likewise at the ceiling: a rate held there by the bound is not pushed further up, nor pulled down by it.
    assert rule.next_scale(200.0, 0.0, 0.01, 1e-4) == 200.0
    assert rule.next_scale(200.0, 1.0, 0.01, 1e-4) == 100.0


@pytest.mark.parametrize(
    "kwargs, name",
    [
        (dict(measure="entropy"), "lr_adaptation"),
        (dict(measure="kl", factor=0.9), "lr_adaptation_factor"),
        (dict(measure="kl", factor=True), "lr_adaptation_factor"),
        (dict(measure="tv", min_lr=0.0), "lr_bounds"),
        (dict(measure="tv", min_lr=1e-2, max_lr=1e-3), "lr_bounds"),
    ],
)
def test_bad_rules_raise_value_error_naming_the_argument(kwargs: dict, name: str) -> None:
    with pytest.raises(ValueError, match=name):
        AdaptiveStepSize(**kwargs)


SETTINGS = dict(n_steps=64, batch_size=32, n_epochs=2, seed=0)


def test_adaptive_ppo_without_adaptation_is_ppo() -> None:
    """The measurement reads the rollout buffer without drawing random numbers: PPO's minibatches are unchanged."""
    ppo = PPO("MlpPolicy", "Pendulum-v1", **SETTINGS).learn(128)
    adaptive = MatchedPPO("MlpPolicy", "Pendulum-v1", **SETTINGS).learn(128)
    for a, b in zip(ppo.policy.parameters(), adaptive.policy.parameters(), strict=True):
        assert th.equal(a, b)
    assert adaptive.lr_scale == 1.0 and adaptive.last_update_stats["kl_pi_old_pi_new"] > 0


def test_adaptive_ppo_applies_the_rule_to_its_measured_change_and_saves_it(tmp_path: pathlib.Path) -> None:
    model = MatchedPPO("MlpPolicy", "Pendulum-v1", lr_adaptation="tv", **SETTINGS)
    scales = []
    for _ in range(3):
        model.learn(64, reset_num_timesteps=False)
        scales.append((model.lr_scale, model.last_update_stats["tv"]))
    # Replay the rule on the measured TVs (target: clip_range / 2 = 0.1).
    rule, scale = AdaptiveStepSize("tv"), 1.0
    for expected, tv in scales:
        scale = rule.next_scale(scale, tv, 0.1, 3e-4)
        assert expected == pytest.approx(scale)
    assert scale != 1.0  # the rule acted (early PPO updates move less than eps/4 in TV)
    model.save(tmp_path / "ppo.zip")
    assert MatchedPPO.load(tmp_path / "ppo.zip").lr_scale == pytest.approx(scale)
    with pytest.raises(ValueError, match="lr_adaptation"):
        MatchedPPO("MlpPolicy", "Pendulum-v1", lr_adaptation="kls")


def test_matched_ppo_takes_the_same_log_std_bound() -> None:
    model = MatchedPPO("MlpPolicy", "Pendulum-v1", learning_rate=3e-2, log_std_change_limit=0.01, **SETTINGS)
    for _ in range(2):
        before = model.policy.log_std.detach().clone()
        model.learn(64, reset_num_timesteps=False)
        assert float((model.policy.log_std.detach() - before).abs().max()) <= 0.01 + 1e-6
        assert model.last_update_stats["log_std_change"] <= 0.01 + 1e-6


# lr_adaptation_scope="policy": GePPO adapts only its actor's rate (jqueeney/geppo GePPO._ac_setup: the critic has
# its own Adam at a fixed critic_lr).
def _value_parameter_ids(policy: th.nn.Module) -> set[int]:
    modules = (policy.value_net, policy.mlp_extractor.value_net)  # type: ignore[union-attr]
    return {id(param) for module in modules for param in module.parameters()}


def _offppo(**kwargs: Any) -> OffPolicyPPO:
    settings = dict(n_steps=64, batch_size=16, n_epochs=2, buffer_size=128, sampling="all", seed=0, lr_adaptation="tv")
    return OffPolicyPPO("MlpPolicy", "Pendulum-v1", **{**settings, **kwargs})


@pytest.mark.parametrize("algorithm", ["offppo", "matched_ppo"])
def test_policy_scope_adapts_the_policy_rate_and_keeps_the_value_function_on_the_schedule(algorithm: str) -> None:
    schedule = lambda progress: 3e-4 * (0.5 + 0.5 * progress)  # noqa: E731 (a schedule, as SB3 takes it)
    if algorithm == "offppo":
        model: Any = _offppo(learning_rate=schedule, lr_adaptation_scope="policy")
    else:
        model = MatchedPPO("MlpPolicy", "Pendulum-v1", lr_adaptation="tv", lr_adaptation_scope="policy",
                           learning_rate=schedule, **SETTINGS)  # fmt: skip
    model.learn(4 * 64)
    policy_group, value_group = model.policy.optimizer.param_groups
    assert {id(param) for param in value_group["params"]} == _value_parameter_ids(model.policy)
    assert id(model.policy.log_std) in {id(param) for param in policy_group["params"]}
    assert len(policy_group["params"]) + len(value_group["params"]) == len(list(model.policy.parameters()))
    assert model.lr_scale != 1.0  # the rule acted
    # The last update's rates: the schedule at its progress, and the multiplier it used (the rule has moved
    # lr_scale since, after the update).
    logged = model.logger.name_to_value
    scheduled = schedule(model._current_progress_remaining)
    assert value_group["lr"] == pytest.approx(scheduled, rel=1e-12) == logged["train/value_learning_rate"]
    assert logged["train/lr_scale"] != 1.0
    assert policy_group["lr"] == pytest.approx(scheduled * logged["train/lr_scale"], rel=1e-12)
    assert policy_group["lr"] == logged["train/learning_rate"]


def test_policy_scope_with_the_rate_held_is_the_one_group_update(monkeypatch: pytest.MonkeyPatch) -> None:
    # Bounds that pin the rate to the schedule's: two groups at one rate must train as one group (Adam is
    # elementwise). On the flat layout the groups lie one after the other, so the clip's one norm sums the
    # gradients in another order: equal to rounding there, bit for bit on the per-parameter route.
    held = dict(lr_bounds=(3e-4, 3e-4))
    # Each built and trained in turn: the constructor seeds the global RNGs the updates draw from.
    one = _offppo(**held).learn(3 * 64)
    two = _offppo(lr_adaptation_scope="policy", **held).learn(3 * 64)
    assert len(two.policy.optimizer.param_groups) == 2 and two._fast_policy().flat_adam is not None
    for a, b in zip(one.policy.parameters(), two.policy.parameters(), strict=True):
        th.testing.assert_close(a, b, rtol=0, atol=1e-6)
    monkeypatch.setattr(offppo_module.FlatAdam, "for_optimizer", classmethod(lambda cls, *args: None))
    one = _offppo(**held).learn(3 * 64)
    two = _offppo(lr_adaptation_scope="policy", **held).learn(3 * 64)
    assert two._fast_policy().flat_adam is None
    for a, b in zip(one.policy.parameters(), two.policy.parameters(), strict=True):
        assert th.equal(a, b)


def test_policy_scope_survives_save_and_load(tmp_path: pathlib.Path) -> None:
    model = _offppo(lr_adaptation_scope="policy")
    model.learn(3 * 64)
    model.save(tmp_path / "model.zip")
    loaded = OffPolicyPPO.load(tmp_path / "model.zip", env=model.get_env())
    assert loaded.lr_adaptation_scope == "policy" and loaded.lr_scale == model.lr_scale
    groups = loaded.policy.optimizer.param_groups
    assert [group.get("lr_adapted", True) for group in groups] == [True, False]
    assert {id(param) for param in groups[1]["params"]} == _value_parameter_ids(loaded.policy)
    saved = model.policy.optimizer.state_dict()["state"]
    for key, state in loaded.policy.optimizer.state_dict()["state"].items():
        assert th.equal(state["exp_avg"], saved[key]["exp_avg"])
    loaded.learn(64, reset_num_timesteps=False)
    assert loaded.policy.optimizer.param_groups[1]["lr"] == pytest.approx(3e-4)
    # SB3's PPO.load cannot read the two optimiser groups; the policy's weights reach a PPO as the docstring says.
    from stable_baselines3 import PPO

    with pytest.raises(ValueError, match="parameter groups"):
        PPO.load(tmp_path / "model.zip")
    ppo = PPO("MlpPolicy", model.get_env(), n_steps=64, batch_size=16)
    ppo.policy.load_state_dict(loaded.policy.state_dict())
    observations = np.random.default_rng(0).uniform(-1, 1, (8, 3)).astype(np.float32)
    np.testing.assert_array_equal(
        ppo.predict(observations, deterministic=True)[0], loaded.predict(observations, deterministic=True)[0]
    )


@pytest.mark.parametrize(
    "kwargs, message",
    [
        (dict(lr_adaptation_scope="value"), "lr_adaptation_scope must be one of"),
        (dict(lr_adaptation_scope="policy", lr_adaptation=None), "lr_adaptation_scope='policy' needs lr_adaptation"),
    ],
)
def test_bad_scopes_raise_value_error_naming_the_argument(kwargs: dict, message: str) -> None:
    with pytest.raises(ValueError, match=message):
        _offppo(**kwargs)


class RecordRates(BaseCallback):
    """At each rollout start after an update of this learn(): the multiplier, and the rate that update used."""

    def __init__(self) -> None:
        super().__init__()
        self.scales: list[float] = []
        self.rates: list[float] = []

    def _on_training_start(self) -> None:
        self.updates_before = self.model._n_updates  # type: ignore[attr-defined]

    def _on_rollout_start(self) -> None:
        if self.model._n_updates > self.updates_before:  # type: ignore[attr-defined]
            self.scales.append(self.model.lr_scale)  # type: ignore[attr-defined]
            self.rates.append(self.model.policy.optimizer.param_groups[0]["lr"])

    def _on_step(self) -> bool:
        return True


# A lin_ schedule whose rate falls below the lower bound in the run's last third, and a target no update meets.
DECAYING = dict(
    learning_rate=lambda progress: 3e-4 * progress,
    lr_adaptation="tv",
    lr_target=1e-12,
    lr_adaptation_factor=2.0,
    lr_bounds=(1e-4, 1e-2),
)


def _decaying(**kwargs: Any) -> OffPolicyPPO:
    settings = dict(n_steps=32, batch_size=16, n_epochs=1, buffer_size=64, sampling="all", seed=0)
    return OffPolicyPPO("MlpPolicy", "Pendulum-v1", **{**settings, **DECAYING, **kwargs})


def test_lr_scale_does_not_wind_up_against_a_decaying_schedule(tmp_path: pathlib.Path) -> None:
    """Issue 41, item 8: every update's TV is above the target, so the multiplier may only shrink, while the schedule
    falls below the lower bound. Saved, loaded and trained on with a new schedule run (``reset_num_timesteps``), the
    first update uses no more than the schedule's rate; the wound-up multiplier made it 2.7 times that."""
    model = _decaying()
    during = RecordRates()
    model.learn(16 * 32, callback=during)
    assert all(later <= earlier for earlier, later in itertools.pairwise([1.0, *during.scales, model.lr_scale]))
    assert during.rates[-1] == pytest.approx(1e-4)  # the rate itself is held at the bound
    model.save(tmp_path / "model.zip")
    loaded = OffPolicyPPO.load(tmp_path / "model.zip", env=model.get_env())
    assert loaded.lr_scale == model.lr_scale
    after = RecordRates()
    loaded.learn(4 * 32, callback=after)
    scheduled = DECAYING["learning_rate"](1 - 1 / 4)  # type: ignore[operator]
    assert after.rates[0] <= scheduled
    assert max(after.scales) <= 1.0


@pytest.mark.parametrize(("saved_scale", "progress", "expected"), [(5.3, 1 / 16, 1.0), (0.5, 1.0, 0.5), (2.0, 1.0, 2.0)])
def test_a_model_saved_with_a_lifted_lr_scale_loads_with_at_most_the_schedules_rate(
    tmp_path: pathlib.Path, saved_scale: float, progress: float, expected: float
) -> None:
    """Issue 41, item 8: until the fix the lower bound lifted lr_scale without limit once the schedule fell below it,
    and the multiplier the rule had reached is lost. A file saved then whose rate sat at the lower bound loads with
    its multiplier capped at 1 (no more than the schedule's own rate; at the same bound where it continues the
    schedule); any other saved multiplier loads as saved."""
    model = _decaying()
    model.lr_scale, model._current_progress_remaining = saved_scale, progress
    del model._lr_scale_rule  # what a file saved before the fix lacks
    model.save(tmp_path / "old.zip")
    loaded = OffPolicyPPO.load(tmp_path / "old.zip", env=model.get_env())
    assert loaded.lr_scale == expected
    loaded.save(tmp_path / "again.zip")  # saved again, the multiplier is the new rule's and loads as it is
    assert OffPolicyPPO.load(tmp_path / "again.zip").lr_scale == expected
