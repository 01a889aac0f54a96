"""Where an online run went: the achieved goal of every collected step, in the order of the env steps, and
the goal its episode was given.

The analyses of a run's exploration (weighted coverage every 1k env steps, ExPLORe's cell coverage, the state
visitation maps: :mod:`torchrl_egrpo.evaluation.analysis`) need the visited states with their env step.
The replay buffer has them, but only inside ``checkpoint.pt`` (tens of MB with the buffer). ``visits.npz``
keeps just the goal-space positions, in float16 (to 0.03 m at 64 m), about 4 bytes per step, saved with
each checkpoint and cut back to the checkpoint's env steps on a resume. The episode's goal (``desired_goal``)
is kept beside them when the env has one: a benchmark with several tasks gives each episode its own goal,
and the weighted coverage weighs each visit by its distance to that goal.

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
GOAL_KEY = ("next", "desired_goal")  # the step's episode's goal (``next`` of the last step is still its own)


class VisitLog:
    """The achieved goals of an online run's steps, appended batch by batch; saved atomically."""

    def __init__(self) -> None:
        self.parts: list[np.ndarray] = []
        self.goal_parts: list[np.ndarray] = []  # empty when the env has no desired goal

    def __len__(self) -> int:
        return sum(len(p) for p in self.parts)

    def add(self, data: TensorDictBase) -> None:
        """Append a collected batch (``[T]`` or ``[num_envs, T]``, time last, as TorchRL's collectors give)."""
        goal = data.get(KEY, None)
        if goal is None:
            raise KeyError(f"the collected batch has no {KEY!r}: a visit log needs the achieved goal")
        self.parts.append(_rows(goal, data.ndim))
        desired = data.get(GOAL_KEY, None)
        if desired is not None and len(self.goal_parts) == len(self.parts) - 1:  # kept only from the first step
            self.goal_parts.append(_rows(desired, data.ndim))

    def array(self) -> np.ndarray:
        return np.concatenate(self.parts) if self.parts else np.zeros((0, 0), np.float16)

    def goals(self) -> np.ndarray | None:
        """The episode goal of every row, or ``None`` when the log has none for some rows."""
        if not self.goal_parts or len(self.goal_parts) != len(self.parts):
            return None
        return np.concatenate(self.goal_parts)

    def save(self, path: str | Path) -> Path:
        path = Path(path)
        tmp = path.with_name(path.stem + ".tmp.npz")
        goals = self.goals()
        rows = self.array()
        self.parts = [rows] if len(rows) else []  # one block from here on: the next save does not join them again
        self.goal_parts = [] if goals is None or not len(rows) else [goals]
        np.savez_compressed(tmp, achieved_goal=rows, **({} if goals is None else {"desired_goal": goals}))
        os.replace(tmp, path)
        return path

    @classmethod
    def load(cls, path: str | Path, env_steps: int) -> VisitLog:
        """The log of a run resumed at ``env_steps``: the saved rows up to there (none if no file)."""
        log = cls()
        path = Path(path)
        if path.exists():
            with np.load(path) as f:
                rows = f["achieved_goal"][:env_steps]  # each f[...] decompresses the array again: read once
                if len(rows):  # a log saved at 0 env steps holds nothing to go on from
                    log.parts.append(rows)
                    if "desired_goal" in f:
                        log.goal_parts.append(f["desired_goal"][:env_steps])
        return log


def read_visits(run_dir: str | Path) -> tuple[np.ndarray, np.ndarray]:
    """(achieved goals ``[N, d]`` as float64, their env steps ``[N]``, 1 to N) of a run directory."""
    with np.load(Path(run_dir) / VISITS) as f:
        goal = f["achieved_goal"].astype(np.float64)
    return goal, np.arange(1, len(goal) + 1)


def read_episode_goals(run_dir: str | Path) -> np.ndarray | None:
    """The goal of each visit's episode ``[N, d]`` (float64), or ``None`` for a run that did not log them."""
    with np.load(Path(run_dir) / VISITS) as f:
        return f["desired_goal"].astype(np.float64) if "desired_goal" in f else None


def _rows(value: torch.Tensor, ndim: int) -> np.ndarray:
    if ndim == 2:  # time first: rows in the order of the env steps
        value = value.transpose(0, 1)
    return value.reshape(-1, value.shape[-1]).to(torch.float16).cpu().numpy()


__all__ = ["VISITS", "VisitLog", "read_episode_goals", "read_visits"]
