"""How hard are the evaluation tasks? Success of the 8 constant compass actions.

A point mass pushed in one fixed direction slides along walls; on some maze
tasks that alone reaches the goal. An evaluation where this scores high says
little about a learned policy, so BENCHMARKS.md reports it next to ours.
Same env, tasks and success test as ``egrpo-train``'s evaluation.

    python benchmarks/constant_actions.py --episodes 10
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


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--benchmarks", nargs="+", default=["pointmaze_umaze", "pointmaze_medium", "pointmaze_large"])
    parser.add_argument("--episodes", type=int, default=10)
    args = parser.parse_args()
    dirs = [(1, 0), (1, 1), (0, 1), (-1, 1), (-1, 0), (-1, -1), (0, -1), (1, -1)]
    print("| benchmark | tasks | best constant action | its success | mean over the 8 |")
    print("| --- | --- | --- | --- | --- |")
    for name in args.benchmarks:
        layout = MazeLayout.from_name(POINTMAZE_BENCHMARKS[name][0])
        env = make_goal_env(name, num_envs=args.episodes, seed=10_000)
        rates = {}
        for d in dirs:
            policy = TensorDictModule(Constant(d), in_keys=["observation"], out_keys=["action"])
            rates[d] = evaluate_success(env, policy, POINTMAZE_BENCHMARKS[name][2])[0]["success_rate"]
        best = max(rates, key=rates.get)
        print(
            f"| {name} | {len(layout.eval_tasks)} | {best} | {rates[best]:.2f} | {sum(rates.values()) / len(rates):.2f} |"
        )
        env.close()


if __name__ == "__main__":
    main()
