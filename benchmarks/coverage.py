"""How much of the collected data each replay sampler trains on (issue 30, item 2).

Simulated on the real :class:`~sb3_offppo.buffers.BehaviourReplayBuffer` and the samplers OffPolicyPPO calls:
each "update" adds one rollout of ``n_steps`` steps and draws the update's segments as
``OffPolicyPPO._sample_update_data`` does (one segment of ``n_steps`` at a uniform start for ``"uniform"``,
the stratified blocks for ``"stratified"``). Counted per collected transition: how many updates used it, and
at which age (in rollouts). Transitions of the first and last ``replay_rollouts`` rollouts are left out (they
did not spend a whole stay in the replay).

    python -m benchmarks.coverage            # writes benchmarks/results/coverage/COVERAGE.md
"""

import argparse
import sys
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numpy as np
from gymnasium import spaces

from sb3_offppo.buffers import BehaviourReplayBuffer
from sb3_offppo.offppo import stratified_segment_length

OUT = Path(__file__).resolve().parent / "results" / "coverage" / "COVERAGE.md"
SAMPLERS = ("uniform", "stratified")


def simulate(sampler: str, n_steps: int, replay_rollouts: int, n_rollouts: int, seed: int = 0) -> dict[str, Any]:
    """Use counts of every collected transition under ``sampler``.

    :return: ``uses`` (``[n_lived]`` updates that used each transition that lived a whole stay),
        ``uses_by_age`` (``[n_lived, replay_rollouts]``), ``position`` (index in its rollout).
    """
    if sampler not in SAMPLERS:
        raise ValueError(f"sampler must be one of {SAMPLERS}, got {sampler!r}")
    obs_space = spaces.Box(-np.inf, np.inf, (1,), np.float32)
    buffer = BehaviourReplayBuffer(replay_rollouts * n_steps, obs_space, spaces.Box(-1, 1, (1,), np.float32))
    np.random.seed(seed)
    total = n_rollouts * n_steps
    uses_by_age = np.zeros((total, replay_rollouts), dtype=np.int64)
    zeros, no = np.zeros(1, np.float32), np.zeros(1, bool)
    for rollout in range(n_rollouts):
        for t in range(rollout * n_steps, (rollout + 1) * n_steps):
            obs = np.array([[t]], np.float32)
            buffer.add(obs, zeros[None], zeros, zeros, no, no, [None], obs + 1, rollout_id=rollout)
        if sampler == "uniform":
            starts, _ = buffer.segment_starts_uniform(n_steps, 1)
            length = n_steps
        else:
            length = stratified_segment_length(n_steps, replay_rollouts)
            starts, _ = buffer.segment_starts_stratified(length, n_steps, replay_rollouts)
        oldest = (rollout + 1) * n_steps - buffer.size()  # absolute time of logical index 0
        times = (oldest + starts[:, None] + np.arange(length)[None, :]).reshape(-1)
        np.add.at(uses_by_age, (times, rollout - times // n_steps), 1)
    lived = slice(replay_rollouts * n_steps, (n_rollouts - replay_rollouts) * n_steps)
    by_age = uses_by_age[lived]
    return {"uses": by_age.sum(axis=1), "uses_by_age": by_age, "position": np.arange(total)[lived] % n_steps}


def summarize(result: dict[str, Any], n_steps: int) -> dict[str, Any]:
    """Fractions never used and used twice or more, mean uses, uses by age, and the unused fraction per fifth of
    the rollout (mid-rollout steps are lost most often under ``"uniform"``)."""
    uses, position = result["uses"], result["position"]
    fifths = np.minimum(position * 5 // n_steps, 4)
    return {
        "never": float(np.mean(uses == 0)),
        "once": float(np.mean(uses == 1)),
        "twice_or_more": float(np.mean(uses >= 2)),
        "mean_uses": float(uses.mean()),
        "uses_by_age": result["uses_by_age"].mean(axis=0).tolist(),
        "never_by_fifth": [float(np.mean(uses[fifths == k] == 0)) for k in range(5)],
    }


def report(n_steps: int, replay_rollouts: Sequence[int], n_rollouts: int) -> str:
    lines = [
        "# Replay coverage: which collected transitions an update trains on",
        "",
        f"`python -m benchmarks.coverage --n-steps {n_steps} --rollouts {n_rollouts}` (written by the command, not by"
        " hand). One env, K = n_steps samples per update, simulated on the real replay with its samplers; counted"
        " over the transitions that spent a whole stay in the replay.",
        "",
        "| sampler | replay (rollouts) | never used | used once | used 2+ times | mean uses | mean uses by age 0, 1, ... |"
        " never used, by fifth of the rollout |",
        "|---|---|---|---|---|---|---|---|",
    ]
    for rollouts in replay_rollouts:
        for sampler in SAMPLERS:
            s = summarize(simulate(sampler, n_steps, rollouts, n_rollouts), n_steps)
            ages = ", ".join(f"{u:.3f}" for u in s["uses_by_age"])
            fifths = ", ".join(f"{f:.1%}" for f in s["never_by_fifth"])
            lines.append(
                f"| {sampler} | {rollouts} | {s['never']:.1%} | {s['once']:.1%} | {s['twice_or_more']:.1%} |"
                f" {s['mean_uses']:.3f} | {ages} | {fifths} |"
            )
    return "\n".join(lines) + "\n"


def main(argv: Sequence[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="python -m benchmarks.coverage", description=__doc__.split("\n\n")[0])
    parser.add_argument("--n-steps", type=int, default=1024)
    parser.add_argument("--rollouts", type=int, default=400, help="rollouts simulated per setting")
    parser.add_argument("--replay-rollouts", default="2,4", help="comma-separated replay sizes in rollouts")
    parser.add_argument("--out", type=Path, default=OUT)
    args = parser.parse_args(argv)
    text = report(args.n_steps, [int(r) for r in args.replay_rollouts.split(",")], args.rollouts)
    args.out.parent.mkdir(parents=True, exist_ok=True)
    args.out.write_text(text, encoding="utf-8")
    print(text)
    return 0


if __name__ == "__main__":
    sys.exit(main())
