"""egrpo-train's envs: the benchmark env with the algorithm's low-level goal and exploration reward, and the
evaluation on the benchmark's evaluation tasks (in process or in a worker beside training)."""

from __future__ import annotations

import copy
import time
from collections.abc import Callable
from functools import partial

import torch
from omegaconf import DictConfig
from tensordict import TensorDict, TensorDictBase
from torchrl.envs import Compose, TransformedEnv

from torchrl_egrpo.algorithms import Algorithm, algorithm_of
from torchrl_egrpo.envs import (
    ExplorationRewardTransform,
    SubgoalTransform,
    final_goal_policy,
    find_subgoal_transform,
    make_goal_env,
)
from torchrl_egrpo.envs.goal_env import default_episode_steps
from torchrl_egrpo.evaluation import evaluate_success
from torchrl_egrpo.evaluation.worker import EvaluationWorker
from torchrl_egrpo.learners.offline import OfflineStage

from .stages import maze_map


def episode_steps(online: DictConfig, benchmark: str, evaluation: bool = False) -> int:
    """Episode length: ``online.max_episode_steps`` for training, ``online.eval_max_episode_steps``
    for evaluation (null: the training one); null for both: the benchmark env's own limit."""
    steps = online.get("eval_max_episode_steps") if evaluation else None
    return int(steps or online.max_episode_steps or default_episode_steps(benchmark))


def make_env(
    benchmark: DictConfig,
    algo: Algorithm,
    subgoal: DictConfig,
    stage: OfflineStage | None,
    *,
    num_envs: int,
    seed: int,
    max_episode_steps: int,
    exploration_reward: bool,
    evaluation: bool = False,
) -> TransformedEnv:
    """The benchmark env with the low-level goal (pi_h's subgoals or the final goal, as the algorithm's spec
    ``algo`` says) and, with ``exploration_reward`` (training) and the guiding critic on, r_g.

    ``evaluation``: the benchmark's fixed evaluation tasks (Fetch; the mazes train on their evaluation tasks).
    """
    if algo.goal == "subgoal":  # the algorithm's spec
        policy = stage.policy
        if evaluation:  # its own random stream: training subgoals must not depend on online.eval_every
            policy = policy.with_generator(torch.Generator().manual_seed(seed))
        transforms = [SubgoalTransform(policy, subgoal_interval=int(subgoal.interval))]
    else:
        transforms = [SubgoalTransform(final_goal_policy())]
    if exploration_reward and algo.guidance:
        transforms.append(ExplorationRewardTransform(stage.value_loss.frozen_value(), eta=float(subgoal.eta)))
    env = make_goal_env(
        benchmark.name,
        num_envs=num_envs,
        seed=seed,
        maze_map=maze_map(benchmark),
        max_episode_steps=max_episode_steps,
        evaluation=evaluation,
        eval_tasks=benchmark.get("eval_tasks"),
        goal_space=benchmark.get("goal_space"),
    )
    return TransformedEnv(env, Compose(*transforms))


class Evaluation:
    """egrpo-train's evaluation, in process (``env``) or beside training (``worker``); ``run(env, policy)`` is
    one evaluation (:func:`evaluate_tasks`)."""

    def __init__(self, env: TransformedEnv | None, worker: EvaluationWorker | None, run: Callable):
        self.env, self.worker, self.run = env, worker, run

    def start(self, actor, weights: TensorDictBase | None = None) -> tuple[dict, float] | None:
        """Evaluate ``actor`` with ``weights`` (None: its own): ``(metrics, seconds)`` in process, None when
        sent to the worker."""
        if self.worker is not None:
            self.worker.submit(weights if weights is not None else TensorDict.from_module(actor).data)
            return None
        if weights is not None:  # other weights than the actor's own (a resumed run's pending evaluation)
            actor = copy.deepcopy(actor)
            TensorDict.from_module(actor).data.update_(weights)
        t0 = time.perf_counter()
        return self.run(self.env, actor), time.perf_counter() - t0

    def finished(self, wait: bool = False) -> list[tuple[dict, float]]:
        """The worker's evaluations finished since the last call (all of them with ``wait``), in order."""
        if self.worker is None:
            return []
        return [(metrics, seconds) for _, metrics, seconds in (self.worker.wait() if wait else self.worker.poll())]

    def close(self) -> None:
        if self.worker is not None:
            self.worker.close()
        if self.env is not None:
            self.env.close(raise_if_closed=False)


def evaluate_tasks(env, policy, *, max_steps: int, distance, seed: int, step_means=()) -> dict:
    """One episode per evaluation task (:func:`~torchrl_egrpo.evaluation.evaluate_success`), from ``seed`` every time.

    The env (with each copy's task cycle, :class:`~torchrl_egrpo.envs.goal_env.MazeTaskWrapper`)
    and pi_h's sampler restart from ``seed`` at each evaluation, so every evaluation runs the
    same tasks with the same subgoal noise: a curve moves only
    when the policy does, and an evaluation is a function of the weights alone,
    wherever it runs (in process or in an :class:`~torchrl_egrpo.evaluation.worker.EvaluationWorker`).
    """
    env.set_seed(seed)
    generator = getattr(find_subgoal_transform(env).policy, "generator", None)
    if generator is not None:
        generator.manual_seed(seed)
    # the algorithm's per-step quantities (its spec's step_means), averaged over the evaluation's steps
    metrics, _ = evaluate_success(env, policy, max_steps, distance=distance, step_means=tuple(step_means))
    return metrics


def make_evaluation(cfg: DictConfig, stage: OfflineStage | None, *, seed: int, distance, actor,
                    inline: bool = False, episodes: int | None = None) -> Evaluation:
    """The evaluation env (``online.evaluation=inline``, or ``inline``) or a worker process holding it and a copy
    of ``actor`` (``online.evaluation=worker``), on ``episodes`` (default ``online.eval_episodes``) copies of the
    benchmark's evaluation tasks."""
    max_steps = episode_steps(cfg.online, cfg.benchmark.name, evaluation=True)
    spec = algorithm_of(cfg.algo)
    episodes = int(cfg.online.eval_episodes if episodes is None else episodes)
    make_eval_env = partial(
        make_env, cfg.benchmark, spec, cfg.subgoal, stage, num_envs=episodes, seed=seed,
        max_episode_steps=max_steps, exploration_reward=False, evaluation=True,
    )
    run = partial(evaluate_tasks, max_steps=max_steps, distance=distance, seed=seed, step_means=tuple(spec.step_means))
    if cfg.online.get("evaluation", "inline") == "worker" and not inline:
        return Evaluation(None, EvaluationWorker(make_eval_env, actor, run), run)
    return Evaluation(make_eval_env(), None, run)


def final_evaluation(cfg: DictConfig, stage, learner, distance, seed: int) -> dict:
    """The final policy on ``online.final_eval_episodes`` episodes of the benchmark's evaluation tasks (paper: 50
    rollouts), from a seed of its own: the number a results table reports (the curve's rows keep
    ``online.eval_episodes``, so that every point of it costs the same)."""
    episodes = int(cfg.online.final_eval_episodes)
    evaluation = make_evaluation(cfg, stage, seed=seed + 20_000, distance=distance, actor=learner.actor,
                                 inline=True, episodes=episodes)
    metrics, seconds = evaluation.start(learner.actor)
    evaluation.close()
    return {"episodes": episodes, "success_rate": float(metrics["success_rate"]),
            "progress": float(metrics["progress"]), "episode_steps": float(metrics["episode_steps"]),
            "seconds": seconds}


__all__ = ["Evaluation", "episode_steps", "evaluate_tasks", "final_evaluation", "make_env", "make_evaluation"]
