"""egrpo-pretrain: EGR-PO's offline stage on a benchmark's observation dataset.

    egrpo-pretrain benchmark=pointmaze_medium preset=cpu seed=0
    egrpo-pretrain benchmark=pointmaze_large preset=cpu policy.awr=eps value.goal_rep_dim=10

Trains V(s, g) and pi_h(g_sub | s, g) together, logs through a TorchRL logger
(CSV by default) under ``<run_dir>/logs``, shows a progress bar, checkpoints
every ``pretrain.checkpoint_every`` updates and, run again with the same
arguments, resumes exactly from the last checkpoint. At the end it writes
``diagnostics.json`` and ``diagnostics.png`` (value Spearman vs maze
distance, subgoal quality) to the run directory, which ``egrpo-train`` loads.
"""

from __future__ import annotations

import csv
import json
import time
from pathlib import Path

import hydra
import torch
from omegaconf import DictConfig, OmegaConf
from tqdm.auto import tqdm

from torchrl_egrpo.data.antmaze import AntMazeDataConfig
from torchrl_egrpo.data.corruptions import apply_corruptions
from torchrl_egrpo.data.datasets import dataset_exists, dataset_lock, load_transitions
from torchrl_egrpo.data.pointmaze import PointMazeDataConfig
from torchrl_egrpo.diagnostics import (
    format_by_distance,
    goal_space_diagnostics,
    maze_observation_fn,
    plot_offline_diagnostics,
    subgoal_quality,
    value_spearman,
)
from torchrl_egrpo.pretrain import CHECKPOINT, OfflineStage, PolicyConfig, ValueConfig

from . import data as data_recipe


def _truncate_logs(log_dir: Path, step: int) -> None:
    """Drop logged rows past ``step``: they are recomputed identically after a resume."""
    for path in (log_dir / "scalars").rglob("*.csv"):
        with open(path) as f:
            rows = [r for r in csv.reader(f) if r and int(float(r[0])) <= step]
        with open(path, "w", newline="") as f:
            csv.writer(f).writerows(rows)


# What must match for a checkpoint to be continued (pretrain.updates may grow; logging may change).
_RUN_IDENTITY = ("seed", "benchmark", "dataset", "value", "policy")


# Benchmark keys that only feed other sections (subgoal_mode -> policy.mode, dataset_name and
# dataset_version -> dataset.id), which count there.
_BENCHMARK_DEFAULTS_ONLY = ("subgoal_mode", "dataset_name", "dataset_version")


def _identity(config: dict, key: str):
    value = config.get(key)
    if key == "benchmark" and isinstance(value, dict):  # per-preset budgets (cpu_*) may change between runs
        value = {k: v for k, v in value.items() if not k.startswith("cpu_") and k not in _BENCHMARK_DEFAULTS_ONLY}
    return value


def _check_same_run(
    run_dir: Path, stored: dict, config: dict, identity=_RUN_IDENTITY, dir_key: str = "run_dir"
) -> None:
    changed = [k for k in identity if k in stored and _identity(stored, k) != _identity(config, k)]
    if stored.get("pretrain", {}).get("batch_size") not in (None, config["pretrain"]["batch_size"]):
        changed.append("pretrain.batch_size")
    if changed:
        raise ValueError(
            f"{run_dir} holds a run with a different {', '.join(changed)}; "
            f"pass another {dir_key}=... or resume=false to start over there"
        )


def _logger(kind: str, run_dir: Path):
    if kind == "csv":
        from torchrl.record.loggers import CSVLogger

        return CSVLogger(exp_name="logs", log_dir=str(run_dir))
    if kind == "tensorboard":
        from torchrl.record.loggers import TensorboardLogger

        return TensorboardLogger(exp_name="logs", log_dir=str(run_dir))
    raise ValueError(f"logger must be 'csv' or 'tensorboard', got {kind!r}")


def load_dataset(cfg: DictConfig, with_actions: bool = False):
    """The benchmark's action-free dataset (generated first if missing), corruptions applied.

    ``with_actions=True`` keeps the dataset's actions (baselines that need action labels only).
    """
    gen = data_recipe.data_config(cfg)
    layout = gen.layout() if isinstance(gen, (PointMazeDataConfig, AntMazeDataConfig)) else None  # mazes only
    with dataset_lock(cfg.dataset.id):  # a parallel job generating it: wait, then load it
        if not dataset_exists(cfg.dataset.id):
            data_recipe.refuse_foreign_id(cfg)
            print(f"Dataset {cfg.dataset.id} not found: generating it first.")
            data_recipe.run(cfg, out_dir=None)
    data_recipe.check_dataset_benchmark(cfg)  # before any training on it
    env = data_recipe.dataset_env(gen)
    td = load_transitions(cfg.dataset.id, with_actions=with_actions, expected_dims=env.observation_space)
    env.close()
    corruption = {k: v for k, v in OmegaConf.to_container(cfg.dataset.corruption).items() if v is not None}
    return apply_corruptions(td, corruption, layout=layout, seed=int(cfg.seed)), layout


def build_stage(cfg: DictConfig, td) -> OfflineStage:
    value_cfg = ValueConfig(**{**OmegaConf.to_container(cfg.value, resolve=True)})
    policy_cfg = PolicyConfig(**{**OmegaConf.to_container(cfg.policy, resolve=True)})
    return OfflineStage.build(
        td,
        value_cfg,
        policy_cfg,
        batch_size=int(cfg.pretrain.batch_size),
        success_threshold=float(cfg.benchmark.goal_threshold),
        seed=int(cfg.seed),
    )


def diagnose(stage: OfflineStage, layout, run_dir: Path, n_pairs: int, title: str) -> dict:
    if layout is None:  # no maze (Fetch): against the Euclidean distance in goal space, on dataset states
        data = stage.data
        result = goal_space_diagnostics(
            stage.value_loss.estimate_value, stage.policy, data.observations, data.achieved_goals, n_pairs=n_pairs
        )
        result["updates"] = stage.step
        (run_dir / "diagnostics.json").write_text(json.dumps(result, indent=2))
        return result
    at_rest = maze_observation_fn(stage.data.observations.shape[-1])  # PointMaze or AntMaze state
    spear = value_spearman(stage.value_loss.estimate_value, layout, n_pairs=n_pairs, observation_fn=at_rest)
    quality = subgoal_quality(stage.policy, layout, n_pairs=max(n_pairs // 2, 1), observation_fn=at_rest)
    result = {"value_spearman": spear["value_spearman"], **quality, "updates": stage.step}
    plot_offline_diagnostics(
        stage.value_loss.estimate_value,
        stage.policy,
        layout,
        spear,
        run_dir / "diagnostics.png",
        title,
        observation_fn=at_rest,
    )
    (run_dir / "diagnostics.json").write_text(json.dumps(result, indent=2))
    return result


def run(cfg: DictConfig) -> dict:
    if int(cfg.pretrain.updates) < 0 or int(cfg.pretrain.log_every) < 1 or int(cfg.pretrain.checkpoint_every) < 1:
        raise ValueError("pretrain.updates must be >= 0 and log_every, checkpoint_every >= 1")
    run_dir = Path(cfg.run_dir)
    run_dir.mkdir(parents=True, exist_ok=True)
    td, layout = load_dataset(cfg)
    stage = build_stage(cfg, td)
    config = OmegaConf.to_container(cfg, resolve=True)
    if cfg.resume and (run_dir / CHECKPOINT).exists():
        state = torch.load(run_dir / CHECKPOINT, map_location="cpu", weights_only=False)
        _check_same_run(run_dir, state.get("config", {}), config)
        stage.load_state_dict(state)
        _truncate_logs(run_dir / "logs", stage.step)
        print(f"Resuming {run_dir} from update {stage.step}.")
    (run_dir / "config.yaml").write_text(OmegaConf.to_yaml(cfg, resolve=True))
    logger = _logger(cfg.logger, run_dir)
    total = int(cfg.pretrain.updates)
    log_every, ckpt_every = int(cfg.pretrain.log_every), int(cfg.pretrain.checkpoint_every)
    t0, steps0 = time.perf_counter(), stage.step
    with tqdm(total=total, initial=stage.step, desc="pretrain", unit="upd", disable=not cfg.progress) as bar:
        while stage.step < total:
            metrics = stage.update()
            bar.update(1)
            if stage.step % log_every == 0 or stage.step == total:
                rate = (stage.step - steps0) / max(time.perf_counter() - t0, 1e-9)
                for key, value in metrics.items():
                    logger.log_scalar(f"train/{key}", value, step=stage.step)
                logger.log_scalar("time/updates_per_s", rate, step=stage.step)
                bar.set_postfix(v=f"{metrics['v_mean']:.1f}", bc=f"{metrics['bc_mse']:.3f}")
            if stage.step % ckpt_every == 0:
                stage.save(run_dir, config)
    stage.save(run_dir, config)
    result = {"updates": stage.step, "run_dir": str(run_dir)}
    if cfg.pretrain.diagnose:
        result.update(diagnose(stage, layout, run_dir, int(cfg.pretrain.diag_pairs), cfg.dataset.id))
        free = f", in free space {result['subgoal_free']:.1%}" if "subgoal_free" in result else ""
        print(
            f"Diagnostics ({run_dir}): value Spearman {result['value_spearman']:.3f}, "
            f"subgoals closer to the goal {result['subgoal_closer']:.1%}{free}"
        )
        if result.get("subgoal_closer_by_distance"):
            print(f"Subgoals closer, by maze distance (m): {format_by_distance(result['subgoal_closer_by_distance'])}")
    return result


def run_diagnose(cfg: DictConfig) -> dict:
    """Load a pretrained run directory and re-run the diagnostics on it."""
    run_dir = Path(cfg.run_dir)
    td, layout = load_dataset(cfg)
    stage = build_stage(cfg, td)
    stage.load(run_dir)
    result = diagnose(stage, layout, run_dir, int(cfg.pretrain.diag_pairs), cfg.dataset.id)
    print(json.dumps(result, indent=2))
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
