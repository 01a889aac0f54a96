#!/bin/bash
# Issue 24, eleventh sitting: pi_h's learning rate 1e-3 (the one lever of run8.sh that helped), checked on a second
# seed, over a longer budget (ultra's seed-0 stage continued to 80k), and on giant. Two one-thread jobs side by side
# (13-17 updates/s on ultra). Each stage's diagnostics (the same 2,000 pairs for every stage of a maze) are archived
# next to this script.
set -u
cd "$(git rev-parse --show-toplevel)"
export MINARI_DATASETS_PATH=${MINARI_DATASETS_PATH:-$HOME/exp/minari} OMP_NUM_THREADS=1 MKL_NUM_THREADS=1
R=$HOME/exp/g24/runs
P="egrpo-pretrain benchmark=pointmaze_ultra preset=cpu progress=false value.gamma=0.999 policy.mode=diff"
# seed 1 of run8.sh's base and of its lr row (the same 20k updates)
$P seed=1 run_dir=$R/ultra_g0.999_u20000_diff_seed1
$P seed=1 policy.lr=1e-3 run_dir=$R/ultra_g0.999_u20000_diff_plr1e-3_seed1
# the seed-0 lr stage continued to 80k updates (pretrain.updates may grow: the copy resumes from update 20000)
cp -r $R/ultra_g0.999_u20000_diff_plr1e-3 $R/ultra_g0.999_u80000_diff_plr1e-3
$P seed=0 policy.lr=1e-3 pretrain.updates=80000 run_dir=$R/ultra_g0.999_u80000_diff_plr1e-3
# giant at its cpu defaults (20k, 0.999, diff) with pi_h's lr 1e-3
egrpo-pretrain benchmark=pointmaze_giant preset=cpu seed=0 progress=false policy.lr=1e-3 \
  run_dir=$R/giant_g0.999_u20000_diff_plr1e-3
for r in ultra_g0.999_u20000_diff_seed1 ultra_g0.999_u20000_diff_plr1e-3_seed1 ultra_g0.999_u80000_diff_plr1e-3 \
    giant_g0.999_u20000_diff_plr1e-3; do
  mkdir -p benchmarks/results/offline_quality/$r
  cp $R/$r/{config.yaml,diagnostics.json,diagnostics.png} benchmarks/results/offline_quality/$r/
done
