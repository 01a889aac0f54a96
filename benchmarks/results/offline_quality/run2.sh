#!/bin/bash
# Issue 24, second round: large at its cpu budget (60k) with gamma 0.999; ultra at 20k, gamma 0.99 and 0.999.
# usage: run2.sh C|D   (C after stream A, D after stream B)
set -u
cd /work/main
export MINARI_DATASETS_PATH=$HOME/exp/minari OMP_NUM_THREADS=1 MKL_NUM_THREADS=1
R=$HOME/exp/g24/runs
pre() { local maze=$1 g=$2 u=$3; shift 3
  .venv/bin/egrpo-pretrain benchmark=pointmaze_$maze preset=cpu seed=0 value.gamma=$g pretrain.updates=$u progress=false \
    run_dir=$R/${maze}_g${g}_u${u} "$@"; }
case $1 in
  C) while kill -0 4034 2>/dev/null; do sleep 20; done; pre large 0.999 60000;;
  D) while kill -0 4036 2>/dev/null; do sleep 20; done; .venv/bin/egrpo-data benchmark=pointmaze_ultra preset=cpu progress=false
     pre ultra 0.99 20000; pre ultra 0.999 20000;;
esac
