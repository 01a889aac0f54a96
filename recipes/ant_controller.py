"""egrpo-ant-controller: train the ant goal-reaching controller (SAC on :class:`AntTargetEnv`).

    egrpo-ant-controller seed=0
    egrpo-ant-controller seed=0 env_steps=600000          # extend a finished run
    egrpo-ant-controller seed=0 export=torchrl_egrpo/assets/ant_controller.pt
    egrpo-ant-controller seed=0 init_from=<learner.pt> env_steps=400000   # continue on a fresh machine

The learner is the online stage's SAC (:class:`~torchrl_egrpo.learners.online.OnlineLearner`
without a guide: torchrl's SACLoss with our lean paths) on the networks of
:func:`~torchrl_egrpo.modules.low_level.make_low_level_networks`, with the target offset as the
goal input. Every ``eval_every`` env steps: :func:`~torchrl_egrpo.data.controllers.evaluate_controller`
(10 targets 5-10 m away, fixed seeds), a row of ``metrics.csv``, ``controller.pt`` and a
checkpoint (learner, replay buffer, RNG), so a killed run resumes where its last
checkpoint was and loses no row already written. ``learner.pt`` is the same without
the replay buffer (a few MB): ``init_from`` continues a run from it on another machine,
refilling the buffer with ``warmup_frames`` of the loaded policy's data first. A run resumed
with another ``env.healthy_reward`` or ``env.terminate_when_flipped`` relabels the transitions
it stored (the committed controller's run changed both on the way; BENCHMARKS.md "Ant controller").
"""

from __future__ import annotations

import json
import shutil
import time
from pathlib import Path

import hydra
import numpy as np
import torch
from omegaconf import DictConfig, OmegaConf
from tensordict import TensorDictBase
from torchrl.data import TensorDictReplayBuffer
from torchrl.envs import Compose, DoubleToFloat, GymWrapper, RewardSum, StepCounter, TransformedEnv

from torchrl_egrpo.data.controllers import AntController, evaluate_controller
from torchrl_egrpo.data.hindsight import FilledRowsStorage
from torchrl_egrpo.envs.ant import ANT_OBS_DIM, AntTargetEnv, torso_upside_down
from torchrl_egrpo.learners.loop import OnlineLoop
from torchrl_egrpo.learners.online import make_online_learner
from torchrl_egrpo.modules.low_level import LowLevelConfig, make_low_level_networks
from torchrl_egrpo.runs.checkpoint import CHECKPOINT, atomic_save, load_checkpoint
from torchrl_egrpo.runs.device import resolve_device, rng_state, set_rng_state
from torchrl_egrpo.runs.logger import make_logger
from torchrl_egrpo.runs.metrics import METRICS, plot_curves, read_metrics, write_metrics
from torchrl_egrpo.runs.provenance import run_provenance

CONTROLLER = "controller.pt"
LEARNER = "learner.pt"  # actor, critics, optimiser and metrics, without the replay buffer


def make_env(cfg: DictConfig) -> TransformedEnv:
    import gymnasium as gym

    e = cfg.env
    if int(e.max_episode_steps) < 1:
        raise ValueError(f"env.max_episode_steps must be >= 1, got {e.max_episode_steps}")
    ant = AntTargetEnv(
        target_distance=tuple(e.target_distance),
        target_radius=float(e.target_radius),
        healthy_reward=float(e.healthy_reward),
        reset_noise_scale=float(e.reset_noise_scale),
        terminate_when_flipped=bool(e.terminate_when_flipped),
    )
    env = GymWrapper(gym.wrappers.TimeLimit(ant, int(e.max_episode_steps)))
    return TransformedEnv(env, Compose(DoubleToFloat(), StepCounter(), RewardSum()))


def _check(cfg: DictConfig) -> None:
    for key in ("env_steps", "frames_per_batch", "batch_size", "buffer_size", "eval_every", "eval_episodes"):
        if int(cfg[key]) < 1:
            raise ValueError(f"{key} must be >= 1, got {cfg[key]}")
    if int(cfg.warmup_frames) < 0 or float(cfg.utd) <= 0:
        raise ValueError(f"warmup_frames must be >= 0 and utd > 0, got {cfg.warmup_frames}, {cfg.utd}")
    resolve_device(cfg.get("device", "cpu"))


def relabel_transitions(transitions, stored_config: dict | None, cfg: DictConfig):
    """The checkpoint's transitions relabelled for this run's ``env.healthy_reward`` and
    ``env.terminate_when_flipped``, when the stored run had others.

    The reward is linear in the healthy reward (``AntTargetEnv.step``: ``+ healthy_reward``
    on every step that does not end the episode), and whether a step ends it on the ant's
    back is a function of the stored next observation, so a run resumed with other values
    relabels what it stored instead of mixing two tasks in one buffer. Runs whose config lacks
    ``terminate_when_flipped`` did not end on a flip.
    """
    env = (stored_config or {}).get("env", {})
    if not env:
        return transitions
    old_h, new_h = float(env.get("healthy_reward", cfg.env.healthy_reward)), float(cfg.env.healthy_reward)
    old_flip, new_flip = bool(env.get("terminate_when_flipped", False)), bool(cfg.env.terminate_when_flipped)
    if old_h == new_h and old_flip == new_flip:
        return transitions
    if old_flip and not new_flip:
        raise ValueError(
            "the checkpoint's run ended episodes on a flip; its stored transitions cannot be relabelled "
            "for env.terminate_when_flipped=false (start a new run_dir)"
        )
    terminated = transitions.get(("next", "terminated"))
    new_terminated = terminated.clone()
    if new_flip and not old_flip:
        obs = transitions.get(("next", "observation")).numpy()  # AntMaze's observation: the state without x, y
        state = np.concatenate([np.zeros((*obs.shape[:-1], 2), obs.dtype), obs], -1)
        new_terminated |= torch.as_tensor(torso_upside_down(state)).reshape(terminated.shape)
    reward = transitions.get(("next", "reward"))
    reward = reward - old_h * (~terminated).to(reward.dtype) + new_h * (~new_terminated).to(reward.dtype)
    transitions.set(("next", "reward"), reward)
    transitions.set(("next", "terminated"), new_terminated)
    transitions.set(("next", "done"), transitions.get(("next", "done")) | new_terminated)
    print(
        f"{len(transitions)} stored transitions relabelled: env.healthy_reward {old_h} -> {new_h}, "
        f"terminate_when_flipped {old_flip} -> {new_flip} ({int((new_terminated & ~terminated).sum())} new ends)"
    )
    return transitions


CURVE_PANELS = (
    ("reach_rate", "targets reached (5-10 m, 20 s)"),
    ("speed_mps", "speed towards the target (m/s)"),
    ("train_episode_return", "training episode return"),
)


class ControllerLoop(OnlineLoop):
    """egrpo-ant-controller's part of the online loop: plain replay, reach-rate rows, the controller file."""

    def __init__(self, cfg: DictConfig, learner, low_level: LowLevelConfig, config: dict, run_dir: Path):
        super().__init__(
            learner, total=int(cfg.env_steps), frames_per_batch=int(cfg.frames_per_batch), utd=float(cfg.utd),
            batch_size=int(cfg.batch_size), eval_every=int(cfg.eval_every), checkpoint_every=int(cfg.eval_every),
            metrics_path=run_dir / METRICS, progress=bool(cfg.progress), desc="ant controller", device=learner.device,
        )
        # the filled rows only in a checkpoint (FilledRowsStorage), not the whole preallocated buffer_size
        storage = FilledRowsStorage(int(cfg.buffer_size))
        self.buffer = TensorDictReplayBuffer(storage=storage, batch_size=int(cfg.batch_size))
        self.cfg, self.low_level, self.config, self.run_dir = cfg, low_level, config, run_dir
        self.logger = make_logger(cfg.logger, run_dir, config=config)
        self.episodes = {"n": 0, "return": 0.0, "steps": 0}

    def store(self, data: TensorDictBase) -> None:
        done = data.get(("next", "done")).squeeze(-1)
        self.episodes["n"] += int(done.sum())
        self.episodes["return"] += float(data.get(("next", "episode_reward")).squeeze(-1)[done].sum())
        self.episodes["steps"] += int(data.get(("next", "step_count")).squeeze(-1)[done].sum())
        self.buffer.extend(data.reshape(-1))

    def sample(self) -> TensorDictBase:
        return self.buffer.sample()

    def controller(self) -> AntController:
        return AntController.from_actor(self.learner.actor, self.low_level)

    def evaluate(self) -> dict:
        t0 = time.perf_counter()
        m = evaluate_controller(
            self.controller().act, episodes=int(self.cfg.eval_episodes), max_steps=int(self.cfg.eval_max_steps),
            seed=1_000_000,
        )
        n = max(self.episodes["n"], 1)
        row = {
            "env_steps": self.env_steps,
            "updates": self.learner.updates,
            **{k: v for k, v in m.items() if k != "episodes"},
            "train_episode_return": self.episodes["return"] / n,
            "train_episode_steps": self.episodes["steps"] / n,
            "wall_time": self.wall_time(),
            "eval_seconds": time.perf_counter() - t0,
            **self.means.pop(),
        }
        self.episodes.update(n=0, steps=0, **{"return": 0.0})
        for key, value in row.items():
            if key != "env_steps":
                self.logger.log_scalar(key if "/" in key else f"eval/{key}", value, step=self.env_steps)
        return row

    def postfix(self, row: dict) -> dict:
        return {"reach": f"{row['reach_rate']:.1f}", "speed": f"{row['speed_mps']:.2f}"}

    def checkpoint(self) -> None:
        self.controller().save(self.run_dir / CONTROLLER, env_steps=self.env_steps, seed=int(self.cfg.seed))
        learner_state = {
            "learner": self.learner.state_dict(),
            "env_steps": self.env_steps,
            "wall_time": self.wall_time(),
            "rows": self.rows,
            "config": self.config,
        }
        atomic_save(learner_state, self.run_dir / LEARNER)  # small: what init_from continues from elsewhere
        state = {**learner_state, "buffer": self.buffer.state_dict(), "rng": rng_state(self.device)}
        atomic_save(state, self.run_dir / CHECKPOINT)
        write_metrics(self.metrics_path, self.rows)
        plot_curves(self.rows, self.run_dir / "training_curve.png", CURVE_PANELS)

    def resume(self, state: dict) -> None:
        """Continue from this run's checkpoint (its three formats; see :func:`load_buffer`)."""
        self.learner.load_state_dict(state["learner"])
        load_buffer(self.buffer, state, self.cfg)
        # checkpoints before the device setting held the CPU stream's state alone
        set_rng_state(state["rng"] if isinstance(state["rng"], dict) else {"torch": state["rng"]}, self.device)
        self.env_steps, self.wall_before = int(state["env_steps"]), float(state["wall_time"])
        self.rows = read_metrics(self.metrics_path, self.env_steps)  # strings: rewritten as read


def load_buffer(buffer, state: dict, cfg: DictConfig) -> None:
    """The checkpoint's transitions into ``buffer``, relabelled for this run's env settings
    (:func:`relabel_transitions`).

    Three formats: the buffer's state (its filled rows, :class:`FilledRowsStorage`'s), a copy
    of the filled rows (``transitions``, checkpoints before the shared online loop), or the
    whole preallocated storage (the first version, which nothing relabels). The rows are
    written into this run's buffer, so a resumed run may change ``batch_size`` and
    ``buffer_size`` (a buffer's own ``load_state_dict`` would restore the saved ones).
    """
    rows = state["transitions"] if "transitions" in state else state["buffer"]["_storage"].get("rows")
    if rows is None:
        buffer.load_state_dict(state["buffer"])  # the first version's whole storage
    elif len(rows):
        buffer.extend(relabel_transitions(rows, state.get("config"), cfg))


def run(cfg: DictConfig) -> dict:
    _check(cfg)
    torch.set_num_threads(int(cfg.threads))
    run_dir = Path(cfg.run_dir)
    run_dir.mkdir(parents=True, exist_ok=True)
    config = OmegaConf.to_container(cfg, resolve=True)
    config.pop("hydra", None)
    (run_dir / "config.yaml").write_text(OmegaConf.to_yaml({**config, "provenance": run_provenance()}))
    torch.manual_seed(int(cfg.seed))
    env = make_env(cfg)
    env.set_seed(int(cfg.seed))
    low_level = LowLevelConfig(**OmegaConf.to_container(cfg.low_level, resolve=True))
    device = resolve_device(cfg.device)
    actor, qnet, _ = make_low_level_networks(
        ANT_OBS_DIM, 2, env.action_spec_unbatched.to(device), low_level, goal_key="target", device=device
    )
    loop = ControllerLoop(cfg, make_online_learner(actor, qnet, None, low_level), low_level, config, run_dir)
    ckpt_path = run_dir / CHECKPOINT
    if ckpt_path.exists():
        loop.resume(load_checkpoint(ckpt_path, hint="delete it to start that run over, or pass another run_dir"))
        print(
            f"Resuming {run_dir} at {loop.env_steps} env steps ({loop.learner.updates} updates, {len(loop.buffer)} transitions)"
        )
    warmup = int(cfg.warmup_frames)
    random_frames, updates_from = max(0, warmup - loop.env_steps), warmup
    if not ckpt_path.exists() and cfg.init_from:
        # another machine's run, from its learner file (no replay buffer: a fresh machine refills it
        # with warmup_frames of the loaded policy's own data before the updates go on)
        state = load_checkpoint(
            cfg.init_from, hint="pass another init_from (a learner.pt written by egrpo-ant-controller)"
        )
        loop.learner.load_state_dict(state["learner"])
        loop.env_steps, loop.wall_before, loop.rows = (
            int(state["env_steps"]),
            float(state["wall_time"]),
            list(state["rows"]),
        )
        random_frames, updates_from = 0, loop.env_steps + warmup
        print(
            f"Continuing {cfg.init_from} at {loop.env_steps} env steps ({loop.learner.updates} updates), buffer refilled first"
        )
    loop.run(env, loop.learner.actor, random_frames=random_frames, updates_from=updates_from)
    last = {k: float(v) for k, v in loop.rows[-1].items()}  # a resumed run's rows are the csv's strings
    summary = {**last, "seed": int(cfg.seed), "env_steps": loop.env_steps, "updates": loop.learner.updates,
               "provenance": run_provenance()}
    (run_dir / "summary.json").write_text(json.dumps(summary, indent=2))
    for src, dst in ((CONTROLLER, cfg.export), (LEARNER, cfg.export_learner)):
        if dst:
            Path(dst).parent.mkdir(parents=True, exist_ok=True)
            shutil.copyfile(run_dir / src, dst)
            print(f"{src} exported to {dst}")
    print(
        f"ant controller: reaches {last['reach_rate']:.0%} of targets 5-10 m away at "
        f"{last['speed_mps']:.2f} m/s after {loop.env_steps} env steps; {run_dir / CONTROLLER}"
    )
    env.close(raise_if_closed=False)
    return summary


@hydra.main(version_base="1.3", config_path="conf", config_name="ant_controller")
def main(cfg: DictConfig) -> None:
    run(cfg)


if __name__ == "__main__":
    main()
