"""A plain PyTorch SAC loop, CleanRL-shaped, against ``egrpo-train algo=sac`` in the same run: updates/s.

    python benchmarks/speed/plain_sac.py --benchmark pointmaze_medium --steps 3000

The reference a user could write in an afternoon: one gymnasium PointMaze env
(observation and desired goal concatenated), a numpy replay buffer, UTD 1,
batch 256, the cpu preset's 2 x 256 ReLU + LayerNorm MLPs for the tanh-Gaussian
actor and the twin critics, Adam, Polyak 0.005, a fixed temperature 0.04 and
the sparse goal reward. No hindsight, no batched envs, no evaluation, no
checkpoints. Then ``egrpo-train algo=sac`` (our loop: 8 batched envs, hindsight
replay, evaluation and checkpoints at the cpu preset's cadence) through
``loop_throughput.py``. Both use this process's torch threads. Prints the
updates/s of each after their warm-up and the ratio (ours / plain).
"""

from __future__ import annotations

import argparse
import json
import time
from pathlib import Path

import gymnasium as gym
import numpy as np
import torch
from torch import nn

from torchrl_egrpo.envs.goal_env import POINTMAZE_BENCHMARKS


def mlp(inp: int, out: int, hidden: int = 256, depth: int = 2) -> nn.Sequential:
    layers, d = [], inp
    for _ in range(depth):
        layers += [nn.Linear(d, hidden), nn.LayerNorm(hidden), nn.ReLU()]
        d = hidden
    return nn.Sequential(*layers, nn.Linear(d, out))


class Actor(nn.Module):
    def __init__(self, obs_dim: int, act_dim: int):
        super().__init__()
        self.net = mlp(obs_dim, 2 * act_dim)

    def forward(self, obs: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        loc, log_std = self.net(obs).chunk(2, -1)
        std = log_std.clamp(-5, 2).exp()
        u = loc + std * torch.randn_like(loc)
        action = torch.tanh(u)
        log_prob = (torch.distributions.Normal(loc, std).log_prob(u) - torch.log1p(-action.pow(2) + 1e-6)).sum(-1)
        return action, log_prob


def plain_sac(benchmark: str, steps: int, warmup: int, seed: int = 0) -> dict:
    import gymnasium_robotics

    gym.register_envs(gymnasium_robotics)
    _, env_id, episode_steps = POINTMAZE_BENCHMARKS[benchmark]
    env = gym.make(env_id, continuing_task=False, max_episode_steps=episode_steps)
    obs_of = lambda o: np.concatenate([o["observation"], o["desired_goal"]]).astype(np.float32)  # noqa: E731
    o, _ = env.reset(seed=seed)
    obs_dim, act_dim = obs_of(o).shape[0], env.action_space.shape[0]
    torch.manual_seed(seed)
    actor, q1, q2 = Actor(obs_dim, act_dim), mlp(obs_dim + act_dim, 1), mlp(obs_dim + act_dim, 1)
    q1_t, q2_t = mlp(obs_dim + act_dim, 1), mlp(obs_dim + act_dim, 1)
    q1_t.load_state_dict(q1.state_dict())
    q2_t.load_state_dict(q2.state_dict())
    actor_opt = torch.optim.Adam(actor.parameters(), lr=3e-4)
    q_opt = torch.optim.Adam([*q1.parameters(), *q2.parameters()], lr=8e-4)
    size = steps + 1
    buf = {
        k: np.zeros((size, d), np.float32)
        for k, d in (("o", obs_dim), ("a", act_dim), ("r", 1), ("o2", obs_dim), ("d", 1))
    }
    rng = np.random.default_rng(seed)
    alpha, gamma, tau, batch = 0.04, 0.99, 0.005, 256
    t_start = None
    obs = obs_of(o)
    for step in range(steps):
        if step == warmup:
            t_start = time.perf_counter()
        if step < warmup:
            action = env.action_space.sample()
        else:
            with torch.no_grad():
                action = actor(torch.as_tensor(obs).unsqueeze(0))[0][0].numpy()
        o2, reward, terminated, truncated, _ = env.step(action)
        obs2 = obs_of(o2)
        for k, v in (("o", obs), ("a", action), ("r", reward), ("o2", obs2), ("d", float(terminated))):
            buf[k][step] = v
        obs = obs2
        if terminated or truncated:
            obs = obs_of(env.reset()[0])
        if step >= warmup:
            idx = rng.integers(0, step + 1, batch)
            b = {k: torch.as_tensor(v[idx]) for k, v in buf.items()}
            with torch.no_grad():
                a2, logp2 = actor(b["o2"])
                x2 = torch.cat([b["o2"], a2], -1)
                target = b["r"] + gamma * (1 - b["d"]) * (torch.min(q1_t(x2), q2_t(x2)) - alpha * logp2.unsqueeze(-1))
            x = torch.cat([b["o"], b["a"]], -1)
            q_loss = (q1(x) - target).pow(2).mean() + (q2(x) - target).pow(2).mean()
            q_opt.zero_grad()
            q_loss.backward()
            q_opt.step()
            a, logp = actor(b["o"])
            xa = torch.cat([b["o"], a], -1)
            actor_loss = (alpha * logp - torch.min(q1(xa), q2(xa)).squeeze(-1)).mean()
            actor_opt.zero_grad()
            actor_loss.backward()
            actor_opt.step()
            with torch.no_grad():
                for net, tgt in ((q1, q1_t), (q2, q2_t)):
                    for p, pt in zip(net.parameters(), tgt.parameters()):
                        pt.mul_(1 - tau).add_(tau * p)
    env.close()
    seconds = time.perf_counter() - t_start
    return {"updates": steps - warmup, "seconds": seconds, "updates_per_s": (steps - warmup) / seconds}


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--benchmark", default="pointmaze_medium")
    parser.add_argument("--steps", type=int, default=3000, help="plain loop env steps (UTD 1 after --warmup)")
    parser.add_argument("--warmup", type=int, default=500)
    parser.add_argument("--ours-env-steps", type=int, default=10000, help="egrpo-train algo=sac env steps")
    parser.add_argument("--out", type=Path)
    parser.add_argument("overrides", nargs="*", help="more egrpo-train overrides, e.g. online.collector=async")
    args = parser.parse_args()
    from loop_throughput import run_loop

    plain = plain_sac(args.benchmark, args.steps, args.warmup)
    print(f"plain SAC loop: {plain['updates_per_s']:.1f} updates/s ({plain['updates']} updates)", flush=True)
    import tempfile

    root = Path(tempfile.mkdtemp(prefix="plain-sac-"))
    ours, loop = run_loop([
        f"benchmark={args.benchmark}", "algo=sac", "preset=cpu", "seed=0", "progress=false",
        f"online.env_steps={args.ours_env_steps}", f"run_dir={root / 'pretrain'}", f"train_dir={root / 'train'}",
        *args.overrides,
    ])
    ours_rate = ours["env_steps_per_s"] * ours["utd"]  # updates/s of the loop after its warm-up
    result = {"plain": plain, "ours": ours, "ours_updates_per_s": ours_rate, "ratio": ours_rate / plain["updates_per_s"],
              "threads": torch.get_num_threads(), "overrides": args.overrides}
    print(f"egrpo-train algo=sac: {ours_rate:.1f} updates/s; ours / plain = {result['ratio']:.2f}")
    if args.out:
        args.out.write_text(json.dumps(result, indent=2))


if __name__ == "__main__":
    main()
