"""torchrl_egrpo.runs.logger.make_logger, and a Hydra sweep through the submitit launcher."""

from __future__ import annotations

import json
import os
import subprocess
import sys
import time
from pathlib import Path

import pytest

from torchrl_egrpo.runs.logger import make_logger


def test_csv_logger_writes_the_run_dir_layout(tmp_path):
    logger = make_logger("csv", tmp_path)
    logger.log_scalar("train/loss", 0.5, step=10)
    logger.log_scalar("train/loss", 0.25, step=20)
    logger.log_scalar("success_rate", 1.0, step=20)
    logger.close()
    scalars = tmp_path / "logs" / "scalars"
    assert (scalars / "train" / "loss.csv").read_text().splitlines() == ["10,0.5", "20,0.25"]
    assert (scalars / "success_rate.csv").read_text().splitlines() == ["20,1.0"]


def test_tensorboard_logger_writes_events(tmp_path):
    import tensorboard  # noqa: F401  (the dev extras install it: a missing one fails here, not skips)
    logger = make_logger("tensorboard", tmp_path)
    logger.log_scalar("train/loss", 0.5, step=1)
    logger.close()
    assert list((tmp_path / "logs").glob("events.out.tfevents.*"))


def _wandb_env(monkeypatch, tmp_path: Path, mode: str | None) -> None:
    """Keep W&B's files, settings and cache in tmp_path, and away from the network."""
    for var in ("WANDB_DIR", "WANDB_CONFIG_DIR", "WANDB_CACHE_DIR", "WANDB_DATA_DIR", "WANDB_ARTIFACT_DIR"):
        monkeypatch.setenv(var, str(tmp_path / "wandb-home" / var.lower()))
    monkeypatch.setenv("WANDB_SILENT", "true")
    monkeypatch.delenv("WANDB_API_KEY", raising=False)
    if mode is None:
        monkeypatch.delenv("WANDB_MODE", raising=False)
    else:
        monkeypatch.setenv("WANDB_MODE", mode)


@pytest.mark.timeout(120)
@pytest.mark.parametrize("env_mode", ["offline", None], ids=["WANDB_MODE=offline", "default"])
def test_wandb_logger_offline(tmp_path, monkeypatch, env_mode):
    import wandb  # noqa: F401  (the dev extras install it)
    _wandb_env(monkeypatch, tmp_path, env_mode)
    run_dir = tmp_path / "run"
    logger = make_logger("wandb", run_dir, exp_name="umaze-seed0", config={"seed": 7, "algo": {"name": "egrpo"}})
    run = logger.experiment
    assert run.offline and run.project == "torchrl_egrpo" and run.name == "umaze-seed0"
    assert run.config["seed"] == 7 and run.config["algo"] == {"name": "egrpo"}
    logger.log_scalar("eval/success_rate", 0.75, step=100)
    logger.close()
    runs = list((run_dir / "wandb").glob("offline-run-*"))
    assert len(runs) == 1, list(run_dir.rglob("*"))
    (records,) = runs[0].glob("run-*.wandb")  # what `wandb sync` uploads: config and history in one file
    deadline = time.monotonic() + 30  # W&B's service process may still be writing it after finish() returns
    while True:
        data = records.read_bytes()
        if (b'{"name":"egrpo"}' in data and b"eval/success_rate" in data) or time.monotonic() > deadline:
            break
        time.sleep(0.2)
    assert b'{"name":"egrpo"}' in data and b"eval/success_rate" in data


@pytest.mark.timeout(120)
def test_wandb_mode_from_environment(tmp_path, monkeypatch):
    """WANDB_MODE overrides the offline default (here: disabled, which writes no run)."""
    import wandb  # noqa: F401  (the dev extras install it)
    _wandb_env(monkeypatch, tmp_path, "disabled")
    logger = make_logger("wandb", tmp_path / "run")
    logger.log_scalar("x", 1.0, step=0)
    logger.close()
    assert not list(tmp_path.rglob("offline-run-*"))


def test_unknown_kind_raises(tmp_path):
    with pytest.raises(ValueError, match="csv, tensorboard, wandb"):
        make_logger("mlflow", tmp_path)
    assert not any(tmp_path.iterdir())


@pytest.mark.parametrize("kind", ["tensorboard", "wandb"])
def test_missing_package_names_the_extra(tmp_path, monkeypatch, kind):
    monkeypatch.setitem(sys.modules, kind, None)  # importlib.util.find_spec(kind) is now None
    with pytest.raises(ImportError, match=rf"pip install 'torchrl_egrpo\[{kind}\]'"):
        make_logger(kind, tmp_path)


@pytest.mark.slow  # an end-to-end run (make test-slow; .ci/run runs both marks)
@pytest.mark.timeout(300)
def test_submitit_local_sweep(tmp_path):
    """Two egrpo-data jobs through the submitit launcher (the SLURM code path, run on this machine)."""
    import hydra_plugins.hydra_submitit_launcher  # noqa: F401  (the dev extras install it)
    sweep = tmp_path / "sweep"
    env = {**os.environ, "MINARI_DATASETS_PATH": str(tmp_path / "minari"), "OMP_NUM_THREADS": "1"}
    proc = subprocess.run(
        [
            sys.executable,
            "-m",
            "egrpo_recipes.data",
            "-m",
            "hydra/launcher=submitit_local",
            "hydra.launcher.timeout_min=5",
            "benchmark=pointmaze_umaze,pointmaze_medium",
            "preset=tiny",
            "progress=false",
            "plot=false",
            f"hydra.sweep.dir={sweep}",
        ],
        env=env,
        capture_output=True,
        text=True,
        timeout=280,
    )
    logs = "\n".join(f"{p}:\n{p.read_text()[-2000:]}" for p in sorted(sweep.glob(".submitit/*/*_log.err")))
    assert proc.returncode == 0, proc.stderr[-4000:] + logs
    assert "Submitit 'local' sweep output dir" in proc.stdout + proc.stderr
    assert len(list(sweep.glob(".submitit/*/*_result.pkl"))) == 2, logs  # two submitit jobs, each finished
    datasets = {json.loads((sweep / str(n) / "summary.json").read_text())["dataset"] for n in (0, 1)}
    assert datasets == {"egrpo/pointmaze/umaze-diverse-tiny-v0", "egrpo/pointmaze/medium-diverse-tiny-v0"}
    for name in ("umaze", "medium"):
        assert (tmp_path / "minari" / "egrpo" / "pointmaze" / f"{name}-diverse-tiny-v0").is_dir()


def test_plot_curves_draws_each_panel_from_the_rows_that_have_it(tmp_path):
    from torchrl_egrpo.runs.metrics import plot_curves

    rows = [{"updates": 10, "loss_vae": 1.0}, {"updates": 20, "loss_vae": 0.5, "loss_qvalue": 2.0}]
    out = plot_curves(rows, tmp_path / "c.png", [("loss_vae", "vae"), ("loss_qvalue", "q")], x="updates")
    assert out.stat().st_size > 5_000
    with pytest.raises(KeyError, match="loss_actor"):
        plot_curves(rows, tmp_path / "d.png", [("loss_actor", "actor")], x="updates")
