"""Named OffPolicyPPO configurations for continuous control, as constructor keyword arguments.

``OffPolicyPPO("MlpPolicy", "Walker2d-v4", **reuse_settings())`` trains what the benchmark grid
``reuse_confirm.yml`` measured as ``offppo_reuse``; since 0.4 these are also the class defaults, pinned here so that
a later default cannot change them. ``paper_settings()`` is the paper's Setup section with OffPolicyPPO 0.3's
replay defaults (``main.yml`` reproduces the paper with a uniformly drawn replay instead). ``hyperparams/offppo.yml``
and ``offppo_paper.yml`` hold the same values in the RL Zoo's format (``tests/test_hyperparams.py`` checks that
they agree).
"""

from typing import Any

from torch import nn


def _check_n_envs(n_envs: Any) -> None:
    if not isinstance(n_envs, int) or isinstance(n_envs, bool) or n_envs < 1:
        raise ValueError(f"n_envs must be an int >= 1, got {n_envs!r}")


def paper_settings(n_envs: int = 1) -> dict[str, Any]:
    """Meng et al. (AAAI 2023), Setup: K = 1024, N = 10, M = 32, Adam 3e-4, gamma 0.99, lambda 0.95, 64-64 tanh
    networks, and PPO's clip range 0.2. The paper leaves the replay open; it is OffPolicyPPO 0.3's default, which
    this keeps now that 0.4's defaults are the reuse configuration: a 2-rollout replay, ``K`` samples per update
    drawn so that each stored one is used once (``sampling="stratified"``), no step-size rule. (``main.yml``
    reads the paper literally, with ``sampling="uniform"``.)

    :param n_envs: the number of envs the model will step; the replay holds 2 rollouts of all of them
    """
    _check_n_envs(n_envs)
    n_steps, replay_rollouts = 1024, 2
    return dict(
        n_steps=n_steps,
        n_epochs=10,
        batch_size=32,
        learning_rate=3e-4,
        gamma=0.99,
        gae_lambda=0.95,
        clip_range=0.2,
        policy_kwargs=dict(net_arch=dict(pi=[64, 64], vf=[64, 64]), activation_fn=nn.Tanh),
        buffer_size=replay_rollouts * n_steps * n_envs,
        sampling="stratified",
        lr_adaptation=None,
    )


def reuse_settings(n_envs: int = 1) -> dict[str, Any]:
    """The recommended reuse configuration: the paper's settings with GePPO's reuse geometry and step-size rule.

    GePPO (Queeney et al., NeurIPS 2021, jqueeney/geppo): rollouts of 512 steps, a replay of the last 3 rollouts,
    every stored sample in every update (``sampling="all"``), the clip range scaled by 2 / (R + 1) for R = 3
    rollouts (PPO's 0.2 becomes 0.1), 48-sample minibatches, and the learning rate adapted from each update's
    total-variation distance (``lr_adaptation="tv"``: divided by 1.03 while it exceeds ``clip_range / 2``,
    multiplied back while it is below ``clip_range / 4``). Since 0.4 these are OffPolicyPPO's class defaults
    (for ``n_envs`` envs); every choice is still given here, so a later class default cannot change what this
    configuration trains.

    :param n_envs: the number of envs the model will step; the replay holds 3 rollouts of all of them
    """
    _check_n_envs(n_envs)
    n_steps, replay_rollouts = 512, 3
    return dict(
        paper_settings(),
        n_steps=n_steps,
        batch_size=48,
        clip_range=0.1,
        buffer_size=replay_rollouts * n_steps * n_envs,
        sampling="all",
        segment_length=None,
        advantage="paper",
        weight_cap=None,
        advantage_normalization="unweighted",
        lr_adaptation="tv",
        lr_target=None,
        lr_adaptation_factor=None,
        lr_bounds=(1e-6, 1e-2),
        lr_adaptation_scope="all",
        log_std_change_limit=None,
        log_std_samples="all",
        min_rollout_ess=None,
    )
