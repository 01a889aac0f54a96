"""AWAC (Nair et al. 2020), offline to online: :class:`~torchrl_egrpo.objectives.awac.AWACLoss` on the
dataset's transitions *with their actions*, then online with the same loss."""

from __future__ import annotations

from torchrl_egrpo.algorithms.common import refuse_rnd, settings
from torchrl_egrpo.algorithms.registry import Algorithm, LearnerInputs, register
from torchrl_egrpo.learners.online import offline_rl_learner
from torchrl_egrpo.objectives.awac import AWACLoss


def build_awac(inputs: LearnerInputs):
    loss = AWACLoss(inputs.actor, inputs.qvalue, action_spec=inputs.actor.spec, loss_function="l2", **settings(inputs))
    return offline_rl_learner(loss, inputs.low_level)


AWAC = register(
    Algorithm(
        name="awac",
        summary="AWAC, offline then online on the dataset's actions",
        prior="actions",
        learner="awac",
        check=refuse_rnd,
        build=build_awac,
    )
)

__all__ = ["AWAC"]
