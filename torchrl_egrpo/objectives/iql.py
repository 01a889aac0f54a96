"""IQL (Kostrikov et al. 2022, "Offline Reinforcement Learning with Implicit Q-Learning"), goal-conditioned.

torchrl's :class:`~torchrl.objectives.IQLLoss` as it is: the expectile value loss on the target
twin critic's minimum, the TD loss of Q towards r + gamma (1 - d) V(s', g), and advantage-weighted
regression of the batch's actions with weights min(exp(beta (min_i Q'_i(s, a, g) - V(s, g))), 100).
What this class adds: CORL's AntMaze settings as its defaults (``algorithms/finetune/iql.py``:
expectile 0.9, beta = 10, MSE), the optimiser groups of :class:`~torchrl_egrpo.learners.online.OnlineLearner`,
and a check of the goal's keys, which IQLLoss needs at the root and under ``next`` (its Q loss keeps only
``next``, the actor's inputs and the action).
"""

from __future__ import annotations

from tensordict import TensorDictBase
from tensordict.nn import dispatch
from torchrl.objectives import IQLLoss


class GoalIQLLoss(IQLLoss):
    """torchrl's IQLLoss on pi_l(a | s, g), twin Q(s, a, g) and V(s, g).

    Args:
        actor_network: a probabilistic actor (it scores the batch's actions).
        qvalue_network: Q(s, a, g); its inputs other than the action must be the actor's.
        value_network: V(s, g), writing ``state_value``.

    Keyword Args:
        expectile: tau of the value's expectile loss (CORL AntMaze: 0.9).
        temperature: beta, the inverse temperature of the actor's weights (CORL AntMaze: 10).
        **kwargs: IQLLoss's.
    """

    def __init__(self, actor_network, qvalue_network, value_network, *, expectile: float = 0.9,
                 temperature: float = 10.0, **kwargs):  # fmt: skip
        if not 0 < expectile < 1 or not temperature > 0:
            raise ValueError(f"IQL needs 0 < expectile < 1 and temperature > 0, got {expectile} and {temperature}")
        extra = set(qvalue_network.in_keys) - set(actor_network.in_keys) - {"action"}
        if extra:
            raise ValueError(
                f"IQLLoss's Q loss sees only the actor's inputs and the action; Q also reads {sorted(extra)}"
            )
        kwargs.setdefault("loss_function", "l2")
        super().__init__(actor_network, qvalue_network, value_network, expectile=expectile,
                         temperature=temperature, num_qvalue_nets=2, **kwargs)  # fmt: skip

    @dispatch
    def forward(self, tensordict: TensorDictBase) -> TensorDictBase:
        missing = [k for k in self.value_network.in_keys if ("next", k) not in tensordict.keys(True)]
        if missing:
            raise KeyError(
                f"IQL's value target reads V at the next state: the batch lacks {[('next', k) for k in missing]}"
            )
        return super().forward(tensordict)

    def param_groups(self, actor_lr: float, critic_lr: float) -> list[dict]:
        """Adam groups: the actor at ``actor_lr``, the twin critics and V at ``critic_lr``."""
        critics = list(self.qvalue_network_params.flatten_keys().values())
        critics += list(self.value_network_params.flatten_keys().values())
        return [
            {"params": list(self.actor_network_params.flatten_keys().values()), "lr": actor_lr},
            {"params": critics, "lr": critic_lr},
        ]


__all__ = ["GoalIQLLoss"]
