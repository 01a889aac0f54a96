"""AntMaze observation datasets, made the way D4RL's were: a waypoint planner and an ant controller.

The planner is PointMaze's (:meth:`~torchrl_egrpo.data.pointmaze.WaypointController.waypoint`:
exact BFS over maze cells, the next cell's jittered centre, the goal itself in
its cell). The ant controller (:class:`~torchrl_egrpo.data.controllers.AntController`,
trained by ``egrpo-ant-controller``) walks to that waypoint, with Gaussian
action noise of std ``action_noise`` (D4RL: 0.2). Each episode starts in a
random free cell; its goal cell is drawn from the ``play`` goal set (fixed
cells) or from every free cell (``diverse``), and a new one is drawn each time
the ant gets within 0.5 of the goal (D4RL's procedure). Episodes last
``episode_length`` steps (paper scale: 1000) unless the ant flips (below), and
are truncated, not terminated.

Recorded per step: ``observation`` (the 29-d ant state, torso x, y first),
``achieved_goal`` (x, y), ``desired_goal``, the action, the sparse reward and
``infos["success"]``. An ant that flips onto its back ends its episode there
(``end_on_flip``, our choice: an ant on its back never gets up, and D4RL kept
such ants to their episode's end, which ``end_on_flip=False`` does too).
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
from tqdm.auto import tqdm

from torchrl_egrpo.data.pointmaze import GoalCells, MazeDataMixin, WaypointController, move_goal, truncated_episode
from torchrl_egrpo.envs.ant import controller_input, torso_upside_down
from torchrl_egrpo.envs.antmaze import ANTMAZE_SCALING, make_antmaze_env


@dataclass
class AntMazeDataConfig(MazeDataMixin):
    """Generator parameters (all stored in the dataset metadata).

    Attributes:
        maze: built-in maze name (``umaze``, ``medium``, ``large``, ``ultra``) or the label of ``maze_map``.
        maze_map: an explicit map (``1`` wall, ``0`` free); ``None`` uses ``maze``.
        variant: ``play`` (goals from a fixed cell set) or ``diverse`` (any free cell).
        num_steps: total env steps (rounded up to whole episodes).
        episode_length: steps per episode (paper scale 1000).
        action_noise: std of the Gaussian noise on the controller's actions (D4RL 0.2).
        waypoint_jitter: waypoints within +-jitter (cell units) of the next cell's centre.
        controller: path of the ant controller (``None``: the committed one).
        end_on_flip: end an episode (truncated) the step the ant lands on its back and
            start the next in a new cell, so the data holds ``num_steps`` steps of a
            walking ant; ``False`` keeps the ant on its back to the episode's end (D4RL).
        seed: seeds the env and the generator's random stream.
    """

    maze: str = "umaze"
    maze_map: list | None = None
    variant: str = "diverse"
    num_steps: int = 100_000
    episode_length: int = 1000
    action_noise: float = 0.2
    waypoint_jitter: float = 0.2
    controller: str | None = None
    end_on_flip: bool = True
    seed: int = 0
    show_progress: bool = True
    env_id: str = field(default="AntMaze_UMaze-v5")

    scaling = ANTMAZE_SCALING

    def __post_init__(self):
        self.check()


def generate_antmaze_episodes(cfg: AntMazeDataConfig, controller=None):
    """Roll out the planner and the noisy ant controller; returns ``(episodes, stats, env)``.

    ``controller``: an :class:`~torchrl_egrpo.data.controllers.AntController`
    (default: loaded from ``cfg.controller``). ``stats``: goals reached, episodes,
    steps, the share of steps with the ant on its back and, for a loaded
    controller, its identity (``controller_sha256``, ``controller_env_steps``).
    """
    from torchrl_egrpo.data.controllers import AntController

    policy = controller if controller is not None else AntController.load(cfg.controller)
    layout = cfg.layout()
    env = make_antmaze_env(layout.maze_map, cfg.env_id, cfg.episode_length, continuing=True)
    inner = env.unwrapped
    rng = np.random.default_rng(cfg.seed)
    planner = WaypointController(layout, cfg, rng)
    goals = GoalCells(layout, cfg.variant, rng)
    L = cfg.episode_length
    episodes, reached_per_episode, flipped_steps = [], [], 0

    bar = tqdm(
        total=cfg.num_episodes * L,
        desc=f"antmaze-{layout.name}-{cfg.variant}",
        unit="step",
        disable=not cfg.show_progress,
    )
    total, steps, ep, flip_ends = cfg.num_episodes * L, 0, 0, 0
    while steps < total:
        obs, info, goal = goals.reset(env, cfg.seed if ep == 0 else None)
        planner.reset()
        noise = rng.normal(0.0, cfg.action_noise, size=(L, env.action_space.shape[0]))
        length = min(L, total - steps)
        ob = np.empty((L + 1, obs["observation"].shape[-1]))
        ag, dg = np.empty((L + 1, 2)), np.empty((L + 1, 2))
        act = np.empty((L, env.action_space.shape[0]), dtype=np.float32)
        rew = np.empty(L)
        success = np.zeros(L + 1, dtype=bool)
        ob[0], ag[0], dg[0], success[0] = (
            obs["observation"],
            obs["achieved_goal"],
            obs["desired_goal"],
            info["success"][0],
        )
        reached = 0
        for t in range(length):
            x, y = ob[t, 0], ob[t, 1]
            waypoint = np.array(planner.waypoint(x, y, goal, inner.goal))
            ant_obs, target = controller_input(ob[t], waypoint)
            a = np.clip(policy.act(ant_obs, target) + noise[t], -1.0, 1.0)
            obs, r, _, _, info = env.step(a)
            act[t], rew[t] = a, r
            ob[t + 1], ag[t + 1], dg[t + 1] = obs["observation"], obs["achieved_goal"], obs["desired_goal"]
            success[t + 1] = info["success"][0]
            flipped = bool(torso_upside_down(ob[t + 1]))
            flipped_steps += int(flipped)
            if success[t + 1]:
                reached += 1
                goal = goals.draw(goal)
                move_goal(inner, layout, goal)
                planner.reset()
            if flipped and cfg.end_on_flip:
                length, flip_ends = t + 1, flip_ends + 1
                break
        bar.update(length)
        reached_per_episode.append(reached)
        bar.set_postfix(goals_reached=sum(reached_per_episode), flips=flip_ends)
        observations = {"observation": ob, "achieved_goal": ag, "desired_goal": dg}
        observations = {k: v[: length + 1] for k, v in observations.items()}
        episodes.append(truncated_episode(ep, observations, act[:length], rew[:length], success[: length + 1]))
        ep, steps = ep + 1, steps + length
    bar.close()
    stats = {
        "goals_reached": int(sum(reached_per_episode)),
        "episodes": len(episodes),
        "steps": steps,
        "flipped_share": flipped_steps / steps,
        "episodes_ended_on_flip": flip_ends,
        **getattr(policy, "identity", {}),  # the controller's sha256 prefix and training steps, when loaded
    }
    return episodes, stats, env


__all__ = ["AntMazeDataConfig", "generate_antmaze_episodes"]
