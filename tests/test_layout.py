"""The package's layout holds: imports point down the layers, recipes stay thin, functions stay short.

Read from the source (``ast``), including imports inside functions, which
hide a cycle from Python itself until the function runs.
"""

from __future__ import annotations

import ast
from collections import defaultdict
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
PACKAGE, RECIPES = ROOT / "torchrl_egrpo", ROOT / "recipes"
# the apps, and the modules of factories they share
APPS = ("data", "pretrain", "train", "ant_controller", "analyze")
SHARED = ("stages", "checks", "environment", "learner", "prior_data", "replay", "saved_runs")
MAX_FUNCTION_LINES = 80


def _imports(path: Path, package: str) -> list[tuple[str, list[str]]]:
    """(module, names) of every import in ``path``, relative ones resolved against ``package``."""
    out = []
    for node in ast.walk(ast.parse(path.read_text())):
        if isinstance(node, ast.Import):
            out += [(alias.name, []) for alias in node.names]
        elif isinstance(node, ast.ImportFrom):
            module = node.module or ""
            if node.level:
                base = package.split(".")[: len(package.split(".")) - node.level + 1]
                module = ".".join([*base, module]) if module else ".".join(base)
            out.append((module, [alias.name for alias in node.names]))
    return out


def _subpackage_graph() -> dict[str, set[str]]:
    graph = defaultdict(set)
    for path in PACKAGE.rglob("*.py"):
        parts = path.relative_to(PACKAGE).parts
        if len(parts) < 2:
            continue  # torchrl_egrpo/__init__.py
        for module, _ in _imports(path, "torchrl_egrpo." + ".".join(parts[:-1])):
            target = module.split(".")
            if target[0] == "torchrl_egrpo" and len(target) > 1 and target[1] != parts[0]:
                graph[parts[0]].add(target[1])
    return graph


def test_the_package_never_imports_the_recipes():
    offenders = [
        f"{path.relative_to(ROOT)} imports {module}"
        for path in PACKAGE.rglob("*.py")
        for module, _ in _imports(path, "torchrl_egrpo")
        if module.split(".")[0] in ("recipes", "egrpo_recipes")
    ]
    assert not offenders, offenders


def test_no_import_cycle_between_the_subpackages():
    graph = _subpackage_graph()
    assert {"envs", "data", "modules", "objectives", "learners", "evaluation", "runs"} <= set(graph) | {
        t for ts in graph.values() for t in ts
    }
    state, cycles = {}, []

    def visit(node, stack):
        state[node] = "open"
        for nxt in sorted(graph.get(node, ())):
            if state.get(nxt) == "open":
                cycles.append(" -> ".join([*stack[stack.index(nxt) :], nxt]))
            elif nxt not in state:
                visit(nxt, [*stack, nxt])
        state[node] = "done"

    for node in sorted(graph):
        if node not in state:
            visit(node, [node])
    assert not cycles, f"import cycles between subpackages: {cycles}"


def test_data_and_lower_layers_do_not_import_learners_or_runs_loops():
    graph = _subpackage_graph()
    for low in ("envs", "data", "modules"):
        assert not graph.get(low, set()) & {"learners", "objectives", "evaluation"}, (low, graph.get(low))
    assert "learners" not in graph.get("objectives", set())


def test_recipes_import_no_other_recipe_and_no_private_name():
    offenders = []
    for path in RECIPES.glob("*.py"):
        for module, names in _imports(path, "egrpo_recipes"):
            if not module.startswith("egrpo_recipes."):
                continue
            other = module.split(".")[1]
            if other in APPS:
                offenders.append(f"{path.name} imports the app {other}")
            offenders += [f"{path.name} imports {module}.{n}" for n in names if n.startswith("_")]
    assert not offenders, offenders


def test_train_stays_thin_and_functions_short():
    assert len((RECIPES / "train.py").read_text().splitlines()) <= 350
    long = []
    for path in [*PACKAGE.rglob("*.py"), *RECIPES.glob("*.py")]:
        for node in ast.walk(ast.parse(path.read_text())):
            if isinstance(node, (ast.FunctionDef, ast.AsyncFunctionDef)):
                lines = node.end_lineno - node.lineno + 1
                if lines > MAX_FUNCTION_LINES:
                    long.append(f"{path.relative_to(ROOT)}:{node.lineno} {node.name} ({lines} lines)")
    assert not long, long


def test_no_spec_references_in_the_package():
    """Code and docs cite the paper (sections, equations) and the official code, not our notes."""
    hits = [
        f"{path.relative_to(ROOT)}:{i}"
        for path in [*PACKAGE.rglob("*.py"), *RECIPES.rglob("*.py"), *RECIPES.rglob("*.yaml")]
        for i, line in enumerate(path.read_text().splitlines(), 1)
        if "SPEC" in line or "Stage 1" in line or "Stage 2" in line
    ]
    assert not hits, hits
