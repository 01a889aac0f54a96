"""egrpo-train's learner: the normalisers from the data an algorithm gets, the low-level networks, and the
algorithm's own learner built by its registered spec (:mod:`torchrl_egrpo.algorithms`)."""

from __future__ import annotations

import numpy as np
import torch
from omegaconf import DictConfig, OmegaConf

from torchrl_egrpo.algorithms import LearnerInputs, algorithm_of
from torchrl_egrpo.data.prior import PriorTransitions
from torchrl_egrpo.envs.goal_env import achieved_goal_dims
from torchrl_egrpo.envs.manipulation import make_manipulation_env
from torchrl_egrpo.learners.offline import OfflineStage
from torchrl_egrpo.modules.low_level import LowLevelConfig, make_low_level_networks
from torchrl_egrpo.modules.normalization import Normalizer


def geometry_normalizers(benchmark: str, layout, obs_dim: int, goal_dim: int,
                         goal_space: str | None = None) -> tuple[Normalizer, Normalizer]:
    """Normalisers from the benchmark alone, for methods that get no prior data.

    PointMaze: observation = (x, y, vx, vy), goal = (x, y); positions are
    scaled by the spread of the free cells' centres, velocities left as they are
    (AntMaze: the same for the torso x, y; the rest of the ant's state as it is).
    Fetch / Sawyer: fitted on 20 episodes of uniform random actions from fixed seeds
    (what the env shows without any data; the goals are the episodes' desired goals).
    """
    if layout is None:
        return random_rollout_normalizers(benchmark, obs_dim, goal_dim, goal_space)
    loc = torch.as_tensor(layout.centers.mean(0), dtype=torch.float32)
    scale = torch.as_tensor(layout.centers.std(0), dtype=torch.float32).clamp_min(0.5)
    obs, goal = Normalizer(obs_dim), Normalizer(goal_dim)
    for norm in (obs, goal):
        norm.loc[:2], norm.scale[:2] = loc, scale
    return obs, goal


def random_rollout_normalizers(benchmark: str, obs_dim: int, goal_dim: int,
                               goal_space: str | None = None) -> tuple[Normalizer, Normalizer]:
    env = make_manipulation_env(benchmark, goal_space=goal_space)
    rng = np.random.default_rng(0)
    obs, goals = [], []
    for episode in range(20):
        o, _ = env.reset(seed=episode)
        for _ in range(50):
            obs.append(o["observation"])
            goals += [o["achieved_goal"], o["desired_goal"]]
            o, *_ = env.step(rng.uniform(-1.0, 1.0, size=env.action_space.shape))
    env.close()
    as_tensor = lambda x: torch.as_tensor(np.stack(x), dtype=torch.float32)  # noqa: E731
    return Normalizer(obs_dim).fit(as_tensor(obs)), Normalizer(goal_dim).fit(as_tensor(goals))


def make_learner(
    algo: DictConfig,
    low_level: DictConfig,
    benchmark: DictConfig,
    stage: OfflineStage | None,
    env,
    layout=None,
    prior: PriorTransitions | None = None,
    device: torch.device | str = "cpu",
    offline=None,
):
    """The learner of ``algo`` (its registered spec builds it) on ``device``, from the low-level networks and
    normalisers fitted on the prior data it gets: the offline stage's observations, the prior transitions
    (ExPLORe), the offline phase's transitions (``offline``, a GoalConditionedDataset), or else the benchmark's
    geometry."""
    config = LowLevelConfig(**OmegaConf.to_container(low_level, resolve=True))
    obs_dim = env.observation_spec_unbatched["observation"].shape[-1]
    goal_dim = env.observation_spec_unbatched["desired_goal"].shape[-1]
    if stage is not None:
        data = stage.data.observations, stage.data.achieved_goals
    elif prior is not None:
        data = prior.data.get("observation"), prior.data.get(("next", "achieved_goal"))
    elif offline is not None:
        data = offline.observations, offline.achieved_goals
    else:
        data = None
    if data is not None:
        obs_norm, goal_norm = Normalizer(obs_dim).fit(data[0]), Normalizer(goal_dim).fit(data[1])
    else:
        obs_norm, goal_norm = geometry_normalizers(benchmark.name, layout, obs_dim, goal_dim, benchmark.get("goal_space"))
    device = torch.device(device)
    action_spec = env.action_spec_unbatched.to(device)  # the actor's action bounds on its own device
    actor, qnet, guide = make_low_level_networks(
        obs_dim, goal_dim, action_spec, config, obs_normalizer=obs_norm, goal_normalizer=goal_norm, device=device
    )
    inputs = LearnerInputs(
        algo=algo, low_level=config, obs_dim=obs_dim, goal_dim=goal_dim, action_spec=action_spec,
        obs_normalizer=obs_norm, goal_normalizer=goal_norm, actor=actor, qvalue=qnet, guide=guide, device=device,
        goal_dims=tuple(achieved_goal_dims(benchmark.name, benchmark.get("goal_space"))),
    )
    return algorithm_of(algo).build(inputs)


__all__ = ["geometry_normalizers", "make_learner", "random_rollout_normalizers"]
