"""The offline-to-online baselines' offline phases: success on the evaluation tasks against offline updates.

    python benchmarks/studies/offline_rl_phases.py --root runs/pretrain_rl
    python benchmarks/studies/offline_rl_phases.py --root ~/phases --archive benchmarks/results/offline_to_online/phases
    python benchmarks/studies/offline_rl_phases.py --root benchmarks/results/offline_to_online_table/pointmaze_large/phases

Reads every phase under ``--root`` that evaluated itself (``offline_rl.eval_every`` > 0: ``offline_eval.csv``):
``egrpo-train algo=iql|bc|awac|cql|cal_ql|pex|spot``'s ``offline_rl_dir``, named
``<benchmark>__<algo>__<preset>__seed<s>``, or a table's phase (``offline_to_online.py``: ``<benchmark>__<algo><tag>``,
its pretrain seed 0). Prints a table per benchmark (success before any update, its best and where, at the end, the
mean of the evaluations in each half of the phase, and the updates done), draws ``<out>/<benchmark>__offline_success.png``
(success vs updates, one line per phase, and its running mean over ``--smooth`` evaluations) and, with
``--archive``, copies each phase's light files (``offline_eval.csv``, ``offline_rl.json``) there, so a fresh clone
redraws the figure with ``--root`` on the archive. One evaluation is 10 episodes (a standard error of up to 0.16):
the half-means are what a phase's level is read from.
"""

from __future__ import annotations

import argparse
import csv
import shutil
from pathlib import Path

LIGHT = ("offline_eval.csv", "offline_rl.json")
RESULTS = Path(__file__).resolve().parents[1] / "results" / "offline_to_online"


def read_phases(root: Path) -> list[dict]:
    """Each evaluated phase under ``root``: its name's parts and its evaluation rows (floats), by name."""
    phases = []
    for path in sorted(Path(root).glob("*__*")):
        rows_file = path / "offline_eval.csv"
        if not rows_file.exists():
            continue
        parts = path.name.split("__")
        if len(parts) == 4 and parts[3].startswith("seed"):  # egrpo-train's own offline_rl_dir
            benchmark, algo, preset, seed = parts[0], parts[1], parts[2], int(parts[3].removeprefix("seed"))
        elif len(parts) == 2:  # a table's phase, shared by its seeds (pretrain seed 0)
            (benchmark, algo), preset, seed = parts, "", 0
        else:
            raise SystemExit(f"{path}: not a phase's name (<benchmark>__<algo>__<preset>__seed<s> or "
                             "<benchmark>__<algo><tag>)")
        with open(rows_file) as f:
            rows = [{k: float(v) for k, v in row.items()} for row in csv.DictReader(f)]
        if rows:
            complete = (path / "offline_rl.json").exists()
            phases.append(dict(path=path, benchmark=benchmark, algo=algo, preset=preset, seed=seed, rows=rows,
                               complete=complete))
    return phases


def half_means(rows: list[dict]) -> tuple[float, float]:
    """The mean success of the evaluations after the first update in the phase's first half of updates, and in its
    second (the middle evaluation counted in the first)."""
    last = rows[-1]["updates"]
    halves = ([r["success_rate"] for r in rows if 0 < r["updates"] <= last / 2],
              [r["success_rate"] for r in rows if r["updates"] > last / 2])
    return tuple(sum(v) / len(v) if v else float("nan") for v in halves)


def summary_row(phase: dict) -> dict:
    rows = phase["rows"]
    best = max(rows, key=lambda r: r["success_rate"])
    first_half, second_half = half_means(rows)
    return {
        "algo": phase["algo"],
        "seed": phase["seed"],
        "updates": int(rows[-1]["updates"]),
        "complete": phase["complete"],
        "start": rows[0]["success_rate"] if rows[0]["updates"] == 0 else float("nan"),
        "best": best["success_rate"],
        "best_at": int(best["updates"]),
        "final": rows[-1]["success_rate"],
        "final_progress": rows[-1]["progress"],
        "first_half": first_half,
        "second_half": second_half,
    }


def plot(phases: list[dict], path: Path, title: str, smooth: int = 5) -> Path:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    import numpy as np

    fig, ax = plt.subplots(figsize=(6.5, 3.8))
    for i, p in enumerate(phases):
        x = np.array([r["updates"] for r in p["rows"]])
        y = np.array([r["success_rate"] for r in p["rows"]])
        color, label = plt.cm.tab10(i % 10), p["algo"] if not p["preset"] else f"{p['algo']} (seed {p['seed']})"
        if smooth > 1 and len(y) > smooth:  # the evaluations faint, their running mean over `smooth` solid
            ax.plot(x, y, marker="o", ms=2, lw=0.6, alpha=0.3, color=color)
            ax.plot(x[smooth - 1:], np.convolve(y, np.ones(smooth) / smooth, mode="valid"), lw=1.8, color=color,
                    label=label)
        else:
            ax.plot(x, y, marker="o", ms=3, color=color, label=label)
    suffix = f" (solid: running mean of {smooth} evaluations)" if smooth > 1 else ""
    ax.set(xlabel="offline updates", ylabel="success rate (evaluation tasks)", ylim=(-0.03, 1.03), title=title + suffix)
    ax.title.set_fontsize(9)
    ax.grid(alpha=0.3)
    ax.legend(fontsize=7)
    fig.tight_layout()
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=120)
    plt.close(fig)
    return path


def main(argv: list[str] | None = None) -> dict[str, list[dict]]:
    p = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    p.add_argument("--root", type=Path, default=Path("runs/pretrain_rl"), help="the phases' parent directory")
    p.add_argument("--out", type=Path, default=RESULTS, help="where the figures go")
    p.add_argument("--archive", type=Path, help="copy each phase's light files under this directory")
    p.add_argument("--smooth", type=int, default=5, help="the figure's running mean, in evaluations (1: none)")
    args = p.parse_args(argv)
    phases = read_phases(args.root)
    if not phases:
        raise SystemExit(f"no evaluated offline phase under {args.root} (offline_rl.eval_every > 0 writes them)")
    tables = {}
    for benchmark in dict.fromkeys(ph["benchmark"] for ph in phases):
        group = [ph for ph in phases if ph["benchmark"] == benchmark]
        tables[benchmark] = rows = [summary_row(ph) for ph in group]
        print(f"\n{benchmark}:")
        print("| algo | seed | offline updates | success before any update | best (at updates) | at the end "
              "| mean, first half | mean, second half | progress at the end |")
        print("| --- | --- | --- | --- | --- | --- | --- | --- | --- |")
        for r in rows:
            done = "" if r["complete"] else " (running)"
            print(f"| {r['algo']} | {r['seed']} | {r['updates']:,}{done} | {r['start']:.2f} | {r['best']:.2f} "
                  f"({r['best_at']:,}) | {r['final']:.2f} | {r['first_half']:.2f} | {r['second_half']:.2f} "
                  f"| {r['final_progress']:.2f} |")
        figure = plot(group, args.out / f"{benchmark}__offline_success.png", f"{benchmark}: offline phases", args.smooth)
        print(f"wrote {figure}")
    if args.archive is not None:
        for ph in phases:
            dest = args.archive / ph["path"].name
            dest.mkdir(parents=True, exist_ok=True)
            for name in LIGHT:
                if (ph["path"] / name).exists():
                    shutil.copy2(ph["path"] / name, dest / name)
        print(f"archived {len(phases)} phases to {args.archive}")
    return tables


if __name__ == "__main__":
    main()
