"""PEX (Zhang et al. 2023, "Policy Expansion for Bridging Offline-to-Online Reinforcement Learning").

Offline, PEX is IQL (:class:`~torchrl_egrpo.objectives.iql.GoalIQLLoss`). Online, the trained policy is
frozen as pi_off and a new policy pi_on joins it: the policy set {pi_off, pi_on}. Each step, both propose an
action, a_1 ~ pi_off(. | s, g) and a_2 ~ pi_on(. | s, g), and one is taken with probabilities
softmax(alpha [Q(s, a_1, g), Q(s, a_2, g)]) (Q the twin minimum, inverse temperature alpha = 10); an
evaluation takes both policies' modes and the better-valued one. The critics and V go on from the offline
phase with IQL's losses, and IQL's advantage-weighted regression trains pi_on alone. Settings as PEX's own
code (``inv_temperature`` 10, IQL's AntMaze settings).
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
                 generator: torch.Generator | None = None):
        super().__init__()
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

    @torch.no_grad()
    def forward(self, tensordict: TensorDictBase) -> TensorDictBase:
        deterministic = exploration_type() in (ExplorationType.DETERMINISTIC, ExplorationType.MODE)
        with set_exploration_type(ExplorationType.DETERMINISTIC if deterministic else ExplorationType.RANDOM):
            a_off = self.offline_actor(tensordict.copy()).get("action")
            a_on = self.online_actor(tensordict.copy()).get("action")
        probs = self.choice_probs(tensordict, a_off, a_on)
        if deterministic:
            choice = probs.argmax(-1)
        else:
            choice = torch.multinomial(probs.reshape(-1, 2), 1, generator=self.generator).reshape(probs.shape[:-1])
        tensordict.set("action", torch.where((choice == 1).unsqueeze(-1), a_on, a_off))
        tensordict.set(CHOICE_KEY, choice.unsqueeze(-1))
        return tensordict


class PEXLoss(GoalIQLLoss):
    """IQL offline; after :meth:`start_online` (the expansion), IQL online with the trained actor frozen as pi_off and the
    loss's actor (pi_on) trained afresh. ``acting_policy`` is what collects and is evaluated: the actor
    before the expansion, the :class:`PolicyExpansion` after it."""

    def __init__(self, actor_network, qvalue_network, value_network, *, inv_temperature: float = 10.0, **kwargs):
        if not inv_temperature > 0:
            raise ValueError(f"PEX's inverse temperature must be > 0, got {inv_temperature}")
        super().__init__(actor_network, qvalue_network, value_network, **kwargs)
        self.offline_actor = copy.deepcopy(actor_network).requires_grad_(False)
        self.inv_temperature = float(inv_temperature)
        self.register_buffer("expanded", torch.zeros((), dtype=torch.bool))
        self.__dict__["_policy"] = None  # built on demand, not a submodule: the state dict holds what it is made of

    @property
    def acting_policy(self):
        if not bool(self.expanded):
            return self.actor_network
        if self._policy is None:
            qnet = self.__dict__.get("qvalue_network", getattr(self, "qvalue_network", None))
            self.__dict__["_policy"] = PolicyExpansion(self.offline_actor, self.actor_network, qnet,
                                                       self.qvalue_network_params, self.inv_temperature)
        return self._policy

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
