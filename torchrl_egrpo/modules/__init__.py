from torchrl_egrpo.modules.baselines import ActionVAE, LaplaceSubgoalNet, TanhActor, make_deterministic_actor
from torchrl_egrpo.modules.diffusion import (
    DiffusionSubgoalPolicy,
    NearestPoint,
    ReachableFrom,
    SubgoalDenoiser,
    VPSchedule,
    sinusoidal_embedding,
    value_to_steps,
)
from torchrl_egrpo.modules.ensemble import ensemble_forward, functional_forward, supports_ensemble
from torchrl_egrpo.modules.low_level import LowLevelConfig, make_low_level_networks, make_state_value_network
from torchrl_egrpo.modules.networks import (
    ConcatMLP,
    GaussianHead,
    GoalValueNetwork,
    LengthNormalizedGoalEncoder,
    Mish,
    mlp,
)
from torchrl_egrpo.modules.normalization import Normalizer

__all__ = [
    "ActionVAE",
    "ConcatMLP",
    "DiffusionSubgoalPolicy",
    "GaussianHead",
    "GoalValueNetwork",
    "LaplaceSubgoalNet",
    "LengthNormalizedGoalEncoder",
    "LowLevelConfig",
    "Mish",
    "NearestPoint",
    "Normalizer",
    "ReachableFrom",
    "SubgoalDenoiser",
    "TanhActor",
    "VPSchedule",
    "ensemble_forward",
    "functional_forward",
    "make_deterministic_actor",
    "make_low_level_networks",
    "make_state_value_network",
    "mlp",
    "sinusoidal_embedding",
    "supports_ensemble",
    "value_to_steps",
]
