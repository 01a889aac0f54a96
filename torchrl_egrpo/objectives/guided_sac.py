"""SAC with EGR-PO's guiding critic (SPEC Stage 2).

The low-level policy pi_l(a | s, g_sub) is SAC on the hindsight-relabelled
subgoal task, plus a guiding critic Q_g(s, a, g_sub) that regresses the
exploration reward r_g (one-step, no TD: r_g already looks ahead through V):

    L_Q   = SAC's twin-critic TD loss on the hindsight reward
    L_Qg  = || Q_g(s, a, g_sub) - r_g ||^2
    L_pi  = alpha * log pi(a|s, g_sub) - [min_i Q_i(s, a, g_sub) + c * Q_g(s, a, g_sub)],  a ~ pi

with c = max(c_min, 1 - update / c_decay) (official code: c_min = 0.3,
c_decay = 1e5) or a constant c (the paper's beta).
"""

from __future__ import annotations

from dataclasses import dataclass

import torch
from tensordict import TensorDict, TensorDictBase, TensorDictParams
from tensordict.nn import ProbabilisticTensorDictSequential, TensorDictModule, dispatch
from tensordict.utils import NestedKey
from torchrl.envs.utils import ExplorationType, set_exploration_type
from torchrl.objectives import SACLoss
from torchrl.objectives.sac import compute_rsample_log_prob

from torchrl_egrpo.modules.ensemble import ensemble_forward, supports_ensemble
from torchrl_egrpo.objectives.value import require


def guide_coefficient(update: int, *, c_min: float = 0.3, c_decay: float = 1e5, constant: float | None = None) -> float:
    """c at ``update``: ``max(c_min, 1 - update / c_decay)``, or ``constant`` when given."""
    if constant is not None:
        return float(constant)
    return max(float(c_min), 1.0 - float(update) / float(c_decay))


def actor_rsample(loss: SACLoss, tensordict: TensorDictBase) -> tuple[torch.Tensor, torch.Tensor]:
    """A reparameterised action of ``loss``'s actor (online parameters) and its log-probability."""
    with (
        set_exploration_type(ExplorationType.RANDOM),
        loss.actor_network_params.to_module(loss.actor_network, preserve_module_state=False),
    ):
        return compute_rsample_log_prob(loss.actor_network.get_dist(tensordict))


class EnsembleSACLoss(SACLoss):
    """torchrl's :class:`~torchrl.objectives.SACLoss`, its twin critics evaluated by :func:`ensemble_forward`.

    SACLoss calls its critics through ``_vmap_qnetworkN0(tensordict, stacked_params)``
    (``torch.vmap``, or a Python loop swapping parameters in). When the critic is
    a plain ``TensorDictModule`` around one of our networks, that call becomes
    :func:`ensemble_forward` on the same stacked parameters: the same values and
    gradients, less time per call at the cpu preset (BENCHMARKS.md). The losses
    are SACLoss's own code. ``ensemble_critics=False`` restores SACLoss's vmap.
    """

    ensemble_critics: bool = False  # what SACLoss.__init__'s own _make_vmap call sees

    def __init__(self, *args, ensemble_critics: bool = True, **kwargs):
        super().__init__(*args, **kwargs)
        self.ensemble_critics = ensemble_critics
        self._make_vmap()

    def _make_vmap(self):
        super()._make_vmap()
        net = self.qvalue_network
        if self.ensemble_critics and type(net) is TensorDictModule and supports_ensemble(net.module):
            self._vmap_qnetworkN0 = self._ensemble_qvalues

    def _ensemble_qvalues(self, tensordict: TensorDictBase, params: TensorDictParams) -> TensorDict:
        net = self.qvalue_network
        value = ensemble_forward(net.module, params["module"], *(tensordict.get(k) for k in net.in_keys))
        return TensorDict({net.out_keys[0]: value}, batch_size=value.shape[:-1])


class GuidedSACLoss(EnsembleSACLoss):
    """torchrl's :class:`~torchrl.objectives.SACLoss` (v2, no value net) plus the guiding critic Q_g.

    The critic loss, target computation, entropy term and twin-critic
    plumbing are SACLoss's own. Only the actor loss is rewritten: SACLoss's
    ``actor_loss`` does not expose the reparameterised action it draws, and
    the guided objective must score that same action with Q_g. Q_g's
    parameters enter the actor loss detached, as Q's do, so the actor loss
    sends no gradient into either critic.

    Args:
        actor_network: a probabilistic actor reading (observation, subgoal).
        qvalue_network: Q(s, a, g_sub) -> ``state_action_value`` (copied into
            ``num_qvalue_nets`` heads with target copies).
        guide_network: Q_g(s, a, g_sub) -> ``guide_value``.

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
        """SACLoss's keys plus ``guide_value`` (Q_g's output) and ``guide_reward`` (r_g, read from ``next``)."""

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
        self.guide_coef_min, self.guide_decay, self.guide_coef_constant = guide_coef_min, guide_decay, guide_coef
        self.register_buffer("num_updates", torch.zeros((), dtype=torch.long))
        self._set_in_keys()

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
    def _guide_value(self, tensordict: TensorDictBase, params) -> torch.Tensor:
        net = self.guide_network
        with params.to_module(net):
            if type(net) is TensorDictModule:
                # the inner module on the input tensors: TensorDictModule's output writing costs
                # about as much as this small MLP (profiled, cpu preset)
                return net.module(*(tensordict.get(k) for k in net.in_keys)).squeeze(-1)
            td = tensordict.select(*net.in_keys, strict=False)
            return net(td).get(self.tensor_keys.guide_value).squeeze(-1)

    def guide_loss(self, tensordict: TensorDictBase) -> tuple[torch.Tensor, dict]:
        """|| Q_g(s, a, g_sub) - r_g ||^2 on the stored action."""
        target = require(tensordict, ("next", self.tensor_keys.guide_reward), "GuidedSACLoss").squeeze(-1)
        pred = self._guide_value(tensordict, self.guide_network_params)
        loss = (pred - target.to(pred.dtype)).pow(2)
        info = {"guide_value_mean": pred.detach().mean(), "guide_reward_mean": target.detach().float().mean()}
        return self._reduce_loss(loss, tensordict=tensordict, weights=None), info

    def actor_loss(self, tensordict: TensorDictBase) -> tuple[torch.Tensor, dict]:
        weights = self._maybe_get_priority_weight(tensordict)
        action, log_prob = actor_rsample(self, tensordict)
        td_q = tensordict.select(*self.qvalue_network.in_keys, strict=False)
        td_q.set(self.tensor_keys.action, action)
        q = self._vmap_qnetworkN0(td_q, self._cached_detached_qvalue_params)
        min_q = q.get(self.tensor_keys.state_action_value).min(0)[0].squeeze(-1)
        td_g = tensordict.select(*self.guide_network.in_keys, strict=False)
        td_g.set(self.tensor_keys.action, action)
        coef = self.guide_coef
        guide = self._guide_value(td_g, self.guide_network_params.detach()) if coef != 0 else torch.zeros_like(min_q)
        loss = self._alpha * log_prob - (min_q + coef * guide)
        # forward() reports these; SACLoss.forward only passes log_prob on
        self._actor_diagnostics = {"q_mean": min_q.detach().mean(), "guide_q_mean": guide.detach().mean()}
        info = {"log_prob": log_prob.detach()}
        return self._reduce_loss(loss, tensordict=tensordict, weights=weights), info

    @dispatch
    def forward(self, tensordict: TensorDictBase) -> TensorDictBase:
        out = super().forward(tensordict)
        loss_guide, info = self.guide_loss(tensordict)
        out.set("loss_guide", loss_guide)
        out.set("guide_coef", torch.tensor(self.guide_coef))
        for key, value in {**info, **getattr(self, "_actor_diagnostics", {})}.items():
            out.set(key, value)
        return out


__all__ = ["EnsembleSACLoss", "GuidedSACLoss", "actor_rsample", "guide_coefficient"]
