"""Issue 24: can a constant action solve a maze's evaluation tasks? (A control for the online success rates.)

    python benchmarks/results/giant_ultra/constant_push.py

Rolls each benchmark's evaluation tasks (10 copies, the evaluation seed egrpo-train uses, 1000 steps) with one
constant action, no policy at all: a success rate above 0 means that part of the benchmark is solved by pushing
the ball into a corner, which a freshly initialised (near-constant) policy can do too.
"""

import torch

from torchrl_egrpo.envs import make_goal_env

ACTIONS = [(1.0, -1.0), (1.0, 0.0), (0.0, -1.0), (-1.0, 1.0)]
for bench in ["pointmaze_large", "pointmaze_giant", "pointmaze_ultra"]:
    env = make_goal_env(bench, num_envs=10, seed=10000, max_episode_steps=1000, evaluation=True)
    rates = {}
    for action in ACTIONS:
        td = env.reset()
        reached = torch.zeros(10, dtype=torch.bool)
        for _ in range(1000):
            td["action"] = torch.tensor(action).expand(10, 2).clone()
            td = env.step(td)
            reached |= td["next", "success"].reshape(-1)
            td = td["next"]
            if td["done"].all():
                break
        rates[action] = float(reached.float().mean())
    print(bench, ", ".join(f"action {a}: success {r:.1f}" for a, r in rates.items()))
    env.close()
