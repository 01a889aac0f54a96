"""Tests that fail when learning breaks, not only when the code crashes.

Default suite: EGR-PO must learn PointMaze UMaze at the ``learn`` preset (a 30k-step dataset,
1.5k offline updates, 3k online env steps; 90 s on 2 cores at one thread).

How the setting and the threshold were chosen (``egrpo-train benchmark=pointmaze_umaze
preset=learn seed=<s> pretrain_seed=0``, one thread; success over 10 evaluation episodes at
1k / 2k / 3k env steps; the score is the mean of the last two; the runs are archived in
``benchmarks/results/learning_test/`` and tabled in BENCHMARKS.md, "Tests that fail when
learning breaks"):

With the replay buffer taking steps as they are collected (``online.write=steps``) and fused Adam
in the learners:

- egrpo, seeds 0-5: 0.1 0.3 0.2 / 1.0 0.6 0.9 / 0.0 0.5 0.2 / 0.9 0.7 0.8 / 0.0 0.0 0.9 /
  0.7 0.3 0.7, scores 0.25 / 0.75 / 0.35 / 0.75 / 0.45 / 0.50;
- egrpo_no_subgoal, seeds 0 and 1: scores 0.00 and 0.05 (0.0 0.0 0.0 / 0.4 0.1 0.0).

With each evaluation also restarting from its seed (the same tasks and pi_h noise at every
evaluation): egrpo seeds 0-2 score 0.60 / 0.75 / 0.35 (0.0 0.6 0.6 / 1.0 0.7 0.8 / 0.0 0.7 0.0); with
``online.collector=async online.evaluation=worker`` 0.50 / 0.75 / 0.20
(``benchmarks/results/learning_test/w23b_*``).

The threshold 0.15 lies midway between the lowest EGR-PO seed of the first set (0.25, the test's
seed 0) and the highest no-subgoal run (0.05): 0.10 of margin each way. With whole episodes
(``online.write=episodes``) and torch's default Adam the same seeds scored 0.85 / 0.60 / 0.30 / 0.75
(BENCHMARKS.md, "Tests that fail when learning breaks"). Q_g on the relabelled goal
(``algo.guide_goal=relabelled``) learns later but scores inside EGR-PO's seed spread, so the
unit tests in ``test_guided_sac.py`` check that wiring directly.
"""

from __future__ import annotations

import csv
import os

import pytest
import torch
from conftest import run_app

LEARN = ["benchmark=pointmaze_umaze", "preset=learn", "progress=false"]
THRESHOLD = 0.15


def _score(train_dir) -> float:
    with open(train_dir / "metrics.csv") as f:
        rows = list(csv.DictReader(f))
    assert [int(float(r["env_steps"])) for r in rows][-2:] == [2000, 3040]
    curve = [float(r["success_rate"]) for r in rows]
    print(f"learning curve (success at 0 / 1k / 2k / 3k env steps): {curve}")
    return sum(curve[-2:]) / 2, curve


def _train(tmp_path, minari_root, *args):
    assert os.environ["MINARI_DATASETS_PATH"] == minari_root  # conftest's throw-away store
    # one thread: the run repeats the measured one exactly (float sums differ with the thread count,
    # and a 3k-step run is then a new draw of its seed noise); run_app restores the thread count
    torch.set_num_threads(1)
    out = run_app(
        "egrpo_recipes.train",
        *LEARN,
        f"run_dir={tmp_path / 'pretrain'}",
        f"train_dir={tmp_path / 'train'}",
        *args,
    )
    assert out.returncode == 0, out.stderr[-3000:]
    return _score(tmp_path / "train")


@pytest.mark.slow  # an end-to-end run (make test-slow; .ci/run runs both marks)
def test_egrpo_learns_umaze_at_the_learn_preset(tmp_path, minari_root):
    score, curve = _train(tmp_path, minari_root, "seed=0")
    assert score >= THRESHOLD, f"EGR-PO's success at 2k-3k env steps fell to {score:.2f} (< {THRESHOLD}); curve {curve}"


# ---------------------------------------------------------------- slow: the larger claims (make test-slow)
MEDIUM = ["benchmark=pointmaze_medium", "preset=cpu", "progress=false", "seed=0"]


def _medium(root, minari_root, algo: str) -> list[float]:
    """One cpu-preset run on PointMaze medium (20k env steps), all algos on one offline stage."""
    assert os.environ["MINARI_DATASETS_PATH"] == minari_root
    out = run_app(
        "egrpo_recipes.train", *MEDIUM, f"algo={algo}", f"run_dir={root / 'pretrain'}", f"train_dir={root / algo}"
    )
    assert out.returncode == 0, out.stderr[-3000:]
    with open(root / algo / "metrics.csv") as f:
        return [float(r["success_rate"]) for r in csv.DictReader(f)]


@pytest.fixture(scope="module")
def medium_root(tmp_path_factory):
    return tmp_path_factory.mktemp("medium")


@pytest.mark.long  # ~35 min on 2 cores: the offline stage (20k updates), then two 20k-step runs (make test-long)
@pytest.mark.timeout(3600)  # over the suite's 600 s per test
def test_egrpo_beats_sac_her_on_pointmaze_medium(medium_root, minari_root):
    """At 15k-20k env steps EGR-PO's five archived seeds score 0.70-0.85 (mean of the last two
    evaluations), SAC+HER's 0.00-0.15 (BENCHMARKS.md, PointMaze medium)."""
    egrpo, sac_her = (_medium(medium_root, minari_root, algo) for algo in ("egrpo", "sac_her"))
    late = lambda curve: sum(curve[-2:]) / 2  # noqa: E731
    assert late(egrpo) >= 0.5, egrpo
    assert late(egrpo) >= late(sac_her) + 0.3, (egrpo, sac_her)


@pytest.mark.long  # ~10 min more (the egrpo run of the test above is reused when it ran first)
@pytest.mark.timeout(3600)
def test_the_guiding_critic_speeds_up_learning_on_pointmaze_medium(medium_root, minari_root):
    """With Q_g on the behaviour subgoal, EGR-PO's success at 5k env steps was 0.4-0.8 in five seeds,
    without Q_g (``egrpo_no_guidance``) 0.0-0.2; by 20k both end near 0.85 (BENCHMARKS.md)."""
    egrpo, no_guidance = (_medium(medium_root, minari_root, algo) for algo in ("egrpo", "egrpo_no_guidance"))
    assert egrpo[1] >= 0.3, egrpo  # the evaluation at 5k env steps
    assert egrpo[1] >= no_guidance[1] + 0.2, (egrpo, no_guidance)
