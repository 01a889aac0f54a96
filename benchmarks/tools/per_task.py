"""Online success per evaluation task, from the training episodes an archived run's ``visits.npz`` holds.

    python benchmarks/tools/per_task.py --runs benchmarks/results/offline_quality/online_large/runs \
        egrpo_points_stage20k egrpo_reachable_stage20k --out per_task.csv

The evaluation logs one success rate over all tasks; on PointMaze the training episodes cycle through the same
tasks, one env each from its own offset, so the visit log tells which task a run solves. Row ``i`` of
``visits.npz`` is the achieved goal after env step ``i + 1``, ``num_envs`` rows per step (time, then env): one
env's steps are every ``num_envs``-th row. An episode ends where that env's goal changes or its position jumps
(a reset). Its task is the one with its goal and the start nearest its first position (two of large's tasks share a
goal); it is solved when it comes within ``--radius`` of the goal. Only the episodes begun in the second half
of the run count (``--from``). Writes one row per run to ``--out``.
"""

from __future__ import annotations

import argparse
import csv
from pathlib import Path

import numpy as np
from egrpo_recipes.stages import maze_layout
from omegaconf import OmegaConf


def episodes(achieved: np.ndarray, goals: np.ndarray, num_envs: int):
    """(env, first row, end row) of each episode in one env's stream (rows ``env::num_envs``)."""
    for env in range(num_envs):
        a, g = achieved[env::num_envs], goals[env::num_envs]
        cut = (np.linalg.norm(g[1:] - g[:-1], axis=-1) > 1e-3) | (np.linalg.norm(a[1:] - a[:-1], axis=-1) > 0.6)
        starts = np.flatnonzero(np.r_[True, cut])
        for i0, i1 in zip(starts, np.r_[starts[1:], len(a)]):
            yield a[i0:i1], g[i0], i0 * num_envs


def per_task(run: Path, radius: float, start_share: float) -> tuple[list[int], list[int]]:
    cfg = OmegaConf.load(run / "config.yaml")
    layout = maze_layout(cfg.benchmark)
    starts = np.stack([layout.cell_center(t.start) for t in layout.eval_tasks])
    task_goals = np.stack([layout.cell_center(t.goal) for t in layout.eval_tasks])
    with np.load(run / "visits.npz") as f:
        achieved, goals = f["achieved_goal"].astype(np.float64), f["desired_goal"].astype(np.float64)
    solved, count = [0] * len(starts), [0] * len(starts)
    for a, g, row in episodes(achieved, goals, int(cfg.online.num_envs)):
        if row < start_share * len(achieved):
            continue
        same_goal = np.flatnonzero(np.linalg.norm(task_goals - task_goals[np.argmin(np.linalg.norm(task_goals - g, axis=-1))], axis=-1) < 1e-6)
        task = same_goal[np.argmin(np.linalg.norm(starts[same_goal] - a[0], axis=-1))]
        count[task] += 1
        solved[task] += bool((np.linalg.norm(a - g, axis=-1) < radius).any())
    return solved, count


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("tags", nargs="+", help="run tags: pointmaze_large__egrpo<tag>... under --runs")
    p.add_argument("--benchmark", default="pointmaze_large")
    p.add_argument("--runs", type=Path, required=True, help="a folder of egrpo-train run directories")
    p.add_argument("--radius", type=float, default=0.45, help="PointMaze's success distance")
    p.add_argument("--from", dest="start_share", type=float, default=0.5)
    p.add_argument("--out", type=Path, default=Path("per_task.csv"))
    args = p.parse_args()
    rows = []
    for tag in args.tags:
        runs = sorted(args.runs.glob(f"{args.benchmark}__{tag}__*__seed*"))
        if not runs:
            raise SystemExit(f"no run {args.benchmark}__{tag}__*__seed* under {args.runs}")
        for run in runs:
            if not (run / "visits.npz").exists():
                print(f"{run.name}: no visits.npz (its code did not log visits), left out")
                continue
            solved, count = per_task(run, args.radius, args.start_share)
            rows.append({"run": run.name, **{f"task{i}": f"{s}/{n}" for i, (s, n) in enumerate(zip(solved, count))}})
            print("  ".join(str(v) for v in rows[-1].values()))
    with open(args.out, "w", newline="") as f:
        w = csv.DictWriter(f, fieldnames=list(rows[0]), lineterminator="\n")
        w.writeheader()
        w.writerows(rows)
    print(f"wrote {args.out}")


if __name__ == "__main__":
    main()
