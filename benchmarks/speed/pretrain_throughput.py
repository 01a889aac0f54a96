"""Offline-stage update speed: our TorchRL losses against a plain PyTorch loop of the same math.

Both sides draw the same batches from one ``GoalConditionedDataset`` and do,
per update: the twin expectile value loss (online heads on s, target heads on
s' and s), Adam, the Polyak target update, then the diffusion subgoal loss
(BC + AWR with the full 5-step reverse chain, advantage from the mean online
value) and Adam. The plain loop uses two ``nn.Sequential`` heads called one
after the other, no TensorDict and no vmap. Runs are interleaved, in a new
random order per timing window, and the median over windows is reported.

    python benchmarks/speed/pretrain_throughput.py --size cpu
    python benchmarks/speed/pretrain_throughput.py --size paper
    python benchmarks/speed/pretrain_throughput.py --size cpu --compile   # adds torch.compile variants
"""

from __future__ import annotations

import argparse
import copy
import platform

import torch
from _timing import interleaved_rates  # benchmarks/ runs as scripts: its helpers import by name
from tensordict import TensorDict

from torchrl_egrpo.learners.offline import OfflineStage, PolicyConfig, ValueConfig
from torchrl_egrpo.modules.diffusion import sinusoidal_embedding
from torchrl_egrpo.modules.networks import Mish, mlp

SIZES = {  # (batch, value hidden, value depth, policy hidden, policy depth), as the presets
    "cpu": (256, 256, 3, 256, 2),
    "paper": (1024, 512, 3, 512, 3),
}


def synthetic_maze_data(n: int = 200_000, episode: int = 600) -> TensorDict:
    """Smooth random walks in the plane (4-d states, 2-d goals), ``n`` transitions."""
    g = torch.Generator().manual_seed(0)
    steps = torch.randn(n // episode, episode + 1, 2, generator=g).mul(0.05).cumsum(1)
    vel = torch.diff(steps, dim=1, prepend=steps[:, :1])
    states = torch.cat([steps, vel], -1)
    obs, nobs = states[:, :-1].reshape(-1, 4), states[:, 1:].reshape(-1, 4)
    return TensorDict(
        {
            "observation": obs,
            "achieved_goal": obs[:, :2].clone(),
            "episode": torch.arange(n // episode).repeat_interleave(episode),
            "next": {"observation": nobs, "achieved_goal": nobs[:, :2].clone()},
        },
        batch_size=[obs.shape[0]],
    )


class PlainLoop:
    """The same math as ``OfflineStage.update`` in plain PyTorch (copies the stage's initial weights)."""

    def __init__(self, stage: OfflineStage):
        vl = stage.value_loss
        net = vl.value_network.module
        self.obs_norm, self.goal_norm = copy.deepcopy(net.obs_normalizer), copy.deepcopy(net.goal_normalizer)
        self.heads = torch.nn.ModuleList()
        hidden, depth = net.net[0].out_features, (len(net.net) - 1) // 3
        for i in range(vl.num_value_nets):
            head = mlp(net.net[0].in_features, 1, hidden, depth, "gelu")
            weights = vl.value_network_params[i]["module", "net"].flatten_keys(".")
            head.load_state_dict({k: v.detach().clone() for k, v in weights.items()})
            self.heads.append(head)
        self.targets = copy.deepcopy(self.heads).requires_grad_(False)
        self.v_opt = torch.optim.Adam(self.heads.parameters(), lr=3e-4)
        self.policy = copy.deepcopy(stage.policy)
        self.den = self.policy.denoiser
        self.sched = self.policy.schedule
        self.p_opt = torch.optim.Adam(self.den.parameters(), lr=3e-4)
        self.gen = torch.Generator().manual_seed(1)
        self.data, self.batch = stage.data, stage.batch_size
        self.gamma, self.tau, self.expectile, self.alpha = 0.99, 0.005, 0.7, 0.5

    def v(self, heads, s, g):
        x = torch.cat([self.obs_norm(s), self.goal_norm(g)], -1)
        return torch.stack([h(x) for h in heads])

    def eps_hat(self, x, i, s, g):
        d = self.den
        t = d.time_mlp(sinusoidal_embedding(i, d.time_dim))
        return d.net(torch.cat([x, t, d.obs_normalizer(s), d.goal_normalizer(g)], -1))

    def update(self):
        vb, hb = self.data.sample_value(self.batch), self.data.sample_high_level(self.batch)
        s, s2, g = vb["observation"], vb["next", "observation"], vb["goal"]
        r, m = vb["next", "reward"], 1.0 - vb["next", "terminated"].float()
        with torch.no_grad():
            nv = self.v(self.targets, s2, g)
            q = r + self.gamma * m * nv
            adv = r + self.gamma * m * nv.min(0).values - self.v(self.targets, s, g).mean(0)
        v = self.v(self.heads, s, g)
        w = torch.where(adv < 0, 1 - self.expectile, self.expectile)
        loss = (w * (q - v) ** 2).mean(dim=(1, 2)).sum()
        self.v_opt.zero_grad()
        loss.backward()
        self.v_opt.step()
        with torch.no_grad():
            torch._foreach_lerp_(list(self.targets.parameters()), list(self.heads.parameters()), self.tau)

        s, g = hb["observation"], hb["goal"]
        x0 = self.policy.target_normalizer(hb["subgoal"])
        n = self.sched.num_steps
        i = torch.randint(1, n + 1, (self.batch,), generator=self.gen)
        eps = torch.randn(x0.shape, generator=self.gen)
        ab = self.sched.alpha_bars[i].unsqueeze(-1)
        bc = (eps - self.eps_hat(ab.sqrt() * x0 + (1 - ab).sqrt() * eps, i, s, g)).pow(2).mean()
        with torch.no_grad():
            a = self.v(self.heads, hb["subgoal_observation"], g).mean(0) - self.v(self.heads, s, g).mean(0)
            wa = torch.exp(a.squeeze(-1)).clamp_max(100.0)
        noise = torch.randn((n + 1, *x0.shape), generator=self.gen)
        x = noise[0]
        for k in range(n, 0, -1):
            ik = torch.full((self.batch,), k, dtype=torch.long)
            z = noise[k] if k > 1 else torch.zeros_like(x)
            x = self.sched.step(x, ik, self.eps_hat(x, ik, s, g), z, self.policy.clip_denoised)
        awr = (wa * (x - x0).pow(2).mean(-1)).mean()
        self.p_opt.zero_grad()
        (bc + self.alpha * awr).backward()
        self.p_opt.step()


def use_torch_mish(module: torch.nn.Module) -> None:
    """Swap our one-exp Mish for ``torch.nn.Mish`` in ``module`` (to time what it saves)."""
    for name, child in module.named_children():
        if isinstance(child, Mish):
            setattr(module, name, torch.nn.Mish())
        else:
            use_torch_mish(child)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--size", choices=sorted(SIZES), default="cpu")
    parser.add_argument("--updates", type=int, default=None, help="updates per timing window")
    parser.add_argument("--windows", type=int, default=5)
    parser.add_argument("--compile", action="store_true", help="also time torch.compile'd networks")
    args = parser.parse_args()
    batch, vh, vd, ph, pd = SIZES[args.size]
    n = args.updates or (40 if args.size == "cpu" else 8)
    data = synthetic_maze_data()

    def build(**value_kwargs) -> OfflineStage:
        return OfflineStage.build(
            data,
            ValueConfig(hidden=vh, depth=vd, **value_kwargs),
            PolicyConfig(hidden=ph, depth=pd),
            batch_size=batch,
            success_threshold=0.5,
            seed=0,
        )

    stage = build()
    plain = PlainLoop(stage)
    # Separately built stages, not deepcopies: a deepcopy detaches the optimiser from the copied parameters.
    looped = build(ensemble=False, deactivate_vmap=True)
    vmapped = build(ensemble=False, deactivate_vmap=False)
    torch_mish = PlainLoop(stage)
    use_torch_mish(torch_mish.den)
    variants = {
        "plain PyTorch": plain.update,
        "plain PyTorch, torch.nn.Mish in the denoiser (ours: modules.networks.Mish)": torch_mish.update,
        "torchrl_egrpo (default: heads by ensemble_forward)": stage.update,
        "torchrl_egrpo (value.ensemble=false: heads looped)": looped.update,
        "torchrl_egrpo (value.ensemble=false, deactivate_vmap=false: heads vmapped)": vmapped.update,
    }
    if args.compile:
        cstage = build()
        cstage.policy.denoiser.net = torch.compile(cstage.policy.denoiser.net)
        cplain = PlainLoop(stage)
        cplain.heads = torch.nn.ModuleList(torch.compile(h) for h in cplain.heads)
        cplain.den.net = torch.compile(cplain.den.net)
        variants.update({"torchrl_egrpo (compiled denoiser)": cstage.update, "plain PyTorch (compiled)": cplain.update})
    med = interleaved_rates(variants, n, args.windows)  # warm-up (and compilation) included
    print(
        f"# {args.size} size: batch {batch}, value 2 x {vd}x{vh}, denoiser {pd}x{ph}; "
        f"{platform.machine()}, torch {torch.__version__}, {torch.get_num_threads()} threads"
    )
    print("| variant | updates/s | ratio to plain PyTorch |")
    print("| --- | --- | --- |")
    for name, r in med.items():
        print(f"| {name} | {r:.2f} | {r / med['plain PyTorch']:.2f} |")


if __name__ == "__main__":
    main()
