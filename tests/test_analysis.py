"""Aggregation across seeds: IQM, stratified bootstrap CIs, steps to a threshold, the harness."""

import json
import math
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
from conftest import write_fake_run

from torchrl_egrpo.evaluation.statistics import (
    aggregate_curves,
    iqm,
    load_runs,
    mean,
    normalised_auc,
    plot_comparison,
    steps_to_threshold,
    stratified_bootstrap_ci,
    summarize,
)

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "benchmarks" / "studies"))
import sample_efficiency  # noqa: E402


def test_iqm_is_the_mean_of_the_middle_half():
    assert iqm([1.0, 0.0, 0.4, 0.2, 0.6]) == pytest.approx(0.4)  # drops one from each end
    assert iqm(np.arange(8.0)) == pytest.approx(3.5)  # drops two from each end: mean(2, 3, 4, 5)
    assert iqm([0.0, 0.0, 0.0, 100.0]) == 0.0  # robust to one outlier, unlike the mean
    with pytest.raises(ValueError):
        iqm([])


def test_bootstrap_ci_matches_the_normal_approximation_of_the_mean():
    rng = np.random.default_rng(1)
    x = rng.normal(0.5, 0.1, size=400)
    low, high = stratified_bootstrap_ci(x, mean, reps=4000, seed=0)
    half = 1.96 * x.std() / math.sqrt(x.size)
    assert low < x.mean() < high
    assert (high - low) / 2 == pytest.approx(half, rel=0.1)


def test_bootstrap_is_stratified_by_task():
    # task 0 always 1, task 1 always 0: resampling within tasks keeps the mean at 0.5 exactly;
    # resampling runs across tasks would not
    scores = np.stack([np.ones(6), np.zeros(6)], axis=1)
    assert stratified_bootstrap_ci(scores, mean, reps=500) == (0.5, 0.5)
    assert stratified_bootstrap_ci(np.full(5, 0.7), iqm) == pytest.approx((0.7, 0.7))
    low, high = stratified_bootstrap_ci([0.0, 1.0, 0.0, 1.0, 1.0], mean, reps=2000)
    assert 0.0 <= low < 0.6 < high <= 1.0


def test_steps_to_threshold():
    assert steps_to_threshold([0, 5000, 10000], [0.0, 0.6, 0.2], 0.5) == 5000
    assert steps_to_threshold([0, 5000], [0.0, 0.4], 0.5) == math.inf


def test_normalised_auc_is_the_mean_success_over_training():
    assert normalised_auc([0, 5000, 10000], [0.0, 1.0, 1.0]) == pytest.approx(0.75)  # (0.5 * 0.5 + 1 * 0.5)
    assert normalised_auc([0, 10000, 15000], [0.0, 0.0, 0.6]) == pytest.approx(0.1)  # uneven spacing is weighted
    assert normalised_auc([0], [0.3]) == 0.3


@pytest.fixture
def sweep(tmp_path):
    finals = [0.0, 0.2, 0.4, 0.6, 1.0]
    for seed, final in enumerate(finals):
        write_fake_run(tmp_path, "egrpo", seed, [0.0, final / 2, final])
        write_fake_run(tmp_path, "sac", seed, [0.0, 0.0, 0.0])
    write_fake_run(tmp_path, "sac", 9, [0.0, 0.5], complete=False)  # partial: left out
    write_fake_run(tmp_path, "egrpo", 0, [0.0, 1.0, 1.0], tag="_k25")  # a tagged variant: its own label
    return tmp_path


def test_runs_named_as_a_one_commit_table_s_are_read_with_their_preset_from_the_config(tmp_path):
    for seed, preset in ((0, "cpu"), (1, "cpu"), (2, "paper")):
        d = write_fake_run(tmp_path, "iql", seed, [0.2, 0.4, 0.6])
        text = (d / "config.yaml").read_text() + f"preset:\n  name: {preset}\n"
        (d / "config.yaml").write_text(text)
        d.rename(tmp_path / f"pointmaze_medium__iql__s{seed}")  # offline_to_online.py's names
    (tmp_path / "pointmaze_medium__iql__x1").mkdir()  # neither naming: not a run
    runs = load_runs(tmp_path, benchmark="pointmaze_medium", preset="cpu")
    assert [(r.algo, r.seed, r.preset) for r in runs] == [("iql", 0, "cpu"), ("iql", 1, "cpu")]
    assert [r.seed for r in load_runs(tmp_path)] == [0, 1, 2]


def test_summary_and_curves_of_a_sweep(sweep, tmp_path):
    assert [r.algo for r in load_runs(sweep, algos=["egrpo_k25"])] == ["egrpo_k25"]
    runs = load_runs(sweep, benchmark="pointmaze_medium", preset="cpu", algos=["egrpo", "sac"])
    assert sorted({(r.algo, r.seed) for r in runs}) == sorted({(a, s) for a in ("egrpo", "sac") for s in range(5)})
    summary = {r["algo"]: r for r in summarize(runs, threshold=0.5, reps=500)}
    e, s = summary["egrpo"], summary["sac"]
    assert e["seeds"] == 5 and e["env_steps"] == 10000
    assert e["final_mean"] == pytest.approx(0.44) and e["final_iqm"] == pytest.approx(0.4)
    assert e["final_mean_ci_low"] < 0.44 < e["final_mean_ci_high"]
    assert e["reached_0.5"] == 2  # 0.6 and 1.0 at 10k; 1.0 / 2 = 0.5 reaches it at 5k
    assert e["median_steps_to_0.5"] == math.inf  # 3 of 5 never reach it
    assert s["final_mean"] == 0 and (s["final_mean_ci_low"], s["final_mean_ci_high"]) == (0.0, 0.0)
    assert math.isnan(e["final_train_success"])  # these fake runs do not log it
    assert e["start_mean"] == 0 and (e["start_mean_ci_low"], e["start_mean_ci_high"]) == (0.0, 0.0)
    assert (
        e["auc_mean"] == pytest.approx(0.22) and e["auc_ci_low"] < 0.22 < e["auc_ci_high"]
    )  # each curve's is final / 2
    curves = aggregate_curves(runs, reps=200)
    egrpo = [r for r in curves if r["algo"] == "egrpo"]
    assert [r["env_steps"] for r in egrpo] == [0, 5000, 10000]
    assert egrpo[-1]["iqm"] == pytest.approx(0.4) and egrpo[0]["ci_high"] == 0.0
    out = plot_comparison(curves, list(summary.values()), tmp_path / "cmp.png", "test")
    assert out.stat().st_size > 10_000


def test_harness_orders_seeds_first_and_aggregates(sweep, tmp_path, capsys):
    args = sample_efficiency.main.__globals__["argparse"].Namespace(
        benchmark="pointmaze_medium", preset="cpu", seeds=[0, 1], algos=["egrpo", "sac"],
        pretrain_seed=0, launcher="basic", jobs=1, tag="_k25", overrides=["subgoal.interval=25"], root=Path("runs/x"),
    )
    cmd = sample_efficiency.sweep_command(args)
    assert cmd[1] == "-m" and cmd.index("seed=0,1") < cmd.index("algo=egrpo,sac")
    # the runs go under --root, where status and aggregate look
    assert "train_dir=runs/x/${run_benchmark}__${algo.name}${tag}__${preset.name}__seed${seed}" in cmd
    assert "pretrain_seed=0" in cmd and "tag=_k25" in cmd and cmd[-1] == "subgoal.interval=25"
    assert sample_efficiency.labels(args) == ["egrpo_k25", "sac_k25"]
    assert sample_efficiency.parse_seeds("0-2,5") == [0, 1, 2, 5]
    out = tmp_path / "results"
    none = ["--archive", str(tmp_path / "no_archive")]
    sample_efficiency.main(["status", "--root", str(sweep), "--seeds", "0-4,9", "--algos", "egrpo,sac", *none])
    printed = capsys.readouterr().out
    assert "partial     1  sac/9" in printed and "missing     1  egrpo/9" in printed
    sample_efficiency.main(
        ["aggregate", "--root", str(sweep), "--out", str(out), "--reps", "200", "--algos", "egrpo,sac", *none]
    )
    table = capsys.readouterr().out
    assert (
        "| egrpo | 5 | 0.00 [0.00, 0.00] | 0.44 [" in table
        and "| 0.22 [" in table
        and "| sac | 5 | 0.00 [0.00, 0.00]" in table
    )
    assert "| egrpo | 0.0 / 0.0 / 0.0 | 0.0 / 0.1 / 0.2 |" in table  # per seed: seeds 0 and 1's curves
    for name in ("__curves.csv", "__summary.csv", ".png"):
        assert (out / f"pointmaze_medium__cpu{name}").exists()


def test_archive_keeps_finished_runs_and_restores_them_on_a_fresh_machine(sweep, tmp_path, capsys):
    archive, fresh = tmp_path / "archive", tmp_path / "fresh"
    (sweep / "pointmaze_medium__egrpo__cpu__seed1" / "visits.npz").write_bytes(b"npz")  # kept where a run has it
    sample_efficiency.main(
        ["archive", "--root", str(sweep), "--archive", str(archive), "--seeds", "0-4,9", "--algos", "egrpo,sac"]
    )
    kept = sorted(p.name for p in archive.iterdir())
    assert len(kept) == 10 and "pointmaze_medium__sac__cpu__seed9" not in kept  # the partial run stays behind
    assert sorted(p.name for p in (archive / kept[0]).iterdir()) == ["config.yaml", "metrics.csv", "summary.json"]
    assert (archive / "pointmaze_medium__egrpo__cpu__seed1" / "visits.npz").read_bytes() == b"npz"
    (fresh / "pointmaze_medium__egrpo__cpu__seed0").mkdir(parents=True)  # a run already here is not overwritten
    sample_efficiency.main(
        ["status", "--root", str(fresh), "--archive", str(archive), "--seeds", "0-4", "--algos", "egrpo,sac"]
    )
    printed = capsys.readouterr().out
    assert "restored 9 finished runs" in printed and "complete    9" in printed and "missing     1  egrpo/0" in printed
    assert not any((fresh / "pointmaze_medium__egrpo__cpu__seed0").iterdir())


def test_runs_on_another_dataset_version_are_not_this_sweep_s(tmp_path, capsys):
    """A run on another dataset version (e.g. AntMaze v0 where the benchmark's is v1) is neither restored, counted nor
    aggregated."""
    root, archive = tmp_path / "root", tmp_path / "archive"
    write_fake_run(root, "egrpo", 0, [0.0, 0.5, 1.0])
    write_fake_run(root, "egrpo", 1, [0.0, 0.5, 1.0], dataset="egrpo/pointmaze/medium-diverse-cpu-v9")
    write_fake_run(archive, "egrpo", 2, [0.0, 0.5, 1.0], dataset="egrpo/pointmaze/medium-diverse-cpu-v9")
    namespace = sample_efficiency.main.__globals__["argparse"].Namespace
    ids = sample_efficiency.sweep_ids(
        namespace(benchmark="antmaze_umaze", preset="cpu", overrides=["benchmark.dataset_version=7"])
    )
    assert ids == ("egrpo/antmaze/umaze-diverse-cpu-v7", "antmaze_umaze")
    # on a map of one's own the runs are named after it: that is what the sweep looks for
    custom = ["benchmark.maze=mine", "benchmark.maze_map=[[1,1,1,1],[1,0,0,1],[1,1,1,1]]"]
    ids = sample_efficiency.sweep_ids(namespace(benchmark="pointmaze_medium", preset="cpu", overrides=custom))
    assert ids == ("egrpo/pointmaze/mine-diverse-cpu-v0", "pointmaze_medium-mine")
    flags = ["--root", str(root), "--archive", str(archive), "--seeds", "0-2", "--algos", "egrpo"]
    sample_efficiency.main(["status", *flags])
    printed = capsys.readouterr().out
    assert (
        "restored" not in printed
        and "complete    1  egrpo/0" in printed
        and "missing     2  egrpo/1 egrpo/2" in printed
    )
    assert [r.dataset for r in load_runs(root)] == [
        "egrpo/pointmaze/medium-diverse-cpu-v0",
        "egrpo/pointmaze/medium-diverse-cpu-v9",
    ]

    # a sweep over the data itself (play against diverse) keeps them all, and restores the archived one too
    sample_efficiency.main(["status", *flags, "--any-dataset"])
    printed = capsys.readouterr().out
    assert "restored 1" in printed and "complete    3  egrpo/0 egrpo/1 egrpo/2" in printed


def test_runs_without_prior_data_hold_for_every_dataset_version(tmp_path, capsys):
    """SAC+HER reads no dataset (algo.prior: none): its runs on an older dataset version are
    restored and counted, while the prior-data algo's stale runs are not."""
    root, archive = tmp_path / "root", tmp_path / "archive"
    old = "egrpo/pointmaze/medium-diverse-cpu-v9"
    write_fake_run(archive, "sac_her", 0, [0.0, 0.1, 0.2], dataset=old, prior="none")
    write_fake_run(archive, "egrpo", 0, [0.0, 0.5, 1.0], dataset=old, prior="observations")
    flags = ["--root", str(root), "--archive", str(archive), "--seeds", "0", "--algos", "egrpo,sac_her"]
    sample_efficiency.main(["status", *flags])
    printed = capsys.readouterr().out
    assert "restored 1 finished runs" in printed and "complete    1  sac_her/0" in printed
    assert "missing     1  egrpo/0" in printed
    assert [(r.algo, r.dataset) for r in load_runs(root)] == [("sac_her", None)]
    assert load_runs(archive, dataset="egrpo/pointmaze/medium-diverse-cpu-v0")[0].algo == "sac_her"


def test_the_archive_is_committed_not_ignored():
    """The archive only helps if git keeps it (a ``runs/`` ignore rule once swallowed it)."""
    repo = Path(sample_efficiency.__file__).resolve().parents[2]
    if not (repo / ".git").exists():
        pytest.skip("not a git checkout")
    probe = (
        sample_efficiency.ARCHIVE.resolve().relative_to(repo) / "pointmaze_medium__egrpo__cpu__seed0" / "metrics.csv"
    )
    out = subprocess.run(["git", "check-ignore", "-q", str(probe)], cwd=repo)
    assert out.returncode == 1, f"{probe} is git-ignored: archived runs would never be committed"


def test_jobs_use_the_joblib_launcher_with_the_cores_split(monkeypatch):
    args = sample_efficiency.main.__globals__["argparse"].Namespace(
        benchmark="pointmaze_medium", preset="cpu", seeds=[0], algos=["sac"], pretrain_seed=None,
        launcher="basic", jobs=2, tag="", overrides=[], root=Path("runs/train"),
    )
    cmd = sample_efficiency.sweep_command(args)
    assert "hydra/launcher=joblib" in cmd and "hydra.launcher.n_jobs=2" in cmd
    monkeypatch.delenv("OMP_NUM_THREADS", raising=False)
    monkeypatch.setattr(sample_efficiency.os, "cpu_count", lambda: 8)
    assert sample_efficiency.sweep_env(args)["OMP_NUM_THREADS"] == "4"
    args.jobs = 1
    assert "hydra/launcher=joblib" not in sample_efficiency.sweep_command(args)
    with pytest.raises(SystemExit):
        sample_efficiency.main(["status", "--jobs", "0"])


def test_train_success_is_read_where_logged(tmp_path):
    write_fake_run(tmp_path, "egrpo", 0, [0.0, 0.2, 0.4], train=[None, 0.5, 0.9])
    write_fake_run(tmp_path, "egrpo", 1, [0.0, 0.2, 0.4], train=[None, 0.5, 0.7])
    runs = load_runs(tmp_path)
    assert math.isnan(runs[0].train_success[0]) and runs[0].train_success[1:] == [0.5, 0.9]
    assert summarize(runs, reps=100)[0]["final_train_success"] == pytest.approx(0.8)


def test_progress_is_summarised_and_plotted_where_every_run_logs_it(tmp_path, capsys):
    for seed, final in enumerate([0.2, 0.4, 0.6]):
        write_fake_run(tmp_path, "egrpo", seed, [0.0, 0.0, 0.0], progress=[0.0, final / 2, final])
        write_fake_run(tmp_path, "sac", seed, [0.0, 0.0, 0.0], progress=[0.0, 0.1, 0.1])
    runs = load_runs(tmp_path)
    assert runs[0].has("progress") and runs[0].value_at(5000, "progress") == pytest.approx(0.1)
    summary = {r["algo"]: r for r in summarize(runs, reps=200)}
    e = summary["egrpo"]
    assert e["final_progress"] == pytest.approx(0.4) and e["final_progress_ci_low"] < 0.4 < e["final_progress_ci_high"]
    assert summary["sac"]["final_progress"] == pytest.approx(0.1)
    curves = aggregate_curves(runs, reps=100, metric="progress")
    assert [r["iqm"] for r in curves if r["algo"] == "egrpo"] == pytest.approx([0.0, 0.2, 0.4])
    out = tmp_path / "results"
    none = ["--archive", str(tmp_path / "no_archive")]
    sample_efficiency.main(["aggregate", "--root", str(tmp_path), "--out", str(out), "--reps", "100", *none])
    table = capsys.readouterr().out
    assert "final progress [95% CI]" in table and "| 0.40 [" in table
    assert (out / "pointmaze_medium__cpu__progress.png").stat().st_size > 10_000
    # a run without the column (one that did not log it): no progress anywhere
    write_fake_run(tmp_path, "sac", 7, [0.0, 0.0, 0.0])
    assert math.isnan(summarize(load_runs(tmp_path, algos=["sac"]), reps=50)[0]["final_progress"])


def test_success_at_zero_env_steps_is_the_offline_start(tmp_path):
    # offline-to-online runs: their first evaluation (env step 0) is the offline phase's policy
    write_fake_run(tmp_path, "iql", 0, [0.6, 0.8, 1.0])
    write_fake_run(tmp_path, "iql", 1, [0.4, 0.4, 0.6])
    write_fake_run(tmp_path, "awac", 0, [0.2, 0.4], steps=(5000, 10000))  # no evaluation at 0: unknown
    rows = {r["algo"]: r for r in summarize(load_runs(tmp_path), reps=200)}
    assert rows["iql"]["start_mean"] == pytest.approx(0.5) and rows["iql"]["final_mean"] == pytest.approx(0.8)
    assert rows["iql"]["start_mean_ci_low"] <= 0.5 <= rows["iql"]["start_mean_ci_high"]
    assert math.isnan(rows["awac"]["start_mean"]) and math.isnan(rows["awac"]["start_mean_ci_low"])


def test_offline_phases_table_figure_and_archive(tmp_path, capsys):
    import offline_rl_phases

    def phase(name, rows, complete=True):
        d = tmp_path / "phases" / name
        d.mkdir(parents=True)
        lines = ["updates,success_rate,progress,eval_episode_steps,eval_seconds"]
        lines += [f"{u},{s},{s / 2},100,1.0" for u, s in rows]
        (d / "offline_eval.csv").write_text("\n".join(lines) + "\n")
        if complete:
            (d / "offline_rl.json").write_text("{}")

    phase("pointmaze_medium__iql__cpu__seed0", [(0, 0.2), (2500, 0.6), (5000, 0.4)])
    phase("pointmaze_medium__cql__cpu__seed0", [(0, 0.0), (2500, 0.1)], complete=False)
    phase("antmaze_umaze__iql__cpu__seed0", [(0, 0.0), (2500, 0.3)])
    # a table's phase (offline_to_online.py): <benchmark>__<algo><tag>, its halves' means over 8 evaluations
    phase("pointmaze_large__bc_u20k", [(0, 0.2)] + [(2500 * i, 0.1 * i) for i in range(1, 9)])
    (tmp_path / "phases" / "pointmaze_medium__awac__cpu__seed0").mkdir()  # never evaluated: left out
    tables = offline_rl_phases.main(["--root", str(tmp_path / "phases"), "--out", str(tmp_path / "out"),
                                     "--archive", str(tmp_path / "archive")])
    iql, cql = tables["pointmaze_medium"][1], tables["pointmaze_medium"][0]  # sorted by directory name
    assert (iql["start"], iql["best"], iql["best_at"], iql["final"], iql["updates"]) == (0.2, 0.6, 2500, 0.4, 5000)
    assert (iql["first_half"], iql["second_half"]) == (0.6, 0.4)
    bc = tables["pointmaze_large"][0]
    assert (bc["algo"], bc["seed"], bc["updates"]) == ("bc_u20k", 0, 20000)
    assert bc["first_half"] == pytest.approx(0.25) and bc["second_half"] == pytest.approx(0.65)  # 0.1-0.4, 0.5-0.8
    assert (tmp_path / "out" / "pointmaze_large__offline_success.png").stat().st_size > 5_000  # smoothed: 8 > 5
    assert not cql["complete"] and "2,500 (running)" in capsys.readouterr().out
    assert set(tables) == {"pointmaze_medium", "antmaze_umaze", "pointmaze_large"}
    assert (tmp_path / "out" / "pointmaze_medium__offline_success.png").stat().st_size > 5_000
    assert (tmp_path / "archive" / "pointmaze_medium__iql__cpu__seed0" / "offline_rl.json").exists()
    # the archive is a root the script reads again (a fresh clone redraws the figures from it)
    again = offline_rl_phases.main(["--root", str(tmp_path / "archive"), "--out", str(tmp_path / "out2")])
    assert again["pointmaze_medium"][1]["best"] == 0.6
    with pytest.raises(SystemExit, match="no evaluated offline phase"):
        offline_rl_phases.main(["--root", str(tmp_path / "out")])
    phase("pointmaze_large__bc__cpu", [(0, 0.2)])  # neither layout: named, not guessed
    with pytest.raises(SystemExit, match="not a phase's name"):
        offline_rl_phases.main(["--root", str(tmp_path / "phases"), "--out", str(tmp_path / "out3")])


def _table_run(root: Path, algo: str, seed: int, final: float, commit: str = "a" * 40, tag: str = "") -> None:
    """An archived run of the offline-to-online table: config, metrics and summary as egrpo-train writes them."""
    d = root / "pointmaze_medium" / "runs" / f"pointmaze_medium__{algo}{tag}__s{seed}"
    d.mkdir(parents=True)
    (d / "config.yaml").write_text(f"seed: {seed}\ntag: '{tag}'\nbenchmark:\n  name: pointmaze_medium\nalgo:\n"
                                   f"  name: {algo}\n  prior: actions\nonline:\n  env_steps: 5000\ndataset:\n  id: x\n")
    (d / "metrics.csv").write_text(f"env_steps,updates,success_rate\n0,0,0.5\n5000,5000,{final}\n")
    summary = {"algo": algo, "seed": seed, "env_steps": 5000, "config": {"tag": tag},
               "final_eval": {"success_rate": final, "episodes": 50},
               "provenance": {"commit": commit, "dirty": False}}
    (d / "summary.json").write_text(json.dumps(summary))


def test_offline_to_online_table_is_one_commit_with_its_variants_as_rows(tmp_path):
    import offline_to_online

    archive = tmp_path / "archive"
    for seed, (a, b) in enumerate([(0.3, 0.8), (0.4, 0.7), (0.3, 0.9)]):
        _table_run(archive, "iql", seed, a)
        _table_run(archive, "iql", seed, b, tag="_beta1")
    phase = archive / "pointmaze_medium" / "phases" / "pointmaze_medium__iql_beta1"
    phase.mkdir(parents=True)
    (phase / "offline_rl.json").write_text(json.dumps({"evaluations": [{"success_rate": 0.2}, {"success_rate": 0.9}]}))
    args = ["aggregate", "--archive", str(archive), "--root", str(tmp_path / "runs"), "--reps", "200"]
    namespace = offline_to_online.main.__globals__["argparse"].Namespace
    table = offline_to_online.aggregate(namespace(archive=archive, benchmark="pointmaze_medium", reps=200,
                                                  root=tmp_path / "runs"))
    rows = {r["algo"]: r for r in table}
    assert list(rows) == ["iql", "iql_beta1"]
    assert rows["iql"]["final_success"] == pytest.approx(1 / 3) and rows["iql"]["seeds"] == 3
    assert rows["iql_beta1"]["final_success"] == pytest.approx(0.8) and rows["iql_beta1"]["offline_success"] == 0.9
    assert np.isnan(rows["iql"]["offline_success"]) and rows["iql"]["commit"] == "a" * 12
    assert rows["iql"]["auc"] == pytest.approx((0.5 + 1 / 3) / 2)  # trapezoid over 0 and 5000 env steps
    assert rows["iql_beta1"]["reached_0.5"] == 3 and rows["iql"]["reached_0.5"] == 3  # 0.5 at env step 0
    assert (archive / "pointmaze_medium" / "table.csv").exists() and (tmp_path / "runs").exists()
    figure = tmp_path / "some.png"  # a figure of some of the rows
    offline_to_online.main([*args, "--figure", str(figure), "--figure-methods", "iql_beta1"])
    assert figure.stat().st_size > 10_000
    with pytest.raises(SystemExit, match="names no row of the table: awac"):
        offline_to_online.main([*args, "--figure-methods", "iql,awac"])
    _table_run(archive, "awac", 0, 0.5, commit="b" * 40)  # a run from another commit: no table
    with pytest.raises(SystemExit, match="more than one commit"):
        offline_to_online.main(args)


def test_offline_to_online_archive_names_no_machine_path(tmp_path):
    import offline_to_online

    src = tmp_path / "config.yaml"
    src.write_text(f"train_dir: {offline_to_online.REPO}/runs/train/x\nrun_dir: /elsewhere/stage\n")
    offline_to_online.copy_relative(src, tmp_path / "copy.yaml")
    assert (tmp_path / "copy.yaml").read_text() == "train_dir: runs/train/x\nrun_dir: /elsewhere/stage\n"


def test_offline_to_online_table_runs_every_row_seed_by_seed(tmp_path, monkeypatch):
    import offline_to_online

    jobs = offline_to_online.table_jobs("pointmaze_medium")
    rows = offline_to_online.TABLES["pointmaze_medium"]
    assert [j[:3] for j in jobs[: len(rows)]] == [(a, 0, t) for a, _, t, _ in rows]  # seed 0 of every row first
    for algo, seeds, tag, _ in rows:
        assert [j[1] for j in jobs if j[0] == algo and j[2] == tag] == list(range(seeds))
        assert algo in offline_to_online.ORDER
        assert (offline_to_online.REPO / "recipes" / "conf" / "algo" / f"{algo}.yaml").exists()
    large = offline_to_online.table_jobs("pointmaze_large")  # CQL's and Cal-QL's phases alone, first
    assert [j[0] for j in large[:2]] == ["cql", "cal_ql"] and all(j[4] for j in large[:2])
    assert not any(j[4] for j in large[2:]) and "offline_rl.updates=60000" in large[0][3]
    with pytest.raises(SystemExit, match="no table is defined for 'pointmaze_giant'"):
        offline_to_online.table_jobs("pointmaze_giant")

    calls, runs = [], []
    monkeypatch.setattr(offline_to_online.subprocess, "run", lambda cmd, **kw: calls.append(cmd))
    monkeypatch.setattr(offline_to_online, "run_one", lambda args, *job: runs.append(job))
    monkeypatch.setattr(offline_to_online, "aggregate", lambda args: calls.append("aggregate") or [])
    offline_to_online.main(["table", "--root", str(tmp_path), "--lanes", "1"])
    assert "egrpo_recipes.data" in calls[0] and "benchmark=pointmaze_medium" in calls[0]
    assert calls[-1] == "aggregate" and runs == jobs
    with pytest.raises(SystemExit, match="--lanes must be at least 1"):
        offline_to_online.main(["table", "--lanes", "0"])
    monkeypatch.undo()
    with pytest.raises(SystemExit, match="sac_her has no offline phase"):
        offline_to_online.main(["run", "--phase-only", "--root", str(tmp_path), "sac_her:0"])


def test_offline_to_online_archives_a_run_with_its_phase_and_an_online_run_alone(tmp_path):
    import offline_to_online

    root, archive = tmp_path / "root", tmp_path / "archive"
    args = offline_to_online.main.__globals__["argparse"].Namespace(root=root, archive=archive,
                                                                    benchmark="pointmaze_large", tag="")
    for algo in ("cql", "sac_her"):
        train = root / "train" / f"pointmaze_large__{algo}_u60k__s1"
        train.mkdir(parents=True)
        for name in offline_to_online.RUN_FILES:
            (train / name).write_text(f"{algo} {name}\n")
    phase = root / "phase" / "pointmaze_large__cql_u60k"
    phase.mkdir(parents=True)
    (phase / "offline_rl.json").write_text("{}")
    (phase / "checkpoint.pt").write_text("never archived")
    offline_to_online.archive_run(args, root / "train" / "pointmaze_large__cql_u60k__s1", "cql", "_u60k")
    offline_to_online.archive_run(args, root / "train" / "pointmaze_large__sac_her_u60k__s1", "sac_her", "_u60k")
    out = archive / "pointmaze_large"
    assert (out / "runs" / "pointmaze_large__cql_u60k__s1" / "metrics.csv").read_text() == "cql metrics.csv\n"
    assert sorted(p.name for p in (out / "phases").iterdir()) == ["pointmaze_large__cql_u60k"]
    assert [p.name for p in (out / "phases" / "pointmaze_large__cql_u60k").iterdir()] == ["offline_rl.json"]


def _final_run(root, algo, seed, curve, final, progress, tag=""):
    d = root / f"{algo}{tag}__s{seed}"
    d.mkdir(parents=True)
    (d / "config.yaml").write_text(f"seed: {seed}\ntag: '{tag}'\nbenchmark:\n  name: fetch_pick_and_place\nalgo:\n"
                                   f"  name: {algo}\n  prior: none\nonline:\n  env_steps: 20000\n")
    rows = "".join(f"{s},{s},{v},{v / 2}\n" for s, v in zip((0, 10000, 20000), curve))
    (d / "metrics.csv").write_text("env_steps,updates,success_rate,progress\n" + rows)
    (d / "summary.json").write_text(json.dumps({"env_steps": 20000, "final_eval": {
        "success_rate": final, "progress": progress, "episodes": 50}}))
    return d


def test_final_table_gives_each_method_s_final_success_and_progress_with_intervals(tmp_path, capsys, monkeypatch):
    sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "benchmarks" / "tools"))
    import final_table

    drawn, plot = {}, final_table.plot_comparison

    def recording_plot(curves, bars, path, *args, **kwargs):  # what each figure's bars show
        drawn[path.name] = bars
        return plot(curves, bars, path, *args, **kwargs)

    monkeypatch.setattr(final_table, "plot_comparison", recording_plot)

    runs = tmp_path / "archive" / "runs"
    for seed, (a, b) in enumerate([(0.10, 0.40), (0.20, 0.50), (0.00, 0.60)]):
        _final_run(runs, "egrpo", seed, (0.0, 0.2, 0.4), b, 0.8, tag="_gripper_object")
        _final_run(runs, "sac_her", seed, (0.0, 0.0, 0.2), a, 0.3)
    (runs / "sac_her__s9").mkdir()  # an unfinished run: left out, named
    (runs / "sac_her__s9" / "config.yaml").write_text((runs / "sac_her__s0" / "config.yaml").read_text())
    rows = {r["method"]: r for r in final_table.main([str(runs), "--reps", "200"])}
    assert list(rows) == ["egrpo_gripper_object", "sac_her"]
    egrpo, sac = rows["egrpo_gripper_object"], rows["sac_her"]
    assert egrpo["final_success"] == pytest.approx(0.5) and sac["final_success"] == pytest.approx(0.1)
    assert egrpo["final_success_ci_low"] >= 0.4 and egrpo["final_success_ci_high"] <= 0.6
    assert sac["final_progress"] == pytest.approx(0.3) and egrpo["seeds"] == 3 and egrpo["episodes"] == "50"
    assert egrpo["auc"] == pytest.approx(0.2)  # (0 + 2 * 0.2 + 0.4) / 4
    out = capsys.readouterr().out
    assert "left out, not finished: sac_her__s9" in out and "| egrpo_gripper_object | 3 | 20,000 | 0.50" in out
    for name in ("final.csv", "success.png", "progress.png"):
        assert (tmp_path / "archive" / name).exists()
    # the figures' bars are the 50-episode finals (egrpo 0.5), not the curves' last 10-episode point (0.4)
    bars = {b["algo"]: b for b in drawn["success.png"]}
    assert bars["egrpo_gripper_object"]["final_mean"] == pytest.approx(0.5)
    assert drawn["progress.png"][0]["final_progress"] == pytest.approx(0.8)
    with pytest.raises(SystemExit, match="no runs"):
        final_table.main([str(tmp_path)])
