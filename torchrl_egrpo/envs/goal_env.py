"""Goal-conditioned TorchRL environments for the online stage (paper Sec. 4.2; tasks of Sec. 5 and App. D).

Every env produced here has the same TensorDict layout, whatever the task:

- ``observation`` (float32): the state the agent sees,
- ``achieved_goal`` / ``desired_goal`` (float32): goal-space position now / target,
- ``success`` (bool, ``[1]``): the env's own success test (PointMaze: within
  0.45 of the goal), read from gymnasium's ``info``,
- ``done`` / ``terminated`` / ``truncated``: the episode ends at success or
  after ``max_episode_steps``.

PointMaze: each episode starts on an evaluation task: a fixed start cell and goal cell
(:attr:`MazeLayout.eval_tasks`: the long-horizon pairs D4RL and OGBench
evaluate). The start is jittered within its cell by PointMaze's own reset
noise. Training and evaluation use the same tasks: EGR-PO learns one hard
task online, helped by the prior observations.

Fetch and SawyerReach (:mod:`torchrl_egrpo.envs.manipulation`): training episodes draw the
env's own random goals and end on success, as in the mazes; ``evaluation=True`` gives
fixed evaluation tasks (reset seeds :data:`~torchrl_egrpo.envs.manipulation.EVAL_TASK_SEEDS`)
that run their full 50 steps, so a batched evaluation covers the same tasks each time.

Example:
    >>> from torchrl.envs.utils import check_env_specs
    >>> env = make_goal_env("pointmaze_umaze", num_envs=2, seed=0)
    >>> check_env_specs(env)
    >>> env.rollout(3)["next", "achieved_goal"].shape
    torch.Size([2, 3, 2])
"""

from __future__ import annotations

from collections.abc import Sequence

import gymnasium as gym
import numpy as np
import torch
from torchrl.data import Categorical
from torchrl.envs import DoubleToFloat, EnvBase, GymWrapper, SerialEnv, TransformedEnv
from torchrl.envs.libs.gym import default_info_dict_reader

from torchrl_egrpo.envs.antmaze import ANTMAZE_BENCHMARKS, ANTMAZE_SCALING, make_antmaze_env
from torchrl_egrpo.envs.manipulation import (
    EVAL_TASK_SEEDS,
    MANIPULATION_BENCHMARKS,
    GoalTaskWrapper,
    eval_task_seeds,
    goal_space_dims,
    make_manipulation_env,
)
from torchrl_egrpo.envs.mazes import MAZE_MAPS, MazeLayout, MazeTask, scaled_offline_defaults

# benchmark name -> (maze name, gymnasium-robotics id, max episode steps); the
# step limits are gymnasium-robotics' own for these maps (giant/ultra: OGBench's 1000).
POINTMAZE_BENCHMARKS = {
    "pointmaze_umaze": ("umaze", "PointMaze_UMaze-v3", 300),
    "pointmaze_medium": ("medium", "PointMaze_Medium-v3", 600),
    "pointmaze_large": ("large", "PointMaze_Large-v3", 800),
    "pointmaze_giant": ("giant", "PointMaze_Large-v3", 1000),
    "pointmaze_ultra": ("ultra", "PointMaze_Large-v3", 1000),
}


class MazeTaskWrapper(gym.Wrapper):
    """Reset every episode onto one of ``tasks`` (start cell, goal cell), in turn.

    gymnasium-robotics' maze envs take ``options={"reset_cell", "goal_cell"}``
    on reset; this wrapper supplies them (and reports ``info["success"]`` as an array) so that a TorchRL wrapper (or a
    collector, which resets without options) always lands on a task.
    ``offset`` shifts which task a copy starts with, so batched copies spread
    over several tasks. A seeded reset (TorchRL's ``set_seed`` makes one) starts the cycle
    again from ``offset``: an env seeded the same way runs the same tasks in the same order,
    however many episodes it ran before (an evaluation env reseeded before each evaluation).
    """

    def __init__(self, env: gym.Env, tasks: Sequence[MazeTask], offset: int = 0):
        super().__init__(env)
        if not tasks:
            raise ValueError("MazeTaskWrapper needs at least one task")
        self.tasks = list(tasks)
        self.offset = int(offset)
        self._next = self.offset

    def reset(self, *, seed=None, options=None):
        options = dict(options or {})
        if seed is not None:
            self._next = self.offset
        if "reset_cell" not in options:
            task = self.tasks[self._next % len(self.tasks)]
            self._next += 1
            options["reset_cell"] = np.array(task.start)
            options["goal_cell"] = np.array(task.goal)
        obs, info = self.env.reset(seed=seed, options=options)
        return obs, self._info(info)

    def step(self, action):
        obs, reward, terminated, truncated, info = self.env.step(action)
        return obs, reward, terminated, truncated, self._info(info)

    @staticmethod
    def _info(info: dict) -> dict:
        # gymnasium-robotics reports success as a Python bool; TorchRL's info reader wants arrays
        return {**info, "success": np.array([bool(info.get("success", False))])}


BENCHMARK_FAMILIES = {
    **{name: "pointmaze" for name in POINTMAZE_BENCHMARKS},
    **{name: "antmaze" for name in ANTMAZE_BENCHMARKS},
    **{name: name.split("_")[0] for name in MANIPULATION_BENCHMARKS},  # fetch, sawyer
}
# the benchmark families (each with its env and its data generator), and those that are mazes
FAMILIES = tuple(dict.fromkeys(BENCHMARK_FAMILIES.values()))
MAZE_FAMILIES = ("pointmaze", "antmaze")


def _unknown(benchmark: str) -> ValueError:
    return ValueError(f"unknown benchmark {benchmark!r}; choose from {sorted(BENCHMARK_FAMILIES)}")


def benchmark_family(benchmark: str) -> str:
    """``"pointmaze"``, ``"antmaze"``, ``"fetch"`` or ``"sawyer"``."""
    try:
        return BENCHMARK_FAMILIES[benchmark]
    except KeyError:
        raise _unknown(benchmark) from None



def is_maze(benchmark: str, family: str | None = None) -> bool:
    """Whether the benchmark is a maze (PointMaze, AntMaze): it has a :class:`MazeLayout`, cells and geodesic distances.

    ``family`` answers for a benchmark this module does not know (a config's own
    ``benchmark.family``, e.g. a new maze for the data apps); else the benchmark's own.
    """
    return (family if family is not None else benchmark_family(benchmark)) in MAZE_FAMILIES


def achieved_goal_dims(benchmark: str, goal_space: str | None = None) -> tuple[int, ...]:
    """The observation dims that are the achieved goal (PointMaze: x, y = observation[:2]).

    What turns a state into a goal, for methods whose subgoals are states (RIS).
    FetchReach: the gripper position (0:3); FetchPickAndPlace: the object's (3:6);
    SawyerReach: the whole 3-d state (the end-effector position). ``goal_space``: another goal space's
    (:data:`~torchrl_egrpo.envs.manipulation.GOAL_SPACES`; FetchPickAndPlace's ``gripper_object``: 0:6).
    """
    if is_maze(benchmark):
        if goal_space not in (None, "achieved"):
            raise ValueError(f"{benchmark}'s goals are positions in its maze, not goal_space={goal_space!r}")
        return (0, 1)
    space = goal_space_dims(benchmark, goal_space)
    return MANIPULATION_BENCHMARKS[benchmark][2] if space is None else tuple(space[0])


def default_episode_steps(benchmark: str) -> int:
    """The benchmark's episode step limit (the env's own; PointMaze giant / ultra: OGBench's 1000)."""
    if benchmark_family(benchmark) == "pointmaze":
        return POINTMAZE_BENCHMARKS[benchmark][2]
    if benchmark_family(benchmark) == "antmaze":
        return ANTMAZE_BENCHMARKS[benchmark][2]
    return MANIPULATION_BENCHMARKS[benchmark][1]


def benchmark_layout(benchmark: str, maze_map: Sequence[Sequence[int]] | None = None) -> MazeLayout:
    """The maze's layout. AntMaze: 4 m cells, and one evaluation task, D4RL's (the layout's first)."""
    family = benchmark_family(benchmark)
    if family == "antmaze":
        layout = MazeLayout.from_name(ANTMAZE_BENCHMARKS[benchmark][0], maze_map, scaling=ANTMAZE_SCALING)
        layout.eval_tasks = layout.eval_tasks[:1]
        return layout
    if family != "pointmaze":
        raise ValueError(f"benchmark {benchmark!r} is not a maze: it has no layout")
    return MazeLayout.from_name(POINTMAZE_BENCHMARKS[benchmark][0], maze_map)


def run_benchmark_name(benchmark: str, maze: str | None = None, maze_map=None) -> str:
    """The benchmark's part of a run's name: ``benchmark``, or ``benchmark-maze`` on another map.

    A maze benchmark runs on another map when it is given a ``maze_map`` or
    another built-in ``maze``; its runs (and their directories) must not be
    taken for the benchmark's own.
    """
    own = benchmark.split("_", 1)[1] if benchmark.startswith(("pointmaze_", "antmaze_")) else None
    if maze is None or (maze_map is None and maze == own):
        return benchmark
    return f"{benchmark}-{maze}"


def map_setting(key: str, own, benchmark: str, maze_map=None):
    """A maze benchmark's offline setting ``key``: its ``own`` value on its own map, else the value scaled
    to ``maze_map``'s size (:func:`~torchrl_egrpo.envs.mazes.scaled_offline_defaults`). The resolver
    ``egrpo_for_map`` of the benchmark configs: a custom map does not inherit the base benchmark's budget."""
    if maze_map is None:
        return own
    from omegaconf import ListConfig, OmegaConf

    rows = OmegaConf.to_container(maze_map) if isinstance(maze_map, ListConfig) else maze_map
    defaults = scaled_offline_defaults(benchmark_layout(benchmark, rows))
    if key not in defaults:
        raise ValueError(f"no map-scaled default for {key!r}; known: {sorted(defaults)}")
    return defaults[key]


def _gym_maker(benchmark, family, steps, maze_map, tasks, evaluation, eval_tasks, goal_space):
    """``make_gym(offset)``: copy ``offset``'s gym env of :func:`make_goal_env` (its arguments)."""
    if eval_tasks is not None and is_maze(benchmark, family):
        raise ValueError(f"{benchmark}'s evaluation tasks are its maze's (tasks=...), not eval_tasks={eval_tasks}")
    achieved_goal_dims(benchmark, goal_space)  # a goal space the benchmark has
    if family == "antmaze":
        layout = benchmark_layout(benchmark, maze_map)
        env_id = ANTMAZE_BENCHMARKS[benchmark][1]
        task_list = list(tasks) if tasks is not None else list(layout.eval_tasks)

        def make_gym(offset: int) -> gym.Env:
            return MazeTaskWrapper(make_antmaze_env(layout.maze_map, env_id, steps), task_list, offset)
    elif family == "pointmaze":
        layout = benchmark_layout(benchmark, maze_map)
        env_id = POINTMAZE_BENCHMARKS[benchmark][1]
        task_list = list(tasks) if tasks is not None else list(layout.eval_tasks)

        def make_gym(offset: int) -> gym.Env:
            import gymnasium_robotics  # noqa: F401  (registers the maze ids)

            env = gym.make(
                env_id, maze_map=layout.maze_map, continuing_task=False, reset_target=False, max_episode_steps=steps
            )
            return MazeTaskWrapper(env, task_list, offset)
    else:
        if maze_map is not None or tasks is not None:
            raise ValueError(f"{benchmark} is not a maze: maze_map and tasks do not apply")
        task_seeds = EVAL_TASK_SEEDS if eval_tasks is None else eval_task_seeds(eval_tasks)

        def make_gym(offset: int) -> gym.Env:
            seeds = task_seeds if evaluation else None
            env = make_manipulation_env(benchmark, max_episode_steps=steps, goal_space=goal_space)
            return GoalTaskWrapper(env, seeds, offset)

    return make_gym


def make_goal_env(
    benchmark: str,
    *,
    num_envs: int = 1,
    seed: int | None = None,
    maze_map: Sequence[Sequence[int]] | None = None,
    tasks: Sequence[MazeTask] | None = None,
    max_episode_steps: int | None = None,
    evaluation: bool = False,
    eval_tasks: int | None = None,
    goal_space: str | None = None,
    device: str = "cpu",
) -> EnvBase:
    """The goal-conditioned TorchRL env of ``benchmark`` (see the module docstring).

    Args:
        benchmark: a key of :data:`POINTMAZE_BENCHMARKS` (``pointmaze_umaze``, ...)
            or of :data:`~torchrl_egrpo.envs.manipulation.MANIPULATION_BENCHMARKS` (``fetch_reach``, ``sawyer_reach``, ...).

    Keyword Args:
        num_envs: > 1 gives a :class:`~torchrl.envs.SerialEnv` of that many
            copies (batch ``[num_envs]``, partial resets), whose copies start on
            different tasks when there are several.
        seed: seeds the env (copy ``i`` gets ``seed + i``).
        maze_map: a custom map (1 wall, 0 free) instead of the benchmark's.
        tasks: PointMaze: start/goal cell pairs (default: the layout's evaluation tasks).
        max_episode_steps: default: the benchmark's.
        evaluation: Fetch / Sawyer: fixed evaluation tasks instead of random goals (PointMaze: the same tasks either way).
        eval_tasks: Fetch / Sawyer: how many fixed tasks (:func:`~torchrl_egrpo.envs.manipulation.eval_task_seeds`;
            default 10); copy ``i`` of the evaluation env plays task ``i`` modulo their number.
        goal_space: Fetch: the goals' space (:data:`~torchrl_egrpo.envs.manipulation.GOAL_SPACES`; default the
            env's own achieved goal).
    """
    if num_envs < 1:
        raise ValueError(f"num_envs must be >= 1, got {num_envs}")
    steps = int(max_episode_steps or default_episode_steps(benchmark))
    family = benchmark_family(benchmark)
    make_gym = _gym_maker(benchmark, family, steps, maze_map, tasks, evaluation, eval_tasks, goal_space)

    def factory(offset: int):
        def make() -> EnvBase:
            env = GymWrapper(make_gym(offset), device=device)
            env.set_info_dict_reader(
                default_info_dict_reader(["success"], spec={"success": Categorical(2, shape=(1,), dtype=torch.bool)})
            )
            return TransformedEnv(env, DoubleToFloat())

        return make

    if num_envs == 1:
        env = factory(0)()
    else:
        env = SerialEnv(num_envs, [factory(i) for i in range(num_envs)])
    if seed is not None:
        env.set_seed(int(seed))
    return env


__all__ = [
    "BENCHMARK_FAMILIES",
    "FAMILIES",
    "MAZE_FAMILIES",
    "MAZE_MAPS",
    "POINTMAZE_BENCHMARKS",
    "MazeTaskWrapper",
    "achieved_goal_dims",
    "benchmark_family",
    "benchmark_layout",
    "default_episode_steps",
    "make_goal_env",
    "map_setting",
    "run_benchmark_name",
]
