#!/bin/bash
# Issue 24/26: the guidance fields of the cpu-default 20k stages (large, giant, ultra) with each subgoal support,
# pi_h's draws from seeds 0-2 (query settings: the same weights). Run dirs under $RUNS (default ~/exp/g24/runs);
# writes <stage>/<support>_seed<s>/guidance.json here (and seed 0's guidance.png), and summary.md (the mean share over the seeds).
set -eu
RUNS=${RUNS:-$HOME/exp/g24/runs}
OUT=$(dirname "$0")
for stage in ${STAGES:-large_g0.999_u20000_diff giant_g0.999_u20000_diff_plr1e-3 ultra_g0.999_u20000_diff_plr1e-3}; do
  for support in data points reachable; do
    for seed in 0 1 2; do
      egrpo-analyze guidance --run-dir "$RUNS/$stage" --set "subgoal.support=$support" --seed "$seed" \
        --out "$OUT/$stage/${support}_seed$seed" 2>&1 | grep "^wrote"
      [ "$seed" = 0 ] || rm "$OUT/$stage/${support}_seed$seed/guidance.png"  # one figure per setting is enough
    done
  done
done
python - "$OUT" <<'PY'
import json, pathlib, statistics, sys
out = pathlib.Path(sys.argv[1])
rows = ["| stage | support | seeds | V(., g) alone | with pi_h's subgoal (per seed) |", "| --- | --- | --- | --- | --- |"]
for stage in sorted(p for p in out.iterdir() if p.is_dir()):
    for support in ("data", "points", "reachable"):
        runs = [json.loads(f.read_text())["agreement"] for f in sorted(stage.glob(f"{support}_seed*/guidance.json"))]
        if runs:
            w = [r["with"] for r in runs]
            rows.append(f"| {stage.name} | {support} | {len(runs)} | {statistics.mean(r['without'] for r in runs):.0%} | "
                        f"**{statistics.mean(w):.0%}** ({', '.join(f'{v:.0%}' for v in w)}) |")
(out / "summary.md").write_text("\n".join(rows) + "\n")
print("\n".join(rows))
PY
