#!/usr/bin/env bash
# AntMaze at budgets where methods separate, one torch thread per run, at the cpu preset, seeds 0-2:
# - large at the paper's exploration budget (Fig. 4-5: 120k env steps): EGR-PO, SAC+HER and ExPLORe;
# - umaze at the longest UTD-1 budget that fits a 2.5 h run (150k env steps): EGR-PO and SAC+HER.
#
# - EGR-PO's offline stage, shared by the seeds and trained once: on large the preset's 40k updates with V at
#   gamma 0.999 and pi_h's subgoals as offsets (diff), the setting PointMaze large uses; the abs / 0.99 default
#   flattens far from the goal (the pilot's stage: subgoals closer 0.74, 0.52 beyond 48 m). On umaze the maze's
#   defaults (abs, 0.99: value Spearman 0.95 at its 5k updates, docs/studies/antmaze.md).
# - Evaluation every 20k env steps (the official cadence) with 5 episodes, and the final policy over 50. Each
#   maze has one task (D4RL's goal), so the episodes differ by the reset noise only.
# - A flipped ant ends its episode (benchmark.generator.end_on_flip, the env's terminate_when_flipped): the
#   collector resets it, so no run spends its budget on its back.
#
#   bash benchmarks/studies/antmaze_long.sh large stage   # the dataset and EGR-PO's offline stage, a job alone
#   bash benchmarks/studies/antmaze_long.sh large run egrpo:0 sac_her:0
#   bash benchmarks/studies/antmaze_long.sh umaze run egrpo:0
#   bash benchmarks/studies/antmaze_long.sh large aggregate
#
# `run` takes ALGO:SEED pairs and runs them one after another (one lane; start two lanes side by side). Each run
# resumes within its own directory when run again, and is archived as soon as it ends: config, metrics, summary
# and visits.npz (the achieved goal of every env step, float16), the input of the coverage and visitation
# figures. `aggregate` draws them from the archive. ROOT (default runs/studies/antmaze_<maze>_<k>k) holds the
# run directories, STEPS overrides the budget, PRESET (default cpu; tiny for a smoke test) the preset, PY (default
# python) runs the recipes; PYTHONPATH may point at another copy of the code (e.g. a worktree at the table's commit).
# `run` trains the stage first when `stage` has not: about 45 min on large, so a lane with a 2.5 h limit per job
# runs `stage` alone first.
set -euo pipefail
MAZE=${1:-}
case $MAZE in
  large) DEFAULT_STEPS=120000 STAGE="benchmark.cpu_value_gamma=0.999 benchmark.subgoal_mode=diff" ;;
  umaze) DEFAULT_STEPS=150000 STAGE="" ;;
  *) echo "usage: antmaze_long.sh large|umaze stage | run ALGO:SEED [ALGO:SEED ...] | aggregate" >&2; exit 2 ;;
esac
shift
PRESET=${PRESET:-cpu}
STEPS=${STEPS:-$DEFAULT_STEPS}
STUDY=antmaze_${MAZE}_$((STEPS / 1000))k
ROOT=${ROOT:-runs/studies/$STUDY}
PY=${PY:-python}
HERE=$(cd "$(dirname "$0")" && pwd)
OUT=${OUT:-$HERE/../results/$STUDY}
export OMP_NUM_THREADS=1 MKL_NUM_THREADS=1
B=antmaze_$MAZE

data() {  # the dataset, once (egrpo-data skips a dataset that exists)
  mkdir -p "$ROOT"
  if [ ! -e "$ROOT/data.done" ]; then
    $PY -m egrpo_recipes.data benchmark=$B preset=$PRESET progress=false hydra.run.dir=$ROOT/hydra/data
    touch "$ROOT/data.done"
  fi
}

archive_stage() {  # archive/stage: the offline stage's config and diagnostics
  local stage=$ROOT/pretrain/$B
  if [ -e "$stage/diagnostics.json" ]; then
    mkdir -p "$OUT/stage" && cp "$stage/config.yaml" "$stage/diagnostics.json" "$OUT/stage/"
  fi
}

archive() {  # archive/<run>: what the figures and tables read; never checkpoints or buffers
  local run=$1 dest=$OUT/runs/$(basename "$1")
  mkdir -p "$dest"
  for name in config.yaml metrics.csv summary.json visits.npz; do cp "$run/$name" "$dest/$name"; done
  archive_stage
}

case ${1:-} in
  stage)
    data
    # shellcheck disable=SC2086  # STAGE is a list of overrides
    $PY -m egrpo_recipes.pretrain benchmark=$B preset=$PRESET seed=0 progress=false $STAGE \
      run_dir=$ROOT/pretrain/$B hydra.run.dir=$ROOT/hydra/stage
    archive_stage ;;
  run)
    shift
    data
    for pair in "$@"; do
      algo=${pair%%:*} seed=${pair##*:}
      run=$ROOT/train/${B}__${algo}__s$seed
      # pretrain_seed=0: every seed starts from the one stage
      # shellcheck disable=SC2086  # STAGE is a list of overrides
      $PY -m egrpo_recipes.train benchmark=$B algo=$algo preset=$PRESET seed=$seed pretrain_seed=0 progress=false \
        $STAGE online.env_steps=$STEPS online.eval_every=20000 online.eval_episodes=5 \
        run_dir=$ROOT/pretrain/$B train_dir=$run hydra.run.dir=$ROOT/hydra/${B}__${algo}__s$seed
      archive "$run"
    done ;;
  aggregate)
    runs=$(ls -d "$OUT"/runs/*/)
    # shellcheck disable=SC2086  # one argument per run
    $PY -m egrpo_recipes.analyze coverage $runs --out "$OUT"
    # shellcheck disable=SC2086
    $PY -m egrpo_recipes.analyze visitation $runs --out "$OUT"
    # the final policy's success and progress over 50 episodes, 95% CIs over seeds, and the curves
    $PY "$HERE/../tools/final_table.py" "$OUT/runs" --title "AntMaze $MAZE, $PRESET preset" ;;
  *) echo "usage: antmaze_long.sh large|umaze stage | run ALGO:SEED [ALGO:SEED ...] | aggregate" >&2; exit 2 ;;
esac
