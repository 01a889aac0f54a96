"""Data-layer speed, measured side by side in one process (ratios, not absolute times).

1. Dataset generation: steps/s of ``generate_pointmaze_episodes`` (planner +
   PD controller + buffering) against the raw ``gymnasium`` step rate of the
   same env with random actions. Target: ratio >= 0.5.
2. Goal sampling: time to draw a 1024 value batch (and a 1024 high-level
   batch) as a fraction of one value update at the paper size (twin 512x3
   LayerNorm/GELU value heads on concat(s, g), expectile loss, Adam, Polyak
   target update). Target: < 10%.

    python benchmarks/speed/data_throughput.py            # about a minute on 2 cores
    python benchmarks/speed/data_throughput.py --quick    # a few seconds (CI smoke)
"""

from __future__ import annotations

import argparse
import copy
import json
import platform
import statistics
import time

import numpy as np
import torch
from torch import nn

from torchrl_egrpo.data.goal_sampling import GoalConditionedDataset
from torchrl_egrpo.data.pointmaze import PointMazeDataConfig, generate_pointmaze_episodes, make_pointmaze_env


def raw_gym_rate(cfg: PointMazeDataConfig, steps: int) -> float:
    env = make_pointmaze_env(cfg.layout(), cfg.episode_length, cfg.env_id)
    env.reset(seed=0)
    actions = np.random.default_rng(0).uniform(-1, 1, size=(steps, 2))
    t0 = time.perf_counter()
    for a in actions:
        _, _, term, trunc, _ = env.step(a)
        if term or trunc:
            env.reset()
    rate = steps / (time.perf_counter() - t0)
    env.close()
    return rate


def generation_rate(cfg: PointMazeDataConfig) -> float:
    t0 = time.perf_counter()
    _, stats, env = generate_pointmaze_episodes(cfg)
    rate = stats["steps"] / (time.perf_counter() - t0)
    env.close()
    return rate


def bench_generation(maze: str, episode_length: int, steps: int, repeats: int) -> dict:
    cfg = PointMazeDataConfig(maze=maze, num_steps=steps, episode_length=episode_length, show_progress=False)
    raw, gen = [], []
    for _ in range(repeats):  # interleaved, so machine noise hits both alike
        raw.append(raw_gym_rate(cfg, steps))
        gen.append(generation_rate(cfg))
    r, g = statistics.median(raw), statistics.median(gen)
    return {"maze": maze, "raw_steps_per_s": r, "gen_steps_per_s": g, "ratio": g / r}


def value_mlp(in_dim: int, hidden: int, depth: int) -> nn.Sequential:
    layers, d = [], in_dim
    for _ in range(depth):
        layers += [nn.Linear(d, hidden), nn.LayerNorm(hidden), nn.GELU()]
        d = hidden
    return nn.Sequential(*layers, nn.Linear(d, 1))


def bench_sampling(batch: int, hidden: int, depth: int, repeats: int, n_states: int) -> dict:
    torch.manual_seed(0)
    # Synthetic 1M-step maze-like data: 4-d observations, 2-d goals, 1000 episodes.
    lengths = n_states // 1000
    obs = torch.randn(n_states, 4)
    td = {
        "observation": obs,
        "achieved_goal": obs[:, :2].clone(),
        "episode": torch.arange(n_states) // lengths,
        "next": {"observation": obs.roll(-1, 0), "achieved_goal": obs[:, :2].roll(-1, 0)},
    }
    from tensordict import TensorDict

    gcd = GoalConditionedDataset(TensorDict(td, batch_size=[n_states]), subgoal_steps=25)
    heads = nn.ModuleList([value_mlp(6, hidden, depth) for _ in range(2)])
    target = copy.deepcopy(heads).requires_grad_(False)
    opt = torch.optim.Adam(heads.parameters(), lr=3e-4)

    def update(b):
        s, s2, g = b["observation"], b["next", "observation"], b["goal"]
        r, m = b["next", "reward"], 1.0 - b["next", "terminated"].float()
        with torch.no_grad():
            nv = torch.stack([h(torch.cat([s2, g], -1)) for h in target])
            v_t = torch.stack([h(torch.cat([s, g], -1)) for h in target])
            q = r + 0.99 * m * nv
            adv = r + 0.99 * m * nv.min(0).values - v_t.mean(0)
        v = torch.stack([h(torch.cat([s, g], -1)) for h in heads])
        w = torch.where(adv < 0, 0.3, 0.7)
        loss = (w * (q - v) ** 2).mean(dim=(1, 2)).sum()  # sum over the twin heads
        opt.zero_grad()
        loss.backward()
        opt.step()
        with torch.no_grad():
            for p, pt in zip(heads.parameters(), target.parameters()):
                pt.lerp_(p, 0.005)

    fixed = gcd.sample_value(batch)
    for _ in range(3):
        update(fixed)
    samp_v, samp_h, upd = [], [], []
    for _ in range(repeats):
        t0 = time.perf_counter()
        gcd.sample_value(batch)
        samp_v.append(time.perf_counter() - t0)
        t0 = time.perf_counter()
        gcd.sample_high_level(batch)
        samp_h.append(time.perf_counter() - t0)
        t0 = time.perf_counter()
        update(fixed)
        upd.append(time.perf_counter() - t0)
    sv, sh, u = (statistics.median(x) for x in (samp_v, samp_h, upd))
    return {
        "batch": batch,
        "net": f"2 x {depth}x{hidden}",
        "sample_value_ms": 1e3 * sv,
        "sample_high_level_ms": 1e3 * sh,
        "value_update_ms": 1e3 * u,
        "value_fraction": sv / u,
        "high_level_fraction": sh / u,
    }


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--quick", action="store_true", help="tiny sizes, for a smoke run")
    parser.add_argument("--json", default=None, help="also write the results here")
    args = parser.parse_args()
    steps, repeats = (2000, 1) if args.quick else (20_000, 3)
    results = {
        "machine": f"{platform.machine()} {platform.processor() or ''} torch {torch.__version__}, threads {torch.get_num_threads()}",
        "generation": [bench_generation("umaze", 300, steps, repeats), bench_generation("large", 800, steps, repeats)],
        "sampling": bench_sampling(
            1024, 64 if args.quick else 512, 3, 5 if args.quick else 20, 100_000 if args.quick else 1_000_000
        ),
    }
    print("| maze | raw gymnasium steps/s | generator steps/s | ratio |")
    print("| --- | --- | --- | --- |")
    for r in results["generation"]:
        print(f"| {r['maze']} | {r['raw_steps_per_s']:.0f} | {r['gen_steps_per_s']:.0f} | {r['ratio']:.2f} |")
    s = results["sampling"]
    print()
    print(
        "| batch | value net | sample value batch | sample high-level batch | value update | value / update | high-level / update |"
    )
    print("| --- | --- | --- | --- | --- | --- | --- |")
    print(
        f"| {s['batch']} | {s['net']} | {s['sample_value_ms']:.2f} ms | {s['sample_high_level_ms']:.2f} ms | "
        f"{s['value_update_ms']:.1f} ms | {s['value_fraction']:.1%} | {s['high_level_fraction']:.1%} |"
    )
    if args.json:
        with open(args.json, "w") as f:
            json.dump(results, f, indent=2)


if __name__ == "__main__":
    main()
