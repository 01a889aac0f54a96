"""Updates per second of the offline-to-online baselines' losses at the cpu preset, with the networks' sizes
of their references beside ours, side by side in one process (one thread by default), with each update's
FLOPs (torch's profiler, ``with_flops``: its matmuls') and the rate the machine's measured matmul throughput allows.

    OMP_NUM_THREADS=1 python benchmarks/speed/offline_rl_rates.py            # the table
    OMP_NUM_THREADS=1 python benchmarks/speed/offline_rl_rates.py --out benchmarks/results/offline_rl_rates.csv

What it sizes: whether a baseline's offline phase and online run fit a run of 2.5 hours on one core. The
variants: IQL (2 x 256, ours = CORL's); CQL and Cal-QL with our critics (2 x 256, the preset's, as every
method gets), with CORL's CQL networks (critic 5 x 256, actor 3 x 256) and with the official Cal-QL's
(critic 4 x 256, actor 2 x 256); SPOT's VAE alone (its density phase: 2 x 750, SPOT's and CORL's) and its TD3 updates (the actor every
second one, with the frozen VAE's penalty). The batch
is PointMaze's (4-d states, 2-d goals and actions), 256 rows, random (the update's cost does not depend on
the values).
"""

from __future__ import annotations

import argparse
import csv
import statistics
import sys
from pathlib import Path

import torch
from tensordict import TensorDict
from torch.profiler import ProfilerActivity, profile
from torchrl.data import Bounded

sys.path.insert(0, str(Path(__file__).parent))
from _timing import interleaved_samples  # noqa: E402

from torchrl_egrpo.learners.online import offline_rl_learner  # noqa: E402
from torchrl_egrpo.modules.baselines import ActionVAE, make_deterministic_actor  # noqa: E402
from torchrl_egrpo.modules.low_level import LowLevelConfig, make_low_level_networks, make_state_value_network  # noqa: E402
from torchrl_egrpo.objectives.cql import CalQLLoss, CQLLoss  # noqa: E402
from torchrl_egrpo.objectives.iql import GoalIQLLoss  # noqa: E402
from torchrl_egrpo.objectives.spot import SPOTLoss  # noqa: E402

OBS, GOAL, ACT, BATCH = 4, 2, 2, 256
SPEC = Bounded(-torch.ones(ACT), torch.ones(ACT), (ACT,))


def batch(n: int = BATCH) -> TensorDict:
    obs, goal = torch.randn(n, OBS), torch.randn(n, GOAL)
    done = torch.rand(n, 1) < 0.1
    return TensorDict({
        "observation": obs, "subgoal": goal, "action": torch.rand(n, ACT) * 1.8 - 0.9,
        "return_lower_bound": -torch.rand(n, 1) * 50,
        "next": {"observation": obs + 0.1, "subgoal": goal, "reward": done.float() - 1, "done": done,
                 "terminated": done},
    }, [n])


def networks(actor_depth: int, critic_depth: int, hidden: int = 256):
    actor = make_low_level_networks(OBS, GOAL, SPEC, LowLevelConfig(hidden=hidden, depth=actor_depth))[0]
    qnet = make_low_level_networks(OBS, GOAL, SPEC, LowLevelConfig(hidden=hidden, depth=critic_depth))[1]
    return actor, qnet


def learners() -> dict:
    low = LowLevelConfig(hidden=256, depth=2, actor_lr=3e-4, critic_lr=3e-4, fixed_alpha=False, alpha=1.0)
    out = {}
    actor, qnet = networks(2, 2)
    value = make_state_value_network(OBS, GOAL, low)
    out["IQL (2 x 256)"] = offline_rl_learner(GoalIQLLoss(actor, qnet, value), low)
    for name, cls, (a, c) in (("CQL, ours (2 x 256)", CQLLoss, (2, 2)),
                              ("CQL, CORL's (critic 5 x 256, actor 3 x 256)", CQLLoss, (3, 5)),
                              ("Cal-QL, ours (2 x 256)", CalQLLoss, (2, 2)),
                              ("Cal-QL, official (critic 4 x 256, actor 2 x 256)", CalQLLoss, (2, 4))):
        actor, qnet = networks(a, c)
        out[name] = offline_rl_learner(cls(actor, qnet, action_spec=SPEC, reward_scale=10.0, reward_bias=5.0), low)
    actor = make_deterministic_actor(OBS, GOAL, SPEC, hidden=256, depth=2, act="relu")
    vae = ActionVAE(OBS, GOAL, ACT, hidden=750)
    spot = SPOTLoss(actor, networks(2, 2)[1], vae, action_spec=SPEC, density_updates=10**9)
    out["SPOT's VAE (2 x 750)"] = offline_rl_learner(spot, low)
    actor = make_deterministic_actor(OBS, GOAL, SPEC, hidden=256, depth=2, act="relu")
    spot = SPOTLoss(actor, networks(2, 2)[1], ActionVAE(OBS, GOAL, ACT, hidden=750), action_spec=SPEC)
    out["SPOT's TD3 (2 x 256, the VAE's penalty)"] = offline_rl_learner(spot, low)
    return out


def matmul_gflops(n: int = 256, reps: int = 200) -> float:
    """The machine's fp32 matmul throughput at the update's sizes (256 x 256 by 256 x 256), GFLOP/s."""
    a, b = torch.randn(n, n), torch.randn(n, n)
    rates = []
    for _ in range(5):
        rate = interleaved_samples({"mm": lambda: a @ b}, reps, 1, warmup=10)["mm"][0]
        rates.append(rate * 2 * n**3 / 1e9)
    return statistics.median(rates)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--calls", type=int, default=8, help="updates per timing window")
    parser.add_argument("--windows", type=int, default=5)
    parser.add_argument("--out", type=Path, default=None, help="write the table as CSV")
    args = parser.parse_args()
    torch.manual_seed(0)
    data = batch()
    runs = learners()
    flops = {}
    for name, learner in runs.items():
        # torch's profiler counts the matmuls' FLOPs (FlopCounterMode's module tracker cannot walk TensorDictModules)
        with profile(activities=[ProfilerActivity.CPU], with_flops=True) as prof:
            learner.update(data.clone())
        flops[name] = sum(e.flops for e in prof.key_averages() if e.flops)
    samples = interleaved_samples({k: (lambda lr=lr: lr.update(data.clone())) for k, lr in runs.items()},
                                  args.calls, args.windows)
    peak = matmul_gflops()
    rows = []
    print(f"torch threads: {torch.get_num_threads()}; 256 x 256 matmul: {peak:.1f} GFLOP/s")
    print(f"{'loss':<52} {'updates/s':>10} {'GFLOP/update':>13} {'limit/s':>8} {'h per 10k':>9}")
    for name, rates in samples.items():
        rate = statistics.median(rates)
        gflop = flops[name] / 1e9
        rows.append({"loss": name, "updates_per_s": round(rate, 2), "gflop_per_update": round(gflop, 3),
                     "matmul_limit_per_s": round(peak / gflop, 2), "hours_per_10k_updates": round(1e4 / rate / 3600, 2),
                     "matmul_gflops": round(peak, 1), "threads": torch.get_num_threads()})
        print(f"{name:<52} {rate:>10.2f} {gflop:>13.3f} {peak / gflop:>8.2f} {1e4 / rate / 3600:>9.2f}")
    if args.out is not None:
        args.out.parent.mkdir(parents=True, exist_ok=True)
        with open(args.out, "w", newline="") as f:
            writer = csv.DictWriter(f, fieldnames=list(rows[0]))
            writer.writeheader()
            writer.writerows(rows)
        print(f"wrote {args.out}")


if __name__ == "__main__":
    main()
