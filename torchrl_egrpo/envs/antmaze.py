"""AntMaze (gymnasium-robotics ``AntMaze_*-v5``) in the goal-env layout, with D4RL's ant state.

The maze envs are built with the ant of :mod:`torchrl_egrpo.envs.ant` (no contact
forces in the observation) and :class:`AntStateWrapper` puts the torso x, y back
in front of AntMaze's 27-d observation, so ``observation`` is the 29-d ``qpos`` /
``qvel`` state of D4RL's AntMaze data and ``achieved_goal`` is its first two entries.
Success (and, online, termination) is within :data:`ANTMAZE_SUCCESS_RADIUS` = 0.5 of
the goal, D4RL's AntMaze radius (gymnasium-robotics' own test uses 0.45).
"""

from __future__ import annotations

import gymnasium as gym
import numpy as np

from torchrl_egrpo.envs.ant import ANT_STATE_DIM

# benchmark -> (maze name, gymnasium-robotics id, max episode steps). D4RL: umaze 700, medium and
# large 1000; the ultra maze (twice the large one, Jiang et al. 2022) gets 2000.
ANTMAZE_BENCHMARKS = {
    "antmaze_umaze": ("umaze", "AntMaze_UMaze-v5", 700),
    "antmaze_medium": ("medium", "AntMaze_Medium-v5", 1000),
    "antmaze_large": ("large", "AntMaze_Large-v5", 1000),
    "antmaze_ultra": ("ultra", "AntMaze_Large-v5", 2000),
}
ANTMAZE_SCALING = 4.0  # world size of a maze cell (gymnasium-robotics' maze_size_scaling)
ANTMAZE_SUCCESS_RADIUS = 0.5


class AntStateWrapper(gym.Wrapper):
    """``observation`` = ``[achieved_goal, observation]`` (29-d); ``info["success"]`` within 0.5.

    ``terminate_on_success``: end the episode at success (online); the dataset
    generator keeps the task going and moves the goal itself.
    """

    def __init__(self, env: gym.Env, terminate_on_success: bool = True):
        super().__init__(env)
        box = gym.spaces.Box(-np.inf, np.inf, (ANT_STATE_DIM,), dtype=np.float64)
        self.observation_space = gym.spaces.Dict({**env.observation_space.spaces, "observation": box})
        self.terminate_on_success = terminate_on_success

    @staticmethod
    def _obs(obs: dict) -> dict:
        return {**obs, "observation": np.concatenate([obs["achieved_goal"], obs["observation"]])}

    @staticmethod
    def _success(obs: dict) -> bool:
        return bool(np.linalg.norm(obs["achieved_goal"] - obs["desired_goal"]) <= ANTMAZE_SUCCESS_RADIUS)

    def reset(self, *, seed=None, options=None):
        obs, info = self.env.reset(seed=seed, options=options)
        return self._obs(obs), {**info, "success": np.array([self._success(obs)])}

    def step(self, action):
        obs, reward, terminated, truncated, info = self.env.step(action)
        success = self._success(obs)
        terminated = bool(terminated or (self.terminate_on_success and success))
        return self._obs(obs), float(success), terminated, truncated, {**info, "success": np.array([success])}


def make_antmaze_env(
    maze_map, env_id: str = "AntMaze_UMaze-v5", max_episode_steps: int = 700, *, continuing: bool = False, **kwargs
) -> gym.Env:
    """``gym.make`` of an AntMaze map with the 29-d ant state (:class:`AntStateWrapper`).

    ``continuing=False`` (online): the goal stays put and reaching it ends the
    episode; ``continuing=True`` (data): nothing ends the episode before its
    step limit, and the caller moves the goal.
    """
    import gymnasium_robotics  # noqa: F401  (registers the maze ids)

    env = gym.make(
        env_id,
        maze_map=maze_map,
        continuing_task=True,  # the wrapper decides termination, at D4RL's radius
        reset_target=True,  # and the goal never moves by itself
        max_episode_steps=int(max_episode_steps),
        include_cfrc_ext_in_observation=False,
        **kwargs,
    )
    return AntStateWrapper(env, terminate_on_success=not continuing)


__all__ = [
    "ANTMAZE_BENCHMARKS",
    "ANTMAZE_SCALING",
    "ANTMAZE_SUCCESS_RADIUS",
    "AntStateWrapper",
    "make_antmaze_env",
]
