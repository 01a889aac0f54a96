"""PointMaze observation datasets, generated the way D4RL's maze2d data was made.

A planner over maze cells (exact BFS, :class:`~torchrl_egrpo.envs.mazes.MazeLayout`)
gives the next waypoint toward the current goal; a PD controller follows it::

    a = clip(p_gain * (waypoint - xy) + d_gain * velocity + N(0, noise_std^2), -1, 1)

with ``p_gain = 10``, ``d_gain = -1`` and ``noise_std = 0.5`` (D4RL maze2d), and
each waypoint jittered inside its cell. The task continues: when the current
goal is reached (the env's ``info["success"]``, distance <= 0.45) a new goal
cell is drawn, from the fixed ``play`` goal set or from all free cells
(``diverse``). Episodes have a fixed length and are truncated, not terminated.

The env is gymnasium-robotics' ``PointMaze_*-v3`` built through ``gym.make``
with the layout's ``maze_map``, so any map works and Minari records an env
spec that ``MinariDataset.recover_environment()`` rebuilds.
"""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass, field

import gymnasium as gym
import numpy as np
from tqdm.auto import tqdm

from torchrl_egrpo.envs.mazes import MazeLayout

VARIANTS = ("play", "diverse")


class MazeDataMixin:
    """What the maze dataset configs share: their checks, episode count, layout and metadata.

    A subclass is a dataclass with ``maze``, ``maze_map``, ``variant``, ``num_steps``,
    ``episode_length``, ``action_noise``, ``waypoint_jitter`` and ``show_progress``;
    ``scaling`` is its maze's cell size.
    """

    scaling = 1.0

    def check(self) -> None:
        if self.variant not in VARIANTS:
            raise ValueError(f"variant must be one of {VARIANTS}, got {self.variant!r}")
        if self.episode_length < 2:
            raise ValueError(f"episode_length must be >= 2, got {self.episode_length}")
        if self.num_steps < self.episode_length:
            raise ValueError(
                f"num_steps ({self.num_steps}) must cover at least one episode of episode_length={self.episode_length}"
            )
        if self.action_noise < 0 or not 0 <= self.waypoint_jitter < 0.5:
            raise ValueError(
                f"action_noise must be >= 0 and waypoint_jitter in [0, 0.5), got {self.action_noise}, {self.waypoint_jitter}"
            )

    @property
    def num_episodes(self) -> int:
        return math.ceil(self.num_steps / self.episode_length)

    def layout(self) -> MazeLayout:
        return MazeLayout.from_name(self.maze, self.maze_map, scaling=self.scaling)

    def to_dict(self) -> dict:
        d = asdict(self)
        d.pop("show_progress")
        d["maze_map"] = self.layout().maze_map
        return d


@dataclass
class PointMazeDataConfig(MazeDataMixin):
    """Generator parameters (all stored in the dataset metadata).

    Attributes:
        maze: built-in maze name, or the label of ``maze_map``.
        maze_map: an explicit map (``1`` wall, ``0`` free); ``None`` uses ``maze``.
        variant: ``play`` (goals from a fixed cell set) or ``diverse`` (any free cell).
        num_steps: total environment steps (rounded up to whole episodes).
        episode_length: steps per episode (D4RL/Minari: umaze 300, medium 600, large 800).
        p_gain, d_gain: PD controller gains.
        action_noise: std of the Gaussian noise added to each action.
        waypoint_jitter: waypoints are drawn uniformly within +-jitter (in cell
            units) of the next cell's centre, redrawn when the waypoint cell changes.
        seed: seeds the env and the generator's own random stream.
        show_progress: show a tqdm progress bar.
    """

    maze: str = "umaze"
    maze_map: list | None = None
    variant: str = "diverse"
    num_steps: int = 100_000
    episode_length: int = 300
    p_gain: float = 10.0
    d_gain: float = -1.0
    action_noise: float = 0.5
    waypoint_jitter: float = 0.2
    seed: int = 0
    show_progress: bool = True
    env_id: str = field(default="PointMaze_UMaze-v3")

    def __post_init__(self):
        self.check()


def make_pointmaze_env(
    layout: MazeLayout, episode_length: int, env_id: str = "PointMaze_UMaze-v3", **kwargs
) -> gym.Env:
    """``gym.make`` of a continuing PointMaze task on ``layout``'s map."""
    import gymnasium_robotics  # noqa: F401  (registers the PointMaze ids)

    return gym.make(
        env_id,
        maze_map=layout.maze_map,
        continuing_task=True,
        reset_target=False,
        max_episode_steps=episode_length,
        **kwargs,
    )


class WaypointController:
    """PD controller toward the next BFS waypoint (see module docstring).

    Runs once per env step, so it works on Python floats and precomputed
    tables rather than small numpy arrays: at ~30k env steps/s, a handful of
    2-element numpy calls would cost as much as the MuJoCo step itself.
    :meth:`waypoint` alone is the planner the AntMaze generator follows with its ant controller.

    ``cfg``: has ``waypoint_jitter`` (and ``p_gain``, ``d_gain`` for the PD action).
    """

    def __init__(self, layout: MazeLayout, cfg, rng: np.random.Generator):
        self.layout, self.cfg, self.rng = layout, cfg, rng
        self._grid = layout._index_grid.tolist()
        self._next_hop = layout.next_hop.tolist()
        self._centers = layout.centers.tolist()
        self._half_w = layout.n_cols / 2 * layout.scaling
        self._half_h = layout.n_rows / 2 * layout.scaling
        self._wp_cell = -1
        self._wp = (0.0, 0.0)
        self._last_cell = 0

    def reset(self) -> None:
        self._wp_cell = -1

    def cell(self, x: float, y: float) -> int:
        s = self.layout.scaling
        r, c = int((self._half_h - y) // s), int((x + self._half_w) // s)
        if 0 <= r < self.layout.n_rows and 0 <= c < self.layout.n_cols:
            return self._grid[r][c]
        return -1

    def waypoint(self, x: float, y: float, goal_cell: int, goal_xy: np.ndarray) -> tuple[float, float]:
        """The point to head for from ``(x, y)``: the goal in its cell, else the next cell's (jittered) centre."""
        cell = self.cell(x, y)
        if cell < 0:  # numerically on a wall boundary: keep planning from the last cell
            cell = self._last_cell
        self._last_cell = cell
        if cell == goal_cell:
            return tuple(goal_xy.tolist())
        nxt = self._next_hop[cell][goal_cell]
        if nxt != self._wp_cell:
            self._wp_cell = nxt
            jitter = self.cfg.waypoint_jitter
            jx, jy = self.rng.uniform(-jitter, jitter, size=2).tolist()
            cx, cy = self._centers[nxt]
            self._wp = (cx + jx * self.layout.scaling, cy + jy * self.layout.scaling)
        return self._wp

    def __call__(self, obs: np.ndarray, goal_cell: int, goal_xy: np.ndarray, noise: np.ndarray) -> np.ndarray:
        x, y, vx, vy = obs[:4].tolist()
        tx, ty = self.waypoint(x, y, goal_cell, goal_xy)
        p, d = self.cfg.p_gain, self.cfg.d_gain
        nx, ny = noise.tolist()
        ax = p * (tx - x) + d * vx + nx
        ay = p * (ty - y) + d * vy + ny
        return np.array([min(1.0, max(-1.0, ax)), min(1.0, max(-1.0, ay))])


def move_goal(maze_env, layout: MazeLayout, cell: int) -> None:
    """Put a gymnasium-robotics maze env's goal in free cell ``cell`` (with the env's own position noise)."""
    maze_env.goal = maze_env.add_xy_position_noise(layout.cell_center(layout.free_cells[cell]))
    maze_env.update_target_site_pos()


def truncated_episode(episode_id: int, observations: dict, actions, rewards, success):
    """A Minari ``EpisodeBuffer`` of a fixed-length episode that its step limit ended (never terminated)."""
    from minari.data_collector import EpisodeBuffer

    length = len(actions)
    truncations = np.zeros(length, dtype=bool)
    truncations[-1] = True
    return EpisodeBuffer(
        id=episode_id,
        observations=observations,
        actions=actions,
        rewards=rewards,
        terminations=np.zeros(length, dtype=bool),
        truncations=truncations,
        infos={"success": success},
    )


class GoalCells:
    """A data variant's goal cells and the generators' episode starts (PointMaze and AntMaze alike).

    ``play``: the layout's fixed goal set; ``diverse``: every free cell. Each episode
    starts in a uniform free cell with a goal cell other than it; :meth:`draw` gives the
    next goal once one is reached.
    """

    def __init__(self, layout: MazeLayout, variant: str, rng: np.random.Generator):
        self.layout, self.rng = layout, rng
        self.cells = (
            [layout.cell_index[c] for c in layout.play_goal_cells]
            if variant == "play"
            else list(range(layout.num_free_cells))
        )

    def draw(self, exclude: int) -> int:
        choices = [g for g in self.cells if g != exclude] or self.cells
        return int(choices[self.rng.integers(len(choices))])

    def reset(self, env, seed: int | None):
        """Reset ``env`` onto a random start cell and a goal cell; returns ``(obs, info, goal cell)``."""
        start = int(self.rng.integers(self.layout.num_free_cells))
        goal = self.draw(start)
        cells = self.layout.free_cells
        obs, info = env.reset(
            seed=seed, options={"reset_cell": np.array(cells[start]), "goal_cell": np.array(cells[goal])}
        )
        return obs, info, goal


def generate_pointmaze_episodes(cfg: PointMazeDataConfig):
    """Roll out the noisy waypoint controller; returns ``(episodes, stats, env)``.

    ``episodes`` is a list of :class:`minari.data_collector.EpisodeBuffer` with
    D4RL-schema dict observations (``observation`` 4-d, ``achieved_goal`` and
    ``desired_goal`` 2-d), the actions, the env's sparse rewards, and
    ``infos["success"]``. ``stats`` counts the goals reached.
    """
    layout = cfg.layout()
    env = make_pointmaze_env(layout, cfg.episode_length, cfg.env_id)
    inner = env.unwrapped
    rng = np.random.default_rng(cfg.seed)
    controller = WaypointController(layout, cfg, rng)
    goals = GoalCells(layout, cfg.variant, rng)
    L = cfg.episode_length
    episodes, successes_per_episode = [], []
    pbar = tqdm(
        total=cfg.num_episodes * L,
        desc=f"pointmaze-{layout.name}-{cfg.variant}",
        unit="step",
        disable=not cfg.show_progress,
    )

    for ep in range(cfg.num_episodes):
        obs, info, goal = goals.reset(env, cfg.seed if ep == 0 else None)
        controller.reset()
        noise = rng.normal(0.0, cfg.action_noise, size=(L, 2))
        ob = np.empty((L + 1, 4))
        ag = np.empty((L + 1, 2))
        dg = np.empty((L + 1, 2))
        act = np.empty((L, 2), dtype=np.float32)
        rew = np.empty(L)
        success = np.zeros(L + 1, dtype=bool)
        ob[0], ag[0], dg[0], success[0] = obs["observation"], obs["achieved_goal"], obs["desired_goal"], info["success"]
        reached = 0
        for t in range(L):
            a = controller(ob[t], goal, inner.goal, noise[t])
            obs, r, _, _, info = env.step(a)
            act[t], rew[t] = a, r
            ob[t + 1], ag[t + 1], dg[t + 1], success[t + 1] = (
                obs["observation"],
                obs["achieved_goal"],
                obs["desired_goal"],
                info["success"],
            )
            if info["success"]:
                reached += 1
                goal = goals.draw(goal)
                move_goal(inner, layout, goal)
                controller.reset()
        pbar.update(L)
        pbar.set_postfix(goals_reached=sum(successes_per_episode) + reached)
        successes_per_episode.append(reached)
        episodes.append(
            truncated_episode(ep, {"observation": ob, "achieved_goal": ag, "desired_goal": dg}, act, rew, success)
        )
    pbar.close()
    stats = {"goals_reached": int(sum(successes_per_episode)), "episodes": len(episodes), "steps": len(episodes) * L}
    return episodes, stats, env
