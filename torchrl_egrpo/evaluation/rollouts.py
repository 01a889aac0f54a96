"""Evaluation of a goal-reaching policy: success rate on the final goal (paper Sec. 5; App. B), and how far
towards it the policy got (``progress``), which still tells methods apart on tasks none solves yet."""

from __future__ import annotations

import warnings
from collections.abc import Callable, Sequence

import numpy as np
import torch
from tensordict import TensorDictBase
from torchrl.envs import EnvBase
from torchrl.envs.utils import ExplorationType, set_exploration_type

Distance = Callable[[np.ndarray, np.ndarray], np.ndarray]


def euclidean(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    return np.linalg.norm(np.asarray(a, float) - np.asarray(b, float), axis=-1)


def progress_from_distances(d0: np.ndarray, d: np.ndarray, reached: np.ndarray) -> np.ndarray:
    """``1 - min_t d_t / d0`` over the last axis of ``d``, clipped to [0, 1]; 1 where ``reached``
    or where the start is the goal."""
    with np.errstate(divide="ignore", invalid="ignore"):
        progress = np.where(d0 > 1e-6, 1.0 - d.min(-1) / d0, 1.0)
    return np.where(reached, 1.0, np.clip(progress, 0.0, 1.0))


def goal_progress(
    rollout: TensorDictBase,
    first: torch.Tensor,
    reached: torch.Tensor,
    distance: Distance = euclidean,
    achieved_key: str = "achieved_goal",
    goal_key: str = "desired_goal",
) -> torch.Tensor:
    """Per episode: ``1 - min_t d(achieved_t, g) / d(achieved_0, g)``, clipped to [0, 1], 1 when reached.

    ``rollout`` is ``[num_envs, T]``, ``first`` marks the steps of each copy's
    first episode and ``reached`` its success. ``distance`` maps two ``[..., d]``
    arrays of goal-space points to distances: Euclidean by default; the maze
    recipes pass the maze's shortest-path distance
    (:meth:`~torchrl_egrpo.envs.mazes.MazeLayout.geodesic_distance`), since in a
    maze the Euclidean distance can grow on the way to the goal. An episode that
    starts at its goal counts as 1.
    """
    start = rollout.get(achieved_key)[:, 0].numpy()
    goal = rollout.get(goal_key)[:, 0].numpy()
    path = rollout.get(("next", achieved_key)).numpy()
    d0 = distance(start, goal)
    d = distance(path, goal[:, None, :])
    d = np.where(first.numpy(), d, np.inf)
    return torch.as_tensor(progress_from_distances(d0, d, reached.numpy()), dtype=torch.float32)


def first_episodes(env: EnvBase, policy, max_steps: int) -> TensorDictBase:
    """Step ``env``'s batched copies with ``policy`` (None: random actions) until each has ended its first
    episode, or for ``max_steps``: the rollout ``[*batch, T]``, ``T <= max_steps``.

    What :meth:`EnvBase.rollout` with ``break_when_any_done=False`` does (a copy that is done is
    reset and goes on), but it stops once every copy is done at least once: an evaluation reads
    only first episodes, and ``rollout`` would step every copy for ``max_steps`` however early
    they all succeed. (TorchRL's ``break_when_all_done`` stops there too, but through partial
    steps, which the goal envs' transforms do not take.) A policy on another device than the
    env gets each step's data moved to it and its actions moved back.
    """
    parameter = next(policy.parameters(), None) if isinstance(policy, torch.nn.Module) else None
    env_device = env.device or torch.device("cpu")
    policy_device = parameter.device if parameter is not None and parameter.device != env_device else None
    td = env.reset()
    ended = torch.zeros(env.batch_size, dtype=torch.bool, device=env_device)
    steps = []
    for _ in range(max_steps):
        if policy is None:
            td = env.rand_action(td)
        elif policy_device is not None:
            td = td.update(policy(td.to(policy_device)).to(env_device))
        else:
            td = policy(td)
        out, td = env.step_and_maybe_reset(td)
        steps.append(out)
        ended |= out.get(("next", "done")).reshape(env.batch_size)
        if bool(ended.all()):
            break
    return torch.stack(steps, len(env.batch_size))


@torch.no_grad()
def evaluate_success(
    env: EnvBase,
    policy,
    max_steps: int,
    exploration: ExplorationType = ExplorationType.DETERMINISTIC,
    distance: Distance | None = euclidean,
    step_means: Sequence[str] = (),
) -> tuple[dict, TensorDictBase]:
    """Run one episode in each of ``env``'s batched copies, with deterministic actions by default.

    ``exploration=ExplorationType.RANDOM`` samples the policy's actions instead
    (the stochastic policy that collects the training episodes).

    Success is the env's own ``success`` flag on the *final* goal at any step
    of the first episode (the maze envs terminate on success). Returns the
    metrics (``success_rate``, ``episode_steps`` mean, ``episodes``, per-episode ``successes``,
    and ``progress``: the mean of :func:`goal_progress` under ``distance``, nan
    when ``distance`` is None or the env has no goal keys), the mean of each ``step_means`` key the rollout
    has over the first episodes' steps (what the policy wrote each step: which policy acted, say), and the rollout
    ``[num_envs, T]`` of :func:`first_episodes`: it ends when every copy has ended its first
    episode (or at ``max_steps``), and only the first episode of each copy is meaningful after
    its first ``done``.
    """
    with set_exploration_type(exploration):
        rollout = first_episodes(env, policy, max_steps)
    if rollout.ndim == 1:
        rollout = rollout.unsqueeze(0)
    done = rollout.get(("next", "done")).squeeze(-1)
    success = rollout.get(("next", "success")).squeeze(-1)
    # steps of the first episode: those at or before the first done
    first = (done.long().cumsum(-1) - done.long()) == 0
    reached = (success & first).any(-1)
    steps = first.sum(-1).float()
    progress = float("nan")
    if distance is not None and "achieved_goal" in rollout.keys() and "desired_goal" in rollout.keys():
        try:
            progress = goal_progress(rollout, first, reached, distance).mean().item()
        except ValueError as err:  # e.g. a maze distance for a point it does not know
            warnings.warn(f"evaluate_success: no progress metric ({err})", stacklevel=2)
    metrics = {
        "success_rate": int(reached.sum()) / reached.numel(),  # exact (0.9, not float32 0.89999)
        "episode_steps": steps.mean().item(),
        "episodes": int(reached.numel()),
        "successes": reached,  # [num_envs] bool, per episode (for CIs over episodes)
        "progress": progress,
    }
    for key in step_means:
        if key in rollout.keys():
            metrics[key] = rollout.get(key).reshape(first.shape).float()[first].mean().item()
    return metrics, rollout


__all__ = ["evaluate_success", "first_episodes", "goal_progress", "progress_from_distances", "euclidean"]
