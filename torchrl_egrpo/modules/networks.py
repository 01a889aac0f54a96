"""Goal-conditioned networks of EGR-PO: V(s, g) of the offline stage (paper Sec. 4.1, Eq. 3; sizes in Table 1)
and the MLPs of the online stage (Sec. 4.2)."""

from __future__ import annotations

from collections.abc import Sequence

import torch
from tensordict.nn import NormalParamExtractor
from torch import nn

from torchrl_egrpo.modules.normalization import Normalizer


class ObservationSelect(nn.Module):
    """Keep the observation entries ``dims`` (all when ``None``); the index is a buffer, saved with the model."""

    def __init__(self, obs_dim: int, dims: Sequence[int] | None = None):
        super().__init__()
        dims = list(range(obs_dim)) if dims is None else [int(d) for d in dims]
        if not dims or min(dims) < 0 or max(dims) >= obs_dim:
            raise ValueError(f"observation dims {dims} must be a non-empty subset of 0..{obs_dim - 1}")
        self.all = dims == list(range(obs_dim))
        self.register_buffer("index", torch.tensor(dims, dtype=torch.long))

    @property
    def out_dim(self) -> int:
        return self.index.numel()

    def forward(self, observation: torch.Tensor) -> torch.Tensor:
        return observation if self.all else observation.index_select(-1, self.index)


def _mish_parts(x: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
    """(mish(x), tanh(softplus(x))) from one exp: tanh(softplus(x)) = n / (n + 2), n = e^x (e^x + 2)."""
    e = torch.clamp(x, max=20.0).exp_()  # above 20, n / (n + 2) is 1 in float32
    n = e * (e + 2.0)
    t = n.div_(n + 2.0)
    return x * t, t


class _MishFunction(torch.autograd.Function):
    """mish with the derivative from the same exp (vmap-able: ``generate_vmap_rule``)."""

    generate_vmap_rule = True

    @staticmethod
    def forward(x):
        return _mish_parts(x)

    @staticmethod
    def setup_context(ctx, inputs, output):
        ctx.save_for_backward(inputs[0], output[1])
        ctx.mark_non_differentiable(output[1])

    @staticmethod
    def backward(ctx, grad, _):
        x, t = ctx.saved_tensors
        # d/dx [x tanh(softplus(x))] = t + x sigmoid(x) (1 - t^2)
        return grad * torch.sigmoid(x).mul_(x).mul_(1.0 - t * t).add_(t)


class Mish(nn.Module):
    """Mish, ``x * tanh(softplus(x))`` (the official EGR-PO denoiser's activation), computed faster.

    ``torch.nn.Mish`` runs exp, log1p and tanh; on this project's CPUs it costs
    7x GELU and is then the largest single cost of sampling subgoals. Here one exp
    gives both the value and the derivative. Without gradients (acting) it is
    plain tensor ops, 1.7x (two threads) to 2.2x (one) faster than ``nn.Mish`` on
    256 x 256 inputs; with gradients an ``autograd.Function``, about as fast as
    ``nn.Mish`` in a whole pretraining update (BENCHMARKS.md). Values agree with
    ``nn.Mish`` to 1e-6.
    """

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        if torch.is_grad_enabled() and x.requires_grad:
            return _MishFunction.apply(x)[0]
        # acting: plain ops (an autograd.Function call costs ~17 us, a fifth of this layer at M = 32),
        # and fewer of them: x tanh(softplus(x)) = x - 2 x / ((e^x + 1)^2 + 1), in place but the last
        d = torch.clamp(x, max=20.0).exp_().add_(1.0)
        return torch.addcdiv(x, x, d.mul_(d).add_(1.0), value=-2.0)


_ACTIVATIONS = {"gelu": nn.GELU, "relu": nn.ReLU, "mish": Mish, "silu": nn.SiLU, "tanh": nn.Tanh}


def activation(name: str) -> type[nn.Module]:
    try:
        return _ACTIVATIONS[name.lower()]
    except KeyError:
        raise ValueError(f"unknown activation {name!r}; choose from {sorted(_ACTIVATIONS)}") from None


def mlp(
    in_dim: int, out_dim: int, hidden: int, depth: int, act: str = "gelu", layer_norm: bool = True
) -> nn.Sequential:
    """``depth`` hidden layers of width ``hidden``: Linear -> (LayerNorm) -> activation, then a linear head."""
    if depth < 1 or hidden < 1:
        raise ValueError(f"mlp needs depth >= 1 and hidden >= 1, got depth={depth}, hidden={hidden}")
    layers: list[nn.Module] = []
    d = in_dim
    for _ in range(depth):
        layers.append(nn.Linear(d, hidden))
        if layer_norm:
            layers.append(nn.LayerNorm(hidden))
        layers.append(activation(act)())
        d = hidden
    layers.append(nn.Linear(d, out_dim))
    return nn.Sequential(*layers)


class LengthNormalizedGoalEncoder(nn.Module):
    """phi(g) = sqrt(d) * f(g) / ||f(g)||: the paper appendix's 10-d goal representation.

    Length normalisation keeps the representation on a sphere of radius
    sqrt(d), so its scale cannot drift while the value head trains (HIQL).
    """

    def __init__(self, goal_dim: int, rep_dim: int = 10, hidden: int = 256, depth: int = 2, act: str = "gelu"):
        super().__init__()
        self.rep_dim = rep_dim
        self.net = mlp(goal_dim, rep_dim, hidden, depth, act)

    def forward(self, goal: torch.Tensor) -> torch.Tensor:
        z = self.net(goal)
        return z / z.norm(dim=-1, keepdim=True).clamp_min(1e-6) * self.rep_dim**0.5


class GoalValueNetwork(nn.Module):
    """V(s, g) = MLP(concat(norm(s), rep(norm(g)))), LayerNorm after each hidden layer, GELU.

    Args:
        obs_dim, goal_dim: input sizes.
        hidden, depth: MLP size (paper 512 x 3).
        goal_rep_dim: if set, goals pass through a :class:`LengthNormalizedGoalEncoder` of this size.
        obs_dims: observation entries V sees (all when ``None``), e.g. PointMaze's position ``[0, 1]``.
        obs_normalizer, goal_normalizer: fitted :class:`Normalizer` s over the *selected* entries (identity if ``None``).

    Example:
        >>> net = GoalValueNetwork(4, 2, hidden=32, depth=2)
        >>> net(torch.zeros(5, 4), torch.zeros(5, 2)).shape
        torch.Size([5, 1])
    """

    def __init__(
        self,
        obs_dim: int,
        goal_dim: int,
        *,
        hidden: int = 512,
        depth: int = 3,
        act: str = "gelu",
        goal_rep_dim: int | None = None,
        obs_dims: Sequence[int] | None = None,
        obs_normalizer: Normalizer | None = None,
        goal_normalizer: Normalizer | None = None,
    ):
        super().__init__()
        self.select = ObservationSelect(obs_dim, obs_dims)
        obs_dim = self.select.out_dim
        self.obs_normalizer = obs_normalizer if obs_normalizer is not None else Normalizer(obs_dim)
        self.goal_normalizer = goal_normalizer if goal_normalizer is not None else Normalizer(goal_dim)
        self.goal_encoder = (
            LengthNormalizedGoalEncoder(goal_dim, goal_rep_dim, hidden, 2, act) if goal_rep_dim else None
        )
        rep = goal_rep_dim or goal_dim
        self.net = mlp(obs_dim + rep, 1, hidden, depth, act)

    def forward(self, observation: torch.Tensor, goal: torch.Tensor) -> torch.Tensor:
        g = self.goal_normalizer(goal)
        if self.goal_encoder is not None:
            g = self.goal_encoder(g)
        return self.net(torch.cat([self.obs_normalizer(self.select(observation)), g], dim=-1))


def broadcast_leading(inputs: Sequence[torch.Tensor]) -> Sequence[torch.Tensor]:
    """Broadcast the leading dims of ``inputs`` (a [B, d] goal against [M, B, d] actions); as they are when equal.

    The equality check first: ``torch.broadcast_shapes`` costs ~10 us a call, a
    few percent of a small critic's forward.
    """
    first = inputs[0].shape[:-1]
    if all(x.shape[:-1] == first for x in inputs[1:]):
        return inputs
    shape = torch.broadcast_shapes(*(x.shape[:-1] for x in inputs))
    return tuple(x.expand(*shape, x.shape[-1]) for x in inputs)


class ConcatMLP(nn.Module):
    """MLP on the concatenation of several normalised inputs, e.g. (s, g_sub) or (s, a, g_sub).

    The online stage's actor and critics (paper Sec. 4.2, which gives no size;
    official code: 3x512 ReLU + LayerNorm). Each input may get its own :class:`Normalizer`
    (``None``: passed through, e.g. actions already in [-1, 1]).

    Example:
        >>> q = ConcatMLP([4, 2, 2], 1, hidden=32, depth=2)
        >>> q(torch.zeros(5, 4), torch.zeros(5, 2), torch.zeros(5, 2)).shape
        torch.Size([5, 1])
    """

    def __init__(
        self,
        in_dims: Sequence[int],
        out_dim: int,
        *,
        hidden: int = 256,
        depth: int = 2,
        act: str = "relu",
        layer_norm: bool = True,
        normalizers: Sequence[Normalizer | None] | None = None,
    ):
        super().__init__()
        self.in_dims = [int(d) for d in in_dims]
        normalizers = list(normalizers) if normalizers is not None else [None] * len(self.in_dims)
        if len(normalizers) != len(self.in_dims):
            raise ValueError(f"{len(self.in_dims)} inputs but {len(normalizers)} normalizers")
        self.normalizers = nn.ModuleList([n if n is not None else nn.Identity() for n in normalizers])
        self.net = mlp(sum(self.in_dims), out_dim, hidden, depth, act, layer_norm)

    def forward(self, *inputs: torch.Tensor) -> torch.Tensor:
        if len(inputs) != len(self.in_dims):
            raise ValueError(f"ConcatMLP expects {len(self.in_dims)} inputs, got {len(inputs)}")
        for x, d in zip(inputs, self.in_dims):
            if x.shape[-1] != d:
                raise ValueError(f"ConcatMLP input of size {x.shape[-1]}, expected {d}")
        inputs = broadcast_leading(inputs)
        return self.net(torch.cat([n(x) for n, x in zip(self.normalizers, inputs)], dim=-1))


class GaussianHead(nn.Module):
    """(loc, scale) of a Gaussian from a :class:`ConcatMLP` (``nn.Sequential`` takes one input only).

    ``split`` is tensordict's :class:`NormalParamExtractor` (scale through a
    softplus biased to 1 at 0, floored at 1e-4), as torchrl's SAC examples use.
    """

    def __init__(self, net: ConcatMLP):
        super().__init__()
        self.net, self.split = net, NormalParamExtractor()

    def forward(self, *inputs: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        return self.split(self.net(*inputs))
