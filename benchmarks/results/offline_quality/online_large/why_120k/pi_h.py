"""What large's 120k pi_h has that its 20k pi_h lacks: measures of pi_h beyond the one-step shares.

    python benchmarks/results/offline_quality/online_large/why_120k/pi_h.py \
        --stage 20k=$R/large_g0.999_u20000_diff --stage 120k=$R/large_g0.999_u120000 \
        --support data points reachable

The swap test found that the 120k stage's pi_h, not its V, is what solves large online; yet the one-step shares
(closer, reachable) barely differ between the 20k stage moved onto the data (``points``) and the 120k stage. Per
stage and subgoal support, on random free (s, g) pairs and on the benchmark's evaluation tasks:

- progress: how much nearer the goal (maze distance) the subgoal is than s, in units of the data's k-step reach;
- jitter: how far the subgoal moves when s moves by 0.1 m, and between two draws at the same s (own reach units);
- the chains from each task's start (``task_chains``, drawn in ``pi_h_chains.png``): jump to each subgoal in
  turn; solved when within half a cell of the goal in ``--hops`` jumps; a shortcut when a jump crosses a wall
  (longer by maze distance than straight by more than a cell); valid when solved without one.

Writes ``pi_h.json``, ``pi_h.md`` and ``pi_h_chains.png`` next to this script (``--out`` to change).
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path

import numpy as np
import torch
from egrpo_recipes.analyze import load_stage

from torchrl_egrpo.evaluation.diagnostics import DISTANCE_BINS_CELLS, _pairs, data_reach, one_subgoal, task_chains

HERE = Path(__file__).parent


def subgoals(policy, obs_fn, s: np.ndarray, g: np.ndarray, seed: int) -> np.ndarray:
    s_t, g_t = torch.as_tensor(s, dtype=torch.float32), torch.as_tensor(g, dtype=torch.float32)
    with torch.no_grad():
        return one_subgoal(policy, obs_fn(s_t), g_t, s_t, generator=torch.Generator().manual_seed(seed)).numpy()


def step_measures(policy, obs_fn, layout, reach: float, n_pairs: int, seed: int) -> dict:
    s, g = _pairs(layout, n_pairs, seed)
    sub = subgoals(policy, obs_fn, s, g, seed)
    free = layout.is_free(sub)
    d_s = layout.geodesic_distance(s, g)
    d_sub = np.full(n_pairs, np.nan)
    d_sub[free] = layout.geodesic_distance(sub[free], g[free])
    progress = np.where(free, d_s - np.nan_to_num(d_sub), 0.0) / reach  # a subgoal in a wall: no progress
    rng = np.random.default_rng(seed)
    moved = s + rng.normal(scale=0.1 / np.sqrt(2), size=s.shape)
    ok = layout.is_free(moved)
    jitter_move = np.linalg.norm(subgoals(policy, obs_fn, moved, g, seed) - sub, axis=-1)[ok] / reach
    jitter_draw = np.linalg.norm(subgoals(policy, obs_fn, s, g, seed + 1) - sub, axis=-1) / reach
    bins, edges = [], [*DISTANCE_BINS_CELLS, np.inf]
    for lo, hi in zip(edges[:-1], edges[1:]):
        m = (d_s >= lo * layout.scaling) & (d_s < hi * layout.scaling)
        if m.any():
            bins.append({"from": lo * layout.scaling, "n": int(m.sum()), "progress": float(progress[m].mean())})
    return {"progress": float(progress.mean()), "progress_by_distance": bins,
            "backwards": float((progress < 0).mean()), "jitter_move": float(np.mean(jitter_move)),
            "jitter_draw": float(np.mean(jitter_draw))}


def plot_chains(rows: list[dict], layout, path: Path) -> None:
    """Each stage and support's chains from every task's start (its first draw), over the maze."""
    from matplotlib.figure import Figure

    from torchrl_egrpo.data.summary import draw_maze

    stages = list(dict.fromkeys(r["stage"] for r in rows))
    cols = -(-len(rows) // len(stages))  # one row of panels per stage, one column per support
    fig = Figure(figsize=(4.5 * cols, 3.8 * len(stages)), dpi=100)
    for ax, r in zip(fig.subplots(len(stages), cols, squeeze=False).ravel(), rows):
        draw_maze(ax, layout)
        for i, (chain, task) in enumerate(zip(r["paths"], r["chain_by_task"])):
            c = np.asarray(chain)
            ax.plot(c[:, 0], c[:, 1], "-o", ms=2, lw=1, c=f"C{i}", label=f"task {i}: {task['valid']:.0%} valid")
            ax.scatter(*layout.cell_center(layout.eval_tasks[i].goal), marker="*", s=120, c=f"C{i}", edgecolors="k")
        ax.set_title(f"{r['stage']}, support {r['support']}: chains valid {r['chain_valid']:.0%}", fontsize=9)
        ax.legend(fontsize=6, loc="upper center", bbox_to_anchor=(0.5, -0.02), ncol=3, frameon=False)
    fig.tight_layout()
    fig.savefig(path)


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--stage", action="append", required=True, help="NAME=RUN_DIR, an offline stage")
    p.add_argument("--support", nargs="+", default=["data", "points", "reachable"],
                   help="subgoal.support values, each optionally with more query settings: reachable,select=path")
    p.add_argument("--pairs", type=int, default=1000)
    p.add_argument("--hops", type=int, default=60)
    p.add_argument("--seeds", type=int, default=10, help="chains per evaluation task")
    p.add_argument("--out", type=Path, default=HERE)
    args = p.parse_args()
    rows, layout = [], None
    for item in args.stage:
        name, _, run_dir = item.partition("=")
        for support in args.support:
            support_value, *more = support.split(",")
            query = [f"subgoal.support={support_value}", *(f"subgoal.{item}" for item in more)]
            _, stage, layout, _, obs_fn = load_stage(Path(run_dir), 0, query)
            d = stage.data
            reach = data_reach(d.achieved_goals, d.row_state, d.row_final_state, layout, d.subgoal_steps)
            row = {
                "stage": name,
                "support": support,
                "reach": reach,
                **step_measures(stage.policy, obs_fn, layout, reach, args.pairs, seed=3),
                **task_chains(stage.policy, layout, observation_fn=obs_fn, draws=args.seeds, max_hops=args.hops),
            }
            rows.append(row)
            print({k: (round(v, 3) if isinstance(v, float) else v) for k, v in row.items()
                   if not isinstance(v, list)}, flush=True)
    args.out.mkdir(parents=True, exist_ok=True)
    (args.out / "pi_h.json").write_text(json.dumps(rows, indent=2))
    plot_chains(rows, layout, args.out / "pi_h_chains.png")
    lines = ["| stage | support | progress (reaches/hop) | backwards | jitter, s moved 0.1 m | jitter, redrawn "
             "| chain solved | chain valid | hops |", "|" + " --- |" * 9]
    for r in rows:
        hops = "-" if r["chain_hops"] is None else f"{r['chain_hops']:.1f}"
        lines.append(f"| {r['stage']} | {r['support']} | {r['progress']:.2f} | {r['backwards']:.1%} | "
                     f"{r['jitter_move']:.2f} | {r['jitter_draw']:.2f} | {r['chain_solved']:.0%} | "
                     f"{r['chain_valid']:.0%} | {hops} |")
    (args.out / "pi_h.md").write_text("\n".join(lines) + "\n")
    print("\n".join(lines))


if __name__ == "__main__":
    main()
