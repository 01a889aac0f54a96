"""What a run ran on: the code's git commit (and whether the code differed from it) and the package versions.

Every table of results is made from runs of one commit (or of commits whose behaviour is shown identical), so each
run writes :func:`run_provenance` into its ``config.yaml`` and ``summary.json``.
"""

from __future__ import annotations

import platform
import subprocess
from importlib import metadata
from pathlib import Path

# the packages whose versions change what a run computes
PACKAGES = ("torchrl_egrpo", "torch", "torchrl", "tensordict", "gymnasium", "gymnasium_robotics", "mujoco",
            "metaworld", "minari", "hydra-core", "numpy", "scipy")
# the paths whose changes make the code "dirty": the package, the apps and their configs, the install's pins
CODE_PATHS = ("torchrl_egrpo", "recipes", "pyproject.toml")


def _git(root: Path, *args: str) -> str | None:
    try:
        out = subprocess.run(["git", "-C", str(root), *args], capture_output=True, text=True, timeout=30)
    except (OSError, subprocess.SubprocessError):  # no git on the machine
        return None
    return out.stdout.strip() if out.returncode == 0 else None


def package_versions(packages=PACKAGES) -> dict[str, str | None]:
    """``{distribution: version}``, None for one that is not installed."""
    versions = {}
    for name in packages:
        try:
            versions[name] = metadata.version(name)
        except metadata.PackageNotFoundError:
            versions[name] = None
    return versions


def run_provenance() -> dict:
    """The commit of the checkout this package is imported from, and the installed package versions.

    ``commit`` is None when the package is not imported from a git checkout (e.g. installed from a wheel);
    ``dirty`` is True when the package, the apps or ``pyproject.toml`` differ from that commit (other files,
    e.g. archived results, do not count).
    """
    root = Path(__file__).resolve().parents[2]
    top = _git(root, "rev-parse", "--show-toplevel")
    commit = dirty = None
    if top is not None and Path(top).resolve() == root:
        commit = _git(root, "rev-parse", "HEAD")
        status = _git(root, "status", "--porcelain", "--untracked-files=no", "--", *CODE_PATHS)
        dirty = None if status is None else bool(status)
    return {"commit": commit, "dirty": dirty, "python": platform.python_version(), "packages": package_versions()}


__all__ = ["CODE_PATHS", "PACKAGES", "package_versions", "run_provenance"]
