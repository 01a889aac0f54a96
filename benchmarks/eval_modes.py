"""Re-evaluate finished egrpo-train runs: deterministic (the benchmark's protocol) against stochastic actions.

    python benchmarks/eval_modes.py runs/train/pointmaze_medium__egrpo__cpu__seed*/ --episodes 50

The recipe evaluates the final policy with 10 deterministic episodes (the
policy's mean action) every ``online.eval_every`` env steps. This script loads
each run's last checkpoint (``egrpo_recipes.train.load_run``) and measures the
same policy on ``--episodes`` episodes (the benchmark's tasks in turn, as in
training) twice: with deterministic actions and with the stochastic policy that
collected the training episodes. A gap between the two says whether a low
evaluation is the mean action's fault or the policy's. Writes a CSV (one row per
run and mode) and prints a table with 95% bootstrap CIs over episodes.

On a maze it also says which tasks fail: episode ``i`` runs task ``i mod n`` (each batched
copy starts its own cycle of the benchmark's ``n`` evaluation tasks), so the CSV has
``task<j>`` columns (success on task ``j``) and a second table gives each task's start and
goal cells, its maze distance, and its success over the runs.
"""

from __future__ import annotations

import argparse
import csv
from pathlib import Path

import numpy as np
import torch
from egrpo_recipes.train import load_run
from torchrl.envs.utils import ExplorationType
from tqdm.auto import tqdm

from torchrl_egrpo.evaluation import evaluate_success
from torchrl_egrpo.evaluation.statistics import mean, stratified_bootstrap_ci

MODES = {"deterministic": ExplorationType.DETERMINISTIC, "stochastic": ExplorationType.RANDOM}


def by_task(successes: np.ndarray, n_tasks: int) -> dict[str, float]:
    """Success per evaluation task: episode ``i`` ran task ``i mod n_tasks`` (nan: no episode of it)."""
    return {
        f"task{j}": float(successes[j::n_tasks].mean()) if len(successes[j::n_tasks]) else float("nan")
        for j in range(n_tasks)
    }


def evaluate_run(path: Path, episodes: int, seed: int) -> list[dict]:
    run = load_run(path)
    tasks = list(run.layout.eval_tasks) if run.layout is not None else []
    rows = []
    for name, mode in MODES.items():
        torch.manual_seed(seed)
        env = run.make_env(num_envs=episodes, seed=seed)
        m, _ = evaluate_success(env, run.learner.actor, run.max_episode_steps, exploration=mode)
        ok = m["successes"].numpy().astype(np.float64)  # k / n exactly in the CSV
        env.close(raise_if_closed=False)
        low, high = stratified_bootstrap_ci(ok, mean)
        rows.append(
            {
                "run": path.name,
                "algo": run.cfg.algo.name,
                "seed": int(run.cfg.seed),
                "env_steps": int(run.metrics[-1]["env_steps"]) if run.metrics else 0,
                "mode": name,
                "episodes": len(ok),
                "success_rate": float(ok.mean()),
                "ci_low": low,
                "ci_high": high,
                **(by_task(ok, len(tasks)) if tasks else {}),
            }
        )
    return rows


def print_tasks(rows: list[dict], layout) -> None:
    """Markdown: each evaluation task's cells, maze distance and success (deterministic, mean over runs)."""
    det = [r for r in rows if r["mode"] == "deterministic"]
    print("\n| task | start -> goal (row, col) | maze distance (cells) | success, deterministic (mean over runs) |")
    print("| --- | --- | --- | --- |")
    for j, task in enumerate(layout.eval_tasks):
        cells = len(layout.shortest_path(task.start, task.goal)) - 1
        share = np.nanmean([r[f"task{j}"] for r in det])
        print(f"| {j} | {task.start} -> {task.goal} | {cells} | {share:.2f} |")


def main(argv=None) -> list[dict]:
    p = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    p.add_argument("runs", nargs="+", type=Path, help="egrpo-train run directories (with checkpoint.pt)")
    p.add_argument("--episodes", type=int, default=50, help="episodes per run and mode (tasks in turn)")
    p.add_argument("--seed", type=int, default=20_000, help="env and sampling seed (not the training's eval seed)")
    p.add_argument(
        "--out", type=Path, default=Path("benchmarks/results/eval_modes.csv"), help="CSV (one row per run and mode)"
    )
    args = p.parse_args(argv)
    if args.episodes < 1:
        p.error(f"--episodes must be at least 1, got {args.episodes}")
    rows = []
    for path in tqdm(args.runs, desc="runs"):
        rows += evaluate_run(path, args.episodes, args.seed)
    fields = list(dict.fromkeys(k for r in rows for k in r))  # runs of several mazes: the union of task columns
    args.out.parent.mkdir(parents=True, exist_ok=True)
    with open(args.out, "w", newline="") as f:
        writer = csv.DictWriter(f, fieldnames=fields)
        writer.writeheader()
        writer.writerows(rows)
    print("| run | env steps | deterministic [95% CI] | stochastic [95% CI] |")
    print("| --- | --- | --- | --- |")
    for det, sto in zip(rows[::2], rows[1::2], strict=True):
        cell = lambda r: f"{r['success_rate']:.2f} [{r['ci_low']:.2f}, {r['ci_high']:.2f}]"  # noqa: E731
        print(f"| {det['run']} | {det['env_steps']:,} | {cell(det)} | {cell(sto)} |")
    layout = load_run(args.runs[0]).layout
    if layout is not None and len({r["run"].split("__")[0] for r in rows}) == 1:  # one maze: its tasks
        print_tasks(rows, layout)
    print(f"wrote {args.out}")
    return rows


if __name__ == "__main__":
    main()
