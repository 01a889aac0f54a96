"""Evaluation beside training: a worker process with its own env and a copy of the policy.

    worker = EvaluationWorker(make_eval_env, actor, evaluate)   # all three picklable
    worker.submit(TensorDict.from_module(actor).data, tag=env_steps)
    ...                                                         # training goes on
    for tag, metrics, seconds in worker.poll():                 # or worker.wait()
        ...
    worker.close()

Why not TorchRL's :class:`~torchrl.collectors.Evaluator` (its ``"process"``
backend does the same job): it collects the first ``num_trajectories`` episodes
its batched env *finishes*, so an env whose episodes end early contributes more
of them. In a goal-reaching task the episodes that end early are the successful
ones, so that success rate is biased upwards. Here ``evaluate`` is whatever the
app runs in process (for ``egrpo-train``, one episode per evaluation task with
:func:`~torchrl_egrpo.evaluation.evaluate_success`), so both give the same
numbers for the same weights; a test checks that they are identical.
"""

from __future__ import annotations

import copy
import queue
import time
import traceback
from collections.abc import Callable
from typing import Any

import torch
import torch.multiprocessing as mp
from tensordict import TensorDict, TensorDictBase
from torchrl.data.utils import CloudpickleWrapper

from torchrl_egrpo.runs.processes import die_with_parent


def _serve(make_env, policy, evaluate, threads: int, requests, results) -> None:
    die_with_parent()
    torch.set_num_threads(threads)
    env = make_env()
    params = TensorDict.from_module(policy).data
    parent = mp.parent_process()
    while True:
        try:
            item = requests.get(timeout=5.0)
        except queue.Empty:
            if parent is not None and not parent.is_alive():  # the app was killed: do not outlive it
                break
            continue
        if item is None:
            break
        tag, weights = item
        try:
            params.update_(weights)
            t0 = time.perf_counter()
            metrics = evaluate(env, policy)
            results.put((tag, metrics, time.perf_counter() - t0, None))
        except Exception:  # noqa: BLE001 - sent to the main process, which raises it
            results.put((tag, None, 0.0, traceback.format_exc()))
    env.close(raise_if_closed=False)


class EvaluationWorker:
    """Runs ``evaluate(env, policy)`` in a separate process on the weights each :meth:`submit` sends.

    Args:
        make_env: builds the evaluation env, in the worker.
        policy: a CPU copy goes to the worker (whatever the learner's device); :meth:`submit` replaces its weights.
        evaluate: ``(env, policy) -> metrics`` (a dict), run in the worker.
        threads: torch threads of the worker.

    Requests are served in order. A request that raises in the worker raises
    :class:`RuntimeError`, with the worker's traceback, from the :meth:`poll` or
    :meth:`wait` that receives it.
    """

    def __init__(self, make_env: Callable, policy: torch.nn.Module, evaluate: Callable, *, threads: int = 1):
        ctx = mp.get_context("spawn")
        self._requests, self._results = ctx.Queue(), ctx.Queue()
        # the learner's own parameters stay where they are (not in shared memory); the copy's weights act on the
        # CPU, beside the CPU env. Its action bounds (distribution_kwargs, which .to() leaves) and a CUDA pi_h in
        # make_env's offline stage still reach the worker as CUDA tensors: with device=cuda it opens a CUDA context.
        policy = copy.deepcopy(policy).to("cpu")
        self._process = ctx.Process(
            target=_serve,
            args=(CloudpickleWrapper(make_env), policy, CloudpickleWrapper(evaluate), int(threads), self._requests,
                  self._results),
            daemon=True,
        )
        self._process.start()
        self.pending = 0  # requests submitted and not yet returned

    def submit(self, weights: TensorDictBase, tag: Any = None) -> None:
        """Evaluate ``weights`` (``TensorDict.from_module(policy).data``); they are copied, so training may go on."""
        self._requests.put((tag, weights.detach().to("cpu").clone()))
        self.pending += 1

    def _receive(self, timeout: float | None) -> tuple[Any, dict, float]:
        while True:
            try:
                tag, metrics, seconds, error = self._results.get(timeout=1.0 if timeout is None else timeout)
                break
            except queue.Empty:
                if not self._process.is_alive():
                    raise RuntimeError(f"the evaluation worker died (exit code {self._process.exitcode})") from None
                if timeout is not None:
                    raise
        self.pending -= 1
        if error is not None:
            raise RuntimeError(f"evaluation {tag!r} failed in the worker:\n{error}")
        return tag, metrics, seconds

    def poll(self) -> list[tuple[Any, dict, float]]:
        """The requests finished so far, as ``(tag, metrics, seconds)``, without waiting."""
        done = []
        while self.pending:
            try:
                done.append(self._receive(timeout=0.0 if done else 0.01))
            except queue.Empty:
                break
        return done

    def wait(self) -> list[tuple[Any, dict, float]]:
        """Every pending request, waiting for those still running."""
        return [self._receive(timeout=None) for _ in range(self.pending)]

    def close(self) -> None:
        """Stop the worker (pending requests are dropped)."""
        if self._process.is_alive():
            self._requests.put(None)
            self._process.join(timeout=30)
        if self._process.is_alive():
            self._process.terminate()
        self._requests.close()
        self._results.close()

    def __enter__(self) -> EvaluationWorker:
        return self

    def __exit__(self, *exc) -> None:
        self.close()


__all__ = ["EvaluationWorker"]
