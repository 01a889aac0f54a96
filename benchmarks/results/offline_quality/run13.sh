#!/bin/bash
# Issue 24, fifteenth sitting: giant's far bins. Giant's cpu-default stage (20k updates, 0.999, `diff`, pi_h's lr 1e-3)
# continued to 60k updates, measured with each support (`data`, `points`, `reachable`) on the same pairs as its 20k
# stage; then large's cpu-default stage (120k updates, retrained: the first was lost between sittings) with each
# support. One-thread jobs beside another (14-17 updates/s here this sitting).
set -u
cd "$(git rev-parse --show-toplevel)"
export MINARI_DATASETS_PATH=${MINARI_DATASETS_PATH:-$HOME/exp/minari} OMP_NUM_THREADS=1 MKL_NUM_THREADS=1
R=$HOME/exp/g24/runs
Q="python benchmarks/offline_quality.py"
O=benchmarks/results/offline_quality
case ${1:-giant} in
  giant)
    # pretrain.updates may grow: the copy resumes from update 20000
    [ -d $R/giant_g0.999_u60000_diff_plr1e-3 ] || cp -r $R/giant_g0.999_u20000_diff_plr1e-3 $R/giant_g0.999_u60000_diff_plr1e-3
    egrpo-pretrain benchmark=pointmaze_giant preset=cpu seed=0 progress=false pretrain.updates=60000 \
      run_dir=$R/giant_g0.999_u60000_diff_plr1e-3
    $Q $R/giant_g0.999_u20000_diff_plr1e-3 $R/giant_g0.999_u60000_diff_plr1e-3 --support data points reachable \
      --out $O/giant_60k_supports
    mkdir -p $O/giant_g0.999_u60000_diff_plr1e-3
    cp $R/giant_g0.999_u60000_diff_plr1e-3/{config.yaml,diagnostics.json,diagnostics.png} $O/giant_g0.999_u60000_diff_plr1e-3/ ;;
  large)
    # the stage itself: egrpo-pretrain benchmark=pointmaze_large preset=cpu seed=0 run_dir=$R/large_g0.999_u120000
    $Q $R/large_g0.999_u120000 --support data points reachable --out $O/large_120k_supports
    mkdir -p $O/large_g0.999_u120000_retrained
    cp $R/large_g0.999_u120000/{config.yaml,diagnostics.json,diagnostics.png} $O/large_g0.999_u120000_retrained/ ;;
esac
