"""Collection and evaluation beside the learner: TorchRL's multi-process collectors (online.collector)
and the evaluation worker (online.evaluation=worker)."""

import csv
import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest
import torch
from conftest import run_app
from omegaconf import OmegaConf

from torchrl_egrpo.evaluation.worker import EvaluationWorker
from torchrl_egrpo.runs.checkpoint import load_checkpoint


def _args(tmp_path, *args):
    return [
        "benchmark=pointmaze_umaze", "preset=tiny", f"run_dir={tmp_path / 'pretrain'}",
        f"train_dir={tmp_path / 'train'}", "progress=false", *args,
    ]


def _rows(path):
    with open(path) as f:
        return list(csv.DictReader(f))


@pytest.mark.slow  # a collector worker process and a tiny run
def test_multisync_collector_keeps_the_utd(tmp_path, minari_root):
    out = run_app("egrpo_recipes.train", *_args(tmp_path, "online.collector=multisync", "online.env_steps=160"))
    assert out.returncode == 0, out.stderr[-3000:]
    assert json.loads((tmp_path / "train" / "summary.json").read_text())["updates"] == 160 - 80
    lag = float(_rows(tmp_path / "train" / "metrics.csv")[-1]["policy_lag"])
    assert lag == 0.0  # the learner waits for each batch, collected with its current weights


@pytest.mark.slow  # an end-to-end run (make test-slow; .ci/run runs both marks)
def test_async_loop_resumes_after_a_kill_and_keeps_the_utd(tmp_path, minari_root):
    """online.collector=async with online.evaluation=worker: killed with its workers after a checkpoint,
    then run again to the end."""
    args = _args(tmp_path, "online.collector=async", "online.evaluation=worker", "online.env_steps=640",
                 "online.checkpoint_every=160", "online.eval_every=160")
    env = {**os.environ, "MINARI_DATASETS_PATH": minari_root}
    cmd = [sys.executable, "-m", "egrpo_recipes.train", *args]
    proc = subprocess.Popen(cmd, env=env, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    ckpt = tmp_path / "train" / "checkpoint.pt"
    deadline = time.time() + 300
    while time.time() < deadline and proc.poll() is None:
        if ckpt.exists() and load_checkpoint(ckpt)["env_steps"] >= 320:
            break
        time.sleep(0.5)
    assert proc.poll() is None, "the run ended before it could be killed"
    workers = _children(proc.pid)
    assert len(workers) >= 2, workers  # the collector's and the evaluation's (and multiprocessing's tracker)
    proc.send_signal(signal.SIGKILL)  # the app alone, as the out-of-memory killer would
    proc.wait()
    deadline = time.time() + 30
    while time.time() < deadline and any(_alive(pid) for pid in workers):
        time.sleep(0.2)
    assert not [pid for pid in workers if _alive(pid)], "a worker outlived its killed run"
    state = load_checkpoint(ckpt)
    saved, pending = state["env_steps"], state["pending_evaluations"]
    assert 0 < saved < 640
    out = run_app("egrpo_recipes.train", *args)
    assert out.returncode == 0, out.stderr[-3000:]
    assert f"at {saved} env steps ({saved} transitions" in out.stdout  # every stored step came back
    rows = _rows(tmp_path / "train" / "metrics.csv")
    steps = [int(r["env_steps"]) for r in rows]
    # nothing lost, nothing twice: evaluations pending at the kill ran again from their saved weights
    assert steps == list(range(0, 641, 160)), (steps, [p["row"]["env_steps"] for p in pending])
    # tiny: 40-step batches, UTD 1 after the 80-step warm-up, whatever the worker's pace
    assert json.loads((tmp_path / "train" / "summary.json").read_text())["updates"] == 640 - 80
    assert [int(r["updates"]) for r in rows] == [0, 80, 240, 400, 560]  # each row: the weights it evaluated
    # the worker collects the next batch during this one's 40 updates: it lags by (at most) one batch
    lag = float(rows[-1]["policy_lag"])
    assert 0 < lag <= 40, lag
    assert all(float(r["eval_seconds"]) > 0 for r in rows)


def _children(pid: int) -> list[int]:
    """The live child processes of ``pid`` (from /proc)."""
    found = []
    for stat in Path("/proc").glob("[0-9]*/stat"):
        try:
            fields = stat.read_text().rsplit(")", 1)[1].split()
        except OSError:
            continue
        if int(fields[1]) == pid:
            found.append(int(stat.parent.name))
    return found


def _alive(pid: int) -> bool:
    try:
        state = Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()[0]
    except OSError:
        return False
    return state != "Z"  # a zombie has exited


def _eval_setup():
    """An evaluation env factory with pi_h's sampling noise (a small random diffusion policy) and a random actor."""
    from egrpo_recipes.environment import evaluate_tasks, make_env

    from torchrl_egrpo.algorithms import algorithm
    from torchrl_egrpo.evaluation import euclidean
    from torchrl_egrpo.modules.diffusion import DiffusionSubgoalPolicy, SubgoalDenoiser, VPSchedule
    from torchrl_egrpo.modules.low_level import LowLevelConfig, make_low_level_networks
    from torchrl_egrpo.modules.normalization import Normalizer

    torch.manual_seed(0)
    policy = DiffusionSubgoalPolicy(
        SubgoalDenoiser(2, 4, 2, hidden=16, depth=1), VPSchedule(5), Normalizer(2), num_samples=2,
        generator=torch.Generator().manual_seed(0),
    )
    stage = type("Stage", (), {"policy": policy})()
    cfg = OmegaConf.load(os.path.join(os.path.dirname(__file__), "..", "recipes", "conf", "benchmark",
                                      "pointmaze_umaze.yaml"))
    algo = algorithm("egrpo_no_guidance")  # pi_h's subgoals, no guidance
    subgoal = OmegaConf.create({"interval": 1, "eta": 0.5})
    from functools import partial

    make_eval_env = partial(make_env, cfg, algo, subgoal, stage, num_envs=3, seed=7, max_episode_steps=60,
                            exploration_reward=False, evaluation=True)
    env = make_eval_env()
    actor, _, _ = make_low_level_networks(4, 2, env.action_spec, LowLevelConfig(hidden=16, depth=1))
    run = partial(evaluate_tasks, max_steps=60, distance=euclidean, seed=7)
    return make_eval_env, env, actor, run


def test_worker_evaluation_equals_in_process_evaluation():
    from tensordict import TensorDict

    make_eval_env, env, actor, run = _eval_setup()
    first, again = run(env, actor), run(env, actor)
    # the same tasks and pi_h noise at every evaluation: a function of the weights alone
    assert torch.equal(first["successes"], again["successes"]) and first["episode_steps"] == again["episode_steps"]
    weights = TensorDict.from_module(actor).data.clone()
    with EvaluationWorker(make_eval_env, actor, run) as worker:
        worker.submit(weights, tag="a")
        with torch.no_grad():  # other weights next: the worker must load each request's own
            for p in actor.parameters():
                p.add_(0.5)
        other = run(env, actor)
        worker.submit(TensorDict.from_module(actor).data, tag="b")
        (tag_a, in_worker, seconds), (tag_b, in_worker_b, _) = worker.wait()
    assert (tag_a, tag_b) == ("a", "b") and seconds > 0 and worker.pending == 0
    assert other["progress"] != first["progress"]  # the other weights act otherwise
    for key in ("success_rate", "episode_steps", "episodes", "progress"):
        assert in_worker[key] == first[key] and in_worker_b[key] == other[key], key
    assert torch.equal(in_worker["successes"], first["successes"])
    env.close()


def test_a_failing_worker_evaluation_raises_with_its_traceback():
    from tensordict import TensorDict

    policy = torch.nn.Linear(2, 2)
    with EvaluationWorker(_StubEnv, policy, _fails) as worker:
        worker.submit(TensorDict.from_module(policy).data, tag=0)
        with pytest.raises(RuntimeError, match="(?s)evaluation 0 failed in the worker.*no such task"):
            worker.wait()
        assert worker.pending == 0


class _StubEnv:
    def close(self, raise_if_closed=True):
        pass


def _fails(env, policy):
    raise ValueError("no such task")
