"""The offline-to-online baselines' offline phase (``algo.prior=actions``): IQL, AWAC, CQL, Cal-QL and PEX.

These methods see what EGR-PO does not, the dataset's actions. Each trains its own loss first on
the dataset's transitions (:func:`pretrain_offline_rl`: goals from the value's mixture, rewards
recomputed for them, :meth:`~torchrl_egrpo.data.goal_sampling.GoalConditionedDataset.sample_transitions`),
then goes on online with the same loss, networks and optimiser, on batches that mix hindsight replay
with the dataset (:func:`offline_rl_sampler`). The phase lives in ``offline_rl_dir``: checkpointed and
resumed, and shared by the online seeds when ``pretrain_seed`` is set.
"""

from __future__ import annotations

import json
import time
from collections.abc import Callable
from pathlib import Path
from typing import Any

import torch
from filelock import FileLock
from omegaconf import DictConfig, OmegaConf
from tensordict import TensorDictBase
from tqdm.auto import tqdm

from torchrl_egrpo.data.goal_sampling import GoalConditionedDataset
from torchrl_egrpo.runs.checkpoint import CHECKPOINT, atomic_save
from torchrl_egrpo.runs.device import rng_state, set_rng_state, to_device
from torchrl_egrpo.runs.identity import check_same_offline_rl_run
from torchrl_egrpo.runs.logger import make_logger
from torchrl_egrpo.runs.metrics import RunningMeans, plot_curves, write_metrics
from torchrl_egrpo.runs.provenance import run_provenance

from .stages import load_dataset, offline_config

SUMMARY = "offline_rl.json"
EVALUATIONS = "offline_eval.csv"  # the acting policy's success on the evaluation tasks during the phase
HINDSIGHT_OFFSET = "hindsight_offset"  # the replay rows' relabelling offsets (Cal-QL's bound online)


def check_offline_rl(cfg: DictConfig) -> None:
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


def transition_data(cfg: DictConfig, seed: int) -> GoalConditionedDataset:
    """The benchmark's dataset with its actions as goal-conditioned transition batches: the value's goal
    mixture (``offline_rl.mixture``), geometric goals at Q's discount, draws from ``seed``."""
    td, _ = load_dataset(offline_config(cfg), with_actions=True)
    return GoalConditionedDataset(
        td,
        gamma=float(cfg.low_level.gamma),
        value_mixture=tuple(cfg.offline_rl.mixture),
        success_threshold=float(cfg.benchmark.goal_threshold),
        generator=torch.Generator().manual_seed(seed),
    )


def sample_offline(data: GoalConditionedDataset, n: int, cfg: DictConfig) -> TensorDictBase:
    return data.sample_transitions(n, goal_key="subgoal", action_eps=float(cfg.offline_rl.action_eps))


def pretrain_offline_rl(cfg: DictConfig, learner, data: GoalConditionedDataset,
                        evaluation: Callable[[], Any] | None = None) -> dict:  # fmt: skip
    """Train ``learner`` for ``offline_rl.updates`` on the dataset in ``offline_rl_dir`` (continuing its
    checkpoint, or loading it when complete: parallel jobs wait for the one training it), then load it.

    ``evaluation`` (with ``offline_rl.eval_every`` > 0): builds the evaluation of the acting policy on the
    benchmark's evaluation tasks (``start(actor)`` gives its metrics: ``success_rate``, ``progress``,
    ``episode_steps``; ``close()``, as egrpo-train's in-process ``Evaluation``). It runs
    before the first update, every ``eval_every`` updates and after the last: the offline-only success the
    online phase starts from, and whether the budget reached its plateau.

    Writes the phase's checkpoint (learner, optimiser, the batches' generator, torch's RNG, the evaluations so
    far), ``logs/`` (its loss terms), ``offline_eval.csv`` at each evaluation, and ``offline_rl.json`` with
    ``offline_rl_curves.png`` (and ``offline_success.png`` when evaluated) when done. The evaluations leave
    torch's RNG as they found it: a phase trains the same with or without them.
    """
    ocfg = offline_config(cfg)  # seed = pretrain_seed: seeds share one phase
    # updates of the loss's own before the RL ones (SPOT's density model) come on top of offline_rl.updates
    run_dir = Path(ocfg.offline_rl_dir)
    total = int(cfg.offline_rl.updates) + int(getattr(learner.loss, "density_updates", 0))
    config = OmegaConf.to_container(ocfg, resolve=True)
    run_dir.mkdir(parents=True, exist_ok=True)
    with FileLock(str(run_dir) + ".lock"):
        ckpt, step, evaluated = run_dir / CHECKPOINT, 0, []
        if ckpt.exists() and cfg.resume:
            state = torch.load(ckpt, map_location="cpu", weights_only=False)
            check_same_offline_rl_run(run_dir, state["config"], config)
            learner.load_state_dict(state["learner"])
            data.generator.set_state(state["generator"])
            set_rng_state(state["rng"], learner.device)  # the policy's draws: a resumed phase ends as an unbroken one
            step, evaluated = int(state["step"]), list(state.get("evaluations", []))
        if step >= total:
            return finished_phase_summary(cfg, run_dir, step, evaluated)
        print(f"Offline phase {run_dir}: {step}/{total} updates on the dataset's transitions.")
        logger = make_logger(cfg.logger, run_dir, config=config)
        log_every, ckpt_every = int(cfg.offline_rl.log_every), int(cfg.offline_rl.checkpoint_every)
        eval_every = int(cfg.offline_rl.get("eval_every", 0)) if evaluation is not None else 0
        evaluate = evaluation() if eval_every > 0 else None
        rows, means, t0, step0, eval_time = [], RunningMeans(prefix=""), time.perf_counter(), step, [0.0]

        def save():
            atomic_save({"learner": learner.state_dict(), "generator": data.generator.get_state(), "step": step,
                         "rng": rng_state(learner.device), "config": config, "evaluations": evaluated}, ckpt)  # fmt: skip

        def run_evaluation():
            t, rng = time.perf_counter(), rng_state(learner.device)
            m = evaluate.start(learner.actor)[0]
            set_rng_state(rng, learner.device)
            evaluated.append({"updates": step, "success_rate": m["success_rate"], "progress": m["progress"],
                              "eval_episode_steps": m["episode_steps"], "eval_seconds": time.perf_counter() - t})  # fmt: skip
            logger.log_scalar("offline/success_rate", m["success_rate"], step=step)
            write_metrics(run_dir / EVALUATIONS, evaluated)
            eval_time[0] += evaluated[-1]["eval_seconds"]
            bar.set_postfix(success=f"{m['success_rate']:.2f}")

        with tqdm(total=total, initial=step, desc=f"offline {cfg.algo.name}", unit="upd",
                  disable=not cfg.progress) as bar:  # fmt: skip
            if evaluate is not None and not evaluated:
                run_evaluation()  # the policy before any update
            while step < total:
                batch = to_device(sample_offline(data, int(cfg.offline_rl.batch_size), cfg), learner.device)
                means.add(learner.update(batch))
                step += 1
                bar.update(1)
                if evaluate is not None and (step % eval_every == 0 or step == total):
                    run_evaluation()
                if step % log_every == 0 or step == total:
                    row = {"updates": step, **means.pop()}
                    row["updates_per_s"] = (step - step0) / max(time.perf_counter() - t0 - eval_time[0], 1e-9)
                    rows.append(row)
                    for key, value in row.items():
                        if key != "updates":
                            logger.log_scalar(f"offline/{key}", value, step=step)
                if step % ckpt_every == 0:
                    save()
        save()
        if evaluate is not None:
            evaluate.close()
        return write_phase_summary(cfg, run_dir, step, time.perf_counter() - t0, rows, evaluated)


def finished_phase_summary(cfg: DictConfig, run_dir: Path, step: int, evaluated: list[dict]) -> dict:
    """A finished phase's ``offline_rl.json``; one that stopped before writing it gets it from its checkpoint's
    evaluations (the loss rows are in its ``logs/``)."""
    if (run_dir / SUMMARY).exists():
        return json.loads((run_dir / SUMMARY).read_text())
    return write_phase_summary(cfg, run_dir, step, None, [], evaluated)


def write_phase_summary(cfg: DictConfig, run_dir: Path, step: int, seconds: float | None, rows: list[dict],
                        evaluated: list[dict]) -> dict:  # fmt: skip
    """``offline_rl.json`` (the last loss row, the evaluations) and the phase's curves, when it is done."""
    summary = {"updates": step, "run_dir": str(run_dir), "wall_time_s": seconds, "final": rows[-1] if rows else {},
               "provenance": run_provenance()}  # fmt: skip
    if evaluated:
        summary["offline_success_rate"] = evaluated[-1]["success_rate"]
        summary["best_offline_success_rate"] = max(r["success_rate"] for r in evaluated)
        summary["evaluations"] = evaluated
    (run_dir / SUMMARY).write_text(json.dumps(summary, indent=2))
    losses = [(k, k) for k in dict.fromkeys(k for r in rows for k in r) if k.startswith("loss_")]  # SPOT: VAE first
    title = f"{cfg.benchmark.name} {cfg.algo.name}: offline phase"
    if rows and losses:
        plot_curves(rows, run_dir / "offline_rl_curves.png", losses, x="updates", title=title)
    if evaluated:
        plot_curves(evaluated, run_dir / "offline_success.png", [("success_rate", "success rate")], x="updates",
                    title=title, ylim=(-0.03, 1.03))  # fmt: skip
    return summary


def offline_rl_sampler(buffer, data: GoalConditionedDataset, cfg: DictConfig, generator: torch.Generator,
                       lower_bound_key: str | None = None):  # fmt: skip
    """``sample()``: an online batch of ``online.batch_size`` rows, hindsight replay mixed with dataset rows.

    ``algo.offline_ratio``: the dataset's share of each batch, or ``proportional``: each row drawn from the
    union of the dataset and the replay buffer, as the references' one buffer holding both (CORL's
    fine-tuning scripts). At least one row is online. The rows keep the keys both sources have.

    ``lower_bound_key`` (Cal-QL's return bound; the buffer must write ``HINDSIGHT_OFFSET``): a replay row
    whose goal was relabelled to the one its episode reached Δ steps later gets that path's return,
    -(1 - gamma^Δ) / (1 - gamma), as the dataset rows do (0 where this step reaches it). A row that keeps
    its episode's goal gets 0 where it reaches it and -1 / (1 - gamma) elsewhere: valid, but loose.
    """
    batch, share, gamma = int(cfg.online.batch_size), cfg.algo.offline_ratio, float(cfg.low_level.gamma)
    never = -1.0 / (1.0 - gamma)

    def sample() -> TensorDictBase:
        p = len(data) / (len(data) + len(buffer)) if share == "proportional" else float(share)
        n_off = int(torch.binomial(torch.tensor(float(batch)), torch.tensor(p), generator=generator))
        n_off = min(n_off, batch - 1)
        online = buffer.sample(batch - n_off)
        if lower_bound_key is not None:
            reached, offset = online.get(("next", "terminated")), online.get(HINDSIGHT_OFFSET).unsqueeze(-1)
            dtype = online.get(("next", "reward")).dtype
            path = -(1.0 - gamma ** offset.clamp_min(0).to(dtype)) / (1.0 - gamma)  # reached Δ steps on
            online.set(lower_bound_key, torch.where(reached, 0.0, torch.where(offset >= 0, path, never)).to(dtype))
        if n_off == 0:
            return online
        offline = sample_offline(data, n_off, cfg)
        keys = set(online.keys(True, True)) & set(offline.keys(True, True))
        return torch.cat([online.select(*keys), offline.select(*keys)])

    return sample


__all__ = ["HINDSIGHT_OFFSET", "check_offline_rl", "offline_rl_sampler", "pretrain_offline_rl", "transition_data"]
