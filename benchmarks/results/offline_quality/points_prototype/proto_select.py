"""Prototype: how pi_h's M samples become one subgoal, on a stage, the same pairs as offline_quality."""
import sys, json
from pathlib import Path
import numpy as np, torch
from omegaconf import OmegaConf, open_dict
from egrpo_recipes.stages import build_offline_stage, load_dataset
from torchrl_egrpo.evaluation.diagnostics import data_reach, maze_observation_fn, _pairs, DISTANCE_BINS_CELLS
from tensordict import TensorDict
torch.set_num_threads(1)
run_dir = Path(sys.argv[1]); n_pairs = int(sys.argv[2]) if len(sys.argv) > 2 else 1000
cfg = OmegaConf.load(run_dir / "config.yaml")
td, layout = load_dataset(cfg)
with open_dict(cfg):
    cfg.subgoal.select = "path"; cfg.subgoal.support = cfg.subgoal.get("support", "data"); cfg.device = "cpu"
stage = build_offline_stage(cfg, td); stage.load(run_dir)
pol = stage.policy; data = stage.data; k = data.subgoal_steps
reach = data_reach(data.achieved_goals, data.row_state, data.row_final_state, layout, k)
at_rest = maze_observation_fn(data.observations.shape[-1])
s_xy, g_xy = _pairs(layout, n_pairs, 1)
s = torch.as_tensor(s_xy, dtype=torch.float32); g = torch.as_tensor(g_xy, dtype=torch.float32)
obs = at_rest(s)
with torch.no_grad():
    samples = pol.sample(obs, g, s, generator=torch.Generator().manual_seed(1))  # [n, M, 2]
    M = samples.shape[1]
    o = obs.unsqueeze(1).expand(-1, M, -1)
    gg = g.unsqueeze(1).expand(-1, M, -1)
    to_c = pol.steps(pol.value_fn(TensorDict({"observation": o, "goal": samples}, [n_pairs, M])).reshape(n_pairs, M))
    at_c = o.clone(); at_c[..., :2] = samples
    from_c = pol.steps(pol.value_fn(TensorDict({"observation": at_c, "goal": gg}, [n_pairs, M])).reshape(n_pairs, M))
d_s = layout.geodesic_distance(s_xy, g_xy)
sm = samples.numpy().reshape(-1, 2)
free_s = layout.is_free(sm).reshape(n_pairs, M)
print(f"k={k} reach={reach:.2f} M={M}; per-sample free {free_s.mean():.1%}; steps to sample: median {to_c.median():.0f}")
def masked_mean(mask):
    w = mask.float(); none = w.sum(1, keepdim=True) == 0
    w = torch.where(none, torch.ones_like(w), w)
    return (samples * w.unsqueeze(-1)).sum(1) / w.sum(1, keepdim=True)
def medoid(mask=None):
    dist = torch.cdist(samples, samples).sum(-1)
    if mask is not None: dist = torch.where(mask, dist, dist + 1e9)
    i = dist.argmin(1)
    return samples[torch.arange(n_pairs), i]
sels = {"mean": samples.mean(1), "path": samples[torch.arange(n_pairs), (to_c + from_c).argmin(1)], "medoid": medoid()}
for c in (1.0, 1.5, 2.0, 3.0):
    sels[f"reach{c:g}k-mean"] = masked_mean(to_c <= c * k)
    sels[f"reach{c:g}k-medoid"] = medoid(to_c <= c * k)
# the nearer half by V (no threshold)
med = to_c.median(1, keepdim=True).values
sels["nearhalf-mean"] = masked_mean(to_c <= med)
# reach filter then the best by V towards g
for c in (1.5, 2.0):
    score = torch.where(to_c <= c * k, from_c, from_c + 1e9)
    sels[f"reach{c:g}k-best"] = samples[torch.arange(n_pairs), score.argmin(1)]
edges = [*DISTANCE_BINS_CELLS, np.inf]
rows = {}
for name, sub in sels.items():
    sub = pol.to_support(sub, g).numpy()
    free = layout.is_free(sub); closer = np.zeros(n_pairs, bool); reachable = np.zeros(n_pairs, bool)
    closer[free] = layout.geodesic_distance(sub[free], g_xy[free]) < d_s[free]
    reachable[free] = layout.geodesic_distance(s_xy[free], sub[free]) <= reach
    bins = []
    for lo, hi in zip(edges[:-1], edges[1:]):
        m = (d_s >= lo * layout.scaling) & (d_s < hi * layout.scaling)
        if m.any(): bins.append(f"{closer[m].mean()*100:.0f}/{reachable[m].mean()*100:.0f}")
    rows[name] = (closer.mean(), reachable.mean(), free.mean(), bins)
    print(f"{name:18s} closer {closer.mean():.1%} reach {reachable.mean():.1%} free {free.mean():.1%} | {' '.join(bins)}", flush=True)
json.dump({k_: [float(v[0]), float(v[1]), float(v[2]), v[3]] for k_, v in rows.items()}, open(Path(sys.argv[3]) if len(sys.argv) > 3 else "/dev/null", "w"))
# --- snapping onto the data's achieved goals (the support as points, not a box)
from scipy.spatial import cKDTree
pts = data.achieved_goals.numpy()
tree = cKDTree(pts)
def snap(x):
    _, i = tree.query(x.reshape(-1, 2)); return torch.as_tensor(pts[i].reshape(x.shape))
snapped = snap(samples.numpy())
with torch.no_grad():
    to_sn = pol.steps(pol.value_fn(TensorDict({"observation": o, "goal": snapped}, [n_pairs, M])).reshape(n_pairs, M))
dist_sn = torch.cdist(snapped, snapped).sum(-1)
sels2 = {"snap(mean)": snap(samples.mean(1).numpy()),
         "medoid(snap)": snapped[torch.arange(n_pairs), dist_sn.argmin(1)],
         "snap(mean(snap))": snap(snapped.mean(1).numpy()),
         "medoid(snap|reach2k)": snapped[torch.arange(n_pairs), torch.where(to_sn <= 2 * k, dist_sn, dist_sn + 1e9).argmin(1)],
         "snap(mean|reach1.5k)": snap(masked_mean(to_c <= 1.5 * k).numpy())}
print("per-sample snap distance: median", float(np.median(np.linalg.norm(snapped.numpy() - samples.numpy(), axis=-1))))
for name, sub in sels2.items():
    sub = sub.numpy()
    free = layout.is_free(sub); closer = np.zeros(n_pairs, bool); reachable = np.zeros(n_pairs, bool)
    closer[free] = layout.geodesic_distance(sub[free], g_xy[free]) < d_s[free]
    reachable[free] = layout.geodesic_distance(s_xy[free], sub[free]) <= reach
    bins = []
    for lo, hi in zip(edges[:-1], edges[1:]):
        m = (d_s >= lo * layout.scaling) & (d_s < hi * layout.scaling)
        if m.any(): bins.append(f"{closer[m].mean()*100:.0f}/{reachable[m].mean()*100:.0f}")
    print(f"{name:22s} closer {closer.mean():.1%} reach {reachable.mean():.1%} free {free.mean():.1%} | {' '.join(bins)}", flush=True)
