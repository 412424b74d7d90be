"""lr_adaptation's rules against written-out references, and the matched PPO that shares them (issue 27, item 1)."""

import pathlib

import numpy as np
import pytest
import torch as th
from stable_baselines3 import PPO

from benchmarks.matched_ppo import MatchedPPO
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
