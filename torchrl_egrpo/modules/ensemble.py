"""Evaluate E copies of a network with stacked parameters as batched matmuls.

TorchRL's losses keep the twin heads of a critic (or of the goal value) as one
``TensorDictParams`` whose leaves carry a leading head dimension, and call the
network under ``torch.vmap`` (or, with ``deactivate_vmap``, once per head after
swapping each head's parameters in with ``to_module``). On a CPU with small
MLPs that machinery costs as much as the maths: at the cpu preset it was
a third of a guided SAC update (BENCHMARKS.md). This module reads the stacked
parameters directly: a ``Linear`` becomes one ``matmul`` over the head
dimension, a ``LayerNorm`` one normalisation plus a per-head affine, and the
other layers of our networks broadcast. The result (and its gradient with
respect to the stacked leaves) is the same as vmap's, which the tests check.

Only the layer types below are supported; :func:`supports_ensemble` says
whether a module qualifies, and the losses fall back to vmap when it does not.
"""

from __future__ import annotations

import torch
import torch.nn.functional as F
from tensordict import TensorDictBase
from torch import nn

from torchrl_egrpo.modules.networks import (
    ConcatMLP,
    GoalValueNetwork,
    LengthNormalizedGoalEncoder,
    Mish,
    ObservationSelect,
)
from torchrl_egrpo.modules.normalization import Normalizer

_ELEMENTWISE = (nn.ReLU, nn.GELU, nn.Mish, Mish, nn.SiLU, nn.Tanh, nn.Identity)
_SUPPORTED = (nn.Linear, nn.LayerNorm, nn.Sequential, nn.ModuleList, Normalizer, ObservationSelect)
_SUPPORTED += (ConcatMLP, GoalValueNetwork, LengthNormalizedGoalEncoder, *_ELEMENTWISE)


def supports_ensemble(module: nn.Module) -> bool:
    """Whether :func:`ensemble_forward` can evaluate ``module`` (every submodule of a known type)."""
    return all(type(m) in _SUPPORTED for m in module.modules())


def _linear(params: TensorDictBase, x: torch.Tensor, heads_first: bool) -> torch.Tensor:
    """x ``[E, ..., in]`` (``heads_first``) or ``[..., in]`` shared by the heads; weight ``[E, out, in]``."""
    w, b = params["weight"], params.get("bias", None)
    e, out = w.shape[0], w.shape[1]
    lead = x.shape[1:-1] if heads_first else x.shape[:-1]
    flat = x.reshape(e, -1, x.shape[-1]) if heads_first else x.reshape(1, -1, x.shape[-1]).expand(e, -1, -1)
    wt = w.transpose(-1, -2)
    y = torch.bmm(flat, wt) if b is None else torch.baddbmm(b.unsqueeze(-2), flat, wt)  # bias fused
    return y.reshape(e, *lead, out)


def _per_head(p: torch.Tensor, ndim: int) -> torch.Tensor:
    """A stacked ``[E, d]`` parameter viewed to broadcast against an ``[E, ..., d]`` activation."""
    return p.reshape(p.shape[0], *([1] * (ndim - 2)), p.shape[-1])


def ensemble_forward(module: nn.Module, params: TensorDictBase, *inputs: torch.Tensor) -> torch.Tensor:
    """``module(*inputs)`` for each of the E parameter sets in ``params``: output ``[E, *batch, d]``.

    ``params`` is the module's parameters and buffers with a leading head
    dimension (``TensorDict.from_module(module)`` of each head, stacked; what
    ``LossModule.convert_to_functional(..., expand_dim=E)`` stores under
    ``"module"``). The inputs are shared by every head.
    """
    out, _ = _forward(module, params, inputs, heads_first=False)
    return out


def _forward(module, params, inputs, heads_first):
    """Returns (output, whether its first dim is the head dim)."""
    kind = type(module)
    if kind in _ELEMENTWISE:
        return module(inputs[0]), heads_first
    if kind is nn.Linear:
        return _linear(params, inputs[0], heads_first), True
    if kind is nn.LayerNorm:
        x = F.layer_norm(inputs[0], module.normalized_shape, eps=module.eps)
        if module.elementwise_affine:
            x = torch.addcmul(_per_head(params["bias"], x.dim()), x, _per_head(params["weight"], x.dim()))
        return x, True
    if kind is nn.Sequential:
        x = inputs[0]
        for name, child in module.named_children():
            x, heads_first = _forward(child, params.get(name, None), (x,), heads_first)
        return x, heads_first
    if kind is Normalizer:
        x = inputs[0]
        if not heads_first:  # each head has its own statistics (copies, but a user may change one)
            x = x.unsqueeze(0)
        return (x - _per_head(params["loc"], x.dim())) / _per_head(params["scale"], x.dim()), True
    if kind is ObservationSelect:
        return module(inputs[0]), heads_first
    if kind is LengthNormalizedGoalEncoder:
        z, heads_first = _forward(module.net, params["net"], inputs, heads_first)
        return z / z.norm(dim=-1, keepdim=True).clamp_min(1e-6) * module.rep_dim**0.5, heads_first
    if kind is GoalValueNetwork:
        obs, goal = inputs
        g, g_heads = _forward(module.goal_normalizer, params["goal_normalizer"], (goal,), False)
        if module.goal_encoder is not None:
            g, g_heads = _forward(module.goal_encoder, params["goal_encoder"], (g,), g_heads)
        s, s_heads = _forward(module.obs_normalizer, params["obs_normalizer"], (module.select(obs),), False)
        x, heads_first = _cat([s, g], [s_heads, g_heads])
        return _forward(module.net, params["net"], (x,), heads_first)
    if kind is ConcatMLP:
        if len(inputs) != len(module.in_dims):
            raise ValueError(f"ConcatMLP expects {len(module.in_dims)} inputs, got {len(inputs)}")
        shape = torch.broadcast_shapes(*(x.shape[:-1] for x in inputs))
        parts, flags, norms = [], [], params.get("normalizers", None)  # absent when all are Identity
        for i, (norm, x) in enumerate(zip(module.normalizers, inputs)):
            p = norms.get(str(i), None) if norms is not None else None
            x, f = _forward(norm, p, (x.expand(*shape, x.shape[-1]),), False)
            parts.append(x)
            flags.append(f)
        x, heads_first = _cat(parts, flags)
        return _forward(module.net, params["net"], (x,), heads_first)
    raise TypeError(f"ensemble_forward does not support {kind.__name__}; check supports_ensemble first")


def _cat(parts, flags):
    if any(flags):
        e = next(p.shape[0] for p, f in zip(parts, flags) if f)
        parts = [p if f else p.expand(e, *p.shape) for p, f in zip(parts, flags)]
    return torch.cat(parts, dim=-1), any(flags)


__all__ = ["ensemble_forward", "supports_ensemble"]
