"""The README's compose example and the notebooks run as they are written."""

import os
import re
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]


def _readme_block(title: str) -> str:
    text = (ROOT / "README.md").read_text()
    section = text.split(f"## {title}", 1)[1]
    return re.search(r"```python\n(.*?)```", section, re.S).group(1)


@pytest.mark.slow  # ~90 s: trains the README's composed recipe
def test_readme_compose_example_runs(tmp_path, minari_root, umaze_tiny):
    script = tmp_path / "compose.py"
    script.write_text(_readme_block("Compose your own recipe"))
    env = {**os.environ, "MINARI_DATASETS_PATH": minari_root}
    out = subprocess.run(
        [sys.executable, str(script)], capture_output=True, text=True, env=env, timeout=600, cwd=tmp_path
    )
    assert out.returncode == 0, out.stderr[-3000:]
    stored, updates = re.search(r"(\d+) transitions stored, (\d+) updates", out.stdout).groups()
    assert int(stored) > 0 and int(updates) > 0


@pytest.fixture(scope="module")
def tiny_run(tmp_path_factory, minari_root):
    tmp = tmp_path_factory.mktemp("tiny_run")
    cmd = [
        sys.executable, "-m", "egrpo_recipes.train", "benchmark=pointmaze_umaze", "preset=tiny",
        f"run_dir={tmp / 'pretrain'}", f"train_dir={tmp / 'train'}", "progress=false", "online.env_steps=320",
    ]
    out = subprocess.run(
        cmd, capture_output=True, text=True, env={**os.environ, "MINARI_DATASETS_PATH": minari_root}, timeout=600
    )
    assert out.returncode == 0, out.stderr[-3000:]
    return tmp / "train"


@pytest.fixture(scope="module")
def fake_sweep(tmp_path_factory):
    from conftest import write_fake_run

    root = tmp_path_factory.mktemp("sweep")
    for seed in range(3):
        write_fake_run(root, "egrpo", seed, [0.0, 0.5 + 0.1 * seed, 1.0])
        write_fake_run(root, "sac_her", seed, [0.0, 0.0, 0.2 * seed])
    return root


def _execute(name):
    import nbformat
    from nbclient import NotebookClient

    nb = nbformat.read(ROOT / "notebooks" / name, as_version=4)
    NotebookClient(
        nb, timeout=600, kernel_name="python3", resources={"metadata": {"path": str(ROOT / "notebooks")}}
    ).execute()
    return [
        o for c in nb.cells if c.cell_type == "code" for o in c.get("outputs", []) if "image/png" in o.get("data", {})
    ]


def test_notebooks_are_all_tested():
    assert sorted(p.name for p in (ROOT / "notebooks").glob("*.ipynb")) == [
        "01_pointmaze_walkthrough.ipynb",
        "02_sample_efficiency.ipynb",
        "03_why_it_works.ipynb",
    ]


@pytest.mark.slow  # trains a tiny run first
def test_walkthrough_notebook_runs_on_a_tiny_run(tiny_run, monkeypatch):
    monkeypatch.setenv("EGRPO_RUN", str(tiny_run))
    assert len(_execute("01_pointmaze_walkthrough.ipynb")) >= 5  # dataset, value heatmap, subgoal chain, rollout, curve


def test_sample_efficiency_notebook_runs_on_a_sweep(fake_sweep, monkeypatch):
    monkeypatch.setenv("EGRPO_SWEEP_ROOT", str(fake_sweep))
    monkeypatch.setenv("EGRPO_BENCHMARK", "pointmaze_medium")
    assert len(_execute("02_sample_efficiency.ipynb")) == 3  # aggregate curves, per-seed curves, steps to 0.5


@pytest.mark.slow  # an end-to-end run (make test-slow; .ci/run runs both marks)
def test_why_it_works_notebook_runs_on_a_tiny_run_and_on_the_archive(tiny_run, monkeypatch, tmp_path):
    monkeypatch.setenv("EGRPO_STAGE", str(tiny_run.parent / "pretrain"))
    monkeypatch.setenv("EGRPO_RUNS", str(tiny_run))
    monkeypatch.setenv("EGRPO_WINDOW", "80")
    monkeypatch.setenv("EGRPO_OUT", str(tmp_path))
    results = Path(__file__).parents[1] / "benchmarks" / "results" / "why_it_works"
    sweeps = len(list(results.glob("sweeps*/pointmaze_medium__cpu__summary.csv")))  # drawn from the archive in both
    # value spread, guidance fields, coverage, visitation, then the archived sweeps
    assert len(_execute("03_why_it_works.ipynb")) == 4 + sweeps
    monkeypatch.delenv("EGRPO_STAGE")
    monkeypatch.delenv("EGRPO_RUNS")
    archived = len(list(results.glob("*/coverage.csv")))
    # the archived value spreads and guidance shares, one figure per archived coverage (with its visitation), sweeps
    assert len(_execute("03_why_it_works.ipynb")) == 2 + archived + sweeps and archived >= 1


def _layout_block() -> str:
    return re.search(r"## Layout\n\n```\n(.*?)```", (ROOT / "README.md").read_text(), re.S).group(1)


def test_readme_algo_table_lists_exactly_the_registered_algorithms():
    from torchrl_egrpo.algorithms import algorithm_names

    text = (ROOT / "README.md").read_text()
    table = text.split("| `algo=` |", 1)[1].split("\n\n", 1)[0]
    rows = re.findall(r"^\| `([a-z_]+)` \|", table, re.M)
    assert rows == list(algorithm_names()), (rows, algorithm_names())


def test_readme_layout_names_every_module_of_the_listed_folders():
    """The layout's lines for objectives/, algorithms/, learners/, runs/ and recipes/ name each of their modules."""
    lines = _layout_block().splitlines()

    def entry(folder: str) -> str:  # the folder's line and its continuation lines
        start = next(i for i, line in enumerate(lines) if line.strip().startswith(f"{folder}/"))
        block = [lines[start]]
        for line in lines[start + 1 :]:
            if not line.startswith(" " * 16):
                break
            block.append(line)
        return " ".join(block)

    for folder, path in [("objectives", "torchrl_egrpo/objectives"), ("algorithms", "torchrl_egrpo/algorithms"),
                         ("learners", "torchrl_egrpo/learners"), ("runs", "torchrl_egrpo/runs"), ("recipes", "recipes")]:
        modules = {p.stem for p in (ROOT / path).glob("*.py")} - {"__init__"}
        if folder == "recipes":  # the apps and the factories they share
            modules -= {"data", "pretrain", "train", "ant_controller", "analyze"}
        text = entry(folder)
        missing = sorted(m for m in modules if not re.search(rf"\b{m}\b", text))
        assert not missing, f"README's layout does not name {folder}/ {missing}"


DOCS = ["README.md", "BENCHMARKS.md", *sorted(str(p.relative_to(ROOT)) for p in (ROOT / "docs").rglob("*.md"))]
TOP = ("benchmarks/", "docs/", "recipes/", "torchrl_egrpo/", "tests/", "notebooks/", ".ci/")
FILES = ("Makefile", "pyproject.toml", "README.md", "BENCHMARKS.md")


def _cited_paths(doc: str) -> list[tuple[str, Path]]:
    """(the text, the path it names) for every repository path a doc cites: in backticks or as a link target."""
    text = (ROOT / doc).read_text()
    found = []
    for token in re.findall(r"`([^`\n]+)`", text):
        for word in token.split():
            word = word.strip("'\",;:()")
            if word.startswith(TOP) or word in FILES:
                found.append((word, ROOT / word))
    for target in re.findall(r"\]\(([^)\s]+)\)", text):
        if re.match(r"[a-z]+://|#|mailto:", target):
            continue
        target = target.split("#", 1)[0]
        found.append((target, ((ROOT / doc).parent / target)))
    # placeholders and the folders a command creates are not repository paths
    return [(w, p) for w, p in found if not re.search(r"[<>{}*$]|\.\.\.", w) and not w.startswith("runs/")]


def _exists(path: Path) -> bool:
    """A file or folder; ``file.py::test_name`` (a pytest node): the file defines that test."""
    name, _, test = str(path).partition("::")
    if test:
        return Path(name).exists() and f"def {test.split('[')[0]}(" in Path(name).read_text()
    return path.exists()


@pytest.mark.parametrize("doc", DOCS)
def test_every_path_a_doc_cites_exists(doc):
    missing = sorted({w for w, path in _cited_paths(doc) if not _exists(path)})
    assert not missing, f"{doc} cites paths that do not exist: {missing}"


@pytest.mark.parametrize("doc", DOCS)
def test_every_command_a_doc_cites_exists(doc):
    """``python <script>``, ``make <target>`` and the ``egrpo-*`` apps: the script, target or entry point exists."""
    text = (ROOT / doc).read_text()
    makefile = (ROOT / "Makefile").read_text()
    apps = set(re.findall(r"^(egrpo-[a-z-]+) =", (ROOT / "pyproject.toml").read_text(), re.M))
    bad = []
    for script in re.findall(r"python (?:-m )?((?:benchmarks|recipes|tests)/[\w/.-]+\.(?:py|sh))", text):
        if not (ROOT / script).exists():
            bad.append(script)
    for target in re.findall(r"`make ([\w-]+)", text):
        if not re.search(rf"^{target}:", makefile, re.M):
            bad.append(f"make {target}")
    for app in re.findall(r"\b(egrpo-[a-z][a-z-]*[a-z])\b", text):
        if app not in apps and not app.startswith("egrpo-train-"):
            bad.append(app)
    assert not bad, f"{doc} cites commands that do not exist: {sorted(set(bad))}"


@pytest.mark.parametrize("doc", DOCS)
def test_docs_point_inside_the_repository(doc):
    text = (ROOT / doc).read_text()
    assert not re.findall(r"~/exp|\$HOME|/root/", text), f"{doc} cites a path outside the repository"


def test_benchmarks_hold_no_home_paths_or_process_kills():
    import subprocess as sp

    files = sp.run(["git", "ls-files", "benchmarks"], cwd=ROOT, capture_output=True, text=True).stdout.split()
    bad = []
    for name in files:
        if name.endswith((".png", ".npz")):
            continue
        text = (ROOT / name).read_text(errors="replace")
        if re.search(r"~/exp|\$HOME|/root/|\bkill\b|\bpkill\b", text):
            bad.append(name)
    assert not bad, bad


def test_readme_and_benchmarks_stay_short():
    assert len((ROOT / "README.md").read_text().splitlines()) <= 250
    assert len((ROOT / "BENCHMARKS.md").read_text().splitlines()) <= 500


def test_readme_results_table_is_recomputed_from_the_archive():
    sys.path.insert(0, str(ROOT / "benchmarks" / "tools"))
    import results_table

    readme = results_table.readme_table((ROOT / "README.md").read_text())
    assert readme == results_table.table(), "README's results table differs: python benchmarks/tools/results_table.py --write"
    assert len(results_table.ROWS) >= 5
