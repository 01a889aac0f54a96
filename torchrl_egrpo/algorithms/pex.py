"""PEX (Zhang et al. 2023), offline to online: IQL's offline phase, then the trained policy frozen beside a new
one, the pair choosing by their Q values (:class:`~torchrl_egrpo.objectives.pex.PEXLoss`). It reports how often
the online policy's action was taken (``pex_online_share``)."""

from __future__ import annotations

from torchrl_egrpo.algorithms.common import refuse_rnd, settings
from torchrl_egrpo.algorithms.iql import state_value
from torchrl_egrpo.algorithms.registry import Algorithm, LearnerInputs, register
from torchrl_egrpo.learners.online import offline_rl_learner
from torchrl_egrpo.objectives.pex import CHOICE_KEY, PEXLoss


def build_pex(inputs: LearnerInputs):
    value = state_value(inputs)
    return offline_rl_learner(PEXLoss(inputs.actor, inputs.qvalue, value, **settings(inputs)), inputs.low_level)


PEX = register(
    Algorithm(
        name="pex",
        summary="PEX: the offline policy frozen, a new one beside it online",
        prior="actions",
        learner="pex",
        check=refuse_rnd,
        build=build_pex,
        step_means={CHOICE_KEY: "pex_online_share"},
    )
)

__all__ = ["PEX"]
