#!/bin/bash
# Issue 25: the offline-to-online baselines, one job per call, through sample_efficiency.py (runs under
# $ROOT/online, the offline phases under $ROOT/phase, shared by the seeds: pretrain_seed 0; PEX's is IQL's).
#
#   run.sh <benchmark> <algo> <seed> [overrides...]   # e.g. run.sh pointmaze_medium iql 0
#   run.sh <benchmark> <algo> 0 online.env_steps=0    # the offline phase and its evaluations only
#   run.sh phases                                     # the phases' table and figure (offline_rl_phases.py)
#   run.sh aggregate <benchmark>                      # the online curves with EGR-PO and SAC+HER (archived runs)
#
# The offline_rl_dir override is quoted for Hydra: its comma would otherwise start a sweep.
#
# What the issue asks: PointMaze medium 5 seeds at 20k env steps, large 3 seeds at 30k (the cpu budgets),
# AntMaze umaze 3 seeds; algos iql awac cql cal_ql pex spot. Measured here at one thread beside another job:
# an offline phase of 20k updates takes 7-8 min (IQL, AWAC), ~15 min (SPOT, with its VAE) and ~75 min (CQL,
# Cal-QL: 4-5 updates/s); an online run of 20k env steps adds about as much again.
set -eu
ROOT=${ROOT:-$HOME/exp/g25}
HERE=$(dirname "$0")
case $1 in
  phases)
    python benchmarks/offline_rl_phases.py --root "$ROOT/phase" --out "$HERE" --archive "$HERE/phases" ;;
  aggregate)
    python benchmarks/sample_efficiency.py aggregate --benchmark "$2" --root "$ROOT/online" --out "$HERE" \
      --algos egrpo,sac_her,iql,awac,cql,cal_ql,pex,spot ;;
  *)
    b=$1 a=$2 s=$3
    shift 3
    python benchmarks/sample_efficiency.py run --benchmark "$b" --root "$ROOT/online" --algos "$a" --seeds "$s" \
      --pretrain-seed 0 -- \
      "offline_rl_dir='$ROOT/phase/\${run_benchmark}__\${oc.select:algo.offline_phase,\${algo.name}}__\${preset.name}__seed\${seed}'" "$@" ;;
esac
