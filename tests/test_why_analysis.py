"""The analyses of why EGR-PO helps (torchrl_egrpo.evaluation.analysis), on hand-built mazes, visits and values."""

import csv
from pathlib import Path

import numpy as np
import pytest

from torchrl_egrpo.envs.mazes import MazeLayout
from torchrl_egrpo.evaluation.analysis import (
    cell_coverage,
    gradient_field,
    half_cell_grid,
    half_cell_index,
    importance_map,
    path_agreement,
    value_spread_by_distance,
    weighted_coverage,
)

# a corridor of four free cells, (1, 1) to (1, 4); cell centres at x = -1.5, -0.5, 0.5, 1.5 (y = 0)
CORRIDOR = [[1, 1, 1, 1, 1, 1], [1, 0, 0, 0, 0, 1], [1, 1, 1, 1, 1, 1]]


@pytest.fixture
def corridor():
    return MazeLayout(CORRIDOR)


def test_importance_is_100_at_the_goal_and_0_at_the_farthest_free_half_cell(corridor):
    goal = corridor.cell_center((1, 4))  # its half-cell: the top-right quarter, (1.75, 0.25)
    points, weight = importance_map(corridor, goal)
    assert points.shape == (16, 2) and weight.shape == (16,)  # 4 free cells x 4 quarters; walls are not cells
    assert corridor.is_free(points).all()
    assert weight.max() == 100.0 and weight[half_cell_index(corridor, goal[None])[0]] == 100.0
    # along a straight corridor the maze distance between cells is the x distance: the far end's left
    # quarters (x = -1.75) are 3.5 from the goal's half-cell (x = 1.75): importance 0; x = -1.25 is 3 away
    left = points[:, 0] == -1.75
    assert np.allclose(weight[left], 0.0) and weight.min() == 0.0
    assert np.allclose(weight[points[:, 0] == -1.25], 100 * (1 - 3.0 / 3.5))
    order = np.argsort(points[:, 0])
    assert (np.diff(weight[order][::2]) >= -1e-9).all()  # nearer the goal, more important


def test_half_cells_of_positions_and_walls(corridor):
    c = corridor.cell_center((1, 2))
    xy = np.array([c + [-0.3, 0.3], c + [0.3, 0.3], c + [-0.3, -0.3], c + [0.3, -0.3], [0.0, 1.0]])
    idx = half_cell_index(corridor, xy)
    assert idx[:4].tolist() == [4, 5, 6, 7] and idx[4] == -1  # cell (1, 2) is free cell 1; (0, 3) is a wall
    assert np.allclose(half_cell_grid(corridor)[idx[:4]], c + 0.25 * np.array([[-1, 1], [1, 1], [-1, -1], [1, -1]]))


def test_weighted_coverage_is_each_window_s_mean_importance(corridor):
    goal = corridor.cell_center((1, 4))
    at_goal, far = goal + [0.2, 0.2], corridor.cell_center((1, 1)) + [-0.2, 0.0]
    positions = np.array([at_goal] * 4 + [far] * 4 + [at_goal, far] + [[0.0, 1.0]])
    steps = np.array([1, 10, 500, 1000, 1001, 1200, 1300, 2000, 2500, 2600, 2700])  # env steps count from 1
    rows = weighted_coverage(positions, steps, corridor, goal)
    assert [r["env_steps"] for r in rows] == [1000, 2000, 3000]
    assert [r["weighted_coverage"] for r in rows] == pytest.approx([100.0, 0.0, 50.0])
    assert [r["visits"] for r in rows] == [4, 4, 2]  # the position in the wall is left out
    with pytest.raises(ValueError, match="positions but"):
        weighted_coverage(positions[:3], steps, corridor, goal)


def test_weighted_coverage_weighs_each_visit_by_its_own_episode_s_goal(corridor):
    right, left = corridor.cell_center((1, 4)) + [0.2, 0.2], corridor.cell_center((1, 1)) + [-0.2, 0.2]
    positions = np.array([right, right, left, left])  # each episode at its own goal, then at the other's (the
    # two far ends: 3.5 apart, the farthest half-cells from each other)
    goals = np.array([right, left, left, right])
    rows = weighted_coverage(positions, np.array([1, 2, 3, 4]), corridor, goals, window=2)
    # each goal counts as its cell's centre, whose half-cell is the top-right quarter: x = 1.75 (right) and
    # -1.25 (left), 3.0 apart; the left end's outer quarter (x = -1.75) is 0.5 from the left goal, of 3.0
    assert [r["weighted_coverage"] for r in rows] == pytest.approx([50.0, 100 * (1 - 0.5 / 3.0) / 2])
    JITTER = np.array([[-0.4, -0.4], [0.4, -0.4], [0.4, -0.4], [-0.4, -0.4]])  # each still in its goal's cell
    jittered = weighted_coverage(positions, np.array([1, 2, 3, 4]), corridor, goals + JITTER, window=2)
    assert [r["weighted_coverage"] for r in jittered] == [r["weighted_coverage"] for r in rows]  # same cells
    one = weighted_coverage(positions, np.array([1, 2, 3, 4]), corridor, right, window=2)
    assert [r["weighted_coverage"] for r in one] == pytest.approx([100.0, 0.0])  # one goal for all: differs
    same = weighted_coverage(positions, np.array([1, 2, 3, 4]), corridor, np.stack([right] * 4), window=2)
    assert [r["weighted_coverage"] for r in same] == [r["weighted_coverage"] for r in one]
    with pytest.raises(ValueError, match="4 positions but 3 goals"):
        weighted_coverage(positions, np.array([1, 2, 3, 4]), corridor, goals[:3])
    with pytest.raises(ValueError, match="1 goals lie in a wall"):
        weighted_coverage(positions, np.array([1, 2, 3, 4]), corridor, np.array([right, left, left, [0.0, 1.0]]))


def test_cell_coverage_counts_cells_with_a_visit_near_their_centre(corridor):
    c = [corridor.cell_center((1, k)) for k in range(1, 5)]
    positions = np.array([c[0], c[1] + [0.4, 0.0], c[2] + [0.45, 0.45], c[0]])  # the third is 0.64 away
    steps = np.array([10, 1500, 1600, 2900])
    rows = cell_coverage(positions, steps, corridor)
    assert [(r["env_steps"], r["cell_coverage"]) for r in rows] == [(1000, 0.25), (2000, 0.5), (3000, 0.5)]


def test_value_spread_groups_by_distance_and_smooths():
    values = [1.0, 3.0, 0.0, 0.0, 0.0, 7.0, 2.0, 6.0]
    distances = [0.1, 0.9, 1.2, 1.5, 1.9, 2.5, 3.2, 3.7]  # bins of 1: [0, 1), [1, 2), [2, 3) (one state), [3, 4)
    rows = value_spread_by_distance(values, distances, bin_width=1.0, smooth=2)
    assert [r["distance"] for r in rows] == [0.5, 1.5, 3.5]  # a bin of one state has no spread: left out
    assert [r["std"] for r in rows] == pytest.approx([1.0, 0.0, 2.0])
    assert [r["count"] for r in rows] == [2, 3, 2] and rows[0]["mean"] == pytest.approx(2.0)
    assert [r["std_smoothed"] for r in rows] == pytest.approx([0.5, 0.5, 1.0])  # windows [0, 1], [0, 1], [1, 2]
    assert [r["std_smoothed"] for r in value_spread_by_distance(values, distances, 1.0, smooth=1)] == [1.0, 0.0, 2.0]
    with pytest.raises(ValueError, match="bin_width"):
        value_spread_by_distance(values, distances, bin_width=0.0)


def test_gradient_field_of_a_linear_function():
    points = np.random.default_rng(0).normal(size=(5, 2))
    grad = gradient_field(lambda p: 3.0 * p[:, 0] - 2.0 * p[:, 1], points)
    assert np.allclose(grad, [[3.0, -2.0]] * 5)


@pytest.mark.parametrize("maze", ["umaze", "medium", "large"])
def test_an_oracle_value_points_along_the_shortest_path_and_a_reversed_one_never(maze):
    layout = MazeLayout.from_name(maze)
    goal = layout.cell_center(layout.eval_tasks[0].goal)
    points = half_cell_grid(layout)
    oracle = gradient_field(lambda p: -layout.geodesic_distance(p, goal), points)
    assert path_agreement(oracle, points, layout, goal) == 1.0
    assert path_agreement(-oracle, points, layout, goal) == 0.0
    assert path_agreement(np.zeros_like(points), points, layout, goal) == 0.0  # no arrow agrees with nothing
    # straight at the goal, through the walls: right only where the maze allows it
    straight = goal - points
    assert 0.0 < path_agreement(straight, points, layout, goal) < 1.0


def test_an_oracle_value_agrees_with_the_path_in_antmaze_s_4_m_cells():
    from torchrl_egrpo.envs.goal_env import benchmark_layout

    layout = benchmark_layout("antmaze_large")
    goal = layout.cell_center(layout.eval_tasks[0].goal)
    points = half_cell_grid(layout)
    assert layout.scaling == 4.0 and len(points) == 4 * layout.num_free_cells  # four half-cells per free cell
    oracle = gradient_field(lambda p: -layout.geodesic_distance(p, goal), points)
    assert path_agreement(oracle, points, layout, goal) == 1.0
    assert path_agreement(-oracle, points, layout, goal) == 0.0


def test_egrpo_analyze_coverage_and_visitation_on_a_hand_built_antmaze_run(tmp_path):
    """AntMaze's 4 m cells through the CLI: visits at the goal weigh 100, and the farthest cell's 0."""
    from egrpo_recipes.analyze import run
    from omegaconf import OmegaConf

    from torchrl_egrpo.envs.goal_env import benchmark_layout
    from torchrl_egrpo.runs.visits import VISITS

    layout = benchmark_layout("antmaze_large")
    goal = layout.cell_center(layout.eval_tasks[0].goal)
    far = layout.centers[np.argmax(layout.geodesic_distance(layout.centers, goal))]
    # 1k steps at the goal, 1k at the farthest free cell's centre, then one visit at every free cell's centre
    visits = np.concatenate([np.tile(goal, (1000, 1)), np.tile(far, (1000, 1)), layout.centers]).astype(np.float32)
    run_dir = tmp_path / "antmaze_large__egrpo__seed0"
    run_dir.mkdir()
    benchmark = OmegaConf.load(Path(__file__).parents[1] / "recipes/conf/benchmark/antmaze_large.yaml")
    OmegaConf.save(
        OmegaConf.create({"algo": {"name": "egrpo"}, "tag": "", "benchmark": benchmark}), run_dir / "config.yaml"
    )
    np.savez_compressed(run_dir / VISITS, achieved_goal=visits, desired_goal=np.tile(goal, (len(visits), 1)))
    rows = run(["coverage", str(run_dir), "--out", str(tmp_path), "--reps", "50"])["rows"]
    assert [r["env_steps"] for r in rows] == [1000, 2000, 3000]
    assert rows[0]["weighted_coverage"] == pytest.approx(100.0, abs=3.0)  # the goal's half-cell, in 4 m cells
    assert rows[1]["weighted_coverage"] == pytest.approx(0.0, abs=3.0)  # the farthest cell
    assert rows[0]["cell_coverage"] == pytest.approx(1 / layout.num_free_cells) and rows[2]["cell_coverage"] == 1.0
    drawn = run(["visitation", str(run_dir), "--out", str(tmp_path), "--states", "100"])
    assert drawn["egrpo"] == {"run": str(run_dir), "states": 100, "max_env_step": len(visits)}
    states = list(csv.DictReader(open(tmp_path / "visitation.csv")))
    xy = np.array([[float(r["x"]), float(r["y"])] for r in states])
    assert len(states) == 100 and np.isin(xy.round(3), layout.centers.round(3)).all()  # 4 m cell centres


def test_the_visit_log_orders_steps_by_time_and_resumes_at_the_checkpoint(tmp_path):
    import torch
    from tensordict import TensorDict

    from torchrl_egrpo.runs.visits import VisitLog, read_episode_goals, read_visits

    def batch(t0):  # [2 envs, 3 steps]: env e's step t achieves (e, t), after env e's goal (10 e, -1)
        env, t = torch.meshgrid(torch.arange(2.0), torch.arange(t0, t0 + 3.0), indexing="ij")
        goal = torch.stack([10 * env, -torch.ones_like(t)], -1)
        return TensorDict({"next": {"achieved_goal": torch.stack([env, t], -1), "desired_goal": goal}}, [2, 3])

    log = VisitLog()
    log.add(batch(0))
    log.add(batch(3))
    assert len(log) == 12
    log.save(tmp_path / "visits.npz")
    goal, steps = read_visits(tmp_path)
    assert goal[:4].tolist() == [[0, 0], [1, 0], [0, 1], [1, 1]] and steps.tolist() == list(range(1, 13))
    assert read_episode_goals(tmp_path)[:4].tolist() == [[0, -1], [10, -1], [0, -1], [10, -1]]
    resumed = VisitLog.load(tmp_path / "visits.npz", env_steps=6)
    assert len(resumed) == 6 and resumed.goals().shape == (6, 2)  # a resume keeps the checkpoint's steps
    resumed.add(batch(6))
    assert resumed.save(tmp_path / "visits.npz") and read_episode_goals(tmp_path).shape == (12, 2)
    no_goal = VisitLog()  # an env without a desired goal: the positions alone
    no_goal.add(TensorDict({"next": {"achieved_goal": torch.zeros(2, 3, 2)}}, [2, 3]))
    (tmp_path / "alone").mkdir()
    no_goal.save(tmp_path / "alone" / "visits.npz")
    assert no_goal.goals() is None and read_episode_goals(tmp_path / "alone") is None
    assert len(VisitLog.load(tmp_path / "none.npz", env_steps=6)) == 0
    with pytest.raises(KeyError, match="achieved_goal"):
        log.add(TensorDict({}, [2]))
    empty = VisitLog()  # a run saved at 0 env steps, then resumed with a budget: it logs from its first step
    empty.save(tmp_path / "empty.npz")
    resumed = VisitLog.load(tmp_path / "empty.npz", env_steps=0)
    resumed.add(batch(0))
    assert resumed.goals().shape == (6, 2) and resumed.save(tmp_path / "empty.npz")


@pytest.mark.slow  # an end-to-end run (make test-slow; .ci/run runs both marks)
def test_egrpo_analyze_on_a_tiny_run(tmp_path, minari_root):
    import json
    import os

    from conftest import run_app
    from egrpo_recipes.analyze import run

    assert os.environ["MINARI_DATASETS_PATH"] == minari_root
    for seed in (0, 1):
        out = run_app("egrpo_recipes.train", "benchmark=pointmaze_umaze", "preset=tiny", "progress=false",
                      f"seed={seed}", "pretrain_seed=0", "online.env_steps=320", f"run_dir={tmp_path / 'pretrain'}",
                      f"train_dir={tmp_path / f'train{seed}'}")
        assert out.returncode == 0, out.stderr[-2000:]
    stage, runs, out = tmp_path / "pretrain", [tmp_path / "train0", tmp_path / "train1"], tmp_path / "figures"
    rows = run(["value-error", "--run-dir", str(stage), "--out", str(out)])["rows"]
    assert rows and all(r["std"] >= 0 for r in rows) and (out / "value_error.png").exists()
    assert [r["distance"] for r in rows] == sorted(r["distance"] for r in rows)
    shares = run(["guidance", "--run-dir", str(stage), "--out", str(out)])["agreement"]
    assert set(shares) == {"without", "with"} and all(0 <= v <= 1 for v in shares.values())
    assert json.loads((out / "guidance.json").read_text())["agreement"] == shares
    # another query of the same weights: V's field is the same, pi_h's subgoals now data states
    moved = run(
        ["guidance", "--run-dir", str(stage), "--out", str(tmp_path / "points"), "--set", "subgoal.support=points"]
    )
    assert moved["agreement"]["without"] == shares["without"] and moved["subgoal"]["support"] == "points"
    from egrpo_recipes.analyze import load_stage

    from torchrl_egrpo.modules import NearestPoint, ReachableFrom

    assert load_stage(stage, 0)[1].policy.support_points is None  # the stage's own query: the box alone
    policy = load_stage(stage, 0, ["subgoal.support=reachable", "subgoal.num_samples=4"])[1].policy
    assert isinstance(policy.support_points, ReachableFrom) and policy.num_samples == 4
    assert type(load_stage(stage, 0, ["subgoal.support=points"])[1].policy.support_points) is NearestPoint
    for bad in ("policy.hidden=[8]", "subgoal.supprt=points", "subgoal.support"):
        with pytest.raises(SystemExit, match="query setting"):
            run(["guidance", "--run-dir", str(stage), "--set", bad])
    from torchrl_egrpo.runs.visits import read_episode_goals, read_visits

    assert read_episode_goals(runs[0]).shape == (320, 2)  # the env's desired goal, beside each visit
    cov = run(["coverage", *map(str, runs), "--out", str(out), "--window", "80", "--reps", "100"])["rows"]
    assert [r["env_steps"] for r in cov] == [80, 160, 240, 320] and all(r["seeds"] == 2 for r in cov)
    task0 = run(["coverage", *map(str, runs), "--out", str(out), "--window", "80", "--reps", "100", "--task", "0"])
    assert [r["env_steps"] for r in task0["rows"]] == [80, 160, 240, 320]
    assert all(0 <= r["weighted_coverage"] <= 100 and 0 < r["cell_coverage"] <= 1 for r in cov)
    assert all(a["cell_coverage"] <= b["cell_coverage"] for a, b in zip(cov, cov[1:]))  # since the start: grows
    drawn = run(["visitation", *map(str, runs), "--out", str(out), "--states", "64"])
    assert drawn["egrpo"]["states"] == 64 and (out / "visitation.png").stat().st_size > 5_000
    states = list(csv.DictReader(open(out / "visitation.csv")))  # the drawn states: visited ones, in step order
    visits, steps = read_visits(runs[0])
    at = np.array([int(r["env_step"]) for r in states])
    assert len(states) == 64 and {r["method"] for r in states} == {"egrpo"} and (np.diff(at) > 0).all()
    xy = np.array([[float(r["x"]), float(r["y"])] for r in states])
    assert np.allclose(xy, visits[np.searchsorted(steps, at)], atol=1e-5)
    with pytest.raises(SystemExit, match="visits.npz|not an egrpo-train run"):
        run(["coverage", str(stage)])
    with pytest.raises(SystemExit, match="--task 7"):
        run(["guidance", "--run-dir", str(stage), "--task", "7"])
