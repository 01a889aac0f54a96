"""Issue 24: why task 1 of PointMaze large, (5, 4) -> (7, 1), fails in every seed.

    MINARI_DATASETS_PATH=... python benchmarks/results/large_5seeds/pocket_samples.py <egrpo-train or egrpo-pretrain run dir>

For the task's start cell and the cells on its way out, prints V's steps to the goal (7, 1) against the maze's
(cells), and where pi_h's 64 samples land (their cells, the share in free space, their mean's cell).
"""

import sys
from pathlib import Path

import numpy as np
import torch
from egrpo_recipes.stages import offline_stage
from egrpo_recipes.train import load_run
from omegaconf import OmegaConf
from tensordict import TensorDict

from torchrl_egrpo.evaluation.diagnostics import pointmaze_observation

run_dir = Path(sys.argv[1])
if (run_dir / "metrics.csv").exists():  # an egrpo-train run: its offline stage
    stage, layout = (run := load_run(run_dir)).stage, run.layout
else:  # an offline stage itself
    stage, layout = offline_stage(OmegaConf.load(run_dir / "config.yaml"))
policy = stage.policy
goal_cell = (7, 1)
g = torch.as_tensor(layout.cell_center(goal_cell), dtype=torch.float32)[None]
for start in [(5, 4), (6, 4), (7, 4), (7, 5), (3, 4), (3, 3)]:
    s = torch.as_tensor(layout.cell_center(start), dtype=torch.float32)[None]
    obs = pointmaze_observation(s)
    with torch.no_grad():
        v = stage.value(TensorDict({"observation": obs, "goal": g}, [1]))
        v = v.get("state_value") if not isinstance(v, torch.Tensor) else v
    steps = float(policy.steps(v.reshape(-1))[0])
    cells = len(layout.shortest_path(start, goal_cell)) - 1
    x = policy.sample(obs, g, s if policy.mode == "diff" else None, num_samples=64).detach().reshape(-1, 2).numpy()
    where, count = np.unique(layout.rowcol_of(x), axis=0, return_counts=True)
    print(
        f"{start}: maze {cells} cells, V says {steps:.0f} steps; samples free {layout.is_free(x).mean():.2f}, "
        f"mean in {tuple(layout.rowcol_of(x.mean(0)).tolist())}, cells {dict(zip(map(tuple, where.tolist()), count.tolist()))}"
    )
