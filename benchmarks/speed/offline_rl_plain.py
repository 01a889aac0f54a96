"""The offline-to-online baselines' updates in plain PyTorch (nn.Sequential nets, no TensorDict, no vmap), for
``throughput.py``: the same math as IQL (torchrl's IQLLoss), AWAC, CQL / Cal-QL and SPOT here; PEX's update is
IQL's. Each ``update(batch)`` is one optimiser step on a cpu-preset batch, targets included."""

from __future__ import annotations

import copy
import math

import torch
from online_throughput import PlainGuidedSAC
from torch import nn
from torch.func import functional_call

from torchrl_egrpo.modules.networks import mlp


def _frozen(m: nn.Module) -> dict:
    return {k: v.detach() for k, v in m.named_parameters()}


def _tanh_normal_logp(loc, scale, a, eps=1e-6):
    u = torch.atanh(a.clamp(-1 + eps, 1 - eps))
    return (
        torch.distributions.Normal(loc, scale).log_prob(u) - 2 * (math.log(2) - u - nn.functional.softplus(-2 * u))
    ).sum(-1)


class _Critics(PlainGuidedSAC):
    """The actor, twin critics and targets of PlainGuidedSAC, without its guide."""

    def __init__(self, hidden, depth, cfg, extra_params=()):
        super().__init__(hidden, depth, cfg, guide=False)
        self.opt = torch.optim.Adam([{"params": self.actor.parameters(), "lr": cfg.actor_lr},
                                     {"params": [*self.qs.parameters(), *extra_params], "lr": cfg.critic_lr}])

    def q_all(self, qs, s, a, g, frozen=False):
        x = torch.cat([s, a, g], -1)
        vals = [functional_call(q, _frozen(q), (x,)) if frozen else q(x) for q in qs]
        return torch.stack(vals).squeeze(-1)

    def dist(self, s, g):
        loc, scale = self.actor(torch.cat([s, g], -1)).chunk(2, -1)
        return loc, nn.functional.softplus(scale + math.log(math.e - 1)).clamp_min(1e-4)

    def step(self, loss):
        self.opt.zero_grad(set_to_none=True)
        loss.backward()
        self.opt.step()
        with torch.no_grad():
            for t, q in zip(self.q_targets.parameters(), self.qs.parameters()):
                t.lerp_(q, self.cfg.polyak)


class PlainIQL(_Critics):
    def __init__(self, hidden, depth, cfg, expectile=0.9, beta=10.0):
        self.value = mlp(6, 1, hidden, depth, "relu")
        super().__init__(hidden, depth, cfg, extra_params=list(self.value.parameters()))
        self.expectile, self.beta = expectile, beta

    def update(self, b):
        s, g, a, ns, ng = b["observation"], b["subgoal"], b["action"], b["next", "observation"], b["next", "subgoal"]
        q_t = self.q_all(self.q_targets, s, a, g).min(0).values
        v = self.value(torch.cat([s, g], -1)).squeeze(-1)
        diff = q_t - v
        loss_v = (torch.where(diff > 0, self.expectile, 1 - self.expectile) * diff.pow(2)).mean()
        with torch.no_grad():
            y = b["next", "reward"].squeeze(-1) + self.cfg.gamma * (~b["next", "terminated"].squeeze(-1)) * functional_call(
                self.value, _frozen(self.value), (torch.cat([ns, ng], -1),)).squeeze(-1)
        loss_q = (self.q_all(self.qs, s, a, g) - y).pow(2).sum(0).mean()
        w = torch.exp(self.beta * (q_t - v).detach()).clamp_max(100.0)
        loss_pi = -(w * _tanh_normal_logp(*self.dist(s, g), a)).mean()
        self.step(loss_v + loss_q + loss_pi)


class PlainAWAC(_Critics):
    def __init__(self, hidden, depth, cfg, lam=0.1):
        super().__init__(hidden, depth, cfg)
        self.lam = lam

    def update(self, b):
        s, g, a, ns, ng = b["observation"], b["subgoal"], b["action"], b["next", "observation"], b["next", "subgoal"]
        with torch.no_grad():
            na, _ = self.policy(ns, ng)
            y = b["next", "reward"].squeeze(-1) + self.cfg.gamma * (~b["next", "terminated"].squeeze(-1)) * self.q_all(
                self.q_targets, ns, na, ng).min(0).values
            pa, _ = self.policy(s, g)
            adv = self.q_all(self.qs, s, a, g).min(0).values - self.q_all(self.qs, s, pa, g).min(0).values
            w = torch.exp(adv / self.lam).clamp_max(100.0)
        loss_q = (self.q_all(self.qs, s, a, g) - y).pow(2).sum(0).mean()
        loss_pi = -(w * _tanh_normal_logp(*self.dist(s, g), a)).mean()
        self.step(loss_q + loss_pi)


class PlainCQL(_Critics):
    """CQL (Lagrange, max backup, importance-sampled 3N logsumexp at s, the gap clipped); ``calibrated``: Cal-QL."""

    def __init__(self, hidden, depth, cfg, n=10, cql_alpha=5.0, target_gap=0.8, calibrated=False):
        self.log_alpha_prime = nn.Parameter(torch.zeros(()))
        self.log_alpha = nn.Parameter(torch.zeros(()))
        super().__init__(hidden, depth, cfg, extra_params=[self.log_alpha_prime])
        self.opt.add_param_group({"params": [self.log_alpha], "lr": cfg.actor_lr})
        self.n, self.cql_alpha, self.target_gap, self.calibrated = n, cql_alpha, target_gap, calibrated

    def update(self, b):
        s, g, a, ns, ng = b["observation"], b["subgoal"], b["action"], b["next", "observation"], b["next", "subgoal"]
        n, B = self.n, s.shape[0]
        rep = lambda x: x.repeat(n, 1)  # noqa: E731
        alpha = self.log_alpha.exp().detach()
        with torch.no_grad():
            na, _ = self.policy(rep(ns), rep(ng))
            best = self.q_all(self.q_targets, rep(ns), na, rep(ng)).min(0).values.view(n, B).max(0).values
            y = b["next", "reward"].squeeze(-1) + self.cfg.gamma * (~b["next", "terminated"].squeeze(-1)) * best
        q_data = self.q_all(self.qs, s, a, g)
        loss_td = (q_data - y).pow(2).sum(0).mean()
        with torch.no_grad():
            a_cur, lp_cur = self.policy(rep(s), rep(g))
            a_next, lp_next = self.policy(rep(ns), rep(ng))
            a_rand = torch.rand_like(a_cur) * 2 - 1
        q = lambda x: self.q_all(self.qs, rep(s), x, rep(g)).view(2, n, B)  # noqa: E731
        q_cur, q_next = q(a_cur), q(a_next)
        if self.calibrated:
            bound = b["return_lower_bound"].view(1, 1, B)
            q_cur, q_next = torch.maximum(q_cur, bound), torch.maximum(q_next, bound)
        cat = torch.cat([q(a_rand) + 2 * math.log(2), q_next - lp_next.view(n, B), q_cur - lp_cur.view(n, B)], 1)
        gap = (torch.logsumexp(cat, 1) - q_data).clamp_min(-200.0)
        ap = self.log_alpha_prime.exp().clamp(0, 1e6)
        loss_cql = ap.detach() * self.cql_alpha * (gap - self.target_gap).sum(0).mean()
        loss_ap = -ap * self.cql_alpha * (gap.detach().mean(1) - self.target_gap).mean()
        pa, logp = self.policy(s, g)
        loss_pi = (alpha * logp - self.q_all(self.qs, s, pa, g, frozen=True).min(0).values).mean()
        loss_alpha = -(self.log_alpha * (logp.detach() - 2.0)).mean()  # target entropy -|A|
        self.step(loss_td + loss_cql + loss_ap + loss_pi + loss_alpha)


class PlainSPOT:
    """TD3 with the VAE penalty; the actor (and the targets) every second update, as SPOTLoss."""

    def __init__(self, hidden, depth, cfg, lam=0.05, vae_hidden=750):
        self.actor = mlp(6, 2, hidden, depth, "relu")
        self.actor_target = copy.deepcopy(self.actor).requires_grad_(False)
        self.qs = nn.ModuleList(mlp(8, 1, hidden, depth, "relu") for _ in range(2))
        self.q_targets = copy.deepcopy(self.qs).requires_grad_(False)
        self.enc, self.dec = mlp(8, 8, vae_hidden, 2, "relu"), mlp(10, 2, vae_hidden, 2, "relu")
        for m in (self.enc, self.dec):
            m.requires_grad_(False)  # trained first, frozen in the TD3 updates timed here
        self.cfg, self.lam, self.updates = cfg, lam, 0
        self.opt = torch.optim.Adam([{"params": self.actor.parameters(), "lr": cfg.actor_lr},
                                     {"params": self.qs.parameters(), "lr": cfg.critic_lr}])

    def neg_elbo(self, s, g, a):
        mean, log_std = self.enc(torch.cat([s, g, a], -1)).chunk(2, -1)
        std = log_std.clamp(-4, 15).exp()
        recon = torch.tanh(self.dec(torch.cat([s, g, mean + std * torch.randn_like(std)], -1)))
        return (recon - a).pow(2).mean(-1) + 0.5 * (-0.5 * (1 + 2 * std.log() - mean**2 - std**2).mean(-1))

    def update(self, b):
        s, g, a, ns, ng = b["observation"], b["subgoal"], b["action"], b["next", "observation"], b["next", "subgoal"]
        with torch.no_grad():
            na = torch.tanh(self.actor_target(torch.cat([ns, ng], -1)))
            na = (na + (torch.randn_like(na) * 0.2).clamp(-0.5, 0.5)).clamp(-1, 1)
            nq = torch.stack([q(torch.cat([ns, na, ng], -1)) for q in self.q_targets]).squeeze(-1).min(0).values
            y = b["next", "reward"].squeeze(-1) + self.cfg.gamma * (~b["next", "terminated"].squeeze(-1)) * nq
        xa = torch.cat([s, a, g], -1)
        loss = sum((q(xa).squeeze(-1) - y).pow(2) for q in self.qs).mean()
        actor_step = self.updates % 2 == 0
        if actor_step:
            pa = torch.tanh(self.actor(torch.cat([s, g], -1)))
            q1 = functional_call(self.qs[0], _frozen(self.qs[0]), (torch.cat([s, pa, g], -1),)).squeeze(-1)
            loss = loss + (-q1 / q1.abs().mean().detach() + self.lam * self.neg_elbo(s, g, pa)).mean()
        self.opt.zero_grad(set_to_none=True)
        loss.backward()
        self.opt.step()
        if actor_step:
            with torch.no_grad():
                for targets, nets in ((self.q_targets, self.qs), (self.actor_target, self.actor)):
                    for t, p in zip(targets.parameters(), nets.parameters()):
                        t.lerp_(p, self.cfg.polyak)
        self.updates += 1
