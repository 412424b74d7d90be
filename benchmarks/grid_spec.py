"""Grid specification: the algorithms a grid may name, a run's fully resolved spec, and the grid file's format.

A grid expands to (variant x env x seed) runs, each a :class:`RunSpec` stored as ``spec.json`` in its folder
``<results>/<grid>/<env>/<variant>/seed_<k>/`` (:func:`run_dir_of`).
"""

from __future__ import annotations

import dataclasses
import json
from collections.abc import Iterable, Sequence
from pathlib import Path
from typing import Any

import yaml

REPO_ROOT = Path(__file__).resolve().parent.parent
RESULTS_IN_REPO = "benchmarks/results"  # relative to REPO_ROOT, as git pathspecs take it
DEFAULT_RESULTS = REPO_ROOT / RESULTS_IN_REPO

#: algorithm name -> "module:Class", imported only when a run needs it (OffPolicyPPO may not exist yet).
ALGOS: dict[str, str] = {
    "offppo": "sb3_offppo:OffPolicyPPO",
    "ppo": "stable_baselines3:PPO",
    # SB3's PPO with OffPolicyPPO's mechanisms that are not reuse (lr_adaptation, log_std_change_limit), for the
    # matched baselines of issue 27 (grid variants ppo_matched). The key keeps its first name: runs record it.
    "ppo_adaptive": "benchmarks.matched_ppo:MatchedPPO",
    "a2c": "stable_baselines3:A2C",
    "sac": "stable_baselines3:SAC",
    "td3": "stable_baselines3:TD3",
    "ddpg": "stable_baselines3:DDPG",
    "trpo": "sb3_contrib:TRPO",
}

#: algorithms that update once per rollout; the others update every step, so their diagnostics are thinned.
ON_POLICY = ("offppo", "ppo", "ppo_adaptive", "a2c", "trpo")


# --------------------------------------------------------------------------------------------------------------
# Grid specification
# Grid specification


def run_dir_of(grid: str, env_id: str, variant: str, seed: int) -> str:
    """A run's folder relative to the results root: ``<grid>/<env>/<variant>/seed_<k>``."""
    return f"{grid}/{env_id}/{variant}/seed_{seed}"


@dataclasses.dataclass(frozen=True)
class RunSpec:
    """One training run, fully resolved; its JSON form is stored as ``spec.json`` in the run folder."""

    grid: str
    variant: str
    algo: str
    env_id: str
    seed: int
    n_timesteps: int
    hyperparams: dict[str, Any]
    hyperparams_source: str
    eval_freq: int
    n_eval_episodes: int
    checkpoint_freq: int
    diag_freq: int

    @property
    def run_dir(self) -> str:
        return run_dir_of(self.grid, self.env_id, self.variant, self.seed)

    def to_dict(self) -> dict[str, Any]:
        return dataclasses.asdict(self)

    @classmethod
    def from_dict(cls, data: dict[str, Any]) -> RunSpec:
        return cls(**data)


def parse_grid_variant(text: str, parameter: str) -> tuple[str, str]:
    """``"GRID/VARIANT"`` (e.g. ``zoo_confirm/ppo_zoo``) -> ``(grid, variant)``; a ValueError naming ``parameter``
    for anything else."""
    grid, sep, variant = text.partition("/")
    if not sep or not grid or not variant or "/" in variant:
        raise ValueError(f"{parameter}: expected GRID/VARIANT (e.g. zoo_confirm/ppo_zoo), got {text!r}")
    return grid, variant


def parse_seeds(value: str | int | Sequence[int]) -> list[int]:
    """``[0, 1]``, ``3`` or ``"0-4,7"`` -> list of ints; ``ValueError`` naming the value if it is none of these
    (a part that is not a seed >= 0 or a range ``low-high`` with ``low <= high``)."""
    if isinstance(value, bool):
        raise ValueError(f"seeds must be seeds >= 0 such as [0, 1], 3 or '0-4,7', got {value!r}")
    if isinstance(value, int):
        return [_seed(value, value)]
    if not isinstance(value, str):
        return [_seed(v, value) for v in value]
    seeds: list[int] = []
    for part in value.split(","):
        part = part.strip()
        low, dash, high = part.partition("-")
        if dash:
            lo, hi = _seed(low, value), _seed(high, value)
            if lo > hi:
                raise ValueError(f"seeds: the range {part!r} in {value!r} is empty (write low-high with low <= high)")
            seeds.extend(range(lo, hi + 1))
        elif part:
            seeds.append(_seed(part, value))
    return seeds


def _seed(text: Any, whole: Any) -> int:
    try:
        seed = int(text)
    except (TypeError, ValueError):
        seed = -1
    if seed < 0 or isinstance(text, bool) or (isinstance(text, float) and not text.is_integer()):
        raise ValueError(f"seeds must be seeds >= 0 such as [0, 1], 3 or '0-4,7', got {whole!r}")
    return seed


#: The keys a grid file may have (:func:`load_grid`'s format), at its top and in a variant: the settings of its runs
#: both take (a variant's own win), and each one's own.
RUN_SETTING_KEYS = frozenset(
    {"hyperparams_dir", "envs", "seeds", "n_timesteps", "eval_freq", "n_eval_episodes", "checkpoint_freq", "diag_freq"}
)
GRID_KEYS = RUN_SETTING_KEYS | {"name", "description", "paper_table", "efficiency_target", "reference", "variants"}
REQUIRED_GRID_KEYS = ("name", "envs", "seeds", "variants")
VARIANT_KEYS = RUN_SETTING_KEYS | {"algo", "hyperparams", "from_ppo_hyperparams", "overrides"}


def check_grid_keys(grid: Any, grid_path: Path) -> None:
    """``ValueError`` naming a key of the grid file that :func:`load_grid` does not know (a typo would otherwise
    fall back to a default: ``n_timestep`` to the file's budget, ``overides`` to no overrides) or one it needs."""
    if not isinstance(grid, dict):
        raise ValueError(f"{grid_path}: a grid file is a mapping with the keys {sorted(GRID_KEYS)}")
    unknown = sorted(set(grid) - GRID_KEYS)
    if unknown:
        raise ValueError(f"{grid_path}: unknown keys {unknown}; a grid file's keys are {sorted(GRID_KEYS)}")
    missing = [key for key in REQUIRED_GRID_KEYS if key not in grid]
    if missing:
        raise ValueError(f"{grid_path}: missing keys {missing}; a grid file needs {list(REQUIRED_GRID_KEYS)}")
    if not isinstance(grid["variants"], dict) or not grid["variants"]:
        raise ValueError(f"{grid_path}: variants must be a mapping of at least one variant name to its settings")
    for variant, vdef in grid["variants"].items():
        unknown = sorted(set(vdef or {}) - VARIANT_KEYS)
        if unknown:
            known = sorted(VARIANT_KEYS)
            raise ValueError(f"{grid_path}: variant {variant}: unknown keys {unknown}; a variant's keys are {known}")


def grid_envs_and_seeds(grid: dict[str, Any]) -> tuple[set[str], set[int]]:
    """Every env and seed that a grid's runs have (the grid's and its variants' own lists), for checking filters."""
    variants = [vdef or {} for vdef in grid["variants"].values()]
    envs = set(grid["envs"]).union(*(vdef.get("envs", ()) for vdef in variants))
    seeds = set(parse_seeds(grid["seeds"])).union(*(parse_seeds(vdef["seeds"]) for vdef in variants if "seeds" in vdef))
    return envs, seeds


def check_filters(grids: Sequence[dict[str, Any]], envs: Sequence[str] | None, seeds: Sequence[int] | None) -> None:
    """``ValueError`` naming an env or seed of a filter that none of the grids has: it would select no run."""
    universe = [grid_envs_and_seeds(grid) for grid in grids]
    all_envs = set().union(*(e for e, _ in universe))
    all_seeds = set().union(*(s for _, s in universe))
    if envs is not None and set(envs) - all_envs:
        raise ValueError(f"unknown envs {sorted(set(envs) - all_envs)}: the grids have {sorted(all_envs)}")
    if seeds is not None and set(seeds) - all_seeds:
        raise ValueError(f"unknown seeds {sorted(set(seeds) - all_seeds)}: the grids have {sorted(all_seeds)}")


#: ``hyperparams_dir: rl_zoo3`` names the installed rl-zoo3's own hyperparameter files (its tuned ``ppo.yml`` ...).
ZOO_HYPERPARAMS_NAME = "rl_zoo3"


def resolve_hyperparams_dir(value: str | Path) -> Path:
    """A grid's ``hyperparams_dir``: ``rl_zoo3`` (the installed zoo's files), else a folder relative to the repo root."""
    if str(value) == ZOO_HYPERPARAMS_NAME:
        from sb3_offppo.zoo import ZOO_HYPERPARAMS_DIR

        return ZOO_HYPERPARAMS_DIR
    return REPO_ROOT / value


def read_zoo_hyperparams(path: Path, env_id: str) -> tuple[dict[str, Any], str]:
    """The entry for ``env_id`` of an rl-zoo3 hyperparameter file, found as the zoo finds it
    (:func:`sb3_offppo.zoo.entry_for`: the env's own entry, else ``default``), and where it came from."""
    from sb3_offppo.zoo import entry_for

    with open(path, encoding="utf-8") as f:
        table = yaml.safe_load(f) or {}
    entry = entry_for(table, env_id)
    if entry is None:
        raise ValueError(f"no hyperparameters for {env_id} (and no 'default') in {path}")
    return entry, f"{path}:{env_id if env_id in table else 'default'}"


def load_grid(
    grid_path: Path,
    hyperparams_dir: Path | None = None,
    variants: Iterable[str] | None = None,
    envs: Iterable[str] | None = None,
    seeds: Iterable[int] | None = None,
    check_filter_values: bool = True,
) -> tuple[dict[str, Any], list[RunSpec]]:
    """Read a grid file and expand it to run specs.

    ``ValueError`` names what is wrong: a key the format below does not have, a missing one, a setting out of
    range, a variant, env or seed of the filters that the grid does not have (``check_filter_values=False``
    leaves the envs and seeds to the caller, which checks them against several grids: :func:`check_filters`).

    Grid file (YAML)::

        name: sanity                 # results go to <results>/<name>/
        description: ...             # copied into the report
        hyperparams_dir: hyperparams # rl-zoo3 files <algo>.yml, relative to the repo root; rl_zoo3: the installed
                                     # zoo's own files
        envs: [Hopper-v4]
        seeds: [0, 1, 2]             # or "0-9"
        n_timesteps: 300000          # optional: overrides the files' n_timesteps
        eval_freq: 10000             # deterministic evaluation every that many steps (and at 0 and the end)
        n_eval_episodes: 5
        checkpoint_freq: 50000
        diag_freq: 0                 # min steps between two rows of updates.csv (0: every update; default
                                     # 0 for on-policy algorithms, 1000 for those that update every step)
        paper_table: false           # whether the report's Table 1 uses this grid
        variants:
          offppo_buf1:
            algo: offppo             # key of ALGOS
            hyperparams: offppo      # file <hyperparams_dir>/<name>.yml; default: algo; null: overrides only
            hyperparams_dir: rl_zoo3 # optional: the variant's own folder (as the grid's)
            from_ppo_hyperparams: {replay_rollouts: 3}  # optional: the file holds PPO entries, converted by
                                     # sb3_offppo.from_ppo_hyperparams with these arguments (before overrides)
            overrides: {replay_rollouts: 1, advantage: gae}
            # optional per variant: envs, seeds, n_timesteps, eval_freq, n_eval_episodes, checkpoint_freq, diag_freq

    ``overrides`` are merged into the file's entry for the env before any preprocessing, in the files' own
    format (strings for ``policy_kwargs`` and schedules). ``replay_rollouts: k`` stands for
    ``buffer_size = k * n_steps * n_envs``.
    """
    with open(grid_path, encoding="utf-8") as f:
        grid = yaml.safe_load(f)
    check_grid_keys(grid, grid_path)
    if check_filter_values:
        check_filters([grid], list(envs) if envs is not None else None, list(seeds) if seeds is not None else None)
    name = str(grid["name"])
    grid_hp_dir = grid.get("hyperparams_dir", "hyperparams")
    wanted_variants = set(variants) if variants is not None else None
    wanted_envs = set(envs) if envs is not None else None
    wanted_seeds = set(seeds) if seeds is not None else None
    if wanted_variants is not None and not wanted_variants <= set(grid["variants"]):
        raise ValueError(f"unknown variants {sorted(wanted_variants - set(grid['variants']))} in {grid_path}")
    specs: list[RunSpec] = []
    for variant, vdef in grid["variants"].items():
        vdef = vdef or {}
        algo = vdef.get("algo", variant)
        if algo not in ALGOS:
            raise ValueError(f"variant {variant}: unknown algo {algo!r}; known: {sorted(ALGOS)}")
        if wanted_variants is not None and variant not in wanted_variants:
            continue
        hp_name = vdef.get("hyperparams", algo)
        if hyperparams_dir is not None:
            hp_dir = Path(hyperparams_dir)
        else:
            hp_dir = resolve_hyperparams_dir(vdef.get("hyperparams_dir", grid_hp_dir))
        conversion = vdef.get("from_ppo_hyperparams")
        if conversion is not None and algo != "offppo":
            raise ValueError(f"variant {variant}: from_ppo_hyperparams converts to offppo, not {algo}")
        for env_id in vdef.get("envs", grid["envs"]):
            if wanted_envs is not None and env_id not in wanted_envs:
                continue
            hyperparams: dict[str, Any]
            if hp_name is None:
                hyperparams, source = {}, "overrides only"
            else:
                hyperparams, source = read_zoo_hyperparams(hp_dir / f"{hp_name}.yml", env_id)
            if conversion is not None:
                from sb3_offppo.ppo_conversion import from_ppo_hyperparams

                hyperparams = from_ppo_hyperparams(hyperparams, **conversion)
                source += f" via from_ppo_hyperparams({', '.join(f'{k}={v!r}' for k, v in conversion.items())})"
            hyperparams.update(vdef.get("overrides") or {})
            candidates = (vdef.get("n_timesteps"), grid.get("n_timesteps"), hyperparams.get("n_timesteps"))
            n_timesteps = next((n for n in candidates if n is not None), None)
            if n_timesteps is None:
                raise ValueError(f"variant {variant} on {env_id}: no n_timesteps in grid, variant or hyperparameters")
            hyperparams.pop("n_timesteps", None)
            if not float(n_timesteps) >= 1:
                raise ValueError(f"variant {variant} on {env_id}: n_timesteps must be >= 1, got {n_timesteps!r}")

            def setting(key: str, default: int, vdef: dict[str, Any] = vdef, variant: str = variant, low: int = 1) -> int:
                value = vdef.get(key, grid.get(key, default))
                integral = isinstance(value, int) or (isinstance(value, float) and value.is_integer())
                if isinstance(value, bool) or not integral or value < low:
                    raise ValueError(f"variant {variant}: {key} must be an integer >= {low}, got {value!r}")
                return int(value)

            for seed in parse_seeds(vdef.get("seeds", grid["seeds"])):
                if wanted_seeds is not None and seed not in wanted_seeds:
                    continue
                specs.append(
                    RunSpec(
                        grid=name,
                        variant=variant,
                        algo=algo,
                        env_id=env_id,
                        seed=seed,
                        n_timesteps=int(float(n_timesteps)),
                        hyperparams=json.loads(json.dumps(hyperparams)),
                        hyperparams_source=source,
                        eval_freq=setting("eval_freq", 10_000),
                        n_eval_episodes=setting("n_eval_episodes", 5),
                        checkpoint_freq=setting("checkpoint_freq", 50_000),
                        diag_freq=setting("diag_freq", 0 if algo in ON_POLICY else 1000, low=0),
                    )
                )
    return grid, specs
