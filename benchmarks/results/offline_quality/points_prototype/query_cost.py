"""One subgoal query's time with each support, pi_h's chain included (one thread; a rough, one-run number).

MINARI_DATASETS_PATH=... python query_cost.py <egrpo-pretrain run dir> > query_cost_<run>.txt
"""

import sys
import time
from pathlib import Path

import torch
from egrpo_recipes.stages import build_offline_stage, load_dataset
from omegaconf import OmegaConf, open_dict

torch.set_num_threads(1)
run_dir, supports, repeats = Path(sys.argv[1]), ("data", "points", "reachable"), 30
cfg = OmegaConf.load(run_dir / "config.yaml")
td, _ = load_dataset(cfg)
ms = {}
for support in supports:
    with open_dict(cfg):
        cfg.subgoal.support, cfg.device = support, "cpu"
    stage = build_offline_stage(cfg, td)
    stage.load(run_dir)
    for batch in (1, 8):
        obs, ag, goal = (
            stage.data.observations[:batch],
            stage.data.achieved_goals[:batch],
            stage.data.achieved_goals[-batch:],
        )
        stage.policy.subgoal(obs, goal, ag)  # warm-up
        start = time.perf_counter()
        for _ in range(repeats):
            stage.policy.subgoal(obs, goal, ag)
        ms[support, batch] = (time.perf_counter() - start) / repeats * 1e3
for batch in (1, 8):
    print(f"batch {batch}: " + ", ".join(f"{s} {ms[s, batch]:.2f} ms" for s in supports))
