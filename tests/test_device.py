"""device=auto|cpu|cuda: what resolves to what, the draws that do not depend on it, and a CUDA run (skipped without a GPU)."""

import json
import os

import pytest
import torch
from conftest import run_app
from tensordict import TensorDict

from torchrl_egrpo.modules import DiffusionSubgoalPolicy, Normalizer, SubgoalDenoiser, VPSchedule
from torchrl_egrpo.modules.noise import randint, randn
from torchrl_egrpo.runs.checkpoint import load_checkpoint
from torchrl_egrpo.runs.device import resolve_device, rng_state, set_rng_state, to_device

CUDA = torch.cuda.is_available()


def test_auto_picks_cuda_only_where_torch_sees_it_and_names_are_checked():
    assert resolve_device("auto") == torch.device("cuda" if CUDA else "cpu")
    assert resolve_device("CPU") == torch.device("cpu")
    assert resolve_device(torch.device("cpu")) == torch.device("cpu")
    with pytest.raises(ValueError, match="device must be one of auto, cpu, cuda"):
        resolve_device("tpu")
    with pytest.raises(ValueError, match="CUDA device"):
        resolve_device(f"cuda:{torch.cuda.device_count()}")  # one past the last GPU, or any GPU without one


@pytest.mark.skipif(CUDA, reason="this machine has a GPU")
def test_cuda_without_a_gpu_is_refused_with_the_way_out():
    with pytest.raises(ValueError, match="torch sees no CUDA device.*device=auto or device=cpu"):
        resolve_device("cuda")


def test_draws_come_from_the_generator_and_land_on_the_requested_device():
    expected = torch.randn((3, 4), generator=torch.Generator().manual_seed(5))
    got = randn((3, 4), generator=torch.Generator().manual_seed(5), device=torch.device("cpu"))
    assert torch.equal(got, expected)
    meta = randn((3, 4), generator=torch.Generator().manual_seed(5), device=torch.device("meta"))
    assert meta.device.type == "meta" and meta.shape == (3, 4)  # drawn on the CPU generator, then moved
    ints = randint(1, 6, (100,), generator=torch.Generator().manual_seed(0), device=torch.device("meta"))
    assert ints.device.type == "meta" and ints.dtype == torch.long
    cpu_ints = randint(1, 6, (100,), generator=torch.Generator().manual_seed(0), device=torch.device("cpu"))
    assert cpu_ints.min() >= 1 and cpu_ints.max() <= 5
    assert randn((2,), generator=None, device=torch.device("meta")).device.type == "meta"


def test_a_cpu_batch_for_the_cpu_is_not_copied_and_rng_state_has_cuda_only_on_cuda():
    batch = TensorDict({"x": torch.zeros(4, 2)}, [4])
    assert to_device(batch, torch.device("cpu")) is batch
    moved = to_device(batch, torch.device("meta"))
    assert moved.device.type == "meta" and moved.get("x").device.type == "meta"
    state = rng_state(torch.device("cpu"))
    assert set(state) == {"torch"}
    after_save = torch.rand(3)
    torch.rand(5)
    set_rng_state(state, torch.device("cpu"))
    assert torch.equal(torch.rand(3), after_save)  # restored: the next draw repeats the one after the save


def _policy(device):
    policy = DiffusionSubgoalPolicy(
        SubgoalDenoiser(2, 4, 2, hidden=16, depth=2), VPSchedule(5), Normalizer(2), num_samples=3,
        generator=torch.Generator().manual_seed(0),
    )
    return policy.to(device)


@pytest.mark.skipif(not CUDA, reason="needs a CUDA GPU")
def test_pi_h_on_cuda_answers_cpu_queries_with_the_cpu_generators_draws():
    torch.manual_seed(0)
    cpu = _policy("cpu")
    gpu = _policy("cpu")
    gpu.load_state_dict(cpu.state_dict())
    gpu = gpu.to("cuda")
    obs, goal = torch.randn(7, 4), torch.randn(7, 2)
    a = cpu.sample(obs, goal, generator=torch.Generator().manual_seed(1))
    b = gpu.sample(obs, goal, generator=torch.Generator().manual_seed(1))
    assert b.device.type == "cpu" and b.shape == (7, 3, 2)
    torch.testing.assert_close(a, b, atol=1e-4, rtol=1e-4)  # the same noise: the same subgoals up to float error


@pytest.mark.skipif(not CUDA, reason="needs a CUDA GPU")
def test_pretrain_and_train_on_cuda_then_the_run_loads_and_resumes_on_the_cpu(tmp_path, minari_root):
    assert os.environ["MINARI_DATASETS_PATH"] == minari_root
    common = ["benchmark=pointmaze_umaze", "preset=tiny", f"run_dir={tmp_path / 'pretrain'}",
              f"train_dir={tmp_path / 'train'}", "progress=false"]
    out = run_app("egrpo_recipes.train", *common, "device=cuda", "online.env_steps=160")
    assert out.returncode == 0, out.stderr[-3000:]
    state = load_checkpoint(tmp_path / "train" / "checkpoint.pt")
    assert "cuda" in state["rng"]  # the actor's action noise came from CUDA's stream
    from egrpo_recipes.train import load_run

    run = load_run(tmp_path / "train")  # the CPU by default, wherever the run trained
    assert all(p.device.type == "cpu" for p in run.learner.loss.parameters())
    assert run.stage.device.type == "cpu"
    # the same run goes on, on the CPU: same step count, the rows kept
    more = run_app("egrpo_recipes.train", *common, "device=cpu", "online.env_steps=320")
    assert more.returncode == 0, more.stderr[-3000:]
    summary = json.loads((tmp_path / "train" / "summary.json").read_text())
    assert summary["env_steps"] == 320 and summary["updates"] == 320 - 80


def test_the_exploration_reward_finds_its_value_networks_device_through_a_bound_method():
    from torchrl_egrpo.envs.transforms import _parameter_device

    net = torch.nn.Linear(2, 1).to("meta")
    assert _parameter_device(net, torch.device("cpu")).type == "meta"
    assert _parameter_device(net.forward, torch.device("cpu")).type == "meta"  # e.g. GoalValueLoss.estimate_value
    assert _parameter_device(lambda td: td, torch.device("cpu")).type == "cpu"
