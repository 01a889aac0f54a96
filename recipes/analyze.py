"""egrpo-analyze: the paper's analyses of why EGR-PO helps (Sec. 5.3), one subcommand per figure.

    egrpo-analyze value-error --run-dir runs/pretrain/<stage>          # std of V(., g) against maze distance
    egrpo-analyze guidance --run-dir runs/pretrain/<stage>             # grad V with and without subgoals
    egrpo-analyze guidance --run-dir <stage> --set subgoal.support=reachable   # the same stage, another query
    egrpo-analyze coverage runs/train/<run> [<run> ...]                # weighted and cell coverage per method
    egrpo-analyze visitation runs/train/<run> [<run> ...]              # 512 visited states per method

``value-error`` and ``guidance`` read an offline stage (egrpo-pretrain's run directory; its dataset is
loaded, as egrpo-train does), on the benchmark's evaluation task ``--task`` (its goal); ``guidance`` queries
pi_h with the stage's settings or others (``--set subgoal.support=points``: the keys in ``QUERY_SETTINGS``,
as egrpo-train takes them for the same stage). ``coverage`` and
``visitation`` read online runs' ``visits.npz`` (every step's achieved goal; egrpo-train writes it with each
checkpoint) and group the runs by method (``algo`` with its ``tag``). Each writes a PNG and the numbers
behind it (CSV or JSON) to ``--out`` (default: the run directory, or the first run's parent).
The functions are :mod:`torchrl_egrpo.evaluation.analysis`'s.
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path

import numpy as np
from omegaconf import OmegaConf

from torchrl_egrpo.evaluation import analysis
from torchrl_egrpo.evaluation.diagnostics import maze_observation_fn
from torchrl_egrpo.evaluation.statistics import mean, stratified_bootstrap_ci, write_csv
from torchrl_egrpo.runs.visits import VISITS, read_episode_goals, read_visits

# what a stage's queries read (pretrain.yaml's subgoal section); every other key defines its weights
QUERY_SETTINGS = ("subgoal.num_samples", "subgoal.support", "subgoal.select")


def query_settings(cfg, settings: list[str]):
    """``cfg`` with ``settings`` (``subgoal.<key>=<value>``, Hydra's syntax) merged in. Only the query's keys:
    the others define the stage's weights, which its checkpoint fixes. (A stage's config without such a key
    takes it too.)"""
    for item in settings:
        key, sep, _ = item.partition("=")
        if not sep or key not in QUERY_SETTINGS:
            raise SystemExit(f"--set {item!r}: give a query setting as KEY=VALUE, one of {', '.join(QUERY_SETTINGS)}")
    return OmegaConf.merge(cfg, OmegaConf.from_dotlist(settings)) if settings else cfg


def load_stage(run_dir: Path, task: int | None, settings: list[str] = ()):
    """The stage in ``run_dir`` as its last checkpoint has it (never trained further here: a stage still in
    training is read as it stands), queried with ``settings``; its layout, the task's goal and the at-rest
    state of a position."""
    from .stages import build_offline_stage, load_dataset

    if not (run_dir / "config.yaml").exists() or not (run_dir / "checkpoint.pt").exists():
        raise SystemExit(f"{run_dir} is not an offline stage's run directory (no config.yaml and checkpoint.pt)")
    cfg = query_settings(OmegaConf.load(run_dir / "config.yaml"), list(settings))
    td, layout = load_dataset(cfg)
    stage = build_offline_stage(cfg, td)
    step = int(stage.load(run_dir).get("step", 0))
    print(f"{run_dir}: the offline stage at {step} updates")
    if layout is None:
        raise SystemExit(f"{cfg.benchmark.name} is not a maze: these analyses need one")
    task = 0 if task is None else task
    if not 0 <= task < len(layout.eval_tasks):
        raise SystemExit(f"--task {task}: {cfg.benchmark.name} has tasks 0-{len(layout.eval_tasks) - 1}")
    observation_fn = maze_observation_fn(stage.data.observations.shape[-1])  # at rest: the ball's or the ant's
    return cfg, stage, layout, layout.cell_center(layout.eval_tasks[task].goal), observation_fn


def value_error(args) -> dict:
    cfg, stage, layout, goal, obs_fn = load_stage(args.run_dir, args.task)
    rows = analysis.value_error(stage.value, layout, goal, observation_fn=obs_fn, smooth=args.smooth)
    out = args.out or args.run_dir
    out.mkdir(parents=True, exist_ok=True)
    write_csv(rows, out / "value_error.csv")
    title = f"{cfg.benchmark.name}, task {args.task}: the spread of V(., g) by maze distance"
    png = analysis.plot_value_error(rows, out / "value_error.png", title)
    print(f"wrote {png} and {out / 'value_error.csv'} ({len(rows)} distance groups)")
    return {"rows": rows}


def guidance(args) -> dict:
    cfg, stage, layout, goal, obs_fn = load_stage(args.run_dir, args.task, args.set)
    fields = analysis.guidance_fields(stage.value, stage.policy, layout, goal, observation_fn=obs_fn, seed=args.seed)
    out = args.out or args.run_dir
    out.mkdir(parents=True, exist_ok=True)
    title = f"{cfg.benchmark.name}, task {args.task}: the direction that raises V, without and with subgoals"
    png = analysis.plot_guidance(fields, layout, goal, out / "guidance.png", title)
    result = {"benchmark": cfg.benchmark.name, "task": args.task, "goal": [float(v) for v in goal],
              "points": len(fields["points"]), "agreement": fields["agreement"],
              "subgoal": OmegaConf.to_container(cfg.subgoal, resolve=True)}
    (out / "guidance.json").write_text(json.dumps(result, indent=2))
    a = fields["agreement"]
    print(f"wrote {png}: along the shortest path without subgoals {a['without']:.0%}, with them {a['with']:.0%}")
    return result


def _runs_by_method(train_dirs: list[Path]) -> dict[str, list[tuple[Path, dict]]]:
    groups: dict[str, list[tuple[Path, dict]]] = {}
    for d in train_dirs:
        if not (d / "config.yaml").exists() or not (d / VISITS).exists():
            raise SystemExit(f"{d}: not an egrpo-train run with {VISITS} (every step's achieved goal, which egrpo-train writes)")
        cfg = OmegaConf.to_container(OmegaConf.load(d / "config.yaml"), resolve=False)
        method = f"{cfg['algo']['name']}{cfg.get('tag') or ''}"
        groups.setdefault(method, []).append((d, cfg))
    return groups


def _layout_and_goal(cfg: dict, task: int | None):
    from .stages import maze_layout

    layout = maze_layout(OmegaConf.create(cfg).benchmark)
    if layout is None:
        raise SystemExit(f"{cfg['benchmark']['name']} is not a maze: these analyses need one")
    task = 0 if task is None else task
    if not 0 <= task < len(layout.eval_tasks):
        raise SystemExit(f"--task {task}: {cfg['benchmark']['name']} has tasks 0-{len(layout.eval_tasks) - 1}")
    return layout, layout.cell_center(layout.eval_tasks[task].goal)


def _coverage_goals(run_dir: Path, goal, task: int | None):
    """The goal each visit is weighed against: its episode's (as the run logged it) unless ``--task`` names
    one; runs that did not log their goals use the task's (task 0 by default)."""
    episode_goals = read_episode_goals(run_dir) if task is None else None
    return (goal, f"task {task or 0}'s goal") if episode_goals is None else (episode_goals, "each episode's goal")


def coverage(args) -> dict:
    groups = _runs_by_method(args.train_dirs)
    rows, curves = [], {}
    for method, runs in groups.items():
        per_seed = []
        layout, goal = _layout_and_goal(runs[0][1], args.task)  # one method's runs share their benchmark
        for d, _ in runs:
            visits, steps = read_visits(d)
            goals, against = _coverage_goals(d, goal, args.task)
            print(f"{d}: {len(visits):,} visits, weighed against {against}")
            weighted = analysis.weighted_coverage(visits, steps, layout, goals, window=args.window)
            cells = analysis.cell_coverage(visits, steps, layout, every=args.window)
            per_seed.append(({r["env_steps"]: r["weighted_coverage"] for r in weighted},
                             {r["env_steps"]: r["cell_coverage"] for r in cells}))
        ends = sorted(set.intersection(*(set(w) for w, _ in per_seed)))  # the windows every seed reached
        for end in ends:
            row = {"method": method, "env_steps": end, "seeds": len(per_seed)}
            for name, idx in (("weighted_coverage", 0), ("cell_coverage", 1)):
                x = np.array([seed[idx].get(end, np.nan) for seed in per_seed])
                low, high = stratified_bootstrap_ci(x, mean, reps=args.reps)
                row.update({name: float(x.mean()), f"{name}_ci_low": low, f"{name}_ci_high": high})
            rows.append(row)
        curves[method] = [r for r in rows if r["method"] == method]
    out = args.out or args.train_dirs[0].parent
    out.mkdir(parents=True, exist_ok=True)
    write_csv(rows, out / "coverage.csv")
    _plot_coverage(curves, out / "coverage.png")
    print(
        f"wrote {out / 'coverage.png'} and {out / 'coverage.csv'} ({', '.join(f'{m}: {len(r)} seeds' for m, r in groups.items())})"
    )
    return {"rows": rows}


def _plot_coverage(curves: dict, path: Path) -> None:
    from matplotlib import colormaps
    from matplotlib.figure import Figure  # no pyplot: a notebook's backend stays as it is

    fig = Figure(figsize=(11, 3.8), dpi=110)
    axes = fig.subplots(1, 2)
    for i, (method, rows) in enumerate(curves.items()):
        x = [r["env_steps"] for r in rows]
        for ax, name in zip(axes, ("weighted_coverage", "cell_coverage")):
            ax.plot(
                x, [r[name] for r in rows], color=colormaps["tab10"](i % 10), label=f"{method} ({rows[0]['seeds']})"
            )
            ax.fill_between(x, [r[f"{name}_ci_low"] for r in rows], [r[f"{name}_ci_high"] for r in rows],
                            color=colormaps["tab10"](i % 10), alpha=0.15)
    axes[0].set(xlabel="env steps", ylabel="mean importance of the visited states",
                title="weighted coverage (each window of env steps)")
    axes[1].set(xlabel="env steps", ylabel="share of free cells visited", title="cell coverage (since the start)",
                ylim=(0, 1.02))
    for ax in axes:
        ax.grid(alpha=0.3)
        ax.legend(fontsize=7)
    fig.tight_layout()
    fig.savefig(path)


def visitation(args) -> dict:
    from matplotlib.figure import Figure  # no pyplot: a notebook's backend stays as it is

    from torchrl_egrpo.data.summary import draw_maze

    groups = _runs_by_method(args.train_dirs)
    rng = np.random.default_rng(args.seed)
    fig = Figure(figsize=(5 * len(groups), 4.2), dpi=110)
    axes = fig.subplots(1, len(groups), squeeze=False)
    drawn, last, rows = {}, 0, []
    for ax, (method, runs) in zip(axes[0], groups.items()):
        d, cfg = runs[0]  # one seed per panel, as the paper: the first given
        layout, _ = _layout_and_goal(cfg, args.task)
        tasks = range(len(layout.eval_tasks)) if args.task is None else [args.task]  # every task's goal by default
        goals = np.array([layout.cell_center(layout.eval_tasks[t].goal) for t in tasks])
        visits, steps = read_visits(d)
        keep = steps <= args.max_steps
        pick = np.sort(rng.choice(int(keep.sum()), size=min(args.states, int(keep.sum())), replace=False))
        xy, at, end = visits[keep][pick], steps[keep][pick], int(steps[keep].max())
        draw_maze(ax, layout)
        sc = ax.scatter(xy[:, 0], xy[:, 1], c=at, s=5, cmap="viridis")
        ax.scatter(goals[:, 0], goals[:, 1], marker="*", s=200, c="tab:orange", edgecolors="k", zorder=5)
        ax.set_title(f"{method} ({d.name})", fontsize=8)
        fig.colorbar(sc, ax=ax, label="env step")
        drawn[method] = {"run": str(d), "states": len(pick), "max_env_step": end}
        rows += [{"method": method, "x": float(x), "y": float(y), "env_step": int(t)} for (x, y), t in zip(xy, at)]
        last = max(last, end)
    out = args.out or args.train_dirs[0].parent
    out.mkdir(parents=True, exist_ok=True)
    fig.suptitle(
        f"{args.states} states drawn uniformly from the first {last:,} env steps (stars: the goals)", fontsize=9
    )
    fig.tight_layout()
    fig.savefig(out / "visitation.png")
    (out / "visitation.json").write_text(json.dumps(drawn, indent=2))
    write_csv(rows, out / "visitation.csv")  # the drawn states themselves: the numbers behind the figure
    print(f"wrote {out / 'visitation.png'}, {out / 'visitation.csv'}")
    return drawn


def main(argv: list[str] | None = None) -> None:
    run(argv)


def run(argv: list[str] | None = None) -> dict:
    """Parse ``argv`` and run its subcommand; returns what it computed (rows, shares)."""
    p = argparse.ArgumentParser(prog="egrpo-analyze", description=__doc__.split("\n")[0])
    sub = p.add_subparsers(dest="command", required=True)
    for name, help_ in (("value-error", "std of V(., g) against the maze distance to g"),
                        ("guidance", "grad V with and without subgoals, and their agreement with the path")):
        s = sub.add_parser(name, help=help_)
        s.add_argument("--run-dir", type=Path, required=True, help="an offline stage (egrpo-pretrain's run_dir)")
        s.add_argument("--smooth", type=int, default=10, help="bins in the moving average (the paper's 10)")
        s.add_argument("--seed", type=int, default=0, help="pi_h's draws (guidance)")
    sub.choices["guidance"].add_argument(
        "--set",
        action="append",
        default=[],
        metavar="subgoal.KEY=VALUE",
        help="pi_h queried with another setting than the stage's (repeatable), e.g. subgoal.support=reachable",
    )
    for name, help_ in (("coverage", "weighted coverage and ExPLORe's cell coverage per method"),
                        ("visitation", "states drawn from each method's run, coloured by env step")):
        s = sub.add_parser(name, help=help_)
        s.add_argument("train_dirs", type=Path, nargs="+", help="egrpo-train run directories")
        s.add_argument("--window", type=int, default=1000, help="env steps per coverage window")
        s.add_argument("--reps", type=int, default=2000, help="bootstrap replicates")
        s.add_argument("--states", type=int, default=512)
        s.add_argument("--max-steps", type=int, default=120_000, help="visitation: from the first N env steps")
        s.add_argument("--seed", type=int, default=0)
    for s in sub.choices.values():
        s.add_argument("--task", type=int, default=None,
                       help="the evaluation task whose goal is used (default: task 0; coverage: each episode's "
                            "own goal where the run logged it; visitation: every task's goal)")
        s.add_argument("--out", type=Path, default=None)
    args = p.parse_args(argv)
    if args.task is None and args.command not in ("coverage", "visitation"):
        args.task = 0
    return {"value-error": value_error, "guidance": guidance, "coverage": coverage, "visitation": visitation}[
        args.command
    ](args)


if __name__ == "__main__":
    main()
