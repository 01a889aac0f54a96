"""Success rate vs env steps of several egrpo-train runs in one figure.

python benchmarks/tools/plot_runs.py runs/train/pointmaze_*__egrpo__cpu__seed0 --out docs/online_curves.png
"""

from __future__ import annotations

import argparse
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import pandas as pd  # noqa: E402


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("runs", nargs="+", type=Path)
    parser.add_argument("--out", type=Path, default=Path("online_curves.png"))
    args = parser.parse_args()
    fig, ax = plt.subplots(figsize=(6, 3.5))
    for run in args.runs:
        metrics = pd.read_csv(run / "metrics.csv")
        ax.plot(
            metrics["env_steps"], metrics["success_rate"], marker="o", label=" ".join(run.name.split("__")[::3])
        )  # benchmark and seed
    ax.set(xlabel="env steps", ylabel="success rate (evaluation tasks)", ylim=(-0.03, 1.03))
    ax.grid(alpha=0.3)
    ax.legend()
    fig.tight_layout()
    args.out.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(args.out, dpi=110)
    print(args.out)


if __name__ == "__main__":
    main()
