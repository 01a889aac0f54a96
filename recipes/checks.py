"""egrpo-train's config checks, run before anything is built or trained: each bad value gets an error that
names its key. An algorithm's own settings are checked by its spec (:class:`~torchrl_egrpo.algorithms.Algorithm`)."""

from __future__ import annotations

from omegaconf import DictConfig

from torchrl_egrpo.algorithms import algorithm_of
from torchrl_egrpo.envs.goal_env import BENCHMARK_FAMILIES
from torchrl_egrpo.learners.loop import COLLECTORS
from torchrl_egrpo.runs.device import resolve_device


def num_prior(online: DictConfig, algo: DictConfig) -> int:
    """Prior rows per batch (ExPLORe's share of the batch, ``algo.prior_ratio``; 0 for the others)."""
    return round(int(online.batch_size) * float(algo.get("prior_ratio", 0.0)))


def check_algo(a: DictConfig, online: DictConfig) -> None:
    """``algo``: a registered algorithm, the run's record of its spec unchanged, its share of prior rows, and
    the spec's own checks."""
    spec = algorithm_of(a)
    for key, value in spec.record.items():
        if key in a and a[key] != value:
            raise ValueError(
                f"algo.{key} is fixed by the registered algorithm {spec.name!r} ({value!r}), not a setting; "
                f"got {a[key]!r}: choose another algo instead"
            )
    ratio = float(a.get("prior_ratio", 0.0))
    if not 0 <= ratio < 1 or (ratio > 0) != (spec.prior == "transitions"):
        raise ValueError(
            f"algo.prior_ratio must be in (0, 1) for an algorithm with prior transitions and 0 otherwise, got {ratio}"
        )
    n_prior = num_prior(online, a)
    if spec.prior == "transitions" and not 1 <= n_prior < int(online.batch_size):
        raise ValueError(
            f"algo.prior_ratio {a.prior_ratio} leaves {n_prior} prior and "
            f"{int(online.batch_size) - n_prior} online rows per batch; both must be >= 1"
        )
    spec.check(a, online)


def check_online(o: DictConfig) -> None:
    for key in ("env_steps", "warmup_frames", "update_after"):
        if int(o[key]) < 0:
            raise ValueError(f"online.{key} must be >= 0, got {o[key]}")
    for key in ("num_envs", "frames_per_batch", "batch_size", "eval_every", "eval_episodes", "checkpoint_every"):
        if int(o[key]) < 1:
            raise ValueError(f"online.{key} must be >= 1, got {o[key]}")
    for key in ("max_episode_steps", "eval_max_episode_steps"):
        if o.get(key) is not None and int(o[key]) < 1:
            raise ValueError(f"online.{key} must be >= 1 or null (the env's own limit), got {o[key]}")
    if int(o.frames_per_batch) % int(o.num_envs):
        raise ValueError(
            f"online.frames_per_batch ({o.frames_per_batch}) must be a multiple of num_envs ({o.num_envs})"
        )
    if not float(o.utd) > 0:
        raise ValueError(f"online.utd must be > 0, got {o.utd}")
    stop = o.get("stop_success")
    if stop is not None and not 0 < float(stop) <= 1:
        raise ValueError(f"online.stop_success must be in (0, 1] or null (train to online.env_steps), got {stop}")
    if int(o.get("stop_patience", 1)) < 1:
        raise ValueError(f"online.stop_patience must be >= 1, got {o.stop_patience}")
    if o.get("collector", "sync") not in COLLECTORS:
        raise ValueError(f"online.collector must be one of {', '.join(COLLECTORS)}, got {o.collector!r}")
    workers = int(o.get("collector_workers", 1))
    if workers < 1:
        raise ValueError(f"online.collector_workers must be >= 1, got {o.collector_workers}")
    if workers > 1 and o.collector != "multisync":
        # async: the workers' batches arrive interleaved, and the buffer's per-env streams (or the
        # episode writer's per-env episodes) cannot tell worker 0's env i from worker 1's
        raise ValueError(f"online.collector_workers > 1 needs online.collector=multisync, got {o.collector!r}")
    if int(o.frames_per_batch) % (workers * int(o.num_envs)):
        raise ValueError(
            f"online.frames_per_batch ({o.frames_per_batch}) must be a multiple of collector_workers x num_envs "
            f"({workers} x {o.num_envs}): each worker collects an equal share"
        )
    if o.get("evaluation", "inline") not in ("inline", "worker"):
        raise ValueError(f"online.evaluation must be inline or worker, got {o.evaluation!r}")
    if o.get("write") not in (None, "steps", "episodes"):
        raise ValueError(f"online.write must be steps or episodes, got {o.write!r}")
    if o.get("write") == "steps" and int(o.buffer_size) < int(o.frames_per_batch):
        raise ValueError(f"online.buffer_size ({o.buffer_size}) must hold at least one batch ({o.frames_per_batch})")


def check_offline_rl(cfg: DictConfig) -> None:
    """The offline phase of an algorithm with prior ``actions``: its budget, cadence and the online mix."""
    o = cfg.offline_rl
    for key in ("batch_size", "log_every", "checkpoint_every"):
        if int(o[key]) < 1:
            raise ValueError(f"offline_rl.{key} must be >= 1, got {o[key]}")
    if int(o.get("eval_every", 0)) < 0:
        raise ValueError(f"offline_rl.eval_every must be >= 0 (0: no evaluation), got {o.eval_every}")
    if int(o.updates) < 0:
        raise ValueError(f"offline_rl.updates must be >= 0, got {o.updates}")
    if not 0 <= float(o.action_eps) < 1:
        raise ValueError(f"offline_rl.action_eps must be in [0, 1), got {o.action_eps}")
    share = cfg.algo.get("offline_ratio")
    if share != "proportional" and not (isinstance(share, int | float) and 0 <= float(share) < 1):
        raise ValueError(f"algo.offline_ratio must be 'proportional' or in [0, 1), got {share!r}")


def check_config(cfg: DictConfig) -> None:
    """egrpo-train's config, checked before anything is built or trained."""
    check_algo(cfg.algo, cfg.online)
    if "__" in str(cfg.get("tag", "")):
        raise ValueError(f"tag must not contain '__' (it separates the run directory's fields), got {cfg.tag!r}")
    if not 0 <= float(cfg.hindsight.her_ratio) <= 1:
        raise ValueError(f"hindsight.her_ratio must be in [0, 1], got {cfg.hindsight.her_ratio}")
    if cfg.benchmark.name not in BENCHMARK_FAMILIES:
        raise ValueError(
            f"egrpo-train has no online env for benchmark {cfg.benchmark.name!r}; it knows {sorted(BENCHMARK_FAMILIES)}"
        )
    tasks = cfg.benchmark.get("eval_tasks")
    if tasks is not None and not (str(tasks).isdigit() and int(tasks) >= 1):
        raise ValueError(f"benchmark.eval_tasks must be a number of evaluation tasks >= 1, got {tasks!r}")
    check_online(cfg.online)
    if algorithm_of(cfg.algo).prior == "actions":
        check_offline_rl(cfg)
    resolve_device(cfg.get("device", "cpu"))  # cpu, cuda(:N) or auto, and one torch can use
    if int(cfg.subgoal.interval) < 1:  # before the offline stage runs (SubgoalTransform checks it too)
        raise ValueError(f"subgoal_interval must be >= 1, got {cfg.subgoal.interval}")


__all__ = ["check_algo", "check_config", "check_offline_rl", "check_online", "num_prior"]
