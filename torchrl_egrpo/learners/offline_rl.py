"""The offline phase of the offline-to-online baselines (IQL, BC, AWAC, CQL, Cal-QL, PEX, SPOT): their own loss
trained on the dataset's transitions *with their actions*, before the same learner goes on online.

EGR-PO's offline stage (:mod:`torchrl_egrpo.learners.offline`) learns from observations alone; these methods see
what it does not, the dataset's actions. :class:`OfflineRLPhase` trains a learner for a number of updates on
goal-conditioned transition batches (goals from V's mixture, rewards recomputed for them,
:meth:`~torchrl_egrpo.data.goal_sampling.GoalConditionedDataset.sample_transitions`) in its own directory:
checkpointed and resumed, shared by the online seeds that share its settings (a file lock makes parallel jobs
wait for the one training it), and evaluated on the benchmark's tasks along the way.
"""

from __future__ import annotations

import json
import time
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from filelock import FileLock
from tensordict import TensorDictBase
from tqdm.auto import tqdm

from torchrl_egrpo.data.goal_sampling import GoalConditionedDataset
from torchrl_egrpo.runs.checkpoint import CHECKPOINT, atomic_save, load_checkpoint
from torchrl_egrpo.runs.device import rng_state, set_rng_state, to_device
from torchrl_egrpo.runs.logger import make_logger
from torchrl_egrpo.runs.metrics import RunningMeans, plot_curves, write_metrics
from torchrl_egrpo.runs.provenance import run_provenance

SUMMARY = "offline_rl.json"
EVALUATIONS = "offline_eval.csv"  # the acting policy's success on the evaluation tasks during the phase


def sample_offline(data: GoalConditionedDataset, n: int, action_eps: float) -> TensorDictBase:
    """``n`` transition rows of the dataset, the goal under ``subgoal`` (what the low-level networks read), the
    actions clamped ``action_eps`` inside (-1, 1) (a tanh policy's support)."""
    return data.sample_transitions(n, goal_key="subgoal", action_eps=action_eps)


@dataclass
class OfflineRLPhase:
    """Where and how long an offline phase trains.

    Args:
        run_dir: the phase's directory (checkpoint, ``logs/``, ``offline_eval.csv``, ``offline_rl.json``).
        updates: the RL updates; a loss's own updates before them (SPOT's density model, its
            ``density_updates``) come on top.
        batch_size, action_eps: the transition batches (:func:`sample_offline`).
        log_every, checkpoint_every: updates between logged rows and between checkpoints.
        eval_every: updates between evaluations of the acting policy (0: none).
        config: the phase's resolved config, stored with each checkpoint.
        check_same: ``check_same(stored_config)`` raises when a checkpoint was trained with other settings.
        resume: continue the checkpoint in ``run_dir`` (False: start over).
        logger: the TorchRL logger's kind (``csv``, ``tensorboard``, ``wandb``).
        progress: show a progress bar.
        title: the name in the progress bar and the figures' titles.
    """

    run_dir: Path
    updates: int
    batch_size: int
    action_eps: float
    log_every: int
    checkpoint_every: int
    eval_every: int
    config: dict
    check_same: Callable[[dict], None]
    resume: bool = True
    logger: str = "csv"
    progress: bool = True
    title: str = "offline phase"

    def train(self, learner, data: GoalConditionedDataset, evaluation: Callable[[], Any] | None = None) -> dict:
        """Train ``learner`` on ``data`` to its budget (continuing the checkpoint, or loading it when complete),
        then return the phase's summary (``offline_rl.json``).

        ``evaluation`` (with ``eval_every`` > 0): builds the evaluation of the acting policy on the benchmark's
        evaluation tasks (``start(actor)`` gives ``(metrics, seconds)``, with ``success_rate``, ``progress``,
        ``episode_steps``; ``close()``). It runs before the first update, every ``eval_every`` updates and after
        the last: the offline-only success the online phase starts from, and whether the budget reached its
        plateau. The evaluations leave torch's RNG as they found it: a phase trains the same with or without
        them.
        """
        run_dir = Path(self.run_dir)
        total = int(self.updates) + int(getattr(learner.loss, "density_updates", 0))
        run_dir.mkdir(parents=True, exist_ok=True)
        with FileLock(str(run_dir) + ".lock"):
            ckpt, step, evaluated = run_dir / CHECKPOINT, 0, []
            if ckpt.exists() and self.resume:
                state = load_checkpoint(ckpt)
                self.check_same(state["config"])
                learner.load_state_dict(state["learner"])
                data.generator.set_state(state["generator"])
                set_rng_state(state["rng"], learner.device)  # the policy's draws: a resumed phase ends as an unbroken one
                step, evaluated = int(state["step"]), list(state.get("evaluations", []))
            if step >= total:
                return self.finished_summary(step, evaluated)
            print(f"Offline phase {run_dir}: {step}/{total} updates on the dataset's transitions.")
            evaluate = evaluation() if evaluation is not None and self.eval_every > 0 else None
            done = self._loop(learner, data, evaluate, step, total, evaluated)
            if evaluate is not None:
                evaluate.close()
            return self.write_summary(*done)

    def _loop(self, learner, data, evaluate, step: int, total: int, evaluated: list[dict]) -> tuple:
        """The updates from ``step`` to ``total``: (step, seconds, loss rows, evaluations)."""
        run_dir, ckpt = Path(self.run_dir), Path(self.run_dir) / CHECKPOINT
        logger = make_logger(self.logger, run_dir, config=self.config)
        rows, means, t0, step0, eval_time = [], RunningMeans(prefix=""), time.perf_counter(), step, [0.0]

        def save():
            atomic_save({"learner": learner.state_dict(), "generator": data.generator.get_state(), "step": step,
                         "rng": rng_state(learner.device), "config": self.config, "evaluations": evaluated}, ckpt)

        def run_evaluation():
            t, rng = time.perf_counter(), rng_state(learner.device)
            m = evaluate.start(learner.actor)[0]
            set_rng_state(rng, learner.device)
            evaluated.append({"updates": step, "success_rate": m["success_rate"], "progress": m["progress"],
                              "eval_episode_steps": m["episode_steps"], "eval_seconds": time.perf_counter() - t})
            logger.log_scalar("offline/success_rate", m["success_rate"], step=step)
            write_metrics(run_dir / EVALUATIONS, evaluated)
            eval_time[0] += evaluated[-1]["eval_seconds"]
            bar.set_postfix(success=f"{m['success_rate']:.2f}")

        with tqdm(total=total, initial=step, desc=f"offline {self.title}", unit="upd", disable=not self.progress) as bar:
            if evaluate is not None and not evaluated:
                run_evaluation()  # the policy before any update
            while step < total:
                batch = to_device(sample_offline(data, int(self.batch_size), float(self.action_eps)), learner.device)
                means.add(learner.update(batch))
                step += 1
                bar.update(1)
                if evaluate is not None and (step % self.eval_every == 0 or step == total):
                    run_evaluation()
                if step % self.log_every == 0 or step == total:
                    row = {"updates": step, **means.pop()}
                    row["updates_per_s"] = (step - step0) / max(time.perf_counter() - t0 - eval_time[0], 1e-9)
                    rows.append(row)
                    for key, value in row.items():
                        if key != "updates":
                            logger.log_scalar(f"offline/{key}", value, step=step)
                if step % self.checkpoint_every == 0:
                    save()
        save()
        return step, time.perf_counter() - t0, rows, evaluated

    def finished_summary(self, step: int, evaluated: list[dict]) -> dict:
        """A finished phase's ``offline_rl.json``; one that stopped before writing it gets it from its checkpoint's
        evaluations (the loss rows are in its ``logs/``)."""
        path = Path(self.run_dir) / SUMMARY
        if path.exists():
            return json.loads(path.read_text())
        return self.write_summary(step, None, [], evaluated)

    def write_summary(self, step: int, seconds: float | None, rows: list[dict], evaluated: list[dict]) -> dict:
        """``offline_rl.json`` (the last loss row, the evaluations, what it ran on) and the phase's curves."""
        run_dir = Path(self.run_dir)
        summary = {"updates": step, "run_dir": str(run_dir), "wall_time_s": seconds, "final": rows[-1] if rows else {},
                   "provenance": run_provenance()}
        if evaluated:
            summary["offline_success_rate"] = evaluated[-1]["success_rate"]
            summary["best_offline_success_rate"] = max(r["success_rate"] for r in evaluated)
            summary["evaluations"] = evaluated
        (run_dir / SUMMARY).write_text(json.dumps(summary, indent=2))
        losses = [(k, k) for k in dict.fromkeys(k for r in rows for k in r) if k.startswith("loss_")]  # SPOT: VAE first
        title = f"{self.title}: offline phase"
        if rows and losses:
            plot_curves(rows, run_dir / "offline_rl_curves.png", losses, x="updates", title=title)
        if evaluated:
            plot_curves(evaluated, run_dir / "offline_success.png", [("success_rate", "success rate")], x="updates",
                        title=title, ylim=(-0.03, 1.03))
        return summary


__all__ = ["EVALUATIONS", "SUMMARY", "OfflineRLPhase", "sample_offline"]
