"""CQL (Kumar et al. 2020) and Cal-QL (Nakamoto et al. 2023), goal-conditioned, on the SAC plumbing here.

Written here rather than taken from torchrl's :class:`~torchrl.objectives.CQLLoss`, which differs from
the reference implementations in what these methods are about: it scores the actions drawn at s' as
Q(s', .) where CQL's regulariser scores them at s; its logsumexp runs over 3 values per sampled action
instead of over all 3N per state; it does not clip the gap; its Lagrange loss sends the gap's gradient
into the critics; and it has no hook for Cal-QL's bound. The math below is CORL's
(``algorithms/finetune/cql.py`` and ``cal_ql.py``):

* critic: SAC's twin TD loss towards r + gamma (1 - d) Q'(s', a'), with the max-target backup (the best
  of N actions drawn at s', each scored by the twin minimum) and no entropy term;
* regulariser, per critic head: gap = clip(T logsumexp([Q(s, a_rand) - log U, Q(s, a_next) - log pi(a_next | s'),
  Q(s, a_cur) - log pi(a_cur | s)] / T) - Q(s, a), clip_min), over the 3N actions of each state (uniform
  random, drawn at s', drawn at s; importance-sampled), added as alpha * gap, or with the Lagrange variant
  as alpha' * alpha * (gap - target_gap) with alpha' >= 0 trained to hold the gap at target_gap;
* actor and temperature: SAC's, with the temperature tuned towards entropy -|A|.

Cal-QL lower-bounds Q of the policy's actions (a_cur, a_next) by a reference value before the
logsumexp: the batch's ``return_lower_bound``, a lower bound of the data's own return for its goal.

The reward is rescaled as r' = reward_scale * r + reward_bias before the backup, as CORL's AntMaze configs
do to its 0/1 reward (10 r - 5): on the -1/0 reward here that is 10 r + 5, the same -5 per step and +5 at
the goal. The scale matters to CQL, whose gap holds terms that do not scale with the reward (the
log-densities). Cal-QL's bound comes in for the -1/0 reward and is rescaled with it (:meth:`scaled_bound`).
"""

from __future__ import annotations

import math

import torch
from tensordict import TensorDict, TensorDictBase
from torch import nn
from torchrl.data import Composite

from torchrl_egrpo.objectives.ensemble_sac import EnsembleSACLoss


class CQLLoss(EnsembleSACLoss):
    """CQL's critic regulariser on SAC (pi_l(a | s, g), twin Q(s, a, g)), CORL's AntMaze settings as defaults.

    Keyword Args:
        cql_alpha: alpha, the regulariser's weight (CORL AntMaze: 5).
        num_actions: N, actions drawn per state for each of the three sets and for the max backup (10).
        temperature: T of the logsumexp (1).
        lagrange: hold the gap at ``target_gap`` with a learnt alpha' (CORL AntMaze: on, target 0.8).
        target_gap: the Lagrange variant's target.
        clip_min, clip_max: the gap's clip (CORL AntMaze: -200, none).
        max_target_backup: the best of N next actions in the backup (CORL AntMaze: on).
        backup_entropy: subtract alpha log pi in the backup (CORL AntMaze: off).
        reward_scale, reward_bias: r' = reward_scale * r + reward_bias in the backup (CORL AntMaze: 10 r - 5
            on a 0/1 reward, so 10 and 5 on the -1/0 reward here; default 1 and 0, the reward as it is).
        **kwargs: :class:`EnsembleSACLoss`'s (the temperature is tuned unless ``fixed_alpha``).
    """

    lower_bound_key = None  # Cal-QL: the batch key of the bound on Q of the policy's actions

    def __init__(self, actor_network, qvalue_network, *, cql_alpha: float = 5.0, num_actions: int = 10,
                 temperature: float = 1.0, lagrange: bool = True, target_gap: float = 0.8,
                 clip_min: float = -200.0, clip_max: float = math.inf, max_target_backup: bool = True,
                 backup_entropy: bool = False, reward_scale: float = 1.0, reward_bias: float = 0.0, **kwargs):
        if not cql_alpha >= 0 or int(num_actions) < 1 or not temperature > 0 or not clip_min < clip_max:
            raise ValueError(
                f"CQL needs cql_alpha >= 0, num_actions >= 1, temperature > 0 and clip_min < clip_max; got "
                f"{cql_alpha}, {num_actions}, {temperature}, ({clip_min}, {clip_max})"
            )
        if not reward_scale > 0 or not math.isfinite(reward_bias):
            raise ValueError(f"CQL's reward_scale must be > 0 and reward_bias finite, got {reward_scale}, {reward_bias}")
        kwargs.setdefault("fixed_alpha", False)
        kwargs.setdefault("loss_function", "l2")
        super().__init__(actor_network, qvalue_network, **kwargs)
        self.cql_alpha, self.num_actions, self.temperature = float(cql_alpha), int(num_actions), float(temperature)
        self.lagrange, self.target_gap = bool(lagrange), float(target_gap)
        self.clip_min, self.clip_max = float(clip_min), float(clip_max)
        self.max_target_backup, self.backup_entropy = bool(max_target_backup), bool(backup_entropy)
        self.log_alpha_prime = nn.Parameter(torch.zeros(())) if self.lagrange else None
        self.reward_scale, self.reward_bias = float(reward_scale), float(reward_bias)

    # ------------------------------------------------------------- helpers
    def _repeat(self, tensordict: TensorDictBase) -> TensorDictBase:
        """The actor's and the critic's inputs of each row, N times: ``[N * B]``, row j * B + i is row i."""
        keys = set(self.qvalue_network.in_keys) | set(self.actor_network.in_keys)
        keys.discard(self.tensor_keys.action)
        td = tensordict.select(*keys, strict=False)
        return TensorDict({k: v.repeat(self.num_actions, *([1] * (v.dim() - 1))) for k, v in td.items()},
                          batch_size=[self.num_actions * td.shape[0]])

    def _bounds(self, like: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        """The action box (the uniform draws' support): the loss's action spec, else the actor's."""
        spec = self._action_spec if self._action_spec is not None else self.actor_network.spec
        if isinstance(spec, Composite):
            spec = spec[self.tensor_keys.action]
        space = spec.space
        return (torch.as_tensor(space.low, dtype=like.dtype, device=like.device),
                torch.as_tensor(space.high, dtype=like.dtype, device=like.device))

    def _q(self, rep: TensorDictBase, action: torch.Tensor, params, batch: int) -> torch.Tensor:
        """Q_i of ``[N * B]`` repeated rows: ``[E, N, B]``."""
        return self.critic_values(rep, action, params).unflatten(-1, (self.num_actions, batch))

    # --------------------------------------------------------------- reward
    def scaled_reward(self, tensordict: TensorDictBase) -> TensorDictBase:
        """The batch with r' = reward_scale * r + reward_bias (a shallow copy; the batch is left as it is)."""
        if self.reward_scale == 1.0 and self.reward_bias == 0.0:
            return tensordict
        next_td = tensordict.get("next").copy()
        next_td.set("reward", self.reward_scale * next_td.get("reward") + self.reward_bias)
        td = tensordict.copy()
        td.set("next", next_td)
        return td

    def scaled_bound(self, bound: torch.Tensor) -> torch.Tensor:
        """A return of the -1/0 reward, -(1 - gamma^(n-1)) / (1 - gamma) for a goal reached (and the episode
        ended) n steps on, as the return of r' on the same path: reward_scale * bound +
        reward_bias * (1 - gamma^n) / (1 - gamma), with gamma^n = gamma (1 + (1 - gamma) bound) (0 for the
        never-reached -1 / (1 - gamma))."""
        if self.reward_scale == 1.0 and self.reward_bias == 0.0:
            return bound
        gamma = float(self.value_estimator.gamma)
        gamma_n = (gamma * (1.0 + (1.0 - gamma) * bound)).clamp(0.0, 1.0)
        return self.reward_scale * bound + self.reward_bias * (1.0 - gamma_n) / (1.0 - gamma)

    # --------------------------------------------------------------- target
    def _compute_target_v2(self, tensordict: TensorDictBase) -> torch.Tensor:
        with torch.no_grad():
            next_td = tensordict.get("next")
            if self.max_target_backup:
                rep = self._repeat(next_td)
                action, log_prob = self.actor_rsample(rep)
                q = self._q(rep, action, self.target_qvalue_network_params, next_td.shape[0]).min(0)[0]  # [N, B]
                next_value, best = q.max(0)
                log_prob = log_prob.unflatten(0, (self.num_actions, -1)).gather(0, best[None])[0]
            else:
                action, log_prob = self.actor_rsample(next_td)
                next_value = self.critic_values(next_td, action, self.target_qvalue_network_params).min(0)[0]
            if self.backup_entropy:
                next_value = next_value - self._alpha * log_prob
            return self.value_estimator.value_estimate(tensordict, next_value=next_value.unsqueeze(-1)).squeeze(-1)

    # --------------------------------------------------------------- critic
    def calibrate(self, q: torch.Tensor, tensordict: TensorDictBase) -> torch.Tensor:
        """Q of the policy's actions as the regulariser sees them (CQL: as they are; Cal-QL: bounded below)."""
        return q

    def regularizer(self, tensordict: TensorDictBase, q_data: torch.Tensor) -> tuple[torch.Tensor, dict]:
        """(the regulariser's loss, summed over heads and averaged over the batch; metrics), ``q_data``: ``[E, B]``."""
        n, batch = self.num_actions, tensordict.shape[0]
        params = self.qvalue_network_params
        rep, rep_next = self._repeat(tensordict), self._repeat(tensordict.get("next"))
        with torch.no_grad():  # the sampled actions carry no gradient to the actor
            a_cur, logp_cur = self.actor_rsample(rep)
            a_next, logp_next = self.actor_rsample(rep_next)
            low, high = self._bounds(q_data)
            a_rand = low + (high - low) * torch.rand_like(a_cur)
            log_uniform = -(high - low).log().sum()
        q_rand = self._q(rep, a_rand, params, batch) - log_uniform  # all three scored at s
        q_next = self.calibrate(self._q(rep, a_next, params, batch), tensordict) - logp_next.view(n, batch)
        q_cur = self.calibrate(self._q(rep, a_cur, params, batch), tensordict) - logp_cur.view(n, batch)
        ood = torch.logsumexp(torch.cat([q_rand, q_next, q_cur], dim=1) / self.temperature, dim=1) * self.temperature
        gap = (ood - q_data).clamp(self.clip_min, self.clip_max)  # [E, B]
        info = {"cql_gap": gap.mean().detach(), "cql_q_rand": q_rand.mean().detach()}
        if not self.lagrange:
            return self.cql_alpha * gap.sum(0).mean(), info
        alpha_prime = self.log_alpha_prime.exp().clamp(0.0, 1e6)
        loss = alpha_prime.detach() * self.cql_alpha * (gap - self.target_gap).sum(0).mean()
        # alpha' rises while the gap is above its target: a loss on alpha' alone (the gap detached)
        info["loss_alpha_prime"] = -alpha_prime * self.cql_alpha * (gap.detach().mean(1) - self.target_gap).mean()
        info["alpha_prime"] = alpha_prime.detach()
        return loss, info

    def qvalue_v2_loss(self, tensordict: TensorDictBase) -> tuple[torch.Tensor, dict]:
        target = self._compute_target_v2(self.scaled_reward(tensordict))
        q_data = self.critic_values(tensordict, tensordict.get(self.tensor_keys.action), self.qvalue_network_params)
        loss_td = ((q_data - target) ** 2).sum(0).mean()
        loss_cql, info = self.regularizer(tensordict, q_data)
        self._cql_info = info  # reported by sac_losses
        return loss_td + loss_cql, {"td_error": (q_data - target).abs().detach().max(0)[0]}

    def sac_losses(self, tensordict: TensorDictBase):
        out, info = super().sac_losses(tensordict)
        for key, value in self.__dict__.pop("_cql_info", {}).items():
            out.set(key, value)
        return out, info

    def param_groups(self, actor_lr: float, critic_lr: float) -> list[dict]:
        """SAC's groups, and alpha' at the critics' rate (CORL)."""
        groups = super().param_groups(actor_lr, critic_lr)
        if self.log_alpha_prime is not None:
            groups.append({"params": [self.log_alpha_prime], "lr": critic_lr})
        return groups


class CalQLLoss(CQLLoss):
    """Cal-QL: CQL with Q of the policy's actions bounded below by ``return_lower_bound`` in the regulariser,
    max(Q(s, a_pi), bound), so that pushing Q down stops at a value the data is known to reach."""

    lower_bound_key = "return_lower_bound"

    def calibrate(self, q: torch.Tensor, tensordict: TensorDictBase) -> torch.Tensor:
        bound = tensordict.get(self.lower_bound_key, None)
        if bound is None:
            raise KeyError(f"Cal-QL's batches need {self.lower_bound_key!r}, a lower bound of the return for the goal")
        return torch.maximum(q, self.scaled_bound(bound.reshape(1, 1, -1).to(q.dtype)))


__all__ = ["CQLLoss", "CalQLLoss"]
