"""torchrl's SACLoss with leaner calls of its networks: the speed plumbing under every SAC loss here."""

from __future__ import annotations

import math

import torch
import torch.nn.functional as F
from tensordict import TensorDict, TensorDictBase, TensorDictParams
from tensordict.nn import ProbabilisticTensorDictSequential, TensorDictModule, dispatch
from torch import nn
from torchrl.envs.utils import ExplorationType, set_exploration_type
from torchrl.modules import TanhNormal
from torchrl.modules.distributions.utils import safetanh_noeps
from torchrl.objectives import SACLoss
from torchrl.objectives.sac import compute_rsample_log_prob
from torchrl.objectives.value import TD0Estimator

from torchrl_egrpo.modules.ensemble import ensemble_forward, functional_forward, parameter_tree, supports_ensemble
from torchrl_egrpo.modules.networks import GaussianHead


def actor_rsample(loss: SACLoss, tensordict: TensorDictBase) -> tuple[torch.Tensor, torch.Tensor]:
    """A reparameterised action of ``loss``'s actor (online parameters) and its log-probability."""
    if isinstance(loss, EnsembleSACLoss):
        return loss.actor_rsample(tensordict)
    return _dist_rsample(loss, tensordict)


def _dist_rsample(loss: SACLoss, tensordict: TensorDictBase) -> tuple[torch.Tensor, torch.Tensor]:
    # SACLoss's own way: swap the parameters in, build the distribution, draw and score
    with (
        set_exploration_type(ExplorationType.RANDOM),
        loss.actor_network_params.to_module(loss.actor_network, preserve_module_state=False),
    ):
        return compute_rsample_log_prob(loss.actor_network.get_dist(tensordict))


_LOG_SQRT_2PI = math.log(math.sqrt(2 * math.pi))


def tanh_normal_rsample(
    loc: torch.Tensor, scale: torch.Tensor, low: torch.Tensor | None = None, high: torch.Tensor | None = None
) -> tuple[torch.Tensor, torch.Tensor]:
    """A reparameterised draw of torchrl's ``TanhNormal(loc, scale, low, high)`` and its log-probability.

    The same values and gradients as ``TanhNormal.rsample_and_log_prob`` (the
    tests check it, for the same random state): u = loc + scale * eps, the
    action torchrl's safe tanh of u (clamped just inside +-1) mapped affinely
    onto [low, high], the log-probability the Normal's at u minus the log
    Jacobian. Why not the distribution itself: building a ``TanhNormal`` (a
    chain of torch.distributions transforms, with bound checks) costs as much
    as the actor's MLP at the cpu preset, twice per SAC update (BENCHMARKS.md).
    ``low``/``high`` of ``None`` mean [-1, 1].
    """
    u = loc + torch.randn_like(loc) * scale
    log_prob = -((u - loc) ** 2) / (2 * scale**2) - scale.log() - _LOG_SQRT_2PI
    log_det = 2.0 * (math.log(2.0) - u - F.softplus(-2.0 * u))  # torch.distributions.TanhTransform's
    action = safetanh_noeps(u)
    if low is not None:
        half = (high - low) / 2
        action = action * half + (high + low) / 2
        log_det = log_det + half.abs().log()
    return action, (log_prob - log_det).sum(-1)


def tanh_normal_log_prob(
    action: torch.Tensor, loc: torch.Tensor, scale: torch.Tensor, low=None, high=None, eps: float = 1e-6
) -> torch.Tensor:
    """log pi(action) under ``TanhNormal(loc, scale, low, high)``: the inverse of :func:`tanh_normal_rsample`.

    The action is mapped back onto (-1, 1), clamped ``eps`` inside it (a dataset's actions may lie on the
    bounds, where the density is 0), and un-squashed by atanh; the log-probability is the Normal's there minus
    the same log Jacobian. For the losses that score given actions (AWAC's, IQL's and PEX's actor losses).
    """
    if low is not None:
        half = (high - low) / 2
        action = (action - (high + low) / 2) / half
    y = action.clamp(-1.0 + eps, 1.0 - eps)
    u = torch.atanh(y)
    log_prob = -((u - loc) ** 2) / (2 * scale**2) - scale.log() - _LOG_SQRT_2PI
    log_det = 2.0 * (math.log(2.0) - u - F.softplus(-2.0 * u))
    if low is not None:
        log_det = log_det + half.abs().log()
    return (log_prob - log_det).sum(-1)


class LeanCalls:
    """Calls of a loss's networks on its own parameters without swapping them into the modules.

    For torchrl losses holding their networks functionally (``convert_to_functional``): an actor that is
    :func:`~torchrl_egrpo.modules.low_level.make_low_level_networks`' (a ``GaussianHead`` into ``TanhNormal``)
    is evaluated by :func:`functional_forward` on the loss's parameters (:meth:`_lean_head`,
    :meth:`actor_log_prob`), and parameter sets are kept as plain dicts (:meth:`_module_tree`).
    :class:`EnsembleSACLoss` and :class:`~torchrl_egrpo.objectives.iql.GoalIQLLoss` share them.
    """

    # the loss's own parameter sets, whose parameter_tree is kept (see _module_tree)
    _TREE_SETS: tuple[str, ...] = ()

    def _module_tree(self, params: TensorDictBase) -> dict:
        """``params["module"]`` as plain dicts of the same tensors (:func:`parameter_tree`).

        Kept for the loss's own parameter sets (``_TREE_SETS``), in the loss's
        ``_cache``, which torchrl erases whenever the loss is moved or cast
        (``LossModule._apply``); ``load_state_dict`` copies into the same
        tensors, so the dicts stay valid across a resume. Each entry holds its
        ``params``, so an identity match cannot be a reused id. Parameters from
        elsewhere are converted on every call and not kept.
        """
        trees = self.__dict__.setdefault("_cache", {}).setdefault("module_trees", {})
        for held, tree in trees.values():
            if held is params:
                return tree
        tree = parameter_tree(params["module"])
        for name in self._TREE_SETS:
            if getattr(self, name, None) is params:
                trees[name] = (params, tree)
                break
        return tree

    def _find_lean_actor(self) -> tuple | None:
        """(input keys, head, low, high) when the actor is GaussianHead -> TanhNormal with bounds only; else None."""
        actor = self.actor_network
        if not isinstance(actor, ProbabilisticTensorDictSequential) or len(actor.module) != 2:
            return None
        net, dist = actor.module
        head = getattr(net, "module", None)
        if type(net) is not TensorDictModule or type(head) is not GaussianHead or not supports_ensemble(head.net):
            return None
        kwargs = dict(getattr(dist, "distribution_kwargs", None) or {})
        if getattr(dist, "distribution_class", None) is not TanhNormal or set(kwargs) - {"low", "high"}:
            return None
        if list(net.out_keys) != ["loc", "scale"] or list(dist.in_keys) != ["loc", "scale"]:
            return None
        low, high = (torch.as_tensor(kwargs.get(k, v), dtype=torch.float32) for k, v in (("low", -1.0), ("high", 1.0)))
        trivial = bool((low == -1).all() and (high == 1).all())
        return list(net.in_keys), head, None if trivial else low, None if trivial else high

    def actor_log_prob(self, tensordict: TensorDictBase, action: torch.Tensor) -> torch.Tensor:
        """log pi(action | s, g) under the actor's online parameters (with gradients to them)."""
        if self._lean_actor is None:
            with self.actor_network_params.to_module(self.actor_network, preserve_module_state=False):
                return self.actor_network.get_dist(tensordict).log_prob(action)
        loc, scale, low, high = self._lean_head(tensordict)
        return tanh_normal_log_prob(action, loc, scale, low, high)

    def _lean_head(self, tensordict: TensorDictBase, params=None, inputs: dict | None = None):
        """(loc, scale, low, high) of the lean actor's head; ``inputs`` replaces some of its input keys."""
        keys, head, low, high = self._lean_actor
        params = self.actor_network_params if params is None else params
        tree = self._module_tree(params)["0"]["module"]["net"]
        inputs = inputs or {}
        out = functional_forward(head.net, tree, *(inputs[k] if k in inputs else tensordict.get(k) for k in keys))
        loc, scale = head.split(out)
        if low is not None and low.device != loc.device:  # moved once, then kept on the actor's device
            low, high = low.to(loc.device), high.to(loc.device)
            self._lean_actor = (keys, head, low, high)
        return loc, scale, low, high


class EnsembleSACLoss(LeanCalls, SACLoss):
    """torchrl's :class:`~torchrl.objectives.SACLoss` with leaner calls of its networks.

    The losses, keys, parameters, targets and value estimator are SACLoss's.
    What changes is how the networks are called, where they allow it:

    * the twin critics: SACLoss calls them through ``_vmap_qnetworkN0``
      (``torch.vmap``, or a loop swapping parameters in). When the critic is a
      plain ``TensorDictModule`` around one of our networks, that call becomes
      :func:`ensemble_forward` on the same stacked parameters.
      ``ensemble_critics=False`` restores SACLoss's vmap.
    * the actor, when it is :func:`~torchrl_egrpo.modules.low_level.make_low_level_networks`'
      (a ``GaussianHead`` into torchrl's ``TanhNormal``): the action is drawn by
      :func:`functional_forward` on the loss's actor parameters and
      :func:`tanh_normal_rsample`, instead of swapping the parameters into the
      module and building the distribution (:meth:`actor_rsample`).
    * the SAC v2 target (:meth:`_compute_target_v2`, the one implementation of it here), on both of the
      above: the next action, twin target minimum and entropy term, handed to
      SACLoss's TD(0) estimator as ``next_value`` without cloning the batch.

    The terms are combined by SACLoss's own ``forward`` (:meth:`sac_losses`). Same
    values as SACLoss (``tests/test_reference_losses.py``); less time per update at
    the cpu preset (BENCHMARKS.md). Actors and critics of other shapes are called
    SACLoss's way (vmap, the distribution) by the same code.
    """

    ensemble_critics: bool = False  # what SACLoss.__init__'s own _make_vmap call sees

    def __init__(self, *args, ensemble_critics: bool = True, **kwargs):
        super().__init__(*args, **kwargs)
        self.ensemble_critics = ensemble_critics
        self._make_vmap()
        self._lean_actor = self._find_lean_actor()

    def _make_vmap(self):
        super()._make_vmap()
        net = self.qvalue_network
        if self.ensemble_critics and type(net) is TensorDictModule and supports_ensemble(net.module):
            self._vmap_qnetworkN0 = self._ensemble_qvalues

    @property
    def _critics_by_ensemble(self) -> bool:
        return self._vmap_qnetworkN0 == self._ensemble_qvalues

    def _ensemble_qvalues(self, tensordict: TensorDictBase, params: TensorDictParams) -> TensorDict:
        net = self.qvalue_network
        value = ensemble_forward(net.module, self._module_tree(params), *(tensordict.get(k) for k in net.in_keys))
        return TensorDict({net.out_keys[0]: value}, batch_size=value.shape[:-1])

    # the loss's own parameter sets, whose parameter_tree is kept (see _module_tree)
    _TREE_SETS = (
        "qvalue_network_params",
        "target_qvalue_network_params",
        "_cached_detached_qvalue_params",
        "actor_network_params",
        "guide_network_params",
        "_cached_detached_guide_params",
    )

    def critic_values(self, tensordict: TensorDictBase, action: torch.Tensor, params: TensorDictParams) -> torch.Tensor:
        """Q_i(s, action, g) of every head, ``[E, *batch]``: the batch's inputs with ``action`` in place of its own."""
        net, action_key = self.qvalue_network, self.tensor_keys.action
        if self._critics_by_ensemble:
            inputs = (action if k == action_key else tensordict.get(k) for k in net.in_keys)
            return ensemble_forward(net.module, self._module_tree(params), *inputs).squeeze(-1)
        td = tensordict.select(*net.in_keys, strict=False)
        td.set(action_key, action)
        return self._vmap_qnetworkN0(td, params).get(self.tensor_keys.state_action_value).squeeze(-1)

    # ---------------------------------------------------------------- actor
    def actor_rsample(
        self, tensordict: TensorDictBase, params: TensorDictParams | None = None
    ) -> tuple[torch.Tensor, torch.Tensor]:
        """A reparameterised action of the actor (online parameters unless ``params``) and its log-probability."""
        if self._lean_actor is None:
            if params is not None and params is not self.actor_network_params:
                raise ValueError("other actor parameters need the lean actor path (a GaussianHead actor)")
            return _dist_rsample(self, tensordict)
        loc, scale, low, high = self._lean_head(tensordict, params)
        return tanh_normal_rsample(loc, scale, low, high)

    # --------------------------------------------------------------- target
    def _compute_target_v2(self, tensordict: TensorDictBase) -> torch.Tensor:
        """r + gamma (1 - d) min_i [Q'_i(s', a', g) - alpha log pi(a' | s', g)], a' ~ pi(. | s', g)."""
        estimator = self.value_estimator
        if type(estimator) is not TD0Estimator or estimator.average_rewards or self.skip_done_states:
            raise NotImplementedError(
                f"{type(self).__name__}'s target is TD(0) on every row; got {type(estimator).__name__}, "
                f"average_rewards {getattr(estimator, 'average_rewards', None)}, skip_done_states {self.skip_done_states}"
            )
        with torch.no_grad():
            next_td = tensordict.get("next")
            action, log_prob = self.actor_rsample(next_td)
            q = self.critic_values(next_td, action, self.target_qvalue_network_params)  # [E, *batch]
            next_value = (q - self._alpha * log_prob).min(0)[0].unsqueeze(-1)
            return estimator.value_estimate(tensordict, next_value=next_value).squeeze(-1)

    # --------------------------------------------------------------- losses
    @dispatch
    def forward(self, tensordict: TensorDictBase) -> TensorDictBase:
        out, _ = self.sac_losses(tensordict)
        return out

    def sac_losses(self, tensordict: TensorDictBase) -> tuple[TensorDictBase, dict]:
        """SACLoss's own ``forward`` (critic, actor and temperature terms), and what this loss's ``actor_loss``
        reports beyond the log-probability, which that ``forward`` drops (Q_g's value, RIS's KL): the losses built
        on this one add those to their outputs. SAC v1 (a value network) and unreduced losses are SACLoss's too;
        the losses that add terms of their own support neither.
        """
        if (self._version == 1 or self.reduction == "none") and type(self).forward is not EnsembleSACLoss.forward:
            raise NotImplementedError(
                f"{type(self).__name__} supports SAC v2 (no value network) with a reduced loss; "
                f"got version {self._version}, reduction {self.reduction!r}"
            )
        info, actor_loss = {}, self.actor_loss

        def actor_loss_keeping_info(td):
            loss, metadata = actor_loss(td)
            info.update(metadata)
            return loss, metadata

        # SACLoss.forward calls self.actor_loss: for this call, the instance attribute that keeps what it reports
        self.__dict__["actor_loss"] = actor_loss_keeping_info
        try:
            out = SACLoss.forward(self, tensordict)
        finally:
            del self.__dict__["actor_loss"]
        return out, {k: v for k, v in info.items() if k != "log_prob"}

    # ------------------------------------------------------------ optimiser
    def critic_parameters(self) -> list[torch.Tensor]:
        """The parameters the critic learning rate applies to (the twin Q heads)."""
        return list(self.qvalue_network_params.flatten_keys().values())

    def param_groups(self, actor_lr: float, critic_lr: float) -> list[dict]:
        """Adam parameter groups: the actor at ``actor_lr``, the critics at ``critic_lr``, and a tuned
        temperature (``fixed_alpha=False``) at ``actor_lr``."""
        critics = self.critic_parameters()
        if self._version == 1:  # SAC v1's state-value network learns with the critics
            critics += list(self.value_network_params.flatten_keys().values())
        groups = [
            {"params": list(self.actor_network_params.flatten_keys().values()), "lr": actor_lr},
            {"params": critics, "lr": critic_lr},
        ]
        if isinstance(self.log_alpha, nn.Parameter):
            groups.append({"params": [self.log_alpha], "lr": actor_lr})
        return groups

    def step_schedule(self) -> None:
        """Called once after every update; a loss with a schedule (Q_g's coefficient) advances it."""


__all__ = ["EnsembleSACLoss", "LeanCalls", "actor_rsample", "tanh_normal_log_prob", "tanh_normal_rsample"]
