#!/bin/bash
# Issue 24, thirteenth sitting: the subgoal moved onto the nearest state the data reaches from s in k steps
# (`subgoal.support=reachable`: the states k steps on along the episodes of the 32 data states nearest s), on the
# stages of run11.sh, the same pairs; its data / points rows are run11.sh's.
set -u
cd "$(git rev-parse --show-toplevel)"
export MINARI_DATASETS_PATH=${MINARI_DATASETS_PATH:-$HOME/exp/minari} OMP_NUM_THREADS=1 MKL_NUM_THREADS=1
R=$HOME/exp/g24/runs
Q="python benchmarks/offline_quality.py"
O=benchmarks/results/offline_quality
$Q $R/ultra_g0.999_u20000_diff_plr1e-3 $R/ultra_g0.999_u20000_diff_plr1e-3_seed1 $R/ultra_g0.999_u80000_diff_plr1e-3 \
  $R/ultra_g0.999_u20000_diff_plr1e-3_pi512x3 $R/giant_g0.999_u20000_diff_plr1e-3 $R/giant_g0.999_u20000_diff \
  $R/large_g0.999_u20000_diff --support reachable --out $O/reachable_support
