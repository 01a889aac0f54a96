"""Manipulation tasks in the goal-env layout of :mod:`goal_env`: Fetch (gymnasium-robotics) and Sawyer (metaworld).

**Fetch** (``Fetch*-v4``): the robotics envs already return the dict
observation the layout wants (``observation``, ``achieved_goal``,
``desired_goal``) and report ``info["is_success"]`` (within 5 cm of the goal,
the env's own ``distance_threshold``). FetchReach's achieved goal is the
gripper position (``observation[0:3]``), FetchPickAndPlace's the object
position (``observation[3:6]``).

**Goal spaces**: the goals may live in another space than the env's achieved goal
(:data:`GOAL_SPACES`, :class:`GoalSpaceWrapper`). FetchPickAndPlace's ``gripper_object``
space is the gripper and the object positions (``observation[0:6]``), its task goal the
env's target for both: the official EGR-PO code's subgoals and goals are whole states,
its final goal the gripper and the object at the target, so that a subgoal says where
the gripper must go while it approaches and grasps (an object-only subgoal is met
before the grasp begins). Success stays the env's own (the object within 5 cm).

**SawyerReach**: the paper's SawyerReach comes from multiworld, which is
unmaintained and not on PyPI. Its closest maintained equivalent is
metaworld's Sawyer ``reach-v3`` (the same arm, mocap position control, 1 cm
per unit action); :class:`SawyerReachGoalEnv` gives it the paper's form:
observation = achieved goal = the 3-d end-effector position (metaworld's
``tcp_center``, the point its success test measures), a 3-d action (the
position change; the gripper is held open) and a new random goal from
reach-v3's own goal box at every reset, success within reach-v3's 5 cm,
50-step episodes (as Fetch; metaworld's scripted reach policy needs 23-32).
The puck that reach-v3 places on the table is never touched and is left out
of the observation.

:class:`GoalTaskWrapper` adds what the mazes have, to both:

* ``info["success"]`` as a bool array, and training episodes **terminate on
  success** (the mazes' convention, which hindsight relabelling uses too);
* optionally, **fixed evaluation tasks**: copy ``i`` of a batched env reseeds
  every reset with seed ``i`` of a list (modulo its length), so each copy
  always plays the same task (goal and object start) and an evaluation over
  N copies covers the first N tasks (all of them for N = 10, each twice for
  20), every time. A benchmark may have more tasks than 10 (:func:`eval_task_seeds`,
  ``benchmark.eval_tasks``: FetchPickAndPlace's final evaluation covers 50). Evaluation episodes run their 50 steps (no termination on
  success). Success is reaching the goal at any step, as in the mazes
  (Fetch's usual metric is success at the last step). Training episodes draw
  fresh random goals, as in the HER literature.
"""

from __future__ import annotations

from collections.abc import Sequence

import gymnasium as gym
import numpy as np

# benchmark name -> (env id, max episode steps, observation dims of the achieved goal)
MANIPULATION_BENCHMARKS = {
    "fetch_reach": ("FetchReach-v4", 50, (0, 1, 2)),
    "fetch_pick_and_place": ("FetchPickAndPlace-v4", 50, (3, 4, 5)),
    "sawyer_reach": ("reach-v3", 50, (0, 1, 2)),
}


def eval_task_seeds(n: int = 10) -> tuple[int, ...]:
    """The reset seeds of ``n`` evaluation tasks (goal and object start), disjoint from the seeds the dataset
    generators and the training envs use (those start at 0 and count up); the first 10 are every benchmark's
    default tasks."""
    if int(n) < 1 or int(n) > 1_000_000:
        raise ValueError(f"the evaluation tasks number from 1 to 1,000,000, got {n}")
    return tuple(range(1_000_000, 1_000_000 + int(n)))


EVAL_TASK_SEEDS = eval_task_seeds(10)

# goal spaces besides the env's own achieved goal ("achieved"), per benchmark: name -> (the observation dims
# that are the achieved goal, the entries of the env's desired goal that make the task's goal in that space)
GOAL_SPACES = {
    "fetch_pick_and_place": {"gripper_object": ((0, 1, 2, 3, 4, 5), (0, 1, 2, 0, 1, 2))},
}


def goal_space_dims(benchmark: str, goal_space: str | None) -> tuple[tuple[int, ...], tuple[int, ...]] | None:
    """(achieved-goal observation dims, task-goal entries) of ``goal_space``; None for the env's own
    (``None`` or ``"achieved"``)."""
    if goal_space in (None, "achieved"):
        return None
    spaces = GOAL_SPACES.get(benchmark, {})
    if goal_space not in spaces:
        raise ValueError(f"{benchmark} has goal spaces {['achieved', *spaces]}, not {goal_space!r}")
    return spaces[goal_space]


class GoalSpaceWrapper(gym.ObservationWrapper):
    """A goal env whose ``achieved_goal`` is ``observation[dims]`` and ``desired_goal`` the env's desired goal
    at ``lift`` (e.g. the gripper and the object both at the object's target); ``info`` (success) is the env's."""

    def __init__(self, env: gym.Env, dims: Sequence[int], lift: Sequence[int]):
        super().__init__(env)
        if len(dims) != len(lift):
            raise ValueError(f"the goal space's dims {tuple(dims)} and its task-goal entries {tuple(lift)} differ in size")
        self.dims, self.lift = np.asarray(dims), np.asarray(lift)
        box = gym.spaces.Box(-np.inf, np.inf, (len(self.dims),), dtype=np.float64)
        self.observation_space = gym.spaces.Dict({**env.observation_space.spaces, "achieved_goal": box,
                                                  "desired_goal": box})

    def observation(self, obs: dict) -> dict:
        return {**obs, "achieved_goal": obs["observation"][self.dims].copy(),
                "desired_goal": obs["desired_goal"][self.lift].copy()}


class GoalTaskWrapper(gym.Wrapper):
    """``info["success"]`` from ``is_success``, termination on success, optional fixed task seeds.

    Args:
        env: a goal env that reports ``info["is_success"]`` (:func:`make_manipulation_env`).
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


class SawyerReachGoalEnv(gym.Env):
    """metaworld's Sawyer ``reach-v3`` as a goal env with random goals (see the module docstring).

    Observation space: ``Dict(observation, achieved_goal, desired_goal)``, each the 3-d
    end-effector / goal position; action space ``Box(-1, 1, (3,))``; reward ``0`` at
    success, ``-1`` otherwise (as Fetch's sparse reward); ``info["is_success"]``.
    """

    metadata = {"render_modes": []}

    def __init__(self):
        from metaworld.envs import SawyerReachEnvV3

        sawyer = SawyerReachEnvV3()
        # metaworld hands out fixed "tasks" (a frozen goal each); its own task generator
        # (metaworld._make_tasks) unfreezes the goal like this to draw new ones at every reset,
        # here from the env's seeded generator (seeded_rand_vec) instead of numpy's global one
        sawyer._freeze_rand_vec = False
        sawyer._set_task_called = True
        sawyer.seeded_rand_vec = True
        sawyer.max_path_length = np.iinfo(np.int64).max  # the TimeLimit outside ends episodes
        self._sawyer = sawyer
        self.goal_space = sawyer.goal_space
        hand = gym.spaces.Box(sawyer.hand_low, sawyer.hand_high, dtype=np.float64)
        self.observation_space = gym.spaces.Dict({"observation": hand, "achieved_goal": hand, "desired_goal": hand})
        self.action_space = gym.spaces.Box(-1.0, 1.0, (3,), dtype=np.float32)

    def _obs(self) -> dict:
        tcp = np.asarray(self._sawyer.tcp_center, dtype=np.float64).copy()
        goal = np.asarray(self._sawyer._target_pos, dtype=np.float64).copy()
        return {"observation": tcp, "achieved_goal": tcp.copy(), "desired_goal": goal}

    def _success(self, obs: dict) -> bool:
        return bool(np.linalg.norm(obs["achieved_goal"] - obs["desired_goal"]) <= SAWYER_SUCCESS_RADIUS)

    def reset(self, *, seed=None, options=None):
        super().reset(seed=seed)
        if seed is not None:
            self._sawyer.seed(int(seed))
        self._sawyer.reset()
        obs = self._obs()
        return obs, {"is_success": float(self._success(obs))}

    def step(self, action):
        action = np.clip(np.asarray(action, dtype=np.float32).reshape(3), -1.0, 1.0)
        self._sawyer.step(np.append(action, -1.0))  # gripper held open
        obs = self._obs()
        success = self._success(obs)
        return obs, float(success) - 1.0, False, False, {"is_success": float(success)}

    def close(self):
        self._sawyer.close()


# reach-v3's success radius (its evaluate_state: tcp within 0.05 of the target)
SAWYER_SUCCESS_RADIUS = 0.05


def make_manipulation_env(
    benchmark: str, *, max_episode_steps: int | None = None, goal_space: str | None = None, **kwargs
) -> gym.Env:
    """The benchmark's raw goal env, time-limited (what the dataset generators record), its goals in
    ``goal_space`` (:data:`GOAL_SPACES`; ``None`` or ``"achieved"``: the env's own).

    Fetch: ``gym.make`` of its gymnasium-robotics id; SawyerReach: :class:`SawyerReachGoalEnv`.
    """
    space = goal_space_dims(benchmark, goal_space) if benchmark in MANIPULATION_BENCHMARKS else None
    if space is not None:
        return GoalSpaceWrapper(make_manipulation_env(benchmark, max_episode_steps=max_episode_steps, **kwargs), *space)
    try:
        env_id, steps, _ = MANIPULATION_BENCHMARKS[benchmark]
    except KeyError:
        raise ValueError(
            f"{benchmark!r} is not a manipulation benchmark; choose from {sorted(MANIPULATION_BENCHMARKS)}"
        ) from None
    steps = int(max_episode_steps or steps)
    if benchmark == "sawyer_reach":
        return gym.wrappers.TimeLimit(SawyerReachGoalEnv(**kwargs), max_episode_steps=steps)
    import gymnasium_robotics

    gym.register_envs(gymnasium_robotics)
    return gym.make(env_id, max_episode_steps=steps, **kwargs)


def relabel_goal_space(td, benchmark: str, goal_space: str | None):
    """Dataset transitions (:func:`~torchrl_egrpo.data.datasets.load_transitions`' layout) with their goals in
    ``goal_space``: ``achieved_goal`` from the observation, ``desired_goal`` lifted (unchanged for the env's own)."""
    space = goal_space_dims(benchmark, goal_space)
    if space is None:
        return td
    dims, lift = (list(x) for x in space)
    td = td.copy()
    for prefix in ((), ("next",)):
        obs = td.get((*prefix, "observation"), None)
        if obs is not None and (*prefix, "achieved_goal") in td.keys(True):
            td.set((*prefix, "achieved_goal"), obs[..., dims].clone())
        if (*prefix, "desired_goal") in td.keys(True):
            td.set((*prefix, "desired_goal"), td.get((*prefix, "desired_goal"))[..., lift].clone())
    return td


__all__ = [
    "EVAL_TASK_SEEDS",
    "GOAL_SPACES",
    "GoalSpaceWrapper",
    "eval_task_seeds",
    "goal_space_dims",
    "MANIPULATION_BENCHMARKS",
    "SAWYER_SUCCESS_RADIUS",
    "GoalTaskWrapper",
    "SawyerReachGoalEnv",
    "make_manipulation_env",
    "relabel_goal_space",
]
