"""PEX (Zhang et al. 2023), offline to online: IQL's offline phase, then the trained policy frozen beside a new
one, the pair choosing by their Q values (:class:`~torchrl_egrpo.objectives.pex.PEXLoss`). It reports how often
the online policy's action was taken (``pex_online_share``)."""

from __future__ import annotations

from torchrl_egrpo.algorithms.common import refuse_rnd
from torchrl_egrpo.algorithms.iql import iql_builder
from torchrl_egrpo.algorithms.registry import Algorithm, register
from torchrl_egrpo.objectives.pex import CHOICE_KEY, PEXLoss

PEX = register(
    Algorithm(
        name="pex",
        summary="PEX: the offline policy frozen, a new one beside it online",
        prior="actions",
        learner="pex",
        check=refuse_rnd,
        build=iql_builder(PEXLoss),
        step_means={CHOICE_KEY: "pex_online_share"},
    )
)

__all__ = ["PEX"]
