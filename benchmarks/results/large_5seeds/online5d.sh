#!/bin/bash
# Issue 24, sitting 6, last: ExPLORe then RIS for one seed on PointMaze large (run twice, seeds 3 and 4, side by side).
set -u
cd $HOME/exp/wt
export MINARI_DATASETS_PATH=$HOME/exp/minari OMP_NUM_THREADS=1 MKL_NUM_THREADS=1
SE=".venv/bin/python benchmarks/sample_efficiency.py run --benchmark pointmaze_large --root $HOME/exp/g24/sweep"
$SE --algos explore --seeds $1; $SE --algos ris --seeds $1
