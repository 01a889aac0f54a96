"""TorchRL transforms of EGR-PO's online stage (paper Sec. 4.2; Algorithm 1, lines 9-10).

- :class:`SubgoalTransform` queries the high-level policy pi_h(g_sub | s, g)
  at reset and every ``subgoal_interval`` steps and writes ``subgoal``.
- :class:`ExplorationRewardTransform` writes the guiding reward
  r_g = tanh(eta * (V(s', g_sub) - V(s, g_sub))) of each step into ``next``.

Both keep their per-env state in the tensordict (like TorchRL's
``StepCounter``), so they work on batched envs with partial resets, inside
collectors, and in ``ParallelEnv`` workers, with nothing hidden in the
transform object.

Example:
    >>> env = TransformedEnv(make_goal_env("pointmaze_umaze", num_envs=2),
    ...                      Compose(SubgoalTransform(pi_h, subgoal_interval=5),
    ...                              ExplorationRewardTransform(value_fn)))
    >>> td = env.rollout(10)            # td["subgoal"], td["next", "guide_reward"]
"""

from __future__ import annotations

import time
from collections.abc import Callable

import torch
from tensordict import TensorDict, TensorDictBase
from tensordict.nn import TensorDictModule, TensorDictModuleBase
from tensordict.utils import NestedKey
from torch import nn
from torchrl.data import Composite, Unbounded
from torchrl.envs import Transform


def _parameter_device(fn, default: torch.device) -> torch.device:
    """The device of ``fn``'s parameters (a module's, or a bound method's module's), ``default`` for a plain
    function or one without any."""
    parameters = getattr(fn, "parameters", None) or getattr(getattr(fn, "__self__", None), "parameters", None)
    first = next(parameters(), None) if callable(parameters) else None
    return first.device if first is not None else default


def _reset_mask(tensordict: TensorDictBase | None, tensordict_reset: TensorDictBase) -> torch.Tensor:
    """``[*batch]`` bool: which envs this reset call restarts (all when there is no ``_reset``)."""
    reset = tensordict.get("_reset", None) if tensordict is not None else None
    if reset is None:
        return torch.ones(tensordict_reset.batch_size, dtype=torch.bool, device=tensordict_reset.device)
    return reset.reshape(tensordict_reset.batch_size)


class SubgoalTransform(Transform):
    """Write pi_h's subgoal at reset and every ``subgoal_interval`` steps.

    The subgoal proposed from (s_t, g) is held for ``subgoal_interval`` steps
    (official code: 1, a fresh subgoal every step). ``subgoal_age`` counts the
    steps since the current subgoal was proposed; when it reaches the
    interval, the subgoal is refreshed from the new observation and the age
    restarts at 0. Partial resets refresh only the envs being reset.

    Args:
        policy: a TensorDict module reading the observation and the goal
            (``policy.in_keys[:2]``; a :class:`DiffusionSubgoalPolicy` also reads
            ``achieved_goal`` in ``diff`` mode or with the reachable support) and writing ``policy.out_keys[0]``.

    Keyword Args:
        subgoal_interval: steps between two queries, >= 1.
        observation_key / goal_key / achieved_goal_key: the env's keys that
            feed the policy's first, second (and third) input.
        subgoal_key: where the subgoal goes. ``subgoal_age_key``: the counter.
    """

    def __init__(
        self,
        policy: TensorDictModuleBase,
        *,
        subgoal_interval: int = 1,
        observation_key: NestedKey = "observation",
        goal_key: NestedKey = "desired_goal",
        achieved_goal_key: NestedKey = "achieved_goal",
        subgoal_key: NestedKey = "subgoal",
        subgoal_age_key: NestedKey = "subgoal_age",
    ):
        if int(subgoal_interval) < 1:
            raise ValueError(f"subgoal_interval must be >= 1, got {subgoal_interval}")
        super().__init__(in_keys=[observation_key, goal_key], out_keys=[subgoal_key, subgoal_age_key])
        self.policy = policy
        self.subgoal_interval = int(subgoal_interval)
        self.observation_key, self.goal_key, self.achieved_goal_key = observation_key, goal_key, achieved_goal_key
        self.subgoal_key, self.subgoal_age_key = subgoal_key, subgoal_age_key
        self.num_queries = 0  # states pi_h was queried on, and the seconds it took (profiling)
        self.query_seconds = 0.0

    # ---------------------------------------------------------------- helpers
    @torch.no_grad()
    def propose(self, tensordict: TensorDictBase) -> torch.Tensor:
        """pi_h's subgoal for every row of ``tensordict`` (flattened batch)."""
        src = (self.observation_key, self.goal_key, self.achieved_goal_key)
        keys = self.policy.in_keys
        inputs = TensorDict(
            {dst: tensordict.get(s) for dst, s in zip(keys, src)},
            batch_size=tensordict.batch_size,
        )
        t0 = time.perf_counter()
        subgoal = self.policy(inputs).get(self.policy.out_keys[0])
        self.num_queries += inputs.numel()
        self.query_seconds += time.perf_counter() - t0
        return subgoal

    def _refresh(self, source: TensorDictBase, mask: torch.Tensor, old: torch.Tensor | None) -> torch.Tensor:
        if old is not None and not mask.all():
            new = old.clone()
            if mask.any():
                new[mask] = self.propose(source[mask])
            return new
        return self.propose(source)

    # ----------------------------------------------------------- env hooks
    def _reset(self, tensordict: TensorDictBase, tensordict_reset: TensorDictBase) -> TensorDictBase:
        mask = _reset_mask(tensordict, tensordict_reset)
        old = tensordict.get(self.subgoal_key, None) if tensordict is not None else None
        old_age = tensordict.get(self.subgoal_age_key, None) if tensordict is not None else None
        tensordict_reset.set(self.subgoal_key, self._refresh(tensordict_reset, mask, old))
        age = torch.zeros((*tensordict_reset.batch_size, 1), dtype=torch.long, device=tensordict_reset.device)
        if old_age is not None:
            age = torch.where(mask.unsqueeze(-1), age, old_age)
        tensordict_reset.set(self.subgoal_age_key, age)
        return tensordict_reset

    def _step(self, tensordict: TensorDictBase, next_tensordict: TensorDictBase) -> TensorDictBase:
        age = tensordict.get(self.subgoal_age_key) + 1
        due = (age % self.subgoal_interval == 0).reshape(next_tensordict.batch_size)
        subgoal = self._refresh(next_tensordict, due, tensordict.get(self.subgoal_key))
        next_tensordict.set(self.subgoal_key, subgoal)
        next_tensordict.set(self.subgoal_age_key, torch.where(due.unsqueeze(-1), torch.zeros_like(age), age))
        return next_tensordict

    def _call(self, next_tensordict: TensorDictBase) -> TensorDictBase:
        return next_tensordict  # all the work happens in _step / _reset

    def forward(self, tensordict: TensorDictBase) -> TensorDictBase:
        """Outside an env (e.g. on replayed data): propose a subgoal for every row."""
        tensordict.set(self.subgoal_key, self.propose(tensordict))
        return tensordict

    # ----------------------------------------------------------------- specs
    def transform_observation_spec(self, observation_spec: Composite) -> Composite:
        goal_spec = observation_spec[self.goal_key]
        observation_spec[self.subgoal_key] = Unbounded(
            shape=goal_spec.shape, dtype=goal_spec.dtype, device=goal_spec.device
        )
        observation_spec[self.subgoal_age_key] = Unbounded(
            shape=(*observation_spec.shape, 1), dtype=torch.long, device=goal_spec.device
        )
        return observation_spec


class ExplorationRewardTransform(Transform):
    """r_g = tanh(eta * (V(s', g_sub) - V(s, g_sub))), written to ``next[guide_reward]``.

    The exploration reward of paper Sec. 4.2, Eq. 9, taken against the subgoal
    (the g_sub that Eq. 10 pairs r_g with): positive when the step moved
    toward the current subgoal under the pretrained value. ``eta = 0.5``
    reproduces the official code's ``2 * sigmoid(dV) - 1 = tanh(dV / 2)``.
    The subgoal is the one in force when the action was taken (the root
    tensordict's), not the refreshed one in ``next``.

    Args:
        value_fn: V(s, g). Either a ``TensorDictModule`` reading (observation,
            goal) — its inner module is then called on the tensors directly,
            e.g. :meth:`GoalValueLoss.frozen_value` (the fast path: a frozen
            copy of the twin heads) — or any callable mapping a TensorDict with
            ``observation`` and ``goal`` entries to V, ``[*batch]`` or
            ``[*batch, 1]``, e.g. :meth:`GoalValueLoss.estimate_value`.

    Keyword Args:
        eta: the temperature.
        observation_key / subgoal_key / guide_reward_key: env keys.
    """

    def __init__(
        self,
        value_fn: Callable[[TensorDictBase], torch.Tensor],
        *,
        eta: float = 0.5,
        observation_key: NestedKey = "observation",
        subgoal_key: NestedKey = "subgoal",
        guide_reward_key: NestedKey = "guide_reward",
    ):
        if not eta > 0:
            raise ValueError(f"eta must be > 0, got {eta}")
        super().__init__(in_keys=[observation_key, subgoal_key], out_keys=[guide_reward_key])
        self.value_fn, self.eta = value_fn, float(eta)
        self.observation_key, self.subgoal_key, self.guide_reward_key = observation_key, subgoal_key, guide_reward_key

    @torch.no_grad()
    def guide_reward(
        self, observation: torch.Tensor, next_observation: torch.Tensor, subgoal: torch.Tensor
    ) -> torch.Tensor:
        """``[*batch, 1]`` r_g for one transition batch (both V calls in one batch), on the inputs' device
        (V may be on another: a CPU env with a CUDA V)."""
        batch, back = observation.shape[:-1], observation.device
        device = _parameter_device(self.value_fn, back)
        flat = lambda x: x.reshape(-1, x.shape[-1]).to(device)  # noqa: E731
        obs = torch.cat([flat(next_observation), flat(observation)])
        goal = flat(subgoal).repeat(2, 1)
        if isinstance(self.value_fn, TensorDictModule):
            v = self.value_fn.module(obs, goal)
        else:
            v = self.value_fn(TensorDict({"observation": obs, "goal": goal}, batch_size=[obs.shape[0]]))
        v = v.reshape(2, *batch).to(back)
        return torch.tanh(self.eta * (v[0] - v[1])).unsqueeze(-1)

    def _reset(self, tensordict: TensorDictBase, tensordict_reset: TensorDictBase) -> TensorDictBase:
        tensordict_reset.set(
            self.guide_reward_key, torch.zeros((*tensordict_reset.batch_size, 1), device=tensordict_reset.device)
        )
        return tensordict_reset

    def _step(self, tensordict: TensorDictBase, next_tensordict: TensorDictBase) -> TensorDictBase:
        r = self.guide_reward(
            tensordict.get(self.observation_key),
            next_tensordict.get(self.observation_key),
            tensordict.get(self.subgoal_key),
        )
        next_tensordict.set(self.guide_reward_key, r)
        return next_tensordict

    def _call(self, next_tensordict: TensorDictBase) -> TensorDictBase:
        return next_tensordict

    def transform_observation_spec(self, observation_spec: Composite) -> Composite:
        observation_spec[self.guide_reward_key] = Unbounded(
            shape=(*observation_spec.shape, 1), dtype=torch.float32, device=observation_spec.device
        )
        return observation_spec


class _FinalGoal(nn.Module):
    def forward(self, observation: torch.Tensor, goal: torch.Tensor) -> torch.Tensor:
        return goal.clone()


def final_goal_policy(out_key: NestedKey = "subgoal") -> TensorDictModule:
    """A subgoal "policy" for :class:`SubgoalTransform` that returns the final goal itself.

    Example:
        >>> env = TransformedEnv(make_goal_env("pointmaze_umaze"), SubgoalTransform(final_goal_policy()))
        >>> td = env.reset()   # td["subgoal"] == td["desired_goal"]
    """
    return TensorDictModule(_FinalGoal(), in_keys=["observation", "goal"], out_keys=[out_key])


def find_subgoal_transform(env) -> SubgoalTransform:
    """The :class:`SubgoalTransform` of a ``TransformedEnv`` (its transform, or one in its ``Compose``)."""
    transform = getattr(env, "transform", None)
    for t in getattr(transform, "transforms", [transform]):
        if isinstance(t, SubgoalTransform):
            return t
    raise ValueError(f"{type(env).__name__} has no SubgoalTransform")


__all__ = ["ExplorationRewardTransform", "SubgoalTransform", "final_goal_policy", "find_subgoal_transform"]
