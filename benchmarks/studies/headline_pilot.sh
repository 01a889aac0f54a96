#!/usr/bin/env bash
# The headline domains' pilot: 10k env steps of EGR-PO, SAC+HER and ExPLORe on FetchPickAndPlace and AntMaze
# large at the cpu preset, one torch thread, to size the long runs from measured rates (env steps per second
# of training, and the seconds each evaluation takes). EGR-PO's run trains its offline stage first at the
# preset's budget (20k updates on Fetch, 40k on AntMaze large); the rates count the online loop only.
#
#   ROOT=runs/studies/headline_pilot bash benchmarks/studies/headline_pilot.sh run        # data, stages, runs
#   ROOT=runs/studies/headline_pilot bash benchmarks/studies/headline_pilot.sh aggregate  # rates.csv, archive
#
# PY (default python) runs the recipes; PYTHONPATH may point at another copy of the code. Finished runs are
# skipped when run again (egrpo-train's own check), so an interrupted pilot resumes.
set -euo pipefail
ROOT=${ROOT:-runs/studies/headline_pilot}
PY=${PY:-python}
STEPS=${STEPS:-10000}
HERE=$(cd "$(dirname "$0")" && pwd)
OUT=${OUT:-$HERE/../results/headline_pilot}
export OMP_NUM_THREADS=1 MKL_NUM_THREADS=1
BENCHMARKS="fetch_pick_and_place antmaze_large"
ALGOS="egrpo sac_her explore"

case ${1:-run} in
  run)
    for b in $BENCHMARKS; do
      $PY -m egrpo_recipes.data benchmark=$b preset=cpu progress=false hydra.run.dir=$ROOT/hydra/data_$b
      for a in $ALGOS; do
        $PY -m egrpo_recipes.train benchmark=$b algo=$a preset=cpu seed=0 online.env_steps=$STEPS progress=false \
          run_dir=$ROOT/pretrain/$b train_dir=$ROOT/train/${b}__$a hydra.run.dir=$ROOT/hydra/${b}__$a
      done
    done ;;
  aggregate)
    mkdir -p "$OUT"
    $PY - "$ROOT" "$OUT" <<'PYEOF'
import csv, json, shutil, sys
from pathlib import Path
root, out = Path(sys.argv[1]), Path(sys.argv[2])
rows = []
for run in sorted((root / "train").glob("*__*")):
    summary = run / "summary.json"
    if not summary.exists():
        continue
    s = json.loads(summary.read_text())
    with open(run / "metrics.csv") as f:
        m = list(csv.DictReader(f))
    evals = [float(r["eval_seconds"]) for r in m]
    train_s = s["wall_time_s"] - sum(evals)
    rows.append({"benchmark": s["benchmark"], "algo": s["algo"], "env_steps": s["env_steps"],
                 "updates": s["updates"], "wall_s": round(s["wall_time_s"], 1),
                 "eval_s_total": round(sum(evals), 1), "evaluations": len(evals),
                 "eval_s_each": round(sum(evals) / max(len(evals), 1), 1),
                 "train_env_steps_per_s": round(s["env_steps"] / train_s, 2),
                 "env_steps_per_s": round(s["env_steps"] / s["wall_time_s"], 2)})
    dest = out / "runs" / run.name
    dest.mkdir(parents=True, exist_ok=True)
    for name in ("config.yaml", "metrics.csv", "summary.json"):
        shutil.copy2(run / name, dest / name)
for stage in sorted((root / "pretrain").glob("*")):  # EGR-PO's offline stages: config and diagnostics
    if stage.is_dir() and (stage / "diagnostics.json").exists():
        dest = out / "stages" / stage.name
        dest.mkdir(parents=True, exist_ok=True)
        for name in ("config.yaml", "diagnostics.json"):
            shutil.copy2(stage / name, dest / name)
with open(out / "rates.csv", "w", newline="") as f:
    w = csv.DictWriter(f, fieldnames=list(rows[0]))
    w.writeheader()
    w.writerows(rows)
for r in rows:
    print(r)
PYEOF
    ;;
  *) echo "usage: headline_pilot.sh run|aggregate" >&2; exit 2 ;;
esac
