#!/bin/bash
# Issue 24: a first online look at the value's discount on PointMaze large: EGR-PO, seed 0, cpu preset
# (30k env steps), on the 20k-update offline stages with gamma 0.99 and 0.999. One thread each, side by side.
set -u
cd /work/main
export MINARI_DATASETS_PATH=$HOME/exp/minari OMP_NUM_THREADS=1 MKL_NUM_THREADS=1
g=$1
.venv/bin/egrpo-train benchmark=pointmaze_large algo=egrpo preset=cpu seed=0 value.gamma=$g pretrain.updates=20000 \
  run_dir=$HOME/exp/g24/runs/large_g${g}_u20000 train_dir=$HOME/exp/g24/train/large_g${g}_u20000 progress=false
