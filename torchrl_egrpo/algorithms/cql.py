"""CQL (Kumar et al. 2020) and Cal-QL (Nakamoto et al. 2023), offline to online
(:class:`~torchrl_egrpo.objectives.cql.CQLLoss`, :class:`~torchrl_egrpo.objectives.cql.CalQLLoss`): trained on
the dataset's transitions *with their actions*, then online with the same loss."""

from __future__ import annotations

from torchrl_egrpo.algorithms.common import refuse_rnd, settings
from torchrl_egrpo.algorithms.registry import Algorithm, LearnerInputs, register
from torchrl_egrpo.learners.online import offline_rl_learner
from torchrl_egrpo.objectives.cql import CalQLLoss, CQLLoss


def _builder(loss_cls):
    def build(inputs: LearnerInputs):
        loss = loss_cls(
            inputs.actor, inputs.qvalue, action_spec=inputs.actor.spec, loss_function="l2", **settings(inputs)
        )
        return offline_rl_learner(loss, inputs.low_level)

    return build


CQL = register(
    Algorithm(
        name="cql",
        summary="CQL, offline then online on the dataset's actions",
        prior="actions",
        learner="cql",
        check=refuse_rnd,
        build=_builder(CQLLoss),
    )
)
CAL_QL = register(
    Algorithm(
        name="cal_ql",
        summary="Cal-QL: CQL with Q bounded below by a return estimate",
        prior="actions",
        learner="cal_ql",
        check=refuse_rnd,
        build=_builder(CalQLLoss),
    )
)

__all__ = ["CAL_QL", "CQL"]
