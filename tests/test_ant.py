"""The ant controller: its env, its recipe (train, resume, export) and the committed weights."""

import csv
import json

import numpy as np
import pytest
import torch
from conftest import run_app

from torchrl_egrpo.data.controllers import DEFAULT_CONTROLLER, AntController, evaluate_controller
from torchrl_egrpo.envs.ant import (
    ANT_OBS_DIM,
    ANT_STATE_DIM,
    AntTargetEnv,
    controller_input,
    torso_upside_down,
    torso_yaw,
)


def test_env_is_antmaze_s_ant_with_a_target():
    env = AntTargetEnv(target_distance=(3.0, 3.0))
    obs, info = env.reset(seed=0)
    assert obs["observation"].shape == (ANT_OBS_DIM,) and obs["target"].shape == (2,)
    assert env.state.shape == (ANT_STATE_DIM,) and env.ant.dt == pytest.approx(0.05)
    np.testing.assert_allclose(obs["observation"], env.state[2:])
    assert info["distance"] == pytest.approx(3.0) and np.linalg.norm(obs["target"]) == pytest.approx(3.0)
    # a target that is reached is replaced, and the reward pays the speed towards it
    env.set_target(env.state[:2] + np.array([0.3, 0.0]))
    obs, reward, terminated, truncated, info = env.step(np.zeros(8))
    assert info["reached"] and info["distance"] == pytest.approx(3.0, abs=0.05)
    assert not terminated and not truncated and np.isfinite(reward)
    with pytest.raises(ValueError, match="target_distance"):
        AntTargetEnv(target_distance=(5.0, 1.0))


@pytest.mark.parametrize("flip_ends", [True, False])
def test_an_ant_on_its_back_ends_the_episode(flip_ends):
    env = AntTargetEnv(terminate_when_flipped=flip_ends)
    env.reset(seed=0)
    qpos = env.ant.init_qpos.copy()
    qpos[2], qpos[3:7] = 0.5, [0.0, 1.0, 0.0, 0.0]  # on its back, at a healthy height for Ant-v5
    env.ant.set_state(qpos, np.zeros_like(env.ant.init_qvel))
    _, reward, terminated, _, _ = env.step(np.zeros(8))
    assert terminated == flip_ends
    assert (reward < 0.5) == flip_ends  # no alive reward for the step that ends it


def test_upside_down_is_the_torso_s_up_axis_not_its_height():
    qpos = np.zeros((3, 15))
    qpos[:, 2] = 0.55
    qpos[0, 3:7] = [1.0, 0.0, 0.0, 0.0]  # upright
    qpos[1, 3:7] = [0.0, 1.0, 0.0, 0.0]  # turned 180 degrees about x: on its back
    qpos[2, 3:7] = [np.cos(np.pi / 8), 0.0, np.sin(np.pi / 8), 0.0]  # tilted 45 degrees about y
    np.testing.assert_array_equal(torso_upside_down(qpos), [False, True, False])


@pytest.mark.parametrize("yaw", [0.0, 0.7, -2.5, np.pi])
def test_target_is_given_in_the_heading_frame(yaw):
    state = np.zeros(ANT_STATE_DIM)
    state[:2] = [1.0, -2.0]
    state[3:7] = [np.cos(yaw / 2), 0.0, 0.0, np.sin(yaw / 2)]  # a rotation about z
    assert torso_yaw(state) == pytest.approx(np.arctan2(np.sin(yaw), np.cos(yaw)))
    ahead = state[:2] + 2.0 * np.array([np.cos(yaw), np.sin(yaw)])
    left = state[:2] + 1.5 * np.array([-np.sin(yaw), np.cos(yaw)])
    obs, target = controller_input(state, ahead)
    np.testing.assert_allclose(target, [2.0, 0.0], atol=1e-9)
    np.testing.assert_allclose(controller_input(state, left)[1], [0.0, 1.5], atol=1e-9)
    np.testing.assert_allclose(obs, state[2:])
    batch = controller_input(np.stack([state, state]), np.stack([ahead, left]))[1]  # batched
    np.testing.assert_allclose(batch, [[2.0, 0.0], [0.0, 1.5]], atol=1e-9)


def _train(run_dir, steps, *extra):
    return run_app(
        "egrpo_recipes.ant_controller", f"run_dir={run_dir}", f"env_steps={steps}",
        "warmup_frames=100", "frames_per_batch=50", "eval_every=100", "eval_episodes=1", "eval_max_steps=20",
        "batch_size=32", "low_level.hidden=32", "progress=false", *extra,
    )


def test_recipe_trains_resumes_and_exports(tmp_path):
    run_dir, export = tmp_path / "run", tmp_path / "assets" / "ant.pt"
    out = _train(run_dir, 200, "env.healthy_reward=0.5", "env.terminate_when_flipped=false")
    assert out.returncode == 0, out.stderr[-3000:]
    with open(run_dir / "metrics.csv") as f:
        rows = list(csv.DictReader(f))
    assert [int(r["env_steps"]) for r in rows] == [0, 100, 200]
    assert int(rows[-1]["updates"]) == 100  # updates start after the 100-frame warm-up, one per env step
    # extending the run resumes from its checkpoint: the rows already written stay, new ones follow;
    # another healthy reward and the flip rule relabel the stored transitions
    out = _train(run_dir, 300, f"export={export}")
    assert out.returncode == 0, out.stderr[-3000:]
    assert "Resuming" in out.stdout
    assert "200 stored transitions relabelled: env.healthy_reward 0.5 -> 1.0, terminate_when_flipped False -> True" in (
        out.stdout
    )
    with open(run_dir / "metrics.csv") as f:
        again = list(csv.DictReader(f))
    assert again[:3] == rows and [int(r["env_steps"]) for r in again] == [0, 100, 200, 300]
    assert int(again[-1]["updates"]) == 200
    # the checkpoint holds the 300 filled replay rows, not the preallocated million
    assert (run_dir / "checkpoint.pt").stat().st_size < 5_000_000
    summary = json.loads((run_dir / "summary.json").read_text())
    assert summary["env_steps"] == 300 and 0.0 <= summary["reach_rate"] <= 1.0
    # a finished run asked for no more steps: it only saves and exports (the committed one's way)
    out = _train(run_dir, 300, f"export={export}")
    assert out.returncode == 0 and "after 300 env steps" in out.stdout, out.stderr[-3000:]
    assert json.loads((run_dir / "summary.json").read_text()) == summary
    controller = AntController.load(export)
    action = controller.act(np.zeros(ANT_OBS_DIM), np.array([1.0, 0.0]))
    assert action.shape == (8,) and np.abs(action).max() <= 1.0
    # the exported controller is the run's actor: the same actions as the run's own file
    same = AntController.load(run_dir / "controller.pt")
    obs = torch.randn(5, ANT_OBS_DIM)
    tgt = torch.randn(5, 2)
    torch.testing.assert_close(controller(obs, tgt), same(obs, tgt))


def test_a_resumed_run_relabels_its_stored_transitions_for_a_new_reward():
    from egrpo_recipes.ant_controller import relabel_transitions
    from omegaconf import OmegaConf
    from tensordict import TensorDict

    def stored():
        obs = torch.zeros(3, ANT_OBS_DIM)
        obs[:, 1] = 1.0  # upright: quaternion (1, 0, 0, 0) at observation[1:5] (qpos[3:7])
        obs[2, 1:3] = torch.tensor([0.0, 1.0])  # the third next state is on its back
        terminated = torch.tensor([[False], [True], [False]])
        nxt = {"reward": torch.tensor([[0.7], [-0.2], [0.1]]), "terminated": terminated, "done": terminated.clone()}
        return TensorDict({"next": {**nxt, "observation": obs}}, [3])

    cfg = OmegaConf.create({"env": {"healthy_reward": 1.0, "terminate_when_flipped": False}})
    out = relabel_transitions(stored(), {"env": {"healthy_reward": 0.5}}, cfg)
    # +0.5 on the steps the ant stayed up; the step that ended in a fall had no healthy reward
    torch.testing.assert_close(out["next", "reward"], torch.tensor([[1.2], [-0.2], [0.6]]))
    # ending on a flip: the third step now ends its episode, without the healthy reward
    cfg.env.terminate_when_flipped = True
    out = relabel_transitions(stored(), {"env": {"healthy_reward": 0.5}}, cfg)
    torch.testing.assert_close(out["next", "reward"], torch.tensor([[1.2], [-0.2], [-0.4]]))
    assert (
        out["next", "terminated"].squeeze(-1).tolist()
        == [False, True, True]
        == out["next", "done"].squeeze(-1).tolist()
    )
    same = {"env": {"healthy_reward": 1.0, "terminate_when_flipped": True}}
    for unchanged in (same, None):
        torch.testing.assert_close(
            relabel_transitions(stored(), unchanged, cfg)["next", "reward"], stored()["next", "reward"]
        )
    cfg.env.terminate_when_flipped = False
    with pytest.raises(ValueError, match="terminate_when_flipped"):
        relabel_transitions(stored(), same, cfg)


def test_a_run_continues_from_its_learner_file_elsewhere(tmp_path):
    out = _train(tmp_path / "a", 200, f"export_learner={tmp_path / 'learner.pt'}")
    assert out.returncode == 0, out.stderr[-3000:]
    # a fresh run directory (another machine): the learner goes on, the buffer refills first
    out = _train(tmp_path / "b", 400, f"init_from={tmp_path / 'learner.pt'}")
    assert out.returncode == 0, out.stderr[-3000:]
    assert "Continuing" in out.stdout
    with open(tmp_path / "b" / "metrics.csv") as f:
        rows = list(csv.DictReader(f))
    assert [int(r["env_steps"]) for r in rows] == [0, 100, 200, 300, 400]
    # 100 updates before; 100 refill frames (warmup_frames) at 200-300 without updates; then 100 more
    assert [int(r["updates"]) for r in rows[2:]] == [100, 100, 200]


def test_bad_config_is_refused(tmp_path):
    out = _train(tmp_path / "bad", 0)
    assert out.returncode != 0 and "env_steps must be >= 1" in out.stderr


def test_missing_controller_file_says_how_to_get_one(tmp_path):
    with pytest.raises(FileNotFoundError, match="egrpo-ant-controller"):
        AntController.load(tmp_path / "none.pt")


@pytest.mark.skipif(not DEFAULT_CONTROLLER.exists(), reason="no committed ant controller")
def test_committed_controller_walks_to_targets():
    """The committed weights move the ant towards targets 5-10 m away (BENCHMARKS.md, Ant controller)."""
    controller = AntController.load()
    m = evaluate_controller(controller.act, episodes=5, max_steps=200)
    rng = np.random.default_rng(0)
    random = evaluate_controller(lambda o, t: rng.uniform(-1, 1, 8), episodes=5, max_steps=200)
    # the committed controller (260k env steps) closes 0.89 m/s over 30 targets, random actions 0.11
    assert m["speed_mps"] > 0.5 and m["speed_mps"] > random["speed_mps"] + 0.3, (m, random)


def test_a_resumed_buffer_takes_this_runs_batch_and_buffer_size():
    """The checkpoint's rows go into the new run's buffer: its batch_size and buffer_size, not the saved ones."""
    from egrpo_recipes.ant_controller import load_buffer
    from omegaconf import OmegaConf
    from tensordict import TensorDict
    from torchrl.data import TensorDictReplayBuffer

    from torchrl_egrpo.data.hindsight import FilledRowsStorage

    rows = TensorDict({"observation": torch.arange(30.0).unsqueeze(-1)}, batch_size=[30])
    saved = TensorDictReplayBuffer(storage=FilledRowsStorage(100), batch_size=2)
    saved.extend(rows)
    cfg = OmegaConf.create({"env": {"healthy_reward": 1.0, "terminate_when_flipped": True}})
    for state in ({"buffer": saved.state_dict()}, {"transitions": rows.clone()}):  # its state, or rows alone
        resumed = TensorDictReplayBuffer(storage=FilledRowsStorage(50), batch_size=4)
        load_buffer(resumed, state, cfg)
        assert len(resumed) == 30 and resumed.sample().shape == (4,)
        torch.testing.assert_close(resumed[:30]["observation"], rows["observation"])
