"""torchrl's :class:`~torchrl.objectives.SoftUpdate` with the Polyak step done as one foreach call.

``SoftUpdate.step`` walks the loss's parameter TensorDicts on every call
(``items``, ``get`` of the target, ``.data`` views, a TensorDict ``lerp_``):
at the cpu preset that was 2 ms of a 15 ms guided SAC update, more than the
twin critics' forward (BENCHMARKS.md). The tensors it pairs never change (the
loss keeps its parameters and loads state dicts into them in place), so here
the (target, source) leaves are collected once and each step is a single
``torch._foreach_lerp_``: the same ``target <- target + tau (source - target)``.
"""

from __future__ import annotations

import torch
from torchrl.objectives import SoftUpdate


class ForeachSoftUpdate(SoftUpdate):
    """:class:`SoftUpdate` (same arguments, same state dict) whose ``step`` is one foreach lerp.

    Example:
        >>> updater = ForeachSoftUpdate(loss, tau=0.005)
        >>> ...; optimizer.step(); updater.step()
    """

    _leaves: tuple[list[torch.Tensor], list[torch.Tensor]] | None = None

    def init_(self) -> None:
        super().init_()
        self._leaves = None

    def _pairs(self) -> tuple[list[torch.Tensor], list[torch.Tensor]]:
        if self._leaves is None:
            targets, sources = [], []
            for key, source in self._sources.items(include_nested=True, leaves_only=True):
                key = (key,) if isinstance(key, str) else key
                targets.append(self._targets.get((f"target_{key[0]}", *key[1:])).data)
                sources.append(source.data)
            self._leaves = targets, sources
        return self._leaves

    @torch.no_grad()
    def step(self) -> None:
        if not self.initialized:
            raise RuntimeError(f"{type(self).__name__} must be initialized (`init_()`) before calling step()")
        targets, sources = self._pairs()
        torch._foreach_lerp_(targets, sources, 1.0 - self.eps)


__all__ = ["ForeachSoftUpdate"]
