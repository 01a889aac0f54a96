"""Manipulation benchmarks (Fetch, SawyerReach): the generators' data, the goal env, a tiny end-to-end run each."""

import json
import os

import numpy as np
import pytest
import torch
from conftest import run_app, study_script
from torchrl.envs.utils import check_env_specs

from torchrl_egrpo.data.manipulation import (
    ManipulationDataConfig,
    generate_manipulation_episodes,
    summarize_manipulation_dataset,
)
from torchrl_egrpo.envs import EVAL_TASK_SEEDS, achieved_goal_dims, default_episode_steps, make_goal_env


def _slow(value):
    return pytest.param(value, marks=pytest.mark.slow)


@pytest.fixture(scope="module")
def reach_data():
    return generate_manipulation_episodes(
        ManipulationDataConfig(benchmark="fetch_reach", num_steps=3000, seed=0, show_progress=False)
    )


@pytest.fixture(scope="module")
def sawyer_data():
    return generate_manipulation_episodes(
        ManipulationDataConfig(
            benchmark="sawyer_reach", num_steps=2000, seed=0, gain=25.0, action_noise=0.3, show_progress=False
        )
    )


@pytest.fixture(scope="module")
def pick_data():
    return generate_manipulation_episodes(
        ManipulationDataConfig(benchmark="fetch_pick_and_place", num_steps=5000, seed=0, show_progress=False)
    )


def _flat(episodes):
    from tensordict import TensorDict

    rows = []
    for e, ep in enumerate(episodes):
        obs = {k: torch.as_tensor(v, dtype=torch.float32) for k, v in ep.observations.items()}
        n = len(ep.actions)
        rows.append(
            TensorDict(
                {
                    "episode": torch.full((n,), e),
                    "observation": obs["observation"][:-1],
                    "achieved_goal": obs["achieved_goal"][:-1],
                    "next": {"observation": obs["observation"][1:], "achieved_goal": obs["achieved_goal"][1:],
                             "desired_goal": obs["desired_goal"][1:]},
                },
                [n],
            )
        )
    return torch.cat(rows)


@pytest.mark.parametrize(
    "benchmark, obs_dim, action_dim",
    [("fetch_reach", 10, 4), ("fetch_pick_and_place", 25, 4), ("sawyer_reach", 3, 3)],
)
def test_generators_shapes_mix_and_success(benchmark, obs_dim, action_dim, request):
    data = {"fetch_reach": "reach_data", "fetch_pick_and_place": "pick_data", "sawyer_reach": "sawyer_data"}
    episodes, stats, env = request.getfixturevalue(data[benchmark])
    ep = episodes[0]
    assert ep.observations["observation"].shape == (51, obs_dim)
    assert ep.observations["achieved_goal"].shape == ep.observations["desired_goal"].shape == (51, 3)
    assert ep.actions.shape == (50, action_dim) and np.abs(ep.actions).max() <= 1.0
    assert ep.truncations[-1] and not ep.terminations.any()
    assert stats["steps"] == 50 * len(episodes) and sum(stats["behaviour_counts"].values()) == len(episodes)
    # non-expert: useful, not expert; the scripted goal-directed behaviour does succeed, random does not
    assert 0.2 <= stats["data_success_rate"] <= 0.7, stats
    first = "pick_place" if benchmark == "fetch_pick_and_place" else "goal"
    assert stats["behaviour_success"][first] >= 0.45 and stats["behaviour_success"]["random"] <= 0.2, stats
    # the achieved goal is where the env says (the gripper, or the object)
    dims = list(achieved_goal_dims(benchmark))
    np.testing.assert_allclose(ep.observations["observation"][:, dims], ep.observations["achieved_goal"], atol=1e-6)
    summary = summarize_manipulation_dataset(_flat(episodes), benchmark=benchmark)
    assert summary["success_rate"] == pytest.approx(stats["data_success_rate"])
    if benchmark == "fetch_pick_and_place":  # the object mostly stays low
        assert 0.02 < summary["lifted_share"] < 0.5, summary
    else:  # the gripper covers much of the workspace
        assert summary["goal_cell_coverage"] > 0.3, summary


def test_the_gripper_object_goal_space_carries_the_gripper_and_lifts_the_task_goal(pick_data):
    from torchrl_egrpo.envs.manipulation import relabel_goal_space

    env = make_goal_env("fetch_pick_and_place", num_envs=2, seed=0, goal_space="gripper_object")
    check_env_specs(env)
    td = env.reset()
    torch.testing.assert_close(td["achieved_goal"], td["observation"][:, :6])  # gripper, then cube
    torch.testing.assert_close(td["desired_goal"][:, :3], td["desired_goal"][:, 3:])  # both at the target
    assert achieved_goal_dims("fetch_pick_and_place", "gripper_object") == (0, 1, 2, 3, 4, 5)
    data = _flat(pick_data[0])
    moved = relabel_goal_space(data, "fetch_pick_and_place", "gripper_object")
    torch.testing.assert_close(moved["next", "achieved_goal"], data["next", "observation"][:, :6])
    torch.testing.assert_close(moved["next", "desired_goal"], data["next", "desired_goal"][:, [0, 1, 2, 0, 1, 2]])
    assert relabel_goal_space(data, "fetch_pick_and_place", "achieved") is data
    with pytest.raises(ValueError, match="goal spaces"):
        make_goal_env("fetch_pick_and_place", goal_space="joints")
    with pytest.raises(ValueError, match="maze"):
        achieved_goal_dims("pointmaze_umaze", "gripper_object")


def test_generator_config_is_checked():
    with pytest.raises(ValueError, match="behaviour_probs"):
        ManipulationDataConfig(benchmark="fetch_reach", behaviour_probs=[0.5, 0.5])
    with pytest.raises(ValueError, match="benchmark"):
        ManipulationDataConfig(benchmark="fetch_push")
    with pytest.raises(ValueError, match="reach-v3"):
        ManipulationDataConfig(benchmark="sawyer_reach", env_id="FetchReach-v4")
    with pytest.raises(ValueError, match="hold"):
        ManipulationDataConfig(benchmark="fetch_reach", hold=True)


def test_held_cubes_stay_in_the_air_where_released_ones_drop(pick_data):
    """hold: the phased controller keeps the cube at its target, closed; the same episodes otherwise."""
    held = generate_manipulation_episodes(ManipulationDataConfig(
        benchmark="fetch_pick_and_place", num_steps=5000, seed=0, show_progress=False, hold=True))
    summaries = [summarize_manipulation_dataset(_flat(eps), benchmark="fetch_pick_and_place")
                 for eps, _, _ in (pick_data, held)]
    released, kept = summaries
    assert kept["lifted_share"] > 1.5 * released["lifted_share"], summaries
    # success is reaching the goal at some step: holding keeps it there but reaches it no more often
    assert kept["air_goal_success_rate"] == pytest.approx(released["air_goal_success_rate"])
    assert 0 < released["air_goal_success_rate"] < 1, summaries
    # the same cells up there (a dropped cube passes through the cells below its target on its way down)
    assert 0 < released["lifted_cell_coverage"] <= 1 and 0 < kept["lifted_cell_coverage"] <= 1, summaries


@pytest.mark.parametrize("benchmark", ["fetch_reach", "fetch_pick_and_place", "sawyer_reach"])
def test_goal_env_specs_eval_tasks_and_termination(benchmark):
    env = make_goal_env(benchmark, num_envs=2, seed=0)
    check_env_specs(env)
    td = env.reset()
    assert td["achieved_goal"].shape == (2, 3) and td["success"].dtype == torch.bool
    check_env_specs(make_goal_env(benchmark, seed=0))
    assert default_episode_steps(benchmark) == 50
    # evaluation tasks: the same goals in every evaluation env, whatever its seed; training goals are random
    goals = [make_goal_env(benchmark, num_envs=3, seed=s, evaluation=True).reset()["desired_goal"] for s in (0, 7)]
    torch.testing.assert_close(goals[0], goals[1])
    assert len({tuple(g) for g in goals[0].tolist()}) == 3
    assert len(EVAL_TASK_SEEDS) == 10
    # more tasks than the default 10: copies 10-11 play tasks of their own, not tasks 0-1 again
    many = make_goal_env(benchmark, num_envs=12, seed=0, evaluation=True, eval_tasks=12).reset()["desired_goal"]
    assert len({tuple(g) for g in many.mul(1e4).round().tolist()}) == 12
    torch.testing.assert_close(many[:3], goals[0])  # the first tasks are the default ones
    with pytest.raises(ValueError, match="maze"):
        make_goal_env("pointmaze_umaze", evaluation=True, eval_tasks=12)
    train = make_goal_env(benchmark, num_envs=3, seed=0)
    assert not torch.allclose(train.reset()["desired_goal"], goals[0])


@pytest.mark.parametrize("benchmark, gain", [("fetch_reach", 10.0), ("sawyer_reach", 25.0)])
@pytest.mark.parametrize("evaluation", [False, True])
def test_reaching_the_goal_ends_a_training_episode_not_an_evaluation_one(benchmark, gain, evaluation):
    env = make_goal_env(benchmark, seed=0, evaluation=evaluation)
    td = env.reset()
    action_dim = env.action_spec.shape[-1]
    steps, successes = 0, 0
    for _ in range(50):
        move = gain * (td["desired_goal"] - td["achieved_goal"])
        td["action"] = torch.cat([move, torch.zeros(action_dim - 3)]).clamp(-1, 1)
        td = env.step(td)
        steps += 1
        successes += int(td["next", "success"].item())
        if td["next", "done"].item():
            break
        td = td["next"]
    assert successes >= 1
    if evaluation:  # the full 50 steps, truncated: every evaluation copy resets in step with the others
        assert steps == 50 and td["next", "truncated"].item() and not td["next", "terminated"].item()
    else:
        assert steps < 50 and td["next", "success"].item() and td["next", "terminated"].item()


@pytest.mark.parametrize("copies", [5, pytest.param(10, marks=pytest.mark.slow), pytest.param(20, marks=pytest.mark.slow)])
def test_an_evaluation_covers_the_same_tasks_every_time(copies):
    from torchrl_egrpo.evaluation import evaluate_success

    env = make_goal_env("fetch_reach", num_envs=copies, seed=0, evaluation=True)
    goals = []
    for _ in range(3):
        _, rollout = evaluate_success(env, None, 50)
        goals.append(rollout[:, 0]["desired_goal"])
    torch.testing.assert_close(goals[0], goals[1])
    torch.testing.assert_close(goals[0], goals[2])
    distinct = {tuple(g) for g in goals[0].mul(1e4).round().tolist()}
    assert len(distinct) == min(copies, len(EVAL_TASK_SEEDS))


def _run(tmp_path, minari_root, benchmark, algo, *extra):
    assert os.environ["MINARI_DATASETS_PATH"] == minari_root  # conftest's throw-away store
    return run_app(
        "egrpo_recipes.train", f"benchmark={benchmark}", f"algo={algo}", "preset=tiny",
        f"run_dir={tmp_path / 'pretrain'}", f"train_dir={tmp_path / algo}", "progress=false",
        "online.env_steps=120", "online.eval_every=120", "online.max_episode_steps=null", *extra,
    )


# Fetch's runs are in `make test-slow` (about 50 s each); the default suite runs Sawyer's
@pytest.mark.parametrize("benchmark, goal_space", [
    *(pytest.param(b, g, marks=pytest.mark.slow) for b, g in (
        ("fetch_reach", "achieved"), ("fetch_pick_and_place", "achieved"), ("fetch_pick_and_place", "gripper_object"))),
    ("sawyer_reach", "achieved")])
def test_tiny_end_to_end_run(tmp_path, minari_root, benchmark, goal_space):
    """Dataset generated, offline stage trained, EGR-PO online: metrics and summary written."""
    extra = [f"benchmark.goal_space={goal_space}"] if goal_space != "achieved" else []
    out = _run(tmp_path, minari_root, benchmark, "egrpo", *extra)
    assert out.returncode == 0, out.stderr[-3000:]
    summary = json.loads((tmp_path / "egrpo" / "summary.json").read_text())
    assert summary["benchmark"] == benchmark and summary["env_steps"] == 120 and summary["updates"] > 0
    # the achieved goal of every online step (visits.npz): the cube's 3-d position, or the gripper's and the cube's
    with np.load(tmp_path / "egrpo" / "visits.npz") as visits:
        assert visits["achieved_goal"].shape == (120, 6 if goal_space == "gripper_object" else 3)
    assert 0.0 <= summary["final_success_rate"] <= 1.0
    family = benchmark.split("_")[0]
    assert summary["config"]["dataset"]["id"].startswith(
        f"egrpo/{family}/{summary['config']['benchmark']['dataset_name']}"
    )


@pytest.mark.parametrize("benchmark", [_slow("fetch_reach"), "sawyer_reach"])
def test_sac_her_runs_without_prior_data(tmp_path, minari_root, benchmark):
    out = _run(tmp_path, minari_root, benchmark, "sac_her")
    assert out.returncode == 0, out.stderr[-3000:]
    assert json.loads((tmp_path / "sac_her" / "summary.json").read_text())["updates"] > 0


def test_goal_space_diagnostics_on_a_perfect_value_and_policy():
    from torchrl_egrpo.evaluation.diagnostics import goal_space_diagnostics

    class Halfway:  # a "policy" whose subgoals are halfway between the achieved goal and the goal
        def sample(self, observation, goal, achieved_goal, generator=None):
            return ((achieved_goal + goal) / 2).unsqueeze(-2)

    obs = torch.randn(500, 10)
    ag = obs[:, :3]
    perfect = lambda td: -torch.linalg.vector_norm(td["observation"][:, :3] - td["goal"], dim=-1)  # noqa: E731
    out = goal_space_diagnostics(perfect, Halfway(), obs, ag, n_pairs=400)
    assert out["value_spearman"] == pytest.approx(1.0)
    assert out["subgoal_closer"] > 0.95  # all but the pairs whose goal is the state's own
    flipped = goal_space_diagnostics(lambda td: -perfect(td), Halfway(), obs, ag, n_pairs=400)
    assert flipped["value_spearman"] == pytest.approx(-1.0)


def test_sawyer_env_is_the_papers_form_of_reach_v3():
    """3-d state = achieved goal = metaworld's tcp_center, 3-d action, random goals in reach-v3's goal box."""
    from torchrl_egrpo.envs.manipulation import SAWYER_SUCCESS_RADIUS, make_manipulation_env

    env = make_manipulation_env("sawyer_reach")
    assert env.action_space.shape == (3,) and env.observation_space["observation"].shape == (3,)
    goals = []
    for seed in (0, 1, 0):
        obs, info = env.reset(seed=seed)
        sawyer = env.unwrapped._sawyer
        np.testing.assert_allclose(obs["observation"], sawyer.tcp_center)
        np.testing.assert_allclose(obs["achieved_goal"], obs["observation"])
        assert sawyer.goal_space.contains(obs["desired_goal"]) and info["is_success"] == 0.0
        goals.append(obs["desired_goal"])
    np.testing.assert_allclose(goals[0], goals[2])  # a seed fixes the task
    assert not np.allclose(goals[0], goals[1])
    # an action of +1 along x moves the end effector 1 cm per step once the mocap lag (~8 steps) is taken up
    xs = [obs["observation"][0]]
    for _ in range(20):
        obs, reward, *_ = env.step(np.array([1.0, 0.0, 0.0]))
        xs.append(obs["observation"][0])
    assert 0.08 < xs[20] - xs[10] < 0.12 and reward == -1.0
    with pytest.raises(ValueError, match="manipulation benchmark"):
        make_manipulation_env("sawyer_push")
    assert SAWYER_SUCCESS_RADIUS == 0.05


@pytest.mark.slow  # a stage and three runs (make test-slow)
def test_the_pick_and_place_study_script_shares_its_stage_and_archives_each_run(tmp_path):
    """benchmarks/studies/fetch_pick_and_place.sh at the tiny preset: `stage gripper_object`, then EGR-PO seeds 0
    and 1 on that stage and SAC+HER on the task's goals, each archived as it ends; `aggregate` reads the archive."""
    out_dir = tmp_path / "archive"
    study = study_script("fetch_pick_and_place.sh", tmp_path, STEPS="160")
    study("stage", "gripper_object")
    assert (out_dir / "stages" / "gripper_object" / "diagnostics.json").exists()
    assert "training it first" not in study("run", "egrpo:0", "egrpo:1", "sac_her:0")
    names = [f"fetch_pick_and_place__{m}__tiny__seed{s}" for m, s in
             (("egrpo_gripper_object", 0), ("egrpo_gripper_object", 1), ("sac_her", 0))]
    assert sorted(p.name for p in (out_dir / "runs").iterdir()) == names
    configs = [json.loads((out_dir / "runs" / n / "summary.json").read_text())["config"] for n in names]
    assert [c["benchmark"]["goal_space"] for c in configs] == ["gripper_object", "gripper_object", "achieved"]
    assert configs[0]["benchmark"]["generator"]["hold"] is True  # the lift-and-hold data
    study("aggregate")
    final = (out_dir / "final.csv").read_text().splitlines()
    assert [line.split(",")[:2] for line in final[1:]] == [["egrpo_gripper_object", "2"], ["sac_her", "1"]]
