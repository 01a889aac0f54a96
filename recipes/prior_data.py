"""The prior data each algorithm uses, as its registered spec's ``prior`` says: EGR-PO's offline stage on the
dataset's observations, the dataset's transitions with their actions (ExPLORe's prior rows), or the offline
phase of the offline-to-online baselines on those transitions (:class:`~torchrl_egrpo.learners.offline_rl.OfflineRLPhase`)."""

from __future__ import annotations

from pathlib import Path

import torch
from omegaconf import DictConfig, OmegaConf

from torchrl_egrpo.algorithms import algorithm_of
from torchrl_egrpo.data.goal_sampling import GoalConditionedDataset
from torchrl_egrpo.data.prior import PriorTransitions
from torchrl_egrpo.learners.offline import OfflineStage
from torchrl_egrpo.learners.offline_rl import OfflineRLPhase
from torchrl_egrpo.runs.identity import check_same_offline_rl_run

from .stages import load_dataset, maze_layout, offline_config, offline_stage


def stage_if_used(cfg: DictConfig) -> tuple[OfflineStage | None, object]:
    """(offline stage, maze layout or None): the stage only for algorithms that use it (prior ``observations``)."""
    if algorithm_of(cfg.algo).prior == "observations":
        return offline_stage(cfg)
    return None, maze_layout(cfg.benchmark)


def load_prior(cfg: DictConfig, generator: torch.Generator) -> PriorTransitions:
    """The dataset's transitions with their actions (ExPLORe's prior data), corruptions applied."""
    td, _ = load_dataset(offline_config(cfg), with_actions=True)  # corruptions seeded as EGR-PO's
    return PriorTransitions(td, threshold=float(cfg.benchmark.goal_threshold), generator=generator)


def transition_data(cfg: DictConfig, seed: int) -> GoalConditionedDataset:
    """The benchmark's dataset with its actions as goal-conditioned transition batches: the value's goal
    mixture (``offline_rl.mixture``), geometric goals at Q's discount, draws from ``seed``."""
    td, _ = load_dataset(offline_config(cfg), with_actions=True)
    return GoalConditionedDataset(
        td,
        gamma=float(cfg.low_level.gamma),
        value_mixture=tuple(cfg.offline_rl.mixture),
        success_threshold=float(cfg.benchmark.goal_threshold),
        generator=torch.Generator().manual_seed(seed),
    )


def offline_rl_phase(cfg: DictConfig) -> OfflineRLPhase:
    """The offline phase of an offline-to-online baseline in ``offline_rl_dir``: ``offline_rl.*``'s budget and
    cadence, shared by the online seeds of one ``pretrain_seed``."""
    ocfg = offline_config(cfg)  # seed = pretrain_seed: seeds share one phase
    run_dir, o = Path(ocfg.offline_rl_dir), cfg.offline_rl
    config = OmegaConf.to_container(ocfg, resolve=True)
    return OfflineRLPhase(
        run_dir=run_dir, updates=int(o.updates), batch_size=int(o.batch_size), action_eps=float(o.action_eps),
        log_every=int(o.log_every), checkpoint_every=int(o.checkpoint_every), eval_every=int(o.get("eval_every", 0)),
        config=config, check_same=lambda stored: check_same_offline_rl_run(run_dir, stored, config),
        resume=bool(cfg.resume), logger=str(cfg.logger), progress=bool(cfg.progress),
        title=f"{cfg.benchmark.name} {cfg.algo.name}",
    )


__all__ = ["load_prior", "offline_rl_phase", "stage_if_used", "transition_data"]
