"""The offline-to-online table: AWAC, IQL, CQL, Cal-QL, SPOT and PEX fine-tuned online, with BC and EGR-PO
alongside, on one PointMaze benchmark at the cpu preset, every run from one recorded commit.

    # one lane: runs one after another, one torch thread each (start two lanes side by side)
    python benchmarks/studies/offline_to_online.py run --benchmark pointmaze_medium iql:0 iql:1 pex:0
    # the table (markdown), its CSV and the success curves, from the archive
    python benchmarks/studies/offline_to_online.py aggregate --benchmark pointmaze_medium
    # the whole table from nothing: the dataset, every row's seeds on two lanes, then aggregate
    python benchmarks/studies/offline_to_online.py table --benchmark pointmaze_medium --lanes 2

The budget rule is the recipes' own (``offline_rl.updates = pretrain.updates``, Q's discount = V's), so
nothing here sets a budget: each baseline's offline phase gets the updates and the discount of EGR-PO's
offline stage on the maze, and the online runs the benchmark's ``cpu_online_env_steps``. The phases and the
stage are shared by the seeds (``pretrain_seed=0``), PEX's phase is IQL's. Each run is archived as soon as
it ends (config, metrics, summary; its phase's ``offline_rl.json`` and ``offline_eval.csv``; the stage's
diagnostics), under ``benchmarks/results/offline_to_online_table/<benchmark>/``. A run that stopped resumes
from its checkpoint when the same command runs again (egrpo-train's own resume), and a finished one is skipped.

``aggregate`` refuses runs from more than one commit (or from a dirty checkout): a table is one commit.
Its columns: the offline phase's success (its last evaluation, over the evaluation tasks) beside each
seed's final success (the final policy over ``online.final_eval_episodes``: 50 episodes), with 95%
bootstrap intervals over seeds.

``PY`` (default: this interpreter) runs the recipes; ``PYTHONPATH`` may point at another copy of the code
(e.g. a git worktree at the table's commit, with ``egrpo_recipes`` linked to its ``recipes``).
"""

from __future__ import annotations

import argparse
import json
import os
import shutil
import subprocess
import sys
from concurrent.futures import ThreadPoolExecutor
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

REPO = Path(__file__).resolve().parents[2]
ARCHIVE = REPO / "benchmarks" / "results" / "offline_to_online_table"
ORDER = ("egrpo", "bc", "iql", "awac", "cql", "cal_ql", "spot", "pex",
         "egrpo_no_guidance", "egrpo_no_subgoal", "explore", "ris", "sac_her", "sac", "sac_rnd", "gcsl")
RUN_FILES = ("config.yaml", "metrics.csv", "summary.json")
PHASE_FILES = ("offline_rl.json", "offline_eval.csv")
STAGE_FILES = ("config.yaml", "diagnostics.json")
STAGED = ("egrpo", "egrpo_no_guidance", "egrpo_no_subgoal")  # the runs that start from EGR-PO's offline stage
PHASED = ("bc", "iql", "awac", "cql", "cal_ql", "spot")  # the baselines with an offline phase (PEX's is IQL's)

# Each table's rows: (algo, seeds, tag, overrides). 5 seeds for EGR-PO, its two ablations, BC and the
# baselines that can be the best; 3 for the others and for the CQL family (about 9 updates/s on one core).
# The online methods (no offline phase) run from the same commit, so the table holds both comparisons.
TABLES = {
    "pointmaze_medium": (
        ("egrpo", 5, "", ()), ("bc", 5, "", ()), ("iql", 5, "", ()),
        ("iql", 5, "_beta1", ("algo.settings.temperature=1",)), ("iql", 3, "_mix50", ("algo.offline_ratio=0.5",)),
        ("awac", 5, "", ()), ("pex", 5, "", ()), ("spot", 5, "", ()), ("cql", 3, "", ()), ("cal_ql", 3, "", ()),
        ("egrpo_no_guidance", 5, "", ()), ("egrpo_no_subgoal", 5, "", ()), ("explore", 5, "", ()),
        ("ris", 5, "", ()), ("sac_her", 3, "", ()), ("sac", 3, "", ()), ("sac_rnd", 3, "", ()),
        ("gcsl", 3, "", ()),
    ),
    # CQL and Cal-QL at half the rule's 120k offline updates: 8.4 GFLOP per update (algo/cql.yaml), measured at
    # 4-8 updates/s on one thread beside another run, so 60k take about 2.7 h (120k: 5.5) as a job of their own
    # (PHASE_FIRST), which checkpoints every 5000 updates and resumes where it stopped.
    # BC also at 20k offline updates: its phase declines with updates on large (0.7 at 15k, 0.0 at the rule's 120k).
    # AWAC and IQL, the two best baselines over 3 seeds, get 5.
    "pointmaze_large": (
        ("egrpo", 5, "", ()), ("bc", 3, "", ()), ("bc", 3, "_u20k", ("offline_rl.updates=20000",)),
        ("iql", 5, "", ()), ("iql", 3, "_beta1", ("algo.settings.temperature=1",)), ("awac", 5, "", ()),
        ("pex", 3, "", ()), ("spot", 3, "", ()), ("cql", 3, "_u60k", ("offline_rl.updates=60000",)),
        ("cal_ql", 3, "_u60k", ("offline_rl.updates=60000",)), ("sac_her", 3, "", ()), ("explore", 3, "", ()),
        ("ris", 3, "", ()),
    ),
}
PHASE_FIRST = {"pointmaze_large": (("cql", "_u60k"), ("cal_ql", "_u60k"))}  # (algo, tag): its phase, a job alone


def phase_name(benchmark: str, algo: str, tag: str = "") -> str:
    return f"{benchmark}__{'iql' if algo == 'pex' else algo}{tag}"  # PEX's phase is IQL's (algo/pex.yaml)


def label_of(summary: dict) -> tuple[str, str]:
    """(algo, tag) of an archived run: a tagged variant (``--tag``, e.g. IQL at another temperature) is its own row."""
    return summary["algo"], str(summary.get("config", {}).get("tag") or "")


def run_one(args, algo: str, seed: int, tag: str | None = None, overrides: tuple | list | None = None,
            phase_only: bool = False) -> Path:
    """One run (its phase or stage first, when missing), archived as soon as it ends. ``tag`` and ``overrides``
    default to the command line's. ``phase_only``: the baseline's offline phase alone (``online.env_steps=0``,
    its final evaluation included), for a phase too long to share a 2.5 h run with a seed's online budget;
    only the phase's files are archived."""
    tag = args.tag if tag is None else tag
    overrides = list(args.overrides if overrides is None else overrides)
    root, b = args.root.resolve(), args.benchmark
    if phase_only:
        if algo not in PHASED:
            raise SystemExit(f"{algo} has no offline phase of its own to run alone (phases: {', '.join(PHASED)})")
        train, overrides = root / "phase_runs" / f"{b}__{algo}{tag}", [*overrides, "online.env_steps=0"]
    else:
        train = root / "train" / f"{b}__{algo}{tag}__s{seed}"
    cmd = [
        os.environ.get("PY", sys.executable), "-m", "egrpo_recipes.train", f"benchmark={b}", f"algo={algo}",
        "preset=cpu", f"seed={seed}", "pretrain_seed=0", "progress=false", f"train_dir={train}",
        f"run_dir={root / 'stage' / b}", f"offline_rl_dir={root / 'phase' / phase_name(b, algo, tag)}",
        f"hydra.run.dir={root / 'hydra' / train.name}", *([f"tag={tag}"] if tag else []), *overrides,
    ]
    env = {**os.environ, "OMP_NUM_THREADS": "1", "MKL_NUM_THREADS": "1"}
    print("+", " ".join(cmd), flush=True)
    subprocess.run(cmd, check=True, env=env)
    if phase_only:
        return archive_phase(args, algo, tag)
    return archive_run(args, train, algo, tag)


def archive_run(args, train: Path, algo: str, tag: str | None = None) -> Path:
    out = args.archive / args.benchmark
    dest = out / "runs" / train.name
    dest.mkdir(parents=True, exist_ok=True)
    for name in RUN_FILES:
        copy_relative(train / name, dest / name)
    if algo in STAGED:  # EGR-PO's offline stage: its config and diagnostics
        src, target = args.root.resolve() / "stage" / args.benchmark, out / "stage"
        target.mkdir(parents=True, exist_ok=True)
        for name in STAGE_FILES:
            if (src / name).exists():
                copy_relative(src / name, target / name)
    else:
        archive_phase(args, algo, args.tag if tag is None else tag)
    print(f"archived {train.name} to {dest}", flush=True)
    return dest


def archive_phase(args, algo: str, tag: str) -> Path:
    """The baseline's offline phase (none for an online method): its evaluations and final losses."""
    name = phase_name(args.benchmark, algo, tag)
    src, target = args.root.resolve() / "phase" / name, args.archive / args.benchmark / "phases" / name
    for file in PHASE_FILES:
        if (src / file).exists():
            target.mkdir(parents=True, exist_ok=True)
            copy_relative(src / file, target / file)
    return target


def copy_relative(src: Path, dest: Path) -> None:
    """Copy an archived file with this checkout's absolute path written relative to it (a run's directories are
    recorded absolute; the archive should not name the machine it ran on)."""
    text = src.read_text().replace(f"{REPO}/", "")
    dest.write_text(text)
    shutil.copystat(src, dest)


def offline_success(out: Path, benchmark: str, algo: str, tag: str = "") -> float:
    """The offline phase's last evaluation (success over the evaluation tasks), NaN without one."""
    path = out / "phases" / phase_name(benchmark, algo, tag) / "offline_rl.json"
    if algo == "egrpo" or not path.exists():
        return float("nan")
    evaluations = json.loads(path.read_text()).get("evaluations") or []
    return float(evaluations[-1]["success_rate"]) if evaluations else float("nan")


def aggregate(args) -> list[dict]:
    out = args.archive / args.benchmark
    paths = sorted((out / "runs").glob("*__s*"))
    if not paths:
        raise SystemExit(f"no archived runs under {out / 'runs'}")
    summaries = {p: json.loads((p / "summary.json").read_text()) for p in paths}
    commits = {(s["provenance"]["commit"], s["provenance"]["dirty"]) for s in summaries.values()}
    if len(commits) != 1 or next(iter(commits))[1]:
        raise SystemExit(f"the runs come from more than one commit or a dirty checkout: {sorted(commits)}")
    commit = next(iter(commits))[0]
    runs = [read_run(p) for p in paths]
    curve_rows = {r["algo"]: r for r in summarize(runs, reps=args.reps)}  # over the 10-episode evaluations
    rows = []
    labels = sorted({label_of(s) for s in summaries.values()}, key=lambda at: ((ORDER + (at[0],)).index(at[0]), at[1]))
    for algo, tag in labels:
        group = [s for s in summaries.values() if label_of(s) == (algo, tag)]
        finals = np.array([s["final_eval"]["success_rate"] for s in group])
        episodes = {s["final_eval"]["episodes"] for s in group}
        low, high = stratified_bootstrap_ci(finals, mean, reps=args.reps)
        rows.append({"algo": algo + tag, "seeds": len(finals),
                     "offline_success": offline_success(out, args.benchmark, algo, tag),
                     "final_success": float(finals.mean()), "final_ci_low": low, "final_ci_high": high,
                     "final_episodes": "/".join(str(e) for e in sorted(episodes)),
                     "per_seed": " ".join(f"{x:.2f}" for x in finals), "commit": commit[:12]})
        curve = curve_rows[algo + tag]  # the area under the success curve and the env steps to 0.5
        rows[-1].update({"auc": curve["auc_mean"], "auc_ci_low": curve["auc_ci_low"], "auc_ci_high": curve["auc_ci_high"],
                         "reached_0.5": curve["reached_0.5"], "median_steps_to_0.5": curve["median_steps_to_0.5"]})
    write_csv(rows, out / "table.csv")
    curves = aggregate_curves(runs, reps=args.reps)
    figure = getattr(args, "figure", None) or args.root / f"{args.benchmark}__success.png"
    figure.parent.mkdir(parents=True, exist_ok=True)
    drawn = getattr(args, "figure_methods", None)  # a figure of some rows: every row's curve would crowd it
    if drawn:
        unknown = set(drawn) - set(curve_rows)
        if unknown:
            raise SystemExit(f"--figure-methods names no row of the table: {', '.join(sorted(unknown))}")
        curves = [c for c in curves if c["algo"] in drawn]
    # the bars: the final policy over its final evaluation's episodes, as the table (not the last 10-episode one)
    finals = {r["algo"]: {**curve_rows[r["algo"]], "final_mean": r["final_success"], "final_mean_ci_low": r["final_ci_low"],
                          "final_mean_ci_high": r["final_ci_high"]} for r in rows}
    plot_comparison(curves, [finals[m] for m in (drawn or finals)], figure,
                    f"{args.benchmark}, commit {commit[:7]}")
    print(f"{args.benchmark}, commit {commit[:12]}\n")
    print("| method | seeds | offline phase | final success [95% CI] | AUC [95% CI] | seeds at 0.5 (median env steps) "
          "| per seed |")
    print("| --- | --- | --- | --- | --- | --- | --- |")
    for r in rows:
        off = "" if np.isnan(r["offline_success"]) else f"{r['offline_success']:.2f}"
        steps = r["median_steps_to_0.5"]
        reach = f"{r['reached_0.5']}/{r['seeds']} ({'never' if not np.isfinite(steps) else f'{steps:,.0f}'})"
        print(f"| {r['algo']} | {r['seeds']} | {off} | {r['final_success']:.2f} "
              f"[{r['final_ci_low']:.2f}, {r['final_ci_high']:.2f}] | {r['auc']:.2f} [{r['auc_ci_low']:.2f}, "
              f"{r['auc_ci_high']:.2f}] | {reach} | {r['per_seed']} |")
    print(f"\nwrote {out / 'table.csv'} and {figure}")
    return rows


def table_jobs(benchmark: str) -> list[tuple[str, int, str, tuple, bool]]:
    """The table's jobs (algo, seed, tag, overrides, phase_only): the phases that run alone first, then the runs
    seed by seed across the rows (seed 0 of every row first), so that a table stopped part way has every row."""
    if benchmark not in TABLES:
        raise SystemExit(f"no table is defined for {benchmark!r}; defined: {', '.join(TABLES)}")
    rows = TABLES[benchmark]
    first = PHASE_FIRST.get(benchmark, ())
    phases = [(algo, 0, tag, overrides, True) for algo, _, tag, overrides in rows if (algo, tag) in first]
    return phases + [(algo, seed, tag, overrides, False) for seed in range(max(r[1] for r in rows))
                     for algo, seeds, tag, overrides in rows if seed < seeds]


def table(args) -> list[dict]:
    """The whole table from nothing: the dataset, every run on ``--lanes`` one-thread lanes, then ``aggregate``.
    Runs already complete under ``--root`` are skipped by egrpo-train, and a stopped one resumes."""
    env = {**os.environ, "OMP_NUM_THREADS": "1", "MKL_NUM_THREADS": "1"}
    data = [os.environ.get("PY", sys.executable), "-m", "egrpo_recipes.data", f"benchmark={args.benchmark}",
            "preset=cpu", f"hydra.run.dir={args.root.resolve() / 'hydra' / 'data'}"]
    print("+", " ".join(data), flush=True)
    subprocess.run(data, check=True, env=env)
    jobs = table_jobs(args.benchmark)
    # A thread per lane only waits on its subprocess; two lanes sharing a phase wait on its lock (egrpo-train).
    with ThreadPoolExecutor(max_workers=args.lanes) as pool:
        for future in [pool.submit(run_one, args, *job) for job in jobs]:
            future.result()
    return aggregate(args)


def main(argv=None) -> None:
    p = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    p.add_argument("command", choices=["run", "aggregate", "table"])
    p.add_argument("runs", nargs="*", help="run: ALGO:SEED pairs, in order")
    p.add_argument("--benchmark", default="pointmaze_medium")
    p.add_argument("--root", type=Path, default=Path("runs/studies/offline_to_online"))
    p.add_argument("--archive", type=Path, default=ARCHIVE)
    p.add_argument("--reps", type=int, default=2000, help="bootstrap replicates")
    p.add_argument("--set", dest="overrides", action="append", default=[], help="an egrpo-train override")
    p.add_argument("--tag", default="", help="run: a variant's label suffix (e.g. _beta1 with --set "
                   "algo.settings.temperature=1): its own runs, phase and row")
    p.add_argument("--lanes", type=int, default=2, help="table: runs at a time, one torch thread each")
    p.add_argument("--figure", type=Path, help="aggregate: where the success figure goes (default: under --root)")
    p.add_argument("--figure-methods", type=lambda s: s.split(","), help="aggregate: the rows the figure draws, "
                   "comma-separated (default: every row)")
    p.add_argument("--phase-only", action="store_true", help="run: each ALGO's offline phase alone "
                   "(online.env_steps=0; its seed is ignored), for a phase too long to share a run")
    args = p.parse_intermixed_args(argv)  # the ALGO:SEED pairs may follow the options
    if args.lanes < 1:
        raise SystemExit(f"--lanes must be at least 1, got {args.lanes}")
    if args.command == "aggregate":
        aggregate(args)
        return
    if args.command == "table":
        table(args)
        return
    for pair in args.runs:
        algo, _, seed = pair.partition(":")
        if not seed.isdigit():
            raise SystemExit(f"runs are ALGO:SEED pairs, got {pair!r}")
        run_one(args, algo, int(seed), phase_only=args.phase_only)


if __name__ == "__main__":
    main()
