"""Checks of a pretrained offline stage against the maze's exact geometry.

* :func:`value_spearman` — Spearman correlation between -V(s, g) and the maze
  (geodesic) distance over random free-space state/goal pairs. A good
  goal-conditioned value is monotone in the true distance-to-goal.
* :func:`subgoal_quality` — how often pi_h's subgoal is geodesically closer to
  g than s is (overall and by the pair's maze distance), how often it lies
  in free space (not inside a wall) and, given :func:`data_reach`, how often it
  is *reachable*: within the maze distance the data covers in k steps of s. A
  subgoal across a wall counts as closer whenever it lands nearer the goal; it
  is not reachable.
* :func:`subgoal_chain` and :func:`plot_offline_diagnostics` — the chain of
  subgoals from the evaluation start, over a heatmap of V(., g).
* :func:`task_chains` — the chains from every evaluation task's start: how often
  they reach the goal, and whether they cut through a wall on the way. One bad
  stretch on a task's path blocks that task online, whatever the shares above
  average to (PointMaze large: a 20k-update pi_h as often closer as a 120k one
  never had its task 1 solved online, its chain cut a wall there).
"""

from __future__ import annotations

import math
from collections.abc import Callable
from pathlib import Path

import numpy as np
import torch
from tensordict import TensorDict

from torchrl_egrpo.envs.mazes import MazeLayout

__all__ = [
    "pointmaze_observation",
    "random_free_positions",
    "value_spearman",
    "data_reach",
    "subgoal_quality",
    "format_by_distance",
    "QUALITY_TARGETS",
    "quality_shortfalls",
    "value_image",
    "subgoal_chain",
    "task_chains",
    "plot_offline_diagnostics",
]


def pointmaze_observation(xy: torch.Tensor) -> torch.Tensor:
    """PointMaze observation at rest at ``xy``: (x, y, vx=0, vy=0)."""
    return torch.cat([xy, torch.zeros_like(xy)], dim=-1)


def antmaze_observation(xy: torch.Tensor) -> torch.Tensor:
    """AntMaze state of the ant standing at rest at ``xy``: Ant-v5's initial pose (torso 0.75 m up,
    upright, legs at 0), zero velocities; 29-d (qpos, qvel) with x, y first."""
    rest = torch.zeros(*xy.shape[:-1], 27, dtype=xy.dtype)
    rest[..., 0] = 0.75
    rest[..., 1] = 1.0  # quaternion w
    return torch.cat([xy, rest], dim=-1)


def maze_observation_fn(obs_dim: int) -> Callable[[torch.Tensor], torch.Tensor]:
    """The at-rest state at a position, for a maze dataset's observation size (4: PointMaze, 29: AntMaze)."""
    fns = {4: pointmaze_observation, 29: antmaze_observation}
    if obs_dim not in fns:
        raise ValueError(f"no at-rest maze state for {obs_dim}-d observations (PointMaze 4, AntMaze 29)")
    return fns[obs_dim]


def random_free_positions(layout: MazeLayout, n: int, rng: np.random.Generator, jitter: float = 0.35) -> np.ndarray:
    """Uniform free cells, uniform offsets within +-jitter (cell units) of their centres."""
    cells = rng.integers(layout.num_free_cells, size=n)
    return layout.centers[cells] + rng.uniform(-jitter, jitter, size=(n, 2)) * layout.scaling


# edges of subgoal_quality's distance bins, in maze cells: up to the built-in mazes' diameters (large 19, giant 31)
DISTANCE_BINS_CELLS = (0, 2, 4, 6, 8, 12, 16, 24)


def _pairs(layout: MazeLayout, n: int, seed: int) -> tuple[np.ndarray, np.ndarray]:
    rng = np.random.default_rng(seed)
    return random_free_positions(layout, n, rng), random_free_positions(layout, n, rng)


@torch.no_grad()
def value_spearman(
    value_fn: Callable[[TensorDict], torch.Tensor],
    layout: MazeLayout,
    *,
    observation_fn: Callable[[torch.Tensor], torch.Tensor] = pointmaze_observation,
    n_pairs: int = 4000,
    seed: int = 0,
) -> dict:
    """Spearman rho between -V(s, g) and the geodesic distance d(s, g)."""
    from scipy.stats import spearmanr

    s_xy, g_xy = _pairs(layout, n_pairs, seed)
    dist = layout.geodesic_distance(s_xy, g_xy)
    s = torch.as_tensor(s_xy, dtype=torch.float32)
    g = torch.as_tensor(g_xy, dtype=torch.float32)
    v = value_fn(TensorDict({"observation": observation_fn(s), "goal": g}, [n_pairs])).reshape(-1).numpy()
    rho = spearmanr(-v, dist).statistic
    return {"value_spearman": float(rho), "n_pairs": n_pairs, "_v": v, "_dist": dist}


def one_subgoal(policy, observation, goal, achieved_goal, **kw) -> torch.Tensor:
    """pi_h's subgoal for each input as the online stage gets it (:meth:`DiffusionSubgoalPolicy.subgoal`: the
    samples' mean, or its ``select`` pick); a policy with ``sample`` only gives its samples' mean."""
    if hasattr(policy, "subgoal"):
        return policy.subgoal(observation, goal, achieved_goal, **kw)
    return policy.sample(observation, goal, achieved_goal, **kw).mean(-2)


def data_reach(
    achieved_goals: torch.Tensor,
    row_state: torch.Tensor,
    row_final_state: torch.Tensor,
    layout: MazeLayout,
    subgoal_steps: int,
    *,
    quantile: float = 0.95,
    n: int = 20_000,
    seed: int = 0,
) -> float:
    """The maze distance the data covers in k steps: the ``quantile`` of d(s_t, s_{t+k}) over dataset states.

    ``achieved_goals`` is the state table and ``row_state`` / ``row_final_state`` each row's state index and
    its episode's last, as :class:`~torchrl_egrpo.data.goal_sampling.GoalConditionedDataset` holds them; only
    rows with k steps left in their episode count (pi_h's trajectory targets are k steps ahead, paper
    App. A.2). Positions inside walls (an ant's torso brushing one) are left out. Its own generator: the
    dataset's random stream is not touched.
    """
    if not 0.0 < quantile <= 1.0:
        raise ValueError(f"quantile must be in (0, 1], got {quantile}")
    t = row_state[row_state + subgoal_steps <= row_final_state]
    if t.numel() == 0:
        raise ValueError(f"no episode in the data is longer than k = {subgoal_steps} steps")
    t = t[torch.randint(t.numel(), (n,), generator=torch.Generator().manual_seed(seed))]
    a, b = achieved_goals[t].numpy(), achieved_goals[t + subgoal_steps].numpy()
    free = layout.is_free(a) & layout.is_free(b)
    if not free.any():
        raise ValueError(f"no dataset state of maze {layout.name!r} lies in free space: is it this maze's data?")
    return float(np.quantile(layout.geodesic_distance(a[free], b[free]), quantile))


@torch.no_grad()
def subgoal_quality(
    policy,
    layout: MazeLayout,
    *,
    observation_fn: Callable[[torch.Tensor], torch.Tensor] = pointmaze_observation,
    n_pairs: int = 2000,
    seed: int = 1,
    num_samples: int | None = None,
    reach: float | None = None,
) -> dict:
    """Fractions of subgoals closer to g than s (geodesically), lying in free space and, with ``reach`` (the
    maze distance the data covers in k steps, :func:`data_reach`), reachable from s: in free space and
    within ``reach`` of s by maze distance. Overall and by the pair's maze distance d(s, g)."""
    s_xy, g_xy = _pairs(layout, n_pairs, seed)
    s = torch.as_tensor(s_xy, dtype=torch.float32)
    g = torch.as_tensor(g_xy, dtype=torch.float32)
    sub = one_subgoal(
        policy, observation_fn(s), g, s, num_samples=num_samples, generator=torch.Generator().manual_seed(seed)
    )
    sub = sub.numpy()
    free = layout.is_free(sub)
    closer = np.zeros(n_pairs, dtype=bool)
    reachable = np.zeros(n_pairs, dtype=bool)
    d_s = layout.geodesic_distance(s_xy, g_xy)
    if free.any():
        closer[free] = layout.geodesic_distance(sub[free], g_xy[free]) < d_s[free]
        if reach is not None:
            reachable[free] = layout.geodesic_distance(s_xy[free], sub[free]) <= reach
    shares = {"closer": closer} if reach is None else {"closer": closer, "reachable": reachable,
                                                        "reachable_closer": reachable & closer}
    # by the pair's maze distance (in cells): where V is flat (past its horizon) the AWR term has no
    # direction to give, and the far bins fall to chance or below (subgoals into walls)
    by_distance = []
    edges = [*DISTANCE_BINS_CELLS, np.inf]
    for lo, hi in zip(edges[:-1], edges[1:]):
        m = (d_s >= lo * layout.scaling) & (d_s < hi * layout.scaling)
        if m.any():
            by_distance.append(
                {
                    "from": lo * layout.scaling,
                    "to": None if np.isinf(hi) else hi * layout.scaling,  # None: no upper edge (JSON has no inf)
                    "n": int(m.sum()),
                    **{name: float(v[m].mean()) for name, v in shares.items()},
                }
            )
    out = {"subgoal_closer": float(closer.mean()), "subgoal_free": float(free.mean())}
    if reach is not None:
        out.update(subgoal_reach=reach, subgoal_reachable=float(reachable.mean()),
                   subgoal_reachable_closer=float((reachable & closer).mean()))
    return {**out, "n_pairs": n_pairs, "subgoal_closer_by_distance": by_distance}


def format_by_distance(by_distance: list[dict], share: str = "closer") -> str:
    """One share of ``subgoal_closer_by_distance`` (``closer``, ``reachable``, ``reachable_closer``) as one
    line: ``0-8: 99%, 8-16: 97%, ..., 48+: 62%``."""
    parts = []
    for b in by_distance:
        span = f"{b['from']:g}+" if b["to"] is None else f"{b['from']:g}-{b['to']:g}"
        parts.append(f"{span}: {b[share]:.0%}")
    return ", ".join(parts)


QUALITY_TARGETS = {"value_spearman": 0.9, "subgoal_closer": 0.9, "subgoal_free": 0.95, "subgoal_reachable": 0.9,
                   "chain_valid": 0.9}
"""The offline stage's quality targets: value Spearman, and subgoals closer, in free space and reachable (overall;
closer and reachable in every distance bin too); and the subgoal chains from the evaluation tasks' starts that
reach the goal without crossing a wall (:func:`task_chains`)."""


def quality_shortfalls(
    result: dict, targets: dict | None = None, min_pairs: int = 30, settings: dict | None = None
) -> list[str]:
    """One line per quality target ``result`` (:func:`value_spearman` and :func:`subgoal_quality`'s numbers)
    misses, each naming the setting to turn first; empty when all are met.

    The knobs are the ones measured to move each number: the update budget and the value's learning
    rate and target speed for its ranking, ``value.gamma`` for the far bins (V's horizon is about
    1 / (1 - gamma) steps; or AWR's advantage in steps, ``policy.advantage=steps``), and
    ``policy.mode=diff`` with more updates for subgoals outside free space; for every subgoal share, pi_h's
    learning rate (1e-3 against the paper's 3e-4 lifted every share and bin on PointMaze ultra at 20k updates:
    pi_h is under-trained at a small budget); and, first, the subgoal's support: moved onto the nearest data
    state the data reaches from s in k steps (``subgoal.support=reachable``), no subgoal is inside a PointMaze
    wall and few are on the far side of one; on PointMaze ultra at 20k updates the share closer rose from 74% to 93% and the share
    reachable from 70% to 97% (``points``, onto the nearest of all the data's states, gives the first and not the
    second; these are offline shares: online, ``points`` moved success by less than the seed noise on large, giant
    and ultra, and ``reachable`` sped up learning on ultra and not on large). The chains from the evaluation
    starts (``chain_valid``, :func:`task_chains`) answer to the support first, then to the budget: on PointMaze
    ultra at 20k updates ``reachable`` made them 98% valid (from 74%); on large, 120k updates made them 100%
    valid where 20k gave 46-66% with any support, and the task whose chain crossed a wall at 20k was never solved
    online. Bins with fewer than ``min_pairs`` pairs are not judged (one miss there is noise), and a share misses
    its target only when it is below it beyond its sampling noise (:func:`_clearly_below`). ``settings``
    (``{"policy.mode": ..., "policy.advantage": ..., "value.gamma": ..., "policy.lr": ..., "subgoal.support":
    ...}``, any subset) are the run's own: a knob already turned (``diff``, ``steps``, a learning rate of 1e-3 or
    more, ``reachable``; ``points`` for the closer and free shares) is not named again, and gamma and the
    learning rate are named with their values.
    """
    targets = {**QUALITY_TARGETS, **(targets or {})}
    settings = settings or {}
    gamma = f"value.gamma (now {settings['value.gamma']})" if "value.gamma" in settings else "value.gamma"
    far_knobs = [f"{gamma} (V is flat beyond its horizon) or pretrain.updates"]
    if settings.get("policy.advantage") != "steps":
        far_knobs.append("set policy.advantage=steps")
    lr = settings.get("policy.lr")
    lr_knobs = [] if lr is not None and lr >= 1e-3 else [
        "set policy.lr=1e-3 (pi_h under-trained" + (f"; now {lr:g})" if lr is not None else ")")
    ]
    now = settings.get("subgoal.support")
    support = {  # per share: the support that fixes it, unless the run has it
        share: [] if now in moved else ["set subgoal.support=reachable (a query setting)"]
        for share, moved in (("closer", ("points", "reachable")), ("reachable", ("reachable",)))
    }
    far_knobs += lr_knobs
    free_knob = ", or ".join(
        support["closer"]
        + ([] if settings.get("policy.mode") == "diff" else ["policy.mode=diff"])
        + ["raise pretrain.updates", *lr_knobs]
    )
    out = []
    rho = result.get("value_spearman")
    if rho is not None and rho < targets["value_spearman"]:
        out.append(f"value Spearman {rho:.3f} < {targets['value_spearman']}: raise pretrain.updates "
                   "(or value.lr, value.polyak)")
    bins = result.get("subgoal_closer_by_distance") or []
    for share, key in (("closer", "subgoal_closer"), ("reachable", "subgoal_reachable")):
        if key not in result:
            continue
        low = [b for b in bins if b["n"] >= min_pairs and _clearly_below(b.get(share, 1.0), b["n"], targets[key])]
        overall_n = sum(b["n"] for b in bins) or None
        if _clearly_below(result[key], overall_n, targets[key]) or low:
            where = format_by_distance(low, share) if low else "overall"
            only_far = bool(low) and low[0]["from"] > 0  # the near bins are met: V's horizon, not the budget
            knob = ", or ".join(far_knobs if only_far else ["pretrain.updates", *lr_knobs])
            first = "".join(f"{k}, or " for k in support[share])
            out.append(f"subgoals {share} {result[key]:.1%} (< {targets[key]:.0%} in {where}): {first}raise {knob}")
    chains = result.get("chain_valid")
    if chains is not None and chains < targets["chain_valid"]:
        bad = []
        for t in result.get("chain_by_task", []):
            if t["valid"] < targets["chain_valid"]:
                why = "crosses a wall" if t["shortcut"] >= 1 - t["solved"] else "stalls or wanders"
                bad.append(f"task {t['task']} {t['valid']:.0%}, {why}")
        where = f" ({'; '.join(bad)})" if bad else ""
        first = "" if now == "reachable" else "set subgoal.support=reachable (a query setting), or "
        out.append(f"subgoal chains from the evaluation starts valid {chains:.0%} < {targets['chain_valid']:.0%}"
                   f"{where}: {first}raise pretrain.updates (online the agent is guided along these chains: a task whose chain crosses a wall may stay unsolved)")
    free = result.get("subgoal_free")
    if free is not None and free < targets["subgoal_free"]:
        out.append(f"subgoals in free space {free:.1%} < {targets['subgoal_free']:.0%}: {free_knob}")
    return out


def _clearly_below(share: float, n: int | None, target: float, z: float = 1.645) -> bool:
    """``share`` of ``n`` pairs is below ``target`` beyond its sampling noise: the upper end of its one-sided
    95% Wilson interval is under the target (a bin of 100 pairs at 89% against 90% is noise, not a miss).
    Without a count, the share itself is compared."""
    if n is None:
        return share < target
    centre = share + z * z / (2 * n)
    spread = z * math.sqrt(share * (1 - share) / n + z * z / (4 * n * n))
    return (centre + spread) / (1 + z * z / n) < target


@torch.no_grad()
def subgoal_chain(
    policy,
    start_xy: np.ndarray,
    goal_xy: np.ndarray,
    *,
    observation_fn: Callable[[torch.Tensor], torch.Tensor] = pointmaze_observation,
    max_hops: int = 30,
    reach: float = 0.5,
    seed: int = 0,
) -> np.ndarray:
    """Follow pi_h from ``start`` toward ``goal`` by jumping to each proposed subgoal."""
    gen = torch.Generator().manual_seed(seed)
    xy = torch.as_tensor(start_xy, dtype=torch.float32).reshape(1, 2)
    g = torch.as_tensor(goal_xy, dtype=torch.float32).reshape(1, 2)
    chain = [xy[0].numpy()]
    for _ in range(max_hops):
        xy = one_subgoal(policy, observation_fn(xy), g, xy, generator=gen)
        chain.append(xy[0].numpy())
        if torch.linalg.vector_norm(xy - g) < reach:
            break
    return np.stack(chain)


@torch.no_grad()
def task_chains(
    policy,
    layout: MazeLayout,
    *,
    observation_fn: Callable[[torch.Tensor], torch.Tensor] = pointmaze_observation,
    draws: int = 10,
    max_hops: int = 60,
    seed: int = 0,
) -> dict:
    """pi_h's subgoal chains (:func:`subgoal_chain`) from each of ``layout.eval_tasks``' starts, ``draws`` per
    task, all advanced together.

    A chain is *solved* when it comes within half a cell of the goal in ``max_hops`` jumps. It takes a
    *shortcut* when one jump between two of its positions in free space (a subgoal inside a wall is skipped:
    the next free one is measured from the last) is longer by maze distance than twice its straight line plus a
    cell: it crosses a wall, which the agent cannot follow (a jump that cuts a corner, through a wall cell's
    edge, is at most about 1.4 times longer by maze distance; PointMaze large's wall crossings were 3.5-8 times).
    It is *valid* when solved without a shortcut. An unsolved chain has stalled (pi_h proposes s itself, a fixed
    point of the chain) or wandered.
    Returns the shares over all chains and per task, and each task's first chain (``paths``, for plots).
    """
    tasks = layout.eval_tasks
    starts = np.stack([layout.cell_center(t.start) for t in tasks])
    goals = np.stack([layout.cell_center(t.goal) for t in tasks])
    xy, g = np.repeat(starts, draws, 0), np.repeat(goals, draws, 0)
    last_free = xy.copy()  # the chain's last position in free space
    solved = np.zeros(len(xy), dtype=bool)
    shortcut = np.zeros(len(xy), dtype=bool)
    hops = np.full(len(xy), max_hops)
    path = [xy]
    gen, g_t = torch.Generator().manual_seed(seed), torch.as_tensor(g, dtype=torch.float32)
    for hop in range(max_hops):
        if solved.all():
            break
        s_t = torch.as_tensor(xy, dtype=torch.float32)
        nxt = one_subgoal(policy, observation_fn(s_t), g_t, s_t, generator=gen).numpy().astype(np.float64)
        active = ~solved
        free = active & layout.is_free(nxt)
        if free.any():
            euclid = np.linalg.norm(nxt[free] - last_free[free], axis=-1)
            maze = layout.geodesic_distance(last_free[free], nxt[free])
            shortcut[free] |= maze > 2 * euclid + layout.scaling
            last_free[free] = nxt[free]
        xy = np.where(active[:, None], nxt, xy)
        path.append(xy)
        arrived = active & (np.linalg.norm(xy - g, axis=-1) < 0.5 * layout.scaling)
        hops[arrived] = hop + 1
        solved |= arrived
    valid = solved & ~shortcut
    chains = np.stack(path, 1)[::draws]  # each task's first chain, cut where it arrived
    per_task = []
    for i, t in enumerate(tasks):
        rows = slice(i * draws, (i + 1) * draws)
        per_task.append({"task": i, "start": list(t.start), "goal": list(t.goal), "solved": float(solved[rows].mean()),
                         "shortcut": float(shortcut[rows].mean()), "valid": float(valid[rows].mean())})
    return {
        "chain_valid": float(valid.mean()),
        "chain_solved": float(solved.mean()),
        "chain_hops": float(hops[solved].mean()) if solved.any() else None,
        "chain_by_task": per_task,
        "paths": [chains[i, : hops[i * draws] + 1].tolist() for i in range(len(tasks))],
    }


@torch.no_grad()
def value_image(
    value_fn,
    layout: MazeLayout,
    goal_xy: np.ndarray,
    *,
    res: int = 8,
    observation_fn: Callable[[torch.Tensor], torch.Tensor] = pointmaze_observation,
) -> tuple[np.ndarray, tuple[float, float, float, float]]:
    """V(., goal) on ``res x res`` points per maze cell: an image (row 0 at the maze's top, NaN in walls)
    and its ``imshow`` extent.

    One image tiles the maze exactly; square scatter markers (sized in points) leave gaps or
    overlap depending on the maze's size on the page.
    """
    rows, cols = layout.n_rows * res, layout.n_cols * res
    half_w, half_h = layout.n_cols * layout.scaling / 2, layout.n_rows * layout.scaling / 2
    xs = (np.arange(cols) + 0.5) / cols * 2 * half_w - half_w
    ys = half_h - (np.arange(rows) + 0.5) / rows * 2 * half_h
    points = np.stack(np.meshgrid(xs, ys), axis=-1).reshape(-1, 2)
    free = layout.is_free(points)
    p = torch.as_tensor(points[free], dtype=torch.float32)
    g = torch.as_tensor(goal_xy, dtype=torch.float32).reshape(1, 2).expand(len(p), 2)
    image = np.full(rows * cols, np.nan)
    image[free] = value_fn(TensorDict({"observation": observation_fn(p), "goal": g}, [len(p)])).reshape(-1).numpy()
    return image.reshape(rows, cols), (-half_w, half_w, -half_h, half_h)


@torch.no_grad()
def plot_offline_diagnostics(
    value_fn,
    policy,
    layout: MazeLayout,
    spearman: dict,
    path: str | Path,
    title: str = "",
    observation_fn: Callable[[torch.Tensor], torch.Tensor] = pointmaze_observation,
    quality: dict | None = None,
    chains: dict | None = None,
) -> Path:
    """-V against the geodesic distance, V(., g_eval) as a heatmap with the subgoal chain over the maze and,
    given :func:`subgoal_quality`'s result, the subgoals' shares (closer, reachable) by distance. Given
    :func:`task_chains`' result, every task's chain is drawn (with its share valid) instead of task 0's."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from torchrl_egrpo.data.summary import draw_maze

    task = layout.eval_tasks[0]
    start, goal = layout.cell_center(task.start), layout.cell_center(task.goal)
    bins = (quality or {}).get("subgoal_closer_by_distance") or []
    fig, axes = plt.subplots(1, 3 if bins else 2, figsize=(16 if bins else 11, 4.5), dpi=110)
    ax = axes[0]
    ax.scatter(spearman["_dist"], -spearman["_v"], s=2, alpha=0.3)
    ax.set_xlabel("geodesic distance d(s, g)")
    ax.set_ylabel("-V(s, g)")
    ax.set_title(f"Spearman rho = {spearman['value_spearman']:.3f}")
    ax = axes[1]
    draw_maze(ax, layout)
    image, extent = value_image(value_fn, layout, goal, observation_fn=observation_fn)
    sc = ax.imshow(image, extent=extent, origin="upper", cmap="viridis", interpolation="nearest")
    fig.colorbar(sc, ax=ax, label="V(s, g_eval)")
    if chains is None:
        chain = subgoal_chain(policy, start, goal, observation_fn=observation_fn, reach=0.5 * layout.scaling)
        ax.plot(chain[:, 0], chain[:, 1], "-o", c="tab:red", ms=3, lw=1, label="subgoal chain")
    else:
        for i, (xy, row) in enumerate(zip(chains["paths"], chains["chain_by_task"])):
            c = np.asarray(xy)
            ax.plot(c[:, 0], c[:, 1], "-o", c=f"C{i % 10}", ms=2, lw=1, label=f"task {i}: {row['valid']:.0%} valid")
    ax.scatter(*start, marker="o", s=90, c="tab:orange", edgecolors="k", zorder=5, label="eval start")
    ax.scatter(*goal, marker="*", s=160, c="tab:orange", edgecolors="k", zorder=5, label="eval goal")
    if chains is None:
        ax.legend(loc="upper right", fontsize=6)
        ax.set_title("V(., g) and pi_h's subgoal chain")
    else:  # one entry per task: below the maze, not over it
        ax.legend(loc="upper center", bbox_to_anchor=(0.5, -0.01), ncol=3, fontsize=6, frameon=False)
        ax.set_title("V(., g of task 0), pi_h's chains from each task's start", fontsize=10)
    if bins:
        _plot_quality_by_distance(axes[2], bins)
    fig.suptitle(title, fontsize=9)
    fig.tight_layout()
    path = Path(path)
    fig.savefig(path)
    plt.close(fig)
    return path


def _plot_quality_by_distance(ax, bins: list[dict]) -> None:
    """The subgoals' shares per distance bin (closer, and reachable when measured) against the 90% target."""
    x = np.arange(len(bins))
    shares = [k for k in ("closer", "reachable", "reachable_closer") if k in bins[0]]
    width = 0.8 / len(shares)
    for i, key in enumerate(shares):
        ax.bar(x + (i - (len(shares) - 1) / 2) * width, [b[key] for b in bins], width, label=key.replace("_", " and "))
    ax.axhline(0.9, c="k", lw=0.7, ls=":")
    ax.set_xticks(x, [f"{b['from']:g}+" if b["to"] is None else f"{b['from']:g}-{b['to']:g}" for b in bins])
    ax.set_xlabel("maze distance d(s, g)")
    ax.set_ylim(0, 1.2)
    ax.set_yticks(np.linspace(0, 1, 6))
    ax.set_title("pi_h's subgoals by distance (target 90%)")
    ax.legend(loc="upper center", ncol=len(shares), fontsize=7)


@torch.no_grad()
def goal_space_diagnostics(
    value_fn: Callable[[TensorDict], torch.Tensor],
    policy,
    observations: torch.Tensor,
    achieved_goals: torch.Tensor,
    *,
    n_pairs: int = 4000,
    seed: int = 0,
) -> dict:
    """The maze checks for tasks without a maze (Fetch): Euclidean goal-space distance as the reference.

    Pairs are dataset states ``s`` and goals ``g`` that other dataset states
    achieved. ``value_spearman``: Spearman rho between -V(s, g) and
    ``||achieved_goal(s) - g||``, the distance the task's success is measured
    in (exact for a free gripper, FetchReach; a lower bound of the effort for
    moving an object). ``subgoal_closer``: the share of pi_h's subgoals (as the
    online stage gets them, :func:`one_subgoal`) closer to g than ``achieved_goal(s)`` is.
    """
    from scipy.stats import spearmanr

    g = torch.Generator().manual_seed(seed)
    n = observations.shape[0]
    i, j = torch.randint(n, (n_pairs,), generator=g), torch.randint(n, (n_pairs,), generator=g)
    s, ag, goal = observations[i], achieved_goals[i], achieved_goals[j]
    dist = torch.linalg.vector_norm(ag - goal, dim=-1)
    v = value_fn(TensorDict({"observation": s, "goal": goal}, [n_pairs])).reshape(-1)
    half = max(n_pairs // 2, 1)
    sub = one_subgoal(policy, s[:half], goal[:half], ag[:half], generator=torch.Generator().manual_seed(seed + 1))
    closer = torch.linalg.vector_norm(sub - goal[:half], dim=-1) < dist[:half]
    return {
        "value_spearman": float(spearmanr(-v.numpy(), dist.numpy()).statistic),
        "subgoal_closer": float(closer.float().mean()),
        "n_pairs": n_pairs,
    }


__all__ += ["goal_space_diagnostics"]
