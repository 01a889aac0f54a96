"""Loss modules: EGR-PO's (V, pi_h, the guided low-level SAC) and the baselines' (SAC, RIS, RND, and the
offline-to-online IQL, AWAC, CQL, Cal-QL, PEX and SPOT)."""

from torchrl_egrpo.objectives.awac import AWACLoss
from torchrl_egrpo.objectives.cql import CalQLLoss, CQLLoss
from torchrl_egrpo.objectives.ensemble_sac import EnsembleSACLoss
from torchrl_egrpo.objectives.guided_sac import GuidedSACLoss
from torchrl_egrpo.objectives.iql import GoalIQLLoss
from torchrl_egrpo.objectives.pex import PEXLoss
from torchrl_egrpo.objectives.ris import RISConfig, RISLoss
from torchrl_egrpo.objectives.rnd import RNDBonus
from torchrl_egrpo.objectives.soft_update import ForeachSoftUpdate
from torchrl_egrpo.objectives.spot import SPOTLoss
from torchrl_egrpo.objectives.subgoal import SubgoalDiffusionLoss
from torchrl_egrpo.objectives.value import GoalValueLoss, expectile_loss

__all__ = [
    "AWACLoss",
    "CQLLoss",
    "CalQLLoss",
    "EnsembleSACLoss",
    "ForeachSoftUpdate",
    "GoalIQLLoss",
    "GoalValueLoss",
    "GuidedSACLoss",
    "PEXLoss",
    "RISConfig",
    "RISLoss",
    "RNDBonus",
    "SPOTLoss",
    "SubgoalDiffusionLoss",
    "expectile_loss",
]
