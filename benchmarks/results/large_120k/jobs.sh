#!/bin/bash
# Issue 24, sitting 7: one online run. usage: job.sh MAZE ALGO SEED  (MAZE: giant | ultra | custom), or job.sh custom offline
set -u
cd $HOME/exp/wt
export PATH=$HOME/exp/wt/.venv/bin:$PATH MINARI_DATASETS_PATH=$HOME/exp/minari OMP_NUM_THREADS=1 MKL_NUM_THREADS=1
SE=".venv/bin/python benchmarks/sample_efficiency.py run"
case $1 in
  giant) $SE --benchmark pointmaze_giant --root $HOME/exp/g24/sweep --algos $2 --seeds $3 --pretrain-seed 0 -- run_dir=$HOME/exp/g24/runs/giant_g0.999_u20000_diff;;
  ultra) $SE --benchmark pointmaze_ultra --root $HOME/exp/g24/sweep --algos $2 --seeds $3 --pretrain-seed 0 -- run_dir=$HOME/exp/g24/runs/ultra_g0.99_u20000;;
  large120) $SE --benchmark pointmaze_large --root $HOME/exp/g24/sweep --algos egrpo --seeds $3 --pretrain-seed 0 --tag _g0999_u120k -- value.gamma=0.999 pretrain.updates=120000 run_dir=$HOME/exp/g24/runs/large_g0.999_u120000;;
  custom) if [ $2 = offline ]; then bash benchmarks/results/custom_map/run.sh offline; else bash benchmarks/results/custom_map/run.sh online $2 $3; fi;;
  stage) case $2 in  # an offline stage
      large120) .venv/bin/egrpo-pretrain benchmark=pointmaze_large preset=cpu seed=0 progress=false pretrain.updates=120000 run_dir=$HOME/exp/g24/runs/large_g0.999_u120000;;
      antlarge) .venv/bin/egrpo-pretrain benchmark=antmaze_large preset=cpu seed=0 progress=false value.gamma=0.999 policy.mode=diff pretrain.updates=20000 run_dir=$HOME/exp/g24/runs/antlarge_g0.999_u20000_diff;;
      antlarge10) .venv/bin/egrpo-pretrain benchmark=antmaze_large preset=cpu seed=0 progress=false value.gamma=0.999 policy.mode=diff pretrain.updates=10000 run_dir=$HOME/exp/g24/runs/antlarge_g0.999_u10000_diff;;
      giant60) .venv/bin/egrpo-pretrain benchmark=pointmaze_giant preset=cpu seed=0 progress=false pretrain.updates=60000 run_dir=$HOME/exp/g24/runs/giant_g0.999_u60000_diff;;
    esac;;
  data) .venv/bin/egrpo-data benchmark=$2 preset=cpu progress=false;;
esac
