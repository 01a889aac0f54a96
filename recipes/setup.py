"""The online stage's factories (``egrpo-train``): env, learner, replay buffer, prior data, the config checks,
and :func:`load_run`, which builds a written run again from its directory (for notebooks and analysis).

Each factory takes the config sections it reads (``make_buffer(cfg.online,
cfg.hindsight, ...)``), as TorchRL's sota recipes do. An algo config
(``conf/algo/*.yaml``) says which prior data the algo uses (``algo.prior``:
none, the offline stage on observations, or the dataset's transitions with
actions), what pi_l is conditioned on (``algo.goal``: pi_h's subgoal or the
final goal), whether the guiding critic is on (``algo.guidance``), the learner
(SAC, GCSL or RIS) and an RND bonus.
"""

from __future__ import annotations

import copy
import json
import time
from collections.abc import Callable
from functools import partial
from pathlib import Path
from types import SimpleNamespace

import numpy as np
import torch
from omegaconf import DictConfig, OmegaConf
from tensordict import TensorDict, TensorDictBase
from torchrl.envs import Compose, TransformedEnv

from torchrl_egrpo.data.hindsight import (
    EpisodeWriter,
    FilledRowsStorage,
    HindsightReplayBuffer,
    StepHindsightReplayBuffer,
    StepWriter,
)
from torchrl_egrpo.data.prior import PriorTransitions
from torchrl_egrpo.envs import (
    ExplorationRewardTransform,
    SubgoalTransform,
    final_goal_policy,
    find_subgoal_transform,
    make_goal_env,
)
from torchrl_egrpo.envs.goal_env import BENCHMARK_FAMILIES, achieved_goal_dims, default_episode_steps
from torchrl_egrpo.envs.manipulation import make_manipulation_env
from torchrl_egrpo.evaluation import evaluate_success
from torchrl_egrpo.evaluation.worker import EvaluationWorker
from torchrl_egrpo.learners.gcsl import GCSLLearner
from torchrl_egrpo.learners.loop import COLLECTORS
from torchrl_egrpo.learners.offline import OfflineStage
from torchrl_egrpo.learners.online import OFFLINE_RL_LOSSES, make_offline_rl_learner, make_online_learner
from torchrl_egrpo.modules.low_level import LowLevelConfig, make_low_level_networks, make_state_value_network
from torchrl_egrpo.modules.normalization import Normalizer
from torchrl_egrpo.objectives.pex import CHOICE_KEY as PEX_CHOICE
from torchrl_egrpo.objectives.ris import LaplaceSubgoalNet, RISConfig
from torchrl_egrpo.objectives.rnd import RNDBonus
from torchrl_egrpo.objectives.spot import ActionVAE, make_deterministic_actor
from torchrl_egrpo.runs.checkpoint import CHECKPOINT
from torchrl_egrpo.runs.device import resolve_device
from torchrl_egrpo.runs.identity import algo_config
from torchrl_egrpo.runs.metrics import METRICS, read_metrics

from .offline_rl import check_offline_rl
from .stages import load_dataset, maze_layout, maze_map, offline_config, offline_stage

ALGOS = ("egrpo", "egrpo_no_subgoal", "egrpo_no_guidance", "sac", "sac_her", "sac_rnd", "gcsl", "explore", "ris",
         "iql", "bc", "awac", "cql", "cal_ql", "pex", "spot")  # fmt: skip
PRIORS, GOALS, LEARNERS, RND_INPUTS = (
    ("none", "observations", "transitions", "actions"),
    ("subgoal", "final"),
    ("sac", "gcsl", "ris", *OFFLINE_RL_LOSSES),
    ("next_state", "state_action"),
)
# the goal Q_g is fitted and evaluated on: the behaviour subgoal (paper Sec. 4.2), or the relabelled goal (ablation)
GUIDE_GOALS = ("behavior", "relabelled")


# ----------------------------------------------------------------- checks
def check_algo(a: DictConfig, online: DictConfig) -> None:
    if a.name not in ALGOS:
        raise ValueError(f"unknown algo {a.name!r}; egrpo-train knows {ALGOS}")
    for key, allowed in (("prior", PRIORS), ("goal", GOALS), ("learner", LEARNERS), ("rnd_input", RND_INPUTS)):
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
    if a.guidance and a.get("guide_goal") not in GUIDE_GOALS:
        raise ValueError(f"algo.guide_goal must be one of {GUIDE_GOALS} with guidance, got {a.get('guide_goal')!r}")
    if (a.prior == "actions") != (a.learner in OFFLINE_RL_LOSSES):
        raise ValueError(
            f"the offline-to-online learners {sorted(OFFLINE_RL_LOSSES)} and only they take algo.prior=actions "
            f"(their offline phase on the dataset's actions); got prior {a.prior!r} with learner {a.learner!r}"
        )
    if a.prior == "actions" and (a.guidance or float(a.rnd_coef) > 0 or a.goal != "final"):
        raise ValueError("the offline-to-online baselines act on the final goal, with no guidance and no RND bonus")
    if a.learner == "ris" and (a.guidance or float(a.rnd_coef) > 0 or "ris" not in a):
        raise ValueError("the ris learner needs algo.ris (its settings) and takes no guidance and no RND bonus")
    n_prior = num_prior(online, a)
    if a.prior == "transitions" and not 1 <= n_prior < int(online.batch_size):
        raise ValueError(
            f"algo.prior_ratio {a.prior_ratio} leaves {n_prior} prior and "
            f"{int(online.batch_size) - n_prior} online rows per batch; both must be >= 1"
        )


def check_online(o: DictConfig) -> None:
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
    if o.get("collector", "sync") not in COLLECTORS:
        raise ValueError(f"online.collector must be one of {', '.join(COLLECTORS)}, got {o.collector!r}")
    workers = int(o.get("collector_workers", 1))
    if workers < 1:
        raise ValueError(f"online.collector_workers must be >= 1, got {o.collector_workers}")
    if workers > 1 and o.collector != "multisync":
        # async: the workers' batches arrive interleaved, and the buffer's per-env streams (or the
        # episode writer's per-env episodes) cannot tell worker 0's env i from worker 1's
        raise ValueError(f"online.collector_workers > 1 needs online.collector=multisync, got {o.collector!r}")
    if int(o.frames_per_batch) % (workers * int(o.num_envs)):
        raise ValueError(
            f"online.frames_per_batch ({o.frames_per_batch}) must be a multiple of collector_workers x num_envs "
            f"({workers} x {o.num_envs}): each worker collects an equal share"
        )
    if o.get("evaluation", "inline") not in ("inline", "worker"):
        raise ValueError(f"online.evaluation must be inline or worker, got {o.evaluation!r}")
    if o.get("write") not in (None, "steps", "episodes"):
        raise ValueError(f"online.write must be steps or episodes, got {o.write!r}")
    if o.get("write") == "steps" and int(o.buffer_size) < int(o.frames_per_batch):
        raise ValueError(f"online.buffer_size ({o.buffer_size}) must hold at least one batch ({o.frames_per_batch})")


def check_config(cfg: DictConfig) -> None:
    """egrpo-train's config, checked before anything is built or trained."""
    check_algo(cfg.algo, cfg.online)
    if "__" in str(cfg.get("tag", "")):
        raise ValueError(f"tag must not contain '__' (it separates the run directory's fields), got {cfg.tag!r}")
    if not 0 <= float(cfg.hindsight.her_ratio) <= 1:
        raise ValueError(f"hindsight.her_ratio must be in [0, 1], got {cfg.hindsight.her_ratio}")
    if cfg.benchmark.name not in BENCHMARK_FAMILIES:
        raise ValueError(
            f"egrpo-train has no online env for benchmark {cfg.benchmark.name!r}; it knows {sorted(BENCHMARK_FAMILIES)}"
        )
    check_online(cfg.online)
    if cfg.algo.prior == "actions":
        check_offline_rl(cfg)
    resolve_device(cfg.get("device", "cpu"))  # cpu, cuda(:N) or auto, and one torch can use
    if int(cfg.subgoal.interval) < 1:  # before the offline stage runs (SubgoalTransform checks it too)
        raise ValueError(f"subgoal_interval must be >= 1, got {cfg.subgoal.interval}")


# ----------------------------------------------------------- prior stages
def stage_if_used(cfg: DictConfig) -> tuple[OfflineStage | None, object]:
    """(offline stage, maze layout or None): the stage only for algos that use it (``algo.prior=observations``)."""
    if cfg.algo.prior == "observations":
        return offline_stage(cfg)
    return None, maze_layout(cfg.benchmark)


def num_prior(online: DictConfig, algo: DictConfig) -> int:
    """Prior rows per batch (ExPLORe's share of the batch; 0 for the others)."""
    return round(int(online.batch_size) * float(algo.prior_ratio))


def load_prior(cfg: DictConfig, generator: torch.Generator) -> PriorTransitions:
    """The dataset's transitions with their actions (ExPLORe's prior data), corruptions applied."""
    td, _ = load_dataset(offline_config(cfg), with_actions=True)  # corruptions seeded as EGR-PO's
    return PriorTransitions(td, threshold=float(cfg.benchmark.goal_threshold), generator=generator)


# -------------------------------------------------------------------- env
def episode_steps(online: DictConfig, benchmark: str, evaluation: bool = False) -> int:
    """Episode length: ``online.max_episode_steps`` for training, ``online.eval_max_episode_steps``
    for evaluation (null: the training one); null for both: the benchmark env's own limit."""
    steps = online.get("eval_max_episode_steps") if evaluation else None
    return int(steps or online.max_episode_steps or default_episode_steps(benchmark))


def make_env(
    benchmark: DictConfig,
    algo: DictConfig,
    subgoal: DictConfig,
    stage: OfflineStage | None,
    *,
    num_envs: int,
    seed: int,
    max_episode_steps: int,
    exploration_reward: bool,
    evaluation: bool = False,
) -> TransformedEnv:
    """The benchmark env with the low-level goal (pi_h's subgoals or the final goal) and, with
    ``exploration_reward`` (training) and the guiding critic on, r_g.

    ``evaluation``: the benchmark's fixed evaluation tasks (Fetch; the mazes train on their evaluation tasks).
    """
    if algo.goal == "subgoal":
        policy = stage.policy
        if evaluation:  # its own random stream: training subgoals must not depend on online.eval_every
            policy = policy.with_generator(torch.Generator().manual_seed(seed))
        transforms = [SubgoalTransform(policy, subgoal_interval=int(subgoal.interval))]
    else:
        transforms = [SubgoalTransform(final_goal_policy())]
    if exploration_reward and algo.guidance:
        transforms.append(ExplorationRewardTransform(stage.value_loss.frozen_value(), eta=float(subgoal.eta)))
    env = make_goal_env(
        benchmark.name,
        num_envs=num_envs,
        seed=seed,
        maze_map=maze_map(benchmark),
        max_episode_steps=max_episode_steps,
        evaluation=evaluation,
    )
    return TransformedEnv(env, Compose(*transforms))


class Evaluation:
    """egrpo-train's evaluation, in process (``env``) or beside training (``worker``); ``run(env, policy)`` is
    one evaluation (:func:`evaluate_tasks`)."""

    def __init__(self, env: TransformedEnv | None, worker: EvaluationWorker | None, run: Callable):
        self.env, self.worker, self.run = env, worker, run

    def start(self, actor, weights: TensorDictBase | None = None) -> tuple[dict, float] | None:
        """Evaluate ``actor`` with ``weights`` (None: its own): ``(metrics, seconds)`` in process, None when
        sent to the worker."""
        if self.worker is not None:
            self.worker.submit(weights if weights is not None else TensorDict.from_module(actor).data)
            return None
        if weights is not None:  # other weights than the actor's own (a resumed run's pending evaluation)
            actor = copy.deepcopy(actor)
            TensorDict.from_module(actor).data.update_(weights)
        t0 = time.perf_counter()
        return self.run(self.env, actor), time.perf_counter() - t0

    def finished(self, wait: bool = False) -> list[tuple[dict, float]]:
        """The worker's evaluations finished since the last call (all of them with ``wait``), in order."""
        if self.worker is None:
            return []
        return [(metrics, seconds) for _, metrics, seconds in (self.worker.wait() if wait else self.worker.poll())]

    def close(self) -> None:
        if self.worker is not None:
            self.worker.close()
        if self.env is not None:
            self.env.close(raise_if_closed=False)


def evaluate_tasks(env, policy, *, max_steps: int, distance, seed: int) -> dict:
    """One episode per evaluation task (:func:`~torchrl_egrpo.evaluation.evaluate_success`), from ``seed`` every time.

    The env (with each copy's task cycle, :class:`~torchrl_egrpo.envs.goal_env.MazeTaskWrapper`)
    and pi_h's sampler restart from ``seed`` at each evaluation, so every evaluation runs the
    same tasks with the same subgoal noise: a curve moves only
    when the policy does, and an evaluation is a function of the weights alone,
    wherever it runs (in process or in an :class:`~torchrl_egrpo.evaluation.worker.EvaluationWorker`).
    """
    env.set_seed(seed)
    generator = getattr(find_subgoal_transform(env).policy, "generator", None)
    if generator is not None:
        generator.manual_seed(seed)
    # PEX: the share of the evaluation's steps whose action its online policy gave (the argmax's pick)
    metrics, _ = evaluate_success(env, policy, max_steps, distance=distance, step_means=(PEX_CHOICE,))
    return metrics


def make_evaluation(cfg: DictConfig, stage: OfflineStage | None, *, seed: int, distance, actor,
                    inline: bool = False) -> Evaluation:  # fmt: skip
    """The evaluation env (``online.evaluation=inline``, or ``inline``) or a worker process holding it and a copy
    of ``actor`` (``online.evaluation=worker``), on ``online.eval_episodes`` copies of the benchmark's evaluation
    tasks."""
    max_steps = episode_steps(cfg.online, cfg.benchmark.name, evaluation=True)
    make_eval_env = partial(
        make_env, cfg.benchmark, cfg.algo, cfg.subgoal, stage, num_envs=int(cfg.online.eval_episodes), seed=seed,
        max_episode_steps=max_steps, exploration_reward=False, evaluation=True,
    )  # fmt: skip
    run = partial(evaluate_tasks, max_steps=max_steps, distance=distance, seed=seed)
    if cfg.online.get("evaluation", "inline") == "worker" and not inline:
        return Evaluation(None, EvaluationWorker(make_eval_env, actor, run), run)
    return Evaluation(make_eval_env(), None, run)


# ---------------------------------------------------------------- learner
def geometry_normalizers(benchmark: str, layout, obs_dim: int, goal_dim: int) -> tuple[Normalizer, Normalizer]:
    """Normalisers from the benchmark alone, for methods that get no prior data.

    PointMaze: observation = (x, y, vx, vy), goal = (x, y); positions are
    scaled by the spread of the free cells' centres, velocities left as they are
    (AntMaze: the same for the torso x, y; the rest of the ant's state as it is).
    Fetch / Sawyer: fitted on 20 episodes of uniform random actions from fixed seeds
    (what the env shows without any data; the goals are the episodes' desired goals).
    """
    if layout is None:
        return random_rollout_normalizers(benchmark, obs_dim, goal_dim)
    loc = torch.as_tensor(layout.centers.mean(0), dtype=torch.float32)
    scale = torch.as_tensor(layout.centers.std(0), dtype=torch.float32).clamp_min(0.5)
    obs, goal = Normalizer(obs_dim), Normalizer(goal_dim)
    for norm in (obs, goal):
        norm.loc[:2], norm.scale[:2] = loc, scale
    return obs, goal


def random_rollout_normalizers(benchmark: str, obs_dim: int, goal_dim: int) -> tuple[Normalizer, Normalizer]:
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


def make_learner(
    algo: DictConfig,
    low_level: DictConfig,
    benchmark: DictConfig,
    stage: OfflineStage | None,
    env,
    layout=None,
    prior: PriorTransitions | None = None,
    device: torch.device | str = "cpu",
    offline=None,
):
    """The algo's low-level learner on ``device``: an :class:`~torchrl_egrpo.learners.online.OnlineLearner`
    (SAC, + Q_g, + RND, RIS, or an offline-to-online baseline's loss) or a :class:`GCSLLearner`; normalisers
    fitted on the prior data it gets (``offline``: the baselines' transition data, a GoalConditionedDataset)."""
    config = LowLevelConfig(**OmegaConf.to_container(low_level, resolve=True))
    obs_dim = env.observation_spec_unbatched["observation"].shape[-1]
    goal_dim = env.observation_spec_unbatched["desired_goal"].shape[-1]
    if stage is not None:
        data = stage.data.observations, stage.data.achieved_goals
    elif prior is not None:
        data = prior.data.get("observation"), prior.data.get(("next", "achieved_goal"))
    elif offline is not None:
        data = offline.observations, offline.achieved_goals
    else:
        data = None
    if data is not None:
        obs_norm, goal_norm = Normalizer(obs_dim).fit(data[0]), Normalizer(goal_dim).fit(data[1])
    else:
        obs_norm, goal_norm = geometry_normalizers(benchmark.name, layout, obs_dim, goal_dim)
    device = torch.device(device)
    action_spec = env.action_spec_unbatched.to(device)  # the actor's action bounds on its own device
    actor, qnet, guide = make_low_level_networks(
        obs_dim, goal_dim, action_spec, config, obs_normalizer=obs_norm, goal_normalizer=goal_norm, device=device
    )
    if algo.learner == "gcsl":
        return GCSLLearner(actor, lr=config.actor_lr)
    if algo.learner in OFFLINE_RL_LOSSES:
        value = None
        if algo.learner in ("iql", "pex"):
            value = make_state_value_network(obs_dim, goal_dim, config, obs_normalizer=obs_norm,
                                             goal_normalizer=goal_norm, device=device)  # fmt: skip
        settings = OmegaConf.to_container(algo.get("settings") or {}, resolve=True)
        vae = None
        if algo.learner == "spot":  # TD3's deterministic actor, and the density model of the data's actions
            norms = (obs_norm, goal_norm)
            actor = make_deterministic_actor(obs_dim, goal_dim, action_spec, hidden=config.hidden, depth=config.depth,
                                             act=config.act, normalizers=norms).to(device)  # fmt: skip
            vae = ActionVAE(obs_dim, goal_dim, action_spec.shape[-1], hidden=int(settings.pop("vae_hidden", 750)),
                            normalizers=norms, beta=float(settings.pop("vae_beta", 0.5))).to(device)  # fmt: skip
        return make_offline_rl_learner(algo.learner, actor, qnet, config, settings, value=value, vae=vae,
                                       action_spec=action_spec)  # fmt: skip
    if algo.learner == "ris":
        ris = RISConfig(**OmegaConf.to_container(algo.ris, resolve=True))
        subgoal_net = LaplaceSubgoalNet(
            obs_dim, goal_dim, hidden=ris.hidden, depth=ris.depth, obs_normalizer=obs_norm, goal_normalizer=goal_norm
        ).to(device)
        return make_online_learner(
            actor, qnet, None, config, subgoal_net=subgoal_net, ris=ris, goal_dims=achieved_goal_dims(benchmark.name)
        )
    rnd = None
    if float(algo.rnd_coef) > 0:
        if algo.rnd_input == "next_state":
            keys, dims, norms = [("next", "observation")], [obs_dim], [obs_norm]
        else:
            keys, dims, norms = ["observation", "action"], [obs_dim, action_spec.shape[-1]], [obs_norm, None]
        rnd = RNDBonus(keys, dims, norms, coef=float(algo.rnd_coef)).to(device)
    return make_online_learner(actor, qnet, guide if algo.guidance else None, config, rnd=rnd)


# ----------------------------------------------------------------- buffer
def make_buffer(
    online: DictConfig, hindsight: DictConfig, *, threshold: float, num_prior: int | None, generator: torch.Generator,
    offset_key: str | None = None,
) -> HindsightReplayBuffer:  # fmt: skip
    """The hindsight replay buffer; its batches are the online part of each update batch.

    ``online.write``: ``steps`` (every collected batch is sampled from at once,
    :class:`StepHindsightReplayBuffer`; its size rounded down to whole batches) or
    ``episodes`` (null, the runs before it: a step waits for its episode's end,
    :class:`EpisodeWriter`). ``num_prior=None``: the sampler asks for each batch's size itself (the
    offline-to-online baselines' share of dataset rows varies). ``offset_key``: where batches get each row's
    hindsight offset (Cal-QL's return bound).
    """
    size, common = int(online.buffer_size), {}
    if online.get("write") == "steps":
        # a multi-sync collector's batch stacks its workers' envs: num_envs per worker
        workers = int(online.get("collector_workers", 1)) if online.get("collector") == "multisync" else 1
        frames, num_envs = int(online.frames_per_batch), int(online.num_envs) * workers
        size = size // frames * frames
        common = dict(num_envs=num_envs, steps=frames // num_envs)
    cls = StepHindsightReplayBuffer if common else HindsightReplayBuffer
    return cls(
        **common,
        storage=FilledRowsStorage(size),  # checkpoints hold only the filled rows
        batch_size=None if num_prior is None else int(online.batch_size) - num_prior,
        threshold=float(threshold),
        her_ratio=float(hindsight.her_ratio),
        offsets=str(hindsight.offsets),
        offset_scale=float(hindsight.offset_scale),
        zero_offset_prob=float(hindsight.zero_offset_prob),
        generator=generator,
        offset_key=offset_key,
    )


def batch_sampler(buffer, prior: PriorTransitions | None, n_prior: int, generator, guide_goal: str = "behavior"):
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


def make_writer(buffer: HindsightReplayBuffer):
    """How collected batches reach ``buffer``: as they come, or one whole episode at a time (see :func:`make_buffer`)."""
    return StepWriter(buffer) if isinstance(buffer, StepHindsightReplayBuffer) else EpisodeWriter(buffer)


# -------------------------------------------------------------- a run, again
def load_run(train_dir: str | Path, device: str = "cpu") -> SimpleNamespace:
    """A finished (or checkpointed) egrpo-train run, for notebooks and analysis.

    Returns a namespace with ``cfg`` (the resolved config), ``stage`` (V and
    pi_h), ``layout``, ``learner`` (pi_l and the critics, trained weights),
    ``metrics`` (the rows of metrics.csv) and ``summary`` (summary.json, when
    the run finished), plus ``make_env(num_envs)`` and ``max_episode_steps`` for rollouts; the networks on
    ``device`` (the CPU by default, wherever the run trained). Runs written before ``subgoal.num_samples``
    existed (M under ``policy``) load as they ran.
    """
    train_dir = Path(train_dir)
    if not (train_dir / "config.yaml").exists():
        raise FileNotFoundError(f"{train_dir} is not an egrpo-train run directory (no config.yaml)")
    cfg = OmegaConf.load(train_dir / "config.yaml")
    cfg.algo = algo_config(OmegaConf.to_container(cfg, resolve=True))  # a run from before the baselines: EGR-PO
    cfg.device = str(resolve_device(device))
    stage, layout = stage_if_used(cfg)
    spec_env = make_goal_env(cfg.benchmark.name, maze_map=maze_map(cfg.benchmark))  # for the specs
    learner = make_learner(  # its normalisers are then the checkpoint's
        cfg.algo, cfg.low_level, cfg.benchmark, stage, spec_env, layout, device=torch.device(cfg.device)
    )
    spec_env.close()
    state = torch.load(train_dir / CHECKPOINT, map_location="cpu", weights_only=False)
    learner.load_state_dict(state["learner"])
    summary_path = train_dir / "summary.json"
    eval_steps = episode_steps(cfg.online, cfg.benchmark.name, evaluation=True)

    def make_eval_env(num_envs: int = 1, seed: int = 0):
        return make_env(cfg.benchmark, cfg.algo, cfg.subgoal, stage, num_envs=num_envs, seed=seed,
                        max_episode_steps=eval_steps, exploration_reward=False, evaluation=True)  # fmt: skip

    return SimpleNamespace(
        cfg=cfg,
        stage=stage,
        layout=layout,
        learner=learner,
        metrics=read_metrics(train_dir / METRICS, int(state["env_steps"])),
        summary=json.loads(summary_path.read_text()) if summary_path.exists() else None,
        make_env=make_eval_env,
        max_episode_steps=eval_steps,
    )
