"""V-trace against a slow reference written step by step in the paper's notation, and against SB3's GAE."""

import numpy as np
import pytest
import torch as th
from gymnasium import spaces
from stable_baselines3.common.buffers import RolloutBuffer

from sb3_offppo.vtrace import successor_values, vtrace


def reference_vtrace(
    ratio: np.ndarray,
    r: np.ndarray,
    V: np.ndarray,
    V_boot: np.ndarray,
    V_terminal: dict[tuple[int, int], float],
    terminated: np.ndarray,
    truncated: np.ndarray,
    gamma: float,
    lam: float,
    rho_bar: float,
    c_bar: float,
) -> tuple[np.ndarray, np.ndarray]:
    """Algorithm 1 of the paper, one segment at a time, one step at a time, backwards.

    ``v_j = V(s_j) + delta_j V + gamma c_j (v_{j+1} - V(s_{j+1}))``,
    ``delta_j V = rho_j (r_j + gamma V(s_{j+1}) - V(s_j))``, ``A_j = r_j + gamma v_{j+1} - V(s_j)``.
    """
    T, B = r.shape
    v = np.zeros((T, B))
    A = np.zeros((T, B))
    for b in range(B):
        for j in reversed(range(T)):
            rho_j = min(rho_bar, ratio[j, b])
            c_j = lam * min(c_bar, ratio[j, b])
            if terminated[j, b]:
                V_next, v_next, trace_goes_on = 0.0, 0.0, False
            elif truncated[j, b]:
                V_next = v_next = V_terminal[(j, b)]
                trace_goes_on = False
            elif j == T - 1:
                V_next = v_next = V_boot[b]
                trace_goes_on = False
            else:
                V_next, v_next, trace_goes_on = V[j + 1, b], v[j + 1, b], True
            delta_j = rho_j * (r[j, b] + gamma * V_next - V[j, b])
            v[j, b] = V[j, b] + delta_j
            if trace_goes_on:
                v[j, b] += gamma * c_j * (v[j + 1, b] - V[j + 1, b])
            A[j, b] = r[j, b] + gamma * v_next - V[j, b]
    return v, A


def random_segments(T: int, B: int, seed: int, off_policy_scale: float = 0.7):
    rng = np.random.default_rng(seed)
    ratio = np.exp(rng.normal(0.0, off_policy_scale, size=(T, B)))
    r = rng.normal(size=(T, B))
    V = rng.normal(size=(T, B))
    V_boot = rng.normal(size=B)
    done_kind = rng.choice(3, size=(T, B), p=[0.8, 0.1, 0.1])
    terminated, truncated = done_kind == 1, done_kind == 2
    # A hand-placed case of each at a segment end, and back-to-back episode ends.
    if B >= 3:
        terminated[-1, 0], truncated[-1, 0] = True, False
        truncated[-1, 1], terminated[-1, 1] = True, False
        terminated[2, 2], terminated[3, 2] = True, True
    V_terminal = {(int(t), int(b)): float(rng.normal()) for t, b in zip(*np.nonzero(truncated), strict=True)}
    return ratio, r, V, V_boot, V_terminal, terminated, truncated


def run_vtrace(ratio, r, V, V_boot, V_terminal, terminated, truncated, **kwargs):
    t_idx, b_idx = np.nonzero(truncated)
    terminal_values = th.tensor([V_terminal[(int(t), int(b))] for t, b in zip(t_idx, b_idx, strict=True)], dtype=th.float64)
    values = th.tensor(V, dtype=th.float64)
    next_values = successor_values(
        values, th.tensor(V_boot, dtype=th.float64), terminal_values, (th.as_tensor(t_idx), th.as_tensor(b_idx))
    )
    return vtrace(
        th.tensor(np.log(ratio)),
        th.tensor(r),
        values,
        next_values,
        th.tensor(terminated),
        th.tensor(truncated),
        **kwargs,
    )


@pytest.mark.parametrize(
    "gamma, lam, rho_bar, c_bar",
    [(0.99, 0.95, 1.0, 1.0), (0.9, 1.0, 1.0, 1.0), (0.99, 0.0, 1.0, 1.0), (0.95, 0.8, 2.0, 0.5), (1.0, 0.7, 0.5, 3.0)],
)
@pytest.mark.parametrize("seed", [0, 1])
def test_vtrace_matches_paper_loop(gamma: float, lam: float, rho_bar: float, c_bar: float, seed: int) -> None:
    data = random_segments(T=12, B=5, seed=seed)
    expected_v, expected_A = reference_vtrace(*data, gamma=gamma, lam=lam, rho_bar=rho_bar, c_bar=c_bar)
    out = run_vtrace(*data, gamma=gamma, lambda_=lam, rho_bar=rho_bar, c_bar=c_bar)
    np.testing.assert_allclose(out.vs.numpy(), expected_v, atol=1e-6)
    np.testing.assert_allclose(out.paper_advantages.numpy(), expected_A, atol=1e-6)
    np.testing.assert_allclose(out.gae_advantages.numpy(), expected_v - data[2], atol=1e-6)


def test_episode_end_splits_the_trace() -> None:
    """One segment across an episode end equals the two halves computed separately."""
    ratio, r, V, V_boot, _, _, _ = random_segments(T=10, B=1, seed=4)
    terminated = np.zeros((10, 1), dtype=bool)
    truncated = np.zeros((10, 1), dtype=bool)
    truncated[5, 0] = True
    V_terminal = {(5, 0): 0.3}
    whole = run_vtrace(ratio, r, V, V_boot, V_terminal, terminated, truncated, gamma=0.97, lambda_=0.9)
    first = run_vtrace(
        ratio[:6], r[:6], V[:6], np.array([0.3]), {}, terminated[:6], np.zeros((6, 1), bool), gamma=0.97, lambda_=0.9
    )
    second = run_vtrace(ratio[6:], r[6:], V[6:], V_boot, {}, terminated[6:], truncated[6:], gamma=0.97, lambda_=0.9)
    np.testing.assert_allclose(whole.vs.numpy(), np.concatenate([first.vs.numpy(), second.vs.numpy()]), atol=1e-12)


def test_on_policy_vtrace_equals_sb3_gae_returns() -> None:
    """mu == pi_old, rho_bar = c_bar = 1: V-trace targets are SB3's GAE(lambda) returns."""
    T, n_envs, gamma, lam = 16, 3, 0.98, 0.9
    _, r, V, V_boot, V_terminal, terminated, truncated = random_segments(T=T, B=n_envs, seed=7)
    buffer = RolloutBuffer(T, spaces.Box(-1, 1, (1,)), spaces.Box(-1, 1, (1,)), gamma=gamma, gae_lambda=lam, n_envs=n_envs)
    episode_starts = np.zeros(n_envs)
    for t in range(T):
        # SB3 folds gamma * V(terminal_obs) into the reward of a truncated step at collection time.
        folded = r[t] + np.array([gamma * V_terminal.get((t, b), 0.0) for b in range(n_envs)])
        buffer.add(
            np.zeros((n_envs, 1)),
            np.zeros((n_envs, 1)),
            folded,
            episode_starts,
            th.tensor(V[t]).reshape(-1, 1),
            th.zeros(n_envs),
        )
        episode_starts = (terminated[t] | truncated[t]).astype(np.float32)
    buffer.compute_returns_and_advantage(th.tensor(V_boot), episode_starts)

    out = run_vtrace(np.ones((T, n_envs)), r, V, V_boot, V_terminal, terminated, truncated, gamma=gamma, lambda_=lam)
    np.testing.assert_allclose(out.vs.numpy(), buffer.returns, atol=1e-5)
    np.testing.assert_allclose(out.gae_advantages.numpy(), buffer.advantages, atol=1e-5)


def test_vtrace_rejects_bad_shapes_and_ranges() -> None:
    z = th.zeros(4, 2)
    with pytest.raises(ValueError, match="rewards"):
        vtrace(z, th.zeros(4, 3), z, z, z, z, gamma=0.9)
    with pytest.raises(ValueError, match="log_rhos"):
        vtrace(th.zeros(4), th.zeros(4), th.zeros(4), th.zeros(4), th.zeros(4), th.zeros(4), gamma=0.9)
    with pytest.raises(ValueError, match="lambda_"):
        vtrace(z, z, z, z, z, z, gamma=0.9, lambda_=1.5)
    with pytest.raises(ValueError, match="rho_bar"):
        vtrace(z, z, z, z, z, z, gamma=0.9, rho_bar=0.0)
