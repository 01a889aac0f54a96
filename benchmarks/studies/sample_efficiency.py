"""Sample efficiency: algorithms x seeds on one benchmark, same budget, same evaluation.

    # run the sweep (Hydra multirun; finished runs are skipped, so it accumulates over invocations)
    python benchmarks/studies/sample_efficiency.py run --benchmark pointmaze_medium --seeds 0-4
    # what is done, partial or missing
    python benchmarks/studies/sample_efficiency.py status --benchmark pointmaze_medium --seeds 0-4
    # curves with 95% CIs across seeds, the summary table, a CSV and a PNG
    python benchmarks/studies/sample_efficiency.py aggregate --benchmark pointmaze_medium
    # keep the finished runs' results (config, metrics, summary: a few kB each) in the repository
    python benchmarks/studies/sample_efficiency.py archive --benchmark pointmaze_medium

``run`` launches ``egrpo-train -m benchmark=<b> preset=<p> seed=<seeds> algo=<algos>``.
With ``--jobs 1`` (default) that is Hydra's basic launcher: one job after
another in one process, each using every core through torch's intra-op
threads. ``--jobs N`` uses Hydra's joblib launcher instead: N jobs at once,
each with ``cpu_count // N`` threads. On our 2-core machine ``--jobs 2`` does
1.75x the work of ``--jobs 1`` (two one-thread offline stages: 885 + 868
updates in 45 s, against 939 for one two-thread stage), because these small
networks do not keep two threads busy. Jobs that share a dataset or an offline
stage (``--pretrain-seed``) wait on a file lock while one of them makes it.
Every job writes to its own ``runs/train/<benchmark>__<algo>__<preset>__seed<s>``
and a finished job is skipped when the sweep is run again. The order is seed
first, so an interrupted sweep has whole seeds of every algorithm.

On a cluster, the same sweep runs with Hydra's submitit launcher (one SLURM
job per run; ``pip install hydra-submitit-launcher``)::

    python benchmarks/studies/sample_efficiency.py run --benchmark pointmaze_medium --seeds 0-9 \\
        --launcher submitit_slurm -- hydra.launcher.partition=<p> hydra.launcher.cpus_per_task=4 \\
        hydra.launcher.timeout_min=120

or on Ray with ``--launcher ray`` (``pip install hydra-ray-launcher``). The
aggregation only reads the run directories, so it works on results copied
back from anywhere.

``runs/`` is scratch space (checkpoints, replay buffers) that a fresh machine
does not have. ``archive`` copies what the aggregation and the skip check need
(``config.yaml``, ``metrics.csv``, ``summary.json``) of every finished run to
``benchmarks/results/runs/``, which is committed; ``run``, ``status`` and
``aggregate`` first restore archived runs that ``--root`` lacks, so a sweep resumes where it
last stopped, on any machine.
"""

from __future__ import annotations

import argparse
import os
import shutil
import subprocess
import sys
from pathlib import Path

from torchrl_egrpo.evaluation.statistics import aggregate_curves, load_runs, plot_comparison, summarize, write_csv

ALGOS = ["egrpo", "sac_her", "explore", "sac", "sac_rnd", "gcsl", "egrpo_no_subgoal", "egrpo_no_guidance", "ris"]
RESULTS = Path(__file__).resolve().parents[1] / "results"
ARCHIVE = RESULTS / "runs"
RUN_FILES = ("config.yaml", "metrics.csv", "summary.json")  # what read_run and the skip check read
# kept too where a run has them: every step's achieved goal, what the exploration analyses read (~4 bytes a step)
OPTIONAL_RUN_FILES = ("visits.npz",)


def parse_seeds(text: str) -> list[int]:
    """``"0-4"`` -> [0, 1, 2, 3, 4]; ``"0,2,5"`` -> [0, 2, 5]."""
    seeds: list[int] = []
    for part in text.split(","):
        if "-" in part:
            lo, hi = part.split("-")
            seeds.extend(range(int(lo), int(hi) + 1))
        else:
            seeds.append(int(part))
    if not seeds or min(seeds) < 0:
        raise argparse.ArgumentTypeError(f"bad seeds {text!r}: use e.g. 0-4 or 0,2,5")
    return seeds


def _positive(text: str) -> int:
    value = int(text)
    if value < 1:
        raise argparse.ArgumentTypeError(f"--jobs must be at least 1, got {value}")
    return value


def sweep_command(args) -> list[str]:
    exe = shutil.which("egrpo-train") or str(Path(sys.executable).with_name("egrpo-train"))
    cmd = [
        exe,
        "-m",
        f"benchmark={args.benchmark}",
        f"preset={args.preset}",
        "progress=false",
        f"seed={','.join(map(str, args.seeds))}",  # before algo: seeds vary slowest
        f"algo={','.join(args.algos)}",
    ]
    if args.pretrain_seed is not None:
        cmd.append(f"pretrain_seed={args.pretrain_seed}")
    if args.tag:
        cmd.append(f"tag={args.tag}")
    # the runs go under --root, where status and aggregate look (train.yaml's train_dir, rooted there)
    cmd.append(f"train_dir={args.root}/${{run_benchmark}}__${{algo.name}}${{tag}}__${{preset.name}}__seed${{seed}}")
    launcher = "joblib" if args.jobs > 1 and args.launcher == "basic" else args.launcher
    if launcher != "basic":
        cmd.append(f"hydra/launcher={launcher}")
    if launcher == "joblib":
        cmd.append(f"hydra.launcher.n_jobs={args.jobs}")
    return cmd + list(args.overrides)


def sweep_env(args) -> dict[str, str]:
    """The sweep's environment: with ``--jobs N``, each job gets ``cpu_count // N`` torch threads."""
    env = dict(os.environ)
    if args.jobs > 1:
        threads = str(max(1, (os.cpu_count() or 1) // args.jobs))
        for var in ("OMP_NUM_THREADS", "MKL_NUM_THREADS"):
            env.setdefault(var, threads)
    return env


def sweep_ids(args) -> tuple[str, str]:
    """(the prior dataset id, the runs' benchmark name) of this sweep: the train config's, with its overrides.

    Runs on another id (an older dataset version, e.g. AntMaze v0) are not this sweep's: they are
    not restored, counted or aggregated. On another map (``benchmark.maze_map``) the runs are named after it
    (``pointmaze_medium-switchback``), not after the base benchmark.
    """
    import egrpo_recipes  # noqa: F401  (registers the config's resolvers: run_benchmark's)
    from hydra import compose, initialize_config_dir

    conf = Path(__file__).resolve().parents[2] / "recipes" / "conf"
    keep = [o for o in args.overrides if o.split("=")[0].lstrip("+~").startswith(("dataset.", "benchmark."))]
    with initialize_config_dir(str(conf), version_base="1.3"):
        cfg = compose("train", overrides=[f"benchmark={args.benchmark}", f"preset={args.preset}", *keep])
    return str(cfg.dataset.id), str(cfg.run_benchmark)


def _runs(args, root: Path, **kw):
    """``load_runs`` of this sweep: benchmark, preset and dataset (and ``kw``: algos, seeds, ...)."""
    return load_runs(root, benchmark=args.run_benchmark, preset=args.preset, dataset=args.dataset, **kw)


def labels(args) -> list[str]:
    """The run labels: algo names, with ``--tag`` appended (``egrpo_k25``)."""
    return [a + (args.tag or "") for a in args.algos]


def status(args) -> dict[str, list[tuple[str, int]]]:
    runs = {(r.algo, r.seed): r for r in _runs(args, args.root, complete_only=False)}
    out: dict[str, list[tuple[str, int]]] = {"complete": [], "partial": [], "missing": []}
    for seed in args.seeds:
        for algo in labels(args):
            run = runs.get((algo, seed))
            state = "missing" if run is None else "complete" if run.complete else "partial"
            out[state].append((algo, seed))
    for state, items in out.items():
        print(f"{state:9s} {len(items):3d}  " + " ".join(f"{a}/{s}" for a, s in items))
    return out


def _copy_run(src: Path, dest: Path) -> Path:
    dest.mkdir(parents=True, exist_ok=True)
    for name in RUN_FILES:
        shutil.copy2(src / name, dest / name)
    for name in OPTIONAL_RUN_FILES:
        if (src / name).exists():
            shutil.copy2(src / name, dest / name)
    return dest


def archive(args) -> list[Path]:
    """Copy the finished runs' light files from ``--root`` to ``--archive`` (overwriting older copies)."""
    copied = []
    for run in _runs(args, args.root, algos=labels(args), seeds=args.seeds):
        copied.append(_copy_run(run.path, args.archive / run.path.name))
    print(f"archived {len(copied)} finished runs to {args.archive}")
    return copied


def restore(args) -> list[Path]:
    """Copy archived finished runs that ``--root`` does not have (a run there, even partial, wins)."""
    if not args.archive.is_dir():
        return []
    restored = []
    for run in _runs(args, args.archive, algos=labels(args), seeds=args.seeds):
        dest = args.root / run.path.name
        if dest.exists():
            continue
        restored.append(_copy_run(run.path, dest))
    if restored:
        print(f"restored {len(restored)} finished runs from {args.archive} to {args.root}")
    return restored


def aggregate(args) -> tuple[list[dict], list[dict]]:
    runs = _runs(args, args.root, algos=labels(args), seeds=args.seeds)
    if not runs:
        raise SystemExit(
            f"no finished runs of {args.run_benchmark} ({args.preset}) on dataset {args.dataset} under {args.root}"
        )
    order = {a: i for i, a in enumerate(labels(args))}
    runs.sort(key=lambda r: (order.get(r.algo, len(order)), r.seed))
    curves = aggregate_curves(runs, reps=args.reps)
    summary = summarize(runs, threshold=args.threshold, reps=args.reps)
    stem = args.out / f"{args.run_benchmark}__{args.preset}"
    write_csv(curves, f"{stem}__curves.csv")
    write_csv(summary, f"{stem}__summary.csv")
    budget = max(r["env_steps"] for r in summary)
    plot_comparison(curves, summary, f"{stem}.png", f"{args.run_benchmark}, {args.preset} preset, {budget} env steps")
    with_progress = all(r.has("progress") for r in runs)
    if with_progress:  # how far towards the goal: tells methods apart while none succeeds yet
        progress = aggregate_curves(runs, reps=args.reps, metric="progress")
        write_csv(progress, f"{stem}__progress_curves.csv")
        title = f"{args.run_benchmark}, {args.preset} preset, {budget} env steps"
        plot_comparison(progress, summary, f"{stem}__progress.png", title, metric="progress")
    key = f"median_steps_to_{args.threshold}"
    print(
        f"| algo | seeds | success at 0 env steps [95% CI] | final success, mean [95% CI] | final IQM [95% CI] "
        "| success over training (AUC) [95% CI] "
        f"| seeds reaching {args.threshold} | median env steps to {args.threshold} | final train success |"
        + (" final progress [95% CI] |" if with_progress else "")
    )
    print("| --- " * 9 + "|" + (" --- |" if with_progress else ""))
    for r in summary:
        steps = "never" if r[key] == float("inf") else f"{r[key]:,.0f}"
        print(
            f"| {r['algo']} | {r['seeds']} | {r['start_mean']:.2f} [{r['start_mean_ci_low']:.2f}, {r['start_mean_ci_high']:.2f}] "
            f"| {r['final_mean']:.2f} [{r['final_mean_ci_low']:.2f}, {r['final_mean_ci_high']:.2f}] "
            f"| {r['final_iqm']:.2f} [{r['final_iqm_ci_low']:.2f}, {r['final_iqm_ci_high']:.2f}] "
            f"| {r['auc_mean']:.2f} [{r['auc_ci_low']:.2f}, {r['auc_ci_high']:.2f}] "
            f"| {r[f'reached_{args.threshold}']}/{r['seeds']} | {steps} | {r['final_train_success']:.2f} |"
            + (
                f" {r['final_progress']:.2f} [{r['final_progress_ci_low']:.2f}, {r['final_progress_ci_high']:.2f}] |"
                if with_progress
                else ""
            )
        )
    print_per_seed(runs)
    print(
        f"wrote {stem}__curves.csv, {stem}__summary.csv, {stem}.png"
        + (f", {stem}__progress.png" if with_progress else "")
    )
    return curves, summary


def print_per_seed(runs) -> None:
    """Markdown: each seed's evaluation curve (success at every evaluation), one row per algo."""
    seeds = sorted({r.seed for r in runs})
    by = {(r.algo, r.seed): r for r in runs}
    algos = list(dict.fromkeys(r.algo for r in runs))
    print("\nPer seed, success at each evaluation:\n")
    print("| algo | " + " | ".join(f"seed {s}" for s in seeds) + " |")
    print("| --- |" + " --- |" * len(seeds))
    for algo in algos:
        cells = [" / ".join(f"{x:.1f}" for x in by[(algo, s)].success) if (algo, s) in by else "" for s in seeds]
        print(f"| {algo} | " + " | ".join(cells) + " |")


def main(argv=None):
    p = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    p.add_argument("command", choices=["run", "status", "aggregate", "archive"])
    p.add_argument("--benchmark", default="pointmaze_medium")
    p.add_argument("--preset", default="cpu")
    p.add_argument("--algos", type=lambda s: s.split(","), default=ALGOS)
    p.add_argument("--seeds", type=parse_seeds, default=parse_seeds("0-4"))
    p.add_argument("--pretrain-seed", type=int, default=None, help="share one offline stage across seeds (see README)")
    p.add_argument(
        "--tag", default="", help="a variant's label (e.g. _k15 with -- benchmark.subgoal_steps=15 run_dir=<its stage>)"
    )
    p.add_argument(
        "--launcher", default="basic", help="Hydra launcher: basic | joblib | submitit_slurm | submitit_local | ray"
    )
    p.add_argument("--jobs", type=_positive, default=1, help="jobs at once on this machine (Hydra's joblib launcher)")
    p.add_argument("--root", type=Path, default=Path("runs/train"))
    p.add_argument("--out", type=Path, default=RESULTS)
    p.add_argument("--archive", type=Path, default=ARCHIVE, help="committed copies of finished runs")
    p.add_argument(
        "--any-dataset",
        action="store_true",
        help="keep runs on any prior dataset (a sweep over the data itself, e.g. play against diverse)",
    )
    p.add_argument("--threshold", type=float, default=0.5)
    p.add_argument("--reps", type=int, default=2000, help="bootstrap replicates")
    p.add_argument("--dry-run", action="store_true", help="print the sweep command only")
    p.epilog = "Hydra overrides for every run go after --: ... run -- online.eval_episodes=50"
    # Split at "--" by hand: argparse gives a trailing nargs="*" positional nothing once options follow the command.
    argv = list(sys.argv[1:] if argv is None else argv)
    overrides = argv[argv.index("--") + 1 :] if "--" in argv else []
    args = p.parse_args(argv[: argv.index("--")] if "--" in argv else argv)
    args.overrides = overrides
    args.dataset, args.run_benchmark = sweep_ids(args)
    if args.any_dataset:
        args.dataset = None
    if args.command == "archive":
        archive(args)
        return
    if not args.dry_run:
        restore(args)
    if args.command == "run":
        cmd = sweep_command(args)
        print(" ".join(cmd))
        if not args.dry_run:
            # a failed job must not hide the others: status says what is missing
            subprocess.run(cmd, check=False, env=sweep_env(args))
            status(args)
    elif args.command == "status":
        status(args)
    else:
        aggregate(args)


if __name__ == "__main__":
    main()
