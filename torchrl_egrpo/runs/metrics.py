"""A run's metrics: ``metrics.csv`` rows (one per evaluation), running means of the update metrics, curve plots."""

from __future__ import annotations

import csv
import os
from collections.abc import Sequence
from pathlib import Path

METRICS = "metrics.csv"


def read_metrics(path: str | Path, up_to: int) -> list[dict]:
    """The rows of a ``metrics.csv`` up to ``up_to`` env steps (those a resumed run keeps); [] if there is none."""
    path = Path(path)
    if not path.exists():
        return []
    with open(path) as f:
        return [row for row in csv.DictReader(f) if int(float(row["env_steps"])) <= up_to]


def write_metrics(path: str | Path, rows: Sequence[dict]) -> None:
    """Write all ``rows`` (columns: every key any row has, in first-seen order), atomically."""
    path = Path(path)
    fields = list(dict.fromkeys(k for row in rows for k in row))
    tmp = path.with_suffix(".tmp")
    with open(tmp, "w", newline="") as f:
        writer = csv.DictWriter(f, fieldnames=fields)
        writer.writeheader()
        writer.writerows(rows)
    os.replace(tmp, path)


class RunningMeans:
    """Running means of the update metrics between two evaluations (``pop`` returns them as ``<prefix><key>``).

    Each key is averaged over the updates that reported it (a delayed actor reports its loss every other update).
    """

    def __init__(self, prefix: str = "train/"):
        self.sums, self.counts, self.n, self.prefix = {}, {}, 0, prefix

    def add(self, metrics: dict) -> None:
        for k, v in metrics.items():
            self.sums[k] = self.sums.get(k, 0.0) + v
            self.counts[k] = self.counts.get(k, 0) + 1
        self.n += 1

    def pop(self) -> dict:
        out = {f"{self.prefix}{k}": v / self.counts[k] for k, v in self.sums.items()}
        self.sums, self.counts, self.n = {}, {}, 0
        return out


def plot_curves(
    rows: Sequence[dict], path: str | Path, panels: Sequence[tuple[str, str]], *, title: str | None = None,
    ylim: tuple[float, float] | None = None, x: str = "env_steps",
) -> Path:
    """One panel per ``(metric, label)`` of ``panels`` against ``x`` (env steps), saved to ``path``.

    A panel draws the rows that have its metric: a phase whose first updates train another model (SPOT's
    density model before its critics) logs rows without the later losses.
    """
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    drawn = {key: [r for r in rows if r.get(key) not in (None, "")] for key, _ in panels}
    missing = [key for key, has in drawn.items() if not has]
    if missing:
        raise KeyError(f"plot_curves: no row has {missing} (the rows' keys: {sorted({k for r in rows for k in r})})")
    fig, axes = plt.subplots(1, len(panels), figsize=(5 if len(panels) == 1 else 4 * len(panels), 3.2), squeeze=False)
    for ax, (key, label) in zip(axes[0], panels):
        has = drawn[key]
        ax.plot([float(r[x]) for r in has], [float(r[key]) for r in has], marker="o", ms=3 if len(panels) > 1 else 6)
        ax.set(
            xlabel=x.replace("_", " "),
            ylabel=label if len(panels) == 1 else None,
            title=title if len(panels) == 1 else label,
        )
        if ylim is not None:
            ax.set_ylim(*ylim)
        ax.grid(alpha=0.3)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return Path(path)


__all__ = ["METRICS", "RunningMeans", "plot_curves", "read_metrics", "write_metrics"]
