"""egrpo-pretrain: EGR-PO's offline stage on a benchmark's observation dataset.

    egrpo-pretrain benchmark=pointmaze_medium preset=cpu seed=0
    egrpo-pretrain benchmark=pointmaze_large preset=cpu policy.awr=eps value.goal_rep_dim=10

Trains V(s, g) and pi_h(g_sub | s, g) together (paper Sec. 4.1; Algorithm 1,
lines 1-7), logs through a TorchRL logger (``logger=csv|tensorboard|wandb``)
under ``<run_dir>/logs``, shows a progress bar, checkpoints every
``pretrain.checkpoint_every`` updates and, run again with the same arguments,
resumes exactly from the last checkpoint. At the end it writes
``diagnostics.json`` and ``diagnostics.png`` (value Spearman vs maze
distance, subgoal quality) to the run directory, which ``egrpo-train`` loads.
The steps are :mod:`egrpo_recipes.stages`' (dataset, offline stage).
"""

from __future__ import annotations

import json
from pathlib import Path

import hydra
from omegaconf import DictConfig, OmegaConf

from torchrl_egrpo.runs.identity import check_same_offline_run

from .stages import build_offline_stage, diagnose, load_dataset, print_diagnostics, train_offline_stage


def run(cfg: DictConfig) -> dict:
    """Train the offline stage of ``cfg`` (see :func:`egrpo_recipes.stages.train_offline_stage`)."""
    return train_offline_stage(cfg)


def run_diagnose(cfg: DictConfig) -> dict:
    """Load a pretrained run directory and re-run the diagnostics on it."""
    run_dir = Path(cfg.run_dir)
    td, layout = load_dataset(cfg)
    stage = build_offline_stage(cfg, td)
    state = stage.load(run_dir)
    # the same settings as the run's (another default, e.g. a custom map's subgoal mode, would load the same
    # weights into another pi_h and diagnose that)
    check_same_offline_run(run_dir, state.get("config", {}), OmegaConf.to_container(cfg, resolve=True))
    result = diagnose(stage, layout, run_dir, int(cfg.pretrain.diag_pairs), cfg.dataset.id)
    print(json.dumps(result, indent=2))
    if layout is not None:
        print_diagnostics(result, run_dir, cfg)  # the summary lines and a warning for each target missed
    return result


@hydra.main(version_base="1.3", config_path="conf", config_name="pretrain")
def main(cfg: DictConfig) -> None:
    run(cfg)


@hydra.main(version_base="1.3", config_path="conf", config_name="pretrain")
def diagnose_main(cfg: DictConfig) -> None:
    """egrpo-diagnose benchmark=... preset=... seed=...: value Spearman and subgoal quality of a run."""
    run_diagnose(cfg)


if __name__ == "__main__":
    main()
