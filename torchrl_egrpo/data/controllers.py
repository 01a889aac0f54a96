"""The ant goal-reaching controller: a SAC actor on :class:`~torchrl_egrpo.envs.ant.AntTargetEnv`.

``egrpo-ant-controller`` trains it (``recipes/ant_controller.py``); the
AntMaze dataset generators drive the ant with it along maze waypoints.
:class:`AntController` is the deterministic policy (``tanh`` of the actor's
mean) with its network config, saved and loaded as one small file.
:func:`evaluate_controller` measures what a waypoint follower needs: from a
standing start, how often the ant reaches a target 5-10 m away within a time
limit, how long it takes, and its mean speed towards the target.
"""

from __future__ import annotations

import hashlib
from dataclasses import asdict
from pathlib import Path

import numpy as np
import torch
from torch import nn

from torchrl_egrpo.envs.ant import ANT_OBS_DIM, AntTargetEnv

ACTION_DIM = 8
# where the committed weights live (trained by egrpo-ant-controller; BENCHMARKS.md "Ant controller")
DEFAULT_CONTROLLER = Path(__file__).parents[1] / "assets" / "ant_controller.pt"


class AntController(nn.Module):
    """``action = tanh(loc(observation, target))``: the mean action of a trained SAC actor.

    Args:
        net: the actor's :class:`~torchrl_egrpo.modules.networks.GaussianHead`
            (``make_low_level_networks(27, 2, ...)``, goal key ``target``).
        config: the :class:`~torchrl_egrpo.modules.low_level.LowLevelConfig` fields it was built with.
    """

    def __init__(self, net: nn.Module, config: dict):
        super().__init__()
        self.net, self.config = net, dict(config)
        self.identity: dict = {}  # set by load(): the file's sha256 prefix and training env steps

    @torch.no_grad()
    def forward(self, observation: torch.Tensor, target: torch.Tensor) -> torch.Tensor:
        loc, _ = self.net(observation, target)
        return torch.tanh(loc)

    def act(self, observation: np.ndarray, target: np.ndarray) -> np.ndarray:
        """numpy in, numpy out (one state or a batch)."""
        obs = torch.as_tensor(np.asarray(observation), dtype=torch.float32)
        tgt = torch.as_tensor(np.asarray(target), dtype=torch.float32)
        return self(obs, tgt).numpy().astype(np.float64)

    @classmethod
    def from_actor(cls, actor, config) -> AntController:
        """From the ``ProbabilisticActor`` of :func:`~torchrl_egrpo.modules.low_level.make_low_level_networks`."""
        import copy

        # TensorDictModule(GaussianHead) -> GaussianHead, on the CPU beside the env it drives
        net = copy.deepcopy(actor.module[0].module).to("cpu")
        return cls(net.eval(), asdict(config) if not isinstance(config, dict) else config)

    def save(self, path: str | Path, **extra) -> Path:
        from torchrl_egrpo.runs.checkpoint import atomic_save

        path = Path(path)
        path.parent.mkdir(parents=True, exist_ok=True)
        return atomic_save({"config": self.config, "state_dict": self.net.state_dict(), **extra}, path)

    @classmethod
    def load(cls, path: str | Path | None = None) -> AntController:
        """The controller saved at ``path`` (default: the committed one, :data:`DEFAULT_CONTROLLER`)."""
        from torchrl.data import Bounded

        from torchrl_egrpo.modules.low_level import LowLevelConfig, make_low_level_networks
        from torchrl_egrpo.runs.checkpoint import load_checkpoint

        path = Path(path) if path is not None else DEFAULT_CONTROLLER
        if not path.is_file():
            raise FileNotFoundError(
                f"no ant controller at {path}; train one with `egrpo-ant-controller` (README, AntMaze)"
            )
        blob = load_checkpoint(
            path, hint="train one again with `egrpo-ant-controller` (the committed one: git checkout that file)"
        )
        cfg = LowLevelConfig(**blob["config"])
        spec = Bounded(-1.0, 1.0, (ACTION_DIM,))
        actor, _, _ = make_low_level_networks(ANT_OBS_DIM, 2, spec, cfg, goal_key="target")
        net = actor.module[0].module
        net.load_state_dict(blob["state_dict"])
        controller = cls(net.eval(), blob["config"])
        # which weights these are, for the datasets made with them (their metadata records it)
        controller.identity = {
            "controller_sha256": hashlib.sha256(path.read_bytes()).hexdigest()[:16],
            "controller_env_steps": int(blob.get("env_steps", -1)),
        }
        return controller


def evaluate_controller(
    policy,
    episodes: int = 10,
    distance: tuple[float, float] = (5.0, 10.0),
    max_steps: int = 400,
    radius: float = 0.5,
    seed: int = 1_000_000,
) -> dict:
    """Reach one target per episode from a fresh start; returns success, time and speed.

    ``policy(observation, target) -> action`` (numpy; :meth:`AntController.act`).
    The targets are drawn at ``distance`` (m) around the start at a uniform
    angle, from fixed seeds (``seed + episode``), so two controllers meet the same
    targets. ``max_steps`` at ``dt`` = 0.05 s: 400 steps is 20 s. Speed is the
    distance closed per second over the episode (until the target is reached or
    the ant falls); ``falls``: episodes ended by an unhealthy torso.
    """
    env = AntTargetEnv(target_distance=distance, target_radius=radius, reset_noise_scale=0.1)
    reached, times, speeds, falls = [], [], [], 0
    for ep in range(episodes):
        obs, info = env.reset(seed=seed + ep)
        start = info["distance"]
        t, done = 0, False
        while t < max_steps:
            t += 1
            obs, _, terminated, _, info = env.step(policy(obs["observation"], obs["target"]))
            if info["reached"] or terminated:
                falls += int(terminated and not info["reached"])
                done = info["reached"]
                break
        remaining = 0.0 if done else float(np.linalg.norm(env.target - info["xy"]))
        reached.append(done)
        times.append(t * env.ant.dt if done else np.nan)
        speeds.append((start - remaining) / (t * env.ant.dt))
    env.close()
    times = np.asarray(times)
    return {
        "reach_rate": float(np.mean(reached)),
        "time_to_reach_s": float(np.nanmean(times)) if np.isfinite(times).any() else float("nan"),
        "speed_mps": float(np.mean(speeds)),
        "falls": falls,
        "episodes": episodes,
    }


__all__ = ["ACTION_DIM", "DEFAULT_CONTROLLER", "AntController", "evaluate_controller"]
