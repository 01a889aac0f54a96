"""How hard are the evaluation tasks? Success of the 8 constant compass actions.

A point mass pushed in one fixed direction slides along walls; on some maze
tasks that alone reaches the goal. An evaluation where this scores high says
little about a learned policy, so BENCHMARKS.md reports it next to ours.
Same env, tasks and success test as ``egrpo-train``'s evaluation.

    python benchmarks/studies/constant_actions.py --episodes 10
    python benchmarks/studies/constant_actions.py --benchmarks pointmaze_giant pointmaze_ultra --by-task

``--by-task``: one row per evaluation task (each task's own episodes), with its maze distance.
"""

from __future__ import annotations

import argparse

import torch
from tensordict.nn import TensorDictModule
from torch import nn

from torchrl_egrpo.envs import POINTMAZE_BENCHMARKS, MazeLayout, make_goal_env
from torchrl_egrpo.evaluation import evaluate_success


class Constant(nn.Module):
    def __init__(self, action):
        super().__init__()
        self.register_buffer("action", torch.tensor(action, dtype=torch.float32))

    def forward(self, observation):
        return self.action.expand(*observation.shape[:-1], 2)


DIRECTIONS = [(1, 0), (1, 1), (0, 1), (-1, 1), (-1, 0), (-1, -1), (0, -1), (1, -1)]


def constant_rates(name: str, episodes: int, tasks=None) -> dict:
    """Success of each constant compass action on ``name``'s evaluation tasks (or ``tasks``)."""
    env = make_goal_env(name, num_envs=episodes, seed=10_000, tasks=tasks)
    rates = {}
    for d in DIRECTIONS:
        policy = TensorDictModule(Constant(d), in_keys=["observation"], out_keys=["action"])
        rates[d] = evaluate_success(env, policy, POINTMAZE_BENCHMARKS[name][2])[0]["success_rate"]
    env.close()
    return rates


def task_distance(layout: MazeLayout, task) -> int:
    """The task's shortest path, in cells."""
    return int(layout.cell_distance[layout.cell_index[task.start], layout.cell_index[task.goal]])


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--benchmarks", nargs="+", default=["pointmaze_umaze", "pointmaze_medium", "pointmaze_large"])
    parser.add_argument("--episodes", type=int, default=10)
    parser.add_argument("--by-task", action="store_true", help="a row per evaluation task")
    args = parser.parse_args()
    first = "| benchmark | task (start -> goal) | maze distance (cells) |" if args.by_task else "| benchmark | tasks |"
    print(first + " best constant action | its success | mean over the 8 |")
    print("| --- " * (6 if args.by_task else 5) + "|")
    for name in args.benchmarks:
        layout = MazeLayout.from_name(POINTMAZE_BENCHMARKS[name][0])
        rows = [(f"{len(layout.eval_tasks)} |", None)]
        if args.by_task:
            rows = [(f"{i + 1}: {t.start} -> {t.goal} | {task_distance(layout, t)} |", [t])
                    for i, t in enumerate(layout.eval_tasks)]
        for label, tasks in rows:
            rates = constant_rates(name, args.episodes, tasks)
            best = max(rates, key=rates.get)
            print(
                f"| {name} | {label} {best} | {rates[best]:.2f} | {sum(rates.values()) / len(rates):.2f} |", flush=True
            )


if __name__ == "__main__":
    main()
