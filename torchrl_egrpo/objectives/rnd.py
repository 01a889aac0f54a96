"""Random network distillation (Burda et al. 2019): the novelty bonus of the ``sac_rnd`` and ExPLORe baselines."""

from __future__ import annotations

from collections.abc import Sequence

import torch
from tensordict import TensorDict, TensorDictBase
from tensordict.utils import NestedKey
from torch import nn
from torchrl.envs.transforms.rnd import RunningMeanStd
from torchrl.objectives import RNDLoss

from torchrl_egrpo.modules.networks import mlp
from torchrl_egrpo.modules.normalization import Normalizer


class RNDBonus(nn.Module):
    """Random network distillation: bonus = ||f(x) - f_target(x)||^2 / running std, times ``coef``.

    ``x`` is the concatenation of ``in_keys`` read from a batch, each normalised
    by its own :class:`Normalizer` (or passed through). The predictor is
    trained with torchrl's :class:`~torchrl.objectives.RNDLoss` on the same
    inputs (on ``update_fraction`` of each batch, the paper's 25%). The bonus
    is computed at update time with the current predictor (off-policy, so a
    stored bonus would go stale) and divided by the running standard
    deviation of the raw errors (:class:`RunningMeanStd`), then clipped at
    ``clip`` so that one novel state cannot dominate the TD targets.

    Args:
        in_keys: batch entries to concatenate (e.g. ``[("next", "observation")]``
            for RND on next states, ``["observation", "action"]`` for ExPLORe).
        in_dims: their sizes.
        normalizers: one per key (``None`` for none).

    Keyword Args:
        coef: bonus scale. hidden, depth, feature_dim: predictor and target MLPs.
        clip: upper bound of the normalised error.
    """

    def __init__(
        self,
        in_keys: Sequence[NestedKey],
        in_dims: Sequence[int],
        normalizers: Sequence[Normalizer | None] | None = None,
        *,
        coef: float = 1.0,
        hidden: int = 256,
        depth: int = 2,
        feature_dim: int = 64,
        clip: float = 5.0,
        update_fraction: float = 0.25,
    ):
        super().__init__()
        if not coef > 0:
            raise ValueError(f"RND coef must be > 0, got {coef}")
        self.in_keys = [tuple(k) if not isinstance(k, str) else k for k in in_keys]
        normalizers = list(normalizers) if normalizers is not None else [None] * len(in_keys)
        self.normalizers = nn.ModuleList([n if n is not None else nn.Identity() for n in normalizers])
        dim = sum(int(d) for d in in_dims)
        self.predictor = mlp(dim, feature_dim, hidden, depth, act="relu", layer_norm=False)
        self.target = mlp(dim, feature_dim, hidden, depth, act="relu", layer_norm=False)
        self.loss_module = RNDLoss(self.predictor, self.target, update_fraction=update_fraction)
        self.loss_module.set_keys(observation="rnd_input")
        self.error_stats = RunningMeanStd(shape=())
        self.coef, self.clip = float(coef), float(clip)

    def inputs(self, batch: TensorDictBase) -> torch.Tensor:
        return torch.cat([n(batch.get(k).float()) for n, k in zip(self.normalizers, self.in_keys)], -1)

    def loss(self, batch: TensorDictBase) -> torch.Tensor:
        x = self.inputs(batch)
        return self.loss_module(TensorDict({"rnd_input": x}, batch_size=x.shape[:-1]))["loss_predictor"]

    @torch.no_grad()
    def forward(self, batch: TensorDictBase) -> torch.Tensor:
        """The bonus of every row, ``[*batch, 1]`` (also updates the error statistics)."""
        x = self.inputs(batch)
        error = (self.predictor(x) - self.target(x)).pow(2).mean(-1)
        self.error_stats.update(error)
        scaled = error / self.error_stats.var.clamp_min(1e-8).sqrt()
        return self.coef * scaled.clamp_max(self.clip).unsqueeze(-1)


__all__ = ["RNDBonus"]
