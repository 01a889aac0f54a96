"""IQL (Kostrikov et al. 2022, "Offline Reinforcement Learning with Implicit Q-Learning"), goal-conditioned.

torchrl's :class:`~torchrl.objectives.IQLLoss` as it is: the expectile value loss on the target
twin critic's minimum, the TD loss of Q towards r + gamma (1 - d) V(s', g), and advantage-weighted
regression of the batch's actions with weights min(exp(beta (min_i Q'_i(s, a, g) - V(s, g))), 100).
What this class adds: CORL's AntMaze settings as its defaults (``algorithms/finetune/iql.py``:
expectile 0.9, beta = 10, MSE), the optimiser groups of :class:`~torchrl_egrpo.learners.online.OnlineLearner`,
a check of the goal's keys, which IQLLoss needs at the root and under ``next`` (its Q loss keeps only
``next``, the actor's inputs and the action), and one implementation of the three terms
(:meth:`GoalIQLLoss.iql_terms`) that evaluates each network once: the target critics' minimum on (s, a) serves
the value's and the actor's terms (IQLLoss evaluates it in each), and for the networks of
:func:`~torchrl_egrpo.modules.low_level.make_low_level_networks` the critics run by :func:`ensemble_forward`
instead of vmap and the actor's log-density comes from its head without building the distribution (other
networks: torchrl's vmap and distribution). Its values are IQLLoss's (``tests/test_reference_losses.py``).
"""

from __future__ import annotations

import torch
from tensordict import TensorDict, TensorDictBase
from tensordict.nn import TensorDictModule, dispatch
from torchrl.objectives import IQLLoss
from torchrl.objectives.value import TD0Estimator

from torchrl_egrpo.modules.ensemble import ensemble_forward, functional_forward, supports_ensemble
from torchrl_egrpo.objectives.ensemble_sac import LeanCalls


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
        **kwargs: IQLLoss's (an MSE critic loss, a mean reduction and TD(0) targets: what :meth:`iql_terms` does).
    """

    _TREE_SETS = ("qvalue_network_params", "target_qvalue_network_params", "actor_network_params",
                  "value_network_params")

    def __init__(self, actor_network, qvalue_network, value_network, *, expectile: float = 0.9,
                 temperature: float = 10.0, **kwargs):
        if not 0 < expectile < 1 or not temperature >= 0:
            raise ValueError(f"IQL needs 0 < expectile < 1 and temperature >= 0, got {expectile} and {temperature}")
        extra = set(qvalue_network.in_keys) - set(actor_network.in_keys) - {"action"}
        if extra:
            raise ValueError(
                f"IQLLoss's Q loss sees only the actor's inputs and the action; Q also reads {sorted(extra)}"
            )
        kwargs.setdefault("loss_function", "l2")
        if kwargs["loss_function"] != "l2" or kwargs.get("reduction", "mean") != "mean":
            raise NotImplementedError(
                f"GoalIQLLoss computes an MSE critic loss with a mean reduction; got loss_function "
                f"{kwargs['loss_function']!r}, reduction {kwargs.get('reduction')!r} (torchrl's IQLLoss has both)"
            )
        super().__init__(actor_network, qvalue_network, value_network, expectile=expectile,
                         temperature=temperature, num_qvalue_nets=2, **kwargs)
        self._lean_actor = self._find_lean_actor()
        self._ensemble = {  # the networks ensemble_forward / functional_forward can evaluate on their parameters
            name: type(net) is TensorDictModule and supports_ensemble(net.module)
            for name, net in (("qvalue", qvalue_network), ("value", value_network))
        }

    @dispatch
    def forward(self, tensordict: TensorDictBase) -> TensorDictBase:
        missing = [k for k in self.value_network.in_keys if ("next", k) not in tensordict.keys(True)]
        if missing:
            raise KeyError(
                f"IQL's value target reads V at the next state: the batch lacks {[('next', k) for k in missing]}"
            )
        if type(self.value_estimator) is not TD0Estimator:
            raise NotImplementedError(f"GoalIQLLoss's Q target is TD(0); got {type(self.value_estimator).__name__}")
        return self.iql_terms(tensordict)

    def _q_heads(self, tensordict: TensorDictBase, params) -> torch.Tensor:
        """Q_i(s, a, g) of both heads on ``params``, ``[2, *batch]``."""
        qnet = self.qvalue_network
        if self._ensemble["qvalue"]:
            return ensemble_forward(qnet.module, self._module_tree(params), *(tensordict.get(k) for k in qnet.in_keys)
                                    ).squeeze(-1)
        td = tensordict.select(*qnet.in_keys, strict=False)
        return self._vmap_qvalue_networkN0(td, params).get(self.tensor_keys.state_action_value).squeeze(-1)

    def _state_value(self, tensordict: TensorDictBase) -> torch.Tensor:
        """V(s, g) on the value network's parameters, ``[*batch]``."""
        vnet = self.value_network
        if self._ensemble["value"]:
            tree = self._module_tree(self.value_network_params)
            return functional_forward(vnet.module, tree, *(tensordict.get(k) for k in vnet.in_keys)).squeeze(-1)
        with self.value_network_params.to_module(vnet):
            return vnet(tensordict.select(*vnet.in_keys, strict=False)).get(self.tensor_keys.value).squeeze(-1)

    def iql_terms(self, tensordict: TensorDictBase) -> TensorDictBase:
        """IQL's three terms and ``entropy`` (minus the batch actions' mean log-density).

        loss_value = E[|tau - 1(u < 0)| u^2], u = min_i Q'_i(s, a, g) - V(s, g) (the expectile regression);
        loss_qvalue = sum_i E[(Q_i(s, a, g) - r - gamma (1 - d) V(s', g))^2];
        loss_actor = -E[min(exp(beta u), 100) log pi(a | s, g)] (advantage-weighted regression, u detached).
        """
        with torch.no_grad():
            q_target = self._q_heads(tensordict, self.target_qvalue_network_params).min(0)[0]
            next_value = self._state_value(tensordict.get("next")).unsqueeze(-1)
            y = self.value_estimator.value_estimate(tensordict, next_value=next_value).squeeze(-1)
        v = self._state_value(tensordict)
        diff = q_target - v
        loss_value = (torch.where(diff > 0, self.expectile, 1 - self.expectile) * diff.pow(2)).mean()
        action, advantage = self.regression_targets(tensordict, q_target, v.detach())
        log_prob = self.actor_log_prob(tensordict, action)
        weights = torch.exp(advantage * self.temperature).clamp_max(100.0)
        loss_actor = -(weights * log_prob).mean()
        q = self._q_heads(tensordict, self.qvalue_network_params)
        loss_qvalue = (q - y).pow(2).sum(0).mean()
        return TensorDict({"loss_actor": loss_actor, "loss_qvalue": loss_qvalue, "loss_value": loss_value,
                           "entropy": -log_prob.detach().mean()}, batch_size=[])

    def regression_targets(self, tensordict: TensorDictBase, q_target: torch.Tensor, v: torch.Tensor):
        """(the actions the actor regresses onto, their advantages): the batch's actions and
        min_i Q'_i(s, a, g) - V(s, g). A subclass may regress onto other actions (PEX's policy set's)."""
        return tensordict.get(self.tensor_keys.action), q_target - v

    def param_groups(self, actor_lr: float, critic_lr: float) -> list[dict]:
        """Adam groups: the actor at ``actor_lr``, the twin critics and V at ``critic_lr``."""
        critics = list(self.qvalue_network_params.flatten_keys().values())
        critics += list(self.value_network_params.flatten_keys().values())
        return [
            {"params": list(self.actor_network_params.flatten_keys().values()), "lr": actor_lr},
            {"params": critics, "lr": critic_lr},
        ]


__all__ = ["GoalIQLLoss"]
