"""IQL (Kostrikov et al. 2022), offline to online, and goal-conditioned behaviour cloning as IQL at beta = 0.

Both train :class:`~torchrl_egrpo.objectives.iql.GoalIQLLoss` on the dataset's transitions *with their
actions* first (the offline phase), then go on with the same loss online. BC is IQL's loss with every
advantage weight exp(0 * A) = 1, so the two share every other part and differ in the weights alone.
"""

from __future__ import annotations

from torchrl_egrpo.algorithms.common import refuse_rnd, settings
from torchrl_egrpo.algorithms.registry import Algorithm, LearnerInputs, register
from torchrl_egrpo.learners.online import offline_rl_learner
from torchrl_egrpo.modules.low_level import make_state_value_network
from torchrl_egrpo.objectives.iql import GoalIQLLoss


def state_value(inputs: LearnerInputs):
    """V(s, g), IQL's state value, on the low-level networks' sizes and normalisers."""
    return make_state_value_network(
        inputs.obs_dim,
        inputs.goal_dim,
        inputs.low_level,
        obs_normalizer=inputs.obs_normalizer,
        goal_normalizer=inputs.goal_normalizer,
        device=inputs.device,
    )


def iql_builder(loss_cls=GoalIQLLoss):
    """The builder of a learner on IQL's loss or one built on it (PEX's): pi_l, the twin critics and V(s, g)."""

    def build(inputs: LearnerInputs):
        value = state_value(inputs)
        return offline_rl_learner(loss_cls(inputs.actor, inputs.qvalue, value, **settings(inputs)), inputs.low_level)

    return build


build_iql = iql_builder()


IQL = register(
    Algorithm(
        name="iql",
        summary="IQL, offline then online on the dataset's actions",
        prior="actions",
        learner="iql",
        check=refuse_rnd,
        build=build_iql,
    )
)
BC = register(
    Algorithm(
        name="bc",
        summary="goal-conditioned BC on the dataset's actions (IQL at beta 0)",
        prior="actions",
        learner="iql",
        check=refuse_rnd,
        build=build_iql,
    )
)

__all__ = ["BC", "IQL", "build_iql", "iql_builder", "state_value"]
