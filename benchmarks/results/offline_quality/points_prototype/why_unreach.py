from pathlib import Path
import sys, numpy as np, torch
exec(open(Path(__file__).with_name('proto_select.py')).read().split("# --- snapping")[0].split("sels = {")[0])
from scipy.spatial import cKDTree
pts = data.achieved_goals.numpy(); tree = cKDTree(pts)
sub = samples.mean(1).numpy(); _, i = tree.query(sub); sub = pts[i]
free = layout.is_free(sub)
geo = layout.geodesic_distance(s_xy, sub); eu = np.linalg.norm(sub - s_xy, axis=-1)
closer = layout.geodesic_distance(sub, g_xy) < d_s
unr = geo > reach
print(f"reach {reach:.2f}; unreachable {unr.mean():.1%}: of them euclid<=reach (across a wall) {(unr & (eu <= reach)).sum()/unr.sum():.1%}, euclid>reach (too far) {(unr & (eu > reach)).sum()/unr.sum():.1%}")
print(f"unreachable & closer {(unr & closer).mean():.1%}; geo/reach of unreachable: median {np.median(geo[unr]/reach):.2f}")
for lo, hi in [(0,2),(2,4),(4,6),(6,8),(8,12),(12,16),(16,24)]:
    m = (d_s >= lo) & (d_s < hi)
    if m.any(): print(lo, hi, f"unreach {unr[m].mean():.0%} wall {(unr&(eu<=reach))[m].mean():.0%} far {(unr&(eu>reach))[m].mean():.0%} med geo {np.median(geo[m]):.2f} med eu {np.median(eu[m]):.2f}")
