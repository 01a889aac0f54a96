"""The baselines' own networks: SPOT's deterministic actor and its density model of the data's actions (a
conditional VAE), and RIS's high-level policy (a Laplace distribution over states)."""

from __future__ import annotations

import torch
from tensordict.nn import TensorDictModule
from torch import nn
from torch.distributions import Independent, Laplace

from torchrl_egrpo.modules.networks import ConcatMLP
from torchrl_egrpo.modules.normalization import Normalizer


class ActionVAE(nn.Module):
    """A conditional VAE of the data's actions given (s, g) (BCQ's and SPOT's): encoder q(z | s, g, a), decoder
    a = max_action * tanh(d(s, g, z)); ``neg_elbo`` is the per-row loss, which is also SPOT's density penalty."""

    def __init__(self, obs_dim: int, goal_dim: int, action_dim: int, *, hidden: int = 750, latent: int | None = None,
                 normalizers=(None, None), beta: float = 0.5):
        super().__init__()
        self.latent = latent or 2 * action_dim
        o, g = normalizers
        self.encoder = ConcatMLP([obs_dim, goal_dim, action_dim], 2 * self.latent, hidden=hidden, depth=2,
                                 act="relu", normalizers=[o, g, None])
        self.decoder = ConcatMLP([obs_dim, goal_dim, self.latent], action_dim, hidden=hidden, depth=2, act="relu",
                                 normalizers=[o, g, None])
        self.beta = float(beta)

    def neg_elbo(self, obs: torch.Tensor, goal: torch.Tensor, action: torch.Tensor) -> torch.Tensor:
        """-ELBO per row: the squared reconstruction error (mean over the action's entries) plus beta * KL
        (mean over the latent's), one latent draw (SPOT's ``elbo_loss`` with one sample)."""
        mean, log_std = self.encoder(obs, goal, action).chunk(2, -1)
        std = log_std.clamp(-4.0, 15.0).exp()
        z = mean + std * torch.randn_like(std)
        recon = torch.tanh(self.decoder(obs, goal, z))
        kl = -0.5 * (1 + 2 * std.log() - mean.pow(2) - std.pow(2)).mean(-1)
        return (recon - action).pow(2).mean(-1) + self.beta * kl


class TanhActor(nn.Module):
    """pi(s, g) = the action box's centre + half-width * tanh(MLP(s, g)) (a module of its own: it is pickled
    into evaluation and collector workers)."""

    def __init__(self, obs_dim: int, goal_dim: int, action_spec, *, hidden: int, depth: int, act: str = "relu",
                 normalizers=(None, None)):
        super().__init__()
        self.net = ConcatMLP([obs_dim, goal_dim], action_spec.shape[-1], hidden=hidden, depth=depth, act=act,
                             normalizers=list(normalizers))
        low, high = (torch.as_tensor(x, dtype=torch.float32) for x in (action_spec.space.low, action_spec.space.high))
        self.register_buffer("mid", (high + low) / 2)
        self.register_buffer("radius", (high - low) / 2)

    def forward(self, obs: torch.Tensor, goal: torch.Tensor) -> torch.Tensor:
        return self.mid + self.radius * torch.tanh(self.net(obs, goal))


def make_deterministic_actor(obs_dim: int, goal_dim: int, action_spec, *, hidden: int, depth: int, act: str = "relu",
                             normalizers=(None, None), goal_key: str = "subgoal") -> TensorDictModule:
    """TD3's and SPOT's actor: a :class:`TanhActor` writing ``action``."""
    from torchrl.modules import Actor

    net = TanhActor(obs_dim, goal_dim, action_spec, hidden=hidden, depth=depth, act=act, normalizers=normalizers)
    return Actor(net, in_keys=["observation", goal_key], out_keys=["action"], spec=action_spec)


class LaplaceSubgoalNet(nn.Module):
    """pi_H(s_g | s, g): a diagonal Laplace over states (RIS's high-level policy).

    Works in the state normaliser's units (the net predicts a normalised state,
    so one scale range fits every dimension) and returns the distribution in
    raw state units.

    Example:
        >>> net = LaplaceSubgoalNet(4, 2, hidden=32)
        >>> net(torch.zeros(5, 4), torch.zeros(5, 2)).sample().shape
        torch.Size([5, 4])
    """

    def __init__(
        self,
        obs_dim: int,
        goal_dim: int,
        *,
        hidden: int = 256,
        depth: int = 2,
        obs_normalizer: Normalizer | None = None,
        goal_normalizer: Normalizer | None = None,
        log_scale_bounds: tuple[float, float] = (-5.0, 2.0),
    ):
        super().__init__()
        self.obs_norm = obs_normalizer if obs_normalizer is not None else Normalizer(obs_dim)
        goal_norm = goal_normalizer if goal_normalizer is not None else Normalizer(goal_dim)
        self.net = ConcatMLP([obs_dim, goal_dim], 2 * obs_dim, hidden=hidden, depth=depth,
                             normalizers=[self.obs_norm, goal_norm])
        self.log_scale_bounds = log_scale_bounds

    def forward(self, observation: torch.Tensor, goal: torch.Tensor) -> Independent:
        loc, log_scale = self.net(observation, goal).chunk(2, -1)
        log_scale = log_scale.clamp(*self.log_scale_bounds)
        scale = self.obs_norm.scale
        return Independent(Laplace(self.obs_norm.inverse(loc), log_scale.exp() * scale), 1)


__all__ = ["ActionVAE", "LaplaceSubgoalNet", "TanhActor", "make_deterministic_actor"]
