#!/bin/bash
# Issue 24, twelfth sitting: the three levers run8.sh left untried, one at a time from ultra's cpu default stage
# (20k updates, γ 0.999, `diff`, pi_h's lr 1e-3; its seed-0 row is run9.sh's ultra_g0.999_u20000_diff_plr1e-3):
# pi_h's AWR weight alpha 1.0 (the official code's; the paper's 0.5 is the default), a wider pi_h (512 x 3, the
# official size; the cpu preset's is 256 x 2), and a slower target for V (polyak 0.005, the paper's; the cpu
# preset's 0.05). One-thread jobs beside another run: about 20 updates/s at 256 x 2, 5-6 at 512 x 3 (its 20k
# updates took about 65 min). Diagnostics archived next to this script.
set -u
cd "$(git rev-parse --show-toplevel)"
export MINARI_DATASETS_PATH=${MINARI_DATASETS_PATH:-$HOME/exp/minari} OMP_NUM_THREADS=1 MKL_NUM_THREADS=1
R=$HOME/exp/g24/runs
U="egrpo-pretrain benchmark=pointmaze_ultra preset=cpu seed=0 progress=false"  # ultra's defaults: 0.999, diff, 1e-3
$U policy.alpha=1.0 run_dir=$R/ultra_g0.999_u20000_diff_plr1e-3_alpha1
$U policy.hidden=512 policy.depth=3 run_dir=$R/ultra_g0.999_u20000_diff_plr1e-3_pi512x3
$U value.polyak=0.005 run_dir=$R/ultra_g0.999_u20000_diff_plr1e-3_polyak0.005
for r in ultra_g0.999_u20000_diff_plr1e-3_alpha1 ultra_g0.999_u20000_diff_plr1e-3_pi512x3 \
    ultra_g0.999_u20000_diff_plr1e-3_polyak0.005; do
  mkdir -p benchmarks/results/offline_quality/$r
  cp $R/$r/{config.yaml,diagnostics.json,diagnostics.png} benchmarks/results/offline_quality/$r/
done
