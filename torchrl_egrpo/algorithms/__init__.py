"""Algorithms: one registered spec each (:class:`Algorithm`), the one place that says how an algorithm is built.

Importing this package registers EGR-PO, its two ablations and the baselines; :func:`algorithm` looks one up
by name, :func:`register` adds one of your own (see the README, "Add an algorithm").
"""

import importlib

from torchrl_egrpo.algorithms.registry import (
    GOALS,
    PRIORS,
    Algorithm,
    LearnerInputs,
    algorithm,
    algorithm_names,
    algorithm_of,
    register,
    unregister,
)

# the modules of the built-in algorithms, each registering its own, in this order (algorithm_names() keeps it)
BUILTIN = ("egrpo", "sac", "gcsl", "explore", "ris", "iql", "awac", "cql", "pex", "spot")
for _module in BUILTIN:
    importlib.import_module(f"torchrl_egrpo.algorithms.{_module}")

__all__ = [
    "BUILTIN",
    "GOALS",
    "PRIORS",
    "Algorithm",
    "LearnerInputs",
    "algorithm",
    "algorithm_names",
    "algorithm_of",
    "register",
    "unregister",
]
