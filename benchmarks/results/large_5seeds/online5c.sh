#!/bin/bash
# Issue 24, sitting 6: RIS seeds 0-1 on PointMaze large after stream A (online5.sh A) ends.
set -u
cd $HOME/exp/wt
export MINARI_DATASETS_PATH=$HOME/exp/minari OMP_NUM_THREADS=1 MKL_NUM_THREADS=1
while pgrep -f "online5.sh A" >/dev/null; do sleep 30; done
.venv/bin/python benchmarks/sample_efficiency.py run --benchmark pointmaze_large --root $HOME/exp/g24/sweep --algos ris --seeds 0-1
