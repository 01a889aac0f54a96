"""A written egrpo-train run, built again from its directory: for notebooks and analysis."""

from __future__ import annotations

import json
from pathlib import Path
from types import SimpleNamespace

import torch
from omegaconf import OmegaConf

from torchrl_egrpo.algorithms import algorithm_of
from torchrl_egrpo.envs import make_goal_env
from torchrl_egrpo.runs.checkpoint import CHECKPOINT, load_checkpoint
from torchrl_egrpo.runs.device import resolve_device
from torchrl_egrpo.runs.metrics import METRICS, read_metrics
from torchrl_egrpo.runs.migrations import migrate_algo

from .environment import episode_steps, make_env
from .learner import make_learner
from .prior_data import stage_if_used
from .stages import maze_map


def load_run(train_dir: str | Path, device: str = "cpu") -> SimpleNamespace:
    """A finished (or checkpointed) egrpo-train run, for notebooks and analysis.

    Returns a namespace with ``cfg`` (the resolved config), ``stage`` (V and
    pi_h), ``layout``, ``learner`` (pi_l and the critics, trained weights),
    ``metrics`` (the rows of metrics.csv) and ``summary`` (summary.json, when
    the run finished), plus ``make_env(num_envs)`` and ``max_episode_steps`` for rollouts; the networks on
    ``device`` (the CPU by default, wherever the run trained). Stored configs that lack a key load as those
    runs ran (:mod:`torchrl_egrpo.runs.migrations`).
    """
    train_dir = Path(train_dir)
    if not (train_dir / "config.yaml").exists():
        raise FileNotFoundError(f"{train_dir} is not an egrpo-train run directory (no config.yaml)")
    cfg = OmegaConf.load(train_dir / "config.yaml")
    cfg.algo = migrate_algo(OmegaConf.to_container(cfg, resolve=True))
    cfg.device = str(resolve_device(device))
    stage, layout = stage_if_used(cfg)
    spec_env = make_goal_env(cfg.benchmark.name, maze_map=maze_map(cfg.benchmark),  # for the specs
                             goal_space=cfg.benchmark.get("goal_space"))
    learner = make_learner(  # its normalisers are then the checkpoint's
        cfg.algo, cfg.low_level, cfg.benchmark, stage, spec_env, layout, device=torch.device(cfg.device)
    )
    spec_env.close()
    state = load_checkpoint(train_dir / CHECKPOINT)
    learner.load_state_dict(state["learner"])
    summary_path = train_dir / "summary.json"
    eval_steps = episode_steps(cfg.online, cfg.benchmark.name, evaluation=True)

    def make_eval_env(num_envs: int = 1, seed: int = 0):
        return make_env(cfg.benchmark, algorithm_of(cfg.algo), cfg.subgoal, stage, num_envs=num_envs, seed=seed,
                        max_episode_steps=eval_steps, exploration_reward=False, evaluation=True)

    return SimpleNamespace(
        cfg=cfg,
        stage=stage,
        layout=layout,
        learner=learner,
        metrics=read_metrics(train_dir / METRICS, int(state["env_steps"])),
        summary=json.loads(summary_path.read_text()) if summary_path.exists() else None,
        make_env=make_eval_env,
        max_episode_steps=eval_steps,
    )


__all__ = ["load_run"]
