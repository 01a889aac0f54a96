"""Re-evaluate finished egrpo-train runs: deterministic (the benchmark's protocol) against stochastic actions.

    python benchmarks/studies/eval_modes.py runs/train/pointmaze_medium__egrpo__cpu__seed*/ --episodes 50

The recipe evaluates the final policy with 10 deterministic episodes (the
policy's mean action) every ``online.eval_every`` env steps. This script loads
each run's last checkpoint (``egrpo_recipes.train.load_run``) and measures the
same policy on ``--episodes`` episodes (the benchmark's tasks in turn, as in
training) twice: with deterministic actions and with the stochastic policy that
collected the training episodes. A gap between the two says whether a low
evaluation is the mean action's fault or the policy's. Writes a CSV (one row per
run and mode) and prints a table with 95% bootstrap CIs over episodes.

On a maze it also says which tasks fail. Each episode's task is read from its first step (the
start and goal cells of the benchmark's evaluation tasks), so the CSV has ``task<j>`` columns
(success on task ``j``), and a second table gives each task's start and goal cells, its maze
distance, and its success over the runs. With ``--plot DIR``, each run's deterministic episodes
are drawn there (``<run>__tasks.png``): one panel per task, the path over V(., g) of the run's
offline stage, with pi_h's subgoals every 10 steps (where a task fails, this shows whether V,
pi_h or the low-level policy is at fault).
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


def task_ids(rollout, layout) -> np.ndarray:
    """Which of ``layout``'s evaluation tasks each episode ran, by its start and goal cells at the first step
    (-1: none of them)."""
    start = layout.rowcol_of(rollout.get("achieved_goal")[:, 0].numpy())
    goal = layout.rowcol_of(rollout.get("desired_goal")[:, 0].numpy())
    ids = np.full(len(start), -1)
    for j, task in enumerate(layout.eval_tasks):
        ids[(start == task.start).all(-1) & (goal == task.goal).all(-1)] = j
    return ids


def by_task(successes: np.ndarray, ids: np.ndarray, n_tasks: int) -> dict[str, float]:
    """Success per evaluation task, from each episode's task id (nan: no episode of it)."""
    return {f"task{j}": float(successes[ids == j].mean()) if (ids == j).any() else float("nan") for j in range(n_tasks)}


def plot_tasks(run, rollout, ids: np.ndarray, path: Path) -> None:
    """One panel per evaluation task: its first deterministic episode over V(., g) (when the run has an offline
    stage), with pi_h's subgoals every 10 steps coloured by time."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from torchrl_egrpo.evaluation.diagnostics import maze_observation_fn, value_image

    layout, n = run.layout, len(run.layout.eval_tasks)
    fig, axes = plt.subplots(1, n, figsize=(4.2 * n, 3.6), squeeze=False)
    done = rollout.get(("next", "done")).squeeze(-1).numpy()
    success = rollout.get(("next", "success")).squeeze(-1).numpy()
    for j, ax in enumerate(axes[0]):
        ax.set_xticks([]), ax.set_yticks([])
        episodes = np.flatnonzero(ids == j)
        if not len(episodes):
            ax.set_title(f"task {j}: no episode")
            continue
        i = episodes[0]
        end = int(np.argmax(done[i])) + 1 if done[i].any() else done.shape[1]
        path_xy = rollout.get("achieved_goal")[i, :end].numpy()
        goal = rollout.get("desired_goal")[i, 0].numpy()
        if run.stage is not None:
            obs_fn = maze_observation_fn(rollout.get("observation").shape[-1])
            image, extent = value_image(run.stage.value, layout, goal, observation_fn=obs_fn)
            ax.imshow(image, extent=extent, origin="upper", cmap="viridis", interpolation="nearest")
        ax.plot(path_xy[:, 0], path_xy[:, 1], c="white", lw=1.2)
        if "subgoal" in rollout.keys():
            sub = rollout.get("subgoal")[i, :end:10].numpy()
            ax.scatter(sub[:, 0], sub[:, 1], s=8, c=np.arange(len(sub)), cmap="autumn", zorder=3)
        ax.plot(*path_xy[0], "o", c="tab:orange", ms=8, mec="k")
        ax.plot(*goal, "*", c="tab:red", ms=13, mec="k")
        ax.set_title(f"task {j}: {'reached' if success[i, :end].any() else 'not reached'} in {end} steps")
    fig.suptitle(f"{run.cfg.benchmark.name} {run.cfg.algo.name} seed {run.cfg.seed}: path (white), pi_h's subgoals")
    fig.tight_layout()
    fig.savefig(path, dpi=90)
    plt.close(fig)


def evaluate_run(path: Path, episodes: int, seed: int, plot_dir: Path | None = None) -> list[dict]:
    run = load_run(path)
    tasks = list(run.layout.eval_tasks) if run.layout is not None else []
    rows = []
    for name, mode in MODES.items():
        torch.manual_seed(seed)
        env = run.make_env(num_envs=episodes, seed=seed)
        m, rollout = evaluate_success(env, run.learner.actor, run.max_episode_steps, exploration=mode)
        ok = m["successes"].numpy().astype(np.float64)  # k / n exactly in the CSV
        env.close(raise_if_closed=False)
        ids = task_ids(rollout, run.layout) if tasks else None
        if plot_dir is not None and tasks and name == "deterministic":
            plot_dir.mkdir(parents=True, exist_ok=True)
            plot_tasks(run, rollout, ids, plot_dir / f"{path.name}__tasks.png")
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
                **(by_task(ok, ids, len(tasks)) if tasks else {}),
            }
        )
    return rows, run.layout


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
    p.add_argument("--plot", type=Path, default=None, help="a folder for each maze run's episodes, per task (PNG)")
    args = p.parse_args(argv)
    if args.episodes < 1:
        p.error(f"--episodes must be at least 1, got {args.episodes}")
    rows, layouts = [], []
    for path in tqdm(args.runs, desc="runs"):
        run_rows, layout = evaluate_run(path, args.episodes, args.seed, args.plot)
        rows += run_rows
        layouts.append(layout)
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
    one_maze = all(lay is not None and lay.maze_map == layouts[0].maze_map for lay in layouts)
    if one_maze:  # the runs share their tasks
        print_tasks(rows, layouts[0])
    print(f"wrote {args.out}")
    return rows


if __name__ == "__main__":
    main()
