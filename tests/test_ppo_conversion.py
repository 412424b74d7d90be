"""from_ppo_hyperparams: a tuned PPO entry -> an OffPolicyPPO entry with reuse (issue 39), in the runner and the zoo."""

import argparse
import importlib.util
import inspect
from pathlib import Path
from typing import Any

import pytest
import torch as th
import yaml

pytest.importorskip("rl_zoo3", reason="the conversion reads rl-zoo3 entries: pip install 'sb3-offppo[zoo]'")

import rl_zoo3
from stable_baselines3 import PPO
from stable_baselines3.common.vec_env import VecNormalize

from benchmarks.envs import make_env, preprocess_hyperparams
from benchmarks.grid_spec import RunSpec, load_grid
from sb3_offppo import OffPolicyPPO, from_ppo_hyperparams
from sb3_offppo.zoo import ExperimentManager, convert_ppo_entry, register

REPO = Path(__file__).resolve().parents[1]
ZOO_PPO = yaml.safe_load((Path(rl_zoo3.__file__).parent / "hyperparams" / "ppo.yml").read_text())
MUJOCO = ["HalfCheetah-v4", "Hopper-v4", "Walker2d-v4", "Ant-v4", "Swimmer-v4", "Humanoid-v4"]
# SB3 PPO's documented defaults (stable_baselines3/ppo/ppo.py), written out as the independent reference.
SB3_PPO_DEFAULTS = dict(
    n_steps=2048,
    batch_size=64,
    n_epochs=10,
    learning_rate=3e-4,
    gamma=0.99,
    gae_lambda=0.95,
    clip_range=0.2,
    ent_coef=0.0,
    vf_coef=0.5,
    max_grad_norm=0.5,
)


def build(algo: str, hyperparams: dict[str, Any], env_id: str, seed: int = 0) -> Any:
    """A model as the benchmark runner builds it (benchmarks.training._train), without training."""
    hyperparams = {k: v for k, v in hyperparams.items() if k != "n_timesteps"}  # load_grid takes it out
    spec = RunSpec("t", "v", algo, env_id, seed, 1000, hyperparams, "test", 1000, 1, 1000, 0)
    hp, settings = preprocess_hyperparams(spec)
    env = make_env(spec, settings, seed=seed)
    cls = OffPolicyPPO if algo == "offppo" else PPO
    return cls(env=env, seed=seed, device="cpu", **hp)


@pytest.mark.mujoco
@pytest.mark.parametrize("env_id", MUJOCO)
def test_every_ppo_setting_reaches_offppo(env_id: str) -> None:
    entry = dict(ZOO_PPO[env_id])
    ppo = build("ppo", entry, env_id)
    # PPO's n_epochs in every update, so that every setting but the two the geometry rescales can be compared; the
    # default, PPO's passes per sample, divides n_epochs (test_epochs_per_sample_keeps_about_ppos_passes_per_sample).
    off = build("offppo", from_ppo_hyperparams(entry, clip_scale="geppo", epochs="per_update"), env_id)
    for name in ("n_steps", "n_epochs", "gamma", "gae_lambda", "ent_coef", "vf_coef", "max_grad_norm", "n_envs"):
        assert getattr(off, name) == getattr(ppo, name), name
    assert off.lr_schedule(1.0) == ppo.lr_schedule(1.0) and off.lr_schedule(0.3) == ppo.lr_schedule(0.3)
    # The two knobs the reuse geometry rescales (M = 3: minibatches 3 times as large, clip times 2 / (M + 1))
    assert off.batch_size == 3 * ppo.batch_size
    assert off.clip_range(1.0) == pytest.approx(0.5 * ppo.clip_range(1.0), rel=1e-12)
    assert off.buffer_size == 3 * ppo.n_steps * ppo.n_envs and off.sampling == "all" and off.lr_adaptation is None
    # VecNormalize as the zoo sets it (gamma from the entry)
    assert isinstance(off.env, VecNormalize) and isinstance(ppo.env, VecNormalize)
    assert off.env.gamma == ppo.env.gamma and off.env.norm_reward and off.env.norm_obs
    # The policy: network, activation, ortho_init and log_std_init, and, with the same seed, the same initial weights
    # OffPolicyPPO adds only Adam's fused kernel (a speed choice); eps stays SB3's 1e-5
    assert {k: v for k, v in off.policy_kwargs.items() if k != "optimizer_kwargs"} == ppo.policy_kwargs
    assert off.policy.optimizer.defaults["eps"] == ppo.policy.optimizer.defaults["eps"] == 1e-5
    assert off.policy.ortho_init == ppo.policy.ortho_init and off.policy.net_arch == ppo.policy.net_arch
    assert off.policy.activation_fn is ppo.policy.activation_fn
    ppo_state, off_state = ppo.policy.state_dict(), off.policy.state_dict()
    assert ppo_state.keys() == off_state.keys()
    for key in ppo_state:
        assert th.equal(ppo_state[key], off_state[key]), key
    ppo.env.close()
    off.env.close()


def test_ppo_defaults_fill_what_the_entry_leaves_out() -> None:
    converted = from_ppo_hyperparams({"normalize": True, "policy": "MlpPolicy"})  # the zoo's Ant-v4 entry, in effect
    for key, value in SB3_PPO_DEFAULTS.items():
        # PPO's clip range (clip_scale 1.0); PPO's passes per sample: round(10 / 3) epochs per update
        expected = {"batch_size": 3 * value, "n_epochs": 3}.get(key, value)
        assert converted[key] == pytest.approx(expected), key
    assert converted["normalize"] is True and converted["replay_rollouts"] == 3
    # The defaults are zoo_screen's choice (3 rollouts, PPO's minibatch count and clip range, GAE's advantage) with PPO's
    # passes per sample, the held-out seeds' choice (zoo_confirm.yml's second amendment).
    assert converted["advantage"] == "gae" and converted["lr_adaptation"] is None and converted["sampling"] == "all"
    assert converted == from_ppo_hyperparams(
        {"normalize": True, "policy": "MlpPolicy"},
        replay_rollouts=3,
        minibatches="fixed_count",
        clip_scale=1.0,
        lr_adaptation=None,
        advantage="gae",
        epochs="per_sample",
    )


@pytest.mark.parametrize(("n_epochs", "rollouts", "expected"), [(20, 3, 7), (5, 3, 2), (10, 3, 3), (10, 4, 2), (1, 3, 1)])
def test_epochs_per_sample_keeps_about_ppos_passes_per_sample(n_epochs: int, rollouts: int, expected: int) -> None:
    entry = {"n_steps": 256, "batch_size": 32, "n_epochs": n_epochs}
    converted = from_ppo_hyperparams(entry, replay_rollouts=rollouts, epochs="per_sample")
    assert converted["n_epochs"] == expected  # round(n_epochs / M), at least 1
    assert converted["batch_size"] == 32 * rollouts  # the minibatch rule is independent of it
    assert converted == from_ppo_hyperparams(entry, replay_rollouts=rollouts)  # the default
    assert from_ppo_hyperparams(entry, replay_rollouts=rollouts, epochs="per_update")["n_epochs"] == n_epochs  # PPO's
    # Without n_epochs in the entry, SB3 PPO's default 10 is the one divided.
    assert from_ppo_hyperparams({"n_steps": 64}, replay_rollouts=3, epochs="per_sample")["n_epochs"] == 3


def test_rule_arguments() -> None:
    entry = {"n_steps": 256, "batch_size": 32, "clip_range": "lin_0.3", "learning_rate": "lin_1e-4", "ent_coef": 0.01}
    five = from_ppo_hyperparams(entry, replay_rollouts=5, minibatches="fixed_size", clip_scale="geppo")
    assert five["batch_size"] == 32 and five["clip_range"] == "lin_0.1" and five["replay_rollouts"] == 5
    assert five["learning_rate"] == "lin_1e-4" and five["ent_coef"] == 0.01
    assert from_ppo_hyperparams(entry, clip_scale=1.0)["clip_range"] == "lin_0.3"
    tv = from_ppo_hyperparams(entry, lr_adaptation="tv", lr_floor=1.0, lr_ceiling=10.0)
    assert tv["lr_adaptation"] == "tv" and tv["lr_bounds"] == pytest.approx([1e-4, 1e-3])
    assert entry == {"n_steps": 256, "batch_size": 32, "clip_range": "lin_0.3", "learning_rate": "lin_1e-4", "ent_coef": 0.01}


def test_a_rule_gets_room_below_and_above_the_entrys_rate_by_default() -> None:
    """With a rule and no factors, the bounds are OffPolicyPPO's own (rl_games' 1e-6, 1e-2) at SB3 PPO's default rate
    and the same multiples of any other: below the rate, so the rule can lower it and a schedule can fall."""
    assert from_ppo_hyperparams({}, lr_adaptation="tv")["lr_bounds"] == pytest.approx([1e-6, 1e-2])
    lin = from_ppo_hyperparams({"learning_rate": "lin_1e-3"}, lr_adaptation="kl")["lr_bounds"]
    assert lin == pytest.approx([1e-3 * 1e-6 / 3e-4, 1e-3 * 1e-2 / 3e-4])


def test_a_rule_on_a_linear_schedule_lets_the_rate_fall() -> None:
    # Four updates of a lin_1e-3 schedule under GePPO's TV rule (a step of 1.03 per update): the last update runs at
    # progress 0.25, so its rate is at most 0.25 * 1.03**4 * 1e-3. Bounds with the floor at the entry's rate would
    # hold it at 1e-3.
    entry = {"n_steps": 64, "batch_size": 32, "n_epochs": 3, "learning_rate": "lin_1e-3"}
    model = build("offppo", from_ppo_hyperparams(entry, lr_adaptation="tv"), "Pendulum-v1")
    model.learn(4 * 64)
    assert model.logger.name_to_value["train/learning_rate"] <= 0.25 * 1.03**4 * 1e-3 * (1 + 1e-9)
    held = build("offppo", from_ppo_hyperparams(entry, lr_adaptation="tv", lr_floor=1.0, lr_ceiling=10.0), "Pendulum-v1")
    held.learn(4 * 64)
    assert held.logger.name_to_value["train/learning_rate"] >= 1e-3 * (1 - 1e-9)


@pytest.mark.parametrize(
    ("entry", "name"),
    [
        ({"batch_size": "x"}, "batch_size"),
        ({"batch_size": 0}, "batch_size"),
        ({"n_epochs": 2.5}, "n_epochs"),
        ({"learning_rate": "exp_0.1"}, "learning_rate"),
        ({"learning_rate": "lin_abc"}, "learning_rate"),
        ({"clip_range": [0.2]}, "clip_range"),
    ],
)
def test_bad_entry_values_name_the_key(entry: dict[str, Any], name: str) -> None:
    with pytest.raises(ValueError, match=name):
        from_ppo_hyperparams({"n_steps": 64, **entry}, lr_adaptation="tv")


@pytest.mark.parametrize(
    ("kwargs", "name"),
    [
        ({"replay_rollouts": 0}, "replay_rollouts"),
        ({"replay_rollouts": 2.0}, "replay_rollouts"),
        ({"minibatches": "half"}, "minibatches"),
        ({"clip_scale": "ppo"}, "clip_scale"),
        ({"clip_scale": -1.0}, "clip_scale"),
        ({"lr_adaptation": "adam"}, "lr_adaptation"),
        ({"lr_floor": 2.0, "lr_ceiling": 1.0}, "lr_floor"),
        ({"lr_floor": "x"}, "lr_floor"),
        ({"lr_ceiling": float("inf")}, "lr_ceiling"),
        ({"advantage": "bogus"}, "advantage"),
        ({"epochs": "fixed"}, "epochs"),
    ],
)
def test_bad_arguments_name_the_parameter(kwargs: dict[str, Any], name: str) -> None:
    with pytest.raises(ValueError, match=name):
        from_ppo_hyperparams({"n_steps": 64}, **kwargs)


def test_bad_entries() -> None:
    with pytest.raises(ValueError, match="entry must be a mapping"):
        from_ppo_hyperparams([("n_steps", 64)])  # type: ignore[arg-type]
    with pytest.raises(ValueError, match="not a PPO entry"):
        from_ppo_hyperparams({"n_steps": 64, "replay_rollouts": 2})
    with pytest.raises(ValueError, match="clip_range"):
        from_ppo_hyperparams({"clip_range": "exp_0.2"})


def test_zoo_integration_converts_a_from_ppo_entry(tmp_path: Path) -> None:
    register()
    ppo_file = tmp_path / "my_ppo.yml"
    ppo_file.write_text(
        yaml.safe_dump(
            {"CartPole-v1": {"policy": "MlpPolicy", "n_steps": 64, "batch_size": 32, "ent_coef": 0.02, "n_timesteps": 1000}}
        )
    )
    config = tmp_path / "offppo.yml"
    config.write_text(
        yaml.safe_dump({"CartPole-v1": {"from_ppo": {"ppo_file": str(ppo_file), "replay_rollouts": 2}, "n_epochs": 3}})
    )
    manager = ExperimentManager(
        argparse.Namespace(),
        "offppo",
        "CartPole-v1",
        str(tmp_path),
        eval_freq=-1,
        config=str(config),
        hyperparams={"gamma": 0.9},
    )
    result = manager.setup_experiment()
    assert result is not None
    model, saved = result
    assert isinstance(model, OffPolicyPPO)
    assert model.batch_size == 64 and model.buffer_size == 2 * 64 and model.ent_coef == 0.02
    assert model.n_epochs == 3 and model.gamma == 0.9  # the entry's own keys and -params override the rule
    assert model.clip_range(1.0) == pytest.approx(0.2) and model.advantage == "gae"  # the rule's defaults
    assert saved["replay_rollouts"] == 2 and "from_ppo" not in saved
    assert model.env is not None
    model.env.close()


def test_zoo_integration_defaults_to_the_zoos_ppo_file() -> None:
    converted = convert_ppo_entry({"from_ppo": {"replay_rollouts": 3}}, "HalfCheetah-v4")
    assert converted == from_ppo_hyperparams(ZOO_PPO["HalfCheetah-v4"], replay_rollouts=3)
    with pytest.raises(ValueError, match="from_ppo must be a mapping"):
        convert_ppo_entry({"from_ppo": 3}, "HalfCheetah-v4")


def test_grid_variants_convert_the_zoos_entries(tmp_path: Path) -> None:
    _, specs = load_grid(REPO / "benchmarks" / "grids" / "zoo_screen.yml", envs=["Walker2d-v4"], seeds=[0])
    by_variant = {spec.variant: spec for spec in specs}
    assert by_variant["ppo_zoo"].hyperparams == {k: v for k, v in ZOO_PPO["Walker2d-v4"].items() if k != "n_timesteps"}
    expected = from_ppo_hyperparams(
        ZOO_PPO["Walker2d-v4"], replay_rollouts=3, clip_scale="geppo", advantage="paper", epochs="per_update"
    )
    expected.pop("n_timesteps")
    assert by_variant["offppo_zoo_geppo"].hyperparams == expected
    assert by_variant["offppo_zoo_fullclip"].hyperparams["clip_range"] == ZOO_PPO["Walker2d-v4"]["clip_range"]
    bad = tmp_path / "bad.yml"
    bad.write_text(
        yaml.safe_dump(
            {
                "name": "b",
                "envs": ["Hopper-v4"],
                "seeds": [0],
                "n_timesteps": 10,
                "hyperparams_dir": "rl_zoo3",
                "variants": {"x": {"algo": "ppo", "from_ppo_hyperparams": {}}},
            }
        )
    )
    with pytest.raises(ValueError, match="from_ppo_hyperparams converts to offppo"):
        load_grid(bad)


def test_every_grid_names_the_rules_choices_so_a_later_default_cannot_change_its_runs() -> None:
    """A grid's runs are its record: when a default of the rule changed (``epochs``, after zoo_confirm's held-out
    seeds), the grids that relied on the old one were pinned to it. Every conversion in a grid names every choice."""
    # The rule's choices from its signature; lr_floor and lr_ceiling act only with an lr_adaptation rule, and must
    # then be named too (their defaults changed in 0.5.1).
    bounds = {"lr_floor", "lr_ceiling"}
    named = set(inspect.signature(from_ppo_hyperparams).parameters) - {"entry"} - bounds
    conversions = 0
    for path in sorted((REPO / "benchmarks" / "grids").glob("*.yml")):
        for variant, vdef in yaml.safe_load(path.read_text())["variants"].items():
            rule = (vdef or {}).get("from_ppo_hyperparams")
            if rule is not None:
                conversions += 1
                needed = named | bounds if rule.get("lr_adaptation") is not None else named
                assert needed <= set(rule), f"{path.name}: {variant} leaves {sorted(needed - set(rule))} to the defaults"
    assert conversions >= 19


def test_minibatch_larger_than_a_rollout_with_sampling_all() -> None:
    # The zoo's Humanoid-v4 PPO (batch 256, n_steps 512) becomes minibatches of 768 over a 1536-sample replay.
    model = OffPolicyPPO("MlpPolicy", "Pendulum-v1", n_steps=64, batch_size=96, buffer_size=192, n_epochs=2, seed=0)
    model.learn(3 * 64)
    # Updates on 64, 128 and 192 stored samples: 1, 2 and 2 minibatches per epoch, 2 epochs each
    assert model._n_updates == 3 * 2
    with pytest.raises(ValueError, match="batch_size must be <= the replay's capacity, buffer_size = 192"):
        OffPolicyPPO("MlpPolicy", "Pendulum-v1", n_steps=64, batch_size=193, buffer_size=192)
    with pytest.raises(ValueError, match="batch_size must be <= the samples of one update"):
        OffPolicyPPO("MlpPolicy", "Pendulum-v1", n_steps=64, batch_size=96, buffer_size=192, sampling="stratified")


@pytest.mark.parametrize(
    ("entry_clip", "rollouts", "expected"),
    [
        (0.1, 3, 0.1),
        (0.2, 3, 0.1),
        (0.3, 3, 0.1),
        (0.05, 3, 0.05),
        (0.2, 1, 0.2),
        (0.2, 2, 0.2 * 2 / 3),
        ("lin_0.3", 3, "lin_0.1"),
        ("lin_0.05", 3, "lin_0.05"),
    ],
)
def test_geppo_cap_lowers_only_a_clip_above_geppos_for_ppos_default(
    entry_clip: float | str, rollouts: int, expected: float | str
) -> None:
    """clip_scale="geppo_cap": min(the entry's clip, 0.2 * 2 / (M + 1)), 0.2 being SB3 PPO's default clip; a schedule
    is scaled whole by the factor that caps its initial value."""
    converted = from_ppo_hyperparams({"clip_range": entry_clip}, replay_rollouts=rollouts, clip_scale="geppo_cap")
    assert converted["clip_range"] == (expected if isinstance(expected, str) else pytest.approx(expected))
    # Without clip_range in the entry, SB3 PPO's default 0.2 is the one capped.
    assert from_ppo_hyperparams({}, replay_rollouts=3, clip_scale="geppo_cap")["clip_range"] == pytest.approx(0.1)


@pytest.mark.parametrize(("grid_name", "reads_all"), [("zoo_screen7", True), ("zoo_screen8", False)])
def test_a_screen_reads_runs_of_its_own_spec(grid_name: str, reads_all: bool, tmp_path: Path) -> None:
    """zoo_screen7 runs nothing (its grid lists the five tasks it reads), zoo_screen8 runs three of its five tasks:
    on each task its decision script reads from another grid (zoo_screen4, zoo_screen5, zoo_screen6 or
    zoo_swimmer), the candidate's spec must be, key for key, that of the variant read there, or the decision would
    read another experiment; and zoo_screen8 does not list a task it reads elsewhere."""
    spec = importlib.util.spec_from_file_location(
        f"{grid_name}_decide", REPO / "benchmarks" / "results" / grid_name / "decide.py"
    )
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    grid = yaml.safe_load((REPO / "benchmarks" / "grids" / f"{grid_name}.yml").read_text())
    own_envs = set(grid["envs"])
    grid["envs"] = sorted({env for _, env in module.SOURCES} | own_envs)  # the tasks it reads elsewhere too
    (tmp_path / f"{grid_name}.yml").write_text(yaml.safe_dump(grid))
    _, candidate = load_grid(tmp_path / f"{grid_name}.yml", seeds=[0])
    read_elsewhere = [run for run in candidate if (run.variant, run.env_id) in module.SOURCES]
    assert read_elsewhere
    assert (len(read_elsewhere) == len(candidate)) if reads_all else not own_envs & {run.env_id for run in read_elsewhere}
    for run in read_elsewhere:
        grid_read, variant = module.SOURCES[(run.variant, run.env_id)]
        _, (source,) = load_grid(
            REPO / "benchmarks" / "grids" / f"{grid_read}.yml", envs=[run.env_id], seeds=[0], variants=[variant]
        )
        assert (source.algo, source.n_timesteps, source.eval_freq, source.n_eval_episodes) == (
            run.algo,
            run.n_timesteps,
            run.eval_freq,
            run.n_eval_episodes,
        )
        assert source.hyperparams == run.hyperparams, run.env_id
    assert {run.env_id for run in candidate} == set(module.TASKS)
