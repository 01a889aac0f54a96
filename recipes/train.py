"""egrpo-train: EGR-PO's online stage on a benchmark, after its offline stage; and the baselines.

    egrpo-train benchmark=pointmaze_umaze algo=egrpo preset=cpu seed=0
    egrpo-train benchmark=pointmaze_medium algo=sac_her preset=cpu seed=1

``algo`` picks the method (``conf/algo/*.yaml``; the registered ones are ``torchrl_egrpo.algorithms.algorithm_names()``):
``egrpo``, its ablations and the baselines. All share the env, collector, hindsight buffer, low-level networks,
budget and evaluation below; the algorithm's registered spec
(:mod:`torchrl_egrpo.algorithms`) says which prior data it uses (none, the
offline stage on observations, the dataset's transitions with actions, or an
offline phase on them), what the low-level policy is conditioned on (pi_h's
subgoal or the final goal), whether the guiding critic is on, and builds its
learner; its yaml holds its settings and hindsight settings.

For EGR-PO:

1. Offline stage: loads ``run_dir`` (egrpo-pretrain's run for the same
   benchmark, dataset, preset and seed); trains it first when it is missing
   or has fewer than ``pretrain.updates`` updates.
2. Online stage: a batched env with pi_h's subgoals (SubgoalTransform) and
   the exploration reward (ExplorationRewardTransform), a TorchRL Collector,
   hindsight replay on the subgoal task, GuidedSACLoss updates at UTD 1 after
   a random warm-up, and evaluation of the hierarchical policy on the
   benchmark's evaluation tasks every ``online.eval_every`` env steps.

The factories are in :mod:`egrpo_recipes.environment`, ``.learner``, ``.replay``
and ``.prior_data`` (online) and :mod:`egrpo_recipes.stages` (dataset, offline stage); the loop is
:class:`~torchrl_egrpo.learners.loop.OnlineLoop`, which ``egrpo-ant-controller``
runs too; :class:`TrainLoop` is what this app adds to it.

Writes to ``train_dir``: ``metrics.csv`` (one row per evaluation),
``summary.json`` (final success rate, env steps, wall time, config),
``learning_curve.png``, TorchRL logger output under ``logs/``, and
``checkpoint.pt`` (learner, optimiser, replay buffer, counters, RNG states)
and ``visits.npz`` (every step's achieved goal, for the exploration analyses)
every ``online.checkpoint_every`` env steps. Run again with the same
arguments, it resumes from the last checkpoint: same step count, metrics
appended, buffer restored; the envs start fresh episodes (an env's MuJoCo
state is not checkpointed, so the unfinished episodes are stored as truncated).
"""

from __future__ import annotations

import json
import time
import traceback
from functools import partial
from pathlib import Path

import hydra
import torch
from omegaconf import DictConfig, OmegaConf
from tensordict import TensorDict, TensorDictBase

from torchrl_egrpo.algorithms import algorithm_of
from torchrl_egrpo.envs import find_subgoal_transform
from torchrl_egrpo.evaluation import euclidean
from torchrl_egrpo.learners.loop import OnlineLoop
from torchrl_egrpo.runs.checkpoint import CHECKPOINT, atomic_save, load_checkpoint
from torchrl_egrpo.runs.device import resolve_device, rng_state, set_rng_state
from torchrl_egrpo.runs.identity import check_same_online_run, complete_summary
from torchrl_egrpo.runs.logger import make_logger
from torchrl_egrpo.runs.metrics import METRICS, plot_curves, read_metrics, write_metrics
from torchrl_egrpo.runs.provenance import run_provenance
from torchrl_egrpo.runs.visits import VISITS, VisitLog

from .checks import check_config, num_prior
from .environment import Evaluation, episode_steps, final_evaluation, make_env, make_evaluation
from .learner import make_learner
from .prior_data import load_prior, offline_rl_phase, stage_if_used, transition_data
from .replay import HINDSIGHT_OFFSET, batch_sampler, make_buffer, make_writer, offline_rl_sampler
from .saved_runs import load_run  # noqa: F401  (notebooks: from egrpo_recipes.train import load_run)
from .stages import offline_config


class TrainLoop(OnlineLoop):
    """egrpo-train's part of the online loop: hindsight episodes in, success-rate rows out.

    Rows: the success rate, progress and episode length of the hierarchical policy on
    the evaluation tasks, the training episodes' success since the last row, the
    guiding coefficient c, wall time and the update metrics' means.
    """

    def __init__(self, cfg: DictConfig, *, learner, buffer, sample, evaluation: Evaluation, subgoal_transform, rngs,
                 logger, config: dict, train_dir: Path):
        o = cfg.online
        super().__init__(
            learner, total=int(o.env_steps), frames_per_batch=int(o.frames_per_batch), utd=float(o.utd),
            batch_size=int(o.batch_size), eval_every=int(o.eval_every), checkpoint_every=int(o.checkpoint_every),
            metrics_path=train_dir / METRICS, progress=bool(cfg.progress), desc="train", collector=str(o.collector),
            workers=int(o.collector_workers), backend=str(o.collector_backend), device=learner.device,
            stop_success=o.get("stop_success"), stop_patience=int(o.get("stop_patience", 1)),
        )
        self.buffer, self.writer, self._sample = buffer, make_writer(buffer), sample
        self.evaluation, self.subgoal_transform = evaluation, subgoal_transform
        self.pending = []  # evaluations running in the worker: their rows so far and weights
        self.rngs, self.logger, self.config, self.ckpt_path = rngs, logger, config, train_dir / CHECKPOINT
        self.step_means = dict(algorithm_of(cfg.algo).step_means)  # the algorithm's per-step quantities
        self.episodes = {"n": 0, "success": 0}
        self.visits = VisitLog()  # every step's achieved goal: the exploration analyses' input

    def store(self, data: TensorDictBase) -> None:
        self.visits.add(data)
        for key, metric in self.step_means.items():  # e.g. PEX: how often its step took the online policy's action
            if key in data.keys():
                self.batch_means.add({metric: float(data.get(key).float().mean())})
        done = data.get(("next", "done")).squeeze(-1)
        self.episodes["n"] += int(done.sum())
        self.episodes["success"] += int((done & data.get(("next", "success")).squeeze(-1)).sum())
        self.writer.extend(data)

    def sample(self) -> TensorDictBase:
        return self._sample()

    def evaluate(self) -> dict | None:
        row = {
            "env_steps": self.env_steps,
            "updates": self.learner.updates,
            "train_success_rate": self.episodes["success"] / max(self.episodes["n"], 1),
            "guide_coef": self.learner.guide_coef,
            "wall_time": self.wall_time(),
            **self.loop_metrics(),
            **self.means.pop(),
        }
        self.episodes.update(n=0, success=0)
        return self.start_evaluation(row)

    def start_evaluation(self, row: dict, weights: TensorDictBase | None = None) -> dict | None:
        """The completed ``row`` of an evaluation of ``weights`` (None: the actor's own) now, or None while
        the worker evaluates a copy of them (kept in ``pending`` until its result comes)."""
        result = self.evaluation.start(self.learner.actor, weights)
        if result is not None:
            return self.complete_row(row, *result)
        snapshot = weights if weights is not None else TensorDict.from_module(self.learner.actor).data.clone()
        self.pending.append({"row": row, "weights": snapshot})
        return None

    def finished_rows(self, wait: bool = False) -> list[dict]:
        return [self.complete_row(self.pending.pop(0)["row"], *done) for done in self.evaluation.finished(wait)]

    def pending_evaluations(self) -> int:
        return len(self.pending)

    def complete_row(self, row: dict, m: dict, seconds: float) -> dict:
        """The row of an evaluation: its metrics after the step counts, the training metrics after them."""
        first = {k: row.pop(k) for k in ("env_steps", "updates")}
        row = {
            **first,
            "success_rate": m["success_rate"],
            "progress": m["progress"],
            "eval_episode_steps": m["episode_steps"],
            **{k: row.pop(k) for k in ("train_success_rate", "guide_coef", "wall_time")},
            "eval_seconds": seconds,
            **{f"eval_{metric}": m[key] for key, metric in self.step_means.items() if key in m},
            **row,
        }
        for key, value in row.items():
            if key != "env_steps":
                self.logger.log_scalar(key if "/" in key else f"eval/{key}", value, step=int(row["env_steps"]))
        if self.t_loop is not None and self.subgoal_transform is not None:  # pi_h's share of this process's time
            row["subgoal_time_share"] = self.subgoal_transform.query_seconds / (time.perf_counter() - self.t_loop)
        return row

    def postfix(self, row: dict) -> dict:
        return {"success": f"{row['success_rate']:.2f}"}

    def collection_started(self) -> None:
        if self.subgoal_transform is not None:  # pi_h's time from here on (the collector's first reset came before)
            self.subgoal_transform.query_seconds = 0.0

    def checkpoint(self) -> None:
        state = {
            "learner": self.learner.state_dict(),
            "buffer": self.buffer.state_dict(),
            "writer": self.writer.state_dict(),
            "env_steps": self.env_steps,
            "wall_time": self.wall_time(),
            "rng": {**rng_state(self.device), **{name: gen.get_state() for name, gen in self.rngs.items()}},
            "config": self.config,
            "pending_evaluations": self.pending,  # evaluations still running in the worker: rows and weights
        }
        atomic_save(state, self.ckpt_path)
        self.visits.save(self.ckpt_path.with_name(VISITS))
        write_metrics(self.metrics_path, self.rows)

    def close(self) -> None:  # the evaluation env, or the evaluation worker
        self.evaluation.close()

    def resume(self, state: dict) -> None:
        """Continue from a checkpoint: learner, buffer, episode writer, RNG streams, counters and rows."""
        self.learner.load_state_dict(state["learner"])
        self.buffer.load_state_dict(state["buffer"])
        self.writer.load_state_dict(state["writer"])
        self.writer.flush()  # the envs restart: unfinished episodes end here (truncated)
        set_rng_state(state["rng"], self.device)
        for name, gen in self.rngs.items():
            if name in state["rng"]:  # a checkpoint may lack a stream its run did not use (e.g. "prior")
                gen.set_state(state["rng"][name])
        self.env_steps, self.wall_before = int(state["env_steps"]), float(state["wall_time"])
        self.rows = read_metrics(self.metrics_path, self.env_steps)
        self.visits = VisitLog.load(self.ckpt_path.with_name(VISITS), self.env_steps)
        done = {float(row["env_steps"]) for row in self.rows}  # a pending one may have finished after the checkpoint
        for item in state.get("pending_evaluations", []):  # unfinished at the checkpoint: evaluated again
            if float(item["row"]["env_steps"]) not in done:
                self.rows += [row for row in [self.start_evaluation(item["row"], item["weights"])] if row is not None]


def run(cfg: DictConfig) -> dict:
    check_config(cfg)
    train_dir = Path(cfg.train_dir)
    train_dir.mkdir(parents=True, exist_ok=True)
    config = OmegaConf.to_container(cfg, resolve=True)
    seed = int(cfg.seed)
    done = complete_summary(train_dir, config)
    if done is not None:
        print(f"{train_dir} is complete ({done['env_steps']} env steps, final success "
              f"{done['final_success_rate']:.2f}): skipped.")
        return done

    spec = algorithm_of(cfg.algo)
    stage, layout = stage_if_used(cfg)
    torch.manual_seed(seed)
    make_train_env = partial(
        make_env, cfg.benchmark, spec, cfg.subgoal, stage, num_envs=int(cfg.online.num_envs), seed=seed,
        max_episode_steps=episode_steps(cfg.online, cfg.benchmark.name), exploration_reward=True,
    )
    env = make_train_env()  # the specs; with collector=sync, the collector's env too
    prior_gen = torch.Generator().manual_seed(seed + 5)
    prior = load_prior(cfg, prior_gen) if spec.prior == "transitions" else None
    # the offline-to-online baselines' transitions; the offline phase draws from the (shared) phase's seed
    offline = transition_data(cfg, int(offline_config(cfg).seed) + 7) if spec.prior == "actions" else None
    learner = make_learner(cfg.algo, cfg.low_level, cfg.benchmark, stage, env, layout, prior,
                           device=resolve_device(cfg.device), offline=offline)
    n_prior = num_prior(cfg.online, cfg.algo)
    buffer_gen = torch.Generator().manual_seed(seed + 3)
    # Cal-QL's bound on Q, from the replay rows' hindsight offsets
    bound_key = getattr(getattr(learner, "loss", None), "lower_bound_key", None)
    buffer = make_buffer(cfg.online, cfg.hindsight, threshold=cfg.benchmark.goal_threshold,
                         num_prior=None if offline is not None else n_prior, generator=buffer_gen,
                         offset_key=HINDSIGHT_OFFSET if bound_key else None)
    rngs = {"buffer": buffer_gen, "prior": prior_gen}
    if stage is not None:
        rngs["policy"] = stage.policy.generator
    guide_goal = cfg.algo.guide_goal if spec.guidance else "behavior"
    ckpt_path = train_dir / CHECKPOINT
    state = None
    if cfg.resume and ckpt_path.exists():
        state = load_checkpoint(ckpt_path)
        check_same_online_run(train_dir, state.get("config", {}), config)
        if offline is not None:  # the learner first: what acts may depend on it (PEX's policy set)
            learner.load_state_dict(state["learner"])
    # progress towards the goal in the maze's own (shortest-path) distance, Euclidean without a maze
    distance = layout.geodesic_distance if layout is not None else euclidean
    if offline is not None:
        if state is None:  # a fresh online run starts from the trained offline phase
            offline_rl_phase(cfg).train(learner, offline, partial(offline_evaluation, cfg, learner, distance))
            # PEX: the trained policy frozen, a new one beside it; SPOT: its penalty cooled over the online updates
            learner.start_online(int(float(cfg.online.utd) * int(cfg.online.env_steps)))
        offline.generator.manual_seed(seed + 7)  # the online batches' dataset rows: the run's own stream
        rngs["offline"] = offline.generator
        sample = offline_rl_sampler(buffer, offline, cfg, prior_gen, bound_key)
    else:
        sample = batch_sampler(buffer, prior, n_prior, prior_gen, guide_goal)
    write_run_config(cfg, config, train_dir)
    sync = cfg.online.collector == "sync"  # else the collector's workers build their own envs
    loop = TrainLoop(
        cfg, learner=learner, buffer=buffer, sample=sample,
        evaluation=make_evaluation(cfg, stage, seed=seed + 10_000, distance=distance, actor=learner.actor),
        subgoal_transform=find_subgoal_transform(env) if sync else None, rngs=rngs,
        logger=make_logger(cfg.logger, train_dir, config=config), config=config, train_dir=train_dir,
    )
    if state is not None:
        loop.resume(state)
        print(f"Resuming {train_dir} at {loop.env_steps} env steps ({len(buffer)} transitions in the buffer).")
    if not sync:
        env.close(raise_if_closed=False)
    warmup = int(cfg.online.warmup_frames)
    loop.run(env if sync else make_train_env, learner.actor, random_frames=max(0, warmup - loop.env_steps),
             updates_from=max(warmup, int(cfg.online.update_after)))
    env.close(raise_if_closed=False)
    loop.close()
    final = final_evaluation(cfg, stage, learner, distance, seed)
    return write_summary(cfg, loop, stage is not None, train_dir, final)


def write_run_config(cfg: DictConfig, config: dict, train_dir: Path) -> None:
    """``config.yaml``: the resolved config with absolute directories (so that load_run works from any working
    directory, e.g. a notebook's) and the commit and packages this invocation runs on."""
    saved = {
        **config,
        "run_dir": str(Path(offline_config(cfg).run_dir).resolve()),
        "train_dir": str(train_dir.resolve()),
        "provenance": run_provenance(),
    }
    (train_dir / "config.yaml").write_text(OmegaConf.to_yaml(OmegaConf.create(saved)))


def offline_evaluation(cfg: DictConfig, learner, distance) -> Evaluation:
    """The offline phase's evaluation of the acting policy: in process, from the phase's seed (seeds that
    share the phase share its evaluations)."""
    seed = int(offline_config(cfg).seed) + 10_000
    return make_evaluation(cfg, None, seed=seed, distance=distance, actor=learner.actor, inline=True)


def write_summary(cfg: DictConfig, loop: TrainLoop, has_stage: bool, train_dir: Path, final_eval: dict) -> dict:
    """summary.json and learning_curve.png of a run that reached its budget (or ``online.stop_success``);
    ``final_eval``: its final policy on ``online.final_eval_episodes`` episodes."""
    rows, final = loop.rows, loop.rows[-1]
    wall = loop.wall_time()
    summary = {
        "benchmark": cfg.benchmark.name,
        "algo": cfg.algo.name,
        "seed": int(cfg.seed),
        "final_success_rate": float(final["success_rate"]),
        "best_success_rate": max(float(r["success_rate"]) for r in rows),
        "final_progress": float(final.get("progress", float("nan"))),
        "final_eval": final_eval,
        "env_steps": loop.env_steps, "converged_at": loop.converged_at,  # converged_at: stopped by online.stop_success
        "steps_to_0.9": next((int(float(r["env_steps"])) for r in rows if float(r["success_rate"]) >= 0.9), None),
        "updates": loop.learner.updates,
        "wall_time_s": wall,
        "pretrain_dir": str(offline_config(cfg).run_dir) if has_stage else None,
        "provenance": run_provenance(),  # the commit of the invocation that finished the run
        "config": loop.config,
    }
    (train_dir / "summary.json").write_text(json.dumps(summary, indent=2))
    title = f"{cfg.benchmark.name} {cfg.algo.name} seed {cfg.seed}"
    plot_curves(rows, train_dir / "learning_curve.png", [("success_rate", "success rate")], title=title,
                ylim=(-0.03, 1.03))
    stop = "" if loop.converged_at is None else f" (stopped: online.stop_success={cfg.online.stop_success} reached)"
    print(
        f"{cfg.benchmark.name} {cfg.algo.name}: final success rate {final_eval['success_rate']:.2f} over "
        f"{final_eval['episodes']} episodes after {loop.env_steps} env steps{stop} ({wall / 60:.1f} min; the last "
        f"of the curve's evaluations: {summary['final_success_rate']:.2f}); curve: {train_dir / 'learning_curve.png'}"
    )
    return summary


@hydra.main(version_base="1.3", config_path="conf", config_name="train")
def main(cfg: DictConfig) -> None:
    try:
        run(cfg)
    except Exception:
        # Hydra's multirun reports a job's exception only after the whole sweep: print it now
        traceback.print_exc()
        raise


if __name__ == "__main__":
    main()
