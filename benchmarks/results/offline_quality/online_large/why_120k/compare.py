"""Large's 20k, 60k and 120k stages online: the exploration reward r_g they give, from the archived runs' metrics,
and V's slope by distance to task 0's goal (egrpo-analyze value-error; the 120k stage's from why_it_works/).

    python benchmarks/results/offline_quality/online_large/why_120k/compare.py
"""

from pathlib import Path

import numpy as np
import pandas as pd

HERE = Path(__file__).parent
RUNS = HERE.parents[2] / "runs"
STAGES = {"20k (points)": "egrpo_points_stage20k", "60k": "egrpo_g0999", "120k (cpu default)": "egrpo_g0999_u120k"}
COLUMNS = ["success_rate", "train_success_rate", "train/guide_reward_mean", "train/guide_q_mean"]

rows = []
for name, tag in STAGES.items():
    runs = [pd.read_csv(f) for f in sorted(RUNS.glob(f"pointmaze_large__{tag}__cpu__seed*/metrics.csv"))]
    mean = pd.concat(r[["env_steps", *COLUMNS]] for r in runs).groupby("env_steps").mean()
    for steps, row in mean.iloc[1:].iterrows():
        rows.append({"stage": name, "seeds": len(runs), "env_steps": steps, **row.round(3).to_dict()})
table = pd.DataFrame(rows)
print(table.to_string(index=False))
table.to_csv(HERE / "guide_reward.csv", index=False)

ve = {"20k": pd.read_csv(HERE / "large_g0.999_u20000_diff__value_error.csv"),
      "120k": pd.read_csv(HERE.parents[2] / "why_it_works" / "large_g0.999_u120000" / "value_error.csv")}
print("\nV's mean slope (V per m of maze distance to the goal), least squares over the distance groups:")
for lo, hi in [(0, 3), (3, 9), (9, 15), (15, 20)]:
    slopes = {}
    for name, v in ve.items():
        part = v[(v.distance >= lo) & (v.distance <= hi)]
        slopes[name] = np.polyfit(part.distance, part["mean"], 1)[0]
    print(f"  {lo}-{hi} m: " + ", ".join(f"{k} {s:.1f}" for k, s in slopes.items()))
