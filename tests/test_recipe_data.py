"""egrpo-data end to end, through its command line (in this process: conftest.run_app)."""

import json
import os
from pathlib import Path

import pytest
from conftest import run_app


def _run(args, tmp_path, minari_root):
    assert os.environ["MINARI_DATASETS_PATH"] == minari_root  # conftest's throw-away store
    return run_app("egrpo_recipes.data", *args, f"hydra.run.dir={tmp_path}", "progress=false")


def test_generate_then_reuse(tmp_path, minari_root):
    args = ["benchmark=pointmaze_medium", "preset=tiny", "dataset.variant=play", "seed=2"]
    first = _run(args, tmp_path / "a", minari_root)
    assert first.returncode == 0, first.stderr
    assert "Dataset egrpo/pointmaze/medium-play-tiny-v0 (maze medium)" in first.stdout
    summary = json.loads((tmp_path / "a" / "summary.json").read_text())
    assert summary["steps"] == 3000 and summary["episodes"] == 5 and summary["goal_successes"] > 0
    assert (tmp_path / "a" / "dataset.png").stat().st_size > 10_000
    assert (Path(minari_root) / "egrpo/pointmaze/medium-play-tiny-v0/data/main_data.hdf5").exists()

    second = _run([*args, "seed=3", "dataset.corruption.segments=2"], tmp_path / "b", minari_root)
    assert second.returncode == 0, second.stderr
    assert "exists; loading it" in second.stdout and "other parameters" in second.stdout
    corrupted = json.loads((tmp_path / "b" / "summary.json").read_text())
    assert corrupted["episodes"] == 10 and corrupted["corruption"] == {"segments": 2}


@pytest.mark.parametrize(
    "args, message",
    [
        (["benchmark=pointmaze_spiral"], "pointmaze_spiral"),
        (["dataset.variant=expert", "preset=tiny"], "variant must be one of"),
        (["dataset.corruption.remove_region=middle", "preset=tiny"], "region must be one of"),
    ],
)
def test_bad_config_gets_a_clear_error(tmp_path, minari_root, args, message):
    out = _run(args, tmp_path, minari_root)
    assert out.returncode != 0
    assert message in out.stderr + out.stdout


def test_only_the_benchmarks_own_id_is_generated(tmp_path, minari_root):
    foreign = "egrpo/pointmaze/medium-diverse-tiny-v9"  # medium's name, asked of umaze
    out = _run(["benchmark=pointmaze_umaze", "preset=tiny", f"dataset.id={foreign}"], tmp_path, minari_root)
    assert out.returncode != 0
    assert "generates only its own dataset (egrpo/pointmaze/umaze-diverse-tiny-v0" in out.stderr + out.stdout
    assert not (Path(minari_root) / foreign).exists()


def test_a_dataset_holding_another_mazes_data_is_refused_by_every_app(tmp_path, minari_root, umaze_tiny):
    """Our datasets store their maze: egrpo-data, egrpo-pretrain and egrpo-train check it before use."""
    import shutil

    src = Path(minari_root) / umaze_tiny[0]
    medium_id = "egrpo/pointmaze/medium-diverse-tiny-v0"  # medium's own id, with umaze's data in it
    dst = Path(minari_root) / medium_id
    shutil.rmtree(dst, ignore_errors=True)
    shutil.copytree(src, dst)
    try:
        for module, extra in (
            ("egrpo_recipes.data", [f"hydra.run.dir={tmp_path / 'data'}"]),
            ("egrpo_recipes.pretrain", [f"run_dir={tmp_path / 'pretrain'}"]),
            ("egrpo_recipes.train", [f"run_dir={tmp_path / 'pretrain'}", f"train_dir={tmp_path / 'train'}"]),
        ):
            out = run_app(module, "benchmark=pointmaze_medium", "preset=tiny", "progress=false", *extra)
            assert out.returncode != 0, module
            assert "was generated on maze 'umaze'" in out.stderr + out.stdout, module
        assert not (tmp_path / "pretrain" / "checkpoint.pt").exists()
    finally:
        shutil.rmtree(dst)
