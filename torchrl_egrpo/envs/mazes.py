"""Maze layouts and exact cell-graph geometry for PointMaze (and, later, AntMaze).

A :class:`MazeLayout` wraps a gymnasium-robotics ``maze_map`` (``1`` = wall,
anything else = free; ``"r"``/``"g"``/``"c"`` cells are free) and precomputes,
once, the all-pairs shortest-path distances over the 4-connected free cells by
breadth-first search. Everything the data layer and the diagnostics need is a
table lookup afterwards:

* ``cell_of(xy)`` / ``cell_center(cell)``: the same convention as
  ``gymnasium_robotics.envs.maze.maze_v4.Maze`` (x grows with the column, y
  decreases with the row, the map is centred on the origin).
* ``next_hop[c, g]``: the neighbour of cell ``c`` on a shortest path to ``g``
  (the waypoint planner of the dataset generator).
* ``geodesic_distance(xy_a, xy_b)``: maze distance between continuous points
  (cell-graph distance between their cells, in world units, plus the in-cell
  offsets to the entry cell centres); this is what "true distance" means in
  the value diagnostics.

The built-in maps are ``umaze``, ``medium`` and ``large`` (D4RL / gymnasium-
robotics), ``giant`` (OGBench's giant maze) and ``ultra`` (the 12 x 16
'ultra' maze of Jiang et al. 2022, used for antmaze-ultra by EGR-PO). Any
other ``maze_map`` works through ``MazeLayout(maze_map)``.
"""

from __future__ import annotations

import math
from collections import deque
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

_W = 1  # wall marker in gymnasium-robotics maps

UMAZE = [
    [1, 1, 1, 1, 1],
    [1, 0, 0, 0, 1],
    [1, 1, 1, 0, 1],
    [1, 0, 0, 0, 1],
    [1, 1, 1, 1, 1],
]

MEDIUM = [
    [1, 1, 1, 1, 1, 1, 1, 1],
    [1, 0, 0, 1, 1, 0, 0, 1],
    [1, 0, 0, 1, 0, 0, 0, 1],
    [1, 1, 0, 0, 0, 1, 1, 1],
    [1, 0, 0, 1, 0, 0, 0, 1],
    [1, 0, 1, 0, 0, 1, 0, 1],
    [1, 0, 0, 0, 1, 0, 0, 1],
    [1, 1, 1, 1, 1, 1, 1, 1],
]

LARGE = [
    [1, 1, 1, 1, 1, 1, 1, 1, 1, 1, 1, 1],
    [1, 0, 0, 0, 0, 1, 0, 0, 0, 0, 0, 1],
    [1, 0, 1, 1, 0, 1, 0, 1, 0, 1, 0, 1],
    [1, 0, 0, 0, 0, 0, 0, 1, 0, 0, 0, 1],
    [1, 0, 1, 1, 1, 1, 0, 1, 1, 1, 0, 1],
    [1, 0, 0, 1, 0, 1, 0, 0, 0, 0, 0, 1],
    [1, 1, 0, 1, 0, 1, 0, 1, 0, 1, 1, 1],
    [1, 0, 0, 1, 0, 0, 0, 1, 0, 0, 0, 1],
    [1, 1, 1, 1, 1, 1, 1, 1, 1, 1, 1, 1],
]

# OGBench `giant` maze (Park et al. 2024), 12 x 16 cells.
GIANT = [
    [1, 1, 1, 1, 1, 1, 1, 1, 1, 1, 1, 1, 1, 1, 1, 1],
    [1, 0, 1, 0, 0, 0, 0, 0, 0, 1, 1, 0, 0, 0, 0, 1],
    [1, 0, 1, 0, 1, 1, 0, 1, 0, 1, 0, 0, 1, 1, 0, 1],
    [1, 0, 0, 0, 1, 0, 0, 1, 0, 0, 0, 1, 0, 0, 0, 1],
    [1, 0, 1, 1, 1, 0, 1, 1, 1, 1, 1, 1, 0, 1, 0, 1],
    [1, 0, 0, 0, 1, 0, 0, 0, 1, 0, 0, 0, 0, 1, 0, 1],
    [1, 1, 1, 0, 1, 0, 1, 0, 0, 1, 0, 1, 0, 1, 1, 1],
    [1, 0, 0, 0, 1, 0, 0, 1, 0, 0, 0, 1, 0, 0, 0, 1],
    [1, 0, 1, 0, 1, 0, 1, 1, 1, 1, 1, 1, 0, 1, 0, 1],
    [1, 0, 1, 1, 1, 0, 0, 0, 1, 0, 0, 0, 1, 1, 0, 1],
    [1, 0, 0, 0, 0, 0, 1, 0, 0, 0, 1, 0, 0, 0, 0, 1],
    [1, 1, 1, 1, 1, 1, 1, 1, 1, 1, 1, 1, 1, 1, 1, 1],
]


def _from_ascii(rows: Sequence[str]) -> list[list[int]]:
    return [[1 if ch == "#" else 0 for ch in row] for row in rows]


# The 'ultra' maze of Jiang et al. 2022 (TAP), 12 x 16 cells, twice the free
# area of `large`; its far corner (10, 14) is the evaluation goal.
ULTRA = _from_ascii(
    [
        "################",
        "#OOOOOOO#OOOOOO#",
        "#O###O#O#O##O#O#",
        "#O###O#OOOO#O#O#",
        "#OOO#O##O###O#O#",
        "#O#OOO#OOOOOOOO#",
        "#OOO#OOO#O###O##",
        "#O#O###O#OOO#O##",
        "#OOOOOOO#O#OOOO#",
        "##O##O#OOO####O#",
        "##O#OO#O#OOOOOO#",
        "################",
    ]
)


@dataclass(frozen=True)
class MazeTask:
    """An evaluation task: start cell and goal cell as (row, col)."""

    start: tuple[int, int]
    goal: tuple[int, int]


# Hard, long-horizon evaluation tasks (D4RL antmaze / maze2d conventions, OGBench's tasks, and
# the far corner for ultra). AntMaze evaluates the first task of each maze only (D4RL's goal).
_EVAL_TASKS = {
    "umaze": [MazeTask((3, 1), (1, 1))],
    # OGBench's five evaluation tasks per maze (task1 is D4RL's): several, because a constant
    # diagonal push already solves task1 of medium and large most of the time (BENCHMARKS.md).
    "medium": [
        MazeTask((1, 1), (6, 6)),
        MazeTask((6, 1), (1, 6)),
        MazeTask((5, 3), (4, 2)),
        MazeTask((6, 5), (6, 1)),
        MazeTask((2, 6), (1, 1)),
    ],
    "large": [
        MazeTask((1, 1), (7, 10)),
        MazeTask((5, 4), (7, 1)),
        MazeTask((7, 4), (1, 10)),
        MazeTask((3, 8), (5, 4)),
        MazeTask((1, 1), (5, 4)),
    ],
    # OGBench's five on its giant maze (task1 first).
    "giant": [
        MazeTask((1, 1), (10, 14)),
        MazeTask((1, 14), (10, 1)),
        MazeTask((8, 14), (1, 1)),
        MazeTask((8, 3), (5, 12)),
        MazeTask((5, 9), (3, 8)),
    ],
    # TAP's far corner first (a constant push down-right solves it 6 times in 10), then four of
    # ours, 14-21 cells of corridor long, that none of the 8 constant pushes solves (BENCHMARKS.md).
    "ultra": [
        MazeTask((1, 1), (10, 14)),
        MazeTask((1, 14), (10, 2)),
        MazeTask((8, 14), (1, 1)),
        MazeTask((8, 1), (3, 10)),
        MazeTask((6, 13), (10, 4)),
    ],
}

# Fixed goal cells of the `play` variant: the `G` cells of gymnasium-robotics'
# *_DIVERSE_G maps where they exist; the dead ends of the maze otherwise.
_PLAY_GOALS = {
    "medium": [(2, 6), (5, 1), (6, 5)],
    "large": [(1, 6), (3, 5), (3, 10), (5, 2), (7, 4), (7, 6), (7, 9)],
}

MAZE_MAPS = {"umaze": UMAZE, "medium": MEDIUM, "large": LARGE, "giant": GIANT, "ultra": ULTRA}


class MazeLayout:
    """Cell geometry and exact shortest paths of a maze map.

    Args:
        maze_map: rows of cells, ``1`` for a wall, anything else free.
        scaling: world size of one cell (PointMaze: 1.0, AntMaze: 4.0).
        name: a label for messages and plots.
        eval_tasks: evaluation (start, goal) cell pairs; default: the
            registered tasks for built-in maps, else the farthest pair.
        play_goal_cells: fixed goal cells for the ``play`` data variant.

    Example:
        >>> layout = MazeLayout.from_name("umaze")
        >>> layout.cell_distance[layout.cell_index[(3, 1)], layout.cell_index[(1, 1)]]
        6
    """

    def __init__(
        self,
        maze_map: Sequence[Sequence[int | str]],
        *,
        scaling: float = 1.0,
        name: str = "custom",
        eval_tasks: Sequence[MazeTask] | None = None,
        play_goal_cells: Sequence[tuple[int, int]] | None = None,
    ):
        grid = np.array([[c == _W or c == str(_W) for c in row] for row in maze_map], dtype=bool)
        if grid.ndim != 2 or grid.size == 0:
            raise ValueError(f"maze_map must be a non-empty list of equal-length rows, got {maze_map!r}")
        if scaling <= 0:
            raise ValueError(f"maze scaling must be positive, got {scaling}")
        self.name = name
        self.maze_map = [[int(c) if str(c) in ("0", "1") else c for c in row] for row in maze_map]
        self.walls = grid
        self.scaling = float(scaling)
        self.n_rows, self.n_cols = grid.shape
        self.free_cells = [tuple(int(v) for v in rc) for rc in np.argwhere(~grid)]
        if len(self.free_cells) < 2:
            raise ValueError(f"maze {name!r} needs at least two free cells")
        self.cell_index = {c: i for i, c in enumerate(self.free_cells)}
        # -1 for walls: lets vectorised lookups detect positions inside walls.
        self._index_grid = np.full(grid.shape, -1, dtype=np.int64)
        for i, (r, c) in enumerate(self.free_cells):
            self._index_grid[r, c] = i
        self.cell_distance, self.next_hop = self._all_pairs_bfs()
        if (self.cell_distance < 0).any():
            raise ValueError(f"maze {name!r} has free cells that cannot reach each other")
        self.centers = np.array([self.cell_center(c) for c in self.free_cells])
        self.eval_tasks = list(eval_tasks) if eval_tasks else [self._farthest_pair()]
        for task in self.eval_tasks:
            for cell in (task.start, task.goal):
                self._check_free(cell)
        if play_goal_cells is None:
            play_goal_cells = self.dead_ends() or [t.goal for t in self.eval_tasks]
        self.play_goal_cells = [tuple(c) for c in play_goal_cells]
        for cell in self.play_goal_cells:
            self._check_free(cell)

    @classmethod
    def from_name(cls, name: str, maze_map: Sequence[Sequence[int | str]] | None = None, **kwargs) -> MazeLayout:
        """A built-in map by name, or ``maze_map`` labelled ``name``."""
        if maze_map is None:
            if name not in MAZE_MAPS:
                raise ValueError(f"unknown maze {name!r}; built-in mazes: {sorted(MAZE_MAPS)} (or pass maze_map)")
            maze_map = MAZE_MAPS[name]
            kwargs.setdefault("eval_tasks", _EVAL_TASKS.get(name))
            kwargs.setdefault("play_goal_cells", _PLAY_GOALS.get(name))
        return cls(maze_map, name=name, **kwargs)

    # ----------------------------------------------------------------- geometry
    def _check_free(self, cell) -> None:
        cell = tuple(cell)
        if cell not in self.cell_index:
            raise ValueError(f"cell {cell} of maze {self.name!r} is a wall or outside the map")

    @property
    def num_free_cells(self) -> int:
        return len(self.free_cells)

    def cell_center(self, cell) -> np.ndarray:
        r, c = cell
        x = (c + 0.5) * self.scaling - self.n_cols / 2 * self.scaling
        y = self.n_rows / 2 * self.scaling - (r + 0.5) * self.scaling
        return np.array([x, y])

    def rowcol_of(self, xy) -> np.ndarray:
        """(row, col) integer arrays of positions ``xy[..., :2]`` (not clipped)."""
        xy = np.asarray(xy, dtype=np.float64)
        row = np.floor((self.n_rows / 2 * self.scaling - xy[..., 1]) / self.scaling).astype(np.int64)
        col = np.floor((xy[..., 0] + self.n_cols / 2 * self.scaling) / self.scaling).astype(np.int64)
        return np.stack([row, col], axis=-1)

    def cell_ids(self, xy) -> np.ndarray:
        """Free-cell index of each position; -1 inside a wall or off the map."""
        rc = self.rowcol_of(xy)
        r, c = rc[..., 0], rc[..., 1]
        inside = (r >= 0) & (r < self.n_rows) & (c >= 0) & (c < self.n_cols)
        out = np.full(r.shape, -1, dtype=np.int64)
        out[inside] = self._index_grid[r[inside], c[inside]]
        return out

    def is_free(self, xy) -> np.ndarray:
        return self.cell_ids(xy) >= 0

    def neighbours(self, i: int) -> list[int]:
        r, c = self.free_cells[i]
        out = []
        for dr, dc in ((-1, 0), (1, 0), (0, -1), (0, 1)):
            j = self.cell_index.get((r + dr, c + dc))
            if j is not None:
                out.append(j)
        return out

    def _all_pairs_bfs(self) -> tuple[np.ndarray, np.ndarray]:
        n = len(self.free_cells)
        dist = np.full((n, n), -1, dtype=np.int64)
        neighbours = [self.neighbours(i) for i in range(n)]
        for src in range(n):
            dist[src, src] = 0
            queue = deque([src])
            while queue:
                u = queue.popleft()
                for v in neighbours[u]:
                    if dist[src, v] < 0:
                        dist[src, v] = dist[src, u] + 1
                        queue.append(v)
        # next_hop[c, g]: first neighbour of c (fixed N, S, W, E order) one step closer to g.
        next_hop = np.arange(n)[:, None].repeat(n, axis=1)
        for c in range(n):
            for g in range(n):
                if c == g:
                    continue
                for v in neighbours[c]:
                    if dist[v, g] == dist[c, g] - 1:
                        next_hop[c, g] = v
                        break
        return dist, next_hop

    def _farthest_pair(self) -> MazeTask:
        i, j = np.unravel_index(np.argmax(self.cell_distance), self.cell_distance.shape)
        return MazeTask(self.free_cells[i], self.free_cells[j])

    @property
    def diameter(self) -> int:
        """The longest shortest path between two free cells, in cells (umaze 6, medium 11, large 19, ultra 22,
        giant 31)."""
        return int(self.cell_distance.max())

    def dead_ends(self) -> list[tuple[int, int]]:
        return [c for i, c in enumerate(self.free_cells) if len(self.neighbours(i)) == 1]

    def shortest_path(self, start, goal) -> list[tuple[int, int]]:
        """Cells of a shortest path from ``start`` to ``goal`` (both included)."""
        self._check_free(start)
        self._check_free(goal)
        i, g = self.cell_index[tuple(start)], self.cell_index[tuple(goal)]
        path = [i]
        while path[-1] != g:
            path.append(int(self.next_hop[path[-1], g]))
        return [self.free_cells[k] for k in path]

    def geodesic_distance(self, xy_a, xy_b) -> np.ndarray:
        """Maze (shortest-path) distance between positions, broadcast over batches.

        Within one cell it is the Euclidean distance; otherwise the cell-graph
        distance (in world units) between the two cells' centres, corrected by
        each point's offset from its cell centre along the path. Positions in
        walls raise ``ValueError``.
        """
        xy_a, xy_b = np.broadcast_arrays(np.asarray(xy_a, float)[..., :2], np.asarray(xy_b, float)[..., :2])
        ca, cb = self.cell_ids(xy_a), self.cell_ids(xy_b)
        if (ca < 0).any() or (cb < 0).any():
            raise ValueError(f"geodesic_distance: some positions lie in walls or off maze {self.name!r}")
        hops = self.cell_distance[ca, cb] * self.scaling
        # Offsets: distance of each endpoint to its cell centre projected on the
        # exit direction is what a shortest path saves or adds; the centre-to-
        # centre distance plus the exact offsets to the first/last waypoint is a
        # tight, cheap approximation (exact up to the in-cell corner cut).
        na = self.next_hop[ca, cb]
        nb = self.next_hop[cb, ca]
        exit_a = self.centers[na] - self.centers[ca]
        exit_b = self.centers[nb] - self.centers[cb]
        off_a = np.einsum("...i,...i->...", xy_a - self.centers[ca], exit_a) / self.scaling
        off_b = np.einsum("...i,...i->...", xy_b - self.centers[cb], exit_b) / self.scaling
        between = hops - off_a - off_b
        same = ca == cb
        return np.where(same, np.linalg.norm(xy_a - xy_b, axis=-1), np.maximum(between, 0.0))

    def path_position(self, task: MazeTask | None = None) -> np.ndarray:
        """Each free cell's position in [0, 1] along the task's shortest path.

        A cell off the path takes the position of the path cell nearest to it
        (in maze distance; ties go to the later path cell). Used to split the
        maze into Begin / Medium / Goal regions for the coverage study.
        """
        task = task or self.eval_tasks[0]
        path = [self.cell_index[c] for c in self.shortest_path(task.start, task.goal)]
        d = self.cell_distance[:, path]  # (n_cells, len(path))
        nearest = len(path) - 1 - np.argmin(d[:, ::-1], axis=1)
        return nearest / max(len(path) - 1, 1)


def scaled_offline_defaults(layout: MazeLayout) -> dict:
    """Offline settings for a map of ``layout``'s size (its :attr:`~MazeLayout.diameter` D, in cells), for a
    map that has none measured: the cpu preset's update budget, pi_h's subgoal mode and V's discount.

    Both follow the settings measured on the built-in mazes (BENCHMARKS.md, offline stage): the cpu
    budget that met the quality targets grows as D^2 (umaze, D = 6: 5,000 updates; medium, D = 11:
    20,000; large, D = 19: 60,000; about 165 D^2), and subgoals as offsets from the achieved goal
    (``diff``) beat absolute ones from large's size on. So: ``165 D^2`` updates rounded up to
    thousands (at least 5,000; umaze's rule value is 6,000), and ``diff`` from D = 15. Fitted on
    PointMaze; a custom AntMaze map gets the same (its built-in maps took fewer updates, large 40k
    in ``abs``, and ``diff`` is not measured there). V's discount is 0.999 from D = 15 too, 0.99
    (the paper's) below: on large (D = 19) 0.999 was better offline in every distance bin and
    online (BENCHMARKS.md); a 0.99 value flattens beyond about 10 m of maze, and a longer map has
    more of its pairs there. (Giant, D = 31, gained offline too; ultra, D = 22, did not with ``abs``, and did
    with ``diff``.) pi_h's learning rate stays the paper's 3e-4: 1e-3 helped ultra at 20k updates (its cpu
    default, below the rule's budget), not at the rule's 80k (BENCHMARKS.md).
    """
    d = layout.diameter
    return {
        "cpu_pretrain_updates": max(5000, math.ceil(165 * d * d / 1000) * 1000),
        "subgoal_mode": "diff" if d >= 15 else "abs",
        "cpu_value_gamma": 0.999 if d >= 15 else 0.99,
        "cpu_policy_lr": 3e-4,
    }
