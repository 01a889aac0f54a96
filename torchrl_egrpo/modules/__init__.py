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
from torchrl_egrpo.modules.low_level import LowLevelConfig, make_low_level_networks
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
    "ConcatMLP",
    "DiffusionSubgoalPolicy",
    "GaussianHead",
    "GoalValueNetwork",
    "LengthNormalizedGoalEncoder",
    "LowLevelConfig",
    "Mish",
    "NearestPoint",
    "Normalizer",
    "ReachableFrom",
    "SubgoalDenoiser",
    "VPSchedule",
    "ensemble_forward",
    "functional_forward",
    "make_low_level_networks",
    "mlp",
    "sinusoidal_embedding",
    "supports_ensemble",
    "value_to_steps",
]
