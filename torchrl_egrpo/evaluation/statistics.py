"""Aggregate learning curves across seeds: IQM, mean and 95% stratified-bootstrap CIs.

The statistics follow Agarwal et al. (2021, "Deep RL at the edge of the
statistical precipice", the ``rliable`` library): the interquartile mean
(mean of the middle 50% of runs) as the point estimate and percentile
confidence intervals from a *stratified* bootstrap, which resamples runs
with replacement independently within each task (benchmark), so every task
keeps its number of runs.

Why not ``rliable`` itself: rliable 1.2.0 requires ``arch<8``, and arch 7.x
fails to import with pandas 3 (``deprecate_kwarg`` changed signature), while
arch 8 breaks rliable's bootstrap call (``random_state=None`` is rejected).
The two statistics are a few lines of numpy; they are tested against
closed-form values (``tests/test_analysis.py``).

Example:
    >>> runs = load_runs("runs/train", benchmark="pointmaze_medium", preset="cpu")
    >>> curves = aggregate_curves(runs)          # one row per (algo, env_steps)
    >>> table = summarize(runs, threshold=0.5)  # final success with CI, steps to 0.5
"""

from __future__ import annotations

import csv
import json
import math
from collections.abc import Callable, Iterable, Sequence
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np


# ------------------------------------------------------------- statistics
def iqm(scores: np.ndarray) -> float:
    """Interquartile mean of all entries: the mean of the middle 50% (``trim_mean(x, 0.25)``)."""
    x = np.sort(np.asarray(scores, dtype=float).ravel())
    if x.size == 0:
        raise ValueError("iqm of no scores")
    cut = int(0.25 * x.size)  # scipy.stats.trim_mean's rule: floor(proportion * n) from each end
    return float(x[cut : x.size - cut].mean())


def mean(scores: np.ndarray) -> float:
    return float(np.mean(scores))


def stratified_bootstrap_ci(
    scores: np.ndarray,
    statistic: Callable[[np.ndarray], float] = iqm,
    *,
    reps: int = 2000,
    confidence: float = 0.95,
    seed: int = 0,
) -> tuple[float, float]:
    """Percentile CI of ``statistic(scores)`` by resampling runs within each task.

    Args:
        scores: ``[num_runs]`` (one task) or ``[num_runs, num_tasks]``.
        statistic: maps a resampled ``[num_runs, num_tasks]`` array to a number.
        reps: bootstrap replicates. confidence: e.g. 0.95.

    Returns ``(low, high)``; with a single run, both equal the statistic.
    """
    x = np.asarray(scores, dtype=float)
    if x.ndim == 1:
        x = x[:, None]
    if x.ndim != 2 or x.shape[0] == 0:
        raise ValueError(f"scores must be [num_runs] or [num_runs, num_tasks], got shape {np.shape(scores)}")
    if not 0 < confidence < 1:
        raise ValueError(f"confidence must be in (0, 1), got {confidence}")
    rng = np.random.default_rng(seed)
    n, t = x.shape
    idx = rng.integers(0, n, size=(reps, n, t))  # per task (column), runs drawn with replacement
    samples = np.take_along_axis(np.broadcast_to(x, (reps, n, t)), idx, axis=1)
    stats = np.array([statistic(s) for s in samples])
    a = (1 - confidence) / 2
    return float(np.quantile(stats, a)), float(np.quantile(stats, 1 - a))


def steps_to_threshold(env_steps: Sequence[float], success: Sequence[float], threshold: float) -> float:
    """The first evaluated env step with success >= ``threshold`` (``inf`` if never)."""
    for step, value in zip(env_steps, success):
        if value >= threshold:
            return float(step)
    return math.inf


# -------------------------------------------------------------------- runs
@dataclass
class Run:
    """One finished (or partial) egrpo-train run: its curve and identity."""

    path: Path
    benchmark: str
    algo: str
    seed: int
    env_steps: list[float] = field(default_factory=list)
    success: list[float] = field(default_factory=list)
    # the stochastic policy's success on the training episodes finished since the last evaluation
    # (nan where none finished, or in runs that do not log it)
    train_success: list[float] = field(default_factory=list)
    # evaluate_success's progress towards the goal (nan in runs that do not log it)
    progress: list[float] = field(default_factory=list)
    target_steps: int = 0
    complete: bool = False
    # the prior dataset's id (a new dataset version makes older runs stale); None for an algo
    # without prior data (algo.prior: none, e.g. SAC+HER), whose runs hold for every version
    dataset: str | None = None
    # the preset's name (cpu, paper, ...), None in runs that do not record it
    preset: str | None = None

    def value_at(self, step: float, metric: str = "success") -> float:
        """``metric`` (``success`` or ``progress``) of the last evaluation at or before ``step``
        (curves are step functions)."""
        i = int(np.searchsorted(np.asarray(self.env_steps), step, side="right")) - 1
        if i < 0:
            raise ValueError(f"{self.path} has no evaluation at or before {step} env steps")
        return getattr(self, metric)[i]

    def has(self, metric: str) -> bool:
        """Whether every evaluation logged ``metric``."""
        values = getattr(self, metric)
        return bool(values) and bool(np.isfinite(values).all())


def read_run(path: str | Path) -> Run:
    """A run directory of egrpo-train (config.yaml + metrics.csv; summary.json when finished)."""
    from omegaconf import OmegaConf

    from torchrl_egrpo.envs.goal_env import run_benchmark_name

    path = Path(path)
    if not (path / "config.yaml").exists():
        raise FileNotFoundError(f"{path} is not an egrpo-train run (no config.yaml)")
    cfg = OmegaConf.load(path / "config.yaml")
    label = str(cfg.algo.name) + str(cfg.get("tag", "") or "")  # e.g. egrpo_k25 for a tagged variant
    benchmark = run_benchmark_name(  # a run on another map is not one of the benchmark's own
        str(cfg.benchmark.name), OmegaConf.select(cfg, "benchmark.maze"), OmegaConf.select(cfg, "benchmark.maze_map")
    )
    run = Run(path, benchmark, label, int(cfg.seed), target_steps=int(cfg.online.env_steps))
    run.preset = OmegaConf.select(cfg, "preset.name")
    if (
        OmegaConf.select(cfg, "algo.prior") != "none"
    ):  # as runs.identity.online_run_identity: only a prior's runs depend on it
        run.dataset = OmegaConf.select(cfg, "dataset.id")
    if (path / "metrics.csv").exists():
        with open(path / "metrics.csv") as f:
            for row in csv.DictReader(f):
                run.env_steps.append(float(row["env_steps"]))
                run.success.append(float(row["success_rate"]))
                run.train_success.append(float(row.get("train_success_rate") or "nan"))
                run.progress.append(float(row.get("progress") or "nan"))
    if (path / "summary.json").exists():
        summary = json.loads((path / "summary.json").read_text())
        # a run stopped by online.stop_success is finished too
        run.complete = int(summary["env_steps"]) >= run.target_steps or summary.get("converged_at") is not None
    return run


def load_runs(
    root: str | Path,
    *,
    benchmark: str | None = None,
    preset: str | None = None,
    algos: Iterable[str] | None = None,
    seeds: Iterable[int] | None = None,
    complete_only: bool = True,
    dataset: str | None = None,
) -> list[Run]:
    """Runs under ``root``, filtered (``dataset``: only runs on that prior dataset id, and runs that use no
    prior data). A run is a directory named as a sweep's (``<benchmark>__<algo>__<preset>__seed<s>``,
    sample_efficiency.py) or a one-commit table's (``<benchmark>__<algo>__s<s>``, offline_to_online.py, whose
    preset is read from its config)."""
    runs = []
    algos = set(algos) if algos is not None else None
    seeds = set(int(s) for s in seeds) if seeds is not None else None
    for path in sorted(Path(root).glob("*__*__*")):
        parts = path.name.split("__")
        sweep = len(parts) == 4 and parts[3].startswith("seed")
        table = len(parts) == 3 and parts[2][:1] == "s" and parts[2][1:].isdigit()
        if not (sweep or table) or not (path / "config.yaml").exists():
            continue  # directories with a suffix (e.g. __d4rl_task) are one-off runs, not part of a sweep
        if sweep and preset is not None and parts[2] != preset:
            continue
        run = read_run(path)
        if table and preset is not None and run.preset != preset:
            continue
        if benchmark is not None and run.benchmark != benchmark:
            continue
        if (algos is not None and run.algo not in algos) or (seeds is not None and run.seed not in seeds):
            continue
        if complete_only and not run.complete:
            continue
        if dataset is not None and run.dataset not in (None, dataset):
            continue
        runs.append(run)
    return runs


def _by_algo(runs: Sequence[Run]) -> dict[str, list[Run]]:
    out: dict[str, list[Run]] = {}
    for run in runs:
        out.setdefault(run.algo, []).append(run)
    return out


def aggregate_curves(
    runs: Sequence[Run], *, reps: int = 2000, confidence: float = 0.95, metric: str = "success"
) -> list[dict]:
    """Per algo and evaluation step: seeds, mean, IQM and the IQM's stratified-bootstrap CI of
    ``metric`` (``success`` or ``progress``).

    Steps are the evaluation steps shared by all of an algo's runs (runs with
    the same schedule evaluate at the same steps); a run is read as a step
    function between its evaluations.
    """
    rows = []
    for algo, group in _by_algo(runs).items():
        last = min(r.env_steps[-1] for r in group)
        steps = sorted({s for r in group for s in r.env_steps if s <= last})
        for step in steps:
            scores = np.array([r.value_at(step, metric) for r in group])
            low, high = stratified_bootstrap_ci(scores, iqm, reps=reps, confidence=confidence)
            rows.append(
                {
                    "algo": algo,
                    "env_steps": step,
                    "seeds": len(group),
                    "mean": mean(scores),
                    "iqm": iqm(scores),
                    "ci_low": low,
                    "ci_high": high,
                }
            )
    return rows


def normalised_auc(env_steps: Sequence[float], success: Sequence[float]) -> float:
    """Trapezoidal area under success vs env steps over the span evaluated, divided by that span."""
    x, y = np.asarray(env_steps, dtype=float), np.asarray(success, dtype=float)
    if len(x) < 2 or x[-1] <= x[0]:
        return float(y[-1]) if len(y) else float("nan")
    return float(np.trapezoid(y, x) / (x[-1] - x[0]))


def summarize(runs: Sequence[Run], *, threshold: float = 0.5, reps: int = 2000, confidence: float = 0.95) -> list[dict]:
    """Per algo: the success before any online step (the first evaluation, at env step 0 when the run
    evaluates there: the offline phase's own success for the offline-to-online methods), final success
    (mean, IQM, CI of the mean and of the IQM), the normalised area under the success curve (mean and
    CI) and env steps to ``threshold``.

    The area (trapezoids over the evaluations, divided by the env steps they span) is the success
    rate averaged over training: less sensitive than the final evaluation to one noisy 10-episode
    evaluation, and it rewards learning early.
    """
    rows = []
    for algo, group in _by_algo(runs).items():
        final = np.array([r.success[-1] for r in group])
        start = np.array([r.success[0] if r.env_steps[0] == 0 else np.nan for r in group])
        s_low, s_high = (
            stratified_bootstrap_ci(start, mean, reps=reps, confidence=confidence)
            if np.isfinite(start).all()
            else (float("nan"), float("nan"))
        )
        area = np.array([normalised_auc(r.env_steps, r.success) for r in group])
        train = np.array([r.train_success[-1] if r.train_success else np.nan for r in group])
        progress = np.array([r.progress[-1] if r.has("progress") else np.nan for r in group])
        p_low, p_high = (
            stratified_bootstrap_ci(progress, mean, reps=reps, confidence=confidence)
            if np.isfinite(progress).all()
            else (float("nan"), float("nan"))
        )
        a_low, a_high = stratified_bootstrap_ci(area, mean, reps=reps, confidence=confidence)
        reach = np.array([steps_to_threshold(r.env_steps, r.success, threshold) for r in group])
        reached = np.isfinite(reach)
        m_low, m_high = stratified_bootstrap_ci(final, mean, reps=reps, confidence=confidence)
        i_low, i_high = stratified_bootstrap_ci(final, iqm, reps=reps, confidence=confidence)
        rows.append(
            {
                "algo": algo,
                "seeds": len(group),
                "seed_list": " ".join(str(r.seed) for r in sorted(group, key=lambda r: r.seed)),
                "env_steps": int(max(r.env_steps[-1] for r in group)),
                # nan unless every seed evaluated at env step 0
                "start_mean": float(start.mean()),
                "start_mean_ci_low": s_low,
                "start_mean_ci_high": s_high,
                "final_mean": float(final.mean()),
                "final_mean_ci_low": m_low,
                "final_mean_ci_high": m_high,
                "final_iqm": iqm(final),
                "final_iqm_ci_low": i_low,
                "final_iqm_ci_high": i_high,
                "auc_mean": float(area.mean()),
                "auc_ci_low": a_low,
                "auc_ci_high": a_high,
                # evaluate_success's progress at the final evaluation (nan unless every seed logs it)
                "final_progress": float(progress.mean()),
                "final_progress_ci_low": p_low,
                "final_progress_ci_high": p_high,
                # nan when no seed logs it; seeds that do not are left out
                "final_train_success": float(np.nanmean(train)) if np.isfinite(train).any() else float("nan"),
                f"reached_{threshold}": int(reached.sum()),
                # median over seeds, never-reached counted as infinite (so inf when half or more never reach it)
                f"median_steps_to_{threshold}": float(np.median(reach)),
            }
        )
    return rows


def write_csv(rows: Sequence[dict], path: str | Path) -> Path:
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fields = list(dict.fromkeys(k for row in rows for k in row))
    with open(path, "w", newline="") as f:
        writer = csv.DictWriter(f, fieldnames=fields)
        writer.writeheader()
        writer.writerows(rows)
    return path


def plot_comparison(
    curves: Sequence[dict], summary: Sequence[dict], path: str | Path, title: str, metric: str = "success"
) -> Path:
    """Left: IQM ``metric`` (``success`` or ``progress``, as the curves were aggregated) vs env
    steps with 95% CI bands; right: its final value (mean) with its 95% CI."""
    final = "final_mean" if metric == "success" else f"final_{metric}"
    label = "success rate" if metric == "success" else "progress towards the goal"
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, (ax, bx) = plt.subplots(1, 2, figsize=(11, 3.8), gridspec_kw={"width_ratios": [1.6, 1]})
    algos = list(dict.fromkeys(r["algo"] for r in curves))
    colors = {a: plt.cm.tab10(i % 10) for i, a in enumerate(algos)}
    for algo in algos:
        rows = [r for r in curves if r["algo"] == algo]
        x = [r["env_steps"] for r in rows]
        ax.plot(x, [r["iqm"] for r in rows], marker="o", ms=3, color=colors[algo], label=f"{algo} ({rows[0]['seeds']})")
        ax.fill_between(x, [r["ci_low"] for r in rows], [r["ci_high"] for r in rows], color=colors[algo], alpha=0.15)
    ax.set(xlabel="env steps", ylabel=f"{label} (IQM over seeds)", ylim=(-0.03, 1.03), title=title)
    ax.grid(alpha=0.3)
    ax.legend(fontsize=7, loc="upper left")
    order = sorted(summary, key=lambda r: -r[final])
    y = np.arange(len(order))
    means = np.array([r[final] for r in order])
    err = np.array([[m - r[f"{final}_ci_low"], r[f"{final}_ci_high"] - m] for m, r in zip(means, order)]).T
    bx.barh(y, means, xerr=err, color=[colors.get(r["algo"], "gray") for r in order], alpha=0.8, capsize=3)
    bx.set_yticks(y, [f"{r['algo']} (n={r['seeds']})" for r in order], fontsize=8)
    bx.invert_yaxis()
    bx.set(xlim=(0, 1.05), xlabel=f"final {label.split()[0]} (mean, 95% CI)")
    bx.grid(alpha=0.3, axis="x")
    fig.tight_layout()
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path


__all__ = [
    "Run",
    "aggregate_curves",
    "iqm",
    "load_runs",
    "plot_comparison",
    "read_run",
    "steps_to_threshold",
    "stratified_bootstrap_ci",
    "summarize",
    "write_csv",
]
