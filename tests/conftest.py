"""Shared fixtures. Every test writes datasets to a throw-away Minari store."""

from __future__ import annotations

import contextlib
import importlib
import io
import json
import logging
import os
import subprocess
import sys
import tempfile
from pathlib import Path

import pytest
import torch
from tensordict import TensorDict

_MINARI_ROOT = tempfile.mkdtemp(prefix="egrpo-test-minari-")
os.environ["MINARI_DATASETS_PATH"] = _MINARI_ROOT
# The apps' device=auto would pick a GPU where there is one: the suite's exact values are the CPU's.
# EGRPO_DEVICE=cuda pytest runs the whole suite on a GPU.
os.environ.setdefault("EGRPO_DEVICE", "cpu")


@pytest.fixture(scope="session")
def minari_root() -> str:
    return _MINARI_ROOT


def make_synthetic(lengths, goal_dim: int = 2) -> TensorDict:
    """Flat transitions whose states encode their own indices.

    State ``j`` of episode ``e`` (global state index ``s``) has observation
    ``[s, e, j, 0]`` and achieved goal ``[s, 0]``: distinct states are >= 1
    apart, so with a 0.5 threshold a goal is reached only at its own state.
    """
    rows, nrows, eps = [], [], []
    s = 0
    for e, length in enumerate(lengths):
        states = [[s + j, e, j, 0.0] for j in range(length + 1)]
        rows += states[:-1]
        nrows += states[1:]
        eps += [e] * length
        s += length + 1
    obs, nobs = torch.tensor(rows), torch.tensor(nrows)
    n = obs.shape[0]
    ag = torch.zeros(n, goal_dim)
    ag[:, 0] = obs[:, 0]
    nag = torch.zeros(n, goal_dim)
    nag[:, 0] = nobs[:, 0]
    done = torch.zeros(n, 1, dtype=torch.bool)
    return TensorDict(
        {
            "observation": obs,
            "achieved_goal": ag,
            "episode": torch.tensor(eps),
            "next": {"observation": nobs, "achieved_goal": nag, "terminated": done, "truncated": done, "done": done},
        },
        batch_size=[n],
    )


@pytest.fixture
def synthetic():
    return make_synthetic


@pytest.fixture(scope="session")
def umaze_tiny(minari_root):
    """A small generated UMaze dataset (id, generator config, raw episodes)."""
    from torchrl_egrpo.data.datasets import save_minari_dataset
    from torchrl_egrpo.data.pointmaze import PointMazeDataConfig, generate_pointmaze_episodes

    cfg = PointMazeDataConfig(maze="umaze", num_steps=1500, episode_length=300, seed=3, show_progress=False)
    episodes, stats, env = generate_pointmaze_episodes(cfg)
    dataset_id = "egrpo/pointmaze/umaze-diverse-tiny-v0"
    save_minari_dataset(
        dataset_id,
        episodes,
        env,
        generator_metadata={**cfg.to_dict(), **stats},
        description="test",
        algorithm_name="test",
        overwrite=True,
    )
    return dataset_id, cfg, episodes


def write_fake_run(
    root: Path,
    algo: str,
    seed: int,
    curve,
    complete=True,
    steps=(0, 5000, 10000),
    tag="",
    train=None,
    progress=None,
    dataset="egrpo/pointmaze/medium-diverse-cpu-v0",
    prior=None,
):
    """A run directory as egrpo-train writes it (config.yaml, metrics.csv, summary.json when complete)."""
    d = root / f"pointmaze_medium__{algo}{tag}__cpu__seed{seed}"
    d.mkdir(parents=True)
    (d / "config.yaml").write_text(
        f"seed: {seed}\ntag: '{tag}'\nbenchmark:\n  name: pointmaze_medium\nalgo:\n  name: {algo}\n"
        + (f"  prior: {prior}\n" if prior is not None else "")
        + f"online:\n  env_steps: {steps[-1]}\ndataset:\n  id: {dataset}\n"
    )
    if train is None:
        rows = ["env_steps,updates,success_rate"] + [f"{s},{s},{v}" for s, v in zip(steps, curve)]
    else:  # as egrpo-train logs it: empty where no training episode finished
        rows = ["env_steps,updates,success_rate,train_success_rate"]
        rows += [f"{s},{s},{v},{'' if t is None else t}" for s, v, t in zip(steps, curve, train)]
    if progress is not None:  # evaluate_success's progress column
        rows = [f"{row},{p}" for row, p in zip(rows, ["progress", *progress])]
    (d / "metrics.csv").write_text("\n".join(rows) + "\n")
    if complete:
        (d / "summary.json").write_text(json.dumps({"env_steps": steps[len(curve) - 1]}))
    return d


def low_level_batch(n: int = 64, seed: int = 0) -> TensorDict:
    """A random batch of low-level transitions: 4-d states, 2-d goals (``subgoal``), 2-d actions, reward -1."""
    g = torch.Generator().manual_seed(seed)
    obs, goal = torch.randn(n, 4, generator=g), torch.randn(n, 2, generator=g)
    return TensorDict(
        {
            "observation": obs,
            "subgoal": goal,
            "action": torch.rand(n, 2, generator=g) * 2 - 1,
            "next": {
                "observation": obs + 0.1,
                "subgoal": goal,
                "reward": -torch.ones(n, 1),
                "done": torch.zeros(n, 1, dtype=torch.bool),
                "terminated": torch.zeros(n, 1, dtype=torch.bool),
            },
        },
        batch_size=[n],
    )


def run_app(module: str, *args: str) -> subprocess.CompletedProcess:
    """``python -m <module> <args>`` for one of our Hydra entry points, run in this process.

    The same path as the command line (Hydra parses ``args``, reports an error on stderr and
    exits 1), without a new interpreter: a subprocess spends about 8 s of CPU importing torch,
    TorchRL and MuJoCo before it starts, and the suite runs dozens. Tests that need a real
    process (a kill, the README's commands, a multirun) still start one.
    """
    main = importlib.import_module(module).main
    out, err = io.StringIO(), io.StringIO()
    argv, threads = sys.argv, torch.get_num_threads()
    root = logging.getLogger()
    handlers, level = list(root.handlers), root.level
    sys.argv, code = [module, *args], 0
    try:
        with contextlib.redirect_stdout(out), contextlib.redirect_stderr(err):
            main()
    except SystemExit as exit_:
        code = exit_.code if isinstance(exit_.code, int) else int(exit_.code is not None)
    finally:  # what a run sets for its process: argv, torch's threads, Hydra's logging
        sys.argv = argv
        torch.set_num_threads(threads)
        root.handlers[:] = handlers
        root.setLevel(level)
    return subprocess.CompletedProcess([module, *args], code, out.getvalue(), err.getvalue())


def replay_episodes(lengths, env_of=None):
    """Steps whose achieved goal encodes (episode, step): next achieved goal = [10 e + t + 1, 0]."""
    tds = []
    for e, n in enumerate(lengths):
        t = torch.arange(n, dtype=torch.float32)
        ag = torch.stack([10 * e + t, torch.zeros(n)], -1)
        done = torch.zeros(n, 1, dtype=torch.bool)
        done[-1] = True
        tds.append(
            TensorDict(
                {
                    "observation": torch.cat([ag, torch.full((n, 1), float(e)), t[:, None]], -1),
                    "achieved_goal": ag,
                    "subgoal": torch.full((n, 2), 1000.0),  # never reached: reward -1 unless relabelled
                    "next": {
                        "achieved_goal": ag + torch.tensor([1.0, 0.0]),
                        "subgoal": torch.full((n, 2), 1000.0),
                        "reward": torch.zeros(n, 1),
                        "done": done,
                        "terminated": done.clone(),
                        "truncated": torch.zeros(n, 1, dtype=torch.bool),
                    },
                },
                [n],
            )
        )
    return tds


def goal_batch(n=16, seed=0) -> TensorDict:
    """Random goal-conditioned transitions (4-d states, 2-d goals and actions), a quarter of them ending at the goal."""
    g = torch.Generator().manual_seed(seed)
    r = lambda *s: torch.randn(*s, generator=g)  # noqa: E731
    done = torch.rand(n, 1, generator=g) < 0.25
    return TensorDict(
        {
            "observation": r(n, 4),
            "subgoal": r(n, 2),
            "action": torch.rand(n, 2, generator=g) * 1.8 - 0.9,
            "next": {
                "observation": r(n, 4),
                "subgoal": r(n, 2),
                "reward": done.float() - 1.0,
                "done": done,
                "terminated": done,
            },
        },
        [n],
    )


def study_script(script: str, tmp_path: Path, **env: str):
    """A runner of ``bash benchmarks/studies/<script> ARGS`` at the tiny preset, its run directories, archive and
    datasets under ``tmp_path`` (``env`` adds to the script's settings): each call asserts that the script exits 0
    and returns its output."""
    path = Path(__file__).resolve().parents[1] / "benchmarks" / "studies" / script
    full = {**os.environ, "MINARI_DATASETS_PATH": str(tmp_path / "minari"), "PY": sys.executable, "PRESET": "tiny",
            "ROOT": str(tmp_path / "root"), "OUT": str(tmp_path / "archive"), **env}

    def run(*args: str) -> str:
        done = subprocess.run(["bash", str(path), *args], capture_output=True, text=True, env=full, timeout=900)
        assert done.returncode == 0, (done.stdout + done.stderr)[-3000:]
        return done.stdout + done.stderr

    return run
