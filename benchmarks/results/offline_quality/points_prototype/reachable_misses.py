"""What the reachable support's unreachable subgoals are: their maze distance from s against the data's reach.

    MINARI_DATASETS_PATH=... python reachable_misses.py <egrpo-pretrain run dir> > reachable_misses_<run>.txt

The pairs are offline_quality.py's (2,000, seed 1); the subgoals are the online stage's with
``subgoal.support=reachable``. Each of them is a state the data reached within k steps from one of the 32 data
states nearest s, so a miss is a k-step move of the data longer than the 95th percentile that "reachable" counts.
"""

import sys
from pathlib import Path

import numpy as np
import torch
from egrpo_recipes.stages import build_offline_stage, load_dataset
from omegaconf import OmegaConf, open_dict

from torchrl_egrpo.evaluation.diagnostics import _pairs, data_reach, maze_observation_fn

torch.set_num_threads(1)
run_dir, n = Path(sys.argv[1]), 2000
cfg = OmegaConf.load(run_dir / "config.yaml")
td, layout = load_dataset(cfg)
with open_dict(cfg):
    cfg.subgoal.support, cfg.device = "reachable", "cpu"
stage = build_offline_stage(cfg, td)
stage.load(run_dir)
data = stage.data
reach = data_reach(data.achieved_goals, data.row_state, data.row_final_state, layout, data.subgoal_steps)
s_xy, g_xy = _pairs(layout, n, 1)
s, g = torch.as_tensor(s_xy).float(), torch.as_tensor(g_xy).float()
observation = maze_observation_fn(data.observations.shape[-1])(s)
sub = stage.policy.subgoal(observation, g, s, generator=torch.Generator().manual_seed(1)).numpy()
d_s, geo = layout.geodesic_distance(s_xy, g_xy), layout.geodesic_distance(s_xy, sub)
far, kept, near = geo > reach, (sub == g_xy).all(-1), (d_s >= 2) & (d_s < 4)
print(f"reach {reach:.2f}; the query's goal kept {kept.mean():.1%}; unreachable {far.mean():.1%}")
print(f"unreachable: maze distance from s / reach, median {np.median(geo[far] / reach):.2f}")
print(
    f"2-4 m: {near.sum()} pairs, unreachable {far[near].mean():.0%}, median ratio "
    f"{np.median(geo[far & near] / reach):.2f}, max {geo[far & near].max() / reach:.2f}"
)
