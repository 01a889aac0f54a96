"""What is in a maze dataset: counts, cell coverage, where goals were reached, and a picture."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import torch
from tensordict import TensorDict

from torchrl_egrpo.data.datasets import episode_bounds
from torchrl_egrpo.envs.mazes import MazeLayout

__all__ = ["goal_successes", "summarize_maze_dataset", "format_summary", "plot_maze_dataset", "draw_maze"]

# gymnasium-robotics' maze success radius (info["success"]).
ENV_SUCCESS_RADIUS = 0.45


def goal_successes(td: TensorDict, radius: float = ENV_SUCCESS_RADIUS) -> torch.Tensor:
    """Rows where the next state reached the goal it was steering to.

    The env reports the goal of the step before it draws a new one, so
    ``||next achieved_goal - next desired_goal|| <= radius`` marks exactly the
    steps where ``info["success"]`` was true.
    """
    if ("next", "desired_goal") not in td.keys(True):
        raise KeyError("dataset has no desired_goal: goal successes cannot be counted")
    d = torch.linalg.vector_norm(td["next", "achieved_goal"] - td["next", "desired_goal"], dim=-1)
    return d <= radius


def summarize_maze_dataset(
    td: TensorDict, layout: MazeLayout, name: str = "dataset", radius: float = ENV_SUCCESS_RADIUS
) -> dict:
    """Episodes, steps, goal successes (within ``radius``: PointMaze 0.45, AntMaze 0.5), free-cell coverage
    and success coverage."""
    _, lengths = episode_bounds(td["episode"])
    xy = td["achieved_goal"].numpy()
    cells = layout.cell_ids(xy)
    visited = np.unique(cells[cells >= 0])
    out = {
        "dataset": name,
        "maze": layout.name,
        "episodes": int(lengths.numel()),
        "steps": int(td.shape[0]),
        "mean_episode_length": float(lengths.float().mean()),
        "free_cells": layout.num_free_cells,
        "cells_visited": int(visited.size),
        "cell_coverage": visited.size / layout.num_free_cells,
    }
    if ("next", "desired_goal") in td.keys(True):
        succ = goal_successes(td, radius).numpy()
        succ_cells = layout.cell_ids(td["next", "achieved_goal"].numpy()[succ])
        succ_cells = np.unique(succ_cells[succ_cells >= 0])
        out.update(
            goal_successes=int(succ.sum()),
            successes_per_1k_steps=1000.0 * succ.sum() / max(td.shape[0], 1),
            success_cells=int(succ_cells.size),
            success_cell_coverage=succ_cells.size / layout.num_free_cells,
        )
    return out


def format_summary(summary: dict) -> str:
    lines = [f"Dataset {summary['dataset']} (maze {summary['maze']})"]
    lines.append(f"  episodes            {summary['episodes']:>10d}")
    lines.append(
        f"  steps               {summary['steps']:>10d}   (mean episode length {summary['mean_episode_length']:.0f})"
    )
    if "goal_successes" in summary:
        lines.append(
            f"  goal successes      {summary['goal_successes']:>10d}   ({summary['successes_per_1k_steps']:.1f} per 1k steps, "
            f"in {summary['success_cells']}/{summary['free_cells']} cells)"
        )
    lines.append(
        f"  cell coverage       {summary['cell_coverage']:>10.1%}   ({summary['cells_visited']}/{summary['free_cells']} free cells visited)"
    )
    return "\n".join(lines)


def draw_maze(ax, layout: MazeLayout, color: str = "0.25") -> None:
    """Walls of ``layout`` as filled squares, in world coordinates."""
    import matplotlib.patches as patches

    s = layout.scaling
    for r in range(layout.n_rows):
        for c in range(layout.n_cols):
            if layout.walls[r, c]:
                x, y = layout.cell_center((r, c))
                ax.add_patch(patches.Rectangle((x - s / 2, y - s / 2), s, s, color=color, lw=0))
    ax.set_xlim(-layout.n_cols * s / 2, layout.n_cols * s / 2)
    ax.set_ylim(-layout.n_rows * s / 2, layout.n_rows * s / 2)
    ax.set_aspect("equal")
    ax.set_xticks([])
    ax.set_yticks([])


def plot_maze_dataset(
    td: TensorDict,
    layout: MazeLayout,
    path: str | Path,
    title: str = "",
    max_points: int = 20000,
    radius: float = ENV_SUCCESS_RADIUS,
) -> Path:
    """Save a PNG: dataset states (coloured by episode), reached goals, evaluation task."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(1.0 + 0.5 * layout.n_cols, 0.5 + 0.5 * layout.n_rows), dpi=120)
    draw_maze(ax, layout)
    xy = td["achieved_goal"].numpy()
    step = max(1, xy.shape[0] // max_points)
    ax.scatter(xy[::step, 0], xy[::step, 1], c=td["episode"].numpy()[::step], s=1, cmap="viridis", alpha=0.5, lw=0)
    if ("next", "desired_goal") in td.keys(True):
        hits = td["next", "achieved_goal"].numpy()[goal_successes(td, radius).numpy()]
        hits = hits[:: max(1, hits.shape[0] // 400)]  # a readable sample, not a red carpet
        ax.scatter(hits[:, 0], hits[:, 1], marker="x", s=8, c="tab:red", lw=0.6, alpha=0.7, label="goal reached")
    task = layout.eval_tasks[0]
    for cell, mark, label in ((task.start, "o", "eval start"), (task.goal, "*", "eval goal")):
        x, y = layout.cell_center(cell)
        ax.scatter([x], [y], marker=mark, s=120, c="tab:orange", edgecolors="k", label=label, zorder=5)
    ax.legend(loc="upper right", fontsize=6, framealpha=0.8)
    ax.set_title(title or layout.name, fontsize=8)
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.tight_layout()
    fig.savefig(path)
    plt.close(fig)
    return path
