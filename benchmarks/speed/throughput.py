"""Per-algorithm speed at the cpu preset, each against a plain PyTorch loop of the same math, in one run.

    python benchmarks/speed/throughput.py                 # updates/s and env steps/s of every algorithm
    python benchmarks/speed/throughput.py --part updates  # or --part collect, or --part offline_rl

Updates: the algorithm's learner (``OnlineLearner`` with GuidedSACLoss or
torchrl's SACLoss, + ``RNDBonus``; ``GCSLLearner``; ``OnlineLearner`` with
``RISLoss``) on one fixed batch of 256, 2x256 networks, against the same
math in plain PyTorch (``online_throughput.PlainGuidedSAC`` / ``PlainRND``,
``PlainGCSL`` and ``PlainRIS`` here).
Algorithms with the same update share a row (HER only changes the buffer).

Collection: env steps/s of a TorchRL ``Collector`` over 8 batched PointMaze
medium envs with the algorithm's transforms (pi_h's subgoal or the final
goal, r_g from V when it is guided) and the tanh-Gaussian actor, against a
plain loop: gymnasium's ``SyncVectorEnv`` of the same 8 envs, the same pi_h
sampler and V called on tensors, and the actor's MLP.
"""

from __future__ import annotations

import argparse
import copy
import math

import gymnasium as gym
import numpy as np
import torch
from _timing import interleaved_rates  # benchmarks/ runs as scripts: its helpers import by name
from offline_rl_plain import PlainAWAC, PlainCQL, PlainIQL, PlainSPOT
from online_throughput import SIZES, SPEC, PlainGuidedSAC, _machine, random_batch
from tensordict import TensorDict
from torch import nn
from torch.func import functional_call
from torchrl.collectors import Collector
from torchrl.envs import Compose, TransformedEnv

from torchrl_egrpo.envs import ExplorationRewardTransform, SubgoalTransform, make_goal_env
from torchrl_egrpo.envs.goal_env import POINTMAZE_BENCHMARKS, MazeTaskWrapper, benchmark_layout
from torchrl_egrpo.envs.transforms import final_goal_policy
from torchrl_egrpo.learners.gcsl import GCSLLearner
from torchrl_egrpo.learners.offline import OfflineStage, PolicyConfig, ValueConfig
from torchrl_egrpo.learners.online import make_online_learner, offline_rl_learner
from torchrl_egrpo.modules.baselines import ActionVAE, LaplaceSubgoalNet, make_deterministic_actor
from torchrl_egrpo.modules.low_level import LowLevelConfig, make_low_level_networks, make_state_value_network
from torchrl_egrpo.modules.networks import mlp
from torchrl_egrpo.objectives import AWACLoss, CalQLLoss, CQLLoss, GoalIQLLoss, SPOTLoss
from torchrl_egrpo.objectives.ris import RISConfig
from torchrl_egrpo.objectives.rnd import RNDBonus

# algo -> (update kind, collection kind)
ALGOS = {
    "egrpo": ("guided SAC", "subgoal + r_g"),
    "egrpo_no_subgoal": ("guided SAC", "final goal + r_g"),
    "egrpo_no_guidance": ("SAC", "subgoal"),
    "sac": ("SAC", "final goal"),
    "sac_her": ("SAC", "final goal"),
    "sac_rnd": ("SAC + RND(s')", "final goal"),
    "explore": ("SAC + RND(s, a) on prior rows", "final goal"),
    "gcsl": ("GCSL", "final goal"),
    "ris": ("RIS", "final goal"),
    "iql": ("IQL", "final goal"),
    "pex": ("IQL", "final goal"),  # PEX's update is IQL's (its policy set acts, and is not timed here)
    "awac": ("AWAC", "final goal"),
    "cql": ("CQL", "final goal"),
    "cal_ql": ("Cal-QL", "final goal"),
    "spot": ("SPOT", "final goal"),
}


class PlainGCSL:
    """GCSLLearner's math in plain PyTorch: tanh-Gaussian NLL of the (clamped) stored action."""

    def __init__(self, hidden: int, depth: int, lr: float = 3e-4):
        self.actor = mlp(6, 4, hidden, depth, "relu")
        self.opt = torch.optim.Adam(self.actor.parameters(), lr=lr)

    def update(self, b) -> None:
        loc, scale = self.actor(torch.cat([b["observation"], b["subgoal"]], -1)).chunk(2, -1)
        scale = nn.functional.softplus(scale + math.log(math.e - 1)).clamp_min(1e-4)
        a = b["action"].clamp(-1 + 2e-3, 1 - 2e-3)
        u = torch.atanh(a)
        logp = torch.distributions.Normal(loc, scale).log_prob(u).sum(-1) - torch.log1p(-a.pow(2)).sum(-1)
        loss = -logp.mean()
        self.opt.zero_grad(set_to_none=True)
        loss.backward()
        self.opt.step()


class PlainRIS:
    """RISLoss's math in plain PyTorch: no-entropy TD target, KL to the subgoal prior, pi_H by AWR."""

    def __init__(self, hidden: int, depth: int, cfg: LowLevelConfig, ris: RISConfig):
        self.actor = mlp(6, 4, hidden, depth, "relu")
        self.actor_target = copy.deepcopy(self.actor).requires_grad_(False)
        self.qs = nn.ModuleList(mlp(8, 1, hidden, depth, "relu") for _ in range(2))
        self.q_targets = copy.deepcopy(self.qs).requires_grad_(False)
        self.subgoal = mlp(6, 8, ris.hidden, ris.depth, "relu")
        self.cfg, self.ris = cfg, ris
        self.opt = torch.optim.Adam(
            [
                {"params": self.actor.parameters(), "lr": cfg.actor_lr},
                {"params": self.qs.parameters(), "lr": cfg.critic_lr},
                {"params": self.subgoal.parameters(), "lr": ris.subgoal_lr},
            ]
        )

    @staticmethod
    def _gaussian(net, s, g):
        loc, scale = net(torch.cat([s, g], -1)).chunk(2, -1)
        return loc, nn.functional.softplus(scale + math.log(math.e - 1)).clamp_min(1e-4)

    @staticmethod
    def _log_prob(loc, scale, u):  # tanh-Gaussian log-density at a = tanh(u)
        correction = 2 * (math.log(2) - u - nn.functional.softplus(-2 * u))
        return (torch.distributions.Normal(loc, scale).log_prob(u) - correction).sum(-1)

    def _min_q(self, qs, s, a, g, frozen=False):
        x = torch.cat([s, a, g], -1)
        if frozen:
            vals = [functional_call(q, {k: v.detach() for k, v in q.named_parameters()}, (x,)) for q in qs]
        else:
            vals = [q(x) for q in qs]
        return torch.stack(vals).squeeze(-1).min(0).values

    @torch.no_grad()
    def _value(self, s, g):
        loc, _ = self._gaussian(self.actor, s, g)
        return self._min_q(self.qs, s, torch.tanh(loc), g).clamp(-1 / (1 - self.cfg.gamma), 0)

    def _cost(self, s, sg, g):
        return torch.maximum(self._value(s, sg[..., :2]).abs(), self._value(sg, g).abs())

    def update(self, b: TensorDict) -> None:
        s, g, a = b["observation"], b["subgoal"], b["action"]
        ns, ng = b["next", "observation"], b["next", "subgoal"]
        with torch.no_grad():
            loc, scale = self._gaussian(self.actor, ns, ng)
            na = torch.tanh(loc + scale * torch.randn_like(loc))
            keep = ~b["next", "terminated"].squeeze(-1)
            y = b["next", "reward"].squeeze(-1) + self.cfg.gamma * keep * self._min_q(self.q_targets, ns, na, ng)
        xa = torch.cat([s, a, g], -1)
        loss_q = sum((q(xa).squeeze(-1) - y).pow(2) for q in self.qs).mean()
        # pi_H: advantage-weighted regression onto shuffled batch states
        h_loc, h_log_scale = self.subgoal(torch.cat([s, g], -1)).chunk(2, -1)
        h_dist = torch.distributions.Laplace(h_loc, h_log_scale.clamp(-5, 2).exp())
        cand = s[torch.randperm(s.shape[0])]
        with torch.no_grad():
            w = torch.softmax((self._cost(s, h_loc, g) - self._cost(s, cand, g)) / self.ris.temperature, 0)
        loss_h = -(w * h_dist.log_prob(cand).sum(-1)).sum()
        # actor: alpha * KL(pi || target actor at imagined subgoals) - min Q
        loc, scale = self._gaussian(self.actor, s, g)
        u = loc + scale * torch.randn_like(loc)
        logp = self._log_prob(loc, scale, u)
        with torch.no_grad():
            sg = h_dist.sample((self.ris.num_subgoals,))
            p_loc, p_scale = self._gaussian(self.actor_target, s.expand_as(sg), sg[..., :2])
        n = self.ris.num_subgoals
        prior = torch.logsumexp(self._log_prob(p_loc, p_scale, u.expand(n, *u.shape)), 0) - math.log(n)
        prior = torch.logaddexp(prior, torch.full_like(prior, math.log(self.ris.epsilon)))
        loss_pi = (self.ris.kl_coef * (logp - prior) - self._min_q(self.qs, s, torch.tanh(u), g, frozen=True)).mean()
        self.opt.zero_grad(set_to_none=True)
        (loss_q + loss_h + loss_pi).backward()
        self.opt.step()
        with torch.no_grad():
            for targets, nets in ((self.q_targets, self.qs), (self.actor_target, self.actor)):
                for t, p in zip(targets.parameters(), nets.parameters()):
                    t.lerp_(p, self.cfg.polyak)


def bench_updates(
    n: int, windows: int, only_offline_rl: bool = False, only: list[str] | None = None
) -> dict[str, float]:
    batch, hidden, depth = SIZES["cpu"]
    cfg = LowLevelConfig(hidden=hidden, depth=depth)
    ris_cfg = LowLevelConfig(hidden=hidden, depth=depth, actor_lr=1e-4, critic_lr=1e-3)  # conf/algo/ris.yaml
    torch.manual_seed(0)
    b = random_batch(batch, torch.Generator().manual_seed(0))
    flag = torch.zeros(batch, 1, dtype=torch.bool)
    flag[batch // 2 :] = True
    b_prior = b.clone().set("optimistic", flag)
    nets = lambda: make_low_level_networks(4, 2, SPEC, cfg)  # noqa: E731
    kinds = {
        "guided SAC": (make_online_learner(*nets(), cfg), PlainGuidedSAC(hidden, depth, cfg), b),
        "SAC": (make_online_learner(*nets()[:2], None, cfg), PlainGuidedSAC(hidden, depth, cfg, guide=False), b),
        "SAC + RND(s')": (
            make_online_learner(*nets()[:2], None, cfg, rnd=RNDBonus([("next", "observation")], [4], coef=0.1)),
            PlainGuidedSAC(hidden, depth, cfg, guide=False, rnd="next_state", rnd_coef=0.1),
            b,
        ),
        "SAC + RND(s, a) on prior rows": (
            make_online_learner(*nets()[:2], None, cfg, rnd=RNDBonus(["observation", "action"], [4, 2], coef=0.5)),
            PlainGuidedSAC(hidden, depth, cfg, guide=False, rnd="state_action", rnd_coef=0.5),
            b_prior,
        ),
        "GCSL": (GCSLLearner(nets()[0]), PlainGCSL(hidden, depth), b),
        "RIS": (
            make_online_learner(
                *nets()[:2], None, ris_cfg, subgoal_net=LaplaceSubgoalNet(4, 2), ris=RISConfig(), goal_dims=[0, 1]
            ),
            PlainRIS(hidden, depth, ris_cfg, RISConfig()),
            b,
        ),
    }
    if only_offline_rl:
        kinds = {}
    kinds.update(offline_rl_kinds(hidden, depth, b))
    if only:
        unknown = set(only) - set(kinds)
        if unknown:
            raise SystemExit(f"unknown --kinds {sorted(unknown)}; known: {list(kinds)}")
        kinds = {k: v for k, v in kinds.items() if k in only}
    variants = {}
    for kind, (ours, plain, data) in kinds.items():
        # the learners add their bonus to the batch's reward in place: give each call its own copy
        variants[f"{kind} | ours"] = lambda o=ours, d=data: o.update(d.clone())
        variants[f"{kind} | plain"] = lambda p=plain, d=data: p.update(d.clone())
    med = interleaved_rates(variants, n, windows)
    print(f"# updates at the cpu preset: batch {batch}, {depth}x{hidden} ReLU+LN actor and critics; {_machine()}")
    print("| update | algorithms | ours updates/s | plain PyTorch updates/s | ratio |")
    print("| --- | --- | --- | --- | --- |")
    out = {}
    for kind in kinds:
        ours, plain = med[f"{kind} | ours"], med[f"{kind} | plain"]
        algos = ", ".join(a for a, (u, _) in ALGOS.items() if u == kind)
        print(f"| {kind} | {algos} | {ours:.1f} | {plain:.1f} | {ours / plain:.2f} |")
        out[kind] = ours / plain
    return out


def offline_rl_kinds(hidden: int, depth: int, b: TensorDict) -> dict:
    """The offline-to-online baselines' learners (their algo yamls' settings) and plain versions, on batch ``b``."""
    cfg = LowLevelConfig(hidden=hidden, depth=depth, actor_lr=3e-4, critic_lr=3e-4)
    cql_cfg = LowLevelConfig(hidden=hidden, depth=depth, actor_lr=1e-4, critic_lr=3e-4, fixed_alpha=False, alpha=1.0)
    nets = lambda c: make_low_level_networks(4, 2, SPEC, c)[:2]  # noqa: E731
    cql = dict(cql_alpha=5.0, lagrange=True, target_gap=0.8, num_actions=10)
    b_cal = b.clone().set(
        "return_lower_bound", -50 * torch.rand(b.shape[0], 1, generator=torch.Generator().manual_seed(1))
    )
    spot_actor = make_deterministic_actor(4, 2, SPEC, hidden=hidden, depth=depth)
    spot_loss = SPOTLoss(spot_actor, nets(cql_cfg)[1], ActionVAE(4, 2, 2, hidden=750), action_spec=SPEC, lam=0.05,
                         density_updates=0)
    sac_like = lambda c, cls, **kw: cls(*nets(c), action_spec=SPEC, loss_function="l2", **kw)  # noqa: E731
    iql = GoalIQLLoss(*nets(cfg), make_state_value_network(4, 2, cfg), expectile=0.9, temperature=10.0)
    return {
        "IQL": (offline_rl_learner(iql, cfg), PlainIQL(hidden, depth, cfg), b),
        "AWAC": (offline_rl_learner(sac_like(cfg, AWACLoss, lam=0.1), cfg), PlainAWAC(hidden, depth, cfg), b),
        "CQL": (offline_rl_learner(sac_like(cql_cfg, CQLLoss, **cql), cql_cfg), PlainCQL(hidden, depth, cql_cfg), b),
        "Cal-QL": (offline_rl_learner(sac_like(cql_cfg, CalQLLoss, **cql), cql_cfg),
                   PlainCQL(hidden, depth, cql_cfg, calibrated=True), b_cal),
        "SPOT": (offline_rl_learner(spot_loss, cql_cfg), PlainSPOT(hidden, depth, cql_cfg), b),
    }


def _stage(benchmark: str) -> OfflineStage:
    from pretrain_throughput import synthetic_maze_data

    return OfflineStage.build(
        synthetic_maze_data(20_000),
        ValueConfig(hidden=256, depth=3, obs_dims=[0, 1]),
        PolicyConfig(hidden=256, depth=2, obs_dims=[0, 1]),
        batch_size=64,
        success_threshold=0.5,
        seed=0,
    )  # (random weights: only the time matters)


class PlainCollect:
    """gymnasium SyncVectorEnv + the same pi_h sampler / V / actor MLP called on tensors."""

    def __init__(
        self, benchmark: str, num_envs: int, stage: OfflineStage | None, subgoal: bool, guide: bool, actor_mlp
    ):
        import gymnasium_robotics  # noqa: F401

        layout = benchmark_layout(benchmark)
        _, env_id, steps = POINTMAZE_BENCHMARKS[benchmark]

        def make(i):
            return lambda: MazeTaskWrapper(
                gym.make(
                    env_id, maze_map=layout.maze_map, continuing_task=False, reset_target=False, max_episode_steps=steps
                ),
                list(layout.eval_tasks),
                i,
            )

        self.env = gym.vector.SyncVectorEnv([make(i) for i in range(num_envs)])
        self.obs, _ = self.env.reset(seed=0)
        self.stage, self.subgoal, self.guide, self.actor = stage, subgoal, guide, actor_mlp
        self.value = stage.value_loss.frozen_value().module if guide else None

    @torch.no_grad()
    def step(self, n: int) -> None:
        for _ in range(n):
            o = torch.as_tensor(self.obs["observation"], dtype=torch.float32)
            g = torch.as_tensor(self.obs["desired_goal"], dtype=torch.float32)
            sg = self.stage.policy.sample(o, g).mean(-2) if self.subgoal else g
            loc = self.actor(torch.cat([o, sg], -1))[..., :2]
            self.obs, _, _, _, _ = self.env.step(torch.tanh(loc).numpy().astype(np.float64))
            if self.guide:
                o2 = torch.as_tensor(self.obs["observation"], dtype=torch.float32)
                torch.tanh(0.5 * (self.value(o2, sg) - self.value(o, sg)))


def bench_collect(benchmark: str, num_envs: int, frames: int, batches: int, windows: int) -> dict[str, float]:
    stage = _stage(benchmark)
    cfg = LowLevelConfig(hidden=256, depth=2)
    kinds = {
        "subgoal + r_g": (True, True),
        "final goal + r_g": (False, True),
        "subgoal": (True, False),
        "final goal": (False, False),
    }
    variants, collectors = {}, []
    for kind, (subgoal, guide) in kinds.items():
        transforms = [SubgoalTransform(stage.policy if subgoal else final_goal_policy())]
        if guide:
            transforms.append(ExplorationRewardTransform(stage.value_loss.frozen_value()))
        env = TransformedEnv(make_goal_env(benchmark, num_envs=num_envs, seed=0), Compose(*transforms))
        actor = make_low_level_networks(4, 2, SPEC, cfg)[0]
        c = Collector(env, actor, frames_per_batch=frames, total_frames=-1, auto_register_policy_transforms=False)
        collectors.append(c)
        it = iter(c)
        variants[f"{kind} | ours"] = lambda it=it: next(it)
        plain = PlainCollect(benchmark, num_envs, stage, subgoal, guide, mlp(6, 4, 256, 2, "relu"))
        variants[f"{kind} | plain"] = lambda p=plain: p.step(frames // num_envs)
    med = interleaved_rates(variants, batches, windows, warmup=1)
    print(f"# collection: {num_envs} {benchmark} envs, {frames} frames per batch, pi_h M=32 every step; {_machine()}")
    print("| low-level goal | algorithms | ours env steps/s | plain loop env steps/s | ratio |")
    print("| --- | --- | --- | --- | --- |")
    out = {}
    for kind in kinds:
        ours, plain = med[f"{kind} | ours"] * frames, med[f"{kind} | plain"] * frames
        algos = ", ".join(a for a, (_, c) in ALGOS.items() if c == kind)
        print(f"| {kind} | {algos} | {ours:.0f} | {plain:.0f} | {ours / plain:.2f} |")
        out[kind] = ours / plain
    for c in collectors:
        c.shutdown()
    return out


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    p.add_argument("--part", choices=["updates", "offline_rl", "collect", "all"], default="all",
                   help="offline_rl: the updates of the offline-to-online baselines only")
    p.add_argument("--benchmark", default="pointmaze_medium")
    p.add_argument("--windows", type=int, default=5)
    p.add_argument("--updates", type=int, default=30, help="updates per timing window")
    p.add_argument("--kinds", nargs="+", help="only these updates (the table's first column, e.g. AWAC IQL)")
    args = p.parse_args()
    if args.part in ("updates", "offline_rl", "all"):
        bench_updates(args.updates, args.windows, only_offline_rl=args.part == "offline_rl", only=args.kinds)
    if args.part in ("collect", "all"):
        bench_collect(args.benchmark, 8, 160, 2, args.windows)


if __name__ == "__main__":
    main()
