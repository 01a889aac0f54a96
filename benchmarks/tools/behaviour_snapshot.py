"""Record, or compare against a record, what every recipe writes at a fixed seed: a refactoring check.

    python benchmarks/tools/behaviour_snapshot.py --out /tmp/snap_before              # record
    python benchmarks/tools/behaviour_snapshot.py --out /tmp/snap_after \\
        --compare benchmarks/results/behaviour_snapshot                       # rerun and compare

One tiny-preset run per algo on PointMaze UMaze (seed 0, one offline stage from
``egrpo-pretrain`` that they all share), two on FetchReach (its own offline stage) (the benchmark without
a maze: its normalisers and distances take another path) and a short
``egrpo-ant-controller`` run. Each writes ``metrics.csv``; the offline stages
write ``diagnostics.json``. The record keeps these files without their
wall-clock columns (``wall_time``, ``eval_seconds``, ``subgoal_time_share``,
``time/*``), which no two runs share. ``--compare`` fails, listing the
differences, unless every file matches the record exactly (values as written,
not within a tolerance). Runs use one torch thread, so a second job on the
machine does not change them. About 4 minutes on 2 cores.

``--pythonpath DIR`` runs the recipes from a copy of the code (``DIR/torchrl_egrpo``
and ``DIR/egrpo_recipes``): how the record of the code before a change is made
while the working tree moves on.
"""

from __future__ import annotations

import argparse
import csv
import json
import os
import shutil
import subprocess
import sys
from pathlib import Path

ALGOS = ("egrpo", "egrpo_no_subgoal", "egrpo_no_guidance", "sac", "sac_her", "sac_rnd", "gcsl", "explore", "ris")
# the offline-to-online baselines: their offline phase on the dataset's actions, then online (offline_rl_dir per algo)
OFFLINE_RL_ALGOS = ("iql", "bc", "awac", "cql", "cal_ql", "pex", "spot")
# (name, module, arguments): every run of the record
RUNS = [
    ("pretrain_umaze", "egrpo_recipes.pretrain", ["benchmark=pointmaze_umaze", "run_dir={out}/pretrain_umaze"]),
    *[
        (
            f"umaze_{algo}",
            "egrpo_recipes.train",
            [
                "benchmark=pointmaze_umaze",
                f"algo={algo}",
                "run_dir={out}/pretrain_umaze",
                f"train_dir={{out}}/umaze_{algo}",
            ],
        )
        for algo in ALGOS
    ],
    *[
        (
            f"umaze_{algo}",
            "egrpo_recipes.train",
            [
                "benchmark=pointmaze_umaze",
                f"algo={algo}",
                "run_dir={out}/pretrain_umaze",
                f"offline_rl_dir={{out}}/offline_rl_{algo}",
                f"train_dir={{out}}/umaze_{algo}",
            ],
        )
        for algo in OFFLINE_RL_ALGOS
    ],
    ("pretrain_fetch", "egrpo_recipes.pretrain", ["benchmark=fetch_reach", "run_dir={out}/pretrain_fetch"]),
    *[
        (
            f"fetch_{algo}",
            "egrpo_recipes.train",
            [
                "benchmark=fetch_reach",
                f"algo={algo}",
                "run_dir={out}/pretrain_fetch",
                f"train_dir={{out}}/fetch_{algo}",
            ],
        )
        for algo in ("egrpo", "sac")
    ],
    (
        "ant_controller",
        "egrpo_recipes.ant_controller",
        [
            "run_dir={out}/ant_controller",
            "env_steps=300",
            "warmup_frames=100",
            "frames_per_batch=50",
            "eval_every=100",
            "eval_episodes=1",
            "eval_max_steps=20",
            "batch_size=32",
            "buffer_size=1000",
            "low_level.hidden=32",
        ],
    ),
]
TINY = ["preset=tiny", "seed=0", "progress=false"]
TIMING = ("wall_time", "eval_seconds", "subgoal_time_share", "updates_per_s")
FILES = ("metrics.csv", "diagnostics.json", "offline_eval.csv")


def _timing(key: str) -> bool:
    return key in TIMING or key.startswith("time/")


def run_all(out: Path, pythonpath: str | None) -> None:
    env = {**os.environ, "OMP_NUM_THREADS": "1", "MINARI_DATASETS_PATH": str(out / "minari"), "HYDRA_FULL_ERROR": "1"}
    if pythonpath:
        env["PYTHONPATH"] = pythonpath
    out.mkdir(parents=True, exist_ok=True)
    for name, module, args in RUNS:
        args = [a.format(out=out) for a in args]
        extra = TINY if module != "egrpo_recipes.ant_controller" else ["seed=0", "progress=false"]
        cmd = [sys.executable, "-m", module, *args, *extra, f"hydra.run.dir={out}/hydra/{name}"]
        print(f"{name}: {' '.join(cmd[2:])}", flush=True)
        if pythonpath:  # the copy's code must be what runs
            check = [
                sys.executable,
                "-c",
                "import torchrl_egrpo, egrpo_recipes; print(torchrl_egrpo.__file__, egrpo_recipes.__file__)",
            ]
            where = subprocess.run(check, env=env, capture_output=True, text=True, cwd=out).stdout
            if where.count(str(Path(pythonpath).resolve())) != 2:
                raise SystemExit(f"--pythonpath {pythonpath} is not what runs: {where}")
        # cwd: the run directory, so `python -m` does not import the working tree in place of --pythonpath
        proc = subprocess.run(cmd, env=env, capture_output=True, text=True, cwd=out)
        if proc.returncode:
            print(proc.stdout[-3000:], proc.stderr[-3000:])
            raise SystemExit(f"{name} failed (exit {proc.returncode})")


def record(out: Path, dest: Path) -> list[Path]:
    """The runs' metrics.csv / diagnostics.json under ``dest``, without their timing columns."""
    written = []
    for path in sorted(p for p in out.rglob("*") if p.name in FILES and "hydra" not in p.parts):
        target = dest / path.relative_to(out)
        target.parent.mkdir(parents=True, exist_ok=True)
        if path.suffix == ".csv":
            with open(path) as f:
                rows = list(csv.DictReader(f))
            fields = [k for k in rows[0] if not _timing(k)]
            with open(target, "w", newline="") as f:
                writer = csv.DictWriter(f, fieldnames=fields, extrasaction="ignore")
                writer.writeheader()
                writer.writerows(rows)
        else:
            data = json.loads(path.read_text())
            target.write_text(json.dumps({k: v for k, v in data.items() if not _timing(k)}, indent=1, sort_keys=True))
        written.append(target)
    return written


def compare(new: Path, ref: Path) -> list[str]:
    problems = []
    ref_files = {p.relative_to(ref) for p in ref.rglob("*") if p.is_file()}
    new_files = {p.relative_to(new) for p in new.rglob("*") if p.is_file()}
    problems += [f"missing: {p}" for p in sorted(ref_files - new_files)]
    problems += [f"new file: {p}" for p in sorted(new_files - ref_files)]
    for rel in sorted(ref_files & new_files):
        a, b = (ref / rel).read_text().splitlines(), (new / rel).read_text().splitlines()
        if a != b:
            diff = next((i for i, (x, y) in enumerate(zip(a, b)) if x != y), min(len(a), len(b)))
            problems.append(f"differs: {rel} (line {diff + 1}: {a[diff] if diff < len(a) else '<end>'!r} -> "
                            f"{b[diff] if diff < len(b) else '<end>'!r})")
    return problems


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--out", type=Path, required=True, help="a new directory for the runs")
    parser.add_argument(
        "--compare", type=Path, help="a record to compare against (e.g. benchmarks/results/behaviour_snapshot)"
    )
    parser.add_argument("--record", type=Path, help="where to write the record (default: OUT/record)")
    parser.add_argument("--pythonpath", help="run the recipes from this copy of the code")
    args = parser.parse_args()
    if args.out.exists():
        shutil.rmtree(args.out)
    args.out.mkdir(parents=True)
    run_all(args.out / "runs", args.pythonpath)
    dest = args.record or args.out / "record"
    written = record(args.out / "runs", dest)
    print(f"{len(written)} files recorded in {dest}")
    if args.compare is not None:
        problems = compare(dest, args.compare)
        for p in problems:
            print(p)
        if problems:
            raise SystemExit(f"{len(problems)} differences against {args.compare}")
        print(f"identical to {args.compare} ({len(written)} files)")


if __name__ == "__main__":
    main()
