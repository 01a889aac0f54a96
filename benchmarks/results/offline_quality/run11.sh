#!/bin/bash
# Issue 24, thirteenth sitting: the subgoal moved onto the nearest of the data's achieved goals
# (`subgoal.support=points`) against the box clamp (`data`, the default), on every giant and ultra stage still on
# disk (~/exp/g24/runs): the same weights, the same pairs; a query setting, so no retraining. Then large (below).
set -u
cd "$(git rev-parse --show-toplevel)"
export MINARI_DATASETS_PATH=${MINARI_DATASETS_PATH:-$HOME/exp/minari} OMP_NUM_THREADS=1 MKL_NUM_THREADS=1
R=$HOME/exp/g24/runs
Q="python benchmarks/offline_quality.py"  # the run directories first: --support takes several values
O=benchmarks/results/offline_quality
$Q $R/ultra_g0.99_u20000 $R/ultra_g0.999_u20000_diff $R/ultra_g0.999_u20000_diff_plr1e-3 \
  $R/ultra_g0.999_u20000_diff_plr1e-3_seed1 $R/ultra_g0.999_u80000_diff_plr1e-3 \
  $R/ultra_g0.999_u20000_diff_plr1e-3_pi512x3 --support data points --out $O/ultra_points
$Q $R/giant_g0.999_u20000_diff $R/giant_g0.999_u20000_diff_plr1e-3 --support data points --out $O/giant_points
# PointMaze large: its 20k stage retrained (the same command as run.sh's 0.999 row; large's cpu default is 120k)
egrpo-data benchmark=pointmaze_large preset=cpu progress=false plot=false > /dev/null
egrpo-pretrain benchmark=pointmaze_large preset=cpu seed=0 progress=false pretrain.updates=20000 \
  run_dir=$R/large_g0.999_u20000_diff
$Q $R/large_g0.999_u20000_diff --support data points --out $O/large_points
mkdir -p $O/large_g0.999_u20000_diff && cp $R/large_g0.999_u20000_diff/{config.yaml,diagnostics.json,diagnostics.png} \
  $O/large_g0.999_u20000_diff/
