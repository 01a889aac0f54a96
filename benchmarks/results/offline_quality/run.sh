#!/bin/bash
# Issue 24: value discount sweep of the offline stage (PointMaze large, giant), cpu preset, 1 thread per job.
# Resumable: each egrpo-pretrain resumes its run_dir's checkpoint; egrpo-data loads an existing dataset.
# usage: run.sh A|B   (two streams side by side)
set -u
cd /work/main
export MINARI_DATASETS_PATH=$HOME/exp/minari OMP_NUM_THREADS=1 MKL_NUM_THREADS=1
R=$HOME/exp/g24/runs
pre() {  # maze gamma updates [extra overrides]
  local maze=$1 g=$2 u=$3; shift 3
  .venv/bin/egrpo-pretrain benchmark=pointmaze_$maze preset=cpu seed=0 value.gamma=$g pretrain.updates=$u progress=false \
    run_dir=$R/${maze}_g${g}_u${u}$(printf '%s' "$*" | tr ' =/' '_-_') "$@"
}
data() { .venv/bin/egrpo-data benchmark=pointmaze_$1 preset=cpu progress=false; }
case $1 in
  A) data large && touch $HOME/exp/g24/large_data_done; pre large 0.99 20000; pre large 0.995 20000;;
  B) until [ -e $HOME/exp/g24/large_data_done ]; do sleep 20; done
     pre large 0.999 20000; data giant; pre giant 0.99 20000; pre giant 0.999 20000;;
esac
