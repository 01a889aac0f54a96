"""The paper's analyses of why EGR-PO helps, as functions of a maze, visited states and a value (paper Sec. 5.3).

- :func:`importance_map`: each free half-cell's importance for a goal, from its maze distance: 100 at the
  goal, 0 at the farthest free half-cell (the left panel of the paper's coverage figure). Walls are not cells.
- :func:`weighted_coverage`: the mean importance of the states visited in each window of env steps (the
  paper's "weighted state coverage", every 1k steps).
- :func:`cell_coverage`: ExPLORe's coverage, the share of free cells with a visited state within half a cell
  of their centre, since the start of the run.
- :func:`value_spread_by_distance`: the standard deviation of V(., g) among states at the same maze distance
  from g, against that distance (the paper's value-error figure): what V tells apart far from the goal.
- :func:`gradient_field` and :func:`path_agreement`: the direction that raises a function of the state (V
  towards the goal, or r_g towards a subgoal), and the share of states where it points along the shortest
  path (within 45 degrees).

The official coverage script takes a running mean since step 0 and gives walls the goal's importance;
here each window is its own mean and only free cells count (``weighted_coverage``).
"""

from __future__ import annotations

from collections.abc import Callable
from pathlib import Path

import numpy as np
import torch
from tensordict import TensorDict

from torchrl_egrpo.envs.mazes import MazeLayout
from torchrl_egrpo.evaluation.diagnostics import one_subgoal, pointmaze_observation

# the four quarters of a cell, as offsets from its centre in cell units: the half-cell grid
_QUARTERS = np.array([[-0.25, 0.25], [0.25, 0.25], [-0.25, -0.25], [0.25, -0.25]])


def half_cell_grid(layout: MazeLayout) -> np.ndarray:
    """The centres of every free cell's four quarters, ``[4 * n_free_cells, 2]`` (cell ``i``'s are rows
    ``4 i .. 4 i + 3``: top-left, top-right, bottom-left, bottom-right)."""
    return (layout.centers[:, None, :] + _QUARTERS[None] * layout.scaling).reshape(-1, 2)


def half_cell_index(layout: MazeLayout, xy) -> np.ndarray:
    """The half-cell (a row of :func:`half_cell_grid`) each position lies in; -1 in a wall or off the map."""
    xy = np.asarray(xy, dtype=np.float64)[..., :2]
    cell = layout.cell_ids(xy)
    offset = xy - layout.centers[np.maximum(cell, 0)]
    quarter = (offset[..., 0] >= 0).astype(np.int64) + 2 * (offset[..., 1] < 0).astype(np.int64)
    return np.where(cell >= 0, 4 * cell + quarter, -1)


def importance_map(layout: MazeLayout, goal_xy) -> tuple[np.ndarray, np.ndarray]:
    """(points, importance): the half-cell grid and each point's importance for ``goal_xy``, its maze
    distance to the goal mapped linearly so that the goal's half-cell is 100 and the farthest one 0."""
    points = half_cell_grid(layout)
    goal_points = points[half_cell_index(layout, np.asarray(goal_xy, dtype=np.float64)[None])[0]]
    dist = layout.geodesic_distance(points, goal_points)
    far = dist.max()
    return points, 100.0 * (1.0 - dist / far) if far > 0 else np.full(len(points), 100.0)


def weighted_coverage(positions, env_steps, layout: MazeLayout, goal_xy, window: int = 1000) -> list[dict]:
    """The mean importance (:func:`importance_map`) of the states visited in each ``window`` of env steps.

    Args:
        positions: ``[N, >=2]`` visited positions (x, y first).
        env_steps: ``[N]`` the env step of each visit, counted from 1 (the first ``window`` steps are 1 to
            ``window``).
        goal_xy: one goal ``[2]`` for every visit, or each visit's own ``[N, >=2]`` (its episode's goal, on a
            benchmark whose episodes cycle through several tasks: each visit is weighed by its distance to
            the goal it was after). Each visit's goal counts as its cell's centre, as a task's goal does
            (gymnasium-robotics' reset jitters the goal within its cell).

    Returns one row per window that holds a visit: ``env_steps`` (the window's end), ``weighted_coverage``
    and ``visits``; positions in walls or off the map (a torso clipping a wall) are left out.
    """
    positions, env_steps = np.asarray(positions, dtype=np.float64), np.asarray(env_steps)
    goal_xy = np.asarray(goal_xy, dtype=np.float64)
    if positions.shape[0] != env_steps.shape[0]:
        raise ValueError(f"{positions.shape[0]} positions but {env_steps.shape[0]} env steps")
    if goal_xy.ndim == 2 and goal_xy.shape[0] != positions.shape[0]:
        raise ValueError(f"{positions.shape[0]} positions but {goal_xy.shape[0]} goals")
    if window < 1:
        raise ValueError(f"window must be >= 1, got {window}")
    cell = half_cell_index(layout, positions)
    if goal_xy.ndim == 1:
        weight = importance_map(layout, goal_xy)[1][cell]
    else:  # one importance map per goal cell (a maze has a handful of tasks)
        goal_cell = layout.cell_ids(goal_xy[:, :2])
        if (goal_cell < 0).any():
            raise ValueError(f"{int((goal_cell < 0).sum())} goals lie in a wall or off the map")
        weight = np.zeros(len(positions))
        for g in np.unique(goal_cell):  # the goal at its cell's centre, as one task's goal: the reset's noise
            weight[goal_cell == g] = importance_map(layout, layout.centers[g])[1][cell[goal_cell == g]]
    keep = cell >= 0
    window_of, value = (env_steps[keep] - 1) // window, weight[keep]
    return [{"env_steps": int((w + 1) * window), "weighted_coverage": float(value[window_of == w].mean()),
             "visits": int((window_of == w).sum())} for w in np.unique(window_of)]


def cell_coverage(positions, env_steps, layout: MazeLayout, every: int = 1000) -> list[dict]:
    """ExPLORe's coverage: the share of free cells whose centre has a visited state within half a cell
    (Euclidean), counting every state visited up to each multiple of ``every`` env steps."""
    positions, env_steps = np.asarray(positions, dtype=np.float64)[:, :2], np.asarray(env_steps)
    if positions.shape[0] != env_steps.shape[0]:
        raise ValueError(f"{positions.shape[0]} positions but {env_steps.shape[0]} env steps")
    if every < 1:
        raise ValueError(f"every must be >= 1, got {every}")
    first = np.full(len(layout.free_cells), np.inf)  # the first env step a state came near each cell's centre
    for start in range(0, len(positions), 4096):  # chunks: [chunk, cells] distances at a time
        near = np.linalg.norm(positions[start : start + 4096, None] - layout.centers[None], axis=-1)
        near = near <= 0.5 * layout.scaling
        steps = np.where(near, env_steps[start : start + 4096, None], np.inf).min(0)
        first = np.minimum(first, steps)
    last = int(env_steps.max()) if len(env_steps) else 0
    ends = np.arange(every, last + every, every)
    return [{"env_steps": int(e), "cell_coverage": float((first <= e).mean())} for e in ends]


def value_spread_by_distance(values, distances, bin_width: float, smooth: int = 10) -> list[dict]:
    """The standard deviation of ``values`` among states whose maze distance to the goal falls in the same
    ``bin_width`` bin, per bin (nearest first), and its moving average over ``smooth`` bins (the paper's
    10-point smoothing; the average over the bins there are near each end).

    Rows: ``distance`` (the bin's centre), ``std``, ``std_smoothed``, ``mean`` and ``count``; bins with
    fewer than two states have no spread and are left out.
    """
    values, distances = np.asarray(values, dtype=np.float64).ravel(), np.asarray(distances, dtype=np.float64).ravel()
    if values.shape != distances.shape:
        raise ValueError(f"{values.size} values but {distances.size} distances")
    if not bin_width > 0 or smooth < 1:
        raise ValueError(f"bin_width must be > 0 and smooth >= 1, got {bin_width} and {smooth}")
    bins = np.floor(distances / bin_width).astype(np.int64)
    rows = []
    for b in np.unique(bins):
        v = values[bins == b]
        if v.size >= 2:
            rows.append({"distance": (b + 0.5) * bin_width, "std": float(v.std()), "mean": float(v.mean()),
                         "count": int(v.size)})
    stds = np.array([r["std"] for r in rows])
    for i, row in enumerate(rows):  # centred window of `smooth` bins, cut at the ends
        lo = max(0, i - smooth // 2)
        row["std_smoothed"] = float(stds[lo : lo + smooth].mean()) if smooth > 1 else row["std"]
    return rows


def gradient_field(fn: Callable, points, eps: float = 1e-2, goals=None) -> np.ndarray:
    """The direction that raises ``fn`` at each point, by central differences in x and y: ``[N, 2]``.

    ``fn`` maps ``[M, 2]`` positions to ``[M]`` values (V(., g) with the other state entries at rest); with
    ``goals`` (``[N, d]``, one per point: pi_h's subgoal from that point) it is called as ``fn(positions,
    goals)``, each point's goal held fixed while its position moves.
    """
    points = np.asarray(points, dtype=np.float64)
    steps = np.eye(2) * eps
    shifted = np.concatenate([points + steps[0], points - steps[0], points + steps[1], points - steps[1]])
    out = fn(shifted) if goals is None else fn(shifted, np.tile(np.asarray(goals), (4, 1)))
    v = np.asarray(out, dtype=np.float64).reshape(4, len(points))
    return np.stack([v[0] - v[1], v[2] - v[3]], -1) / (2 * eps)


def path_directions(layout: MazeLayout, points, goal_xy) -> np.ndarray:
    """Unit vectors along the shortest path to ``goal_xy``: towards the next cell's centre on it, or
    towards the goal itself in the goal's cell. ``[N, 2]``; zero at the goal."""
    points = np.asarray(points, dtype=np.float64)[:, :2]
    goal = np.asarray(goal_xy, dtype=np.float64)[:2]
    cell, goal_cell = layout.cell_ids(points), int(layout.cell_ids(goal[None])[0])
    if (cell < 0).any() or goal_cell < 0:
        raise ValueError("path_directions: points and goal must lie in free cells")
    target = np.where((cell == goal_cell)[:, None], goal[None], layout.centers[layout.next_hop[cell, goal_cell]])
    d = target - points
    norm = np.linalg.norm(d, axis=-1, keepdims=True)
    return np.divide(d, norm, out=np.zeros_like(d), where=norm > 0)


def path_agreement(arrows, points, layout: MazeLayout, goal_xy, max_degrees: float = 45.0) -> float:
    """The share of ``points`` whose arrow points along the shortest path to ``goal_xy`` (within
    ``max_degrees``); a zero arrow agrees with nothing."""
    arrows = np.asarray(arrows, dtype=np.float64)
    path = path_directions(layout, points, goal_xy)
    norm = np.linalg.norm(arrows, axis=-1)
    cos = np.einsum("ni,ni->n", arrows, path) / np.where(norm > 0, norm, 1.0)
    return float(((norm > 0) & (cos >= np.cos(np.radians(max_degrees)))).mean())


# ---------------------------------------------------------------- an offline stage's V and pi_h
def value_of(value_fn, observation_fn: Callable = pointmaze_observation) -> Callable:
    """``f(positions [M, 2], goals [M, 2] or [2]) -> V [M]``: a stage's ``value`` (a TensorDict of
    ``observation`` and ``goal`` in, V out) on at-rest states at the positions."""

    @torch.no_grad()
    def f(xy, goals) -> np.ndarray:
        xy = torch.as_tensor(np.asarray(xy), dtype=torch.float32)
        g = torch.as_tensor(np.asarray(goals), dtype=torch.float32).reshape(-1, 2).expand(len(xy), 2)
        td = TensorDict({"observation": observation_fn(xy), "goal": g}, [len(xy)])
        return value_fn(td).reshape(-1).numpy()

    return f


def value_error(value_fn, layout: MazeLayout, goal_xy, *, observation_fn: Callable = pointmaze_observation,
                smooth: int = 10) -> list[dict]:
    """:func:`value_spread_by_distance` of V(., goal) on the half-cell grid (at-rest states), grouped by the
    states' maze distance to the goal at half-cell resolution."""
    points = half_cell_grid(layout)
    values = value_of(value_fn, observation_fn)(points, goal_xy)
    dist = layout.geodesic_distance(points, np.asarray(goal_xy, dtype=np.float64))
    return value_spread_by_distance(values, dist, bin_width=0.5 * layout.scaling, smooth=smooth)


def guidance_fields(value_fn, policy, layout: MazeLayout, goal_xy, *, observation_fn: Callable = pointmaze_observation,
                    seed: int = 0, eps: float | None = None) -> dict:
    """The two guidance fields on the half-cell grid, for the final goal ``goal_xy``:

    - ``without``: the direction that raises V(., g), guidance from the final goal alone;
    - ``with``: the direction that raises V(., g_sub), g_sub = pi_h(s, g) from each state s (one draw of
      the stage's subgoal, from ``seed``): what raises the exploration reward r_g = tanh(0.5 (V(s', g_sub) -
      V(s, g_sub))) in s'.

    Returns the ``points``, both fields, the ``subgoals`` and each field's ``agreement`` with the shortest
    path to the goal (:func:`path_agreement`).
    """
    points = half_cell_grid(layout)
    goal = np.asarray(goal_xy, dtype=np.float64)
    v = value_of(value_fn, observation_fn)
    eps = 0.01 * layout.scaling if eps is None else eps
    xy = torch.as_tensor(points, dtype=torch.float32)
    g = torch.as_tensor(goal, dtype=torch.float32).reshape(1, 2).expand(len(xy), 2)
    gen = torch.Generator().manual_seed(seed)
    with torch.no_grad():
        subgoals = one_subgoal(policy, observation_fn(xy), g, xy, generator=gen).numpy()
    without = gradient_field(lambda p: v(p, goal), points, eps)
    with_sub = gradient_field(v, points, eps, goals=subgoals)
    return {
        "points": points, "without": without, "with": with_sub, "subgoals": subgoals,
        "agreement": {"without": path_agreement(without, points, layout, goal),
                      "with": path_agreement(with_sub, points, layout, goal)},
    }


def plot_value_error(rows: list[dict], path: str | Path, title: str = "") -> Path:
    """The std of V(., g) within each maze-distance group (dots) and its smoothed curve against the distance."""
    from matplotlib.figure import Figure  # no pyplot: a notebook's backend stays as it is

    fig = Figure(figsize=(5.5, 3.6), dpi=110)
    ax = fig.subplots()
    d = [r["distance"] for r in rows]
    ax.scatter(d, [r["std"] for r in rows], s=8, alpha=0.4, label="std of V in the group")
    ax.plot(d, [r["std_smoothed"] for r in rows], c="tab:red", label="smoothed")
    ax.set(xlabel="maze distance to the goal", ylabel="std of V(s, g)", title=title)
    ax.grid(alpha=0.3)
    ax.legend(fontsize=7)
    fig.tight_layout()
    fig.savefig(path)
    return Path(path)


def plot_guidance(fields: dict, layout: MazeLayout, goal_xy, path: str | Path, title: str = "") -> Path:
    """The two fields of :func:`guidance_fields` as quiver plots over the maze, their agreement in the titles."""
    from matplotlib.figure import Figure  # no pyplot: a notebook's backend stays as it is

    from torchrl_egrpo.data.summary import draw_maze

    fig = Figure(figsize=(12, 5), dpi=110)
    axes = fig.subplots(1, 2)
    p = fields["points"]
    for ax, key, label in ((axes[0], "without", "grad V(., g): the final goal alone"),
                           (axes[1], "with", "grad V(., pi_h(s, g)): towards the subgoal")):
        draw_maze(ax, layout)
        a = fields[key]
        n = np.linalg.norm(a, axis=-1, keepdims=True)
        u = np.divide(a, n, out=np.zeros_like(a), where=n > 0)  # directions only: V's scale varies along the maze
        ax.quiver(p[:, 0], p[:, 1], u[:, 0], u[:, 1], angles="xy", scale_units="xy", scale=2.5 / layout.scaling,
                  width=0.004, color="tab:blue")
        ax.scatter(*np.asarray(goal_xy)[:2], marker="*", s=200, c="tab:orange", edgecolors="k", zorder=5)
        ax.set_title(f"{label}\nalong the shortest path (45 deg): {fields['agreement'][key]:.0%}", fontsize=9)
    fig.suptitle(title, fontsize=9)
    fig.tight_layout(rect=(0, 0, 1, 0.95))  # room for the title above the panels' own
    fig.savefig(path)
    return Path(path)


__all__ = [
    "cell_coverage",
    "guidance_fields",
    "plot_guidance",
    "plot_value_error",
    "value_error",
    "value_of",
    "gradient_field",
    "half_cell_grid",
    "half_cell_index",
    "importance_map",
    "path_agreement",
    "path_directions",
    "value_spread_by_distance",
    "weighted_coverage",
]
