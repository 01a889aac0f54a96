"""GCSL: goal-conditioned supervised learning (Ghosh et al. 2021), a baseline's learner."""

from __future__ import annotations

from collections.abc import Mapping

import torch
from tensordict import TensorDictBase

from torchrl_egrpo.learners.optim import adam


class GCSLLearner:
    """Goal-conditioned supervised learning: maximise log pi(a | s, g) on hindsight-relabelled goals.

    The batch's goal (``subgoal``) is a state the agent reached later in the
    same episode (``HindsightReplayBuffer(her_ratio=1, offsets="future")``),
    so the stored action is a good action for it (Ghosh et al. 2021). The
    tanh-Gaussian actor is fitted by maximum likelihood; actions are kept
    just inside the bounds, where the tanh's inverse is finite.

    What :class:`~torchrl_egrpo.learners.loop.OnlineLoop` and the recipes use of
    :class:`~torchrl_egrpo.learners.online.OnlineLearner`: ``update(batch)``, ``actor``,
    ``updates``, ``guide_coef`` (0) and ``state_dict`` / ``load_state_dict``; it has no ``loss``.
    """

    guide_coef = 0.0

    def __init__(self, actor, lr: float = 3e-4, action_margin: float = 1e-3):
        self.actor = actor
        self.device = next(actor.parameters()).device  # where the update batches go (the loop moves them)
        self.optim = adam(actor.parameters(), lr=lr)
        spec = actor.spec["action"] if "action" in actor.spec.keys() else actor.spec
        low, high = spec.space.low, spec.space.high
        span = high - low
        self._low, self._high = low + action_margin * span, high - action_margin * span
        self.updates = 0

    def update(self, batch: TensorDictBase) -> dict[str, float]:
        dist = self.actor.get_dist(batch)
        action = batch.get("action").clamp(self._low, self._high)
        loss = -dist.log_prob(action).mean()
        if not torch.isfinite(loss):
            raise FloatingPointError(f"non-finite GCSL loss ({float(loss)}) at online update {self.updates + 1}")
        self.optim.zero_grad(set_to_none=True)
        loss.backward()
        self.optim.step()
        self.updates += 1
        return {"loss_actor": float(loss.detach())}

    def state_dict(self) -> dict:
        return {"actor": self.actor.state_dict(), "optim": self.optim.state_dict(), "updates": self.updates}

    def load_state_dict(self, state: Mapping) -> None:
        self.actor.load_state_dict(state["actor"])
        self.optim.load_state_dict(state["optim"])
        self.updates = int(state["updates"])


__all__ = ["GCSLLearner"]
