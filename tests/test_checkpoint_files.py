"""Checkpoint files: a damaged one fails plainly, a foreign one is refused unread, the project's own round-trip."""

import os
import random

import numpy as np
import pytest
import torch
from conftest import replay_episodes as _episodes
from tensordict import TensorDict
from torchrl.data import Bounded

from torchrl_egrpo.data.controllers import DEFAULT_CONTROLLER
from torchrl_egrpo.data.hindsight import FilledRowsStorage, HindsightReplayBuffer
from torchrl_egrpo.learners.online import make_online_learner
from torchrl_egrpo.modules.low_level import LowLevelConfig, make_low_level_networks
from torchrl_egrpo.runs.checkpoint import (
    CHECKPOINT,
    CheckpointError,
    CheckpointTypeError,
    atomic_save,
    load_checkpoint,
)
from torchrl_egrpo.runs.device import rng_state

SPEC = Bounded(-1.0, 1.0, shape=(2,))
CFG = LowLevelConfig(hidden=8, depth=1)


def _batch(n=8, seed=0):
    g = torch.Generator().manual_seed(seed)
    r = lambda *s: torch.randn(*s, generator=g)  # noqa: E731
    done = torch.zeros(n, 1, dtype=torch.bool)
    return TensorDict(
        {
            "observation": r(n, 4),
            "subgoal": r(n, 2),
            "behavior_subgoal": r(n, 2),
            "action": torch.rand(n, 2, generator=g) * 2 - 1,
            "next": {"observation": r(n, 4), "subgoal": r(n, 2), "reward": -torch.ones(n, 1), "done": done,
                     "terminated": done.clone(), "guide_reward": torch.tanh(r(n, 1))},
        },
        [n],
    )  # fmt: skip


def _buffer(seed=0):
    return HindsightReplayBuffer(
        storage=FilledRowsStorage(1000), batch_size=4, threshold=0.5, generator=torch.Generator().manual_seed(seed)
    )


def _learner():
    """EGR-PO's low level (SAC + the guiding critic Q_g), tiny."""
    return make_online_learner(*make_low_level_networks(4, 2, SPEC, CFG), CFG)


def _run_state():
    """What egrpo-train's checkpoint holds, from the project's own objects (one update: Adam has state)."""
    torch.manual_seed(0)
    learner = _learner()
    learner.update(_batch())
    buffer = _buffer()
    for ep in _episodes([5, 3]):
        buffer.extend(ep)
    gen = torch.Generator().manual_seed(7)
    torch.rand(3, generator=gen)
    state = {
        "learner": learner.state_dict(),
        "buffer": buffer.state_dict(),
        "env_steps": 640,
        "wall_time": 12.5,
        "rng": {**rng_state(torch.device("cpu")), "buffer": gen.get_state()},
        "config": {"algo": {"name": "egrpo", "guidance": True}, "online": {"env_steps": 640}, "seed": 0,
                   "hindsight": None, "low_level": {"hidden": 8, "betas": [0.9, 0.999]}},
        # the evaluation worker's: a row so far and the weights it evaluates
        "pending_evaluations": [{"row": {"env_steps": 320, "success_rate": 0.5},
                                 "weights": TensorDict.from_module(learner.actor).data.clone()}],
        "evaluations": [{"step": 20, "success_rate": 0.25, "tasks": [0.0, 1.0]}],
        "python_random": random.getstate(),  # no checkpoint stores it today; builtins only, loaded as they are
    }  # fmt: skip
    return learner, buffer, gen, state


def test_a_truncated_checkpoint_names_the_file_and_what_to_do(tmp_path):
    """Cut anywhere (torch's own errors: EOFError, OSError EINVAL, the zip reader's RuntimeError): one error."""
    path = atomic_save(_run_state()[3], tmp_path / CHECKPOINT)
    data = path.read_bytes()
    reasons = set()
    for cut in [len(data) * i // 50 for i in range(50)] + [len(data) - 1]:
        path.write_bytes(data[:cut])
        with pytest.raises(CheckpointError) as info:
            load_checkpoint(path)
        message = str(info.value)
        assert str(path) in message and "unreadable" in message and "truncated or corrupt" in message
        assert "delete it" in message and "resume=false" in message  # what to do
        assert info.value.path == path and isinstance(info.value, RuntimeError)
        assert not isinstance(info.value, CheckpointTypeError)
        assert "weights_only=False" not in message  # torch's advice to turn the check off is not passed on
        reasons.add(message.split("[", 1)[1].split("]", 1)[0].split(":", 1)[0])  # [torch's error: its words]
    assert {"EOFError", "RuntimeError"} <= reasons, reasons  # OSError too, with this torch, for most cuts


def test_bytes_that_are_no_checkpoint_and_a_hint_of_the_caller(tmp_path):
    path = tmp_path / "controller.pt"
    for data in (os.urandom(4000), b"not a checkpoint\n"):
        path.write_bytes(data)
        with pytest.raises(CheckpointError, match="unreadable") as info:
            load_checkpoint(path, hint="train one again")
        assert str(path) in str(info.value) and str(info.value).endswith("To go on, train one again.")
    with pytest.raises(CheckpointError, match="cannot be opened"):
        load_checkpoint(tmp_path)  # a directory
    with pytest.raises(FileNotFoundError):  # missing is not damaged: the callers tell it apart
        load_checkpoint(tmp_path / "none.pt")


def _leave_a_trace(path):
    with open(path, "w") as f:
        f.write("ran")
    return {}


class _RunsOnLoad:
    def __init__(self, path):
        self.path = path

    def __reduce__(self):
        return _leave_a_trace, (self.path,)


class _Plain:
    pass


def test_a_checkpoint_holding_code_is_refused_not_run(tmp_path):
    trace = tmp_path / "trace"
    for name, obj in [("_leave_a_trace", _RunsOnLoad(str(trace))), ("_Plain", _Plain()), ("getcwd", os.getcwd)]:
        path = tmp_path / f"{name}.pt"
        torch.save({"learner": {"loss": {}}, "extra": obj}, path)
        with pytest.raises(CheckpointTypeError) as info:
            load_checkpoint(path)
        assert name in info.value.type_name and info.value.type_name in str(info.value)
        assert str(path) in str(info.value) and "refused, not loaded" in str(info.value)
        assert isinstance(info.value, CheckpointError)
        assert not trace.exists()  # nothing of the file was executed, no fallback to weights_only=False


def test_types_outside_the_allow_list_are_refused(tmp_path):
    """numpy arrays (np.random.get_state()'s) are in no checkpoint of the project: not allowed either."""
    path = tmp_path / CHECKPOINT
    atomic_save({"numpy_rng": np.random.get_state()}, path)
    with pytest.raises(CheckpointTypeError, match="numpy") as info:
        load_checkpoint(path)
    assert info.value.type_name.startswith("numpy")


def test_the_projects_checkpoint_round_trips(tmp_path):
    learner, buffer, gen, state = _run_state()
    path = atomic_save(state, tmp_path / CHECKPOINT)
    loaded = load_checkpoint(path)
    assert loaded["config"] == state["config"] and loaded["evaluations"] == state["evaluations"]
    assert loaded["python_random"] == state["python_random"]
    assert (loaded["env_steps"], loaded["wall_time"]) == (640, 12.5)
    # the learner: networks, targets, optimizer (Adam's moments) and counters
    fresh = _learner()
    fresh.load_state_dict(loaded["learner"])
    assert fresh.updates == 1
    for a, b in zip(fresh.loss.parameters(), learner.loss.parameters()):
        assert torch.equal(a, b)
    assert all(
        torch.equal(fresh.optim.state_dict()["state"][k]["exp_avg"], v["exp_avg"])
        for k, v in learner.optim.state_dict()["state"].items()
    )
    # the replay buffer (its rows are a TensorDict) and the RNG streams
    other = _buffer()
    other.load_state_dict(loaded["buffer"])
    assert len(other) == len(buffer) == 8 and (other[:8] == buffer[:8]).all()
    assert torch.equal(loaded["rng"]["torch"], state["rng"]["torch"])
    again = torch.Generator()
    again.set_state(loaded["rng"]["buffer"])
    assert torch.equal(torch.rand(3, generator=again), torch.rand(3, generator=gen))
    # the pending evaluation's weights, a TensorDict, as they were
    weights = loaded["pending_evaluations"][0]["weights"]
    assert isinstance(weights, TensorDict)
    assert (weights == state["pending_evaluations"][0]["weights"]).all()


def test_the_committed_controller_files_load():
    for path in (DEFAULT_CONTROLLER, DEFAULT_CONTROLLER.with_name("ant_controller_learner.pt")):
        state = load_checkpoint(path)
        assert isinstance(state, dict) and state
    from torchrl_egrpo.data.controllers import AntController

    assert AntController.load().identity["controller_sha256"]


@pytest.mark.slow
def test_egrpo_train_stops_on_a_truncated_checkpoint_with_the_message(tmp_path, minari_root):
    """What egrpo-train shows: the file, that it is unreadable and what to do (not torch's OSError)."""
    from conftest import run_app

    train = tmp_path / "train"
    train.mkdir()
    (train / CHECKPOINT).write_bytes(b"PK\x03\x04" + os.urandom(300))  # a zip's start, cut short
    out = run_app(
        "egrpo_recipes.train", "benchmark=pointmaze_umaze", "preset=tiny", "progress=false",
        f"run_dir={tmp_path / 'pretrain'}", f"train_dir={train}",
    )  # fmt: skip
    assert out.returncode != 0
    assert f"checkpoint {train / CHECKPOINT} is unreadable" in out.stderr, out.stderr[-3000:]
    assert "resume=false" in out.stderr
