"""IQL (Kostrikov et al. 2022, "Offline Reinforcement Learning with Implicit Q-Learning"), goal-conditioned.

torchrl's :class:`~torchrl.objectives.IQLLoss` as it is: the expectile value loss on the target
twin critic's minimum, the TD loss of Q towards r + gamma (1 - d) V(s', g), and advantage-weighted
regression of the batch's actions with weights min(exp(beta (min_i Q'_i(s, a, g) - V(s, g))), 100).
What this class adds: CORL's AntMaze settings as its defaults (``algorithms/finetune/iql.py``:
expectile 0.9, beta = 10, MSE), the optimiser groups of :class:`~torchrl_egrpo.learners.online.OnlineLearner`,
a check of the goal's keys, which IQLLoss needs at the root and under ``next`` (its Q loss keeps only
``next``, the actor's inputs and the action), and, for the networks of
:func:`~torchrl_egrpo.modules.low_level.make_low_level_networks`, a leaner evaluation of the same terms
(:meth:`GoalIQLLoss.lean_losses`): the target critics' minimum on (s, a) computed once for the value's and the
actor's terms (IQLLoss evaluates it in each), the critics by :func:`ensemble_forward` instead of vmap, and the
actor's log-density from its head without building the distribution. Same values (the tests compare both).
"""

from __future__ import annotations

import torch
from tensordict import TensorDict, TensorDictBase
from tensordict.nn import TensorDictModule, dispatch
from torchrl.objectives import IQLLoss
from torchrl.objectives.value import TD0Estimator

from torchrl_egrpo.modules.ensemble import ensemble_forward, functional_forward, supports_ensemble
from torchrl_egrpo.objectives.ensemble_sac import LeanCalls, tanh_normal_log_prob


class GoalIQLLoss(LeanCalls, IQLLoss):
    """torchrl's IQLLoss on pi_l(a | s, g), twin Q(s, a, g) and V(s, g).

    Args:
        actor_network: a probabilistic actor (it scores the batch's actions).
        qvalue_network: Q(s, a, g); its inputs other than the action must be the actor's.
        value_network: V(s, g), writing ``state_value``.

    Keyword Args:
        expectile: tau of the value's expectile loss (CORL AntMaze: 0.9).
        temperature: beta, the inverse temperature of the actor's weights (CORL AntMaze: 10). 0 makes every
            weight 1: the actor's loss is then behaviour cloning's, -log pi(a | s, g) (``algo=bc``).
        lean: use :meth:`lean_losses` when the networks allow it (``False``: IQLLoss's own ``forward``).
        **kwargs: IQLLoss's.
    """

    _TREE_SETS = ("qvalue_network_params", "target_qvalue_network_params", "actor_network_params",
                  "value_network_params")

    def __init__(self, actor_network, qvalue_network, value_network, *, expectile: float = 0.9,
                 temperature: float = 10.0, lean: bool = True, **kwargs):
        if not 0 < expectile < 1 or not temperature >= 0:
            raise ValueError(f"IQL needs 0 < expectile < 1 and temperature >= 0, got {expectile} and {temperature}")
        extra = set(qvalue_network.in_keys) - set(actor_network.in_keys) - {"action"}
        if extra:
            raise ValueError(
                f"IQLLoss's Q loss sees only the actor's inputs and the action; Q also reads {sorted(extra)}"
            )
        kwargs.setdefault("loss_function", "l2")
        super().__init__(actor_network, qvalue_network, value_network, expectile=expectile,
                         temperature=temperature, num_qvalue_nets=2, **kwargs)
        self._lean_actor = self._find_lean_actor()
        nets_ok = all(
            type(n) is TensorDictModule and supports_ensemble(n.module) for n in (qvalue_network, value_network)
        )
        self.lean = bool(lean) and nets_ok and self._lean_actor is not None

    @dispatch
    def forward(self, tensordict: TensorDictBase) -> TensorDictBase:
        missing = [k for k in self.value_network.in_keys if ("next", k) not in tensordict.keys(True)]
        if missing:
            raise KeyError(
                f"IQL's value target reads V at the next state: the batch lacks {[('next', k) for k in missing]}"
            )
        estimator = self.value_estimator
        if self.lean and self.loss_function == "l2" and self.reduction == "mean" and type(estimator) is TD0Estimator:
            return self.lean_losses(tensordict)
        return super().forward(tensordict)

    def lean_losses(self, tensordict: TensorDictBase) -> TensorDictBase:
        """IQLLoss's three terms and ``entropy`` (minus the batch actions' mean log-density), as it computes them."""
        qnet, vnet, action_key = self.qvalue_network, self.value_network, self.tensor_keys.action
        action = tensordict.get(action_key)

        def q_inputs(td):
            return [action if k == action_key else td.get(k) for k in qnet.in_keys]

        def value(td, params):
            return functional_forward(vnet.module, params, *(td.get(k) for k in vnet.in_keys)).squeeze(-1)

        v_tree = self._module_tree(self.value_network_params)
        with torch.no_grad():
            target_tree = self._module_tree(self.target_qvalue_network_params)
            q_target = ensemble_forward(qnet.module, target_tree, *q_inputs(tensordict)).squeeze(-1).min(0)[0]
            next_value = value(tensordict.get("next"), v_tree).unsqueeze(-1)
            y = self.value_estimator.value_estimate(tensordict, next_value=next_value).squeeze(-1)
        v = value(tensordict, v_tree)
        diff = q_target - v
        loss_value = (torch.where(diff > 0, self.expectile, 1 - self.expectile) * diff.pow(2)).mean()
        loc, scale, low, high = self._lean_head(tensordict)
        log_prob = tanh_normal_log_prob(action, loc, scale, low, high)
        weights = torch.exp((q_target - v.detach()) * self.temperature).clamp_max(100.0)
        loss_actor = -(weights * log_prob).mean()
        q = ensemble_forward(qnet.module, self._module_tree(self.qvalue_network_params), *q_inputs(tensordict))
        loss_qvalue = (q.squeeze(-1) - y).pow(2).sum(0).mean()
        return TensorDict({"loss_actor": loss_actor, "loss_qvalue": loss_qvalue, "loss_value": loss_value,
                           "entropy": -log_prob.detach().mean()}, batch_size=[])

    def param_groups(self, actor_lr: float, critic_lr: float) -> list[dict]:
        """Adam groups: the actor at ``actor_lr``, the twin critics and V at ``critic_lr``."""
        critics = list(self.qvalue_network_params.flatten_keys().values())
        critics += list(self.value_network_params.flatten_keys().values())
        return [
            {"params": list(self.actor_network_params.flatten_keys().values()), "lr": actor_lr},
            {"params": critics, "lr": critic_lr},
        ]


__all__ = ["GoalIQLLoss"]
