#!/bin/bash
# Issue 24, sittings 8-9: ultra's stage at the custom-map rule's settings (about 80k updates, diff, gamma 0.999:
# torchrl_egrpo.envs.mazes' scaled defaults for a 22-cell diameter), ~55 min at one thread beside another job
# (20-25 updates/s); started in the eighth sitting, resumed from update 6000 in the ninth. Its diagnostics are
# the table's row; the stage is the one EGR-PO runs on in giant_ultra/five_tasks (jobs.sh ultra).
set -u
cd "$(git rev-parse --show-toplevel)"
export MINARI_DATASETS_PATH=${MINARI_DATASETS_PATH:-$HOME/exp/minari} OMP_NUM_THREADS=1 MKL_NUM_THREADS=1
R=$HOME/exp/g24/runs
egrpo-pretrain benchmark=pointmaze_ultra preset=cpu seed=0 progress=false pretrain.updates=80000 value.gamma=0.999 \
  policy.mode=diff run_dir=$R/ultra_g0.999_u80000_diff
cp $R/ultra_g0.999_u80000_diff/{config.yaml,diagnostics.json,diagnostics.png} \
  benchmarks/results/offline_quality/ultra_g0.999_u80000_diff/
python benchmarks/offline_quality.py $R/ultra_g0.99_u20000 $R/ultra_g0.999_u20000 $R/ultra_g0.999_u80000_diff \
  --select mean --out /tmp/ultra_quality
for f in json md png; do cp /tmp/ultra_quality/quality.$f benchmarks/results/offline_quality/ultra_gamma_quality.$f; done
