"""The algorithm registry: one :class:`Algorithm` spec per algorithm, looked up by its name (``algo.name``).

A spec says everything the apps ask of an algorithm: the prior data it uses (:data:`PRIORS`), what its
low-level policy is conditioned on, whether it uses EGR-PO's guiding critic, how its learner is built from
its config sections (:class:`LearnerInputs`), its own config checks and the per-step quantities it reports.
``egrpo-train`` builds everything through the spec of ``algo.name``; no code compares algorithm names.

A new algorithm is a module that calls :func:`register` and a yaml under the apps' ``algo`` config group
(``algo.name`` and its own settings; ``algo.module`` names the module to import when it is not one of
:mod:`torchrl_egrpo.algorithms`' own).
"""

from __future__ import annotations

import importlib
from collections.abc import Callable, Mapping
from dataclasses import dataclass, field
from types import MappingProxyType
from typing import Any

import torch

# none: no prior data; observations: EGR-PO's offline stage (V and pi_h, action-free); transitions: the dataset's
# transitions with their actions, mixed into the online batches; actions: an offline phase on the dataset's
# transitions with their actions, then the same learner online (the offline-to-online baselines)
PRIORS = ("none", "observations", "transitions", "actions")
# what the low-level policy is conditioned on: pi_h's subgoals, or the task's final goal
GOALS = ("subgoal", "final")


@dataclass(frozen=True)
class LearnerInputs:
    """What a learner is built from: the algorithm's config section, the low-level settings, the env's
    dimensions and action spec, the normalisers fitted on the data the algorithm gets, and the low-level
    networks every algorithm starts from (pi_l, the twin critics Q and the guiding critic Q_g of
    :func:`~torchrl_egrpo.modules.low_level.make_low_level_networks`, built before the learner so that every
    algorithm draws its initial weights from the same random stream)."""

    algo: Any  # the algo config section (an omegaconf DictConfig or a mapping): the algorithm's own settings
    low_level: Any  # a LowLevelConfig
    obs_dim: int
    goal_dim: int
    action_spec: Any
    obs_normalizer: torch.nn.Module
    goal_normalizer: torch.nn.Module
    actor: torch.nn.Module
    qvalue: torch.nn.Module
    guide: torch.nn.Module
    device: torch.device
    goal_dims: tuple[int, ...]  # the state dims that are the achieved goal (RIS: a subgoal state as a goal)

    @property
    def normalizers(self) -> tuple[torch.nn.Module, torch.nn.Module]:
        return self.obs_normalizer, self.goal_normalizer


def _no_check(algo, online) -> None:
    return None


@dataclass(frozen=True)
class Algorithm:
    """One algorithm.

    Args:
        name: its ``algo.name``.
        summary: one line for the README's table of algorithms.
        prior: the prior data it uses (:data:`PRIORS`); it decides the phase before the online one (the
            offline stage for ``observations``, the offline phase on the dataset's actions for ``actions``).
        learner: the name of its learner family (recorded in each run's config as ``algo.learner``).
        build: ``build(inputs: LearnerInputs)``: the learner (``update(batch)``, ``actor``, ``state_dict``,
            ``updates``; :class:`~torchrl_egrpo.learners.online.OnlineLearner` or
            :class:`~torchrl_egrpo.learners.gcsl.GCSLLearner`).
        goal: what the low-level policy is conditioned on (:data:`GOALS`); ``subgoal`` needs the offline stage.
        guidance: EGR-PO's guiding critic Q_g on the exploration reward r_g (needs the offline stage).
        check: ``check(algo, online)``: its own config checks, raising ``ValueError`` with the key at fault.
        step_means: per-step keys of the collected data whose means it reports, as ``{key: metric}``
            (training rows get ``metric``, evaluation rows ``eval_<metric>``).
    """

    name: str
    summary: str
    prior: str
    learner: str
    build: Callable[[LearnerInputs], Any]
    goal: str = "final"
    guidance: bool = False
    check: Callable[[Any, Any], None] = _no_check
    step_means: Mapping[str, str] = field(default_factory=lambda: MappingProxyType({}))

    def __post_init__(self):
        if not self.name or "__" in self.name:
            raise ValueError(f"an algorithm's name must be non-empty and free of '__', got {self.name!r}")
        if self.prior not in PRIORS:
            raise ValueError(f"algorithm {self.name!r}: prior must be one of {PRIORS}, got {self.prior!r}")
        if self.goal not in GOALS:
            raise ValueError(f"algorithm {self.name!r}: goal must be one of {GOALS}, got {self.goal!r}")
        if (self.goal == "subgoal" or self.guidance) and self.prior != "observations":
            raise ValueError(
                f"algorithm {self.name!r}: pi_h's subgoals and the guiding critic need the offline stage "
                "(prior='observations')"
            )

    @property
    def record(self) -> dict:
        """What each run's config records of the spec (``algo.prior``, ``goal``, ``guidance``, ``learner``)."""
        return {"prior": self.prior, "goal": self.goal, "guidance": self.guidance, "learner": self.learner}


_REGISTRY: dict[str, Algorithm] = {}


def register(spec: Algorithm, *, replace: bool = False) -> Algorithm:
    """Add ``spec`` to the registry (``replace=True``: over one of the same name); returns it."""
    if not isinstance(spec, Algorithm):
        raise TypeError(f"register takes an Algorithm, got {type(spec).__name__}")
    if spec.name in _REGISTRY and not replace and _REGISTRY[spec.name] is not spec:
        raise ValueError(f"an algorithm named {spec.name!r} is already registered (pass replace=True)")
    _REGISTRY[spec.name] = spec
    return spec


def algorithm(name: str, module: str | None = None) -> Algorithm:
    """The spec registered as ``name``; ``module`` (``algo.module``) is imported first when ``name`` is not yet
    registered (an algorithm defined outside this package)."""
    if name not in _REGISTRY and module:
        importlib.import_module(module)
    if name not in _REGISTRY:
        hint = "" if module else "; an algorithm of your own: set algo.module to the module that registers it"
        raise ValueError(f"unknown algo {name!r}; registered: {', '.join(algorithm_names())}{hint}")
    return _REGISTRY[name]


def algorithm_of(algo) -> Algorithm:
    """The spec of a config's ``algo`` section (``algo.name``, and ``algo.module`` when it is set)."""
    return algorithm(str(algo["name"]), algo.get("module"))


def algorithm_names() -> tuple[str, ...]:
    """The registered algorithms' names, in registration order."""
    return tuple(_REGISTRY)


def unregister(name: str) -> None:
    """Remove ``name`` from the registry (a test's own algorithm)."""
    _REGISTRY.pop(name, None)


__all__ = [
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
