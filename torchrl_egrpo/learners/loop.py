"""The online loop every online app runs: collect, store, update at the UTD, evaluate and checkpoint on a cadence.

:class:`OnlineLoop` holds the loop's state (env steps, metrics rows, running
means of the update metrics, wall time) and runs a TorchRL
:class:`~torchrl.collectors.Collector`. What differs between apps is a few
methods an app overrides: :meth:`~OnlineLoop.store` (write a collected batch
to the replay buffer), :meth:`~OnlineLoop.sample` (draw an update batch),
:meth:`~OnlineLoop.evaluate` (one metrics row) and
:meth:`~OnlineLoop.checkpoint`. ``egrpo-train`` (every algorithm) and
``egrpo-ant-controller`` both run it.

Where collection runs is ``collector``, one of TorchRL's collectors:

- ``"sync"``: :class:`~torchrl.collectors.Collector` in this process. The
  learner waits for each batch; the policy is the learner's own, so no lag.
- ``"multisync"``: :class:`~torchrl.collectors.MultiSyncCollector`, the envs in
  ``workers`` worker processes. This process still waits for each batch, but
  collection does not share its core with the updates.
- ``"async"``: :class:`~torchrl.collectors.MultiAsyncCollector`. A worker collects the
  next batch while this process trains on the last one, so the behaviour policy
  lags the learner by about one batch of updates (measured as ``policy_lag``).

The UTD is exact in every mode: each collected batch of ``frames_per_batch``
env steps is followed by the same number of updates. Multi-process collectors
receive the learner's weights after each batch's updates. ``backend``
(``"process"`` by default) is passed to :class:`~torchrl.collectors.Collector`,
so ``"ray"``, ``"rpc"``, ``"distributed"`` or ``"submitit"`` place the same
workers on other machines with TorchRL's distributed collectors. TorchRL
gives this process the threads the workers leave (``torch.set_num_threads(threads - workers)``,
at least one).

A resumed run sets ``env_steps``, ``rows`` and ``wall_before`` from its
checkpoint before :meth:`~OnlineLoop.run`; the loop then collects only the
remaining steps, and evaluates first only when no row was written yet.
"""

from __future__ import annotations

import time
from collections.abc import Callable
from pathlib import Path

import torch
from tensordict import TensorDictBase
from tensordict.nn import TensorDictModuleBase, TensorDictSequential
from torchrl.collectors import Collector
from torchrl.envs import EnvBase
from tqdm.auto import tqdm

from torchrl_egrpo.runs.device import to_device
from torchrl_egrpo.runs.metrics import RunningMeans, write_metrics
from torchrl_egrpo.runs.processes import die_with_parent

COLLECTORS = ("sync", "multisync", "async")
POLICY_UPDATES = "policy_updates"


class UpdateCount(TensorDictModuleBase):
    """Writes the learner's update count at the last weight sync into each collected step (``policy_updates``).

    The count is a buffer, so it travels to a collector's workers with the policy's
    weights; the loop subtracts it from the learner's count to measure how many
    updates the behaviour policy lags. (TorchRL's ``PolicyVersion`` transform does
    this for its LLM stack and needs its LLM dependencies, hence this module.)
    """

    in_keys: list = []
    out_keys = [POLICY_UPDATES]

    def __init__(self):
        super().__init__()
        self.register_buffer("updates", torch.zeros((), dtype=torch.long))

    def forward(self, tensordict: TensorDictBase) -> TensorDictBase:
        return tensordict.set(POLICY_UPDATES, self.updates.expand(tensordict.shape).clone())


def crossed(every: int, before: int, after: int) -> bool:
    """Whether going from ``before`` to ``after`` env steps passed a multiple of ``every``."""
    return after // every > before // every


class OnlineLoop:
    """One online run: a learner trained on the batches a collector brings, evaluated every ``eval_every`` env steps.

    Args:
        learner: anything with ``update(batch) -> dict`` (the update's scalar metrics) and
            ``updates`` (an :class:`~torchrl_egrpo.learners.online.OnlineLearner`, a
            :class:`~torchrl_egrpo.learners.gcsl.GCSLLearner`); the app's hooks use the rest
            (``actor``, ``state_dict`` / ``load_state_dict``).
        total: the run's env steps.
        frames_per_batch: env steps per collected batch.
        utd: updates per env step (``max(1, round(frames_per_batch * utd))`` per batch).
        batch_size: no update before the buffer holds this many rows.
        eval_every, checkpoint_every: the cadence, in env steps (the last batch does both).
        stop_success, stop_patience: stop before ``total`` once the last ``stop_patience`` evaluations after the
            first online step all reach ``stop_success`` (None: never); ``converged_at`` then holds the env steps.
        metrics_path: where the rows go (``metrics.csv``), rewritten after every evaluation.
        progress: show a progress bar; ``desc`` is its label.
        collector: ``"sync"``, ``"multisync"`` or ``"async"`` (above).
        workers: collector processes (multi-process collectors; each runs the whole env factory).
        backend: TorchRL's collector backend for the multi-process collectors.
        device: where the learner's networks are. Update batches are moved there after
            :meth:`sample`; the collector runs the policy there and the envs and the
            stored data on the CPU (TorchRL's ``policy_device`` / ``storing_device``; the env keeps its own).
    """

    def __init__(
        self,
        learner,
        *,
        total: int,
        frames_per_batch: int,
        utd: float,
        batch_size: int,
        eval_every: int,
        checkpoint_every: int,
        metrics_path: str | Path,
        progress: bool = True,
        desc: str = "train",
        collector: str = "sync",
        workers: int = 1,
        backend: str = "process",
        device: str | torch.device = "cpu",
        stop_success: float | None = None,
        stop_patience: int = 1,
    ):
        if collector not in COLLECTORS:
            raise ValueError(f"collector must be one of {COLLECTORS}, got {collector!r}")
        if int(workers) < 1:
            raise ValueError(f"workers must be >= 1, got {workers}")
        self.collector, self.workers, self.backend = collector, int(workers), backend
        self.device = torch.device(device)
        self.learner = learner
        self.total, self.frames_per_batch, self.batch_size = int(total), int(frames_per_batch), int(batch_size)
        self.updates_per_batch = max(1, round(self.frames_per_batch * float(utd)))
        self.eval_every, self.checkpoint_every = int(eval_every), int(checkpoint_every)
        self.stop_success = None if stop_success is None else float(stop_success)
        self.stop_patience = int(stop_patience)
        self.converged_at: int | None = None
        self.metrics_path, self.progress, self.desc = Path(metrics_path), progress, desc
        self.env_steps, self.rows, self.wall_before = 0, [], 0.0
        self.means = RunningMeans()
        # per collected batch: the behaviour policy's lag in updates, and what the app's store() adds (batch_means)
        self.batch_means = RunningMeans(prefix="")
        self._bar = None  # the progress bar of run()
        self.t_start: float | None = None  # when this process's run() started
        self.t_loop: float | None = None  # when its collection started

    # ------------------------------------------------------------ the app's part
    def store(self, data: TensorDictBase) -> None:
        """Write a collected batch (``[num_envs, steps]``) to the replay buffer; count what the rows need."""
        raise NotImplementedError

    def buffer_rows(self) -> int:
        """How many rows the replay buffer holds (``self.buffer``'s length, when the app sets one)."""
        return len(self.buffer)

    def sample(self) -> TensorDictBase:
        """One update batch."""
        raise NotImplementedError

    def evaluate(self) -> dict | None:
        """One metrics row (``env_steps`` first); ``self.means.pop()`` gives the update metrics since the last one.
        None when the evaluation runs beside training: its row comes from :meth:`finished_rows`."""
        raise NotImplementedError

    def checkpoint(self) -> None:
        """Save everything a resume needs."""
        raise NotImplementedError

    def finished_rows(self, wait: bool = False) -> list[dict]:
        """Rows of evaluations that run beside training (:meth:`evaluate` returned None for them) and
        finished since the last call; with ``wait``, all of them. In-process evaluation has none."""
        return []

    def pending_evaluations(self) -> int:
        """How many evaluations run beside training and have not finished."""
        return 0

    def postfix(self, row: dict) -> dict:
        """What the progress bar shows after an evaluation."""
        return {}

    def collection_started(self) -> None:
        """Called once the collector is built (its envs reset), just before the first batch is collected."""

    # ------------------------------------------------------------------- the loop
    def wall_time(self) -> float:
        """Seconds spent on the run, over every process that ran it (those before this :meth:`run`, until it starts)."""
        return self.wall_before + (time.perf_counter() - self.t_start if self.t_start is not None else 0.0)

    def loop_metrics(self) -> dict:
        """The means over the batches collected since the last call: ``policy_lag``, the number of updates the
        policy that collected a batch was behind the learner when the batch was stored (0 with ``"sync"``), and
        whatever :meth:`store` added to ``self.batch_means``."""
        return self.batch_means.pop()

    def make_collector(self, env: EnvBase | Callable[[], EnvBase], policy, *, total_frames: int, random_frames: int):
        """TorchRL's collector for ``self.collector`` (``env``: the env, or for the multi-process
        collectors a picklable function that builds it in each worker)."""
        kwargs = dict(
            frames_per_batch=self.frames_per_batch,
            total_frames=total_frames,
            init_random_frames=random_frames,
            auto_register_policy_transforms=False,  # the env's transforms are given with the env
        )
        if self.device.type != "cpu":  # the policy on the learner's device, the envs and their data on the CPU
            # no env_device: TorchRL would call env.to(...), which moves every transform's modules (pi_h, V)
            # off their device; left out, it takes the env's own (CPU) device
            kwargs.update(policy_device=self.device, storing_device="cpu")
        if self.collector == "sync":
            return Collector(env if isinstance(env, EnvBase) else env(), policy, **kwargs)
        if isinstance(env, EnvBase):
            raise TypeError(f"collector={self.collector!r} builds its envs in worker processes: pass an env factory")
        return Collector(
            [env] * self.workers, TensorDictSequential(policy, self.update_count), backend=self.backend,
            sync=self.collector == "multisync", init_fn=die_with_parent, **kwargs,
        )

    def run(self, env, policy, *, random_frames: int, updates_from: int) -> None:
        """Collect until ``total`` env steps: ``random_frames`` of uniform random actions first, no update
        until past ``updates_from`` env steps (and ``batch_size`` rows in the buffer).

        ``env``: the env, or a picklable function that builds it (needed by the multi-process collectors)."""
        self.t_start = time.perf_counter()
        self._bar = None
        if not self.rows and not self.pending_evaluations():
            self._add_rows([self.evaluate()])  # the policy before any online step
        remaining = self.total - self.env_steps
        if remaining <= 0:
            self._add_rows(self.finished_rows(wait=True))
            self.checkpoint()
            return
        self.update_count = UpdateCount().to(self.device)
        self.update_count.updates.fill_(self.learner.updates)
        collector = self.make_collector(
            env, policy, total_frames=-(-remaining // self.frames_per_batch) * self.frames_per_batch,
            random_frames=random_frames,
        )
        self.collection_started()
        self.t_loop = time.perf_counter()
        bar = tqdm(total=self.total, initial=self.env_steps, desc=self.desc, unit="step", disable=not self.progress)
        self._bar = bar
        try:
            with bar:
                for data in collector:
                    self._step(data.exclude("collector"), updates_from, bar)
                    if self.env_steps >= self.total:
                        break
                    if self.converged():
                        self.converged_at = self.env_steps
                        self._add_rows(self.finished_rows(wait=True))
                        self.checkpoint()
                        break
                    if self.collector != "sync":  # the workers' policy: the learner's weights after this batch
                        self.update_count.updates.fill_(self.learner.updates)
                        collector.update_policy_weights_()
        finally:
            collector.shutdown()

    def _step(self, data: TensorDictBase, updates_from: int, bar) -> None:
        if data.ndim == 3:  # a multi-sync collector stacks its workers' [num_envs, steps] batches
            data = data.reshape(-1, data.shape[-1])
        if POLICY_UPDATES in data.keys():
            version = data.get(POLICY_UPDATES)
            self.batch_means.add({"policy_lag": float(self.learner.updates - version.float().mean())})
            data = data.exclude(POLICY_UPDATES)
        elif self.collector == "sync":
            self.batch_means.add({"policy_lag": 0.0})
        self.store(data)
        before = self.env_steps
        self.env_steps += data.numel()
        bar.update(data.numel())
        if self.env_steps > updates_from and self.buffer_rows() >= self.batch_size:
            for _ in range(self.updates_per_batch):
                self.means.add(self.learner.update(to_device(self.sample(), self.device)))
        last = self.env_steps >= self.total
        rows = [self.evaluate()] if crossed(self.eval_every, before, self.env_steps) or last else []
        self._add_rows(rows + self.finished_rows(wait=last))
        if crossed(self.checkpoint_every, before, self.env_steps) or last:
            self.checkpoint()

    def converged(self) -> bool:
        """The last ``stop_patience`` evaluations after the first online step all reached ``stop_success``."""
        if self.stop_success is None:
            return False
        last = [row for row in self.rows if float(row["env_steps"]) > 0][-self.stop_patience:]
        return len(last) == self.stop_patience and all(float(r["success_rate"]) >= self.stop_success for r in last)

    def _add_rows(self, rows: list) -> None:
        rows = [row for row in rows if row is not None]  # None: an evaluation running beside training
        if not rows:
            return
        self.rows = sorted(self.rows + rows, key=lambda row: float(row["env_steps"]))
        if self._bar is not None:
            self._bar.set_postfix(self.postfix(self.rows[-1]))
        write_metrics(self.metrics_path, self.rows)


__all__ = ["COLLECTORS", "OnlineLoop", "UpdateCount", "crossed"]
