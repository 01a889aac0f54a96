"""Where an online run went: the achieved goal of every collected step, in the order of the env steps.

The analyses of a run's exploration (weighted coverage every 1k env steps, ExPLORe's cell coverage, the state
visitation maps: :mod:`torchrl_egrpo.evaluation.analysis`) need the visited states with their env step.
The replay buffer has them, but only inside ``checkpoint.pt`` (tens of MB with the buffer). ``visits.npz``
keeps just the goal-space positions, in float16 (to 0.03 m at 64 m), about 4 bytes per step, saved with
each checkpoint and cut back to the checkpoint's env steps on a resume.

Row ``i`` is the achieved goal after env step ``i + 1``; the steps of one collected batch ``[num_envs, T]``
are ordered by time, then env (the env step within a batch is the collector's, up to ``num_envs``).
"""

from __future__ import annotations

import os
from pathlib import Path

import numpy as np
import torch
from tensordict import TensorDictBase

VISITS = "visits.npz"
KEY = ("next", "achieved_goal")


class VisitLog:
    """The achieved goals of an online run's steps, appended batch by batch; saved atomically."""

    def __init__(self) -> None:
        self.parts: list[np.ndarray] = []

    def __len__(self) -> int:
        return sum(len(p) for p in self.parts)

    def add(self, data: TensorDictBase) -> None:
        """Append a collected batch (``[T]`` or ``[num_envs, T]``, time last, as TorchRL's collectors give)."""
        goal = data.get(KEY, None)
        if goal is None:
            raise KeyError(f"the collected batch has no {KEY!r}: a visit log needs the achieved goal")
        if data.ndim == 2:  # time first: rows in the order of the env steps
            goal = goal.transpose(0, 1)
        self.parts.append(goal.reshape(-1, goal.shape[-1]).to(torch.float16).cpu().numpy())

    def array(self) -> np.ndarray:
        return np.concatenate(self.parts) if self.parts else np.zeros((0, 0), np.float16)

    def save(self, path: str | Path) -> Path:
        path = Path(path)
        tmp = path.with_name(path.stem + ".tmp.npz")
        self.parts = [self.array()]  # one block from here on: the next save does not join every batch again
        np.savez_compressed(tmp, achieved_goal=self.parts[0])
        os.replace(tmp, path)
        return path

    @classmethod
    def load(cls, path: str | Path, env_steps: int) -> VisitLog:
        """The log of a run resumed at ``env_steps``: the saved rows up to there (none if no file)."""
        log = cls()
        path = Path(path)
        if path.exists():
            with np.load(path) as f:
                log.parts.append(f["achieved_goal"][:env_steps])
        return log


def read_visits(run_dir: str | Path) -> tuple[np.ndarray, np.ndarray]:
    """(achieved goals ``[N, d]`` as float64, their env steps ``[N]``, 1 to N) of a run directory."""
    with np.load(Path(run_dir) / VISITS) as f:
        goal = f["achieved_goal"].astype(np.float64)
    return goal, np.arange(1, len(goal) + 1)


__all__ = ["VISITS", "VisitLog", "read_visits"]
