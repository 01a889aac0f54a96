"""torchrl's :class:`~torchrl.objectives.SoftUpdate` with the Polyak step done as one foreach call.

``SoftUpdate.step`` walks the loss's parameter TensorDicts on every call
(``items``, ``get`` of the target, ``.data`` views, a TensorDict ``lerp_``):
at the cpu preset that was 2 ms of a 15 ms guided SAC update, more than the
twin critics' forward (BENCHMARKS.md). Here the (target, source) parameter
objects are collected once and each step is a single ``torch._foreach_lerp_``
on their current ``.data``: the same ``target <- target + tau (source - target)``.
The loss loads state dicts into the same objects, and moving or casting it
swaps their ``.data`` (read at every step); the objects are collected again
whenever torchrl erases the loss's cache (``LossModule._apply``), in case a
move replaced them.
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
        cache = self.loss_module.__dict__.setdefault("_cache", {})  # erased by LossModule._apply
        if self._leaves is None or cache.get("foreach_soft_update") is not self:
            targets, sources = [], []
            for key, source in self._sources.items(include_nested=True, leaves_only=True):
                key = (key,) if isinstance(key, str) else key
                targets.append(self._targets.get((f"target_{key[0]}", *key[1:])))
                sources.append(source)
            self._leaves = targets, sources
            cache["foreach_soft_update"] = self
        return self._leaves

    @torch.no_grad()
    def step(self) -> None:
        if not self.initialized:
            raise RuntimeError(f"{type(self).__name__} must be initialized (`init_()`) before calling step()")
        targets, sources = self._pairs()
        torch._foreach_lerp_([t.data for t in targets], [s.data for s in sources], 1.0 - self.eps)


__all__ = ["ForeachSoftUpdate"]
