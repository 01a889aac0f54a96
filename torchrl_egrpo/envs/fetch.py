"""Fetch manipulation tasks (gymnasium-robotics ``Fetch*-v4``) in the goal-env layout of :mod:`goal_env`.

The robotics envs already return the dict observation the layout wants
(``observation``, ``achieved_goal``, ``desired_goal``) and report
``info["is_success"]`` (within 5 cm of the goal, the env's own
``distance_threshold``). :class:`FetchTaskWrapper` adds what the mazes have:

* ``info["success"]`` as a bool array, and training episodes **terminate on
  success** (the mazes' convention, which hindsight relabelling uses too);
* optionally, **fixed evaluation tasks**: copy ``i`` of a batched env reseeds
  every reset with seed ``i`` of a list (modulo its length), so each copy
  always plays the same task (goal and object start) and an evaluation over
  N copies covers the first N tasks (all of them for N = 10, each twice for
  20), every time. Evaluation episodes run their 50 steps (no termination on
  success). Success is reaching the goal at any step, as in the mazes
  (Fetch's usual metric is success at the last step). Training episodes draw
  fresh random goals, as in the HER literature.

Achieved goals: FetchReach's is the gripper position (``observation[0:3]``),
FetchPickAndPlace's the object position (``observation[3:6]``).
"""

from __future__ import annotations

from collections.abc import Sequence

import gymnasium as gym
import numpy as np

# benchmark name -> (gymnasium-robotics id, max episode steps, observation dims of the achieved goal)
FETCH_BENCHMARKS = {
    "fetch_reach": ("FetchReach-v4", 50, (0, 1, 2)),
    "fetch_pick_and_place": ("FetchPickAndPlace-v4", 50, (3, 4, 5)),
}
# reset seeds of the evaluation tasks (goal and object start): 10 per benchmark, disjoint from the
# seeds the dataset generators and the training envs use (those start at 0 and count up)
FETCH_EVAL_SEEDS = tuple(range(1_000_000, 1_000_010))


class FetchTaskWrapper(gym.Wrapper):
    """``info["success"]`` from ``is_success``, termination on success, optional fixed task seeds.

    Args:
        env: a ``Fetch*`` env (``gym.make``).
        task_seeds: reset seeds (``None``: the env's own random goals).
        offset: which of them this copy resets with, always (copy ``i`` of a batched env: ``i``).
        terminate_on_success: end the episode when the goal is reached (default: when
            the goals are random, i.e. for training).
    """

    def __init__(
        self,
        env: gym.Env,
        task_seeds: Sequence[int] | None = None,
        offset: int = 0,
        terminate_on_success: bool | None = None,
    ):
        super().__init__(env)
        if task_seeds is not None and not len(task_seeds):
            raise ValueError("task_seeds must hold at least one seed (or be None for random goals)")
        self.task_seeds = list(task_seeds) if task_seeds is not None else None
        self.terminate_on_success = task_seeds is None if terminate_on_success is None else bool(terminate_on_success)
        self._offset = int(offset)

    def reset(self, *, seed=None, options=None):
        if self.task_seeds is not None:
            # the copy's task seed wins over the collector's seed: its evaluation task stays fixed
            seed = self.task_seeds[self._offset % len(self.task_seeds)]
        obs, info = self.env.reset(seed=seed, options=options)
        return obs, self._info(info)

    def step(self, action):
        obs, reward, terminated, truncated, info = self.env.step(action)
        info = self._info(info)
        return obs, reward, bool(terminated or (self.terminate_on_success and info["success"][0])), truncated, info

    @staticmethod
    def _info(info: dict) -> dict:
        return {**info, "success": np.array([bool(info.get("is_success", 0.0) > 0.5)])}


def make_fetch_env(benchmark: str, *, max_episode_steps: int | None = None, **kwargs) -> gym.Env:
    """``gym.make`` of the benchmark's Fetch env (the raw env, as the dataset generators record it)."""
    import gymnasium_robotics

    gym.register_envs(gymnasium_robotics)
    env_id, steps, _ = FETCH_BENCHMARKS[benchmark]
    return gym.make(env_id, max_episode_steps=int(max_episode_steps or steps), **kwargs)


__all__ = ["FETCH_BENCHMARKS", "FETCH_EVAL_SEEDS", "FetchTaskWrapper", "make_fetch_env"]
