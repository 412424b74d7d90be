"""Off-Policy PPO (Meng et al., AAAI 2023) as a Stable-Baselines3 plugin."""

from stable_baselines3.common.policies import ActorCriticCnnPolicy, ActorCriticPolicy, MultiInputActorCriticPolicy

from sb3_offppo.offppo import OffPolicyPPO, TrainingDivergedError
from sb3_offppo.ppo_conversion import from_ppo_hyperparams
from sb3_offppo.presets import paper_settings, reuse_settings
from sb3_offppo.version import __version__

MlpPolicy = ActorCriticPolicy
CnnPolicy = ActorCriticCnnPolicy
MultiInputPolicy = MultiInputActorCriticPolicy

__all__ = [
    "CnnPolicy",
    "MlpPolicy",
    "MultiInputPolicy",
    "OffPolicyPPO",
    "TrainingDivergedError",
    "__version__",
    "from_ppo_hyperparams",
    "paper_settings",
    "reuse_settings",
]
