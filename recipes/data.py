"""egrpo-data: generate a benchmark's observation dataset into the local Minari store.

    egrpo-data benchmark=pointmaze_umaze preset=cpu            # egrpo/pointmaze/umaze-diverse-cpu-v0
    egrpo-data benchmark=pointmaze_large dataset.variant=play preset=paper seed=1
    egrpo-data benchmark=fetch_reach preset=paper              # egrpo/fetch/reach-v0
    egrpo-data benchmark=sawyer_reach preset=cpu               # egrpo/sawyer/reach-cpu-v0
    egrpo-data benchmark=antmaze_medium preset=cpu             # egrpo/antmaze/medium-diverse-cpu-v1

If the dataset id already exists it is loaded, checked against the env and
summarised instead (``dataset.overwrite=true`` regenerates it). The summary
and a picture of the data go to the Hydra run directory.
"""

from __future__ import annotations

import json
from pathlib import Path

import hydra
from hydra.core.hydra_config import HydraConfig
from omegaconf import DictConfig, OmegaConf

from torchrl_egrpo.data.antmaze import AntMazeDataConfig, generate_antmaze_episodes
from torchrl_egrpo.data.corruptions import apply_corruptions
from torchrl_egrpo.data.datasets import (
    DatasetError,
    DatasetNotFoundError,
    dataset_exists,
    egrpo_data_command,
    load_observations,
    read_generator_metadata,
    save_minari_dataset,
)
from torchrl_egrpo.data.manipulation import (
    ManipulationDataConfig,
    format_manipulation_summary,
    generate_manipulation_episodes,
    plot_manipulation_dataset,
    summarize_manipulation_dataset,
)
from torchrl_egrpo.data.pointmaze import PointMazeDataConfig, generate_pointmaze_episodes, make_pointmaze_env
from torchrl_egrpo.data.summary import ENV_SUCCESS_RADIUS, format_summary, plot_maze_dataset, summarize_maze_dataset
from torchrl_egrpo.envs.antmaze import ANTMAZE_SUCCESS_RADIUS, make_antmaze_env
from torchrl_egrpo.envs.manipulation import make_manipulation_env

FAMILIES = ("pointmaze", "antmaze", "fetch", "sawyer")


def data_config(cfg: DictConfig) -> PointMazeDataConfig | AntMazeDataConfig | ManipulationDataConfig:
    """The generator config of a benchmark / preset / dataset config."""
    b = cfg.benchmark
    if b.family not in FAMILIES:
        raise ValueError(f"egrpo-data has no generator for benchmark family {b.family!r}; it knows {FAMILIES}")
    common = dict(
        num_steps=int(cfg.dataset.num_steps),
        episode_length=int(b.episode_length),
        seed=int(cfg.seed),
        env_id=b.env_id,
        show_progress=bool(cfg.progress),
    )
    if b.family in ("fetch", "sawyer"):
        return ManipulationDataConfig(benchmark=b.name, **common, **OmegaConf.to_container(b.generator, resolve=True))
    maze = dict(
        maze=b.maze,
        maze_map=OmegaConf.to_container(b.maze_map) if b.maze_map is not None else None,
        variant=cfg.dataset.variant,
    )
    if b.family == "antmaze":  # its generator options live with the benchmark (the controller, its noise)
        return AntMazeDataConfig(**maze, **common, **OmegaConf.to_container(b.generator, resolve=True))
    return PointMazeDataConfig(**maze, **common, **OmegaConf.to_container(cfg.generator))


def benchmark_dataset_id(cfg: DictConfig) -> str:
    """The id of the benchmark's own dataset for this variant and preset (data.yaml's default ``dataset.id``)."""
    b = cfg.benchmark
    return f"egrpo/{b.family}/{b.dataset_name}{cfg.preset.dataset_suffix}-v{b.get('dataset_version') or 0}"


def check_dataset_benchmark(cfg: DictConfig) -> None:
    """An existing ``dataset.id`` must hold the benchmark's data: its maze map, or its manipulation task.

    Read from the generator metadata our datasets store; a dataset from
    elsewhere (e.g. D4RL) has none and is checked by its dimensions when loaded.
    """
    stored = read_generator_metadata(cfg.dataset.id)
    gen = data_config(cfg)
    if not isinstance(gen, (PointMazeDataConfig, AntMazeDataConfig)):
        if stored.get("benchmark", cfg.benchmark.name) != cfg.benchmark.name:
            raise DatasetError(
                f"dataset {cfg.dataset.id} was generated on {stored['benchmark']!r}, not on benchmark "
                f"{cfg.benchmark.name!r}; pass its dataset (dataset.id={benchmark_dataset_id(cfg)})"
            )
        return
    if "maze_map" not in stored:
        return
    if [list(map(int, r)) for r in stored["maze_map"]] != [list(map(int, r)) for r in gen.layout().maze_map]:
        raise DatasetError(
            f"dataset {cfg.dataset.id} was generated on maze {stored.get('maze')!r}, which is not the map of "
            f"benchmark {cfg.benchmark.name} (maze {gen.maze!r}); pass the benchmark's dataset "
            f"(dataset.id={benchmark_dataset_id(cfg)}) or regenerate it"
        )


def refuse_foreign_id(cfg: DictConfig) -> None:
    """Only the benchmark's own id is generated: another id would hold this benchmark's data under its name."""
    own = benchmark_dataset_id(cfg)
    if cfg.dataset.id != own:
        cmd = egrpo_data_command(cfg.dataset.id)
        raise DatasetNotFoundError(
            f"dataset {cfg.dataset.id} not found, and benchmark {cfg.benchmark.name} generates only its own "
            f"dataset ({own}; {cfg.preset.name} preset, {cfg.dataset.variant} variant)."
            + (f" Make {cfg.dataset.id} with: {cmd}" if cmd else "")
        )


def dataset_env(gen: PointMazeDataConfig | AntMazeDataConfig | ManipulationDataConfig):
    """The gymnasium env the dataset was recorded on (its spaces are what a loaded dataset must match)."""
    if isinstance(gen, AntMazeDataConfig):
        return make_antmaze_env(gen.layout().maze_map, gen.env_id, gen.episode_length, continuing=True)
    if isinstance(gen, ManipulationDataConfig):
        return make_manipulation_env(gen.benchmark, max_episode_steps=gen.episode_length)
    return make_pointmaze_env(gen.layout(), gen.episode_length, gen.env_id)


def _generate(gen: PointMazeDataConfig | AntMazeDataConfig | ManipulationDataConfig, dataset_id: str):
    if isinstance(gen, AntMazeDataConfig):
        episodes, stats, env = generate_antmaze_episodes(gen)
        layout = gen.layout()
        description = (
            f"AntMaze {layout.name} ({gen.variant}): BFS waypoint planner + our SAC ant controller "
            f"(egrpo-ant-controller) with Gaussian action noise (std {gen.action_noise}); new goal on success "
            "(D4RL's AntMaze procedure). Observations: the 29-d ant state (qpos, qvel; x, y first)."
        )
        algorithm = "bfs-waypoint-sac-ant-controller"
    elif isinstance(gen, ManipulationDataConfig):
        episodes, stats, env = generate_manipulation_episodes(gen)
        probs = dict(zip(stats["behaviour_counts"], gen.behaviour_probs))
        description = (
            f"{gen.env_id}: non-expert observation data, one scripted behaviour per {gen.episode_length}-step episode, "
            f"mixed as {probs} (torchrl_egrpo.data.manipulation), Gaussian action noise std {gen.action_noise}; "
            f"the data reaches its goal in {stats['data_success_rate']:.0%} of the episodes."
        )
        algorithm = f"scripted-{gen.benchmark}-mixture"
    else:
        episodes, stats, env = generate_pointmaze_episodes(gen)
        layout = gen.layout()
        description = (
            f"PointMaze {layout.name} ({gen.variant}): BFS waypoint planner + PD controller with Gaussian action "
            f"noise (std {gen.action_noise}); continuing task, new goal on success (D4RL maze2d procedure)."
        )
        algorithm = "bfs-waypoint-pd-controller"
    save_minari_dataset(
        dataset_id,
        episodes,
        env,
        generator_metadata={**gen.to_dict(), **stats},
        description=description,
        algorithm_name=algorithm,
        overwrite=True,
    )
    return env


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
    layout = gen.layout() if isinstance(gen, (PointMazeDataConfig, AntMazeDataConfig)) else None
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
        env = _generate(gen, dataset_id)
    td = load_observations(dataset_id, expected_dims=env.observation_space)
    summary, text = _summary(td, gen, dataset_id)
    print(text)
    corruption = {k: v for k, v in OmegaConf.to_container(cfg.dataset.corruption).items() if v is not None}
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
