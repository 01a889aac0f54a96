"""egrpo-train end to end at the tiny preset, through its command line (in this process: conftest.run_app,
except where a real process is the point: a kill, the exit status, a multirun)."""

import csv
import json
import os
import re
import signal
import subprocess
import sys
import time

import numpy as np
import pytest
import torch
from conftest import run_app

from torchrl_egrpo.runs.checkpoint import load_checkpoint


def _args(tmp_path, *args):
    return [
        "benchmark=pointmaze_umaze", "preset=tiny",
        f"run_dir={tmp_path / 'pretrain'}", f"train_dir={tmp_path / 'train'}", "progress=false", *args,
    ]


def _cmd(tmp_path, *args):
    """The command line, for the tests that need a real process."""
    return [sys.executable, "-m", "egrpo_recipes.train", *_args(tmp_path, *args)]


def _run(tmp_path, minari_root, *args):
    assert os.environ["MINARI_DATASETS_PATH"] == minari_root  # conftest's throw-away store
    return run_app("egrpo_recipes.train", *_args(tmp_path, *args))


def _rows(path):
    with open(path) as f:
        return list(csv.DictReader(f))


def test_train_writes_metrics_summary_and_curve_then_extends(tmp_path, minari_root):
    first = _run(tmp_path, minari_root, "online.env_steps=320")
    assert first.returncode == 0, first.stderr[-3000:]
    assert "final success rate" in first.stdout
    train = tmp_path / "train"
    rows = _rows(train / "metrics.csv")
    assert [int(r["env_steps"]) for r in rows] == [0, 320]
    for key in ("success_rate", "train/loss_qvalue", "train/loss_guide", "guide_coef", "subgoal_time_share"):
        assert key in rows[-1], key
    assert 0.0 <= float(rows[-1]["success_rate"]) <= 1.0
    assert float(rows[-1]["policy_lag"]) == 0.0  # online.collector=sync: collected with the learner's own weights
    summary = json.loads((train / "summary.json").read_text())
    # UTD 1 from the end of the 80-step warm-up: the steps reach the buffer as they are collected
    # (online.write=steps), not when their 100-step episodes end
    assert summary["env_steps"] == 320 and summary["updates"] == 320 - 80 and "config" in summary
    final = summary["final_eval"]  # the final policy on online.final_eval_episodes episodes (tiny: 4)
    assert final["episodes"] == 4 and 0 <= final["success_rate"] <= 1 and final["episode_steps"] > 0
    assert "over 4 episodes after 320 env steps" in first.stdout
    # the run records what it ran on: this checkout's commit and the package versions, in summary and config
    import yaml

    here = os.path.dirname(__file__)
    head = subprocess.run(["git", "rev-parse", "HEAD"], capture_output=True, text=True, cwd=here).stdout.strip()
    provenance = summary["provenance"]
    assert provenance["commit"] == head and isinstance(provenance["dirty"], bool), provenance
    assert provenance["packages"]["torch"] == torch.__version__ and provenance["packages"]["torchrl"]
    assert yaml.safe_load((train / "config.yaml").read_text())["provenance"]["commit"] == head
    assert yaml.safe_load((tmp_path / "pretrain" / "config.yaml").read_text())["provenance"]["commit"] == head
    assert (train / "learning_curve.png").stat().st_size > 5_000
    assert (tmp_path / "pretrain" / "checkpoint.pt").exists()  # the offline stage ran first
    from torchrl_egrpo.envs import MazeLayout
    from torchrl_egrpo.runs.visits import read_visits

    visits, steps = read_visits(train)  # every step's achieved goal, for the exploration analyses
    assert visits.shape == (320, 2) and steps[-1] == 320 and MazeLayout.from_name("umaze").is_free(visits).all()

    # runs whose config also holds M under policy (policy.num_samples) load and resume, on subgoal.num_samples
    _to_old_layout(train, tmp_path / "pretrain")
    from egrpo_recipes.train import load_run

    loaded = load_run(train)
    assert loaded.stage.policy.num_samples == 4 and [int(r["env_steps"]) for r in loaded.metrics] == [0, 320]

    # a longer budget continues the same run: same step count, metrics appended, buffer restored
    second = _run(tmp_path, minari_root, "online.env_steps=640")
    assert second.returncode == 0, second.stderr[-3000:]
    assert "Resuming" in second.stdout and "at 320 env steps (320 transitions" in second.stdout
    assert [int(r["env_steps"]) for r in _rows(train / "metrics.csv")] == [0, 320, 640]
    summary = json.loads((train / "summary.json").read_text())
    assert summary["env_steps"] == 640 and summary["updates"] == 640 - 80
    more, _ = read_visits(train)
    assert more.shape == (640, 2) and (more[:320] == visits).all()  # the first 320 kept, the next 320 appended


def _to_old_layout(train_dir, run_dir):
    """Rewrite a run's stored configs with M also under ``policy`` (``policy.num_samples``, another value)."""
    import yaml

    for path in (train_dir / "config.yaml", run_dir / "config.yaml"):
        config = yaml.safe_load(path.read_text())
        config["policy"]["num_samples"] = 32
        path.write_text(yaml.safe_dump(config))
    for path in (train_dir / "checkpoint.pt", run_dir / "checkpoint.pt"):
        state = load_checkpoint(path)
        state["config"]["policy"]["num_samples"] = 32
        torch.save(state, path)


@pytest.mark.slow  # an end-to-end run (make test-slow; .ci/run runs both marks)
def test_train_resumes_after_a_kill(tmp_path, minari_root):
    env = {**os.environ, "MINARI_DATASETS_PATH": minari_root}
    args = ["online.env_steps=640", "online.checkpoint_every=160", "online.eval_every=160"]
    proc = subprocess.Popen(_cmd(tmp_path, *args), env=env, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    ckpt = tmp_path / "train" / "checkpoint.pt"
    deadline = time.time() + 300
    while time.time() < deadline and proc.poll() is None:
        if ckpt.exists() and len(_rows(tmp_path / "train" / "metrics.csv")) >= 3:
            break
        time.sleep(0.2)
    assert proc.poll() is None, "the run ended before it could be killed"
    proc.send_signal(signal.SIGKILL)
    proc.wait()

    saved = load_checkpoint(ckpt)["env_steps"]
    assert 0 < saved < 640
    out = _run(tmp_path, minari_root, *args)
    assert out.returncode == 0, out.stderr[-3000:]
    assert f"at {saved} env steps" in out.stdout
    steps = [int(r["env_steps"]) for r in _rows(tmp_path / "train" / "metrics.csv")]
    assert steps == sorted(set(steps)) and steps[0] == 0 and steps[-1] == 640  # nothing lost, nothing twice
    assert steps == list(range(0, 641, 160))
    from torchrl_egrpo.runs.visits import read_visits

    assert read_visits(tmp_path / "train")[0].shape == (640, 2)  # cut back to the checkpoint, then continued


@pytest.mark.parametrize(
    "args, message",
    [
        (["algo=ppo"], "algo"),
        (["benchmark=pointmaze_spiral"], "pointmaze_spiral"),
        (["online.frames_per_batch=41"], "multiple of num_envs"),
        (["online.batch_size=0"], "online.batch_size must be >= 1"),
        (["online.eval_max_episode_steps=0"], "online.eval_max_episode_steps must be >= 1 or null"),
        (["subgoal.interval=0"], "subgoal_interval must be >= 1"),
        (["algo=sac", "algo.goal=subgoal"], "algo.goal is fixed by the registered algorithm 'sac' ('final')"),
        (["algo=explore", "algo.prior_ratio=0"], "algo.prior_ratio must be in (0, 1) for an algorithm with prior"),
        (["algo=gcsl", "algo.rnd_coef=0.5"], "algo 'gcsl' takes no RND bonus"),
        (["algo=sac", "algo.learner=dqn"], "algo.learner is fixed by the registered algorithm 'sac'"),
        (["algo=sac_her", "hindsight.her_ratio=1.5"], "hindsight.her_ratio must be in [0, 1]"),
        (["algo=gcsl", "algo.prior=transitions", "algo.prior_ratio=0.5"], "algo.prior is fixed by the registered"),
        (["algo=explore", "algo.prior_ratio=0.999"], "both must be >= 1"),
        (["algo=sac", "tag=a__b"], "tag must not contain '__'"),
        (["algo=ris", "algo.rnd_coef=0.5"], "algo 'ris' takes no RND bonus"),
        (["algo=ris", "~algo.ris"], "algo ris needs its settings in algo.ris"),
        (["algo=sac", "algo.name=mine", "+algo.module=no_such_module_here"], "No module named 'no_such_module_here'"),
        (["algo=ris", "algo.ris.num_subgoals=0"], "algo.ris.num_subgoals must be >= 1"),
        (["algo=egrpo", "algo.guide_goal=final"], "algo.guide_goal must be one of"),
        (["online.write=chunks"], "online.write must be steps or episodes"),
        (["online.collector=threads"], "online.collector must be one of sync, multisync, async"),
        (["online.collector=async", "online.collector_workers=2"], "needs online.collector=multisync"),
        (["online.collector=multisync", "online.collector_workers=3"], "multiple of collector_workers x num_envs"),
        (["online.evaluation=thread"], "online.evaluation must be inline or worker"),
        (["online.buffer_size=20"], "must hold at least one batch"),
        (["online.stop_success=1.5"], "online.stop_success must be in (0, 1] or null"),
        (["online.stop_patience=0"], "online.stop_patience must be >= 1"),
        (["device=tpu"], "device must be one of auto, cpu, cuda"),
    ],
)
def test_bad_config_gets_a_clear_error(tmp_path, minari_root, monkeypatch, args, message):
    """In process (a subprocess per case spent most of its time importing torch); the CLI case is below."""
    from egrpo_recipes.train import run
    from omegaconf import OmegaConf

    monkeypatch.setenv("MINARI_DATASETS_PATH", minari_root)
    with pytest.raises(Exception, match=re.escape(message)):
        run(OmegaConf.create(_config(*args, f"run_dir={tmp_path / 'pretrain'}", f"train_dir={tmp_path / 'train'}")))
    assert not (tmp_path / "train" / "checkpoint.pt").exists()


def test_bad_config_error_reaches_the_command_line(tmp_path, minari_root):
    env = {**os.environ, "MINARI_DATASETS_PATH": minari_root}
    out = subprocess.run(_cmd(tmp_path, "algo=sac", "algo.goal=subgoal"), capture_output=True, text=True, env=env)
    assert out.returncode != 0
    assert "algo.goal is fixed by the registered algorithm 'sac'" in out.stderr + out.stdout


def test_dataset_of_another_maze_is_refused(tmp_path, minari_root, umaze_tiny):
    dataset_id = umaze_tiny[0]
    out = _run(tmp_path, minari_root, "benchmark=pointmaze_medium", f"dataset.id={dataset_id}")
    assert out.returncode != 0
    assert "was generated on maze 'umaze'" in out.stderr + out.stdout


# what each algorithm must show in its metrics (beyond success_rate), and whether it uses the offline stage
_ALGO_METRICS = {
    "sac": (["train/loss_qvalue"], ["train/loss_guide", "train/loss_rnd"], False),
    "sac_her": (["train/loss_qvalue"], ["train/loss_guide"], False),
    "sac_rnd": (["train/loss_rnd", "train/rnd_bonus_mean"], ["train/loss_guide"], False),
    "gcsl": (["train/loss_actor"], ["train/loss_qvalue"], False),
    "explore": (["train/loss_rnd", "train/rnd_bonus_mean"], ["train/loss_guide"], False),
    "ris": (["train/loss_subgoal", "train/kl", "train/subgoal_adv_mean"], ["train/loss_guide"], False),
    "egrpo_no_subgoal": (["train/loss_guide"], [], True),
    "egrpo_no_guidance": (["train/loss_qvalue"], ["train/loss_guide"], True),
}


# The default suite runs one algorithm per learner and prior (sac with the finished-run skip, explore:
# prior transitions and RND, egrpo_no_subgoal: the offline stage); the others are in `make test-slow`.
_FAST_ALGOS = ("sac", "explore", "egrpo_no_subgoal")


@pytest.mark.parametrize(
    "algo", [a if a in _FAST_ALGOS else pytest.param(a, marks=pytest.mark.slow) for a in sorted(_ALGO_METRICS)]
)
def test_every_algorithm_runs_at_the_tiny_preset(tmp_path, minari_root, algo):
    has, lacks, offline = _ALGO_METRICS[algo]
    out = _run(tmp_path, minari_root, f"algo={algo}", "online.env_steps=320")
    assert out.returncode == 0, out.stderr[-3000:]
    summary = json.loads((tmp_path / "train" / "summary.json").read_text())
    assert summary["algo"] == algo and summary["env_steps"] == 320 and summary["updates"] > 0
    assert 0.0 <= summary["final_success_rate"] <= 1.0
    row = _rows(tmp_path / "train" / "metrics.csv")[-1]
    for key in has:
        assert key in row and float(row[key]) == float(row[key]), key  # present and not NaN
    for key in lacks:
        assert key not in row, key
    assert (tmp_path / "pretrain" / "checkpoint.pt").exists() == offline
    if algo == "sac":  # a sweep skips finished runs (continuing a longer budget: the test above)
        again = _run(tmp_path, minari_root, f"algo={algo}", "online.env_steps=320")
        assert again.returncode == 0 and "is complete" in again.stdout


def _config(*overrides):
    from hydra import compose, initialize_config_module
    from omegaconf import OmegaConf

    with initialize_config_module("egrpo_recipes.conf", version_base="1.3"):
        return OmegaConf.to_container(
            compose("train", overrides=["benchmark=pointmaze_umaze", "preset=tiny", *overrides]), resolve=True
        )


def test_run_identity_counts_what_changes_results_and_only_what_the_algo_uses():
    from torchrl_egrpo.runs.identity import changed_settings as _changed

    egrpo, sac = _config("algo=egrpo"), _config("algo=sac")
    assert _changed(egrpo, _config("algo=egrpo", "online.env_steps=99999", "online.eval_every=7")) == []
    assert _changed(egrpo, _config("algo=egrpo", "online.utd=0.5")) == ["online"]
    assert _changed(egrpo, _config("algo=egrpo", "pretrain.updates=7")) == ["offline"]
    assert _changed(egrpo, _config("algo=egrpo", "subgoal.num_samples=2")) == ["subgoal"]
    assert _changed(egrpo, _config("algo=egrpo", "pretrain_seed=0")) == []  # seed 0's own offline stage
    assert _changed(egrpo, _config("algo=egrpo", "pretrain_seed=3")) == ["offline"]
    # a baseline without prior data does not depend on the dataset, the offline stage or pi_h
    assert (
        _changed(sac, _config("algo=sac", "dataset.variant=play", "pretrain.updates=7", "subgoal.num_samples=2")) == []
    )
    assert _changed(sac, _config("algo=sac_her")) == ["algo", "hindsight"]
    # nor on how the benchmark's dataset is generated (a stored config without AntMaze's generator.end_on_flip)
    ant_sac_her, ant_egrpo = (_config("benchmark=antmaze_umaze", f"algo={a}") for a in ("sac_her", "egrpo"))
    for stored in (ant_sac_her, ant_egrpo):
        stored["benchmark"]["generator"].pop("end_on_flip")
    assert _changed(ant_sac_her, _config("benchmark=antmaze_umaze", "algo=sac_her")) == []
    assert _changed(ant_egrpo, _config("benchmark=antmaze_umaze", "algo=egrpo")) == ["benchmark"]
    # runs whose config's algo is only {name: egrpo} ran EGR-PO with Q_g on the relabelled goal
    # (algo.guide_goal=relabelled), which is not the same run as the default's
    legacy = {**egrpo, "algo": {"name": "egrpo"}}
    legacy.pop("pretrain_seed")
    assert _changed(legacy, _config("algo=egrpo", "algo.guide_goal=relabelled")) == []
    assert _changed(legacy, egrpo) == ["algo"]
    before_fix = {**egrpo, "algo": {k: v for k, v in egrpo["algo"].items() if k != "guide_goal"}}
    assert _changed(before_fix, egrpo) == ["algo"]
    no_guidance = _config("algo=egrpo_no_guidance")  # no Q_g: its runs without algo.guide_goal still count
    assert "guide_goal" not in no_guidance["algo"] and _changed(no_guidance, _config("algo=egrpo_no_guidance")) == []
    # runs whose config lacks online.eval_max_episode_steps evaluated on the training length: its null
    older = {**egrpo, "online": {k: v for k, v in egrpo["online"].items() if k != "eval_max_episode_steps"}}
    assert _changed(older, egrpo) == []
    assert _changed(older, _config("algo=egrpo", "online.eval_max_episode_steps=150")) == ["online"]
    # runs whose config lacks online.write waited for whole episodes: "episodes" is them, "steps" is not
    before_write = {**egrpo, "online": {k: v for k, v in egrpo["online"].items() if k != "write"}}
    assert _changed(before_write, _config("algo=egrpo", "online.write=episodes")) == []
    assert _changed(before_write, egrpo) == ["online"]


def test_runs_on_another_map_name_their_maze():
    corridor = [
        "benchmark=pointmaze_medium",
        "benchmark.maze=corridor",
        "benchmark.maze_map=[[1,1,1],[1,0,1],[1,0,1],[1,1,1]]",
    ]
    custom, medium = _config(*corridor), _config("benchmark=pointmaze_medium")
    assert custom["train_dir"] == "runs/train/pointmaze_medium-corridor__egrpo__tiny__seed0"
    assert custom["run_dir"] == "runs/pretrain/pointmaze_medium-corridor__diverse__tiny__seed0"
    assert custom["dataset"]["id"] == "egrpo/pointmaze/corridor-diverse-tiny-v0"
    assert medium["train_dir"] == "runs/train/pointmaze_medium__egrpo__tiny__seed0"  # the benchmark's own map
    assert _config("benchmark=pointmaze_medium", "benchmark.maze=large")["train_dir"].startswith(
        "runs/train/pointmaze_medium-large__"
    )
    assert _config("benchmark=fetch_reach")["train_dir"] == "runs/train/fetch_reach__egrpo__tiny__seed0"


def test_evaluation_subgoals_leave_the_training_stream_alone():
    """pi_h's training draws must not depend on how often the policy is evaluated (online.eval_every)."""
    from egrpo_recipes.environment import make_env
    from omegaconf import OmegaConf

    from torchrl_egrpo.algorithms import algorithm_of
    from torchrl_egrpo.envs import find_subgoal_transform
    from torchrl_egrpo.modules.diffusion import DiffusionSubgoalPolicy, SubgoalDenoiser, VPSchedule
    from torchrl_egrpo.modules.normalization import Normalizer

    policy = DiffusionSubgoalPolicy(
        SubgoalDenoiser(2, 4, 2, hidden=16, depth=1), VPSchedule(5), Normalizer(2), num_samples=2,
        generator=torch.Generator().manual_seed(0),
    )
    stage = type("Stage", (), {"policy": policy})()
    cfg = OmegaConf.create(_config("algo=egrpo_no_guidance"))
    common = dict(num_envs=2, max_episode_steps=100, exploration_reward=False)
    spec = algorithm_of(cfg.algo)
    train_env = make_env(cfg.benchmark, spec, cfg.subgoal, stage, seed=0, **common)
    eval_env = make_env(cfg.benchmark, spec, cfg.subgoal, stage, seed=10_000, evaluation=True, **common)
    eval_policy = find_subgoal_transform(eval_env).policy
    assert find_subgoal_transform(train_env).policy.generator is policy.generator
    assert eval_policy.generator is not policy.generator and eval_policy.denoiser is policy.denoiser
    state = policy.generator.get_state()
    eval_env.rollout(5)
    assert torch.equal(policy.generator.get_state(), state)  # evaluating drew nothing from training's generator
    train_env.rollout(5)
    assert not torch.equal(policy.generator.get_state(), state)


def test_evaluation_episodes_may_be_longer_than_training_episodes():
    from egrpo_recipes.environment import episode_steps as _steps
    from omegaconf import OmegaConf

    def episode_steps(cfg, evaluation=False):
        return _steps(cfg.online, cfg.benchmark.name, evaluation)

    tiny = OmegaConf.create(_config())  # the tiny preset trains on 100-step episodes
    assert episode_steps(tiny) == episode_steps(tiny, evaluation=True) == 100
    longer = OmegaConf.create(_config("online.eval_max_episode_steps=150"))
    assert (episode_steps(longer), episode_steps(longer, evaluation=True)) == (100, 150)
    own = OmegaConf.create(_config("benchmark=antmaze_ultra", "preset=cpu"))  # null: the env's own limit
    assert episode_steps(own) == episode_steps(own, evaluation=True) == 2000
    short = OmegaConf.create(_config("benchmark=antmaze_ultra", "preset=cpu", "online.max_episode_steps=1000"))
    assert (episode_steps(short), episode_steps(short, evaluation=True)) == (1000, 1000)


def test_large_sets_its_own_subgoal_mode_and_offline_budget_and_baselines_do_not_see_it():
    from torchrl_egrpo.runs.identity import changed_settings as _changed

    large = _config("benchmark=pointmaze_large", "preset=cpu", "algo=egrpo")
    medium = _config("benchmark=pointmaze_medium", "preset=cpu", "algo=egrpo")
    assert (large["policy"]["mode"], large["pretrain"]["updates"]) == ("diff", 120000)
    assert (medium["policy"]["mode"], medium["pretrain"]["updates"]) == ("abs", 20000)
    assert _config("benchmark=pointmaze_large", "preset=cpu", "policy.mode=abs")["policy"]["mode"] == "abs"
    # a run whose config lacks benchmark.subgoal_mode (it ran policy.mode=abs): the offline stage differs,
    # the benchmark itself does not
    before = _config("benchmark=pointmaze_large", "preset=cpu", "algo=egrpo", "policy.mode=abs")
    before["benchmark"].pop("subgoal_mode")
    assert _changed(before, large) == ["offline"]
    # large's value discount (0.999 at the cpu preset): EGR-PO on the paper's 0.99 is another offline stage
    assert large["value"]["gamma"] == 0.999 and medium["value"]["gamma"] == 0.99
    assert _changed(_config("benchmark=pointmaze_large", "preset=cpu", "algo=egrpo", "value.gamma=0.99"), large) == [
        "offline"
    ]
    sac_her = _config("benchmark=pointmaze_large", "preset=cpu", "algo=sac_her")
    old_keys = ("subgoal_mode", "cpu_value_gamma")  # keys a stored config may lack
    old_sac_her = {**sac_her, "benchmark": {k: v for k, v in sac_her["benchmark"].items() if k not in old_keys}}
    old_sac_her["value"] = {**sac_her["value"], "gamma": 0.99}
    assert _changed(old_sac_her, sac_her) == []  # the baselines' runs without them still count


def test_giant_and_ultra_cpu_defaults():
    giant = _config("benchmark=pointmaze_giant", "preset=cpu", "algo=egrpo")
    ultra = _config("benchmark=pointmaze_ultra", "preset=cpu", "algo=egrpo")
    assert (giant["policy"]["mode"], giant["value"]["gamma"], giant["pretrain"]["updates"]) == ("diff", 0.999, 20000)
    assert (ultra["policy"]["mode"], ultra["value"]["gamma"], ultra["pretrain"]["updates"]) == ("diff", 0.999, 20000)
    assert ultra["policy"]["lr"] == giant["policy"]["lr"] == 1e-3  # pi_h's: their own at the cpu preset
    assert _config("benchmark=pointmaze_ultra", "preset=paper")["policy"]["lr"] == 3e-4  # the paper's
    assert _config("benchmark=pointmaze_large", "preset=cpu")["policy"]["lr"] == 3e-4
    assert giant["online"]["env_steps"] == ultra["online"]["env_steps"] == 30000
    assert _config("benchmark=pointmaze_giant", "preset=paper")["value"]["gamma"] == 0.99  # the paper's


@pytest.mark.slow  # an end-to-end run (make test-slow; .ci/run runs both marks)
def test_parallel_sweep_jobs_share_one_dataset_and_offline_stage(tmp_path):
    """``sample_efficiency.py run --jobs 2``: both jobs need the same (missing) dataset and offline stage;
    the file locks let one make each while the other waits, and both runs finish on them."""
    script = os.path.join(os.path.dirname(__file__), "..", "benchmarks", "studies", "sample_efficiency.py")
    env = {**os.environ, "MINARI_DATASETS_PATH": str(tmp_path / "minari")}
    cmd = [
        sys.executable, script, "run", "--benchmark", "pointmaze_umaze", "--preset", "tiny", "--seeds", "0",
        "--algos", "egrpo,egrpo_no_guidance", "--pretrain-seed", "0", "--jobs", "2",
        "--archive", str(tmp_path / "no_archive"), "--", "online.env_steps=320",
    ]
    out = subprocess.run(cmd, cwd=tmp_path, capture_output=True, text=True, env=env, timeout=900)
    log = out.stdout + out.stderr
    assert out.returncode == 0, log[-3000:]
    assert "complete    2  egrpo/0 egrpo_no_guidance/0" in out.stdout, log[-3000:]
    for algo in ("egrpo", "egrpo_no_guidance"):
        summary = json.loads(
            (tmp_path / "runs" / "train" / f"pointmaze_umaze__{algo}__tiny__seed0" / "summary.json").read_text()
        )
        assert summary["env_steps"] == 320
    assert log.count("not found: generating it first") == 1, log[-3000:]
    assert log.count("training it first") == 1, log[-3000:]


def test_the_loop_stops_once_the_last_evaluations_reach_stop_success(tmp_path):
    """online.stop_success: the run ends after the batch whose evaluation makes ``stop_patience`` in a row at
    the threshold (the evaluation before any online step does not count), checkpointed, ``converged_at`` set."""
    from tensordict import TensorDict

    from torchrl_egrpo.learners.loop import OnlineLoop

    successes = iter([1.0, 0.5, 1.0, 0.9, 1.0, 1.0, 1.0])  # at 0, 16, 32, ... env steps

    class Learner:
        updates = 0

        def update(self, batch):
            self.updates += 1
            return {"loss": 0.0}

    class Loop(OnlineLoop):
        checkpoints = 0

        def store(self, data):
            self.stored = getattr(self, "stored", 0) + data.numel()

        def buffer_rows(self):
            return self.stored

        def sample(self):
            return TensorDict({}, [])

        def evaluate(self):
            return {"env_steps": self.env_steps, "success_rate": next(successes)}

        def checkpoint(self):
            self.checkpoints += 1

        def make_collector(self, env, policy, *, total_frames, random_frames):
            class Collector(list):
                def shutdown(self):
                    pass

            return Collector(TensorDict({"x": torch.zeros(2, 8)}, [2, 8]) for _ in range(total_frames // 16))

    def make(**stop):
        return Loop(Learner(), total=160, frames_per_batch=16, utd=1, batch_size=1, eval_every=16,
                    checkpoint_every=1000, metrics_path=tmp_path / "m.csv", progress=False, **stop)

    loop = make(stop_success=0.95, stop_patience=2)
    loop.run(None, None, random_frames=0, updates_from=0)
    assert loop.converged_at == 80 and loop.env_steps == 80 and loop.checkpoints == 1
    assert [r["env_steps"] for r in loop.rows] == [0, 16, 32, 48, 64, 80]
    successes = iter([1.0] * 11)
    loop = make()  # no stop_success: the whole budget
    loop.run(None, None, random_frames=0, updates_from=0)
    assert loop.converged_at is None and loop.env_steps == 160


def test_eval_modes_groups_episodes_by_the_task_they_ran():
    sys.path.insert(0, os.path.join(os.path.dirname(__file__), "..", "benchmarks", "studies"))
    import eval_modes
    from tensordict import TensorDict

    from torchrl_egrpo.envs.mazes import MazeLayout

    layout = MazeLayout.from_name("large")
    center = lambda rc: torch.as_tensor(layout.cell_center(rc), dtype=torch.float32)  # noqa: E731
    # episodes of tasks 4, 0, 2 and one on no task; tasks 0 and 4 share their start cell
    pairs = [layout.eval_tasks[4], layout.eval_tasks[0], layout.eval_tasks[2], layout.eval_tasks[0]]
    start = torch.stack([center(t.start) for t in pairs]) + 0.2  # a reset's jitter stays in the cell
    goal = torch.stack([center(t.goal) for t in pairs])
    goal[3] = center(layout.eval_tasks[1].goal)  # task 0's start with task 1's goal: not a task
    rollout = TensorDict(
        {"achieved_goal": start[:, None].expand(4, 3, 2), "desired_goal": goal[:, None].expand(4, 3, 2)}, [4, 3]
    )
    ids = eval_modes.task_ids(rollout, layout)
    assert ids.tolist() == [4, 0, 2, -1]
    shares = eval_modes.by_task(np.array([1.0, 0.0, 1.0, 1.0]), ids, len(layout.eval_tasks))
    assert shares["task4"] == 1.0 and shares["task0"] == 0.0 and shares["task2"] == 1.0
    assert np.isnan(shares["task1"]) and np.isnan(shares["task3"])  # no episode of them


@pytest.mark.slow  # ~40 s
def test_eval_modes_reevaluates_a_finished_run_both_ways(tmp_path, minari_root):
    out = _run(tmp_path, minari_root, "online.env_steps=320")
    assert out.returncode == 0, out.stderr[-3000:]
    sys.path.insert(0, os.path.join(os.path.dirname(__file__), "..", "benchmarks", "studies"))
    import eval_modes

    rows = eval_modes.main(
        [str(tmp_path / "train"), "--episodes", "6", "--out", str(tmp_path / "modes.csv"), "--plot", str(tmp_path)]
    )
    assert (tmp_path / "train__tasks.png").stat().st_size > 0
    assert [r["mode"] for r in rows] == ["deterministic", "stochastic"]
    for r in rows:
        assert r["episodes"] == 6 and r["env_steps"] == 320
        assert 0.0 <= r["ci_low"] <= r["success_rate"] <= r["ci_high"] <= 1.0
        assert r["task0"] == r["success_rate"]  # UMaze has one evaluation task
    assert len(_rows(tmp_path / "modes.csv")) == 2
    with pytest.raises(SystemExit):
        eval_modes.main([str(tmp_path / "train"), "--episodes", "0"])
