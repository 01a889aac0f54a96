"""Online-stage speed, side by side in one process.

``--part loss``: updates/s of ``OnlineLearner`` (GuidedSACLoss + Adam + Polyak)
against a plain PyTorch loop of the same math: tanh-Gaussian actor, twin
critics with Polyak targets, SAC v2 TD target with the entropy term, the
guiding critic regressed on r_g, actor objective alpha log pi - (min Q + c Q_g)
through detached critics, one Adam over both groups. Same batch for both.

``--part collect``: env steps/s of a ``torchrl.collectors.Collector`` over 8
batched PointMaze envs with both EGR-PO transforms (pi_h subgoal every step,
M samples; r_g from V) against the same collector and env without them (the
low-level policy then reads the final goal instead of the subgoal).

    python benchmarks/speed/online_throughput.py --part loss --size cpu
    python benchmarks/speed/online_throughput.py --part loss --size paper
    python benchmarks/speed/online_throughput.py --part collect                     # official: M=32, every step
    python benchmarks/speed/online_throughput.py --part collect --interval 5 --num-samples 8
"""

from __future__ import annotations

import argparse
import copy
import math
import platform
import statistics

import torch
from _timing import (
    interleaved_rates,
    interleaved_samples,
    window_ratios,
)  # benchmarks/ runs as scripts: its helpers import by name
from pretrain_throughput import use_torch_mish
from tensordict import TensorDict
from torch import nn
from torch.func import functional_call
from torchrl.collectors import Collector
from torchrl.data import Bounded
from torchrl.envs import Compose, TransformedEnv

from torchrl_egrpo.envs import ExplorationRewardTransform, SubgoalTransform, make_goal_env
from torchrl_egrpo.learners.offline import OfflineStage, PolicyConfig, ValueConfig
from torchrl_egrpo.learners.online import make_online_learner
from torchrl_egrpo.modules.low_level import LowLevelConfig, make_low_level_networks
from torchrl_egrpo.modules.networks import mlp

SIZES = {"cpu": (256, 256, 2), "paper": (1024, 512, 3)}  # batch, hidden, depth (as the presets)
SPEC = Bounded(-1.0, 1.0, shape=(2,))


def random_batch(n: int, g: torch.Generator) -> TensorDict:
    r = lambda *s: torch.randn(*s, generator=g)  # noqa: E731
    return TensorDict(
        {
            "observation": r(n, 4),
            "subgoal": r(n, 2),
            "behavior_subgoal": r(n, 2),  # the subgoal in force when the step was collected (Q_g's goal)
            "action": torch.rand(n, 2, generator=g) * 2 - 1,
            "next": {
                "observation": r(n, 4),
                "subgoal": r(n, 2),
                "reward": -torch.ones(n, 1),
                "done": torch.zeros(n, 1, dtype=torch.bool),
                "terminated": torch.zeros(n, 1, dtype=torch.bool),
                "guide_reward": torch.tanh(r(n, 1)),
            },
        },
        [n],
    )


class PlainRND:
    """RNDBonus's math in plain PyTorch: bonus = coef * clamp(err / running std, 5), predictor MSE on 25%."""

    def __init__(self, in_dim: int, coef: float, hidden: int = 256, depth: int = 2, features: int = 64):
        self.predictor = mlp(in_dim, features, hidden, depth, "relu", layer_norm=False)
        self.target = mlp(in_dim, features, hidden, depth, "relu", layer_norm=False).requires_grad_(False)
        self.coef, self.mean, self.var, self.count = coef, torch.zeros(()), torch.ones(()), torch.tensor(1e-4)

    @torch.no_grad()
    def bonus(self, x: torch.Tensor) -> torch.Tensor:
        err = (self.predictor(x) - self.target(x)).pow(2).mean(-1)
        n, m, v = err.numel(), err.mean(), err.var(unbiased=False)  # Welford merge of the batch
        delta, total = m - self.mean, self.count + n
        self.var = (self.var * self.count + v * n + delta.pow(2) * self.count * n / total) / total
        self.mean, self.count = self.mean + delta * n / total, total
        return self.coef * (err / self.var.clamp_min(1e-8).sqrt()).clamp_max(5.0)

    def loss(self, x: torch.Tensor) -> torch.Tensor:
        err = (self.predictor(x) - self.target(x)).pow(2).mean(-1)
        mask = torch.rand_like(err) < 0.25
        return (err * mask).sum() / mask.sum().clamp_min(1)


class PlainGuidedSAC:
    """GuidedSACLoss's math in plain PyTorch: nn.Sequential nets, no TensorDict, no vmap.

    ``guide=False``: plain SAC (the baselines). ``rnd``: an RND bonus on the
    next state (``"next_state"``) or on (s, a) for the rows flagged
    ``optimistic`` with the predictor trained on the others (``"state_action"``, ExPLORe).
    """

    def __init__(
        self,
        hidden: int,
        depth: int,
        cfg: LowLevelConfig,
        guide: bool = True,
        rnd: str | None = None,
        rnd_coef: float = 0.1,
    ):
        self.actor = mlp(6, 4, hidden, depth, "relu")
        self.qs = nn.ModuleList(mlp(8, 1, hidden, depth, "relu") for _ in range(2))
        self.q_targets = copy.deepcopy(self.qs).requires_grad_(False)
        self.guide = mlp(8, 1, hidden, depth, "relu") if guide else None
        self.rnd = None if rnd is None else (rnd, PlainRND(4 if rnd == "next_state" else 6, rnd_coef))
        self.cfg, self.updates = cfg, 0
        critics = [*self.qs.parameters(), *(self.guide.parameters() if guide else [])]
        groups = [{"params": self.actor.parameters(), "lr": cfg.actor_lr}, {"params": critics, "lr": cfg.critic_lr}]
        if self.rnd is not None:
            groups.append({"params": self.rnd[1].predictor.parameters(), "lr": 1e-4})
        self.opt = torch.optim.Adam(groups)

    def policy(self, s, g):
        loc, scale = self.actor(torch.cat([s, g], -1)).chunk(2, -1)
        scale = nn.functional.softplus(scale + math.log(math.e - 1)).clamp_min(1e-4)  # torchrl's biased softplus
        u = loc + scale * torch.randn_like(loc)
        a = torch.tanh(u)
        logp = torch.distributions.Normal(loc, scale).log_prob(u).sum(-1) - (
            2 * (math.log(2) - u - nn.functional.softplus(-2 * u))
        ).sum(-1)
        return a, logp

    def update(self, b: TensorDict) -> None:
        s, g, a = b["observation"], b["subgoal"], b["action"]
        ns, ng = b["next", "observation"], b["next", "subgoal"]
        alpha, gamma = self.cfg.alpha, self.cfg.gamma
        reward, loss_rnd = b["next", "reward"].squeeze(-1), 0.0
        if self.rnd is not None:
            kind, rnd = self.rnd
            x = ns if kind == "next_state" else torch.cat([s, a], -1)
            if kind == "next_state":
                reward, loss_rnd = reward + rnd.bonus(x), rnd.loss(x)
            else:
                flag = b["optimistic"].squeeze(-1)
                reward, loss_rnd = reward + rnd.bonus(x) * flag, rnd.loss(x[~flag])
        with torch.no_grad():
            na, nlogp = self.policy(ns, ng)
            x = torch.cat([ns, na, ng], -1)
            nq = torch.stack([q(x) for q in self.q_targets]).squeeze(-1) - alpha * nlogp
            y = reward + gamma * (~b["next", "terminated"].squeeze(-1)) * nq.min(0).values
        xa = torch.cat([s, a, g], -1)
        loss_q = sum((q(xa).squeeze(-1) - y).pow(2) for q in self.qs).mean()
        pa, logp = self.policy(s, g)
        xp = torch.cat([s, pa, g], -1)
        frozen = lambda m: {k: v.detach() for k, v in m.named_parameters()}  # noqa: E731
        q_pi = torch.stack([functional_call(q, frozen(q), (xp,)) for q in self.qs]).squeeze(-1).min(0).values
        loss_g, objective = 0.0, q_pi
        if self.guide is not None:
            loss_g = (self.guide(xa).squeeze(-1) - b["next", "guide_reward"].squeeze(-1)).pow(2).mean()
            c = max(self.cfg.guide_coef_min, 1 - self.updates / self.cfg.guide_decay)
            objective = q_pi + c * functional_call(self.guide, frozen(self.guide), (xp,)).squeeze(-1)
        loss_pi = (alpha * logp - objective).mean()
        self.opt.zero_grad(set_to_none=True)
        (loss_q + loss_g + loss_pi + loss_rnd).backward()
        self.opt.step()
        with torch.no_grad():
            for t, q in zip(self.q_targets.parameters(), self.qs.parameters()):
                t.lerp_(q, self.cfg.polyak)
        self.updates += 1


def bench_loss(size: str, n: int, windows: int) -> None:
    batch, hidden, depth = SIZES[size]
    cfg = LowLevelConfig(hidden=hidden, depth=depth)
    torch.manual_seed(0)
    learner = make_online_learner(*make_low_level_networks(4, 2, SPEC, cfg), cfg)
    vmapped = make_online_learner(*make_low_level_networks(4, 2, SPEC, cfg), cfg)
    vmapped.loss.ensemble_critics = False  # SACLoss's own vmap over the twin critics
    vmapped.loss._make_vmap()
    plain = PlainGuidedSAC(hidden, depth, cfg)
    b = random_batch(batch, torch.Generator().manual_seed(0))
    variants = {
        "plain PyTorch": lambda: plain.update(b),
        "torchrl_egrpo OnlineLearner (default: critics by ensemble_forward)": lambda: learner.update(b),
        "torchrl_egrpo OnlineLearner (ensemble_critics=False: SACLoss's vmap)": lambda: vmapped.update(b),
    }
    samples = interleaved_samples(variants, n, windows)
    med = {k: statistics.median(v) for k, v in samples.items()}
    ratios = window_ratios(samples, "plain PyTorch")
    print(
        f"# GuidedSACLoss update, {size} size: batch {batch}, actor / 2 critics / Q_g {depth}x{hidden} ReLU+LN; {_machine()}"
    )
    print("| variant | updates/s (median) | ratio of medians | median ratio within a window |")
    print("| --- | --- | --- | --- |")
    for name, r in med.items():
        print(f"| {name} | {r:.1f} | {r / med['plain PyTorch']:.2f} | {ratios[name]:.2f} |")


def bench_collect(
    num_envs: int, frames_per_batch: int, batches: int, windows: int, num_samples: int, interval: int
) -> None:
    from torchrl_egrpo.data.datasets import load_observations

    try:
        data = load_observations("egrpo/pointmaze/umaze-diverse-tiny-v0")
    except Exception:  # no dataset here: pi_h and V are only timed, random weights do as well
        from pretrain_throughput import synthetic_maze_data

        data = synthetic_maze_data(20_000)
    stage = OfflineStage.build(
        data, ValueConfig(hidden=256, depth=3, obs_dims=[0, 1]),
        PolicyConfig(hidden=256, depth=2, obs_dims=[0, 1]),
        batch_size=64, success_threshold=0.5, seed=0, num_samples=num_samples,
    )
    cfg = LowLevelConfig(hidden=256, depth=2)
    guided = TransformedEnv(
        make_goal_env("pointmaze_umaze", num_envs=num_envs, seed=0),
        Compose(
            SubgoalTransform(stage.policy, subgoal_interval=interval),
            ExplorationRewardTransform(stage.value_loss.frozen_value()),
        ),
    )
    # the same, with torch.nn.Mish in pi_h's denoiser instead of ours (what the one-exp Mish saves)
    torch_mish_policy = copy.deepcopy(stage.policy)
    use_torch_mish(torch_mish_policy)
    guided_torch_mish = TransformedEnv(
        make_goal_env("pointmaze_umaze", num_envs=num_envs, seed=0),
        Compose(
            SubgoalTransform(torch_mish_policy, subgoal_interval=interval),
            ExplorationRewardTransform(stage.value_loss.frozen_value()),
        ),
    )
    plain = make_goal_env("pointmaze_umaze", num_envs=num_envs, seed=0)
    actor = make_low_level_networks(4, 2, SPEC, cfg)[0]
    actor_final_goal = make_low_level_networks(4, 2, SPEC, cfg, goal_key="desired_goal")[0]
    collectors = {
        "Collector, no transforms": Collector(
            plain,
            actor_final_goal,
            frames_per_batch=frames_per_batch,
            total_frames=-1,
            auto_register_policy_transforms=False,
        ),
        "Collector + SubgoalTransform + ExplorationRewardTransform": Collector(
            guided, actor, frames_per_batch=frames_per_batch, total_frames=-1, auto_register_policy_transforms=False
        ),
        "the same, torch.nn.Mish in pi_h": Collector(
            guided_torch_mish,
            actor,
            frames_per_batch=frames_per_batch,
            total_frames=-1,
            auto_register_policy_transforms=False,
        ),
    }
    iters = {k: iter(c) for k, c in collectors.items()}
    med = interleaved_rates({k: (lambda it=it: next(it)) for k, it in iters.items()}, batches, windows)
    sub = guided.transform[0]
    print(
        f"# collection: {num_envs} batched PointMaze UMaze envs (SerialEnv), {frames_per_batch} frames per batch, pi_h M={num_samples} every {interval} steps; {_machine()}"
    )
    print("| variant | env steps/s | ratio to no transforms |")
    print("| --- | --- | --- |")
    base = med["Collector, no transforms"]
    for name, r in med.items():
        print(f"| {name} | {r * frames_per_batch:.0f} | {r / base:.2f} |")
    print(f"pi_h queries: {sub.num_queries}, {sub.query_seconds / max(sub.num_queries, 1) * 1e6:.1f} us per state")
    for c in collectors.values():
        c.shutdown()


def _machine() -> str:
    return f"{platform.machine()}, torch {torch.__version__}, {torch.get_num_threads()} threads"


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--part", choices=["loss", "collect"], default="loss")
    parser.add_argument("--size", choices=sorted(SIZES), default="cpu")
    parser.add_argument("--windows", type=int, default=5)
    parser.add_argument("--updates", type=int, default=None, help="updates per timing window (loss)")
    parser.add_argument("--num-samples", type=int, default=32, help="pi_h samples per query (collect)")
    parser.add_argument("--interval", type=int, default=1, help="subgoal_interval (collect; official 1)")
    args = parser.parse_args()
    if args.part == "loss":
        bench_loss(args.size, args.updates or (40 if args.size == "cpu" else 6), args.windows)
    else:
        bench_collect(8, 160, 4, args.windows, args.num_samples, args.interval)


if __name__ == "__main__":
    main()
