"""The online loop every online app runs: collect, store, update at the UTD, evaluate and checkpoint on a cadence.

:class:`OnlineLoop` holds the loop's state (env steps, metrics rows, running
means of the update metrics, wall time) and runs a TorchRL
:class:`~torchrl.collectors.Collector`. What differs between apps is a few
methods an app overrides: :meth:`~OnlineLoop.store` (write a collected batch
to the replay buffer), :meth:`~OnlineLoop.sample` (draw an update batch),
:meth:`~OnlineLoop.evaluate` (one metrics row) and
:meth:`~OnlineLoop.checkpoint`. ``egrpo-train`` (every algorithm) and
``egrpo-ant-controller`` both run it.

A resumed run sets ``env_steps``, ``rows`` and ``wall_before`` from its
checkpoint before :meth:`~OnlineLoop.run`; the loop then collects only the
remaining steps, and evaluates first only when no row was written yet.
"""

from __future__ import annotations

import time
from pathlib import Path

from tensordict import TensorDictBase
from torchrl.collectors import Collector
from tqdm.auto import tqdm

from torchrl_egrpo.runs.metrics import RunningMeans, write_metrics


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
        metrics_path: where the rows go (``metrics.csv``), rewritten after every evaluation.
        progress: show a progress bar; ``desc`` is its label.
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
    ):
        self.learner = learner
        self.total, self.frames_per_batch, self.batch_size = int(total), int(frames_per_batch), int(batch_size)
        self.updates_per_batch = max(1, round(self.frames_per_batch * float(utd)))
        self.eval_every, self.checkpoint_every = int(eval_every), int(checkpoint_every)
        self.metrics_path, self.progress, self.desc = Path(metrics_path), progress, desc
        self.env_steps, self.rows, self.wall_before = 0, [], 0.0
        self.means = RunningMeans()
        self.t_start: float | None = None  # this sitting's start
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

    def evaluate(self) -> dict:
        """One metrics row (``env_steps`` first); ``self.means.pop()`` gives the update metrics since the last one."""
        raise NotImplementedError

    def checkpoint(self) -> None:
        """Save everything a resume needs."""
        raise NotImplementedError

    def postfix(self, row: dict) -> dict:
        """What the progress bar shows after an evaluation."""
        return {}

    def collection_started(self) -> None:
        """Called once the collector is built (its envs reset), just before the first batch is collected."""

    # ------------------------------------------------------------------- the loop
    def wall_time(self) -> float:
        """Seconds spent on the run, over all its sittings (those before this one's :meth:`run`, before it starts)."""
        return self.wall_before + (time.perf_counter() - self.t_start if self.t_start is not None else 0.0)

    def run(self, env, policy, *, random_frames: int, updates_from: int) -> None:
        """Collect until ``total`` env steps: ``random_frames`` of uniform random actions first, no update
        until past ``updates_from`` env steps (and ``batch_size`` rows in the buffer)."""
        self.t_start = time.perf_counter()
        if not self.rows:
            self.rows.append(self.evaluate())  # the policy before any online step
        remaining = self.total - self.env_steps
        if remaining <= 0:
            self.checkpoint()
            return
        collector = Collector(
            env,
            policy,
            frames_per_batch=self.frames_per_batch,
            total_frames=-(-remaining // self.frames_per_batch) * self.frames_per_batch,
            init_random_frames=random_frames,
            auto_register_policy_transforms=False,  # the env's transforms are given with the env
        )
        self.collection_started()
        self.t_loop = time.perf_counter()
        bar = tqdm(total=self.total, initial=self.env_steps, desc=self.desc, unit="step", disable=not self.progress)
        with bar:
            for data in collector:
                self._step(data.exclude("collector"), updates_from, bar)
                if self.env_steps >= self.total:
                    break
        collector.shutdown()

    def _step(self, data: TensorDictBase, updates_from: int, bar) -> None:
        self.store(data)
        before = self.env_steps
        self.env_steps += data.numel()
        bar.update(data.numel())
        if self.env_steps > updates_from and self.buffer_rows() >= self.batch_size:
            for _ in range(self.updates_per_batch):
                self.means.add(self.learner.update(self.sample()))
        last = self.env_steps >= self.total
        if crossed(self.eval_every, before, self.env_steps) or last:
            self.rows.append(self.evaluate())
            bar.set_postfix(self.postfix(self.rows[-1]))
            write_metrics(self.metrics_path, self.rows)
        if crossed(self.checkpoint_every, before, self.env_steps) or last:
            self.checkpoint()


__all__ = ["OnlineLoop", "crossed"]
