"""Manipulation observation datasets: scripted noisy controllers, mixed with random and failing behaviour.

Non-expert, state-only data, as the prior observations of paper Sec. 3 and 4.1: useful (it covers the
workspace and often reaches goals) but far from optimal. Each 50-step episode
(the env's own length, truncated, never terminated) draws one behaviour:

FetchReach and SawyerReach (``benchmark="fetch_reach"`` / ``"sawyer_reach"``):

* ``goal`` — a P controller toward the episode's goal, ``a = clip(gain (goal - gripper) + noise)``;
* ``wander`` — the same controller toward random waypoints in the workspace,
  a new one every ``waypoint_steps`` steps (covers the space, rarely on the goal);
* ``random`` — uniform random actions.

FetchPickAndPlace (``benchmark="fetch_pick_and_place"``), a phased controller: approach
above the object with the gripper open, descend, close, carry to a target,
release there (or, with ``hold``, keep it closed there and hold the object at the
target to the episode's end, so that a target in the air stays a state of the data
rather than a moment before the object drops):

* ``pick_place`` — to the episode's goal; with probability ``grasp_fail_prob``
  the gripper closes a few centimetres above the object and misses it (it
  then carries nothing, or pushes the object);
* ``pick_elsewhere`` — the same to a random target (moves the object
  somewhere, not to the goal);
* ``gripper_only`` — the gripper moves among random waypoints and never grasps
  on purpose;
* ``random`` — uniform random actions.

Gaussian noise of std ``action_noise`` is added to every scripted action.
The behaviour mix is ``behaviour_probs`` (in the order above) and is stored
in the dataset's metadata with the counts drawn and the data's own success
rate (the env's ``is_success`` at any step of an episode).
"""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass, field

import numpy as np
from tqdm.auto import tqdm

from torchrl_egrpo.data.pointmaze import truncated_episode
from torchrl_egrpo.envs.manipulation import MANIPULATION_BENCHMARKS, make_manipulation_env

_REACH = ("goal", "wander", "random")
BEHAVIOURS = {
    "fetch_reach": _REACH,
    "fetch_pick_and_place": ("pick_place", "pick_elsewhere", "gripper_only", "random"),
    "sawyer_reach": _REACH,
}
DEFAULT_PROBS = {
    "fetch_reach": (0.4, 0.4, 0.2),
    "fetch_pick_and_place": (0.4, 0.2, 0.25, 0.15),
    "sawyer_reach": (0.4, 0.4, 0.2),
}


@dataclass(frozen=True)
class Workspace:
    """The box (m) that waypoints are drawn from and that goal coverage is counted in (5 cm cells).

    ``table_z``: the table's height where there is an object on it (``None``: no table task).
    """

    low: tuple[float, float, float]
    high: tuple[float, float, float]
    table_z: float | None = None

    def sample(self, rng: np.random.Generator, air: bool = True) -> np.ndarray:
        point = rng.uniform(self.low, self.high)
        if not air:
            point[2] = self.low[2]
        return point


WORKSPACES = {
    # the Fetch envs' target ranges: +-0.15 m around the initial gripper position, from the table
    # (z = 0.42) to 0.45 m above it
    "fetch_reach": Workspace((1.19, 0.60, 0.42), (1.49, 0.90, 0.87), table_z=0.42),
    "fetch_pick_and_place": Workspace((1.19, 0.60, 0.42), (1.49, 0.90, 0.87), table_z=0.42),
    # reach-v3: the end effector starts at (0, 0.6, 0.15), goals lie in x [-0.1, 0.1],
    # y [0.8, 0.9], z [0.05, 0.3]; the box holds both with 0.1 m to spare sideways
    "sawyer_reach": Workspace((-0.2, 0.55, 0.05), (0.2, 0.95, 0.35)),
}


@dataclass
class ManipulationDataConfig:
    """Generator parameters (all stored in the dataset metadata).

    Attributes:
        benchmark: ``fetch_reach``, ``fetch_pick_and_place`` or ``sawyer_reach``.
        num_steps: total env steps (rounded up to whole episodes).
        episode_length: steps per episode (the env's 50).
        behaviour_probs: the mix of behaviours (module docstring), ``None``: the task's default.
        gain: P gain of the scripted controllers (an action unit moves Fetch's gripper 5 cm,
            the Sawyer's 1 cm).
        action_noise: std of the Gaussian noise on scripted actions.
        waypoint_steps: steps per random waypoint (``wander`` / ``gripper_only``).
        grasp_fail_prob: share of ``pick_place`` episodes whose grasp is aimed off the object.
        hold: FetchPickAndPlace: hold the object at the target, gripper closed, instead of releasing it.
        seed: seeds the env and the generator's random stream.
        show_progress: a tqdm progress bar.
    """

    benchmark: str = "fetch_reach"
    num_steps: int = 100_000
    episode_length: int = 50
    behaviour_probs: tuple | list | None = None
    gain: float = 10.0
    action_noise: float = 0.2
    waypoint_steps: int = 12
    grasp_fail_prob: float = 0.3
    hold: bool = False
    seed: int = 0
    show_progress: bool = True
    env_id: str = field(default="")

    def __post_init__(self):
        if self.benchmark not in BEHAVIOURS:
            raise ValueError(f"benchmark must be one of {sorted(BEHAVIOURS)}, got {self.benchmark!r}")
        names = BEHAVIOURS[self.benchmark]
        probs = DEFAULT_PROBS[self.benchmark] if self.behaviour_probs is None else tuple(self.behaviour_probs)
        if len(probs) != len(names) or min(probs) < 0 or not math.isclose(sum(probs), 1.0):
            raise ValueError(
                f"behaviour_probs must be {len(names)} non-negative numbers summing to 1 (for {names}), got {probs}"
            )
        self.behaviour_probs = [float(p) for p in probs]
        if self.episode_length < 2 or self.num_steps < self.episode_length:
            raise ValueError(
                f"episode_length must be >= 2 and num_steps >= episode_length, got {self.episode_length}, {self.num_steps}"
            )
        if self.action_noise < 0 or self.gain <= 0 or self.waypoint_steps < 1 or not 0 <= self.grasp_fail_prob <= 1:
            raise ValueError("action_noise >= 0, gain > 0, waypoint_steps >= 1 and grasp_fail_prob in [0, 1] needed")
        if self.hold and self.benchmark != "fetch_pick_and_place":
            raise ValueError(f"hold applies to fetch_pick_and_place's object, not to {self.benchmark}")
        env_id = MANIPULATION_BENCHMARKS[self.benchmark][0]
        if self.env_id and self.env_id != env_id:
            raise ValueError(f"{self.benchmark} runs on {env_id}, not on env_id={self.env_id!r}")
        self.env_id = env_id

    @property
    def workspace(self) -> Workspace:
        return WORKSPACES[self.benchmark]

    @property
    def num_episodes(self) -> int:
        return math.ceil(self.num_steps / self.episode_length)

    def to_dict(self) -> dict:
        d = asdict(self)
        d.pop("show_progress")
        return d


class _Controller:
    """The scripted behaviours, one episode at a time (P control on the gripper position)."""

    def __init__(self, cfg: ManipulationDataConfig, rng: np.random.Generator):
        self.cfg, self.rng = cfg, rng
        self.space = cfg.workspace

    def start(self, behaviour: str, goal: np.ndarray) -> None:
        self.behaviour, self.goal, self.t = behaviour, goal, 0
        self.phase, self.grasp_steps = 0, 0
        self.waypoint = self.space.sample(self.rng)
        self.target = goal if behaviour == "pick_place" else self.space.sample(self.rng, air=self.rng.random() < 0.5)
        fail = behaviour == "pick_place" and self.rng.random() < self.cfg.grasp_fail_prob
        # a failed grasp closes 4-6 cm above the object's centre, up to 2 cm off sideways: the fingers miss
        angle = self.rng.uniform(0, 2 * np.pi)
        radius = self.rng.uniform(0.0, 0.02)
        lift = self.rng.uniform(0.04, 0.06)
        self.grasp_offset = np.array([radius * np.cos(angle), radius * np.sin(angle), lift]) if fail else np.zeros(3)

    def _move(self, target: np.ndarray, grip: np.ndarray) -> np.ndarray:
        return self.cfg.gain * (target - grip)

    def __call__(self, obs: np.ndarray) -> np.ndarray:
        cfg, b = self.cfg, self.behaviour
        self.t += 1
        grip = obs[:3]
        gripper_cmd = 1.0  # open
        if b == "random":
            return self.rng.uniform(-1.0, 1.0, size=4)
        if b in ("wander", "gripper_only"):
            if self.t % cfg.waypoint_steps == 0:
                self.waypoint = self.space.sample(self.rng)
            move = self._move(self.waypoint, grip)
            gripper_cmd = self.rng.uniform(-1.0, 1.0) if b == "gripper_only" else 0.0
        elif b == "goal":
            move = self._move(self.goal, grip)
        else:  # phased pick and place
            obj = obs[3:6] + self.grasp_offset
            above = obj + np.array([0.0, 0.0, 0.06])
            if self.phase == 0:  # approach above the object, open
                move = self._move(above, grip)
                if np.abs(above - grip).max() < 0.015:
                    self.phase = 1
            elif self.phase == 1:  # descend, open
                move = self._move(obj, grip)
                if np.abs(obj - grip).max() < 0.01:
                    self.phase = 2
            elif self.phase == 2:  # close on it
                move, gripper_cmd = self._move(obj, grip), -1.0
                self.grasp_steps += 1
                if self.grasp_steps >= 4:
                    self.phase = 3
            elif self.phase == 3:  # carry, closed
                move, gripper_cmd = self._move(self.target, grip), -1.0
                if np.abs(self.target - obs[3:6]).max() < 0.02:
                    self.phase = 4
            elif cfg.hold:  # hold the object at the target, closed
                move, gripper_cmd = self._move(self.target, obs[3:6]), -1.0
            else:  # release at the target
                move = np.zeros(3)
        noise = self.rng.normal(0.0, cfg.action_noise, size=4)
        action = np.concatenate([move, [gripper_cmd]]) + noise
        return np.clip(action, -1.0, 1.0)


def generate_manipulation_episodes(cfg: ManipulationDataConfig):
    """Roll out the behaviour mix; returns ``(episodes, stats, env)``.

    ``episodes`` are :class:`minari.data_collector.EpisodeBuffer` s with the
    env's dict observations, actions, sparse rewards and ``infos["success"]``;
    ``stats`` has the behaviour counts, the episodes that reached their goal
    (overall and per behaviour) and the data's success rate.
    """
    env = make_manipulation_env(cfg.benchmark, max_episode_steps=cfg.episode_length)
    rng = np.random.default_rng(cfg.seed)
    controller = _Controller(cfg, rng)
    names = BEHAVIOURS[cfg.benchmark]
    action_dim = env.action_space.shape[0]  # the controllers' 4th entry is Fetch's gripper
    L = cfg.episode_length
    episodes = []
    counts = {n: 0 for n in names}
    reached = {n: 0 for n in names}
    bar = tqdm(total=cfg.num_episodes * L, desc=cfg.benchmark, unit="step", disable=not cfg.show_progress)
    for ep in range(cfg.num_episodes):
        obs, info = env.reset(seed=cfg.seed if ep == 0 else None)
        behaviour = names[int(rng.choice(len(names), p=cfg.behaviour_probs))]
        controller.start(behaviour, obs["desired_goal"].copy())
        keys = ("observation", "achieved_goal", "desired_goal")
        traj = {k: np.empty((L + 1, obs[k].shape[-1])) for k in keys}
        act = np.empty((L, action_dim), dtype=np.float32)
        rew = np.empty(L)
        success = np.zeros(L + 1, dtype=bool)
        for k in keys:
            traj[k][0] = obs[k]
        success[0] = bool(info.get("is_success", 0.0) > 0.5)
        for t in range(L):
            a = controller(obs["observation"])[:action_dim]
            obs, r, _, _, info = env.step(a)
            act[t], rew[t] = a, r
            for k in keys:
                traj[k][t + 1] = obs[k]
            success[t + 1] = bool(info.get("is_success", 0.0) > 0.5)
        counts[behaviour] += 1
        reached[behaviour] += int(success.any())
        episodes.append(truncated_episode(ep, traj, act, rew, success))
        bar.update(L)
        bar.set_postfix(success=f"{sum(reached.values()) / (ep + 1):.2f}")
    bar.close()
    stats = {
        "episodes": len(episodes),
        "steps": len(episodes) * L,
        "behaviour_counts": counts,
        "behaviour_success": {n: reached[n] / max(counts[n], 1) for n in names},
        "goals_reached": int(sum(reached.values())),
        "data_success_rate": sum(reached.values()) / len(episodes),
    }
    return episodes, stats, env


__all__ = ["BEHAVIOURS", "WORKSPACES", "ManipulationDataConfig", "Workspace", "generate_manipulation_episodes"]


# ------------------------------------------------------------------ summary
_VOXEL = 0.05  # coverage cells of the workspace box (m)


def summarize_manipulation_dataset(
    td, name: str = "dataset", threshold: float = 0.05, benchmark: str = "fetch_reach"
) -> dict:
    """Episodes, steps, the data's success rate and how much of the workspace its achieved goals cover.

    ``td``: transitions as :func:`~torchrl_egrpo.data.datasets.load_transitions`
    returns them (``episode``, ``achieved_goal``, ``next`` with ``achieved_goal``
    and ``desired_goal``). Success of an episode: its achieved goal came within
    ``threshold`` of its desired goal at some step (the env's ``is_success``).
    Coverage: the share of the 5 cm cells of the benchmark's :data:`WORKSPACES`
    box (Fetch: x, y within 0.15 m of the table centre, z from the table to
    0.45 m above it) that an achieved goal visits. Where there is a table, the
    share of achieved goals more than 3 cm above it (``lifted_share``), the share of the cells above the table's
    own 5 cm layer that they visit (``lifted_cell_coverage``), and the success rate of the episodes whose goal is
    in the air (``air_goal_success_rate``; NaN without such episodes).
    """
    import torch

    from torchrl_egrpo.data.datasets import episode_bounds

    _, lengths = episode_bounds(td["episode"])
    ag = td["next", "achieved_goal"]
    out = {"dataset": name, "episodes": int(lengths.numel()), "steps": int(td.shape[0])}
    out["mean_episode_length"] = float(lengths.float().mean())
    if ("next", "desired_goal") in td.keys(True):
        hit = torch.linalg.vector_norm(ag - td["next", "desired_goal"], dim=-1) <= threshold
        per_episode = torch.zeros(int(td["episode"].max()) + 1, dtype=torch.bool).index_put_(
            (td["episode"],), hit, accumulate=True
        )
        present = torch.unique(td["episode"])
        out["success_rate"] = float(per_episode[present].float().mean())
        if WORKSPACES[benchmark].table_z is not None:  # the episodes whose goal is in the air
            lifted_goal = td["next", "desired_goal"][:, 2] > WORKSPACES[benchmark].table_z + 0.03
            air = torch.zeros_like(per_episode).index_put_((td["episode"],), lifted_goal, accumulate=True)[present]
            rate = per_episode[present][air].float().mean() if air.any() else torch.tensor(float("nan"))
            out["air_goal_success_rate"] = float(rate)
    space = WORKSPACES[benchmark]
    lo = np.asarray(space.low)
    cells = np.floor((ag.numpy() - lo) / _VOXEL).astype(np.int64)
    shape = np.round((np.asarray(space.high) - lo) / _VOXEL).astype(np.int64)
    inside = ((cells >= 0) & (cells < shape)).all(-1)
    flat = np.ravel_multi_index(cells[inside].T, shape) if inside.any() else np.array([], dtype=np.int64)
    out["goal_cells_visited"] = int(np.unique(flat).size)
    out["goal_cell_coverage"] = np.unique(flat).size / int(shape.prod())
    out["goal_spread_m"] = [round(float(s), 4) for s in ag.std(0).tolist()]
    if space.table_z is not None:  # reach: the gripper above the table
        out["lifted_share"] = float((ag[:, 2] > space.table_z + 0.03).float().mean())
        above = cells[inside][:, 2] >= 1  # the cells above the table's own 5 cm layer
        lifted_cells = np.unique(flat[above]).size if above.any() else 0
        out["lifted_cell_coverage"] = lifted_cells / int(shape[0] * shape[1] * (shape[2] - 1))
    return out


def format_manipulation_summary(summary: dict) -> str:
    lines = [f"Dataset {summary['dataset']}"]
    lines.append(f"  episodes            {summary['episodes']:>10d}   (length {summary['mean_episode_length']:.0f})")
    lines.append(f"  steps               {summary['steps']:>10d}")
    if "success_rate" in summary:
        lines.append(f"  success rate        {summary['success_rate']:>10.1%}   (goal reached at some step)")
    lines.append(
        f"  goal coverage       {summary['goal_cell_coverage']:>10.1%}   ({summary['goal_cells_visited']} cells of 5 cm, "
        f"spread {summary['goal_spread_m']} m)"
    )
    if "lifted_share" in summary:
        lines.append(f"  above the table     {summary['lifted_share']:>10.1%}   of achieved goals (> 3 cm), "
                     f"{summary['lifted_cell_coverage']:.1%} of the cells up there")
    if "air_goal_success_rate" in summary:
        lines.append(f"  air goals reached   {summary['air_goal_success_rate']:>10.1%}   of the episodes with a goal in the air")
    return "\n".join(lines)


def plot_manipulation_dataset(td, path, title: str = "", threshold: float = 0.05, max_points: int = 20_000):
    """Achieved goals seen from above (x, y) and from the side (x, z); the reached ones in red."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    import torch

    ag = td["next", "achieved_goal"]
    idx = torch.randperm(ag.shape[0], generator=torch.Generator().manual_seed(0))[:max_points]
    ag = ag[idx].numpy()
    hit = None
    if ("next", "desired_goal") in td.keys(True):
        dg = td["next", "desired_goal"][idx].numpy()
        hit = np.linalg.norm(ag - dg, axis=-1) <= threshold
    fig, axes = plt.subplots(1, 2, figsize=(9, 4))
    for ax, (i, j), names in zip(axes, [(0, 1), (0, 2)], [("x", "y"), ("x", "z")]):
        ax.scatter(ag[:, i], ag[:, j], s=1, alpha=0.3, c="tab:blue", label="achieved goal")
        if hit is not None and hit.any():
            ax.scatter(ag[hit, i], ag[hit, j], s=2, c="tab:red", label="goal reached")
        ax.set(xlabel=f"{names[0]} (m)", ylabel=f"{names[1]} (m)", aspect="equal")
    axes[0].legend(loc="upper right", markerscale=6, fontsize=8)
    fig.suptitle(title)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path


__all__ += ["format_manipulation_summary", "plot_manipulation_dataset", "summarize_manipulation_dataset"]
