"""RIS: goal-conditioned RL with imagined subgoals (Chane-Sane, Schmid and Laptev, ICML 2021).

A baseline of the sample-efficiency comparison (``egrpo-train algo=ris``).
Like EGR-PO it has a high-level policy that proposes subgoals, but it learns
everything online from its own experience, and the subgoals never steer the
agent: they only shape the low-level policy's objective.

- A high-level policy pi_H(s_g | s, g), a Laplace distribution over states,
  is trained by advantage-weighted regression onto candidate subgoals drawn
  from the replay buffer. A candidate's cost is
  ``C(s_g) = max(|V(s, s_g)|, |V(s_g, g)|)`` (a subgoal halfway to the goal
  is cheapest), ``V(s, g) = min_i Q_i(s, mean pi(s, g), g)`` clipped to
  ``[-1 / (1 - gamma), 0]``, its advantage ``A = C(mean pi_H) - C(s_g)`` and
  its weight ``softmax(A / lambda)`` over the batch.
- The prior policy is the target actor conditioned on imagined subgoals,
  ``pi_prior(a | s, g) = E_{s_g ~ pi_H}[pi_target(a | s, s_g)]`` (estimated
  with ``num_subgoals`` samples), and the actor minimises
  ``alpha * KL(pi(.|s, g) || pi_prior(.|s, g)) - min_i Q_i(s, a, g)``,
  ``a ~ pi`` (one-sample KL estimate, as the paper).
- The critics are twin Q-functions with TD targets
  ``r + gamma * min_i Q_i'(s', a')``, ``a' ~ pi(s', g)``: no entropy term
  (the KL term takes its place).

Hyperparameters (the RIS authors' code): alpha = 0.1, lambda = 0.1,
10 subgoal samples, learning rates 1e-4 (actor and pi_H) and 1e-3 (critic),
Polyak 0.005 for the target critic and the target actor, epsilon = 1e-16
added to the prior's probability.

In our env layout the low-level policy's goal lives in goal space (the
``achieved_goal``), while RIS's subgoals are states. ``goal_dims`` picks the
achieved goal out of a state (PointMaze: x, y = observation[:2]), so a
subgoal state becomes a goal for the prior and the values.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass

import torch
from tensordict import TensorDict, TensorDictBase
from tensordict.nn import ProbabilisticTensorDictSequential, TensorDictModule, dispatch
from tensordict.utils import NestedKey
from torch import nn
from torchrl.envs.utils import ExplorationType, set_exploration_type
from torchrl.objectives import SACLoss

from torchrl_egrpo.objectives.ensemble_sac import EnsembleSACLoss, actor_rsample


@dataclass
class RISConfig:
    """RIS's own settings (the authors' code); the SAC-side ones are ``LowLevelConfig``'s.

    Attributes:
        kl_coef: alpha, the weight of KL(pi || pi_prior).
        temperature: lambda of the high-level policy's advantage weights.
        num_subgoals: subgoal samples per state for the prior.
        subgoal_lr: Adam learning rate of pi_H.
        hidden, depth: pi_H's MLP.
        epsilon: added to the prior's probability before the log.
    """

    kl_coef: float = 0.1
    temperature: float = 0.1
    num_subgoals: int = 10
    subgoal_lr: float = 1e-4
    hidden: int = 256
    depth: int = 2
    epsilon: float = 1e-16

    def __post_init__(self):
        for name in ("kl_coef", "temperature", "subgoal_lr", "epsilon"):
            if not float(getattr(self, name)) > 0:
                raise ValueError(f"algo.ris.{name} must be > 0, got {getattr(self, name)}")
        for name in ("num_subgoals", "hidden", "depth"):
            if int(getattr(self, name)) < 1:
                raise ValueError(f"algo.ris.{name} must be >= 1, got {getattr(self, name)}")


class RISLoss(EnsembleSACLoss):
    """RIS's critic, actor and high-level losses on torchrl's :class:`SACLoss` plumbing.

    SACLoss provides the functional twin critics with their targets, the
    target actor (``delay_actor=True``; :class:`SoftUpdate` moves both), the
    TD(0) value estimator and the key handling. RIS changes three things, each
    an override: the TD target has no entropy term (:meth:`_compute_target_v2`),
    the actor is KL-regularised towards the subgoal prior (:meth:`actor_loss`),
    and the high-level policy has its own loss (:meth:`subgoal_loss`,
    reported as ``loss_subgoal``). SAC's temperature ``alpha`` is fixed to
    RIS's KL weight: ``alpha * (log pi - log pi_prior)`` is SAC's entropy term
    plus the cross-entropy to the prior. The twin critics are evaluated by
    :func:`~torchrl_egrpo.modules.ensemble.ensemble_forward`
    (:class:`~torchrl_egrpo.objectives.ensemble_sac.EnsembleSACLoss`).

    Args:
        actor_network: a probabilistic actor reading (observation, goal).
        qvalue_network: Q(s, a, g) -> ``state_action_value``.
        subgoal_network: pi_H (:class:`LaplaceSubgoalNet`), (s, g) -> a distribution over states.
        goal_dims: the state dims that are the achieved goal.

    Keyword Args:
        kl_coef, temperature, num_subgoals, epsilon, subgoal_lr: :class:`RISConfig`.
        gamma: discount, also for the value clip ``[-1 / (1 - gamma), 0]``.
        Other keyword arguments go to :class:`SACLoss`.

    Example:
        >>> loss = RISLoss(actor, qnet, LaplaceSubgoalNet(4, 2), goal_dims=[0, 1])
        >>> loss.make_value_estimator(gamma=0.99)
        >>> out = loss(batch)   # loss_actor, loss_qvalue, loss_subgoal, kl, subgoal_adv_mean, ...
    """

    @dataclass
    class _AcceptedKeys(SACLoss._AcceptedKeys):
        """SACLoss's keys plus the state and goal the actor and pi_H read."""

        observation: NestedKey = "observation"
        goal: NestedKey = "subgoal"

    default_keys = _AcceptedKeys
    tensor_keys: _AcceptedKeys

    def __init__(
        self,
        actor_network: ProbabilisticTensorDictSequential,
        qvalue_network: TensorDictModule,
        subgoal_network: nn.Module,
        goal_dims: Sequence[int],
        *,
        kl_coef: float = 0.1,
        temperature: float = 0.1,
        num_subgoals: int = 10,
        epsilon: float = 1e-16,
        gamma: float = 0.99,
        subgoal_lr: float = 1e-4,
        **kwargs,
    ):
        settings = dict(kl_coef=kl_coef, temperature=temperature, num_subgoals=num_subgoals, epsilon=epsilon)
        RISConfig(**settings, subgoal_lr=subgoal_lr)  # validates
        kwargs.setdefault("loss_function", "l2")
        super().__init__(
            actor_network, qvalue_network, alpha_init=kl_coef, fixed_alpha=True, delay_actor=True, **kwargs
        )
        self.subgoal_network = subgoal_network
        self.subgoal_lr = float(subgoal_lr)
        self.register_buffer("goal_dims", torch.as_tensor(list(goal_dims), dtype=torch.long))
        self.temperature, self.num_subgoals, self.log_epsilon = float(temperature), int(num_subgoals), math.log(epsilon)
        self.value_min = -1.0 / (1.0 - gamma) if gamma < 1 else -float("inf")

    @property
    def out_keys(self):
        return [*super().out_keys, "loss_subgoal"]

    @out_keys.setter
    def out_keys(self, values):
        self._out_keys = values

    # ------------------------------------------------------------- helpers
    def _states_goal(self, tensordict: TensorDictBase) -> tuple[torch.Tensor, torch.Tensor]:
        return tensordict.get(self.tensor_keys.observation), tensordict.get(self.tensor_keys.goal)

    def _as_goal(self, states: torch.Tensor) -> torch.Tensor:
        return states.index_select(-1, self.goal_dims)

    def _min_q(self, td: TensorDictBase, params) -> torch.Tensor:
        return self._vmap_qnetworkN0(td, params).get(self.tensor_keys.state_action_value).min(0)[0].squeeze(-1)

    @torch.no_grad()
    def value(self, states: torch.Tensor, goals: torch.Tensor) -> torch.Tensor:
        """V(s, g) = min_i Q_i(s, mean pi(s, g), g), clipped to [-1 / (1 - gamma), 0]; shape ``states.shape[:-1]``."""
        td = TensorDict({self.tensor_keys.observation: states, self.tensor_keys.goal: goals},
                        batch_size=states.shape[:-1])
        with (
            set_exploration_type(ExplorationType.DETERMINISTIC),
            self.actor_network_params.to_module(self.actor_network, preserve_module_state=False),
        ):
            td = self.actor_network(td)
        return self._min_q(td, self._cached_detached_qvalue_params).clamp(self.value_min, 0.0)

    def subgoal_cost(self, states: torch.Tensor, subgoals: torch.Tensor, goals: torch.Tensor) -> torch.Tensor:
        """max(|V(s, s_g)|, |V(s_g, g)|): how far the farther half of the route through s_g is."""
        return torch.maximum(self.value(states, self._as_goal(subgoals)).abs(), self.value(subgoals, goals).abs())

    # --------------------------------------------------------------- losses
    def _compute_target_v2(self, tensordict: TensorDictBase) -> torch.Tensor:
        """r + gamma * min_i Q_i'(s', a'), a' ~ pi(s', g): SAC's target without the entropy term."""
        tensordict = tensordict.clone(False)
        with torch.no_grad():
            next_td = tensordict.get("next").copy()
            with (
                set_exploration_type(ExplorationType.RANDOM),
                self.actor_network_params.to_module(self.actor_network, preserve_module_state=False),
            ):
                next_td.set(self.tensor_keys.action, self.actor_network.get_dist(next_td).rsample())
            next_value = self._min_q(next_td, self.target_qvalue_network_params).unsqueeze(-1)
            tensordict.set(("next", self.value_estimator.tensor_keys.value), next_value)
            return self.value_estimator.value_estimate(tensordict).squeeze(-1)

    def actor_loss(self, tensordict: TensorDictBase) -> tuple[torch.Tensor, dict]:
        """alpha * [log pi(a|s,g) - log E_{s_g ~ pi_H} pi_target(a|s,s_g)] - min_i Q_i(s, a, g), a ~ pi."""
        weights = self._maybe_get_priority_weight(tensordict)
        action, log_prob = actor_rsample(self, tensordict)
        states, goals = self._states_goal(tensordict)
        with torch.no_grad():
            subgoals = self.subgoal_network(states, goals).sample((self.num_subgoals,))  # [n, *B, obs]
        prior_td = TensorDict(
            {self.tensor_keys.observation: states.expand_as(subgoals), self.tensor_keys.goal: self._as_goal(subgoals)},
            batch_size=subgoals.shape[:-1],
        )
        with self.target_actor_network_params.to_module(self.actor_network, preserve_module_state=False):
            prior_dist = self.actor_network.get_dist(prior_td)
        prior_each = prior_dist.log_prob(action.expand(self.num_subgoals, *action.shape))  # [n, *B]
        # log(mean_i p_i + epsilon), computed in log space: the p_i underflow for a confident prior
        prior_log_prob = torch.logaddexp(
            torch.logsumexp(prior_each, 0) - math.log(self.num_subgoals), torch.full_like(log_prob, self.log_epsilon)
        )
        kl = log_prob - prior_log_prob
        td_q = tensordict.select(*self.qvalue_network.in_keys, strict=False)
        td_q.set(self.tensor_keys.action, action)
        min_q = self._min_q(td_q, self._cached_detached_qvalue_params)
        loss = self._alpha * kl - min_q
        info = {"log_prob": log_prob.detach(), "kl": kl.detach().mean(), "q_mean": min_q.detach().mean()}
        return self._reduce_loss(loss, tensordict=tensordict, weights=weights), info

    def subgoal_loss(self, tensordict: TensorDictBase) -> tuple[torch.Tensor, dict]:
        """Advantage-weighted regression of pi_H onto buffer states (the batch's states, shuffled)."""
        states, goals = self._states_goal(tensordict)
        flat_states = states.reshape(-1, states.shape[-1])
        candidates = flat_states[torch.randperm(flat_states.shape[0], device=states.device)].reshape(states.shape)
        dist = self.subgoal_network(states, goals)
        with torch.no_grad():
            # pi_H's mean and the candidates in one batch: half the actor / critic calls
            cost_mean, cost_cand = self.subgoal_cost(
                torch.cat([states, states]), torch.cat([dist.mean, candidates]), torch.cat([goals, goals])
            ).split(states.shape[0])
            adv = cost_mean - cost_cand
            weight = torch.softmax(adv.reshape(-1) / self.temperature, 0).reshape(adv.shape)
        # the weights sum to 1 over the batch: the loss is the advantage-weighted mean negative log-likelihood
        loss = -(weight * dist.log_prob(candidates)).sum()
        info = {"subgoal_adv_mean": adv.mean(), "subgoal_adv_positive": (adv > 0).float().mean()}
        return loss, info

    @dispatch
    def forward(self, tensordict: TensorDictBase) -> TensorDictBase:
        out, actor_info = self.sac_losses(tensordict)
        loss_subgoal, info = self.subgoal_loss(tensordict)
        out.set("loss_subgoal", loss_subgoal)
        for key, value in {**info, **actor_info}.items():
            out.set(key, value)
        return out

    def param_groups(self, actor_lr: float, critic_lr: float) -> list[dict]:
        """The actor and critics' groups, and pi_H at ``subgoal_lr`` (alpha is RIS's fixed KL weight)."""
        return [
            *super().param_groups(actor_lr, critic_lr),
            {"params": list(self.subgoal_network.parameters()), "lr": self.subgoal_lr},
        ]


__all__ = ["RISConfig", "RISLoss"]
