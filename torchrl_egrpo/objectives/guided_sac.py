"""SAC with EGR-PO's guiding critic (paper Sec. 4.2: the Q_g loss and the low-level policy objective).

The low-level policy pi_l(a | s, g) is SAC on the hindsight-relabelled
subgoal task, plus a guiding critic Q_g that regresses the exploration
reward r_g (one-step, no TD: r_g already looks ahead through V):

    L_Q   = SAC's twin-critic TD loss on the hindsight reward, goal g
    L_Qg  = || Q_g(s, a, g_b) - r_g ||^2
    L_pi  = alpha * log pi(a|s, g) - min_i Q_i(s, a, g) - c * Q_g(s, a_b, g_b),
            a ~ pi(.|s, g),  a_b = the mean action of pi(.|s, g_b)

Two goals, because hindsight relabelling rewrites one of them: g is the
batch's goal, relabelled to an achieved goal in most rows, on which the
hindsight reward and Q are defined; g_b is the *behaviour* subgoal, the one
pi_h proposed when the step was collected, against which r_g was computed.
Q_g is only meaningful on g_b, so its loss and the guide term both use it,
as the official code does (its actor term is
``g_critic(sub_obs, actor(sub_obs, deterministic=True))``).

c = max(c_min, 1 - update / c_decay) (official code: c_min = 0.3,
c_decay = 1e5) or a constant c (the paper's beta).
"""

from __future__ import annotations

from dataclasses import dataclass

import torch
from tensordict import TensorDictBase, TensorDictParams
from tensordict.nn import ProbabilisticTensorDictSequential, TensorDictModule, dispatch
from tensordict.utils import NestedKey
from torchrl.envs.utils import ExplorationType, set_exploration_type
from torchrl.objectives import SACLoss
from torchrl.objectives.utils import _cache_values

from torchrl_egrpo.modules.ensemble import functional_forward, supports_ensemble
from torchrl_egrpo.objectives.ensemble_sac import EnsembleSACLoss
from torchrl_egrpo.objectives.value import require


def guide_coefficient(update: int, *, c_min: float = 0.3, c_decay: float = 1e5, constant: float | None = None) -> float:
    """c at ``update``: ``max(c_min, 1 - update / c_decay)``, or ``constant`` when given."""
    if constant is not None:
        return float(constant)
    return max(float(c_min), 1.0 - float(update) / float(c_decay))


class GuidedSACLoss(EnsembleSACLoss):
    """torchrl's :class:`~torchrl.objectives.SACLoss` (v2, no value net) plus the guiding critic Q_g.

    The critic loss, target computation, entropy term and twin-critic
    plumbing are SACLoss's own. Only the actor loss is rewritten: it adds
    ``c * Q_g(s, a_b, g_b)``, with a_b the actor's mean action for the
    behaviour subgoal g_b (one more actor forward; see the module docstring
    for why there are two goals). Q_g's parameters enter the actor loss
    detached, as Q's do, so the actor loss sends no gradient into either critic.

    Args:
        actor_network: a probabilistic actor reading (observation, goal), the goal
            under ``tensor_keys.goal`` (``"subgoal"``).
        qvalue_network: Q(s, a, g) -> ``state_action_value`` (copied into
            ``num_qvalue_nets`` heads with target copies).
        guide_network: Q_g(s, a, g_b) -> ``guide_value``, reading the behaviour
            subgoal (``tensor_keys.behavior_goal``, ``"behavior_subgoal"``), not
            the relabelled goal.

    Keyword Args:
        guide_coef_min, guide_decay: the schedule c = max(c_min, 1 - n / c_decay).
        guide_coef: a constant c instead (the paper's form); 0 disables guidance.
        alpha_init, fixed_alpha: SAC temperature (official: 0.04, fixed).
        loss_function: critic regression loss (``"l2"``, as the official code).
        ensemble_critics: evaluate the twin critics from their stacked parameters
            (:class:`EnsembleSACLoss`) when the critic network allows it; else vmap.
        Other keyword arguments go to :class:`SACLoss`.

    The schedule advances with :meth:`step_schedule` (once per update); its
    counter is a buffer, so it is checkpointed with the loss.

    Example:
        >>> loss = GuidedSACLoss(actor, qnet, guide_net)
        >>> out = loss(batch)   # loss_actor, loss_qvalue, loss_guide, guide_coef, ...
        >>> (out["loss_actor"] + out["loss_qvalue"] + out["loss_guide"]).backward()
        >>> loss.step_schedule()
    """

    @dataclass
    class _AcceptedKeys(SACLoss._AcceptedKeys):
        """SACLoss's keys plus the two goals, Q_g's output and r_g.

        Attributes:
            goal: the goal the actor and Q read (relabelled by hindsight).
            behavior_goal: the subgoal in force when the step was collected (Q_g's goal).
            guide_value: Q_g's output.
            guide_reward: r_g, read from ``next``.
        """

        goal: NestedKey = "subgoal"
        behavior_goal: NestedKey = "behavior_subgoal"
        guide_value: NestedKey = "guide_value"
        guide_reward: NestedKey = "guide_reward"

    default_keys = _AcceptedKeys
    tensor_keys: _AcceptedKeys
    guide_network: TensorDictModule
    guide_network_params: TensorDictParams
    target_guide_network_params: TensorDictParams

    def __init__(
        self,
        actor_network: ProbabilisticTensorDictSequential,
        qvalue_network: TensorDictModule,
        guide_network: TensorDictModule,
        *,
        guide_coef_min: float = 0.3,
        guide_decay: float = 1e5,
        guide_coef: float | None = None,
        alpha_init: float = 0.04,
        fixed_alpha: bool = True,
        loss_function: str = "l2",
        ensemble_critics: bool = True,
        **kwargs,
    ):
        if not 0 <= guide_coef_min <= 1:
            raise ValueError(f"guide_coef_min must be in [0, 1], got {guide_coef_min}")
        if not guide_decay > 0:
            raise ValueError(f"guide_decay must be > 0, got {guide_decay}")
        super().__init__(
            actor_network,
            qvalue_network,
            alpha_init=alpha_init,
            fixed_alpha=fixed_alpha,
            loss_function=loss_function,
            ensemble_critics=ensemble_critics,
            **kwargs,
        )
        self.convert_to_functional(guide_network, "guide_network", compare_against=list(actor_network.parameters()))
        self._guide_functional = type(guide_network) is TensorDictModule and supports_ensemble(guide_network.module)
        self.guide_coef_min, self.guide_decay, self.guide_coef_constant = guide_coef_min, guide_decay, guide_coef
        self.register_buffer("num_updates", torch.zeros((), dtype=torch.long))
        self._set_in_keys()
        self._check_goal_keys()

    def _check_goal_keys(self) -> None:
        """The actor must read ``goal`` and Q_g ``behavior_goal``, not the relabelled goal."""
        keys = self.tensor_keys
        if keys.goal not in self.actor_network.in_keys:
            raise ValueError(
                f"the actor reads {self.actor_network.in_keys}, not the goal key {keys.goal!r}: "
                "set_keys(goal=...) to the key it reads"
            )
        guide_in = list(self.guide_network.in_keys)
        if keys.behavior_goal not in guide_in or (keys.goal != keys.behavior_goal and keys.goal in guide_in):
            raise ValueError(
                f"the guiding critic reads {guide_in}: it must read the behaviour subgoal {keys.behavior_goal!r} "
                f"(the goal r_g was computed against), not the relabelled goal {keys.goal!r}; build it with "
                "make_low_level_networks or set_keys(behavior_goal=...)"
            )

    def set_keys(self, **kwargs) -> None:
        super().set_keys(**kwargs)
        if hasattr(self, "guide_network_params"):  # SACLoss.__init__ sets keys before Q_g is registered
            self._check_goal_keys()

    # ------------------------------------------------------------- schedule
    @property
    def guide_coef(self) -> float:
        return guide_coefficient(
            int(self.num_updates),
            c_min=self.guide_coef_min,
            c_decay=self.guide_decay,
            constant=self.guide_coef_constant,
        )

    def step_schedule(self) -> None:
        self.num_updates += 1

    # ----------------------------------------------------------------- keys
    def _set_in_keys(self):
        super()._set_in_keys()
        if hasattr(self, "guide_network_params"):
            keys = set(self._in_keys) | set(self.guide_network.in_keys) | {("next", self.tensor_keys.guide_reward)}
            self._in_keys = list(keys)
        # else: called from SACLoss.__init__, before Q_g is registered; __init__ calls it again

    @property
    def out_keys(self):
        return [*super().out_keys, "loss_guide", "guide_coef"]

    @out_keys.setter
    def out_keys(self, values):
        self._out_keys = values

    # --------------------------------------------------------------- losses
    @property
    @_cache_values
    def _cached_detached_guide_params(self):
        return self.guide_network_params.detach()

    def _guide_value(self, tensordict: TensorDictBase, params, action: torch.Tensor | None = None) -> torch.Tensor:
        """Q_g on the batch (its own action, or ``action``), ``[*batch]``."""
        net, action_key = self.guide_network, self.tensor_keys.action
        if type(net) is TensorDictModule:
            # the inner module on the input tensors: TensorDictModule's output writing costs
            # about as much as this small MLP (profiled, cpu preset)
            inputs = [action if action is not None and k == action_key else tensordict.get(k) for k in net.in_keys]
            if self._guide_functional:
                return functional_forward(net.module, self._module_tree(params), *inputs).squeeze(-1)
            with params.to_module(net):
                return net.module(*inputs).squeeze(-1)
        td = tensordict.select(*net.in_keys, strict=False)
        if action is not None:
            td.set(action_key, action)
        with params.to_module(net):
            return net(td).get(self.tensor_keys.guide_value).squeeze(-1)

    def guide_loss(self, tensordict: TensorDictBase) -> tuple[torch.Tensor, dict]:
        """|| Q_g(s, a, g_b) - r_g ||^2 on the stored action and behaviour subgoal (Q_g reads g_b)."""
        target = require(tensordict, ("next", self.tensor_keys.guide_reward), "GuidedSACLoss").squeeze(-1)
        pred = self._guide_value(tensordict, self.guide_network_params)
        loss = (pred - target.to(pred.dtype)).pow(2)
        info = {"guide_value_mean": pred.detach().mean(), "guide_reward_mean": target.detach().float().mean()}
        return self._reduce_loss(loss, tensordict=tensordict, weights=None), info

    def behavior_action(self, tensordict: TensorDictBase) -> torch.Tensor:
        """a_b: the actor's mean (deterministic) action for (s, g_b), differentiable in the actor's parameters."""
        keys = self.tensor_keys
        behavior = require(tensordict, keys.behavior_goal, "GuidedSACLoss")
        if self._lean_actor is not None:
            loc, _, low, high = self._lean_head(tensordict, inputs={keys.goal: behavior})
            action = torch.tanh(loc)  # TanhNormal's deterministic sample
            if low is not None:
                action = action * (high - low) / 2 + (high + low) / 2
            return action
        td = tensordict.select(*self.actor_network.in_keys, strict=False)
        td.set(keys.goal, behavior)
        with (
            set_exploration_type(ExplorationType.DETERMINISTIC),
            self.actor_network_params.to_module(self.actor_network),
        ):
            return self.actor_network(td).get(keys.action)

    def actor_loss(self, tensordict: TensorDictBase) -> tuple[torch.Tensor, dict]:
        weights = self._maybe_get_priority_weight(tensordict)
        action, log_prob = self.actor_rsample(tensordict)
        min_q = self.critic_values(tensordict, action, self._cached_detached_qvalue_params).min(0)[0]
        coef = self.guide_coef
        if coef != 0:
            guide = self._guide_value(tensordict, self._cached_detached_guide_params, self.behavior_action(tensordict))
        else:
            guide = torch.zeros_like(min_q)
        loss = self._alpha * log_prob - (min_q + coef * guide)
        info = {"log_prob": log_prob.detach(), "q_mean": min_q.detach().mean(), "guide_q_mean": guide.detach().mean()}
        return self._reduce_loss(loss, tensordict=tensordict, weights=weights), info

    @dispatch
    def forward(self, tensordict: TensorDictBase) -> TensorDictBase:
        out, actor_info = self.sac_losses(tensordict)
        loss_guide, guide_info = self.guide_loss(tensordict)
        out.set("loss_guide", loss_guide)
        out.set("guide_coef", torch.tensor(self.guide_coef))
        for key, value in {**guide_info, **actor_info}.items():
            out.set(key, value)
        return out

    def critic_parameters(self) -> list[torch.Tensor]:
        """Q's heads and Q_g: both at the critic learning rate."""
        return [*super().critic_parameters(), *self.guide_network_params.flatten_keys().values()]


__all__ = ["GuidedSACLoss", "guide_coefficient"]
