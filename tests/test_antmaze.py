"""AntMaze: the goal env, the waypoint + controller dataset generator, and tiny end-to-end runs."""

import hashlib
import json
import os
import sys

import numpy as np
import pytest
import torch
from conftest import run_app, study_script
from torchrl.data import Bounded
from torchrl.envs.utils import check_env_specs

from torchrl_egrpo.data.antmaze import AntMazeDataConfig, generate_antmaze_episodes
from torchrl_egrpo.data.controllers import DEFAULT_CONTROLLER, AntController
from torchrl_egrpo.envs import achieved_goal_dims, benchmark_layout, default_episode_steps, make_goal_env
from torchrl_egrpo.envs.ant import ANT_OBS_DIM, ANT_STATE_DIM
from torchrl_egrpo.envs.antmaze import ANTMAZE_SUCCESS_RADIUS, make_antmaze_env
from torchrl_egrpo.envs.mazes import MAZE_MAPS
from torchrl_egrpo.modules.low_level import LowLevelConfig, make_low_level_networks


@pytest.fixture(scope="module")
def untrained_controller(tmp_path_factory):
    """A controller of the right shape with random weights (the tests do not depend on the committed one)."""
    torch.manual_seed(0)
    cfg = LowLevelConfig(hidden=32, depth=2)
    actor, _, _ = make_low_level_networks(ANT_OBS_DIM, 2, Bounded(-1.0, 1.0, (8,)), cfg, goal_key="target")
    controller = AntController.from_actor(actor, cfg)
    path = controller.save(tmp_path_factory.mktemp("ctrl") / "controller.pt")
    return controller, path


@pytest.mark.parametrize("benchmark, steps", [("antmaze_umaze", 700), ("antmaze_medium", 1000)])
def test_goal_env_specs_and_state(benchmark, steps):
    env = make_goal_env(benchmark, num_envs=2, seed=0)
    check_env_specs(env)
    td = env.reset()
    assert td["observation"].shape == (2, ANT_STATE_DIM) and td["achieved_goal"].shape == (2, 2)
    torch.testing.assert_close(td["observation"][:, :2], td["achieved_goal"])  # D4RL's state: x, y first
    assert default_episode_steps(benchmark) == steps and achieved_goal_dims(benchmark) == (0, 1)
    layout = benchmark_layout(benchmark)
    assert layout.scaling == 4.0 and len(layout.eval_tasks) == 1  # D4RL's one evaluation goal
    goal = layout.cell_center(layout.eval_tasks[0].goal)
    assert np.linalg.norm(td["desired_goal"][0].numpy() - goal) < 0.25 * 4.0 + 1e-6  # the env's goal noise


def test_success_is_d4rl_s_radius_and_ends_the_episode():
    env = make_antmaze_env(MAZE_MAPS["umaze"], max_episode_steps=50)
    obs, _ = env.reset(seed=0, options={"reset_cell": np.array([3, 1]), "goal_cell": np.array([1, 1])})
    inner = env.unwrapped
    for offset, expected in ((0.45, True), (0.6, False)):
        inner.goal = obs["achieved_goal"] + np.array([offset, 0.0])
        obs, reward, terminated, _, info = env.step(np.zeros(8))
        near = np.linalg.norm(obs["achieved_goal"] - obs["desired_goal"]) <= ANTMAZE_SUCCESS_RADIUS
        assert bool(info["success"][0]) == near == expected and terminated == expected and reward == float(expected)


def test_generator_shapes_metadata_and_coverage(untrained_controller):
    controller, path = untrained_controller
    cfg = AntMazeDataConfig(maze="umaze", num_steps=400, episode_length=200, seed=0, show_progress=False)
    episodes, stats, env = generate_antmaze_episodes(cfg, controller)
    assert len(episodes) == 2 and stats["steps"] == 400 and 0.0 <= stats["flipped_share"] <= 1.0
    ep = episodes[0]
    assert ep.observations["observation"].shape == (201, ANT_STATE_DIM) and ep.actions.shape == (200, 8)
    np.testing.assert_allclose(ep.observations["observation"][:, :2], ep.observations["achieved_goal"])
    assert np.abs(ep.actions).max() <= 1.0 and ep.truncations[-1] and not ep.terminations.any()
    assert "controller_sha256" not in stats  # a controller passed in has no file to name
    # the same config and controller give the same data; a loaded controller's file is named in the stats
    loaded = AntController.load(path)
    again, again_stats, _ = generate_antmaze_episodes(cfg, loaded)
    np.testing.assert_allclose(again[0].observations["observation"], ep.observations["observation"], atol=1e-5)
    assert again_stats["controller_sha256"] == hashlib.sha256(path.read_bytes()).hexdigest()[:16]
    assert again_stats["controller_env_steps"] == -1  # saved without its training steps
    assert cfg.to_dict()["maze_map"] == MAZE_MAPS["umaze"] and cfg.layout().scaling == 4.0
    with pytest.raises(ValueError, match="variant"):
        AntMazeDataConfig(variant="expert")


@pytest.mark.parametrize("end_on_flip", [True, False])
def test_an_ant_on_its_back_ends_its_episode(monkeypatch, untrained_controller, end_on_flip):
    """end_on_flip: the episode is cut (truncated) at the flip and the next one starts; the steps add up."""
    import torchrl_egrpo.data.antmaze as antmaze_data

    calls = {"n": 0}

    def every_150th(state):  # stands in for the ant landing on its back every 150 steps
        calls["n"] += 1
        return calls["n"] % 150 == 0

    monkeypatch.setattr(antmaze_data, "torso_upside_down", every_150th)
    cfg = AntMazeDataConfig(maze="umaze", num_steps=400, episode_length=200, end_on_flip=end_on_flip, seed=0)
    cfg.show_progress = False
    episodes, stats, _ = generate_antmaze_episodes(cfg, untrained_controller[0])
    lengths = [len(e.actions) for e in episodes]
    assert sum(lengths) == stats["steps"] == 400
    if end_on_flip:
        assert lengths == [150, 150, 100] and stats["episodes_ended_on_flip"] == 2
        assert all(e.truncations[-1] and not e.terminations.any() for e in episodes)
        assert all(len(e.observations["observation"]) == n + 1 for e, n in zip(episodes, lengths))
    else:
        assert lengths == [200, 200] and stats["episodes_ended_on_flip"] == 0
    assert stats["flipped_share"] == pytest.approx(2 / 400)


@pytest.mark.skipif(not DEFAULT_CONTROLLER.exists(), reason="no committed ant controller")
def test_committed_controller_covers_the_umaze():
    """With the trained controller, the data visits every cell of the U-maze and reaches goals."""
    from tensordict import TensorDict

    from torchrl_egrpo.data.summary import summarize_maze_dataset
    from torchrl_egrpo.envs.antmaze import ANTMAZE_SUCCESS_RADIUS

    cfg = AntMazeDataConfig(maze="umaze", num_steps=3000, episode_length=1000, seed=0, show_progress=False)
    episodes, stats, _ = generate_antmaze_episodes(cfg)

    def cat(key):
        return torch.as_tensor(np.concatenate([e.observations[key] for e in episodes]), dtype=torch.float32)

    lengths = [len(e.actions) for e in episodes]  # 1000 unless the ant flipped (end_on_flip)
    starts = np.cumsum([0] + [n + 1 for n in lengths[:-1]])
    first = torch.cat([torch.arange(n) + int(s) for n, s in zip(lengths, starts)])  # each episode's rows 0..n-1
    ag, dg = cat("achieved_goal"), cat("desired_goal")
    assert sum(lengths) == 3000
    td = TensorDict(
        {
            "episode": torch.arange(len(lengths)).repeat_interleave(torch.tensor(lengths)),
            "achieved_goal": ag[first],
            "next": {"achieved_goal": ag[first + 1], "desired_goal": dg[first + 1]},
        },
        [3000],
    )
    summary = summarize_maze_dataset(td, cfg.layout(), radius=ANTMAZE_SUCCESS_RADIUS)
    assert summary["cell_coverage"] >= 5 / 7, summary
    assert summary["goal_successes"] == stats["goals_reached"]  # the summary counts what the generator saw


def _run(tmp_path, minari_root, controller, algo):
    assert os.environ["MINARI_DATASETS_PATH"] == minari_root  # conftest's throw-away store
    return run_app(
        "egrpo_recipes.train", "benchmark=antmaze_umaze", f"algo={algo}", "preset=tiny",
        f"run_dir={tmp_path / 'pretrain'}", f"train_dir={tmp_path / algo}", "progress=false",
        "online.env_steps=120", "online.eval_every=120", "online.max_episode_steps=40",
        f"benchmark.generator.controller={controller}", "benchmark.episode_length=300",
    )


# SAC+HER's AntMaze run is in `make test-slow`: the same online loop runs for SAC+HER on Sawyer
@pytest.mark.parametrize("algo", ["egrpo", pytest.param("sac_her", marks=pytest.mark.slow)])
def test_tiny_end_to_end_run(tmp_path, minari_root, untrained_controller, algo):
    """Dataset generated with the controller, offline stage (EGR-PO), online run: metrics and summary written."""
    out = _run(tmp_path, minari_root, untrained_controller[1], algo)
    assert out.returncode == 0, out.stderr[-3000:]
    summary = json.loads((tmp_path / algo / "summary.json").read_text())
    assert summary["benchmark"] == "antmaze_umaze" and summary["env_steps"] == 120 and summary["updates"] > 0
    if algo == "egrpo":
        assert summary["config"]["dataset"]["id"] == "egrpo/antmaze/umaze-diverse-tiny-v1"
        diag = json.loads((tmp_path / "pretrain" / "diagnostics.json").read_text())
        assert -1.0 <= diag["value_spearman"] <= 1.0 and 0.0 <= diag["subgoal_closer"] <= 1.0


@pytest.mark.skipif(not DEFAULT_CONTROLLER.exists(), reason="no committed ant controller")
def test_the_data_behaviour_on_the_evaluation_task():
    """benchmarks/studies/antmaze_ceiling.py: the planner + controller from D4RL's umaze start gets part of the way."""
    sys.path.insert(0, os.path.join(os.path.dirname(__file__), "..", "benchmarks", "studies"))
    import antmaze_ceiling

    row = antmaze_ceiling.run_episodes("antmaze_umaze", 1, 0.0, AntController.load())
    assert row["horizon"] == 700 and row["start_goal_distance"] == pytest.approx(24.0, abs=2.0)
    assert 0.0 <= row["success_rate"] <= 1.0 and 0.0 <= row["progress"] <= 1.0 and 0.0 <= row["flipped"] <= 1.0
    # the committed controller got 0.74 of the way over 10 episodes (BENCHMARKS.md): it walks the corridor
    assert row["progress"] > 0.3 and row["median_speed"] > 0.3, row


@pytest.mark.slow  # five recipe processes (make test-slow)
@pytest.mark.skipif(not DEFAULT_CONTROLLER.exists(), reason="no committed ant controller")
def test_the_long_study_script_shares_one_stage_across_seeds_and_archives_each_run(tmp_path):
    """benchmarks/studies/antmaze_long.sh at the tiny preset: `stage` alone, then seeds 0 and 1 of EGR-PO on that
    one stage and a SAC+HER run, each archived with its visits; `aggregate` draws coverage, visitation and the
    final table from the archive alone."""
    out_dir = tmp_path / "archive"
    script = study_script("antmaze_long.sh", tmp_path, STEPS="320")

    def study(*args):
        return script("umaze", *args)

    study("stage")
    stage = json.loads((out_dir / "stage" / "diagnostics.json").read_text())
    assert -1.0 <= stage["value_spearman"] <= 1.0
    log = study("run", "egrpo:0", "egrpo:1", "sac_her:0")
    assert "training it first" not in log  # the seeds start from the stage `stage` trained
    names = ["antmaze_umaze__egrpo__s0", "antmaze_umaze__egrpo__s1", "antmaze_umaze__sac_her__s0"]
    assert sorted(p.name for p in (out_dir / "runs").iterdir()) == names
    summaries = [json.loads((out_dir / "runs" / n / "summary.json").read_text()) for n in names]
    assert [s["env_steps"] for s in summaries] == [320] * 3
    assert summaries[0]["pretrain_dir"] == summaries[1]["pretrain_dir"] == str(tmp_path / "root" / "pretrain" /
                                                                                  "antmaze_umaze")
    for n in names:
        assert np.load(out_dir / "runs" / n / "visits.npz")["achieved_goal"].shape[-1] == 2
    study("aggregate")
    for name in ("coverage.csv", "coverage.png", "visitation.png", "final.csv", "success.png"):
        assert (out_dir / name).exists(), name
    final = (out_dir / "final.csv").read_text().splitlines()
    assert [line.split(",")[:2] for line in final[1:]] == [["egrpo", "2"], ["sac_her", "1"]]
