#!/bin/bash
# Issue 24, sitting 6: stop stream B (sac_her + explore, seeds 0-4, seed-major) before ExPLORe seed 3 (left for a
# later sitting), finish SAC+HER seed 4, then the advantage-in-steps offline stage (run4.sh), then RIS seed 2.
set -u
cd $HOME/exp/wt
export MINARI_DATASETS_PATH=$HOME/exp/minari OMP_NUM_THREADS=1 MKL_NUM_THREADS=1
S=$HOME/exp/g24/sweep
until [ -d $S/pointmaze_large__explore__cpu__seed3 ]; do sleep 15; done
kill 14929; pkill -f "seed=0,1,2,3,4 algo=sac_her,explore"; sleep 5; rm -rf $S/pointmaze_large__explore__cpu__seed3
SE=".venv/bin/python benchmarks/sample_efficiency.py run --benchmark pointmaze_large --root $S"
$SE --algos sac_her --seeds 4
sed -i 's/^while kill -0 14929.*$//' $HOME/exp/g24/run4.sh; bash $HOME/exp/g24/run4.sh
$SE --algos ris --seeds 2
