#!/bin/bash
# Issue 26: the value-error and guidance analyses on the offline stages of issue 24 (run dirs under $RUNS,
# default ~/exp/g24/runs; MINARI_DATASETS_PATH must hold their datasets). Writes here, one directory per stage.
set -eu
RUNS=${RUNS:-$HOME/exp/g24/runs}
OUT=$(dirname "$0")
for stage in ${STAGES:-large_g0.99_u20000 large_g0.999_u120000 giant_g0.999_u60000_diff giant_g0.999_u160000_diff ultra_g0.99_u20000 ultra_g0.999_u80000_diff antlarge_g0.999_u10000_diff}; do
  [ -f "$RUNS/$stage/checkpoint.pt" ] || { echo "skip $stage (no stage)"; continue; }
  for what in value-error guidance; do
    egrpo-analyze $what --run-dir "$RUNS/$stage" --out "$OUT/$stage" 2>&1 | grep -v -e Adroit -e Warning -e print_diagnostics
  done
done
