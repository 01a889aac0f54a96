"""What the evaluation's early stop saves: one evaluation of a trained run, to the first episodes' end and full length.

    python benchmarks/studies/eval_stop.py runs/train/pointmaze_medium__egrpo__cpu__seed0 [--rounds 3]

Loads the run's last checkpoint (``load_run``) and times, in alternating rounds, the
recipe's evaluation (``evaluate_tasks``: ``online.eval_episodes`` copies of the evaluation
tasks, from the same seed every time) two ways: with the early stop (``first_episodes`` stops once
every copy has ended its first episode) and without it (TorchRL's ``env.rollout`` for the
full ``max_steps``, done copies reset and stepped on). Checks that both give the same success,
progress and episode steps, and prints seconds per evaluation and the steps each took.
"""

from __future__ import annotations

import argparse
import json
import statistics
import time
from contextlib import nullcontext
from pathlib import Path
from unittest import mock

import torch
from egrpo_recipes.environment import evaluate_tasks
from egrpo_recipes.saved_runs import load_run

from torchrl_egrpo.evaluation import rollouts


def full_length(env, policy, max_steps: int):
    """The rollout without the early stop: every copy stepped for ``max_steps``."""
    return env.rollout(max_steps, policy, break_when_any_done=False)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("run", type=Path)
    parser.add_argument("--rounds", type=int, default=3)
    parser.add_argument("--out", type=Path)
    args = parser.parse_args()
    run = load_run(args.run)
    episodes, seed = int(run.cfg.online.eval_episodes), int(run.cfg.seed) + 10_000  # the recipe's evaluation seed
    env = run.make_env(num_envs=episodes, seed=seed)
    distance = run.layout.geodesic_distance if run.layout is not None else rollouts.euclidean

    def evaluate() -> dict:
        return evaluate_tasks(env, run.learner.actor, max_steps=run.max_episode_steps, distance=distance, seed=seed)

    seconds, metrics = {"early stop": [], "full length": []}, {}
    for _ in range(args.rounds):
        for name in seconds:
            patch = (
                mock.patch.object(rollouts, "first_episodes", full_length) if name == "full length" else nullcontext()
            )
            with patch:
                t0 = time.perf_counter()
                m = evaluate()
                seconds[name].append(time.perf_counter() - t0)
            metrics[name] = {k: m[k] for k in ("success_rate", "progress", "episode_steps")}
    env.close(raise_if_closed=False)
    if metrics["early stop"] != metrics["full length"]:
        raise SystemExit(f"the two evaluations differ: {metrics}")
    result = {
        "run": str(args.run),
        "episodes": episodes,
        "max_steps": run.max_episode_steps,
        "metrics": metrics["early stop"],
        "seconds": {k: statistics.median(v) for k, v in seconds.items()},
        "threads": torch.get_num_threads(),
    }
    ratio = result["seconds"]["full length"] / result["seconds"]["early stop"]
    print(f"{args.run.name}: {episodes} episodes, success {metrics['early stop']['success_rate']:.2f}, "
          f"episode steps {metrics['early stop']['episode_steps']:.0f} of {run.max_episode_steps}: "
          f"full length {result['seconds']['full length']:.1f} s, early stop {result['seconds']['early stop']:.1f} s "
          f"({ratio:.1f}x less)")
    if args.out:
        args.out.write_text(json.dumps(result, indent=2))


if __name__ == "__main__":
    main()
