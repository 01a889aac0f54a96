"""How pi_h's M samples become one subgoal: ways of making one of them, on one stage, 1,000 random pairs.

    MINARI_DATASETS_PATH=... python subgoal_select.py <egrpo-pretrain run dir> [pairs] > select_<run>.txt

Draws the 32 samples of each pair once, then scores each way of making one subgoal of them: closer / reachable /
free overall, then closer / reachable per distance bin (0-2, 2-4, 4-6, 6-8, 8-12, 12-16, 16-24, 24+ m). The ways:
the mean (the default), V's shortest-path pick (``path``), the medoid, the mean or medoid of the samples V puts
within c k steps of s, and the same moved onto the nearest dataset state (what ``subgoal.support=points`` does).
Last, the moved mean's unreachable subgoals split into those within the data's reach by straight line (across a
wall corner) and those beyond it.
"""

import sys
from pathlib import Path

import numpy as np
import torch
from egrpo_recipes.stages import build_offline_stage, load_dataset
from omegaconf import OmegaConf, open_dict
from scipy.spatial import cKDTree
from tensordict import TensorDict

from torchrl_egrpo.evaluation.diagnostics import DISTANCE_BINS_CELLS, _pairs, data_reach, maze_observation_fn

torch.set_num_threads(1)
run_dir, n = Path(sys.argv[1]), int(sys.argv[2]) if len(sys.argv) > 2 else 1000
cfg = OmegaConf.load(run_dir / "config.yaml")
td, layout = load_dataset(cfg)
with open_dict(cfg):
    cfg.subgoal.update(select="path", support="data")  # path: the policy gets V; data: the box clamp only
    cfg.device = "cpu"
stage = build_offline_stage(cfg, td)
stage.load(run_dir)
pol, data = stage.policy, stage.data
k = data.subgoal_steps
reach = data_reach(data.achieved_goals, data.row_state, data.row_final_state, layout, k)
s_xy, g_xy = _pairs(layout, n, 1)
s, g = torch.as_tensor(s_xy, dtype=torch.float32), torch.as_tensor(g_xy, dtype=torch.float32)
obs = maze_observation_fn(data.observations.shape[-1])(s)
rows = torch.arange(n)
points = data.achieved_goals.numpy()
tree = cKDTree(points)


def moved(x: torch.Tensor) -> torch.Tensor:
    return torch.as_tensor(points[tree.query(x.reshape(-1, 2).numpy())[1]].reshape(x.shape))


@torch.no_grad()
def steps_to(samples: torch.Tensor) -> torch.Tensor:
    """d(s, g_j) by V, [n, M]."""
    o = obs.unsqueeze(1).expand(-1, samples.shape[1], -1)
    return pol.steps(pol.value_fn(TensorDict({"observation": o, "goal": samples}, samples.shape[:2]))).squeeze(-1)


@torch.no_grad()
def steps_from(samples: torch.Tensor) -> torch.Tensor:
    """d(g_j, g) by V, [n, M]."""
    at = obs.unsqueeze(1).expand(-1, samples.shape[1], -1).clone()
    at[..., :2] = samples
    goal = g.unsqueeze(1).expand_as(samples)
    return pol.steps(pol.value_fn(TensorDict({"observation": at, "goal": goal}, samples.shape[:2]))).squeeze(-1)


def masked_mean(x: torch.Tensor, mask: torch.Tensor) -> torch.Tensor:
    w = torch.where(mask.any(1, keepdim=True), mask.float(), torch.ones_like(mask.float()))  # none kept: all
    return (x * w.unsqueeze(-1)).sum(1) / w.sum(1, keepdim=True)


def medoid(x: torch.Tensor, mask: torch.Tensor | None = None) -> torch.Tensor:
    spread = torch.cdist(x, x).sum(-1)
    return x[rows, (spread if mask is None else torch.where(mask, spread, spread + 1e9)).argmin(1)]


def score(name: str, sub: torch.Tensor) -> None:
    sub = pol.to_support(sub, g).numpy()
    free = layout.is_free(sub)
    closer, reachable = np.zeros(n, bool), np.zeros(n, bool)
    closer[free] = layout.geodesic_distance(sub[free], g_xy[free]) < d_s[free]
    reachable[free] = layout.geodesic_distance(s_xy[free], sub[free]) <= reach
    bins = []
    for lo, hi in zip(edges[:-1], edges[1:]):
        m = (d_s >= lo * layout.scaling) & (d_s < hi * layout.scaling)
        if m.any():
            bins.append(f"{closer[m].mean():.0%}/{reachable[m].mean():.0%}")
    print(
        f"{name:22s} closer {closer.mean():.1%} reach {reachable.mean():.1%} free {free.mean():.1%} | {' '.join(bins)}"
    )


with torch.no_grad():
    samples = pol.sample(obs, g, s, generator=torch.Generator().manual_seed(1))  # [n, M, 2]
to_c, from_c = steps_to(samples), steps_from(samples)
d_s = layout.geodesic_distance(s_xy, g_xy)
edges = [*DISTANCE_BINS_CELLS, np.inf]
free_samples = layout.is_free(samples.reshape(-1, 2).numpy()).mean()
print(f"k={k} reach={reach:.2f} M={samples.shape[1]}; single samples in free space {free_samples:.1%}")
score("mean", samples.mean(1))
score("path", samples[rows, (to_c + from_c).argmin(1)])
score("medoid", medoid(samples))
for c in (1.0, 1.5, 2.0, 3.0):
    score(f"reach{c:g}k-mean", masked_mean(samples, to_c <= c * k))
    score(f"reach{c:g}k-medoid", medoid(samples, to_c <= c * k))
score("nearhalf-mean", masked_mean(samples, to_c <= to_c.median(1, keepdim=True).values))
snapped = moved(samples)
score("moved(mean)", moved(samples.mean(1)))
score("medoid(moved)", medoid(snapped))
score("moved(mean|reach1.5k)", moved(masked_mean(samples, to_c <= 1.5 * k)))
score("medoid(moved|reach2k)", medoid(snapped, steps_to(snapped) <= 2 * k))

sub = moved(samples.mean(1)).numpy()  # which side of a wall: the moved mean's unreachable subgoals
geo, straight = layout.geodesic_distance(s_xy, sub), np.linalg.norm(sub - s_xy, axis=-1)
far = geo > reach
print(
    f"moved(mean) unreachable {far.mean():.1%}: within the reach by straight line (across a wall corner) "
    f"{(far & (straight <= reach)).sum() / far.sum():.1%}; their maze distance / reach, median "
    f"{np.median(geo[far] / reach):.2f}"
)
