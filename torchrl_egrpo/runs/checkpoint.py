"""Checkpoint files: one name, and a write that a kill cannot leave half done."""

from __future__ import annotations

import os
from pathlib import Path

import torch

CHECKPOINT = "checkpoint.pt"


def atomic_save(obj, path: str | Path) -> Path:
    """``torch.save`` to a temporary file, then rename: a kill mid-write leaves the previous file intact."""
    path = Path(path)
    tmp = path.with_suffix(".tmp")
    torch.save(obj, tmp)
    os.replace(tmp, path)
    return path


__all__ = ["CHECKPOINT", "atomic_save"]
