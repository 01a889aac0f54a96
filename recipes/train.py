"""egrpo-train: EGR-PO's online stage on a benchmark, after its offline stage; and the baselines.

    egrpo-train benchmark=pointmaze_umaze algo=egrpo preset=cpu seed=0
    egrpo-train benchmark=pointmaze_medium algo=sac_her preset=cpu seed=1

``algo`` picks the method (``conf/algo/*.yaml``): ``egrpo`` and its ablations
``egrpo_no_subgoal`` / ``egrpo_no_guidance``, and the baselines ``sac``,
``sac_her``, ``sac_rnd``, ``gcsl``, ``explore`` and ``ris``. All share the env,
collector, hindsight buffer, low-level networks, budget and evaluation below;
an algo config says which prior data it uses (none, the offline stage on
observations, or the dataset's transitions with actions), what the low-level
policy is conditioned on (pi_h's subgoal or the final goal), whether the
guiding critic is on, the learner (SAC, GCSL or RIS), an RND bonus and the
hindsight settings.

For EGR-PO:

1. Offline stage: loads ``run_dir`` (egrpo-pretrain's run for the same
   benchmark, dataset, preset and seed); trains it first when it is missing
   or has fewer than ``pretrain.updates`` updates.
2. Online stage: a batched env with pi_h's subgoals (SubgoalTransform) and
   the exploration reward (ExplorationRewardTransform), a TorchRL Collector,
   hindsight replay on the subgoal task, GuidedSACLoss updates at UTD 1 after
   a random warm-up, and evaluation of the hierarchical policy on the
   benchmark's evaluation tasks every ``online.eval_every`` env steps.

Writes to ``train_dir``: ``metrics.csv`` (one row per evaluation),
``summary.json`` (final success rate, env steps, wall time, config),
``learning_curve.png``, TorchRL logger output under ``logs/``, and
``checkpoint.pt`` (learner, optimiser, replay buffer, counters, RNG states)
every ``online.checkpoint_every`` env steps. Run again with the same
arguments, it resumes from the last checkpoint: same step count, metrics
appended, buffer restored; the envs start fresh episodes (an env's MuJoCo
state is not checkpointed, so the unfinished episodes are stored as truncated).
"""

from __future__ import annotations

import csv
import json
import os
import time
import traceback
from pathlib import Path
from types import SimpleNamespace

import hydra
import torch
from filelock import FileLock
from omegaconf import DictConfig, OmegaConf, open_dict
from tensordict import TensorDictBase
from torchrl.collectors import Collector
from torchrl.envs import Compose, TransformedEnv
from tqdm.auto import tqdm

from torchrl_egrpo.baselines import GCSLLearner, PriorTransitions, RNDBonus, final_goal_policy
from torchrl_egrpo.data.hindsight import EpisodeWriter, FilledRowsStorage, HindsightReplayBuffer
from torchrl_egrpo.envs import ExplorationRewardTransform, SubgoalTransform, make_goal_env
from torchrl_egrpo.envs.goal_env import (
    BENCHMARK_FAMILIES,
    achieved_goal_dims,
    benchmark_family,
    benchmark_layout,
    default_episode_steps,
)
from torchrl_egrpo.envs.manipulation import make_manipulation_env
from torchrl_egrpo.evaluation import euclidean, evaluate_success
from torchrl_egrpo.modules.normalization import Normalizer
from torchrl_egrpo.objectives.ris import LaplaceSubgoalNet, RISConfig
from torchrl_egrpo.online import LowLevelConfig, OnlineLearner, make_low_level_networks
from torchrl_egrpo.pretrain import CHECKPOINT, OfflineStage, atomic_save

from . import pretrain as pretrain_recipe

ALGOS = ("egrpo", "egrpo_no_subgoal", "egrpo_no_guidance", "sac", "sac_her", "sac_rnd", "gcsl", "explore", "ris")
_PRIORS, _GOALS, _LEARNERS, _RND_INPUTS = (
    ("none", "observations", "transitions"),
    ("subgoal", "final"),
    ("sac", "gcsl", "ris"),
    ("next_state", "state_action"),
)
# the goal Q_g is fitted and evaluated on: the behaviour subgoal (paper Sec. 4.2), or the relabelled goal (ablation)
_GUIDE_GOALS = ("behavior", "relabelled")
METRICS = "metrics.csv"
# online settings that may change between sittings of one run (the budget grows; evaluation / checkpoint cadence)
_ONLINE_FREE = ("env_steps", "eval_every", "checkpoint_every")
# online keys added later whose null is the behaviour of runs written before them (not part of their identity)
_ONLINE_NULL_IS_OLD = ("eval_max_episode_steps",)
# Runs written before the baselines existed stored algo = {name: egrpo}: EGR-PO with these settings.
_LEGACY_EGRPO = {"prior": "observations", "goal": "subgoal", "guidance": True, "learner": "sac", "rnd_coef": 0.0,
                 "rnd_input": "next_state", "prior_ratio": 0.0}  # fmt: skip


# ------------------------------------------------------------------ stages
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
    """The pretrained V and pi_h of ``cfg.run_dir`` (trained now if missing or short)."""
    cfg = offline_config(cfg)
    run_dir = Path(cfg.run_dir)
    run_dir.parent.mkdir(parents=True, exist_ok=True)
    # Parallel sweep jobs share one offline stage (pretrain_seed): one trains it, the others wait for it.
    with FileLock(str(run_dir) + ".lock"):
        state = None
        if (run_dir / CHECKPOINT).exists():
            state = torch.load(run_dir / CHECKPOINT, map_location="cpu", weights_only=False)
            pretrain_recipe._check_same_run(run_dir, state.get("config", {}), OmegaConf.to_container(cfg, resolve=True))
        done = int(state["step"]) if state is not None else 0
        if done < int(cfg.pretrain.updates):
            print(f"Offline stage {run_dir}: {done}/{cfg.pretrain.updates} updates, training it first.")
            pretrain_recipe.run(cfg)
            state = None  # a new checkpoint now
    td, layout = pretrain_recipe.load_dataset(cfg)
    stage = pretrain_recipe.build_stage(cfg, td)
    if state is None:
        stage.load(run_dir)
    else:
        stage.load_state_dict(state)
    return stage, layout


def prior_stage(cfg: DictConfig) -> tuple[OfflineStage | None, object]:
    """(offline stage, maze layout or None): the stage only for algos that use it (``algo.prior=observations``)."""
    if cfg.algo.prior == "observations":
        return offline_stage(cfg)
    return None, _layout(cfg)


def _layout(cfg: DictConfig):
    if benchmark_family(cfg.benchmark.name) not in ("pointmaze", "antmaze"):
        return None
    return benchmark_layout(cfg.benchmark.name, _maze_map(cfg))


def _num_prior(cfg: DictConfig) -> int:
    return round(int(cfg.online.batch_size) * float(cfg.algo.prior_ratio))


def _batch_sampler(buffer, prior: PriorTransitions | None, n_prior: int, generator, guide_goal: str = "behavior"):
    """``sample()``: a replay batch, or (ExPLORe) online rows plus ``n_prior`` prior rows.

    The prior rows get goals drawn from the online rows' task goals (``desired_goal``).
    ``guide_goal="relabelled"`` (an ablation of the guiding critic's wiring) hands Q_g
    the relabelled goal in place of the behaviour subgoal.
    """
    if prior is None:
        sample = buffer.sample
    else:

        def sample() -> TensorDictBase:
            online = buffer.sample()
            tasks = online.get("desired_goal")
            mixed = prior.sample(tasks[torch.randint(tasks.shape[0], (n_prior,), generator=generator)])
            online = online.select(*mixed.keys(True, True), strict=False)
            online.set("optimistic", torch.zeros((*online.shape, 1), dtype=torch.bool))
            return torch.cat([online, mixed])

    if guide_goal == "behavior":
        return sample

    def relabelled() -> TensorDictBase:
        batch = sample()
        batch.set(buffer.behavior_goal_key, batch.get(buffer.goal_key))
        return batch

    return relabelled


def _maze_map(cfg: DictConfig):
    maze_map = cfg.benchmark.get("maze_map")
    return OmegaConf.to_container(maze_map) if maze_map is not None else None


def episode_steps(cfg: DictConfig, evaluation: bool = False) -> int:
    """Episode length: ``online.max_episode_steps`` for training, ``online.eval_max_episode_steps``
    for evaluation (null: the training one); null for both: the benchmark env's own limit."""
    steps = cfg.online.get("eval_max_episode_steps") if evaluation else None
    return int(steps or cfg.online.max_episode_steps or default_episode_steps(cfg.benchmark.name))


def make_env(
    cfg: DictConfig, stage: OfflineStage | None, num_envs: int, seed: int, guide: bool, evaluation: bool = False
) -> TransformedEnv:
    """The benchmark env with the low-level goal (pi_h's subgoals or the final goal) and, for training, r_g.

    ``evaluation``: the benchmark's fixed evaluation tasks (Fetch; the mazes train on their evaluation tasks).
    """
    if cfg.algo.goal == "subgoal":
        policy = stage.policy
        policy.num_samples = int(cfg.subgoal.num_samples)
        if evaluation:  # its own random stream: training subgoals must not depend on online.eval_every
            policy = policy.with_generator(torch.Generator().manual_seed(seed))
        transforms = [SubgoalTransform(policy, subgoal_interval=int(cfg.subgoal.interval))]
    else:
        transforms = [SubgoalTransform(final_goal_policy())]
    if guide and cfg.algo.guidance:
        transforms.append(ExplorationRewardTransform(stage.value_loss.frozen_value(), eta=float(cfg.subgoal.eta)))
    env = make_goal_env(
        cfg.benchmark.name,
        num_envs=num_envs,
        seed=seed,
        maze_map=_maze_map(cfg),
        max_episode_steps=episode_steps(cfg, evaluation),
        evaluation=evaluation,
    )
    return TransformedEnv(env, Compose(*transforms))


def _geometry_normalizers(cfg: DictConfig, layout, obs_dim: int, goal_dim: int) -> tuple[Normalizer, Normalizer]:
    """Normalisers from the benchmark alone, for methods that get no prior data.

    PointMaze: observation = (x, y, vx, vy), goal = (x, y); positions are
    scaled by the spread of the free cells' centres, velocities left as they are
    (AntMaze: the same for the torso x, y; the rest of the ant's state as it is).
    Fetch / Sawyer: fitted on 20 episodes of uniform random actions from fixed seeds
    (what the env shows without any data; the goals are the episodes' desired goals).
    """
    if layout is None:
        return _random_rollout_normalizers(cfg.benchmark.name, obs_dim, goal_dim)
    loc = torch.as_tensor(layout.centers.mean(0), dtype=torch.float32)
    scale = torch.as_tensor(layout.centers.std(0), dtype=torch.float32).clamp_min(0.5)
    obs, goal = Normalizer(obs_dim), Normalizer(goal_dim)
    for norm in (obs, goal):
        norm.loc[:2], norm.scale[:2] = loc, scale
    return obs, goal


def _random_rollout_normalizers(benchmark: str, obs_dim: int, goal_dim: int) -> tuple[Normalizer, Normalizer]:
    import numpy as np

    env = make_manipulation_env(benchmark)
    rng = np.random.default_rng(0)
    obs, goals = [], []
    for episode in range(20):
        o, _ = env.reset(seed=episode)
        for _ in range(50):
            obs.append(o["observation"])
            goals += [o["achieved_goal"], o["desired_goal"]]
            o, *_ = env.step(rng.uniform(-1.0, 1.0, size=env.action_space.shape))
    env.close()
    as_tensor = lambda x: torch.as_tensor(np.stack(x), dtype=torch.float32)  # noqa: E731
    return Normalizer(obs_dim).fit(as_tensor(obs)), Normalizer(goal_dim).fit(as_tensor(goals))


def make_learner(cfg: DictConfig, stage: OfflineStage | None, env, layout=None, prior: PriorTransitions | None = None):
    """The algo's low-level learner: :class:`OnlineLearner` (SAC, +Q_g, +RND, or RIS) or :class:`GCSLLearner`."""
    llc = LowLevelConfig(**OmegaConf.to_container(cfg.low_level, resolve=True))
    obs_dim = env.observation_spec_unbatched["observation"].shape[-1]
    goal_dim = env.observation_spec_unbatched["desired_goal"].shape[-1]
    if stage is not None:
        data = stage.data.observations, stage.data.achieved_goals
    elif prior is not None:
        data = prior.data.get("observation"), prior.data.get(("next", "achieved_goal"))
    else:
        data = None
    if data is not None:
        obs_norm, goal_norm = Normalizer(obs_dim).fit(data[0]), Normalizer(goal_dim).fit(data[1])
    else:
        obs_norm, goal_norm = _geometry_normalizers(cfg, layout, obs_dim, goal_dim)
    action_spec = env.action_spec_unbatched
    actor, qnet, guide = make_low_level_networks(
        obs_dim, goal_dim, action_spec, llc, obs_normalizer=obs_norm, goal_normalizer=goal_norm
    )
    if cfg.algo.learner == "gcsl":
        return GCSLLearner(actor, lr=llc.actor_lr)
    if cfg.algo.learner == "ris":
        ris = RISConfig(**OmegaConf.to_container(cfg.algo.ris, resolve=True))
        subgoal_net = LaplaceSubgoalNet(
            obs_dim, goal_dim, hidden=ris.hidden, depth=ris.depth, obs_normalizer=obs_norm, goal_normalizer=goal_norm
        )
        goal_dims = achieved_goal_dims(cfg.benchmark.name)
        return OnlineLearner(actor, qnet, None, llc, subgoal_net=subgoal_net, ris=ris, goal_dims=goal_dims)
    rnd = None
    if float(cfg.algo.rnd_coef) > 0:
        if cfg.algo.rnd_input == "next_state":
            keys, dims, norms = [("next", "observation")], [obs_dim], [obs_norm]
        else:
            keys, dims, norms = ["observation", "action"], [obs_dim, action_spec.shape[-1]], [obs_norm, None]
        rnd = RNDBonus(keys, dims, norms, coef=float(cfg.algo.rnd_coef))
    return OnlineLearner(actor, qnet, guide if cfg.algo.guidance else None, llc, rnd=rnd)


def load_prior(cfg: DictConfig, generator: torch.Generator) -> PriorTransitions:
    """The dataset's transitions with their actions (ExPLORe's prior data), corruptions applied."""
    td, _ = pretrain_recipe.load_dataset(offline_config(cfg), with_actions=True)  # corruptions seeded as EGR-PO's
    return PriorTransitions(td, threshold=float(cfg.benchmark.goal_threshold), generator=generator)


def make_buffer(cfg: DictConfig, generator: torch.Generator) -> HindsightReplayBuffer:
    h = cfg.hindsight
    return HindsightReplayBuffer(
        storage=FilledRowsStorage(int(cfg.online.buffer_size)),  # checkpoints hold only the filled rows
        batch_size=int(cfg.online.batch_size) - _num_prior(cfg),  # the online part of each batch
        threshold=float(cfg.benchmark.goal_threshold),
        her_ratio=float(h.her_ratio),
        offsets=str(h.offsets),
        offset_scale=float(h.offset_scale),
        zero_offset_prob=float(h.zero_offset_prob),
        generator=generator,
    )


# ------------------------------------------------------------- bookkeeping
def _check_config(cfg: DictConfig) -> None:
    if cfg.algo.name not in ALGOS:
        raise ValueError(f"unknown algo {cfg.algo.name!r}; egrpo-train knows {ALGOS}")
    a = cfg.algo
    for key, allowed in (("prior", _PRIORS), ("goal", _GOALS), ("learner", _LEARNERS), ("rnd_input", _RND_INPUTS)):
        if a[key] not in allowed:
            raise ValueError(f"algo.{key} must be one of {allowed}, got {a[key]!r}")
    if (a.goal == "subgoal" or a.guidance) and a.prior != "observations":
        raise ValueError("pi_h's subgoals and the guiding critic need the offline stage: algo.prior=observations")
    if not 0 <= float(a.prior_ratio) < 1 or (float(a.prior_ratio) > 0) != (a.prior == "transitions"):
        raise ValueError(
            f"algo.prior_ratio must be in (0, 1) with prior=transitions and 0 otherwise, got {a.prior_ratio}"
        )
    if float(a.rnd_coef) < 0 or (a.learner == "gcsl" and float(a.rnd_coef) > 0):
        raise ValueError(f"algo.rnd_coef must be >= 0 (and 0 for the gcsl learner), got {a.rnd_coef}")
    if a.learner == "gcsl" and (a.prior == "transitions" or a.guidance):
        raise ValueError("the gcsl learner fits its own actions: it takes no prior transitions and no guidance")
    if a.guidance and a.get("guide_goal") not in _GUIDE_GOALS:
        raise ValueError(f"algo.guide_goal must be one of {_GUIDE_GOALS} with guidance, got {a.get('guide_goal')!r}")
    if a.learner == "ris" and (a.guidance or float(a.rnd_coef) > 0 or "ris" not in a):
        raise ValueError("the ris learner needs algo.ris (its settings) and takes no guidance and no RND bonus")
    n_prior = _num_prior(cfg)
    if a.prior == "transitions" and not 1 <= n_prior < int(cfg.online.batch_size):
        raise ValueError(
            f"algo.prior_ratio {a.prior_ratio} leaves {n_prior} prior and "
            f"{int(cfg.online.batch_size) - n_prior} online rows per batch; both must be >= 1"
        )
    if "__" in str(cfg.get("tag", "")):
        raise ValueError(f"tag must not contain '__' (it separates the run directory's fields), got {cfg.tag!r}")
    if not 0 <= float(cfg.hindsight.her_ratio) <= 1:
        raise ValueError(f"hindsight.her_ratio must be in [0, 1], got {cfg.hindsight.her_ratio}")
    if cfg.benchmark.name not in BENCHMARK_FAMILIES:
        raise ValueError(
            f"egrpo-train has no online env for benchmark {cfg.benchmark.name!r}; it knows {sorted(BENCHMARK_FAMILIES)}"
        )
    o = cfg.online
    for key in ("env_steps", "warmup_frames"):
        if int(o[key]) < 0:
            raise ValueError(f"online.{key} must be >= 0, got {o[key]}")
    for key in ("num_envs", "frames_per_batch", "batch_size", "eval_every", "eval_episodes", "checkpoint_every"):
        if int(o[key]) < 1:
            raise ValueError(f"online.{key} must be >= 1, got {o[key]}")
    for key in ("max_episode_steps", "eval_max_episode_steps"):
        if o.get(key) is not None and int(o[key]) < 1:
            raise ValueError(f"online.{key} must be >= 1 or null (the env's own limit), got {o[key]}")
    if int(o.frames_per_batch) % int(o.num_envs):
        raise ValueError(
            f"online.frames_per_batch ({o.frames_per_batch}) must be a multiple of num_envs ({o.num_envs})"
        )
    if not float(o.utd) > 0:
        raise ValueError(f"online.utd must be > 0, got {o.utd}")
    if int(cfg.subgoal.interval) < 1:  # before the offline stage runs (SubgoalTransform checks it too)
        raise ValueError(f"subgoal_interval must be >= 1, got {cfg.subgoal.interval}")


def _algo(config: dict) -> dict:
    algo = dict(config.get("algo") or {})
    if set(algo) == {"name"} and algo["name"] == "egrpo":
        algo.update(_LEGACY_EGRPO)
    if algo.get("guidance") and "guide_goal" not in algo:
        algo["guide_goal"] = "relabelled"  # runs from before 2026-12-17 fitted Q_g on the relabelled goal
    return algo


def run_identity(config: dict) -> dict:
    """What must match for a run to be continued, or counted as finished: all that changes its results.

    Only the parts the algo uses count: a baseline without prior data does not
    depend on the dataset or the offline stage, one on the final goal not on
    pi_h's sampling. ``online.env_steps`` may grow between sittings.
    """
    algo = _algo(config)
    ident = {
        "seed": config.get("seed"),
        "algo": algo,
        "benchmark": pretrain_recipe._identity(config, "benchmark"),
        "hindsight": config.get("hindsight"),
        "low_level": config.get("low_level"),
        "online": {
            k: v
            for k, v in (config.get("online") or {}).items()
            if k not in _ONLINE_FREE and not (k in _ONLINE_NULL_IS_OLD and v is None)
        },
    }
    if algo.get("prior") != "none":
        ident["dataset"] = config.get("dataset")
    elif isinstance(ident["benchmark"], dict):  # how the benchmark's dataset is generated (e.g. AntMaze's end_on_flip)
        ident["benchmark"] = {k: v for k, v in ident["benchmark"].items() if k != "generator"}
    if algo.get("prior") == "observations":
        pretrain = config.get("pretrain") or {}
        ident["offline"] = {
            "seed": config.get("pretrain_seed") if config.get("pretrain_seed") is not None else config.get("seed"),
            "value": config.get("value"),
            "policy": config.get("policy"),
            "updates": pretrain.get("updates"),
            "batch_size": pretrain.get("batch_size"),
        }
    subgoal = config.get("subgoal") or {}
    ident["subgoal"] = {
        **(
            {"interval": subgoal.get("interval"), "num_samples": subgoal.get("num_samples")}
            if algo.get("goal") == "subgoal"
            else {}
        ),
        **({"eta": subgoal.get("eta")} if algo.get("guidance") else {}),
    }
    return ident


def _changed(stored: dict, config: dict) -> list[str]:
    old, new = run_identity(stored), run_identity(config)
    return [k for k in new if old.get(k) != new[k]]


def _complete_summary(train_dir: Path, config: dict) -> dict | None:
    """summary.json of a finished run of this same config with at least ``online.env_steps``, else None.

    What lets a sweep accumulate over several sittings: finished runs are not redone.
    """
    path = train_dir / "summary.json"
    if not path.exists():
        return None
    summary = json.loads(path.read_text())
    same = not _changed(summary.get("config", {}), config)
    return summary if same and int(summary["env_steps"]) >= int(config["online"]["env_steps"]) else None


def _read_metrics(path: Path, up_to: int) -> list[dict]:
    if not path.exists():
        return []
    with open(path) as f:
        return [row for row in csv.DictReader(f) if int(float(row["env_steps"])) <= up_to]


def _write_metrics(path: Path, rows: list[dict]) -> None:
    fields = list(dict.fromkeys(k for row in rows for k in row))
    tmp = path.with_suffix(".tmp")
    with open(tmp, "w", newline="") as f:
        writer = csv.DictWriter(f, fieldnames=fields)
        writer.writeheader()
        writer.writerows(rows)
    os.replace(tmp, path)


def plot_learning_curve(rows: list[dict], path: Path, title: str) -> Path:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(5, 3.2))
    ax.plot([int(float(r["env_steps"])) for r in rows], [float(r["success_rate"]) for r in rows], marker="o")
    ax.set(xlabel="env steps", ylabel="success rate", ylim=(-0.03, 1.03), title=title)
    ax.grid(alpha=0.3)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path


class _Means:
    """Running means of the loss diagnostics between two evaluations."""

    def __init__(self):
        self.sums, self.n = {}, 0

    def add(self, metrics: dict) -> None:
        for k, v in metrics.items():
            self.sums[k] = self.sums.get(k, 0.0) + v
        self.n += 1

    def pop(self) -> dict:
        out = {f"train/{k}": v / self.n for k, v in self.sums.items()} if self.n else {}
        self.sums, self.n = {}, 0
        return out


# --------------------------------------------------------------------- run
def run(cfg: DictConfig) -> dict:
    _check_config(cfg)
    train_dir = Path(cfg.train_dir)
    train_dir.mkdir(parents=True, exist_ok=True)
    config = OmegaConf.to_container(cfg, resolve=True)
    seed = int(cfg.seed)

    done = _complete_summary(train_dir, config)
    if done is not None:
        print(
            f"{train_dir} is complete ({done['env_steps']} env steps, final success {done['final_success_rate']:.2f}): skipped."
        )
        return done
    stage, layout = prior_stage(cfg)
    torch.manual_seed(seed)
    env = make_env(cfg, stage, int(cfg.online.num_envs), seed, guide=True)
    eval_env = make_env(cfg, stage, int(cfg.online.eval_episodes), seed + 10_000, guide=False, evaluation=True)
    max_steps = episode_steps(cfg, evaluation=True)
    prior_gen = torch.Generator().manual_seed(seed + 5)
    prior = load_prior(cfg, prior_gen) if cfg.algo.prior == "transitions" else None
    learner = make_learner(cfg, stage, env, layout, prior)
    buffer_gen = torch.Generator().manual_seed(seed + 3)
    buffer = make_buffer(cfg, buffer_gen)
    writer = EpisodeWriter(buffer)
    rngs = {"buffer": buffer_gen, "prior": prior_gen}
    if stage is not None:
        rngs["policy"] = stage.policy.generator
    if stage is not None and cfg.algo.goal == "subgoal":
        rngs["eval_policy"] = eval_env.transform[0].policy.generator
    sample = _batch_sampler(
        buffer, prior, _num_prior(cfg), prior_gen, cfg.algo.guide_goal if cfg.algo.guidance else "behavior"
    )

    env_steps, t_spent, rows = 0, 0.0, []
    ckpt_path = train_dir / CHECKPOINT
    if cfg.resume and ckpt_path.exists():
        state = torch.load(ckpt_path, map_location="cpu", weights_only=False)
        changed = _changed(state.get("config", {}), config)
        if changed:
            raise ValueError(
                f"{train_dir} holds a run with a different {', '.join(changed)}; "
                "pass another train_dir=... or resume=false to start over there"
            )
        learner.load_state_dict(state["learner"])
        buffer.load_state_dict(state["buffer"])
        writer.load_state_dict(state["writer"])
        writer.flush()  # the envs restart: unfinished episodes end here (truncated)
        torch.set_rng_state(state["rng"]["torch"])
        for name, gen in rngs.items():
            if name in state["rng"]:  # runs from before the baselines have no "prior" stream
                gen.set_state(state["rng"][name])
        env_steps, t_spent = int(state["env_steps"]), float(state["wall_time"])
        rows = _read_metrics(train_dir / METRICS, env_steps)
        print(f"Resuming {train_dir} at {env_steps} env steps ({len(buffer)} transitions in the buffer).")
    # absolute directories, so load_run works from any working directory (e.g. a notebook's)
    saved = {
        **config,
        "run_dir": str(Path(offline_config(cfg).run_dir).resolve()),
        "train_dir": str(train_dir.resolve()),
    }
    (train_dir / "config.yaml").write_text(OmegaConf.to_yaml(OmegaConf.create(saved)))
    logger = pretrain_recipe._logger(cfg.logger, train_dir)

    total = int(cfg.online.env_steps)
    fpb = int(cfg.online.frames_per_batch)
    warmup = int(cfg.online.warmup_frames)
    eval_every, ckpt_every = int(cfg.online.eval_every), int(cfg.online.checkpoint_every)
    updates_per_batch = max(1, round(fpb * float(cfg.online.utd)))
    subgoal_tf = env.transform[0]
    # progress towards the goal in the maze's own (shortest-path) distance, Euclidean without a maze
    distance = layout.geodesic_distance if layout is not None else euclidean
    means = _Means()
    train_episodes = {"n": 0, "success": 0}

    def evaluate() -> dict:
        t0 = time.perf_counter()
        m, _ = evaluate_success(eval_env, learner.actor, max_steps, distance=distance)
        row = {
            "env_steps": env_steps,
            "updates": learner.updates,
            "success_rate": m["success_rate"],
            "progress": m["progress"],
            "eval_episode_steps": m["episode_steps"],
            "train_success_rate": train_episodes["success"] / max(train_episodes["n"], 1),
            "guide_coef": learner.guide_coef,
            "wall_time": t_spent + time.perf_counter() - t_start,
            "eval_seconds": time.perf_counter() - t0,
            **means.pop(),
        }
        train_episodes.update(n=0, success=0)
        for key, value in row.items():
            if key != "env_steps":
                logger.log_scalar(key if "/" in key else f"eval/{key}", value, step=env_steps)
        return row

    def checkpoint() -> None:
        atomic_save(
            {
                "learner": learner.state_dict(),
                "buffer": buffer.state_dict(),
                "writer": writer.state_dict(),
                "env_steps": env_steps,
                "wall_time": t_spent + time.perf_counter() - t_start,
                "rng": {"torch": torch.get_rng_state(), **{name: gen.get_state() for name, gen in rngs.items()}},
                "config": config,
            },
            ckpt_path,
        )
        _write_metrics(train_dir / METRICS, rows)

    t_start = time.perf_counter()
    if not rows:
        rows.append(evaluate())  # the hierarchical policy before any online step
    remaining = total - env_steps
    if remaining > 0:
        collector = Collector(
            env,
            learner.actor,
            frames_per_batch=fpb,
            total_frames=-(-remaining // fpb) * fpb,
            init_random_frames=max(0, warmup - env_steps),
            auto_register_policy_transforms=False,
        )
        subgoal_tf.query_seconds = 0.0
        t_loop = time.perf_counter()
        with tqdm(total=total, initial=env_steps, desc="train", unit="step", disable=not cfg.progress) as bar:
            for data in collector:
                data = data.exclude("collector")
                _count_episodes(data, train_episodes)
                writer.extend(data)
                env_steps += data.numel()
                bar.update(data.numel())
                if env_steps > warmup and len(buffer) >= int(cfg.online.batch_size):
                    for _ in range(updates_per_batch):
                        means.add(learner.update(sample()))
                if env_steps // eval_every > (env_steps - data.numel()) // eval_every or env_steps >= total:
                    rows.append(evaluate())
                    rows[-1]["subgoal_time_share"] = subgoal_tf.query_seconds / max(time.perf_counter() - t_loop, 1e-9)
                    bar.set_postfix(success=f"{rows[-1]['success_rate']:.2f}")
                    _write_metrics(train_dir / METRICS, rows)
                if env_steps // ckpt_every > (env_steps - data.numel()) // ckpt_every or env_steps >= total:
                    checkpoint()
                if env_steps >= total:
                    break
        collector.shutdown()
    else:
        checkpoint()
    wall = t_spent + time.perf_counter() - t_start
    final = rows[-1]
    summary = {
        "benchmark": cfg.benchmark.name,
        "algo": cfg.algo.name,
        "seed": seed,
        "final_success_rate": float(final["success_rate"]),
        "best_success_rate": max(float(r["success_rate"]) for r in rows),
        "final_progress": float(final.get("progress", float("nan"))),
        "env_steps": env_steps,
        "steps_to_0.9": next((int(float(r["env_steps"])) for r in rows if float(r["success_rate"]) >= 0.9), None),
        "updates": learner.updates,
        "wall_time_s": wall,
        "pretrain_dir": str(offline_config(cfg).run_dir) if stage is not None else None,
        "config": config,
    }
    (train_dir / "summary.json").write_text(json.dumps(summary, indent=2))
    plot_learning_curve(rows, train_dir / "learning_curve.png", f"{cfg.benchmark.name} {cfg.algo.name} seed {seed}")
    print(
        f"{cfg.benchmark.name} {cfg.algo.name}: final success rate {summary['final_success_rate']:.2f} "
        f"after {env_steps} env steps ({wall / 60:.1f} min); curve: {train_dir / 'learning_curve.png'}"
    )
    env.close(raise_if_closed=False)
    eval_env.close(raise_if_closed=False)
    return summary


def load_run(train_dir: str | Path) -> SimpleNamespace:
    """A finished (or checkpointed) egrpo-train run, for notebooks and analysis.

    Returns a namespace with ``cfg`` (the resolved config), ``stage`` (V and
    pi_h), ``layout``, ``learner`` (pi_l and the critics, trained weights),
    ``metrics`` (the rows of metrics.csv) and ``summary`` (summary.json, when
    the run finished), plus ``make_env(num_envs)`` and ``max_episode_steps`` for rollouts.
    """
    train_dir = Path(train_dir)
    if not (train_dir / "config.yaml").exists():
        raise FileNotFoundError(f"{train_dir} is not an egrpo-train run directory (no config.yaml)")
    cfg = OmegaConf.load(train_dir / "config.yaml")
    cfg.algo = _algo(OmegaConf.to_container(cfg, resolve=True))  # a run from before the baselines: EGR-PO
    stage, layout = prior_stage(cfg)
    spec_env = make_goal_env(cfg.benchmark.name, maze_map=_maze_map(cfg))  # for the specs
    learner = make_learner(cfg, stage, spec_env, layout)  # normalisers come with the checkpoint
    spec_env.close()
    state = torch.load(train_dir / CHECKPOINT, map_location="cpu", weights_only=False)
    learner.load_state_dict(state["learner"])
    summary_path = train_dir / "summary.json"
    return SimpleNamespace(
        cfg=cfg,
        stage=stage,
        layout=layout,
        learner=learner,
        metrics=_read_metrics(train_dir / METRICS, int(state["env_steps"])),
        summary=json.loads(summary_path.read_text()) if summary_path.exists() else None,
        make_env=lambda num_envs=1, seed=0: make_env(cfg, stage, num_envs, seed, guide=False, evaluation=True),
        max_episode_steps=episode_steps(cfg, evaluation=True),
    )


def _count_episodes(data: TensorDictBase, counter: dict) -> None:
    done = data.get(("next", "done")).squeeze(-1)
    counter["n"] += int(done.sum())
    counter["success"] += int((done & data.get(("next", "success")).squeeze(-1)).sum())


@hydra.main(version_base="1.3", config_path="conf", config_name="train")
def main(cfg: DictConfig) -> None:
    try:
        run(cfg)
    except Exception:
        # Hydra's multirun reports a job's exception only after the whole sweep: print it now
        traceback.print_exc()
        raise


if __name__ == "__main__":
    main()
