#!/bin/bash
# Issue 24: PointMaze large at 30k env steps, 5 seeds, every method on the same budget (cpu preset).
# Resumable from any checkout: finished runs are skipped (and restored from benchmarks/results/runs by the sweep).
#   EGR-PO on the 60k-update offline stage with value.gamma=0.999 (label egrpo_g0999; seed 0's stage shared);
#   SAC+HER, ExPLORe and RIS on the same budget.
# Two streams side by side at one thread each: run.sh A & run.sh B &
set -u
cd "$(git rev-parse --show-toplevel)"
export OMP_NUM_THREADS=1 MKL_NUM_THREADS=1
ROOT=${ROOT:-$HOME/exp/g24/sweep}
SE="python benchmarks/sample_efficiency.py run --benchmark pointmaze_large --root $ROOT"
case $1 in
  A) $SE --algos egrpo --seeds 0-4 --pretrain-seed 0 --tag _g0999 -- value.gamma=0.999 \
       run_dir=$HOME/exp/g24/runs/large_g0.999_u60000
     $SE --algos ris --seeds 0-4;;
  B) $SE --algos sac_her,explore --seeds 0-4;;
esac
# then: python benchmarks/sample_efficiency.py archive --benchmark pointmaze_large --root $ROOT --algos egrpo_g0999,sac_her,explore,ris
#       python benchmarks/sample_efficiency.py aggregate --benchmark pointmaze_large --root $ROOT \
#         --algos egrpo_g0999,sac_her,explore,ris --seeds 0-4 --out benchmarks/results/large_5seeds
