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


def test_readme_compose_example_runs(tmp_path, minari_root, umaze_tiny):
    script = tmp_path / "compose.py"
    script.write_text(_readme_block("Compose your own recipe"))
    env = {**os.environ, "MINARI_DATASETS_PATH": minari_root}
    out = subprocess.run([sys.executable, str(script)], capture_output=True, text=True, env=env, timeout=600, cwd=tmp_path)
    assert out.returncode == 0, out.stderr[-3000:]
    stored, updates = re.search(r"(\d+) transitions stored, (\d+) updates", out.stdout).groups()
    assert int(stored) > 0 and int(updates) > 0


@pytest.fixture(scope="module")
def tiny_run(tmp_path_factory, minari_root):
    tmp = tmp_path_factory.mktemp("tiny_run")
    cmd = [
        sys.executable, "-m", "egrpo_recipes.train", "benchmark=pointmaze_umaze", "preset=tiny",
        f"run_dir={tmp / 'pretrain'}", f"train_dir={tmp / 'train'}", "progress=false", "online.env_steps=320",
    ]  # fmt: skip
    out = subprocess.run(cmd, capture_output=True, text=True, env={**os.environ, "MINARI_DATASETS_PATH": minari_root}, timeout=600)
    assert out.returncode == 0, out.stderr[-3000:]
    return tmp / "train"


@pytest.mark.parametrize("name", sorted(p.name for p in (ROOT / "notebooks").glob("*.ipynb")))
def test_notebook_runs_on_a_tiny_run(name, tiny_run, monkeypatch):
    import nbformat
    from nbclient import NotebookClient

    monkeypatch.setenv("EGRPO_RUN", str(tiny_run))
    nb = nbformat.read(ROOT / "notebooks" / name, as_version=4)
    NotebookClient(nb, timeout=600, kernel_name="python3", resources={"metadata": {"path": str(ROOT / "notebooks")}}).execute()
    images = [o for c in nb.cells if c.cell_type == "code" for o in c.get("outputs", []) if "image/png" in o.get("data", {})]
    assert len(images) >= 5  # dataset, value heatmap, subgoal chain, rollout, learning curve
