"""The offline-to-online baselines (algo.prior=actions) end to end at the tiny preset: the offline phase on the
dataset's actions, its resume and sharing, then the online stage with the same loss; bad settings."""

import json
import os
from pathlib import Path

import pytest
import torch
from conftest import run_app

from torchrl_egrpo.runs.checkpoint import load_checkpoint


def _args(tmp_path, algo, *args):
    return [
        "benchmark=pointmaze_umaze", "preset=tiny", f"algo={algo}", "progress=false",
        f"offline_rl_dir={tmp_path / 'phase'}", f"train_dir={tmp_path / 'train'}", *args,
    ]


def _run(tmp_path, minari_root, algo, *args):
    assert os.environ["MINARI_DATASETS_PATH"] == minari_root
    return run_app("egrpo_recipes.train", *_args(tmp_path, algo, *args))


@pytest.mark.parametrize(
    "algo, term",
    # IQL's in the default suite, the others in make test-slow (about 10 s each)
    [("iql", "train/loss_value"), *[pytest.param(a, t, marks=pytest.mark.slow) for a, t in [
        ("awac", "train/awac_weight_mean"), ("cql", "train/alpha_prime"), ("cal_ql", "train/cql_gap"),
        ("pex", "train/loss_value"), ("spot", "train/spot_penalty"), ("bc", "train/loss_actor")]]],
)
def test_offline_phase_then_online_with_the_same_loss(tmp_path, minari_root, algo, term):
    # PEX waits online.update_after env steps (its code: 5000) before the first online update: 160 here
    wait = 160 if algo == "pex" else 0
    out = _run(tmp_path, minari_root, algo, "online.env_steps=320", f"online.update_after={wait}")
    assert out.returncode == 0, out.stderr[-3000:]
    phase = json.loads((tmp_path / "phase" / "offline_rl.json").read_text())
    assert phase["updates"] == 40 + (20 if algo == "spot" else 0) and all(  # SPOT: its VAE's updates first
        k.startswith(("loss_", "updates", "entropy", "awac", "cql", "alpha", "spot")) for k in phase["final"]
    )
    assert (tmp_path / "phase" / "offline_rl_curves.png").stat().st_size > 5_000
    summary = json.loads((tmp_path / "train" / "summary.json").read_text())
    # no random warm-up: the pretrained policy acts from the first step, updates once the buffer holds a batch
    offline = phase["updates"]
    assert summary["env_steps"] == 320 and offline + 320 - wait - 2 * 40 <= summary["updates"] <= offline + 320 - wait
    with open(tmp_path / "train" / "metrics.csv") as f:
        header = f.readline().strip().split(",")
    assert term in header and "train/loss_qvalue" in header


@pytest.mark.slow  # an end-to-end run (make test-slow; .ci/run runs both marks)
def test_offline_phase_resumes_as_one_run_and_is_shared_by_seeds(tmp_path, minari_root):
    once = tmp_path / "once"
    assert _run(once, minari_root, "iql", "online.env_steps=0").returncode == 0
    twice = tmp_path / "twice"
    assert _run(twice, minari_root, "iql", "online.env_steps=0", "offline_rl.updates=20").returncode == 0
    out = _run(twice, minari_root, "iql", "online.env_steps=0", "train_dir=" + str(twice / "train2"))
    assert out.returncode == 0 and "20/40 updates" in out.stdout, out.stdout[-2000:] + out.stderr[-2000:]
    a, b = (load_checkpoint(d / "phase" / "checkpoint.pt")["learner"]["loss"] for d in (once, twice))
    assert a.keys() == b.keys() and all(torch.equal(a[k], b[k]) for k in a)  # 20 + 20 updates = 40 in one go
    # the acting policy evaluated before, every offline_rl.eval_every (tiny: 20) and after: the same rows resumed
    evals = [json.loads((d / "phase" / "offline_rl.json").read_text())["evaluations"] for d in (once, twice)]
    assert [r["updates"] for r in evals[0]] == [0, 20, 40] == [r["updates"] for r in evals[1]]
    assert [r["success_rate"] for r in evals[0]] == [r["success_rate"] for r in evals[1]]
    assert (once / "phase" / "offline_success.png").stat().st_size > 5_000
    with open(once / "phase" / "offline_eval.csv") as f:
        assert len(f.read().strip().splitlines()) == 1 + 3
    # evaluations leave the training's random draws alone: a phase without them ends with the same weights
    quiet = tmp_path / "quiet"
    assert _run(quiet, minari_root, "iql", "online.env_steps=0", "offline_rl.eval_every=0").returncode == 0
    c = load_checkpoint(quiet / "phase" / "checkpoint.pt")["learner"]["loss"]
    assert all(torch.equal(a[k], c[k]) for k in a)
    assert "evaluations" not in json.loads((quiet / "phase" / "offline_rl.json").read_text())
    # another online seed on pretrain_seed=0 loads the phase: no offline update of its own
    out = _run(once, minari_root, "iql", "online.env_steps=0", "seed=1", "pretrain_seed=0",
               "train_dir=" + str(once / "seed1"))
    assert out.returncode == 0 and "Offline phase" not in out.stdout
    # other settings in the same directory: refused, naming what differs
    out = _run(once, minari_root, "iql", "online.env_steps=0", "algo.settings.expectile=0.8",
               "train_dir=" + str(once / "other"))
    assert out.returncode != 0 and "different algo" in out.stderr


def test_spot_phase_logs_its_density_model_s_rows_then_td3_s_and_a_lost_summary_is_rewritten(tmp_path, minari_root):
    # rows every 10 updates: the first two have only the VAE's loss, the later ones TD3's as well
    assert _run(tmp_path, minari_root, "spot", "online.env_steps=0", "offline_rl.log_every=10").returncode == 0
    phase = tmp_path / "phase"
    summary = json.loads((phase / "offline_rl.json").read_text())
    assert summary["updates"] == 60 and "loss_qvalue" in summary["final"]
    assert (phase / "offline_rl_curves.png").stat().st_size > 5_000
    # a phase that ended before writing its summary: the next run writes it from the checkpoint, no update
    (phase / "offline_rl.json").unlink()
    out = _run(tmp_path, minari_root, "spot", "online.env_steps=0", "offline_rl.log_every=10",
               "train_dir=" + str(tmp_path / "again"))
    assert out.returncode == 0 and "Offline phase" not in out.stdout, out.stderr[-2000:]
    again = json.loads((phase / "offline_rl.json").read_text())
    assert again["updates"] == 60 and again["evaluations"] == summary["evaluations"] and again["wall_time_s"] is None


@pytest.mark.parametrize(
    "override, message",
    [
        ("algo.offline_ratio=1.5", "offline_ratio"),
        ("algo.prior=none", "algo.prior is fixed by the registered algorithm"),
        ("algo.goal=subgoal", "algo.goal is fixed by the registered algorithm"),
        ("algo.rnd_coef=0.2", "takes no RND bonus"),
        ("offline_rl.action_eps=1.0", "action_eps"),
        ("offline_rl.batch_size=0", "batch_size"),
        ("offline_rl.eval_every=-1", "eval_every"),
    ],
)
def test_bad_offline_to_online_settings_are_refused(tmp_path, minari_root, override, message):
    out = _run(tmp_path, minari_root, "iql", override)
    assert out.returncode != 0 and message in out.stderr, out.stderr[-2000:]


@pytest.mark.slow  # an end-to-end run (make test-slow; .ci/run runs both marks)
def test_pex_goes_online_from_iql_s_offline_phase(tmp_path, minari_root):
    import egrpo_recipes
    from hydra import compose, initialize_config_dir

    conf = str(Path(egrpo_recipes.__file__).parent / "conf")
    with initialize_config_dir(conf, version_base="1.3"):
        dirs = {a: compose("train", overrides=[f"algo={a}"]).offline_rl_dir for a in ("iql", "pex", "awac")}
    assert dirs["pex"] == dirs["iql"] and "__iql__" in dirs["pex"] and "__awac__" in dirs["awac"]
    assert _run(tmp_path, minari_root, "iql", "online.env_steps=0").returncode == 0
    out = _run(tmp_path, minari_root, "pex", "online.env_steps=320", "train_dir=" + str(tmp_path / "pex"))
    assert out.returncode == 0, out.stderr[-3000:]
    assert "Offline phase" not in out.stdout  # IQL's phase, loaded: no offline update of PEX's own
    rows = (tmp_path / "pex" / "metrics.csv").read_text().splitlines()
    header, last = rows[0].split(","), rows[-1].split(",")
    share = float(last[header.index("pex_online_share")])  # how often the behaviour step took pi_on's action
    assert 0.0 < share < 1.0, share  # a fresh pi_on against a trained pi_off: both are picked, Q decides
    for row in rows[1:]:  # every evaluation says how often its argmax took pi_on's action
        assert 0.0 <= float(row.split(",")[header.index("eval_pex_online_share")]) <= 1.0
    out = _run(tmp_path, minari_root, "pex", "online.env_steps=0", "algo.settings.expectile=0.8",
               "train_dir=" + str(tmp_path / "other"))
    assert out.returncode != 0 and "different algo" in out.stderr  # IQL's settings still count


@pytest.mark.slow  # an end-to-end run (make test-slow; .ci/run runs both marks)
def test_pex_resumes_online_with_its_policy_set(tmp_path, minari_root):
    from egrpo_recipes.train import load_run

    assert _run(tmp_path, minari_root, "pex", "online.env_steps=320", "online.checkpoint_every=160").returncode == 0
    out = _run(tmp_path, minari_root, "pex", "online.env_steps=480")
    assert out.returncode == 0 and "Resuming" in out.stdout, out.stderr[-2000:]
    assert "Offline phase" not in out.stdout  # the offline phase is not redone on a resume
    run = load_run(tmp_path / "train")
    assert bool(run.learner.loss.expanded) and type(run.learner.actor).__name__ == "PolicyExpansion"


@pytest.mark.slow  # an end-to-end run (make test-slow; .ci/run runs both marks)
@pytest.mark.parametrize("algo", ["spot", "pex"])
def test_acting_policies_of_their_own_evaluate_in_a_worker_process(tmp_path, minari_root, algo):
    """SPOT's noisy deterministic actor and PEX's policy set are pickled into the evaluation worker."""
    out = _run(tmp_path, minari_root, algo, "online.env_steps=320", "online.evaluation=worker")
    assert out.returncode == 0, out.stderr[-3000:]
    with open(tmp_path / "train" / "metrics.csv") as f:
        assert len(f.readlines()) == 3  # the evaluations at 0 and 320 env steps came back


def test_cal_ql_online_bound_is_the_return_of_the_relabelled_path():
    from egrpo_recipes.replay import HINDSIGHT_OFFSET, offline_rl_sampler
    from omegaconf import OmegaConf
    from tensordict import TensorDict

    g = 0.9
    rows = TensorDict({
        HINDSIGHT_OFFSET: torch.tensor([-1, -1, 0, 3, 1]),  # -1: the row kept its episode's goal
        "next": {"terminated": torch.tensor([[True], [False], [True], [False], [False]]), "reward": torch.zeros(5, 1)},
    }, [5])

    class Buffer:
        def __len__(self):
            return 5

        def sample(self, n):
            return rows[:n].clone()

    cfg = OmegaConf.create({"online": {"batch_size": 5}, "algo": {"offline_ratio": 0.0}, "low_level": {"gamma": g}})
    batch = offline_rl_sampler(Buffer(), [None] * 10, cfg, torch.Generator(), "return_lower_bound")()
    # reached: 0; kept goal, not reached: never (-1 / (1 - g)); relabelled D steps on: -(1 - g^D) / (1 - g)
    expect = torch.tensor([0.0, -1 / (1 - g), 0.0, -(1 - g**3) / (1 - g), -1.0]).unsqueeze(-1)
    torch.testing.assert_close(batch["return_lower_bound"], expect)
