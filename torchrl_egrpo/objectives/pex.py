"""PEX (Zhang et al. 2023, "Policy Expansion for Bridging Offline-to-Online Reinforcement Learning").

Offline, PEX is IQL (:class:`~torchrl_egrpo.objectives.iql.GoalIQLLoss`). Online, the trained policy is
frozen as pi_off and a new policy pi_on joins it: the policy set {pi_off, pi_on}. Each step, both propose an
action, a_1 = the mode of pi_off(. | s, g) and a_2 ~ pi_on(. | s, g), and one is taken with probabilities
softmax(alpha [Q(s, a_1, g), Q(s, a_2, g)]) (Q the twin minimum of the online critics, inverse temperature
alpha = 10). An evaluation is epsilon-greedy at 0.1 twice over, as PEX's own code: pi_on's mode except on a
random tenth of the rows (its sample there), and the better-valued action except on a random tenth (the
softmax's draw there). The critics and V go on from the offline phase with IQL's losses on the batch's
actions; pi_on alone trains, by IQL's advantage-weighted regression onto the policy set's own action
a ~ {pi_off, pi_on}(s, g), weighted by exp(beta (min_i Q'_i(s, a, g) - V(s, g))): where pi_off's action is the
better one, pi_on distils it. Settings as PEX's code (``inv_temperature`` 10, IQL's AntMaze settings; its
5000 env steps before the first online update are ``online.update_after`` in ``algo/pex.yaml``).
"""

from __future__ import annotations

import copy

import torch
from tensordict import TensorDictBase
from tensordict.nn import TensorDictModuleBase
from torch import nn
from torchrl.envs.utils import ExplorationType, exploration_type, set_exploration_type

from torchrl_egrpo.objectives.iql import GoalIQLLoss

# the key that says which policy acted (0: pi_off, 1: pi_on); the online loop and the evaluations log its mean
CHOICE_KEY = "pex_choice"


class PolicyExpansion(TensorDictModuleBase):
    """The policy set {pi_off, pi_on}, choosing between their actions by their value (see the module docstring).

    Holds the frozen pi_off, the learning pi_on and the critic's parameters (the loss's own), so a copy of it
    (an evaluation worker's) acts as the original does, and its weights update as one module's.
    """

    def __init__(self, offline_actor, online_actor, qvalue_network, qvalue_params, inv_temperature: float,
                 generator: torch.Generator | None = None, eval_epsilon: float = 0.1):
        super().__init__()
        if not 0 <= eval_epsilon <= 1:
            raise ValueError(f"PEX's evaluation epsilon must be in [0, 1], got {eval_epsilon}")
        self.eval_epsilon = float(eval_epsilon)
        self.offline_actor, self.online_actor = offline_actor, online_actor
        self.qvalue_params = qvalue_params  # [E, ...]: the loss's critics, shared
        self.__dict__["qvalue_network"] = qvalue_network  # stateless: called with qvalue_params
        self.inv_temperature = float(inv_temperature)
        self.generator = generator
        self.in_keys = sorted(set(offline_actor.in_keys) | set(online_actor.in_keys), key=str)
        self.out_keys = ["action", CHOICE_KEY]

    def min_q(self, tensordict: TensorDictBase, action: torch.Tensor) -> torch.Tensor:
        values = []
        td = tensordict.select(*self.qvalue_network.in_keys, strict=False)
        td.set("action", action)
        for i in range(self.qvalue_params.shape[0]):
            with self.qvalue_params[i].to_module(self.qvalue_network):
                values.append(self.qvalue_network(td.copy()).get("state_action_value"))
        return torch.stack(values).min(0)[0].squeeze(-1)

    def choice_probs(self, tensordict: TensorDictBase, a_off: torch.Tensor, a_on: torch.Tensor) -> torch.Tensor:
        """[P(a_off), P(a_on)] = softmax(alpha [Q(s, a_off, g), Q(s, a_on, g)]), Q the twin minimum: ``[*batch, 2]``."""
        q = torch.stack([self.min_q(tensordict, a_off), self.min_q(tensordict, a_on)], -1)
        return (self.inv_temperature * q).softmax(-1)

    def _random(self, like: torch.Tensor) -> torch.Tensor:
        """Uniform draws, one per row of ``like`` (an action batch)."""
        return torch.rand(like.shape[:-1], generator=self.generator, device=like.device)

    def _actions(self, actor, tensordict: TensorDictBase, kind: ExplorationType) -> torch.Tensor:
        with set_exploration_type(kind):
            return actor(tensordict.copy()).get("action")

    @torch.no_grad()
    def forward(self, tensordict: TensorDictBase) -> TensorDictBase:
        evaluating = exploration_type() in (ExplorationType.DETERMINISTIC, ExplorationType.MODE)
        a_off = self._actions(self.offline_actor, tensordict, ExplorationType.DETERMINISTIC)  # pi_off: its mode
        a_on = self._actions(self.online_actor, tensordict, ExplorationType.RANDOM)
        batch = a_on.shape[:-1]
        if evaluating:  # pi_on's mode, but its sample on a random eval_epsilon of the rows
            mode = self._actions(self.online_actor, tensordict, ExplorationType.DETERMINISTIC)
            a_on = torch.where((self._random(a_on) < self.eval_epsilon).unsqueeze(-1), a_on, mode)
        probs = self.choice_probs(tensordict, a_off, a_on)
        choice = torch.multinomial(probs.reshape(-1, 2), 1, generator=self.generator).reshape(batch)
        if evaluating:  # the better-valued action, but the softmax's draw on a random eval_epsilon of the rows
            choice = torch.where(self._random(a_on) < self.eval_epsilon, choice, probs.argmax(-1))
        tensordict.set("action", torch.where((choice == 1).unsqueeze(-1), a_on, a_off))
        tensordict.set(CHOICE_KEY, choice.unsqueeze(-1))
        return tensordict


class PEXLoss(GoalIQLLoss):
    """IQL offline; after :meth:`start_online` (the expansion), IQL online with the trained actor frozen as pi_off and the
    loss's actor (pi_on) trained afresh. ``acting_policy`` is what collects and is evaluated: the actor
    before the expansion, the :class:`PolicyExpansion` after it."""

    def __init__(self, actor_network, qvalue_network, value_network, *, inv_temperature: float = 10.0,
                 eval_epsilon: float = 0.1, **kwargs):
        if not inv_temperature > 0:
            raise ValueError(f"PEX's inverse temperature must be > 0, got {inv_temperature}")
        if not 0 <= eval_epsilon <= 1:
            raise ValueError(f"PEX's evaluation epsilon must be in [0, 1], got {eval_epsilon}")
        super().__init__(actor_network, qvalue_network, value_network, **kwargs)
        self.offline_actor = copy.deepcopy(actor_network).requires_grad_(False)
        self.inv_temperature, self.eval_epsilon = float(inv_temperature), float(eval_epsilon)
        self.register_buffer("expanded", torch.zeros((), dtype=torch.bool))
        self.__dict__["_policy"] = None  # built on demand, not a submodule: the state dict holds what it is made of

    @property
    def acting_policy(self):
        if not bool(self.expanded):
            return self.actor_network
        if self._policy is None:
            qnet = self.__dict__.get("qvalue_network", getattr(self, "qvalue_network", None))
            self.__dict__["_policy"] = PolicyExpansion(self.offline_actor, self.actor_network, qnet,
                                                       self.qvalue_network_params, self.inv_temperature,
                                                       eval_epsilon=self.eval_epsilon)
        return self._policy

    def regression_targets(self, tensordict: TensorDictBase, q_target: torch.Tensor, v: torch.Tensor):
        """Before the expansion, IQL's (the batch's actions). After it, the policy set's own action at each
        row's (s, g), drawn as when collecting, and its advantage min_i Q'_i(s, a, g) - V(s, g) (PEX's
        ``policy_update``: the target critics score it, the online ones chose it)."""
        if not bool(self.expanded):
            return super().regression_targets(tensordict, q_target, v)
        with torch.no_grad(), set_exploration_type(ExplorationType.RANDOM):
            td = tensordict.select(*self.acting_policy.in_keys, strict=False).copy()
            action = self.acting_policy(td).get("action")
            td.set(self.tensor_keys.action, action)
            q = self._q_heads(td, self.target_qvalue_network_params).min(0)[0]
        return action, q - v

    # Before the expansion PEX is IQL, and its state is IQL's: pi_off (a placeholder until then) and the flag
    # are left out of the state dict, so that PEX and IQL runs share one offline phase's checkpoint.
    _EXPANSION = ("offline_actor.", "expanded")

    def state_dict(self, *args, destination=None, prefix: str = "", keep_vars: bool = False):
        if args:  # torch's deprecated positional form: (destination, prefix, keep_vars)
            destination, prefix, keep_vars = (list(args) + [destination, prefix, keep_vars][len(args) :])[:3]
        state = super().state_dict(destination=destination, prefix=prefix, keep_vars=keep_vars)
        if not bool(self.expanded):
            own = tuple(prefix + name for name in self._EXPANSION)
            for key in [k for k in state if k.startswith(own)]:
                del state[key]
        return state

    def _load_from_state_dict(self, state_dict, prefix, *args, **kwargs):
        # torch's per-module load step (so a parent module's load_state_dict gets here too): an IQL state, or
        # PEX's own before its expansion, has no pi_off and no flag: they are filled in as not expanded yet
        if not any(k.startswith(tuple(prefix + name for name in self._EXPANSION)) for k in state_dict):
            for key, value in self.offline_actor.state_dict().items():
                state_dict[f"{prefix}offline_actor.{key}"] = value
            state_dict[prefix + "expanded"] = torch.zeros((), dtype=torch.bool)
        super()._load_from_state_dict(state_dict, prefix, *args, **kwargs)

    @torch.no_grad()
    def start_online(self, total_updates: int = 0) -> list[nn.Parameter]:
        """Freeze the trained actor as pi_off and start pi_on afresh; returns pi_on's parameters (whose
        optimiser state the learner resets). Once: an expanded loss (a resumed online run) is left as it is."""
        if bool(self.expanded):
            return []
        self.offline_actor.load_state_dict(self.actor_network.state_dict())
        for module in self.actor_network.modules():
            if module is not self.actor_network and hasattr(module, "reset_parameters"):
                module.reset_parameters()
        self.expanded.fill_(True)
        self.__dict__["_policy"] = None
        return list(self.actor_network.parameters())


__all__ = ["CHOICE_KEY", "PEXLoss", "PolicyExpansion"]
