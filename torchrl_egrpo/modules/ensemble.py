"""Evaluate E copies of a network from their stacked parameters, without vmap or parameter swaps.

TorchRL's losses keep the twin heads of a critic (or of the goal value) as one
``TensorDictParams`` whose leaves carry a leading head dimension, and call the
network under ``torch.vmap`` (or, with ``deactivate_vmap``, once per head after
swapping each head's parameters in with ``to_module``). On a CPU with small
MLPs that machinery costs as much as the maths: at the cpu preset it is
a third of a guided SAC update (BENCHMARKS.md). Here each head runs the
network's layers functionally on views of the stacked leaves (``weight[e]``),
as a plain PyTorch loop over separate heads would. Batched matmuls over the
head dimension (``bmm``) are no faster: as fast at the cpu size and 25% slower
in the backward at the paper size on this CPU. Values and gradients (with
respect to the stacked leaves) are the same as vmap's; the tests check it.

Only the layer types below are supported; :func:`supports_ensemble` says
whether a module qualifies, and the losses fall back to vmap when it does not.
"""

from __future__ import annotations

from collections.abc import Mapping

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
    broadcast_leading,
)
from torchrl_egrpo.modules.normalization import Normalizer

# called as they are: no parameters of their own (ObservationSelect's index is structure)
_AS_IS = (nn.ReLU, nn.GELU, nn.Mish, Mish, nn.SiLU, nn.Tanh, nn.Identity, ObservationSelect)
_SUPPORTED = (nn.Linear, nn.LayerNorm, nn.Sequential, nn.ModuleList, Normalizer)
_SUPPORTED += (ConcatMLP, GoalValueNetwork, LengthNormalizedGoalEncoder, *_AS_IS)


def supports_ensemble(module: nn.Module) -> bool:
    """Whether :func:`ensemble_forward` can evaluate ``module`` (every submodule of a known type)."""
    return all(type(m) in _SUPPORTED for m in module.modules())


def ensemble_forward(module: nn.Module, params: TensorDictBase | Mapping, *inputs: torch.Tensor) -> torch.Tensor:
    """``module(*inputs)`` for each of the E parameter sets in ``params``: output ``[E, *batch, d]``.

    ``params`` is the module's parameters and buffers with a leading head
    dimension (``TensorDict.from_module(module)`` of each head, stacked; what
    ``LossModule.convert_to_functional(..., expand_dim=E)`` stores under
    ``"module"``). The inputs are shared by every head.
    """
    heads = _first_leaf(params).shape[0]
    return torch.stack([_forward(module, params, inputs, e) for e in range(heads)])


def functional_forward(module: nn.Module, params: TensorDictBase | Mapping, *inputs: torch.Tensor) -> torch.Tensor:
    """``module(*inputs)`` with the parameters in ``params`` (``TensorDict.from_module(module)``'s layout).

    What ``with params.to_module(module): module(*inputs)`` computes, without
    swapping the tensors in and out (0.1 ms per call for a small actor), and
    what a loss needs when it holds a network's parameters apart from the
    module (torchrl's ``convert_to_functional``). Same layer types as
    :func:`ensemble_forward`.
    """
    return _forward(module, params, inputs, None)


def _forward(module: nn.Module, params: TensorDictBase | Mapping | None, inputs: tuple, e: int | None) -> torch.Tensor:
    """``module(*inputs)`` with head ``e``'s parameters (``params`` leaves indexed at ``e``; as they are if None)."""
    kind = type(module)
    if kind in _AS_IS:
        return module(inputs[0])
    if kind is nn.Linear:
        bias = params.get("bias", None)
        return F.linear(inputs[0], _head(params["weight"], e), None if bias is None else _head(bias, e))
    if kind is nn.LayerNorm:
        w, b = (_head(params["weight"], e), _head(params["bias"], e)) if module.elementwise_affine else (None, None)
        return F.layer_norm(inputs[0], module.normalized_shape, w, b, module.eps)
    if kind is nn.Sequential:
        x = inputs[0]
        for name, child in module.named_children():
            x = _forward(child, params.get(name, None), (x,), e)
        return x
    if kind is Normalizer:  # each head has its own statistics (copies, but a user may change one)
        return (inputs[0] - _head(params["loc"], e)) / _head(params["scale"], e)
    if kind is LengthNormalizedGoalEncoder:
        z = _forward(module.net, params["net"], inputs, e)
        return z / z.norm(dim=-1, keepdim=True).clamp_min(1e-6) * module.rep_dim**0.5
    if kind is GoalValueNetwork:
        obs, goal = inputs
        g = _forward(module.goal_normalizer, params["goal_normalizer"], (goal,), e)
        if module.goal_encoder is not None:
            g = _forward(module.goal_encoder, params["goal_encoder"], (g,), e)
        s = _forward(module.obs_normalizer, params["obs_normalizer"], (module.select(obs),), e)
        return _forward(module.net, params["net"], (torch.cat([s, g], dim=-1),), e)
    if kind is ConcatMLP:
        if len(inputs) != len(module.in_dims):
            raise ValueError(f"ConcatMLP expects {len(module.in_dims)} inputs, got {len(inputs)}")
        inputs = broadcast_leading(inputs)
        norms = params.get("normalizers", None)  # absent when every input is passed through
        parts = [
            _forward(norm, norms.get(str(i), None) if norms is not None else None, (x,), e)
            for i, (norm, x) in enumerate(zip(module.normalizers, inputs))
        ]
        return _forward(module.net, params["net"], (torch.cat(parts, dim=-1),), e)
    raise TypeError(f"ensemble_forward does not support {kind.__name__}; check supports_ensemble first")


def parameter_tree(params: TensorDictBase) -> dict:
    """``params`` as nested plain dicts holding the same tensors (gradients reach the same leaves)."""
    return params.to_dict()


def _first_leaf(params: TensorDictBase | Mapping) -> torch.Tensor:
    if isinstance(params, TensorDictBase):
        return next(iter(params.values(True, True)))
    for value in params.values():
        if isinstance(value, torch.Tensor):
            return value
        if isinstance(value, (Mapping, TensorDictBase)):
            return _first_leaf(value)
    raise ValueError("no parameters to evaluate the heads from")


def _head(tensor: torch.Tensor, e: int | None) -> torch.Tensor:
    return tensor if e is None else tensor[e]


__all__ = ["ensemble_forward", "functional_forward", "parameter_tree", "supports_ensemble"]
