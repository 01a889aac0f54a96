"""Evaluation of a goal-reaching policy: success rate on the final goal (SPEC Stage 2)."""

from __future__ import annotations

import torch
from tensordict import TensorDictBase
from torchrl.envs import EnvBase
from torchrl.envs.utils import ExplorationType, set_exploration_type


@torch.no_grad()
def evaluate_success(
    env: EnvBase, policy, max_steps: int, exploration: ExplorationType = ExplorationType.DETERMINISTIC
) -> tuple[dict, TensorDictBase]:
    """Run one episode in each of ``env``'s batched copies, with deterministic actions by default.

    ``exploration=ExplorationType.RANDOM`` samples the policy's actions instead
    (the stochastic policy that collects the training episodes).

    Success is the env's own ``success`` flag on the *final* goal at any step
    of the first episode (the maze envs terminate on success). Returns the
    metrics (``success_rate``, ``episode_steps`` mean, ``episodes``, per-episode ``successes``) and the
    rollout ``[num_envs, max_steps]`` (only the first episode of each copy is
    meaningful after its first ``done``).
    """
    with set_exploration_type(exploration):
        rollout = env.rollout(max_steps, policy, break_when_any_done=False, auto_cast_to_device=False)
    if rollout.ndim == 1:
        rollout = rollout.unsqueeze(0)
    done = rollout.get(("next", "done")).squeeze(-1)
    success = rollout.get(("next", "success")).squeeze(-1)
    # steps of the first episode: those at or before the first done
    first = (done.long().cumsum(-1) - done.long()) == 0
    reached = (success & first).any(-1)
    steps = first.sum(-1).float()
    metrics = {
        "success_rate": int(reached.sum()) / reached.numel(),  # exact (0.9, not float32 0.89999)
        "episode_steps": steps.mean().item(),
        "episodes": int(reached.numel()),
        "successes": reached,  # [num_envs] bool, per episode (for CIs over episodes)
    }
    return metrics, rollout


__all__ = ["evaluate_success"]
