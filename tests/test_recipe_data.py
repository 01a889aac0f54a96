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
