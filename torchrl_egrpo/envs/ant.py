"""The AntMaze ant in open space, reaching targets: what the ant controller is trained on.

D4RL and OGBench made their AntMaze data with a pretrained ant controller
following maze waypoints; those weights cannot be downloaded here, so
``egrpo-ant-controller`` trains one on :class:`AntTargetEnv`.

The ant is gymnasium's ``Ant-v5`` with AntMaze's settings: the same
``ant.xml``, ``frame_skip`` 5 (``dt`` = 0.05 s), the torso position kept in
the state and no contact forces in the observation, so the state is the 29-d
``qpos`` / ``qvel`` of AntMaze (D4RL's ant state) and the controller sees
AntMaze's own 27-d ``observation`` (the state without x, y). The ant ends an
episode when it is unhealthy (torso height outside [0.2, 1.0], Ant-v5's rule)
or, with ``terminate_when_flipped``, when it lies on its back
(:func:`torso_upside_down`): Ant-v5's height rule lets an ant on its back
collect the alive reward forever, and in a maze an ant on its back is stuck
for the rest of its episode.

The controller's input is :func:`controller_input`: AntMaze's observation and
the target's offset **in the ant's heading frame** (the offset rotated by
minus the torso's yaw), so "turn towards the target and walk" is the same
function of the input wherever the ant is and whichever way it faces.

Reward (our choice, documented here since no reference defines one for this
task): the speed towards the target (m/s, the decrease of the distance per
second), minus Ant-v5's control cost ``0.5 |a|^2``, plus ``healthy_reward``
per step alive. A target is drawn at a uniform angle and a distance in
``target_distance`` around the ant at reset, and again each time the ant
gets within ``target_radius`` of it (D4RL's maze success radius, 0.5 m).
"""

from __future__ import annotations

import gymnasium as gym
import numpy as np

ANT_STATE_DIM = 29  # qpos (15, torso x, y first) + qvel (14)
ANT_OBS_DIM = 27  # AntMaze's observation: the state without the torso x, y
ANT_KWARGS = dict(
    exclude_current_positions_from_observation=False,
    include_cfrc_ext_in_observation=False,
    frame_skip=5,
)


def torso_yaw(qpos: np.ndarray) -> np.ndarray:
    """Yaw of the torso quaternion ``qpos[..., 3:7]`` (w, x, y, z), in radians."""
    w, x, y, z = (qpos[..., i] for i in range(3, 7))
    return np.arctan2(2.0 * (w * z + x * y), 1.0 - 2.0 * (y * y + z * z))


def torso_upside_down(qpos: np.ndarray) -> np.ndarray:
    """Whether the torso's up axis points below the horizon (the ant lies on its back).

    Ant-v5's health check is the torso height only: an ant that jumps above 1.0
    counts as unhealthy, one on its back (height ~0.3) does not. The up axis's
    world z component of the quaternion ``qpos[..., 3:7]`` (w, x, y, z) is
    ``1 - 2 (x^2 + y^2)``.
    """
    x, y = qpos[..., 4], qpos[..., 5]
    return 1.0 - 2.0 * (x * x + y * y) < 0.0


def controller_input(state: np.ndarray, target_xy: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """``(observation, target)`` of the controller from the 29-d ant state and a target position.

    ``observation`` is ``state[..., 2:]`` (AntMaze's observation); ``target`` is
    ``target_xy - state[..., :2]`` rotated into the torso's heading frame.
    Works on one state or a batch (leading dims).
    """
    state = np.asarray(state, dtype=np.float64)
    offset = np.asarray(target_xy, dtype=np.float64) - state[..., :2]
    yaw = torso_yaw(state)
    c, s = np.cos(yaw), np.sin(yaw)
    ego = np.stack([c * offset[..., 0] + s * offset[..., 1], -s * offset[..., 0] + c * offset[..., 1]], -1)
    return state[..., 2:], ego


class AntTargetEnv(gym.Env):
    """Ant-v5 (AntMaze's ant) reaching random targets; see the module docstring.

    Observation space: ``Dict(observation (27), target (2))`` from
    :func:`controller_input`. ``info``: ``reached`` (a target was reached this
    step), ``distance`` (to the current target) and ``xy``.

    Args:
        target_distance: (min, max) distance (m) of a new target.
        target_radius: a target closer than this is reached and replaced.
        healthy_reward: reward per step alive.
        reset_noise_scale: Ant-v5's reset noise on qpos / qvel.
        terminate_when_flipped: also end the episode when the ant is on its back.
    """

    metadata = {"render_modes": []}

    def __init__(
        self,
        target_distance: tuple[float, float] = (2.0, 8.0),
        target_radius: float = 0.5,
        healthy_reward: float = 1.0,
        reset_noise_scale: float = 0.1,
        terminate_when_flipped: bool = True,
    ):
        lo, hi = map(float, target_distance)
        if not 0 < lo <= hi:
            raise ValueError(f"target_distance must be 0 < min <= max, got {target_distance}")
        if not target_radius > 0:
            raise ValueError(f"target_radius must be > 0, got {target_radius}")
        self.target_distance, self.target_radius, self.healthy_reward = (lo, hi), float(target_radius), healthy_reward
        self.ant = gym.make("Ant-v5", reset_noise_scale=reset_noise_scale, **ANT_KWARGS).unwrapped
        self.action_space = self.ant.action_space
        inf = np.inf
        self.observation_space = gym.spaces.Dict(
            {
                "observation": gym.spaces.Box(-inf, inf, (ANT_OBS_DIM,), dtype=np.float64),
                "target": gym.spaces.Box(-inf, inf, (2,), dtype=np.float64),
            }
        )
        self.target = np.zeros(2)
        self.terminate_when_flipped = bool(terminate_when_flipped)

    @property
    def state(self) -> np.ndarray:
        return np.concatenate([self.ant.data.qpos, self.ant.data.qvel])

    def _new_target(self, xy: np.ndarray) -> None:
        angle = self.np_random.uniform(-np.pi, np.pi)
        dist = self.np_random.uniform(*self.target_distance)
        self.target = xy + dist * np.array([np.cos(angle), np.sin(angle)])

    def _obs(self, state: np.ndarray) -> dict:
        obs, target = controller_input(state, self.target)
        return {"observation": obs, "target": target}

    def set_target(self, target_xy) -> dict:
        """Point the ant at ``target_xy`` (evaluation, waypoint following); returns the new observation."""
        self.target = np.asarray(target_xy, dtype=np.float64).reshape(2).copy()
        return self._obs(self.state)

    def reset(self, *, seed=None, options=None):
        super().reset(seed=seed)
        self.ant.reset(seed=seed)
        state = self.state
        self._new_target(state[:2])
        return self._obs(state), {"distance": float(np.linalg.norm(self.target - state[:2])), "xy": state[:2]}

    def step(self, action):
        before = np.linalg.norm(self.target - self.ant.data.qpos[:2])
        _, _, terminated, _, info = self.ant.step(action)
        state = self.state
        after = np.linalg.norm(self.target - state[:2])
        terminated = terminated or (self.terminate_when_flipped and bool(torso_upside_down(state)))
        speed = (before - after) / self.ant.dt
        reward = speed + info["reward_ctrl"] + self.healthy_reward * (not terminated)  # reward_ctrl = -0.5 |a|^2
        reached = after < self.target_radius
        if reached:
            self._new_target(state[:2])
        out = {"reached": reached, "distance": float(np.linalg.norm(self.target - state[:2])), "xy": state[:2]}
        return self._obs(state), float(reward), bool(terminated), False, out


__all__ = [
    "ANT_KWARGS",
    "ANT_OBS_DIM",
    "ANT_STATE_DIM",
    "AntTargetEnv",
    "controller_input",
    "torso_upside_down",
    "torso_yaw",
]
