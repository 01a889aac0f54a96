"""The offline stage end to end: exact resume, diagnostics, the egrpo-pretrain app."""

import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest
import torch
from conftest import run_app

from torchrl_egrpo.data.datasets import load_observations
from torchrl_egrpo.envs.mazes import MazeLayout
from torchrl_egrpo.evaluation.diagnostics import format_by_distance, subgoal_quality, value_image, value_spearman
from torchrl_egrpo.learners.offline import OfflineStage, PolicyConfig, ValueConfig
from torchrl_egrpo.runs.checkpoint import load_checkpoint


def _stage(td, seed=0):
    return OfflineStage.build(
        td,
        ValueConfig(hidden=16, depth=2),
        PolicyConfig(hidden=16, depth=2, subgoal_steps=5),
        batch_size=32,
        success_threshold=0.5,
        seed=seed,
        num_samples=2,
    )


def _flat_params(stage):
    return torch.cat([p.detach().flatten() for p in [*stage.value_loss.parameters(), *stage.policy.parameters()]])


def test_checkpoint_round_trip_and_exact_resume(umaze_tiny, tmp_path):
    td = load_observations(umaze_tiny[0])
    straight = _stage(td)
    for _ in range(6):
        straight.update()

    first = _stage(td)
    for _ in range(3):
        first.update()
    first.save(tmp_path)
    resumed = _stage(td, seed=123)  # different init: everything must come from the checkpoint
    resumed.load(tmp_path)
    assert resumed.step == 3
    for _ in range(3):
        resumed.update()
    assert torch.equal(_flat_params(straight), _flat_params(resumed))
    assert torch.equal(
        straight.value_loss.target_value_network_params["module", "net", "0", "weight"],
        resumed.value_loss.target_value_network_params["module", "net", "0", "weight"],
    )
    # the normalisers travel in the state dict
    assert torch.equal(resumed.policy.denoiser.obs_normalizer.loc, straight.policy.denoiser.obs_normalizer.loc)
    assert resumed.policy.denoiser.obs_normalizer.scale.ne(1).any()
    with pytest.raises(FileNotFoundError, match="egrpo-pretrain"):
        resumed.load(tmp_path / "nowhere")


def test_diagnostics_on_oracles():
    layout = MazeLayout.from_name("medium")

    def oracle_value(td):
        return -torch.as_tensor(layout.geodesic_distance(td["observation"][:, :2].numpy(), td["goal"].numpy())).float()

    assert value_spearman(oracle_value, layout, n_pairs=500)["value_spearman"] == pytest.approx(1.0)

    class NextCell:
        """Proposes the centre of the next cell on the shortest path (or the goal itself)."""

        def sample(self, obs, goal, ag=None, *, num_samples=None, generator=None):
            c_s, c_g = layout.cell_ids(obs[:, :2].numpy()), layout.cell_ids(goal.numpy())
            nxt = layout.centers[layout.next_hop[c_s, c_g]]
            out = np.where((c_s == c_g)[:, None], goal.numpy(), nxt)
            return torch.as_tensor(out).float().unsqueeze(-2)

    q = subgoal_quality(NextCell(), layout, n_pairs=500)
    assert q["subgoal_free"] == 1.0 and q["subgoal_closer"] > 0.9
    bins = q["subgoal_closer_by_distance"]
    assert sum(b["n"] for b in bins) == 500 and all(b["closer"] > 0.85 for b in bins)
    assert bins[0]["from"] == 0 and [b["from"] for b in bins[1:]] == [b["to"] for b in bins[:-1]]
    assert format_by_distance(bins).startswith(f"0-{bins[0]['to']:g}: ")

    class AwayWhenFar(NextCell):
        """The next cell for goals within 4 cells, the goal's opposite direction beyond."""

        def sample(self, obs, goal, ag=None, **kw):
            near = super().sample(obs, goal).squeeze(-2)
            far = torch.as_tensor(layout.geodesic_distance(obs[:, :2].numpy(), goal.numpy())) >= 4 * layout.scaling
            away = obs[:, :2] - 0.3 * (goal - obs[:, :2])
            return torch.where(far[:, None], away, near).unsqueeze(-2)

    bins = subgoal_quality(AwayWhenFar(), layout, n_pairs=500)["subgoal_closer_by_distance"]
    assert [b["closer"] > 0.85 for b in bins] == [b["to"] is not None and b["to"] <= 4 * layout.scaling for b in bins]

    class IntoWalls(NextCell):
        def sample(self, obs, goal, ag=None, **kw):
            return torch.full((obs.shape[0], 1, 2), 100.0)

    q = subgoal_quality(IntoWalls(), layout, n_pairs=100)
    assert q["subgoal_free"] == 0.0 and q["subgoal_closer"] == 0.0


def test_value_image_tiles_the_maze_with_walls_masked():
    layout = MazeLayout.from_name("large")
    goal = layout.cell_center(layout.free_cells[-1])

    def oracle_value(td):
        return -torch.as_tensor(layout.geodesic_distance(td["observation"][:, :2].numpy(), td["goal"].numpy())).float()

    res = 4
    image, extent = value_image(oracle_value, layout, goal, res=res)
    assert image.shape == (layout.n_rows * res, layout.n_cols * res)
    walls = np.repeat(np.repeat(layout.walls, res, 0), res, 1)
    assert np.isnan(image[walls]).all() and np.isfinite(image[~walls]).all()
    # each cell's block holds V at points inside that cell, row 0 at the maze's top
    r, c = layout.free_cells[0]
    block = image[r * res : (r + 1) * res, c * res : (c + 1) * res]
    centre = layout.cell_center((r, c))
    expected = oracle_value({"observation": torch.tensor(centre)[None], "goal": torch.tensor(goal)[None]})
    assert block.mean() == pytest.approx(float(expected), abs=0.5 * layout.scaling)
    x0, x1, y0, y1 = extent
    assert (x1 - x0, y1 - y0) == (layout.n_cols * layout.scaling, layout.n_rows * layout.scaling)
    assert np.nanmax(image) == pytest.approx(0.0, abs=0.5 * layout.scaling)  # the goal's own cell


def _pretrain(args, minari_root, **popen):
    env = {**os.environ, "MINARI_DATASETS_PATH": minari_root}
    cmd = [sys.executable, "-m", "egrpo_recipes.pretrain", "preset=tiny", "progress=false", *args]
    return subprocess.Popen(cmd, env=env, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, **popen)


def _steps(csv_path: Path) -> list[int]:
    return [int(float(line.split(",")[0])) for line in csv_path.read_text().splitlines() if line]


@pytest.mark.slow  # ~90 s; test_resume_refuses_a_different_run loads a checkpoint in the default suite
def test_pretrain_app_resumes_after_a_kill(tmp_path, minari_root):
    run_dir = tmp_path / "run"
    args = [
        f"run_dir={run_dir}",
        "pretrain.updates=400",
        "pretrain.checkpoint_every=50",
        "pretrain.log_every=10",
        "pretrain.diag_pairs=200",
    ]
    proc = _pretrain(args, minari_root)
    deadline = time.time() + 240
    while not (run_dir / "checkpoint.pt").exists() and time.time() < deadline and proc.poll() is None:
        time.sleep(0.2)
    time.sleep(0.5)
    proc.send_signal(signal.SIGKILL)
    proc.wait()
    killed_at = load_checkpoint(run_dir / "checkpoint.pt")["step"]
    assert 0 < killed_at < 400
    out, err = _pretrain(args, minari_root).communicate(timeout=300)
    assert f"Resuming {run_dir} from update {killed_at}" in out, err
    assert load_checkpoint(run_dir / "checkpoint.pt")["step"] == 400
    steps = _steps(run_dir / "logs" / "scalars" / "train" / "loss_value.csv")
    assert steps == list(range(10, 401, 10)), "metrics must be appended once per step, none lost or doubled"
    assert (
        "value Spearman" in out and (run_dir / "diagnostics.json").exists() and (run_dir / "diagnostics.png").exists()
    )


def _pretrain_here(*args):
    """The same command line in this process (conftest.run_app); the kill test above needs a real one."""
    return run_app("egrpo_recipes.pretrain", "preset=tiny", "progress=false", *args)


@pytest.mark.parametrize(
    "args, message",
    [
        (["value.mixture=[0.5,0.5,0.5]"], "must be >= 0 and sum to 1"),
        (["policy.mixture=[0.7,0.2]"], "sum to 1"),
        (["policy.subgoal_steps=0"], "subgoal_steps (k) must be an integer >= 1"),
        (["policy.diffusion_steps=0"], "N must be >= 1"),
        (["policy.awr=log"], "awr must be one of"),
        (["pretrain.batch_size=0"], "batch_size must be >= 1"),
    ],
)
def test_bad_config_gets_a_clear_error(tmp_path, minari_root, args, message):
    out = _pretrain_here(f"run_dir={tmp_path}", *args)
    assert out.returncode == 1 and message in out.stderr + out.stdout


def test_resume_refuses_a_different_run(tmp_path, minari_root):
    args = [f"run_dir={tmp_path}", "pretrain.updates=20", "pretrain.diagnose=false"]
    out = _pretrain_here(*args)
    assert out.returncode == 0 and (tmp_path / "checkpoint.pt").exists(), out.stderr
    out = _pretrain_here(*args, "value.expectile=0.9")
    assert out.returncode == 1 and "holds a run with a different value" in out.stderr
    # growing the number of updates continues the same run
    out = _pretrain_here(*args[:1], "pretrain.updates=30", "pretrain.diagnose=false")
    assert "Resuming" in out.stdout and load_checkpoint(tmp_path / "checkpoint.pt")["step"] == 30
