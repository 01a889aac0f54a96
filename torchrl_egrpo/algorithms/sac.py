"""SAC on the task's final goal with a sparse reward, no prior data: plain (the paper's "Online" baseline),
with hindsight relabelling (HER, Andrychowicz et al. 2017) and with an RND novelty bonus (Burda et al. 2019).
The three differ in their yaml only (hindsight.her_ratio, algo.rnd_coef); the SAC settings are EGR-PO's low
level, so a comparison isolates the method."""

from __future__ import annotations

from torchrl_egrpo.algorithms.common import check_rnd, sac_learner
from torchrl_egrpo.algorithms.registry import Algorithm, register

SAC = register(
    Algorithm(
        name="sac",
        summary="SAC on the final goal (the paper's Online)",
        prior="none",
        learner="sac",
        check=check_rnd,
        build=sac_learner,
    )
)
SAC_HER = register(
    Algorithm(
        name="sac_her",
        summary="SAC + hindsight relabelling (HER)",
        prior="none",
        learner="sac",
        check=check_rnd,
        build=sac_learner,
    )
)
SAC_RND = register(
    Algorithm(
        name="sac_rnd",
        summary="SAC + an RND novelty bonus",
        prior="none",
        learner="sac",
        check=check_rnd,
        build=sac_learner,
    )
)

__all__ = ["SAC", "SAC_HER", "SAC_RND"]
