#!/bin/bash
# Robustness to the data (corruptions of the diverse and the play data) and the subgoal steps k, one job per
# call, on PointMaze medium (large-play does not fit: its stage alone takes an hour per setting at one thread),
# cpu preset, through sample_efficiency.py so that `aggregate` redraws them from the archive
# (benchmarks/results/why_it_works/sweeps, sweeps_play, sweeps_k). Each setting has its own offline stage ($ROOT/stages/<tag>) and tag.
#
#   sweeps.sh data                    # the play variant's dataset (the diverse one is the default)
#   sweeps.sh corruption <tag> <seed> # tag: play | frac10 | no_begin | no_medium | no_goal | seg2 | seg3 | seg4
#                                     # (the full data is medium's default: its row is the default EGR-PO runs)
#   sweeps.sh k <k> <seed>            # k: 1 | 5 | 15 | 50 | 100 (the subgoal steps; medium's default, 25, is `egrpo`)
#   sweeps.sh sac_her <seed>          # the reference line: no data at all
#   sweeps.sh stats                   # each corruption's transitions, trajectories and mean length (egrpo-data;
#                                     # BASE=play: of the corruptions applied to the play data)
#   sweeps.sh aggregate               # tables and curves of both sweeps
#   BASE=play sweeps.sh corruption <tag> <seed>  # the corruptions applied to the play data instead (the paper's base;
#                                     # tags play_<tag>, stages $ROOT/stages/play_<tag>); `BASE=play sweeps.sh aggregate`
#                                     # draws them into sweeps_play/, beside the play data's own runs (egrpo_play)
#
# Three seeds each (0-2), sharing each setting's stage (pretrain_seed 0). Measured here (BENCHMARKS.md): a medium
# stage 18-23 min, an online run of 20k env steps 10-15 min, at one thread each with two jobs side by side.
set -eu
ROOT=${ROOT:-runs/studies/corruptions_and_k}
OUT=$(dirname "$0")/../results/why_it_works
BASE=${BASE:-diverse}  # the data the corruptions apply to: diverse (medium's default) or play
case $BASE in diverse | play) ;; *) echo "BASE must be diverse or play, got '$BASE'" >&2; exit 2 ;; esac
SE=${SE:-python benchmarks/studies/sample_efficiency.py}
pre="" base=()  # BASE=play: the tags' prefix and the override that corruption and stats add
if [ "$BASE" = play ]; then pre=play_ base=(dataset.variant=play); fi
run_egrpo() {  # tag seed overrides...
  local tag=$1 seed=$2
  shift 2
  $SE run --benchmark pointmaze_medium --algos egrpo --seeds "$seed" --pretrain-seed 0 --tag "_$tag" \
    --root "$ROOT/sweep" -- "run_dir=$ROOT/stages/$tag" "$@"
}
case $1 in
  data) egrpo-data benchmark=pointmaze_medium preset=cpu dataset.variant=play progress=false ;;
  corruption)
    case $2 in
      play) run_egrpo play "$3" dataset.variant=play ;;
      frac10) run_egrpo "${pre}frac10" "$3" "${base[@]}" dataset.corruption.fraction=0.1 ;;
      no_begin | no_medium | no_goal) run_egrpo "$pre$2" "$3" "${base[@]}" "dataset.corruption.remove_region=${2#no_}" ;;
      seg2 | seg3 | seg4) run_egrpo "$pre$2" "$3" "${base[@]}" "dataset.corruption.segments=${2#seg}" ;;
      *) echo "unknown corruption $2" >&2; exit 2 ;;
    esac ;;
  k) run_egrpo "k$2" "$3" "benchmark.subgoal_steps=$2" ;;
  sac_her) $SE run --benchmark pointmaze_medium --algos sac_her --seeds "$2" --root "$ROOT/sweep" ;;
  stats)
    for setting in full:"" play:dataset.variant=play frac10:dataset.corruption.fraction=0.1 \
        no_begin:dataset.corruption.remove_region=begin no_medium:dataset.corruption.remove_region=medium \
        no_goal:dataset.corruption.remove_region=goal seg2:dataset.corruption.segments=2 \
        seg3:dataset.corruption.segments=3 seg4:dataset.corruption.segments=4; do
      tag=${setting%%:*} over=${setting#*:}
      if [ "$BASE" = play ]; then  # on the play data: its own full row is `play`
        [ "$tag" = full ] && continue
        [ "$tag" = play ] || tag=$pre$tag
      fi
      egrpo-data benchmark=pointmaze_medium preset=cpu progress=false plot=false "${base[@]}" ${over:+"$over"} \
        "hydra.run.dir=$ROOT/stats/$tag" > /dev/null
      python -c "import json,sys; s=json.load(open(sys.argv[1])); print(f'| {sys.argv[2]} | {s[\"steps\"]} | {s[\"episodes\"]} | {s[\"steps\"] / s[\"episodes\"]:.0f} |')" \
        "$ROOT/stats/$tag/summary.json" "$tag"
    done ;;
  aggregate)
    if [ "$BASE" = play ]; then
      $SE aggregate --benchmark pointmaze_medium --root "$ROOT/sweep" --out "$OUT/sweeps_play" --seeds 0-2 --any-dataset \
        --algos egrpo_play,egrpo_play_frac10,egrpo_play_no_begin,egrpo_play_no_medium,egrpo_play_no_goal,egrpo_play_seg2,egrpo_play_seg3,egrpo_play_seg4,sac_her
      exit 0
    fi
    # the full data is medium's default: its row is the default EGR-PO runs (archived, seeds 0-2 of 5)
    # --any-dataset: the play runs are on another dataset id, and belong to this sweep
    $SE aggregate --benchmark pointmaze_medium --root "$ROOT/sweep" --out "$OUT/sweeps" --seeds 0-2 --any-dataset \
      --algos egrpo,egrpo_play,egrpo_frac10,egrpo_no_begin,egrpo_no_medium,egrpo_no_goal,egrpo_seg2,egrpo_seg3,egrpo_seg4,sac_her
    # k = 25 is medium's default: its row is the default EGR-PO runs (archived, seeds 0-2 of 5), the same budget
    $SE aggregate --benchmark pointmaze_medium --root "$ROOT/sweep" --out "$OUT/sweeps_k" --seeds 0-2 \
      --algos egrpo_k1,egrpo_k5,egrpo_k15,egrpo,egrpo_k50,egrpo_k100,sac_her ;;
  *) echo "unknown job $1" >&2; exit 2 ;;
esac
