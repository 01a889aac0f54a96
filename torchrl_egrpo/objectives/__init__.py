from torchrl_egrpo.objectives.ensemble_sac import EnsembleSACLoss
from torchrl_egrpo.objectives.guided_sac import GuidedSACLoss
from torchrl_egrpo.objectives.ris import RISLoss
from torchrl_egrpo.objectives.rnd import RNDBonus
from torchrl_egrpo.objectives.soft_update import ForeachSoftUpdate
from torchrl_egrpo.objectives.subgoal import SubgoalDiffusionLoss
from torchrl_egrpo.objectives.value import GoalValueLoss, expectile_loss

__all__ = [
    "EnsembleSACLoss",
    "ForeachSoftUpdate",
    "GoalValueLoss",
    "GuidedSACLoss",
    "RISLoss",
    "RNDBonus",
    "SubgoalDiffusionLoss",
    "expectile_loss",
]
