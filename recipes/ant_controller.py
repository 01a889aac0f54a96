"""egrpo-ant-controller: train the ant goal-reaching controller (SAC on :class:`AntTargetEnv`).

    egrpo-ant-controller seed=0
    egrpo-ant-controller seed=0 env_steps=600000          # extend a finished run
    egrpo-ant-controller seed=0 export=torchrl_egrpo/assets/ant_controller.pt
    egrpo-ant-controller seed=0 init_from=<learner.pt> env_steps=400000   # continue on a fresh machine

The learner is the online stage's SAC (:class:`~torchrl_egrpo.online.OnlineLearner`
without a guide: torchrl's SACLoss with our lean paths) on the networks of
:func:`~torchrl_egrpo.online.make_low_level_networks`, with the target offset as the
goal input. Every ``eval_every`` env steps: :func:`~torchrl_egrpo.ant_controller.evaluate_controller`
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
from torchrl.collectors import Collector
from torchrl.data import LazyTensorStorage, TensorDictReplayBuffer
from torchrl.envs import Compose, DoubleToFloat, GymWrapper, RewardSum, StepCounter, TransformedEnv
from tqdm.auto import tqdm

from torchrl_egrpo.ant_controller import AntController, evaluate_controller
from torchrl_egrpo.envs.ant import ANT_OBS_DIM, AntTargetEnv, torso_upside_down
from torchrl_egrpo.online import LowLevelConfig, OnlineLearner, make_low_level_networks
from torchrl_egrpo.pretrain import CHECKPOINT, atomic_save

from .train import METRICS, _Means, _read_metrics, _write_metrics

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


def _relabel(transitions, stored_config: dict | None, cfg: DictConfig):
    """The checkpoint's transitions relabelled for this run's ``env.healthy_reward`` and
    ``env.terminate_when_flipped``, when the stored run had others.

    The reward is linear in the healthy reward (``AntTargetEnv.step``: ``+ healthy_reward``
    on every step that does not end the episode), and whether a step ends it on the ant's
    back is a function of the stored next observation, so a run resumed with other values
    relabels what it stored instead of mixing two tasks in one buffer. Runs from before
    ``terminate_when_flipped`` existed did not end on a flip.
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


def run(cfg: DictConfig) -> dict:
    _check(cfg)
    torch.set_num_threads(int(cfg.threads))
    run_dir = Path(cfg.run_dir)
    run_dir.mkdir(parents=True, exist_ok=True)
    config = OmegaConf.to_container(cfg, resolve=True)
    config.pop("hydra", None)
    (run_dir / "config.yaml").write_text(OmegaConf.to_yaml(config))
    torch.manual_seed(int(cfg.seed))
    env = make_env(cfg)
    env.set_seed(int(cfg.seed))
    llc = LowLevelConfig(**OmegaConf.to_container(cfg.low_level, resolve=True))
    actor, qnet, _ = make_low_level_networks(ANT_OBS_DIM, 2, env.action_spec_unbatched, llc, goal_key="target")
    learner = OnlineLearner(actor, qnet, None, llc)
    buffer = TensorDictReplayBuffer(storage=LazyTensorStorage(int(cfg.buffer_size)), batch_size=int(cfg.batch_size))
    env_steps, rows, wall = 0, [], 0.0
    ckpt_path = run_dir / CHECKPOINT
    if ckpt_path.exists():
        state = torch.load(ckpt_path, map_location="cpu", weights_only=False)
        learner.load_state_dict(state["learner"])
        if "transitions" in state:
            buffer.extend(_relabel(state["transitions"], state.get("config"), cfg))
        else:  # a checkpoint of the first version: the whole preallocated storage
            buffer.load_state_dict(state["buffer"])
        torch.set_rng_state(state["rng"])
        env_steps, wall = int(state["env_steps"]), float(state["wall_time"])
        rows = _read_metrics(run_dir / METRICS, env_steps)  # strings: rewritten as read
        print(f"Resuming {run_dir} at {env_steps} env steps ({learner.updates} updates, {len(buffer)} transitions)")
    total, fpb, warmup = int(cfg.env_steps), int(cfg.frames_per_batch), int(cfg.warmup_frames)
    random_frames, updates_from = max(0, warmup - env_steps), warmup
    if not ckpt_path.exists() and cfg.init_from:
        # another machine's run, from its learner file (no replay buffer: a fresh machine refills it
        # with warmup_frames of the loaded policy's own data before the updates go on)
        state = torch.load(cfg.init_from, map_location="cpu", weights_only=False)
        learner.load_state_dict(state["learner"])
        env_steps, wall, rows = int(state["env_steps"]), float(state["wall_time"]), list(state["rows"])
        random_frames, updates_from = 0, env_steps + warmup
        print(f"Continuing {cfg.init_from} at {env_steps} env steps ({learner.updates} updates), buffer refilled first")
    means, episodes = _Means(), {"n": 0, "return": 0.0, "steps": 0}
    t_start = time.perf_counter()

    def controller() -> AntController:
        return AntController.from_actor(learner.actor, llc)

    def evaluate() -> dict:
        t0 = time.perf_counter()
        m = evaluate_controller(
            controller().act, episodes=int(cfg.eval_episodes), max_steps=int(cfg.eval_max_steps), seed=1_000_000
        )
        row = {
            "env_steps": env_steps,
            "updates": learner.updates,
            **{k: v for k, v in m.items() if k != "episodes"},
            "train_episode_return": episodes["return"] / max(episodes["n"], 1),
            "train_episode_steps": episodes["steps"] / max(episodes["n"], 1),
            "wall_time": wall + time.perf_counter() - t_start,
            "eval_seconds": time.perf_counter() - t0,
            **means.pop(),
        }
        episodes.update(n=0, steps=0)
        episodes["return"] = 0.0
        return row

    def save() -> None:
        controller().save(run_dir / CONTROLLER, env_steps=env_steps, seed=int(cfg.seed))
        learner_state = {
            "learner": learner.state_dict(),
            "env_steps": env_steps,
            "wall_time": wall + time.perf_counter() - t_start,
            "rows": rows,
            "config": config,
        }
        atomic_save(learner_state, run_dir / LEARNER)  # small: what init_from continues from elsewhere
        # the filled rows only, as a copy: the storage's state dict, or a slice of it (a view), would
        # save the whole preallocated buffer_size (373 MB at 1M rows)
        filled = buffer[: len(buffer)].clone()
        atomic_save({**learner_state, "transitions": filled, "rng": torch.get_rng_state()}, ckpt_path)
        _write_metrics(run_dir / METRICS, rows)
        plot_controller_curve(rows, run_dir / "training_curve.png")

    if not rows:
        rows.append(evaluate())
    remaining = total - env_steps
    if remaining > 0:
        collector = Collector(
            env,
            learner.actor,
            frames_per_batch=fpb,
            total_frames=-(-remaining // fpb) * fpb,
            init_random_frames=random_frames,
            auto_register_policy_transforms=False,  # the actor is a plain MLP: it needs no env transform
        )
        every = int(cfg.eval_every)
        with tqdm(total=total, initial=env_steps, desc="ant controller", unit="step", disable=not cfg.progress) as bar:
            for data in collector:
                data = data.exclude("collector")
                done = data.get(("next", "done")).squeeze(-1)
                episodes["n"] += int(done.sum())
                episodes["return"] += float(data.get(("next", "episode_reward")).squeeze(-1)[done].sum())
                episodes["steps"] += int(data.get(("next", "step_count")).squeeze(-1)[done].sum())
                buffer.extend(data.reshape(-1))
                env_steps += data.numel()
                bar.update(data.numel())
                if env_steps > updates_from and len(buffer) >= int(cfg.batch_size):
                    for _ in range(max(1, round(data.numel() * float(cfg.utd)))):
                        means.add(learner.update(buffer.sample()))
                if env_steps // every > (env_steps - data.numel()) // every or env_steps >= total:
                    rows.append(evaluate())
                    bar.set_postfix(reach=f"{rows[-1]['reach_rate']:.1f}", speed=f"{rows[-1]['speed_mps']:.2f}")
                    save()
                if env_steps >= total:
                    break
        collector.shutdown()
    else:
        save()
    last = {k: float(v) for k, v in rows[-1].items()}  # a resumed run's rows are the csv's strings
    summary = {**last, "seed": int(cfg.seed), "env_steps": env_steps, "updates": learner.updates}
    (run_dir / "summary.json").write_text(json.dumps(summary, indent=2))
    for src, dst in ((CONTROLLER, cfg.export), (LEARNER, cfg.export_learner)):
        if dst:
            Path(dst).parent.mkdir(parents=True, exist_ok=True)
            shutil.copyfile(run_dir / src, dst)
            print(f"{src} exported to {dst}")
    print(
        f"ant controller: reaches {last['reach_rate']:.0%} of targets 5-10 m away at "
        f"{last['speed_mps']:.2f} m/s after {env_steps} env steps; {run_dir / CONTROLLER}"
    )
    env.close(raise_if_closed=False)
    return summary


def plot_controller_curve(rows: list[dict], path: Path) -> Path:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    steps = [float(r["env_steps"]) for r in rows]
    fig, axes = plt.subplots(1, 3, figsize=(12, 3.2))
    for ax, key, label in zip(
        axes,
        ("reach_rate", "speed_mps", "train_episode_return"),
        ("targets reached (5-10 m, 20 s)", "speed towards the target (m/s)", "training episode return"),
    ):
        ax.plot(steps, [float(r[key]) for r in rows], marker="o", ms=3)
        ax.set(xlabel="env steps", title=label)
        ax.grid(alpha=0.3)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path


@hydra.main(version_base="1.3", config_path="conf", config_name="ant_controller")
def main(cfg: DictConfig) -> None:
    run(cfg)


if __name__ == "__main__":
    main()
