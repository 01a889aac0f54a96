"""Each method's final policy over a folder of archived runs: success and progress over the final evaluation's
episodes, mean [95% CI] over seeds, the area under the success curve, and the success and progress curves.

    python benchmarks/tools/final_table.py benchmarks/results/fetch_pick_and_place/runs --title FetchPickAndPlace

A run is an egrpo-train run directory (config.yaml, metrics.csv, summary.json); its method is its algo and tag
(``egrpo_gripper_object``). Unfinished runs (no summary.json) are left out, and named. Writes ``final.csv``
(one row per method), ``success.png`` and ``progress.png`` (IQM curves over the evaluations, 95% CI bands, and
the final evaluation's mean as bars) to ``--out`` (default: the folder above the runs). The intervals are
stratified-bootstrap CIs of the mean over seeds (``--reps`` replicates, seed 0).
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path

import numpy as np

from torchrl_egrpo.evaluation.statistics import (
    aggregate_curves,
    mean,
    plot_comparison,
    read_run,
    stratified_bootstrap_ci,
    summarize,
    write_csv,
)


def final_rows(runs_dir: Path, reps: int = 2000) -> tuple[list[dict], list]:
    """(one row per method, the finished runs), methods in the order their first run sorts."""
    paths = sorted(p for p in Path(runs_dir).iterdir() if (p / "config.yaml").exists())
    if not paths:
        raise SystemExit(f"no runs (folders with a config.yaml) under {runs_dir}")
    unfinished = [p.name for p in paths if not (p / "summary.json").exists()]
    if unfinished:
        print(f"left out, not finished: {', '.join(unfinished)}")
    paths = [p for p in paths if p.name not in unfinished]
    if not paths:
        raise SystemExit(f"no finished run under {runs_dir}")
    runs = [read_run(p) for p in paths]
    summary = summarize(runs, reps=reps)
    curves = {r["algo"]: r for r in summary}
    by_method: dict[str, list[dict]] = {}
    for p, run in zip(paths, runs):
        by_method.setdefault(run.algo, []).append(json.loads((p / "summary.json").read_text()))
    rows = []
    for method, summaries in by_method.items():
        finals = [s["final_eval"] for s in summaries]
        row = {"method": method, "seeds": len(finals), "env_steps": min(int(s["env_steps"]) for s in summaries),
               "episodes": "/".join(str(e) for e in sorted({f["episodes"] for f in finals}))}
        for name, key in (("success", "success_rate"), ("progress", "progress")):
            x = np.array([float(f[key]) for f in finals])
            low, high = stratified_bootstrap_ci(x, mean, reps=reps)
            row.update({f"final_{name}": float(x.mean()), f"final_{name}_ci_low": low, f"final_{name}_ci_high": high,
                        f"{name}_per_seed": " ".join(f"{v:.2f}" for v in x)})
        c = curves[method]
        row.update({"auc": c["auc_mean"], "auc_ci_low": c["auc_ci_low"], "auc_ci_high": c["auc_ci_high"]})
        rows.append(row)
    return rows, runs


def main(argv: list[str] | None = None) -> list[dict]:
    p = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    p.add_argument("runs", type=Path, help="a folder of archived runs")
    p.add_argument("--out", type=Path, help="where final.csv and the figures go (default: the runs folder's parent)")
    p.add_argument("--title", default="", help="the figures' title")
    p.add_argument("--reps", type=int, default=2000, help="bootstrap replicates")
    args = p.parse_args(argv)
    if not args.runs.is_dir():
        raise SystemExit(f"{args.runs} is not a folder of runs")
    rows, runs = final_rows(args.runs, args.reps)
    out = args.out or args.runs.resolve().parent
    out.mkdir(parents=True, exist_ok=True)
    write_csv(rows, out / "final.csv")
    # The bars are the final evaluation's (its episodes, e.g. 50), not the curves' last 10-episode point.
    bars = [{"algo": r["method"], "seeds": r["seeds"], "final_mean": r["final_success"],
             "final_mean_ci_low": r["final_success_ci_low"], "final_mean_ci_high": r["final_success_ci_high"],
             **{k: r[k] for k in ("final_progress", "final_progress_ci_low", "final_progress_ci_high")}}
            for r in rows]
    for metric in ("success", "progress"):
        curves = aggregate_curves(runs, reps=args.reps, metric=metric)
        plot_comparison(curves, bars, out / f"{metric}.png", args.title or args.runs.name, metric=metric)
    print("| method | seeds | env steps | final success [95% CI] | final progress [95% CI] | AUC [95% CI] | per seed |")
    print("| --- | --- | --- | --- | --- | --- | --- |")
    for r in rows:
        print(f"| {r['method']} | {r['seeds']} | {r['env_steps']:,} | {r['final_success']:.2f} "
              f"[{r['final_success_ci_low']:.2f}, {r['final_success_ci_high']:.2f}] ({r['episodes']} ep.) | "
              f"{r['final_progress']:.2f} [{r['final_progress_ci_low']:.2f}, {r['final_progress_ci_high']:.2f}] | "
              f"{r['auc']:.2f} [{r['auc_ci_low']:.2f}, {r['auc_ci_high']:.2f}] | {r['success_per_seed']} |")
    print(f"wrote {out / 'final.csv'}, {out / 'success.png'}, {out / 'progress.png'}")
    return rows


if __name__ == "__main__":
    main()
