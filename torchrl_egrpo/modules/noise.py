"""Random draws from an explicit ``torch.Generator`` onto any device.

``torch.randn(..., generator=g, device=d)`` needs ``g`` on ``d``. The package's
generators are CPU generators (their states go into checkpoints that load on
any machine), so a draw for a CUDA tensor is made on the generator's device and
moved: the same seed gives the same numbers on every device.
"""

from __future__ import annotations

import torch


def randn(shape, *, generator: torch.Generator | None, device: torch.device) -> torch.Tensor:
    """Standard normal draws of ``shape`` on ``device``, from ``generator`` (drawn on its own device)."""
    if generator is None:
        return torch.randn(shape, device=device)
    return torch.randn(shape, generator=generator, device=generator.device).to(device)


def randint(low: int, high: int, shape, *, generator: torch.Generator | None, device: torch.device) -> torch.Tensor:
    """Integers in ``[low, high)`` of ``shape`` on ``device``, from ``generator`` (drawn on its own device)."""
    if generator is None:
        return torch.randint(low, high, shape, device=device)
    return torch.randint(low, high, shape, generator=generator, device=generator.device).to(device)


__all__ = ["randint", "randn"]
