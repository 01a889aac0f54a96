from torchrl_egrpo.envs.goal_env import (
    BENCHMARK_FAMILIES,
    POINTMAZE_BENCHMARKS,
    MazeTaskWrapper,
    achieved_goal_dims,
    benchmark_family,
    benchmark_layout,
    default_episode_steps,
    is_maze,
    make_goal_env,
)
from torchrl_egrpo.envs.manipulation import (
    EVAL_TASK_SEEDS,
    MANIPULATION_BENCHMARKS,
    GoalTaskWrapper,
    SawyerReachGoalEnv,
)
from torchrl_egrpo.envs.mazes import MAZE_MAPS, MazeLayout, MazeTask
from torchrl_egrpo.envs.transforms import (
    ExplorationRewardTransform,
    SubgoalTransform,
    final_goal_policy,
    find_subgoal_transform,
)

__all__ = [
    "BENCHMARK_FAMILIES",
    "MANIPULATION_BENCHMARKS",
    "EVAL_TASK_SEEDS",
    "GoalTaskWrapper",
    "SawyerReachGoalEnv",
    "MAZE_MAPS",
    "POINTMAZE_BENCHMARKS",
    "ExplorationRewardTransform",
    "MazeLayout",
    "MazeTask",
    "MazeTaskWrapper",
    "SubgoalTransform",
    "final_goal_policy",
    "find_subgoal_transform",
    "achieved_goal_dims",
    "benchmark_family",
    "benchmark_layout",
    "default_episode_steps",
    "is_maze",
    "make_goal_env",
]
