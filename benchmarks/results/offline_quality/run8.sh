#!/bin/bash
# Issue 24, tenth sitting: ultra's levers at 20k updates, each one change from the 0.999 / diff stage (the custom-map
# rule's mode and gamma, at the cpu budget): the value's goal mixture, pi_h's goal mixture, the subgoal steps k,
# pi_h's learning rate. ~25 min per stage at one thread beside another job (13-17 updates/s). Each stage's
# diagnostics are archived next to this script; the table is ultra_levers_quality.*.
set -u
cd "$(git rev-parse --show-toplevel)"
export MINARI_DATASETS_PATH=${MINARI_DATASETS_PATH:-$HOME/exp/minari} OMP_NUM_THREADS=1 MKL_NUM_THREADS=1
R=$HOME/exp/g24/runs
P="egrpo-pretrain benchmark=pointmaze_ultra preset=cpu seed=0 progress=false value.gamma=0.999 policy.mode=diff"
egrpo-pretrain benchmark=pointmaze_ultra preset=cpu seed=0 progress=false run_dir=$R/ultra_g0.99_u20000  # the cpu default
$P run_dir=$R/ultra_g0.999_u20000_diff
$P 'value.mixture=[0.1,0.4,0.5]' run_dir=$R/ultra_g0.999_u20000_diff_vmix   # more random goals for V (0.2, 0.5, 0.3)
$P 'policy.mixture=[0.5,0.5]' run_dir=$R/ultra_g0.999_u20000_diff_pmix      # the official maze2d mixture (0.7, 0.3)
$P benchmark.subgoal_steps=100 run_dir=$R/ultra_g0.999_u20000_diff_k100     # k 50 -> 100
$P policy.lr=1e-3 run_dir=$R/ultra_g0.999_u20000_diff_plr1e-3               # pi_h's lr 3e-4 -> 1e-3
runs=(ultra_g0.99_u20000 ultra_g0.999_u20000_diff ultra_g0.999_u20000_diff_vmix ultra_g0.999_u20000_diff_pmix
      ultra_g0.999_u20000_diff_k100 ultra_g0.999_u20000_diff_plr1e-3)
for r in "${runs[@]:1}"; do
  mkdir -p benchmarks/results/offline_quality/$r
  cp $R/$r/{config.yaml,diagnostics.json,diagnostics.png} benchmarks/results/offline_quality/$r/
done
python benchmarks/offline_quality.py "${runs[@]/#/$R/}" --select mean --out /tmp/ultra_levers
for f in json md png; do cp /tmp/ultra_levers/quality.$f benchmarks/results/offline_quality/ultra_levers_quality.$f; done
