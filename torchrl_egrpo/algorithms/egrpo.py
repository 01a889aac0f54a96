"""EGR-PO (Huang et al., CoRL 2024) and its two ablations of paper Sec. 5.5.

The offline stage (V and pi_h, paper Sec. 4.1) comes first (``prior="observations"``); online, pi_l acts on
pi_h's subgoals and SAC's actor is guided by Q_g, fitted on r_g = tanh(eta dV) (paper Sec. 4.2, Eqs. 9-11).
The ablations drop one of the two: the subgoals (pi_l on the final goal, r_g against it) or the guidance.
"""

from __future__ import annotations

from torchrl_egrpo.algorithms.common import refuse_rnd, sac_learner
from torchrl_egrpo.algorithms.registry import Algorithm, register

# the goal Q_g is fitted and evaluated on: the behaviour subgoal (paper Sec. 4.2), or the relabelled goal (ablation)
GUIDE_GOALS = ("behavior", "relabelled")


def check_guided(algo, online) -> None:
    refuse_rnd(algo, online)
    if algo.get("guide_goal") not in GUIDE_GOALS:
        raise ValueError(f"algo.guide_goal must be one of {GUIDE_GOALS}, got {algo.get('guide_goal')!r}")


EGRPO = register(
    Algorithm(
        name="egrpo",
        summary="EGR-PO: pi_h's subgoals and the guiding critic Q_g (paper Sec. 4)",
        prior="observations",
        learner="sac",
        goal="subgoal",
        guidance=True,
        check=check_guided,
        build=lambda inputs: sac_learner(inputs, guidance=True),
    )
)
EGRPO_NO_SUBGOAL = register(
    Algorithm(
        name="egrpo_no_subgoal",
        summary="ablation: no subgoals (pi_l and the guidance on the final goal)",
        prior="observations",
        learner="sac",
        goal="final",
        guidance=True,
        check=check_guided,
        build=lambda inputs: sac_learner(inputs, guidance=True),
    )
)
EGRPO_NO_GUIDANCE = register(
    Algorithm(
        name="egrpo_no_guidance",
        summary="ablation: no guiding critic (plain SAC on pi_h's subgoals)",
        prior="observations",
        learner="sac",
        goal="subgoal",
        guidance=False,
        check=refuse_rnd,
        build=sac_learner,
    )
)

__all__ = ["EGRPO", "EGRPO_NO_GUIDANCE", "EGRPO_NO_SUBGOAL", "GUIDE_GOALS"]
