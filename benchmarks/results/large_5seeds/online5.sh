#!/bin/bash
# Issue 24, sitting 6: PointMaze large at 30k env steps, 5 seeds.
# A: EGR-PO on the 60k-update, gamma 0.999 offline stage (tag _g0999); B: SAC+HER, ExPLORe seeds 3-4, then RIS 0-4.
set -u
cd $HOME/exp/wt
export MINARI_DATASETS_PATH=$HOME/exp/minari OMP_NUM_THREADS=1 MKL_NUM_THREADS=1
SE=".venv/bin/python benchmarks/sample_efficiency.py run --benchmark pointmaze_large --root $HOME/exp/g24/sweep"
case $1 in
  A) $SE --algos egrpo --seeds 0-4 --pretrain-seed 0 --tag _g0999 -- value.gamma=0.999 run_dir=$HOME/exp/g24/runs/large_g0.999_u60000;;
  B) $SE --algos sac_her,explore --seeds 0-4; $SE --algos ris --seeds 0-4;;
esac
