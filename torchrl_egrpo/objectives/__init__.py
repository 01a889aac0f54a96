from torchrl_egrpo.objectives.soft_update import ForeachSoftUpdate
from torchrl_egrpo.objectives.subgoal import SubgoalDiffusionLoss
from torchrl_egrpo.objectives.value import GoalValueLoss, expectile_loss

__all__ = ["ForeachSoftUpdate", "GoalValueLoss", "SubgoalDiffusionLoss", "expectile_loss"]
