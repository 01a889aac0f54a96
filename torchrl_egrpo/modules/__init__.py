from torchrl_egrpo.modules.diffusion import DiffusionSubgoalPolicy, SubgoalDenoiser, VPSchedule, sinusoidal_embedding
from torchrl_egrpo.modules.ensemble import ensemble_forward, functional_forward, supports_ensemble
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
    "Mish",
    "Normalizer",
    "SubgoalDenoiser",
    "VPSchedule",
    "ensemble_forward",
    "functional_forward",
    "mlp",
    "sinusoidal_embedding",
    "supports_ensemble",
]
