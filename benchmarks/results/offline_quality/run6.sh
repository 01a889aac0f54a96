#!/bin/bash
# Issue 24, sitting 8: giant, gamma 0.999, diff: the 60k stage continued to 160k (a copy resumes from update
# 60000), ~90 min at one thread beside other jobs (15-29 updates/s); its diagnostics are the table's row.
set -u
cd "$(git rev-parse --show-toplevel)"
export MINARI_DATASETS_PATH=${MINARI_DATASETS_PATH:-$HOME/exp/minari} OMP_NUM_THREADS=1 MKL_NUM_THREADS=1
R=$HOME/exp/g24/runs
cp -r $R/giant_g0.999_u60000_diff $R/giant_g0.999_u160000_diff
egrpo-pretrain benchmark=pointmaze_giant preset=cpu seed=0 progress=false pretrain.updates=160000 \
  run_dir=$R/giant_g0.999_u160000_diff
cp $R/giant_g0.999_u160000_diff/{config.yaml,diagnostics.json,diagnostics.png} \
  benchmarks/results/offline_quality/giant_g0.999_u160000_diff/
