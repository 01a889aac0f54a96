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

import math
from dataclasses import dataclass

import torch
import torch.nn.functional as F
from tensordict import TensorDict, TensorDictBase, TensorDictParams
from tensordict.nn import ProbabilisticTensorDictSequential, TensorDictModule, dispatch
from tensordict.utils import NestedKey
from torchrl.envs.utils import ExplorationType, set_exploration_type
from torchrl.modules import TanhNormal
from torchrl.modules.distributions.utils import safetanh_noeps
from torchrl.objectives import SACLoss
from torchrl.objectives.sac import compute_rsample_log_prob
from torchrl.objectives.utils import _cache_values
from torchrl.objectives.value import TD0Estimator

from torchrl_egrpo.modules.ensemble import ensemble_forward, functional_forward, parameter_tree, supports_ensemble
from torchrl_egrpo.modules.networks import GaussianHead
from torchrl_egrpo.objectives.value import require


def guide_coefficient(update: int, *, c_min: float = 0.3, c_decay: float = 1e5, constant: float | None = None) -> float:
    """c at ``update``: ``max(c_min, 1 - update / c_decay)``, or ``constant`` when given."""
    if constant is not None:
        return float(constant)
    return max(float(c_min), 1.0 - float(update) / float(c_decay))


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


class EnsembleSACLoss(SACLoss):
    """torchrl's :class:`~torchrl.objectives.SACLoss` with leaner calls of its networks.

    The losses, keys, parameters, targets and value estimator are SACLoss's.
    What changes is how the networks are called, where they allow it:

    * the twin critics: SACLoss calls them through ``_vmap_qnetworkN0``
      (``torch.vmap``, or a loop swapping parameters in). When the critic is a
      plain ``TensorDictModule`` around one of our networks, that call becomes
      :func:`ensemble_forward` on the same stacked parameters.
      ``ensemble_critics=False`` restores SACLoss's vmap.
    * the actor, when it is :func:`~torchrl_egrpo.online.make_low_level_networks`'
      (a ``GaussianHead`` into torchrl's ``TanhNormal``): the action is drawn by
      :func:`functional_forward` on the loss's actor parameters and
      :func:`tanh_normal_rsample`, instead of swapping the parameters into the
      module and building the distribution (:meth:`actor_rsample`).
    * the SAC v2 target (:meth:`_compute_target_v2`), with both of the above
      and a TD(0) estimator: the same next action, twin target minimum and
      entropy term, handed to SACLoss's estimator as ``next_value`` without
      cloning the batch.

    Same values and gradients (the tests compare both paths); less time per
    update at the cpu preset (BENCHMARKS.md). Any other actor, critic or
    estimator goes through SACLoss's own code.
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

    # --------------------------------------------------------------- target
    def _compute_target_v2(self, tensordict: TensorDictBase) -> torch.Tensor:
        estimator = self.value_estimator
        lean = self._lean_actor is not None and self._critics_by_ensemble and not self.skip_done_states
        if not (lean and type(estimator) is TD0Estimator and not estimator.average_rewards):
            return super()._compute_target_v2(tensordict)
        with torch.no_grad():
            next_td = tensordict.get("next")
            action, log_prob = self.actor_rsample(next_td)
            q = self.critic_values(next_td, action, self.target_qvalue_network_params)  # [E, *batch]
            next_value = (q - self._alpha * log_prob).min(0)[0].unsqueeze(-1)
            return estimator.value_estimate(tensordict, next_value=next_value).squeeze(-1)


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


__all__ = ["EnsembleSACLoss", "GuidedSACLoss", "actor_rsample", "guide_coefficient", "tanh_normal_rsample"]
