#!/bin/bash
# Issue 24, sitting 6: AWR's advantage in steps (policy.advantage=steps) against V's units, PointMaze large,
# gamma 0.99 (the paper's) at 20k updates; then the quality of both on the same pairs. Runs after stream B's sweep.
set -u
cd $HOME/exp/wt
export MINARI_DATASETS_PATH=$HOME/exp/minari OMP_NUM_THREADS=1 MKL_NUM_THREADS=1
R=$HOME/exp/g24/runs

.venv/bin/egrpo-pretrain benchmark=pointmaze_large preset=cpu seed=0 value.gamma=0.99 pretrain.updates=20000 progress=false \
  policy.advantage=steps run_dir=$R/large_g0.99_u20000_steps
.venv/bin/python benchmarks/offline_quality.py $R/large_g0.99_u20000 $R/large_g0.99_u20000_steps --select mean \
  --out $HOME/exp/g24/q_steps
