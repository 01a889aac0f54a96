#!/bin/bash
# Issue 24: seeds 1 and 2 of the online look (online.sh), sharing the seed-0 offline stages (pretrain_seed=0).
# usage: online2.sh GAMMA  -- runs seed 1 then seed 2
set -u
cd /work/main
export MINARI_DATASETS_PATH=$HOME/exp/minari OMP_NUM_THREADS=1 MKL_NUM_THREADS=1
g=$1
for s in 1 2; do
  .venv/bin/egrpo-train benchmark=pointmaze_large algo=egrpo preset=cpu seed=$s pretrain_seed=0 value.gamma=$g \
    pretrain.updates=20000 run_dir=$HOME/exp/g24/runs/large_g${g}_u20000 \
    train_dir=$HOME/exp/g24/train/large_g${g}_u20000_s$s progress=false
done
