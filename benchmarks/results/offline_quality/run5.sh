#!/bin/bash
# Issue 24, sitting 7: PointMaze large, gamma 0.999, 120k updates: the 60k stage continued (pretrain.updates may
# grow: a copy of large_g0.999_u60000 resumes from update 60000), then its quality on the same pairs as the 60k one.
set -u
cd "$(git rev-parse --show-toplevel)"
export MINARI_DATASETS_PATH=${MINARI_DATASETS_PATH:-$HOME/exp/minari} OMP_NUM_THREADS=1 MKL_NUM_THREADS=1
R=$HOME/exp/g24/runs
cp -r $R/large_g0.999_u60000 $R/large_g0.999_u120000
egrpo-pretrain benchmark=pointmaze_large preset=cpu seed=0 progress=false pretrain.updates=120000 \
  run_dir=$R/large_g0.999_u120000   # 31-32 updates/s at one thread beside another job: 32 min
python benchmarks/offline_quality.py $R/large_g0.999_u60000 $R/large_g0.999_u120000 --select mean --out $HOME/exp/g24/q_large120
python benchmarks/results/large_5seeds/pocket_samples.py $R/large_g0.999_u120000

# giant, gamma 0.999, diff (its cpu defaults): the 20k stage continued to 60k
cp -r $R/giant_g0.999_u20000_diff $R/giant_g0.999_u60000_diff
egrpo-pretrain benchmark=pointmaze_giant preset=cpu seed=0 progress=false pretrain.updates=60000 \
  run_dir=$R/giant_g0.999_u60000_diff   # 23 updates/s at one thread beside another job: 29 min
