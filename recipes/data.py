"""egrpo-data: generate a benchmark's observation dataset into the local Minari store.

    egrpo-data benchmark=pointmaze_umaze preset=cpu            # egrpo/pointmaze/umaze-diverse-cpu-v0
    egrpo-data benchmark=pointmaze_large dataset.variant=play preset=paper seed=1
    egrpo-data benchmark=fetch_reach preset=paper              # egrpo/fetch/reach-v0
    egrpo-data benchmark=sawyer_reach preset=cpu               # egrpo/sawyer/reach-cpu-v0
    egrpo-data benchmark=antmaze_medium preset=cpu             # egrpo/antmaze/medium-diverse-cpu-v1

If the dataset id already exists it is loaded, checked against the env and
summarised instead (``dataset.overwrite=true`` regenerates it). The summary
and a picture of the data go to the Hydra run directory. Generating and
checking a dataset are :mod:`egrpo_recipes.stages`' (shared with the other apps).
"""

from __future__ import annotations

import json
from pathlib import Path

import hydra
from hydra.core.hydra_config import HydraConfig
from omegaconf import DictConfig

from torchrl_egrpo.data.antmaze import AntMazeDataConfig
from torchrl_egrpo.data.corruptions import apply_corruptions
from torchrl_egrpo.data.datasets import dataset_exists, load_observations, read_generator_metadata
from torchrl_egrpo.data.manipulation import (
    ManipulationDataConfig,
    format_manipulation_summary,
    plot_manipulation_dataset,
    summarize_manipulation_dataset,
)
from torchrl_egrpo.data.summary import ENV_SUCCESS_RADIUS, format_summary, plot_maze_dataset, summarize_maze_dataset
from torchrl_egrpo.envs.antmaze import ANTMAZE_SUCCESS_RADIUS
from torchrl_egrpo.envs.goal_env import is_maze

from .stages import (
    check_dataset_benchmark,
    corruption_config,
    data_config,
    dataset_env,
    generate_dataset,
    refuse_foreign_id,
)


def _summary(td, gen, name: str) -> tuple[dict, str]:
    if isinstance(gen, ManipulationDataConfig):
        summary = summarize_manipulation_dataset(td, name, benchmark=gen.benchmark)
        return summary, format_manipulation_summary(summary)
    radius = ANTMAZE_SUCCESS_RADIUS if isinstance(gen, AntMazeDataConfig) else ENV_SUCCESS_RADIUS
    summary = summarize_maze_dataset(td, gen.layout(), name, radius=radius)
    return summary, format_summary(summary)


def run(cfg: DictConfig, out_dir: str | Path | None = None) -> dict:
    """Generate (or load) the dataset of ``cfg``; returns its summary."""
    gen = data_config(cfg)
    layout = gen.layout() if is_maze(cfg.benchmark.name, cfg.benchmark.family) else None
    dataset_id = cfg.dataset.id
    if dataset_exists(dataset_id) and not cfg.dataset.overwrite:
        check_dataset_benchmark(cfg)
        env = dataset_env(gen)
        stored = read_generator_metadata(dataset_id)
        wanted = gen.to_dict()
        diff = {k: (stored.get(k), v) for k, v in wanted.items() if k in stored and stored.get(k) != v}
        print(f"Dataset {dataset_id} exists; loading it (dataset.overwrite=true regenerates it).")
        if diff:
            print(f"  note: it was made with other parameters (stored, requested): {diff}")
    else:
        refuse_foreign_id(cfg)
        env = generate_dataset(gen, dataset_id)
    td = load_observations(dataset_id, expected_dims=env.observation_space)
    summary, text = _summary(td, gen, dataset_id)
    print(text)
    corruption = corruption_config(cfg.dataset)
    if corruption:
        td = apply_corruptions(td, corruption, layout=layout, seed=int(cfg.seed))
        summary, text = _summary(td, gen, f"{dataset_id} {corruption}")
        summary["corruption"] = corruption
        print(text)
    if out_dir is not None:
        out_dir = Path(out_dir)
        out_dir.mkdir(parents=True, exist_ok=True)
        (out_dir / "summary.json").write_text(json.dumps(summary, indent=2))
        if cfg.plot:
            if layout is not None:
                radius = ANTMAZE_SUCCESS_RADIUS if isinstance(gen, AntMazeDataConfig) else ENV_SUCCESS_RADIUS
                png = plot_maze_dataset(td, layout, out_dir / "dataset.png", title=summary["dataset"], radius=radius)
            else:
                png = plot_manipulation_dataset(td, out_dir / "dataset.png", title=summary["dataset"])
            print(f"  picture             {png}")
    env.close()
    return summary


@hydra.main(version_base="1.3", config_path="conf", config_name="data")
def main(cfg: DictConfig) -> None:
    run(cfg, HydraConfig.get().runtime.output_dir)


if __name__ == "__main__":
    main()
