#!/usr/bin/env bash
# FetchPickAndPlace at a budget where methods separate: EGR-PO with its subgoals in the gripper's and the cube's
# positions (benchmark.goal_space=gripper_object, as the official code's whole-state subgoals) or in the cube's
# alone (achieved), against SAC+HER, seeds 0-2, one torch thread per run, at the cpu preset.
#
# - Data: the lift-and-hold dataset (benchmark.generator.hold=true: the cube is held at its target, so air goals
#   stay states of the data; HOLD=false for the default mix).
# - EGR-PO's offline stage: the preset's 20k updates, one per goal space, shared by the seeds.
# - Evaluation: the first online.eval_episodes (10) of the benchmark's 50 tasks every 10k env steps, and the
#   final policy over all 50 (online.final_eval_episodes), so the final success resolves 0.02.
#
#   ROOT=runs/studies/fetch bash benchmarks/studies/fetch_pick_and_place.sh stage gripper_object   # a stage only
#   ROOT=runs/studies/fetch bash benchmarks/studies/fetch_pick_and_place.sh run egrpo:0:gripper_object sac_her:0
#   ROOT=runs/studies/fetch bash benchmarks/studies/fetch_pick_and_place.sh aggregate
#
# `run` takes ALGO:SEED[:GOAL_SPACE] triples (default goal space: gripper_object for EGR-PO; SAC+HER's goals are
# the task's, the cube's) and runs them one after another (one lane; start two side by side). STEPS (default
# 200000, about 1.9 h for EGR-PO on one core) is the online budget. Each run resumes within its own directory
# when run again, and is archived as soon as it ends (config, metrics, summary); a stage's config and
# diagnostics when it is trained. PRESET (default cpu; tiny for a smoke test) is the preset, PY (default python)
# runs the recipes; PYTHONPATH may point at another copy.
set -euo pipefail
ROOT=${ROOT:-runs/studies/fetch}
PY=${PY:-python}
STEPS=${STEPS:-200000}
HOLD=${HOLD:-true}
PRESET=${PRESET:-cpu}
HERE=$(cd "$(dirname "$0")" && pwd)
OUT=${OUT:-$HERE/../results/fetch_pick_and_place}
export OMP_NUM_THREADS=1 MKL_NUM_THREADS=1
B=fetch_pick_and_place
DATA="benchmark.generator.hold=$HOLD"

archive_stage() {  # archive/stages/<goal space>: the offline stage's config and diagnostics
  local stage=$ROOT/pretrain/${B}__$1 dest=$OUT/stages/$1
  if [ -e "$stage/diagnostics.json" ]; then
    mkdir -p "$dest" && cp "$stage/config.yaml" "$stage/diagnostics.json" "$dest/"
  fi
}

case ${1:-} in
  stage)
    $PY -m egrpo_recipes.pretrain benchmark=$B preset=$PRESET seed=0 progress=false $DATA \
      benchmark.goal_space="$2" run_dir=$ROOT/pretrain/${B}__$2 hydra.run.dir=$ROOT/hydra/stage_$2
    archive_stage "$2" ;;
  run)
    shift
    for triple in "$@"; do
      IFS=: read -r algo seed space <<< "$triple"
      space=${space:-$([ "$algo" = egrpo ] && echo gripper_object || echo achieved)}
      tag=$([ "$algo" = egrpo ] && echo "_$space" || echo "")  # EGR-PO's label names its goal space
      name=${B}__${algo}${tag}__${PRESET}__seed$seed
      run=$ROOT/train/$name
      # shellcheck disable=SC2086  # DATA is an override
      $PY -m egrpo_recipes.train benchmark=$B algo="$algo" preset=$PRESET seed="$seed" pretrain_seed=0 progress=false \
        $DATA benchmark.goal_space="$space" online.env_steps=$STEPS online.eval_every=10000 tag="$tag" \
        run_dir=$ROOT/pretrain/${B}__$space train_dir="$run" hydra.run.dir=$ROOT/hydra/$name
      mkdir -p "$OUT/runs/$name"
      for f in config.yaml metrics.csv summary.json; do cp "$run/$f" "$OUT/runs/$name/$f"; done
      if [ "$algo" = egrpo ]; then archive_stage "$space"; fi  # (a bare `&&` would end the script with 1)
    done ;;
  aggregate)  # each method's final success and progress over the 50 tasks (95% CIs over seeds), the curves
    $PY "$HERE/../tools/final_table.py" "$OUT/runs" --title "FetchPickAndPlace, $PRESET preset"
    ;;
  *) echo "usage: fetch_pick_and_place.sh stage GOAL_SPACE | run ALGO:SEED[:GOAL_SPACE] ... | aggregate" >&2; exit 2 ;;
esac
