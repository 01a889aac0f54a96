"""Env steps/s of a benchmark's env: raw gymnasium against our batched TorchRL env and collector.

    python benchmarks/speed/env_throughput.py --benchmark fetch_reach
    python benchmarks/speed/env_throughput.py --benchmark fetch_pick_and_place
    python benchmarks/speed/env_throughput.py --benchmark sawyer_reach

Variants, all with uniform random actions, interleaved in timing windows:

* raw gymnasium: one ``gym.make`` env stepped in a Python loop (resets on episode end);
* gymnasium ``SyncVectorEnv`` of ``--num-envs`` copies;
* ``make_goal_env(num_envs=N)``: our ``SerialEnv`` of N copies, ``rollout`` with random actions;
* a ``torchrl.collectors.Collector`` over that env and a random policy (what training collects
  through, before any transform or network).

The ratios say what the TorchRL layers cost per env step on top of the MuJoCo step.
"""

from __future__ import annotations

import argparse

import gymnasium as gym
import numpy as np
from _timing import interleaved_rates  # benchmarks/ runs as scripts: its helpers import by name
from online_throughput import _machine
from torchrl.collectors import Collector

from torchrl_egrpo.envs import default_episode_steps, make_goal_env
from torchrl_egrpo.envs.manipulation import MANIPULATION_BENCHMARKS, make_manipulation_env


def _raw_env(benchmark: str) -> gym.Env:
    if benchmark in MANIPULATION_BENCHMARKS:
        return make_manipulation_env(benchmark)
    raise ValueError(f"{benchmark!r}: this script covers the manipulation benchmarks {sorted(MANIPULATION_BENCHMARKS)}")


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--benchmark", default="fetch_reach")
    parser.add_argument("--num-envs", type=int, default=8)
    parser.add_argument("--steps", type=int, default=40, help="batch steps per timing window")
    parser.add_argument("--windows", type=int, default=7)
    args = parser.parse_args()
    n, steps = args.num_envs, args.steps
    rng = np.random.default_rng(0)

    raw = _raw_env(args.benchmark)
    raw.reset(seed=0)

    def raw_steps():
        for _ in range(n):  # as many env steps as one batch step of the others
            *_, terminated, truncated, _ = raw.step(rng.uniform(-1, 1, size=raw.action_space.shape))
            if terminated or truncated:
                raw.reset()

    vec = gym.vector.SyncVectorEnv([lambda: _raw_env(args.benchmark) for _ in range(n)])
    vec.reset(seed=0)

    def vec_step():
        vec.step(rng.uniform(-1, 1, size=vec.action_space.shape))  # autoreset on episode end

    env = make_goal_env(args.benchmark, num_envs=n, seed=0)
    collector = Collector(
        make_goal_env(args.benchmark, num_envs=n, seed=1),
        None,
        frames_per_batch=n * steps,
        total_frames=-1,
        auto_register_policy_transforms=False,
    )
    batches = iter(collector)
    horizon = default_episode_steps(args.benchmark)
    variants = {
        "raw gymnasium (one env, Python loop)": lambda: [raw_steps() for _ in range(steps)],
        f"gymnasium SyncVectorEnv x{n}": lambda: [vec_step() for _ in range(steps)],
        f"make_goal_env SerialEnv x{n}, rollout": lambda: env.rollout(min(steps, horizon), break_when_any_done=False),
        f"Collector over make_goal_env x{n}, random policy": lambda: next(batches),
    }
    per_call = {name: n * (min(steps, horizon) if "rollout" in name else steps) for name in variants}
    med = interleaved_rates(variants, 1, args.windows)
    print(f"# {args.benchmark}: env steps/s, uniform random actions; {_machine()}")
    print("| variant | env steps/s | ratio to raw gymnasium |")
    print("| --- | --- | --- |")
    base = med["raw gymnasium (one env, Python loop)"] * per_call["raw gymnasium (one env, Python loop)"]
    for name, rate in med.items():
        r = rate * per_call[name]
        print(f"| {name} | {r:.0f} | {r / base:.2f} |")
    collector.shutdown()
    env.close()
    vec.close()
    raw.close()


if __name__ == "__main__":
    main()
