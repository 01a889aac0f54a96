#!/bin/bash
# Issue 24, sittings 8-9: giant and ultra on their five evaluation tasks (code d4225a0+; ultra 87b8c1f+, whose
# runs log each step's episode goal for the coverage analysis). usage: jobs.sh MAZE ALGO SEED
set -u
cd "$(git rev-parse --show-toplevel)"
export MINARI_DATASETS_PATH=$HOME/exp/minari OMP_NUM_THREADS=1 MKL_NUM_THREADS=1
SE="python benchmarks/sample_efficiency.py run --root $HOME/exp/g24/sweep5 --pretrain-seed 0"
case $1 in
  giant) $SE --benchmark pointmaze_giant --algos $2 --seeds $3 -- pretrain.updates=160000 run_dir=$HOME/exp/g24/runs/giant_g0.999_u160000_diff;;
  ultra) $SE --benchmark pointmaze_ultra --algos $2 --seeds $3 -- pretrain.updates=80000 value.gamma=0.999 policy.mode=diff \
           run_dir=$HOME/exp/g24/runs/ultra_g0.999_u80000_diff;;  # the stage of offline_quality/run7.sh
esac
