"""AWAC (Nair et al. 2020, "Accelerating Online Reinforcement Learning with Offline Datasets"), goal-conditioned.

The critic is SAC's twin Q without the entropy term: y = r + gamma (1 - d) min_i Q'_i(s', a', g),
a' ~ pi(. | s', g). The actor regresses the batch's own actions, weighted by their advantage
under the critic:

    L_pi = -E[ w log pi(a | s, g) ],  w = min(exp((min_i Q_i(s, a, g) - min_i Q_i(s, a_pi, g)) / lambda), w_max),

a_pi ~ pi(. | s, g), w detached. Settings as CORL's ``algorithms/finetune/awac.py`` (lambda = 0.1,
w_max = 100). torchrl has no AWAC loss; this one is built on :class:`EnsembleSACLoss` for its critic,
target and calls of the networks, and only replaces the backup and the actor's term.
"""

from __future__ import annotations

import torch
from tensordict import TensorDictBase

from torchrl_egrpo.objectives.ensemble_sac import EnsembleSACLoss


class AWACLoss(EnsembleSACLoss):
    """AWAC's critic and advantage-weighted actor on pi_l(a | s, g) and twin Q(s, a, g).

    Args:
        actor_network, qvalue_network: as :class:`EnsembleSACLoss` (the actor must score given actions).

    Keyword Args:
        lam: the advantage temperature lambda (CORL: 0.1).
        max_weight: the weights' cap (CORL: 100).
        **kwargs: :class:`EnsembleSACLoss`'s; the temperature is fixed (AWAC has no entropy term).
    """

    def __init__(self, actor_network, qvalue_network, *, lam: float = 0.1, max_weight: float = 100.0, **kwargs):
        if not lam > 0 or not max_weight > 0:
            raise ValueError(f"AWAC's lambda and max_weight must be > 0, got {lam} and {max_weight}")
        kwargs.update(fixed_alpha=True)
        super().__init__(actor_network, qvalue_network, **kwargs)
        self.lam, self.max_weight = float(lam), float(max_weight)

    def _compute_target_v2(self, tensordict: TensorDictBase) -> torch.Tensor:
        with torch.no_grad():  # SAC's target without -alpha log pi
            next_td = tensordict.get("next")
            action, _ = self.actor_rsample(next_td)
            q = self.critic_values(next_td, action, self.target_qvalue_network_params)
            next_value = q.min(0)[0].unsqueeze(-1)
            return self.value_estimator.value_estimate(tensordict, next_value=next_value).squeeze(-1)

    def advantage_weights(self, tensordict: TensorDictBase) -> tuple[torch.Tensor, torch.Tensor]:
        """(w, log pi(a_pi)): the batch actions' weights and the log-probability of the policy's own draw."""
        with torch.no_grad():
            detached = self._cached_detached_qvalue_params
            q_data = self.critic_values(tensordict, tensordict.get(self.tensor_keys.action), detached).min(0)[0]
            pi_action, log_prob = self.actor_rsample(tensordict)
            q_pi = self.critic_values(tensordict, pi_action, detached).min(0)[0]
            return torch.exp((q_data - q_pi) / self.lam).clamp_max(self.max_weight), log_prob

    def actor_loss(self, tensordict: TensorDictBase) -> tuple[torch.Tensor, dict]:
        weights, log_prob = self.advantage_weights(tensordict)
        log_prob_data = self.actor_log_prob(tensordict, tensordict.get(self.tensor_keys.action))
        loss = self._reduce_loss(-(weights * log_prob_data), tensordict=tensordict)
        return loss, {"log_prob": log_prob, "awac_weight_mean": weights.mean(), "awac_weight_max": weights.max()}

    def sac_losses(self, tensordict: TensorDictBase):
        out, info = super().sac_losses(tensordict)
        out = out.exclude("loss_alpha", "alpha")  # no temperature: SAC's are placeholders here
        for key in ("awac_weight_mean", "awac_weight_max"):
            out.set(key, info[key])
        return out, info


__all__ = ["AWACLoss"]
