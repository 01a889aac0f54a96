"""The learners' optimiser: Adam, fused where torch has a fused kernel for the parameters' device."""

from __future__ import annotations

from collections.abc import Iterable

import torch

_FUSED_DEVICES = ("cpu", "cuda")


def adam(params: Iterable, lr: float = 1e-3) -> torch.optim.Adam:
    """``torch.optim.Adam`` over ``params`` (tensors or parameter groups), with ``fused=True`` when every
    parameter is a floating-point tensor on the CPU or a CUDA device.

    Why: torch's default on the CPU is its single-tensor loop, one small kernel per
    parameter and statistic; the fused kernel does the step in one pass. On the cpu
    preset's networks it made an online update 7% faster and the optimiser step
    4x faster (BENCHMARKS.md, "The online loop"). The values differ from the
    single-tensor loop's only by floating-point rounding.
    """
    params = list(params)
    tensors = [p for g in params for p in (g["params"] if isinstance(g, dict) else [g])]
    fused = bool(tensors) and all(p.is_floating_point() and p.device.type in _FUSED_DEVICES for p in tensors)
    return torch.optim.Adam(params, lr=lr, fused=fused or None)
