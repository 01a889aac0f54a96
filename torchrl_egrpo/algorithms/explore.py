"""ExPLORe (Li et al. 2023): the dataset's transitions *with their actions*, labelled with optimistic rewards
(the task reward plus an RND bonus of (s, a), RND trained on online rows only) and mixed into every online
batch (``algo.prior_ratio`` of it, RLPD-style symmetric sampling); SAC on the final goal."""

from __future__ import annotations

from torchrl_egrpo.algorithms.common import check_rnd, sac_learner
from torchrl_egrpo.algorithms.registry import Algorithm, register

EXPLORE = register(
    Algorithm(
        name="explore",
        summary="ExPLORe: the dataset's transitions with actions, optimistic RND rewards",
        prior="transitions",
        learner="sac",
        check=check_rnd,
        build=sac_learner,
    )
)

__all__ = ["EXPLORE"]
