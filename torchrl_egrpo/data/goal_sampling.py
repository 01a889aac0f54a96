"""Goal-conditioned batches from a flat TensorDict of observation trajectories.

:class:`GoalConditionedDataset` is a small class over a TensorStorage rather
than a TorchRL ``Sampler`` or ``Transform``: a goal-conditioned sample reads
*other* rows than the one drawn (the goal's state, the subgoal's state, the
next state), which a ``Sampler`` (one index per sampled row) and a
``Transform`` (sees only the drawn rows) cannot express. It shares the
storage of a ``ReplayBuffer`` (pass the buffer, its storage or a TensorDict),
and an optional TorchRL ``Transform`` runs on every batch, like
``ReplayBuffer(transform=...)``.

States are indexed per episode ``s_0 .. s_T``: row ``t`` of the storage holds
``s_t`` and ``s_{t+1}`` (under ``next``), so state ``T`` (the final next
observation) is reachable as a goal. All sampling is vectorised and draws
from an explicit ``torch.Generator``.

Value batches (for paper Eq. 3; GCIVL), goal mixture ``p_cur, p_traj, p_rand``
(default 0.2 / 0.5 / 0.3, paper App. A.2):

* current: ``g = achieved_goal(s_t)``;
* trajectory: ``g = achieved_goal(s_{min(t + j, T)})``, ``j ~ Geometric(1 - gamma)`` (j >= 1);
* random: the achieved goal of a uniformly drawn dataset state.

``success = ||achieved_goal(s_t) - g|| < success_threshold`` (or index
equality when the threshold is ``None``), ``reward = success - 1`` and
``terminated = success`` (the loss's mask is ``1 - terminated``).

Transition batches (the offline-to-online baselines, which learn Q(s, a, g) from the dataset's
actions), the value's mixture with the reward on the transition's next state: current
``g = achieved_goal(s_{t+1})``, trajectory ``g = achieved_goal(s_{min(t + j, T)})``, random as
above; ``reward = success(s_{t+1}, g) - 1``, ``terminated = success``. Each row also carries
``return_lower_bound``, a lower bound of the data's own discounted return for its goal (Cal-QL's
reference): ``-(1 - gamma^(d - 1)) / (1 - gamma)`` when the goal is the state ``d`` steps ahead in the
row's episode (the data reaches it within ``d`` steps), ``-1 / (1 - gamma)`` otherwise.

High-level batches (for paper Eqs. 5-7; App. A.2), mixture ``p_traj, p_rand`` (default 0.7 / 0.3,
paper App. B; official maze2d code: 0.5 / 0.5):
trajectory goals ``t_g ~ U{t+1, .., T}`` with subgoal state
``s_{min(t+k, t_g)}``; random goals with subgoal state ``s_{min(t+k, T)}``.
"""

from __future__ import annotations

import math
from collections.abc import Sequence

import torch
from tensordict import TensorDict, TensorDictBase

from torchrl_egrpo.data.datasets import episode_bounds, validate_transitions

__all__ = ["GoalConditionedDataset", "check_mixture"]

GOAL_CURRENT, GOAL_TRAJECTORY, GOAL_RANDOM = 0, 1, 2


def check_mixture(probs: Sequence[float], names: Sequence[str], what: str) -> tuple[float, ...]:
    """Validate a goal mixture: non-negative entries that sum to 1."""
    probs = tuple(float(p) for p in probs)
    if len(probs) != len(names):
        raise ValueError(f"{what} needs {len(names)} probabilities ({', '.join(names)}), got {probs}")
    if any(p < 0 for p in probs) or not math.isclose(sum(probs), 1.0, abs_tol=1e-6):
        raise ValueError(
            f"{what} probabilities ({', '.join(names)}) must be >= 0 and sum to 1, got {probs} (sum {sum(probs):.4g})"
        )
    return probs


def _as_tensordict(data) -> TensorDictBase:
    """A TensorDict, the TensorDict of a TorchRL ``TensorStorage``, or that of a ``ReplayBuffer``'s storage."""
    from torchrl.data import ReplayBuffer, TensorStorage

    if isinstance(data, ReplayBuffer):
        data = data._storage
    if isinstance(data, TensorStorage):
        data = data._storage
    if not isinstance(data, TensorDictBase):
        raise TypeError(f"expected a TensorDict, TensorStorage or ReplayBuffer, got {type(data).__name__}")
    return data


class GoalConditionedDataset:
    """Value and high-level batches with hindsight goals from observation trajectories.

    Args:
        data: flat transitions (see :func:`~torchrl_egrpo.data.datasets.load_observations`):
            a TensorDict, a TorchRL ``TensorStorage`` or a ``ReplayBuffer`` over one,
            with ``observation``, ``achieved_goal``, ``episode`` and ``next`` entries.

    Keyword Args:
        gamma: discount; trajectory goals for the value are ``Geometric(1 - gamma)`` steps ahead.
        value_mixture: (p_cur, p_traj, p_rand) for value goals; must sum to 1.
        high_level_mixture: (p_traj, p_rand) for high-level goals; must sum to 1.
        subgoal_steps: k, the subgoal horizon (>= 1).
        success_threshold: goal-reaching distance in goal space, or ``None`` for index equality.
        generator: the ``torch.Generator`` all draws use (default: a new one seeded 0).
        transform: optional TorchRL ``Transform`` applied to every batch.
        device: where batches are put.

    Example:
        >>> gcd = GoalConditionedDataset(load_observations("egrpo/pointmaze/umaze-diverse-v0"),
        ...                              gamma=0.99, subgoal_steps=25, success_threshold=0.5,
        ...                              generator=torch.Generator().manual_seed(0))
        >>> batch = gcd.sample_value(1024)     # observation, goal, next/observation, next/reward, ...
        >>> hl = gcd.sample_high_level(1024)   # observation, goal, subgoal, subgoal_observation
    """

    def __init__(
        self,
        data,
        *,
        gamma: float = 0.99,
        value_mixture: Sequence[float] = (0.2, 0.5, 0.3),
        high_level_mixture: Sequence[float] = (0.7, 0.3),
        subgoal_steps: int = 25,
        success_threshold: float | None = 0.5,
        generator: torch.Generator | None = None,
        transform=None,
        device: torch.device | str | None = None,
    ):
        if not 0.0 < gamma < 1.0:
            raise ValueError(f"gamma must be in (0, 1), got {gamma}")
        if int(subgoal_steps) != subgoal_steps or subgoal_steps < 1:
            raise ValueError(f"subgoal_steps (k) must be an integer >= 1, got {subgoal_steps}")
        if success_threshold is not None and success_threshold <= 0:
            raise ValueError(f"success_threshold must be > 0 or None, got {success_threshold}")
        self.gamma = float(gamma)
        self.value_mixture = check_mixture(value_mixture, ("p_cur", "p_traj", "p_rand"), "value goal mixture")
        self.high_level_mixture = check_mixture(high_level_mixture, ("p_traj", "p_rand"), "high-level goal mixture")
        self.subgoal_steps = int(subgoal_steps)
        self.success_threshold = success_threshold
        self.generator = generator if generator is not None else torch.Generator().manual_seed(0)
        self.transform = transform
        self.device = device

        td = _as_tensordict(data)
        validate_transitions(td, min_episode_length=1)
        obs, nobs = td["observation"], td["next", "observation"]
        ag, nag = td["achieved_goal"], td["next", "achieved_goal"]
        starts, lengths = episode_bounds(td["episode"])
        n_rows, n_eps = td.shape[0], starts.numel()
        # State table: each episode's T rows' observations, then its final next observation.
        ep_of_row = torch.repeat_interleave(torch.arange(n_eps), lengths)
        self.row_state = torch.arange(n_rows) + ep_of_row  # state index of s_t for row t
        final_rows = starts + lengths - 1
        final_states = final_rows + torch.arange(n_eps) + 1
        n_states = n_rows + n_eps
        self.observations = obs.new_empty((n_states, obs.shape[-1]))
        self.achieved_goals = ag.new_empty((n_states, ag.shape[-1]))
        self.observations[self.row_state] = obs
        self.achieved_goals[self.row_state] = ag
        self.observations[final_states] = nobs[final_rows]
        self.actions = td["action"] if "action" in td.keys() else None  # per row (sample_transitions)
        self.achieved_goals[final_states] = nag[final_rows]
        # Last state index of the episode each row belongs to (T in state indexing).
        self.row_final_state = final_states[ep_of_row]
        self.num_rows, self.num_states, self.num_episodes = n_rows, n_states, n_eps

    def __len__(self) -> int:
        return self.num_rows

    # ------------------------------------------------------------------ helpers
    def _rand(self, n: int) -> torch.Tensor:
        return torch.rand(n, generator=self.generator)

    def _randint(self, high: int, n: int) -> torch.Tensor:
        return torch.randint(high, (n,), generator=self.generator)

    def _category(self, probs: Sequence[float], n: int) -> torch.Tensor:
        edges = torch.tensor(probs, dtype=torch.float64).cumsum(0)[:-1]
        return torch.bucketize(self._rand(n).double(), edges, right=True)

    def geometric_offsets(self, n: int) -> torch.Tensor:
        """``n`` draws of ``Geometric(1 - gamma)`` on {1, 2, ...} by inverse CDF (mean ``1 / (1 - gamma)``)."""
        u = self._rand(n).double().clamp_min(torch.finfo(torch.float64).tiny)
        return torch.ceil(torch.log(u) / math.log(self.gamma)).clamp_min(1).long()

    def _finish(self, batch: TensorDict) -> TensorDict:
        if self.transform is not None:
            batch = self.transform(batch)
        return batch.to(self.device) if self.device is not None else batch

    def _value_goals(self, batch_size: int, current: int) -> tuple[torch.Tensor, ...]:
        """(rows, their states t, goal kinds, goal state indices) from the value's mixture; a current goal is the
        state ``current`` steps ahead (0: s_t, the value's; 1: s_{t+1}, where a transition's reward is scored)."""
        rows = self._randint(self.num_rows, batch_size)
        t = self.row_state[rows]
        final = self.row_final_state[rows]
        kind = self._category(self.value_mixture, batch_size)
        traj_goal = torch.minimum(t + self.geometric_offsets(batch_size), final)
        rand_goal = self._randint(self.num_states, batch_size)
        goal_idx = torch.where(
            kind == GOAL_CURRENT, t + current, torch.where(kind == GOAL_TRAJECTORY, traj_goal, rand_goal)
        )
        return rows, t, kind, goal_idx

    # ------------------------------------------------------------------ batches
    def sample_value(self, batch_size: int) -> TensorDict:
        """A value batch: ``observation``, ``goal``, ``goal_type`` (0 cur / 1 traj / 2 rand),
        ``index``/``goal_index`` (state indices) and ``next: {observation, reward, terminated, done}``."""
        _, t, kind, goal_idx = self._value_goals(batch_size, current=0)
        ag = self.achieved_goals[t]
        goal = self.achieved_goals[goal_idx]
        if self.success_threshold is None:
            success = goal_idx == t
        else:
            success = torch.linalg.vector_norm(ag - goal, dim=-1) < self.success_threshold
        success = success.unsqueeze(-1)
        batch = TensorDict(
            {
                "observation": self.observations[t],
                "achieved_goal": ag,
                "goal": goal,
                "goal_type": kind,
                "index": t,
                "goal_index": goal_idx,
                # an explicit TensorDict: a plain nested dict goes through TensorDict.from_any (slow)
                "next": TensorDict(
                    {
                        "observation": self.observations[t + 1],
                        "reward": success.float() - 1.0,
                        "terminated": success,
                        "done": success,
                    },
                    batch_size=[batch_size],
                ),
            },
            batch_size=[batch_size],
        )
        return self._finish(batch)

    def sample_transitions(self, batch_size: int, *, goal_key: str = "goal", action_eps: float = 0.0) -> TensorDict:
        """An action-labelled batch for goal-conditioned Q-learning: ``observation``, ``action``, ``goal_key``,
        ``achieved_goal``, ``goal_type``, ``return_lower_bound`` and ``next: {observation, achieved_goal, goal_key,
        reward, terminated, done}`` (the goal under ``next`` too: torchrl's losses read the next state's inputs
        there). ``action_eps`` clamps actions to ``[-1 + eps, 1 - eps]``, inside a tanh policy's support.

        Raises:
            ValueError: the data has no actions (load it with ``with_actions=True``).
        """
        if self.actions is None:
            raise ValueError("transition batches need the dataset's actions: load it with with_actions=True")
        rows, t, kind, goal_idx = self._value_goals(batch_size, current=1)
        final = self.row_final_state[rows]
        next_ag, goal = self.achieved_goals[t + 1], self.achieved_goals[goal_idx]
        if self.success_threshold is None:
            success = goal_idx == t + 1
        else:
            success = torch.linalg.vector_norm(next_ag - goal, dim=-1) < self.success_threshold
        ahead = (goal_idx > t) & (goal_idx <= final)  # the goal is a later state of this row's episode
        steps = (goal_idx - t).clamp_min(1).double()
        never = -1.0 / (1.0 - self.gamma)
        bound = torch.where(ahead, -(1.0 - self.gamma ** (steps - 1)) / (1.0 - self.gamma), never)
        bound = torch.where(success, 0.0, bound).float().unsqueeze(-1)
        action = self.actions[rows]
        if action_eps > 0:
            action = action.clamp(-1.0 + action_eps, 1.0 - action_eps)
        success = success.unsqueeze(-1)
        batch = TensorDict(
            {
                "observation": self.observations[t],
                "action": action,
                "achieved_goal": self.achieved_goals[t],
                goal_key: goal,
                "goal_type": kind,
                "return_lower_bound": bound,
                "next": TensorDict(
                    {
                        "observation": self.observations[t + 1],
                        "achieved_goal": next_ag,
                        goal_key: goal,
                        "reward": success.float() - 1.0,
                        "terminated": success,
                        "done": success,
                    },
                    batch_size=[batch_size],
                ),
            },
            batch_size=[batch_size],
        )
        return self._finish(batch)

    def sample_high_level(self, batch_size: int) -> TensorDict:
        """A high-level batch: ``observation``, ``goal``, ``subgoal`` (goal space),
        ``subgoal_observation`` (the full state there), ``goal_type`` (1 traj / 2 rand)
        and the state indices ``index``, ``goal_index``, ``subgoal_index``."""
        rows = self._randint(self.num_rows, batch_size)
        t = self.row_state[rows]
        final = self.row_final_state[rows]
        is_traj = self._rand(batch_size) < self.high_level_mixture[0]
        # t_g ~ U{t+1, ..., T}; every row has t < T, so the range is never empty.
        span = (final - t).double()
        traj_goal = t + 1 + torch.floor(self._rand(batch_size).double() * span).long().clamp_max(final - t - 1)
        rand_goal = self._randint(self.num_states, batch_size)
        goal_idx = torch.where(is_traj, traj_goal, rand_goal)
        sub_idx = torch.minimum(t + self.subgoal_steps, torch.where(is_traj, traj_goal, final))
        batch = TensorDict(
            {
                "observation": self.observations[t],
                "achieved_goal": self.achieved_goals[t],
                "goal": self.achieved_goals[goal_idx],
                "subgoal": self.achieved_goals[sub_idx],
                "subgoal_observation": self.observations[sub_idx],
                "goal_type": torch.where(is_traj, GOAL_TRAJECTORY, GOAL_RANDOM),
                "index": t,
                "goal_index": goal_idx,
                "subgoal_index": sub_idx,
            },
            batch_size=[batch_size],
        )
        return self._finish(batch)
