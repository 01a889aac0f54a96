"""What every app shares before the online stage: the benchmark's dataset and the offline stage.

Following the data: :func:`load_dataset` generates the benchmark's dataset when
it is missing (:func:`generate_dataset`, into the local Minari store), loads it
through :func:`~torchrl_egrpo.data.datasets.load_transitions` and applies the
corruptions; :func:`build_offline_stage` builds V and pi_h on it;
:func:`train_offline_stage` trains them (``egrpo-pretrain``), and
:func:`offline_stage` hands ``egrpo-train`` a trained one (training it first
when missing or short). Each takes the config sections it reads.
"""

from __future__ import annotations

import csv
import json
import time
import warnings
from pathlib import Path

from filelock import FileLock
from omegaconf import DictConfig, OmegaConf, open_dict
from tqdm.auto import tqdm

from torchrl_egrpo.data.antmaze import AntMazeDataConfig, generate_antmaze_episodes
from torchrl_egrpo.data.corruptions import apply_corruptions
from torchrl_egrpo.data.datasets import (
    DatasetError,
    DatasetNotFoundError,
    dataset_exists,
    dataset_lock,
    egrpo_data_command,
    load_transitions,
    read_generator_metadata,
    save_minari_dataset,
)
from torchrl_egrpo.data.manipulation import ManipulationDataConfig, generate_manipulation_episodes
from torchrl_egrpo.data.pointmaze import PointMazeDataConfig, generate_pointmaze_episodes, make_pointmaze_env
from torchrl_egrpo.envs.antmaze import make_antmaze_env
from torchrl_egrpo.envs.goal_env import FAMILIES, achieved_goal_dims, benchmark_layout, is_maze
from torchrl_egrpo.envs.manipulation import make_manipulation_env, relabel_goal_space
from torchrl_egrpo.evaluation.diagnostics import (
    data_reach,
    format_by_distance,
    goal_space_diagnostics,
    maze_observation_fn,
    plot_offline_diagnostics,
    quality_shortfalls,
    subgoal_quality,
    task_chains,
    value_spearman,
)
from torchrl_egrpo.learners.offline import OfflineStage, PolicyConfig, ValueConfig
from torchrl_egrpo.runs.checkpoint import CHECKPOINT, load_checkpoint
from torchrl_egrpo.runs.device import resolve_device
from torchrl_egrpo.runs.identity import check_same_offline_run
from torchrl_egrpo.runs.logger import make_logger
from torchrl_egrpo.runs.migrations import policy_settings
from torchrl_egrpo.runs.provenance import run_provenance

DataConfig = PointMazeDataConfig | AntMazeDataConfig | ManipulationDataConfig


# ------------------------------------------------------------------ dataset
def maze_map(benchmark: DictConfig):
    """The benchmark's own map, when it is given one (``benchmark.maze_map``), else None."""
    value = benchmark.get("maze_map")
    return OmegaConf.to_container(value) if value is not None else None


def maze_layout(benchmark: DictConfig):
    """The benchmark's :class:`~torchrl_egrpo.envs.mazes.MazeLayout`, or None when it is not a maze."""
    return benchmark_layout(benchmark.name, maze_map(benchmark)) if is_maze(benchmark.name, benchmark.family) else None


def data_config(cfg: DictConfig) -> DataConfig:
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
    if not is_maze(b.name, b.family):
        return ManipulationDataConfig(benchmark=b.name, **common, **OmegaConf.to_container(b.generator, resolve=True))
    maze = dict(maze=b.maze, maze_map=maze_map(b), variant=cfg.dataset.variant)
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
    if not is_maze(cfg.benchmark.name, cfg.benchmark.family):
        if stored.get("benchmark", cfg.benchmark.name) != cfg.benchmark.name:
            raise DatasetError(
                f"dataset {cfg.dataset.id} was generated on {stored['benchmark']!r}, not on benchmark "
                f"{cfg.benchmark.name!r}; pass its dataset (dataset.id={benchmark_dataset_id(cfg)})"
            )
        if "benchmark" in stored and bool(stored.get("hold", False)) != bool(getattr(gen, "hold", False)):
            raise DatasetError(
                f"dataset {cfg.dataset.id} was generated with hold={bool(stored.get('hold', False))}, the config "
                f"asks for benchmark.generator.hold={gen.hold}; pass its dataset (dataset.id={benchmark_dataset_id(cfg)})"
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


def dataset_env(gen: DataConfig):
    """The gymnasium env the dataset was recorded on (its spaces are what a loaded dataset must match)."""
    if isinstance(gen, AntMazeDataConfig):
        return make_antmaze_env(gen.layout().maze_map, gen.env_id, gen.episode_length, continuing=True)
    if isinstance(gen, ManipulationDataConfig):
        return make_manipulation_env(gen.benchmark, max_episode_steps=gen.episode_length)
    return make_pointmaze_env(gen.layout(), gen.episode_length, gen.env_id)


def generate_dataset(gen: DataConfig, dataset_id: str):
    """Generate the dataset into the local Minari store; returns the env it was recorded on."""
    if isinstance(gen, AntMazeDataConfig):
        episodes, stats, env = generate_antmaze_episodes(gen)
        description = (
            f"AntMaze {gen.layout().name} ({gen.variant}): BFS waypoint planner + our SAC ant controller "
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
        description = (
            f"PointMaze {gen.layout().name} ({gen.variant}): BFS waypoint planner + PD controller with Gaussian action "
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


def corruption_config(dataset: DictConfig) -> dict:
    """The corruptions set in ``dataset.corruption`` (paper Sec. 5.4)."""
    return {k: v for k, v in OmegaConf.to_container(dataset.corruption).items() if v is not None}


def load_dataset(cfg: DictConfig, with_actions: bool = False):
    """(transitions, maze layout or None): the benchmark's action-free dataset (generated first if missing),
    corruptions applied. ``with_actions=True`` keeps the dataset's actions (baselines that need action labels)."""
    gen = data_config(cfg)
    with dataset_lock(cfg.dataset.id):  # a parallel job generating it: wait, then load it
        if not dataset_exists(cfg.dataset.id):
            refuse_foreign_id(cfg)
            print(f"Dataset {cfg.dataset.id} not found: generating it first.")
            generate_dataset(gen, cfg.dataset.id).close()
    check_dataset_benchmark(cfg)  # before any training on it
    env = dataset_env(gen)
    td = load_transitions(cfg.dataset.id, with_actions=with_actions, expected_dims=env.observation_space)
    env.close()
    if not is_maze(cfg.benchmark.name, cfg.benchmark.family):  # the goals in the benchmark's goal space
        td = relabel_goal_space(td, cfg.benchmark.name, cfg.benchmark.get("goal_space"))
    layout = (
        gen.layout() if is_maze(cfg.benchmark.name, cfg.benchmark.family) else None
    )  # the generator's (AntMaze: its own scaling)
    return apply_corruptions(td, corruption_config(cfg.dataset), layout=layout, seed=int(cfg.seed)), layout


# ------------------------------------------------------------ offline stage
def build_offline_stage(cfg: DictConfig, td) -> OfflineStage:
    """V and pi_h on the dataset ``td``, from ``cfg.value``, ``cfg.policy``, ``cfg.pretrain``, M
    (``cfg.subgoal.num_samples``), the subgoals' box (``cfg.subgoal.support``) and how a query's samples become
    one (``cfg.subgoal.select``), on ``cfg.device``."""
    return OfflineStage.build(
        td,
        ValueConfig(**OmegaConf.to_container(cfg.value, resolve=True)),
        PolicyConfig(**policy_section(cfg.policy)),
        batch_size=int(cfg.pretrain.batch_size),
        success_threshold=float(cfg.benchmark.goal_threshold),
        seed=int(cfg.seed),
        num_samples=int(cfg.subgoal.num_samples),
        support=cfg.subgoal.get("support"),  # a stored config without it: no clamp, as those runs did
        select=cfg.subgoal.get("select", "mean"),
        goal_dims=achieved_goal_dims(cfg.benchmark.name, cfg.benchmark.get("goal_space"))
        if cfg.subgoal.get("select") == "path" else None,
        device=resolve_device(cfg.get("device", "cpu")),
    )


def policy_section(policy: DictConfig) -> dict:
    """``cfg.policy`` as :class:`PolicyConfig` takes it (stored stages may hold the online query's M here)."""
    return policy_settings(OmegaConf.to_container(policy, resolve=True))


def _truncate_logs(log_dir: Path, step: int) -> None:
    """Drop logged rows past ``step``: they are recomputed identically after a resume."""
    for path in (log_dir / "scalars").rglob("*.csv"):
        with open(path) as f:
            rows = [r for r in csv.reader(f) if r and int(float(r[0])) <= step]
        with open(path, "w", newline="") as f:
            csv.writer(f).writerows(rows)


def train_offline_stage(cfg: DictConfig) -> dict:
    """egrpo-pretrain: train V and pi_h in ``cfg.run_dir`` (resuming its checkpoint), then run the diagnostics."""
    p = cfg.pretrain
    if int(p.updates) < 0 or int(p.log_every) < 1 or int(p.checkpoint_every) < 1:
        raise ValueError("pretrain.updates must be >= 0 and log_every, checkpoint_every >= 1")
    resolve_device(cfg.get("device", "cpu"))  # a device torch cannot use fails here, before the dataset is loaded
    run_dir = Path(cfg.run_dir)
    run_dir.mkdir(parents=True, exist_ok=True)
    td, layout = load_dataset(cfg)
    stage = build_offline_stage(cfg, td)
    config = OmegaConf.to_container(cfg, resolve=True)
    if cfg.resume and (run_dir / CHECKPOINT).exists():
        state = load_checkpoint(run_dir / CHECKPOINT)
        check_same_offline_run(run_dir, state.get("config", {}), config)
        stage.load_state_dict(state)
        _truncate_logs(run_dir / "logs", stage.step)
        print(f"Resuming {run_dir} from update {stage.step}.")
    (run_dir / "config.yaml").write_text(OmegaConf.to_yaml({**config, "provenance": run_provenance()}))
    logger = make_logger(cfg.logger, run_dir, config=config)
    total, log_every, ckpt_every = int(p.updates), int(p.log_every), int(p.checkpoint_every)
    t0, steps0 = time.perf_counter(), stage.step
    with tqdm(total=total, initial=stage.step, desc="pretrain", unit="upd", disable=not cfg.progress) as bar:
        while stage.step < total:
            metrics = stage.update()
            bar.update(1)
            if stage.step % log_every == 0 or stage.step == total:
                rate = (stage.step - steps0) / max(time.perf_counter() - t0, 1e-9)
                for key, value in metrics.items():
                    logger.log_scalar(f"train/{key}", value, step=stage.step)
                logger.log_scalar("time/updates_per_s", rate, step=stage.step)
                bar.set_postfix(v=f"{metrics['v_mean']:.1f}", bc=f"{metrics['bc_mse']:.3f}")
            if stage.step % ckpt_every == 0:
                stage.save(run_dir, config)
    stage.save(run_dir, config)
    result = {"updates": stage.step, "run_dir": str(run_dir)}
    if p.diagnose:
        result.update(diagnose(stage, layout, run_dir, int(p.diag_pairs), cfg.dataset.id))
        print_diagnostics(result, run_dir, cfg)
    return result


class OfflineQualityWarning(UserWarning):
    """The offline stage's diagnostics miss a quality target (``QUALITY_TARGETS``); the message names the knob."""


def print_diagnostics(result: dict, run_dir: Path, cfg: DictConfig | None = None) -> None:
    """The diagnostics in a few lines, then an :class:`OfflineQualityWarning` for each target they miss
    (naming only the knobs ``cfg`` has not turned already)."""
    free = f", in free space {result['subgoal_free']:.1%}" if "subgoal_free" in result else ""
    reach = (f", reachable {result['subgoal_reachable']:.1%} (within {result['subgoal_reach']:.2f} of s, "
             "what the data covers in k steps)") if "subgoal_reachable" in result else ""
    print(
        f"Diagnostics ({run_dir}): value Spearman {result['value_spearman']:.3f}, "
        f"subgoals closer to the goal {result['subgoal_closer']:.1%}{free}{reach}"
    )
    bins = result.get("subgoal_closer_by_distance")
    if bins:
        print(f"Subgoals closer, by maze distance (m): {format_by_distance(bins)}")
        if "reachable" in bins[0]:
            print(f"Subgoals reachable, by maze distance (m): {format_by_distance(bins, 'reachable')}")
    if "chain_by_task" in result:
        tasks = ", ".join(f"{t['task']}: {t['valid']:.0%}" for t in result["chain_by_task"])
        print(f"Subgoal chains from the evaluation starts valid {result['chain_valid']:.0%} (by task {tasks})")
    keys = ("policy.mode", "policy.advantage", "value.gamma", "policy.lr", "subgoal.support")  # the knobs named
    settings = {k: OmegaConf.select(cfg, k) for k in keys} if cfg is not None else {}
    settings = {k: v for k, v in settings.items() if v is not None}
    for line in quality_shortfalls(result, settings=settings) if "subgoal_closer_by_distance" in result else []:
        warnings.warn(f"offline stage in {run_dir}: {line}", OfflineQualityWarning, stacklevel=2)


def diagnose(stage: OfflineStage, layout, run_dir: Path, n_pairs: int, title: str) -> dict:
    """The offline stage against the maze's geometry (value Spearman, subgoal quality), or, without a maze,
    against the Euclidean distance in goal space on dataset states; written to ``diagnostics.json``."""
    if layout is None:
        data = stage.data
        result = goal_space_diagnostics(
            stage.value, stage.policy, data.observations, data.achieved_goals, n_pairs=n_pairs
        )
        result["updates"] = stage.step
        (run_dir / "diagnostics.json").write_text(json.dumps(result, indent=2))
        return result
    at_rest = maze_observation_fn(stage.data.observations.shape[-1])  # PointMaze or AntMaze state
    spear = value_spearman(stage.value, layout, n_pairs=n_pairs, observation_fn=at_rest)
    data = stage.data
    reach = data_reach(data.achieved_goals, data.row_state, data.row_final_state, layout, data.subgoal_steps)
    quality = subgoal_quality(stage.policy, layout, n_pairs=max(n_pairs // 2, 1), observation_fn=at_rest, reach=reach)
    chains = task_chains(stage.policy, layout, observation_fn=at_rest)
    plot_offline_diagnostics(
        stage.value, stage.policy, layout, spear, run_dir / "diagnostics.png", title,
        observation_fn=at_rest, quality=quality, chains=chains,
    )
    chains.pop("paths")  # drawn; the shares go to diagnostics.json
    result = {"value_spearman": spear["value_spearman"], **quality, **chains, "updates": stage.step}
    (run_dir / "diagnostics.json").write_text(json.dumps(result, indent=2))
    return result


def offline_config(cfg: DictConfig) -> DictConfig:
    """The offline stage's config: the run's own, with ``seed = pretrain_seed`` when that is set.

    ``pretrain_seed`` lets several online seeds share one offline stage (a
    sweep on a small machine); null (default) gives each seed its own.
    """
    if cfg.get("pretrain_seed") is None or int(cfg.pretrain_seed) == int(cfg.seed):
        return cfg
    offline = cfg.copy()
    with open_dict(offline):
        offline.seed = int(cfg.pretrain_seed)  # run_dir's ${seed} follows
    return offline


def offline_stage(cfg: DictConfig) -> tuple[OfflineStage, object]:
    """(V and pi_h of ``cfg.run_dir``, maze layout or None), the stage trained first if missing or short."""
    cfg = offline_config(cfg)
    run_dir = Path(cfg.run_dir)
    run_dir.parent.mkdir(parents=True, exist_ok=True)
    # Parallel sweep jobs share one offline stage (pretrain_seed): one trains it, the others wait for it.
    with FileLock(str(run_dir) + ".lock"):
        state = None
        if (run_dir / CHECKPOINT).exists():
            state = load_checkpoint(
                run_dir / CHECKPOINT, hint="delete it to train the offline stage again, or pass another run_dir"
            )
            check_same_offline_run(run_dir, state.get("config", {}), OmegaConf.to_container(cfg, resolve=True))
        done = int(state["step"]) if state is not None else 0
        if done < int(cfg.pretrain.updates):
            print(f"Offline stage {run_dir}: {done}/{cfg.pretrain.updates} updates, training it first.")
            train_offline_stage(cfg)
            state = None  # a new checkpoint now
    td, layout = load_dataset(cfg)
    stage = build_offline_stage(cfg, td)
    if state is None:
        stage.load(run_dir)
    else:
        stage.load_state_dict(state)
    return stage, layout
