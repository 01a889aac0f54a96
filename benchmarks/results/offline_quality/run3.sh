#!/bin/bash
# Issue 24, third round: giant with gamma 0.999 and subgoals as offsets (diff), 20k updates; after stream C.
set -u
cd /work/main
export MINARI_DATASETS_PATH=$HOME/exp/minari OMP_NUM_THREADS=1 MKL_NUM_THREADS=1
while kill -0 5577 2>/dev/null; do sleep 20; done
.venv/bin/egrpo-pretrain benchmark=pointmaze_giant preset=cpu seed=0 value.gamma=0.999 policy.mode=diff pretrain.updates=20000 \
  progress=false run_dir=$HOME/exp/g24/runs/giant_g0.999_u20000_diff
