from torchrl_egrpo.envs.goal_env import (
    POINTMAZE_BENCHMARKS,
    MazeTaskWrapper,
    achieved_goal_dims,
    benchmark_layout,
    make_goal_env,
)
from torchrl_egrpo.envs.mazes import MAZE_MAPS, MazeLayout, MazeTask
from torchrl_egrpo.envs.transforms import ExplorationRewardTransform, SubgoalTransform

__all__ = [
    "MAZE_MAPS",
    "POINTMAZE_BENCHMARKS",
    "ExplorationRewardTransform",
    "MazeLayout",
    "MazeTask",
    "MazeTaskWrapper",
    "SubgoalTransform",
    "achieved_goal_dims",
    "benchmark_layout",
    "make_goal_env",
]
