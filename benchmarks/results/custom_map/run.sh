#!/bin/bash
# Issue 24 (run 2026-12-19): a custom map (not a built-in), default settings throughout: data, offline stage (scaled defaults), online.
# usage: run.sh offline | online ALGO SEEDS
set -u
cd "$(git rev-parse --show-toplevel)"
export MINARI_DATASETS_PATH=${MINARI_DATASETS_PATH:-$HOME/exp/minari} OMP_NUM_THREADS=1 MKL_NUM_THREADS=1
MAP='benchmark.maze_map=[[1,1,1,1,1,1,1,1,1,1],[1,0,0,0,0,1,0,0,0,1],[1,0,1,1,0,1,0,1,0,1],[1,0,1,0,0,0,0,1,0,1],[1,0,1,0,1,1,1,1,0,1],[1,0,0,0,1,0,0,0,0,1],[1,1,1,0,0,0,1,0,1,1],[1,1,1,1,1,1,1,1,1,1]]'
B="benchmark=pointmaze_medium benchmark.maze=switchback preset=cpu progress=false"
case $1 in
  offline) egrpo-data $B "$MAP" && egrpo-pretrain $B "$MAP" seed=0 run_dir=$HOME/exp/g24/custom/offline;;
  online) python benchmarks/sample_efficiency.py run --benchmark pointmaze_medium --root $HOME/exp/g24/custom/train \
      --algos $2 --seeds $3 --pretrain-seed 0 --tag _switchback -- benchmark.maze=switchback "$MAP" run_dir=$HOME/exp/g24/custom/offline;;
esac
