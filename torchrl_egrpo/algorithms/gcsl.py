"""GCSL (Ghosh et al. 2021): the actor fitted by maximum likelihood of its own actions, every sample relabelled
to a state its episode reached later; no critic, no prior data."""

from __future__ import annotations

from torchrl_egrpo.algorithms.common import refuse_rnd
from torchrl_egrpo.algorithms.registry import Algorithm, register
from torchrl_egrpo.learners.gcsl import GCSLLearner

GCSL = register(
    Algorithm(
        name="gcsl",
        summary="goal-conditioned supervised learning (its own relabelled actions)",
        prior="none",
        learner="gcsl",
        check=refuse_rnd,
        build=lambda inputs: GCSLLearner(inputs.actor, lr=inputs.low_level.actor_lr),
    )
)

__all__ = ["GCSL"]
