"""The offline stage's quality by maze distance, for several pretrained runs and subgoal query settings.

    python benchmarks/studies/offline_quality.py runs/pretrain/large_g0.99_u20000 runs/pretrain/large_g0.999_u20000 \
        --select mean path [--support data points] --out benchmarks/results/offline_quality/large

Loads each ``egrpo-pretrain`` run directory (its ``config.yaml`` and ``checkpoint.pt``; the dataset from the
Minari store, ``MINARI_DATASETS_PATH``) and measures, with the run's own maze and the same pairs for every
setting: value Spearman against the maze distance, and pi_h's subgoals closer to the goal, in free space
and reachable (within what the data covers in k steps of s) by the pair's maze distance, for each
``subgoal.select`` and ``subgoal.support`` given (``--support``: the run's own when left out). Writes ``quality.json``, ``quality.md`` (one table row per run and setting) and
``quality.png`` (both shares against the distance) to ``--out`` and prints the table. The runs' own
``diagnostics.json`` are left as they are.
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path

from egrpo_recipes.stages import build_offline_stage, load_dataset
from omegaconf import OmegaConf, open_dict

from torchrl_egrpo.evaluation.diagnostics import data_reach, maze_observation_fn, subgoal_quality, value_spearman


def measure(run_dir: Path, selects: list[str], n_pairs: int, supports: list[str | None] | None = None) -> list[dict]:
    cfg = OmegaConf.load(run_dir / "config.yaml")
    td, layout = load_dataset(cfg)
    if layout is None:
        raise ValueError(f"{run_dir}: not a maze benchmark")
    rows, spear, reach = [], None, None
    supports = supports or [cfg.subgoal.get("support", "data")]
    # select and support are construction settings of pi_h: a stage per setting, the same weights
    for select, support in ((se, su) for se in selects for su in supports):
        with open_dict(cfg):
            cfg.subgoal.select = select
            cfg.subgoal.support = support
            cfg.device = "cpu"
        stage = build_offline_stage(cfg, td)
        stage.load(run_dir)
        at_rest = maze_observation_fn(stage.data.observations.shape[-1])
        if spear is None:  # V and the data's reach do not depend on the query setting
            data = stage.data
            reach = data_reach(data.achieved_goals, data.row_state, data.row_final_state, layout, data.subgoal_steps)
            spear = value_spearman(stage.value, layout, n_pairs=n_pairs, observation_fn=at_rest)
        quality = subgoal_quality(stage.policy, layout, n_pairs=n_pairs // 2, observation_fn=at_rest, reach=reach)
        rows.append(
            {
                "run": run_dir.name,
                "maze": layout.name,
                "diameter_cells": layout.diameter,
                "updates": stage.step,
                "gamma": float(cfg.value.gamma),
                "mode": str(cfg.policy.mode),
                "select": select,
                "support": cfg.subgoal.support,
                "value_spearman": spear["value_spearman"],
                **quality,
            }
        )
    return rows


def table(rows: list[dict]) -> str:
    spans = {}
    for r in rows:  # every bin any run has, in order (a smaller maze has fewer)
        for b in r["subgoal_closer_by_distance"]:
            spans[b["from"]] = f"{b['from']:g}+" if b["to"] is None else f"{b['from']:g}-{b['to']:g}"
    edges = sorted(spans)
    head = ["run", "select", "support", "Spearman", "closer", "reachable", "free"]
    lines = ["| " + " | ".join(head + [f"closer / reachable, {spans[e]} m" for e in edges]) + " |"]
    lines.append("|" + " --- |" * (len(head) + len(edges)))
    for r in rows:
        bins = {b["from"]: b for b in r["subgoal_closer_by_distance"]}
        cells = [f"{bins[e]['closer']:.0%} / {bins[e]['reachable']:.0%}" if e in bins else "-" for e in edges]
        lines.append(
            f"| {r['run']} | {r['select']} | {r['support']} | {r['value_spearman']:.3f} | {r['subgoal_closer']:.1%} | "
            f"{r['subgoal_reachable']:.1%} | {r['subgoal_free']:.1%} | " + " | ".join(cells) + " |"
        )
    return "\n".join(lines)


def plot(rows: list[dict], path: Path) -> None:
    """Closer and reachable against the pair's maze distance: a colour per run, a line style per query setting."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, axes = plt.subplots(1, 2, figsize=(11, 4), dpi=110, sharey=True)
    runs = list(dict.fromkeys(r["run"] for r in rows))
    settings = list(dict.fromkeys((r["select"], r["support"]) for r in rows))
    cmap = plt.get_cmap("tab10" if len(runs) <= 10 else "tab20")
    for r in rows:
        bins = r["subgoal_closer_by_distance"]
        x = [b["from"] if b["to"] is None else (b["from"] + b["to"]) / 2 for b in bins]
        label = f"{r['run']} ({r['select']}, {r['support']})"
        j = settings.index((r["select"], r["support"]))
        style = {"c": cmap(runs.index(r["run"])), "ls": ["-", "--", ":", "-."][j % 4], "marker": "os^d"[j % 4]}
        axes[0].plot(x, [b["closer"] for b in bins], ms=3, label=label, **style)
        axes[1].plot(x, [b["reachable"] for b in bins], ms=3, label=label, **style)
    for ax, title in zip(axes, ("closer to the goal", "reachable (within the data's k-step reach)")):
        ax.axhline(0.9, c="k", lw=0.6, ls=":")
        ax.set_xlabel("maze distance d(s, g) (bin centre; last bin: its start)")
        ax.set_title(f"subgoals {title}")
        ax.set_ylim(0, 1.02)
    axes[0].set_ylabel("share of pairs")
    axes[1].legend(fontsize=6, loc="lower left")
    fig.tight_layout()
    fig.savefig(path)
    plt.close(fig)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("runs", type=Path, nargs="+")
    parser.add_argument("--select", nargs="+", default=["mean"], choices=["mean", "path"])
    parser.add_argument("--support", nargs="+", choices=["data", "points", "reachable", "none"])
    parser.add_argument("--pairs", type=int, default=4000)
    parser.add_argument("--out", type=Path)
    args = parser.parse_args()
    supports = None if args.support is None else [None if s == "none" else s for s in args.support]
    rows = [row for run in args.runs for row in measure(run, args.select, args.pairs, supports)]
    text = table(rows)
    print(text)
    if args.out:
        args.out.mkdir(parents=True, exist_ok=True)
        (args.out / "quality.json").write_text(json.dumps(rows, indent=2))
        (args.out / "quality.md").write_text(text + "\n")
        plot(rows, args.out / "quality.png")


if __name__ == "__main__":
    main()
