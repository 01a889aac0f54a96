"""Hindsight replay of the online stage (paper Sec. 4.2).

The low-level policy is trained on the subgoal task: the stored goal is the
subgoal in force at each step. At sample time, ``her_ratio`` (0.8) of the
batch gets its goal replaced by an achieved goal of the same episode, a
future one; then *every* sample's reward and done are recomputed against
its goal: reward -1, or 0 with ``terminated = done = True`` when
``||achieved_goal(s') - g|| < threshold``.

:class:`HindsightReplayBuffer` extends torchrl's :class:`HERReplayBuffer`
rather than rewriting it (episode-boundary cache, wrap-around handling,
``her_ratio`` split and the relabelling itself are its own). It adds what
HERReplayBuffer cannot do:

- the official code's offset distribution, ``offsets="exponential"``:
  Exponential(scale = k) future offsets, a fraction of them 0
  (HERReplayBuffer only has uniform "future");
- reward *and* termination recomputed on the whole batch, with the goal of
  ``next`` set to the same goal (a TD target must bootstrap on the goal it
  is scored against; HERReplayBuffer only rewrites the reward of the
  relabelled part);
- the *behaviour* subgoal, the one in force when the step was collected,
  kept under its own key (``behavior_goal_key``), which relabelling never
  touches: the guiding critic's target r_g was computed against it, so
  Q_g must be fitted on it, not on the relabelled goal (paper Sec. 4.2, the Q_g loss);
- goal offsets that stay inside an episode that wraps past the end of a
  full storage (HERReplayBuffer's episode lookup returns an end *before*
  the sampled index for such an episode).

HERReplayBuffer finds episodes as contiguous storage runs ending in ``done``;
a collector over batched envs interleaves envs and cuts episodes at batch
edges. Two ways around it: :class:`EpisodeWriter` holds each env's steps
until its episode ends and then writes the episode in one piece;
:class:`StepHindsightReplayBuffer` writes every batch as it comes and finds
each env's episodes from the batch layout (no step waits for its episode's end).

Example:
    >>> rb = HindsightReplayBuffer(storage=LazyTensorStorage(100_000), batch_size=256,
    ...                            threshold=0.5, offsets="exponential", offset_scale=25)
    >>> writer = EpisodeWriter(rb)
    >>> for data in collector:          # [num_envs, T]
    ...     writer.extend(data)
    ...     batch = rb.sample()
"""

from __future__ import annotations

import torch
from tensordict import TensorDictBase
from tensordict.utils import NestedKey
from torchrl.data import HERReplayBuffer, LazyTensorStorage, TensorDictReplayBuffer


class FilledRowsStorage(LazyTensorStorage):
    """A :class:`LazyTensorStorage` whose checkpoint holds only the rows written so far.

    LazyTensorStorage allocates all ``max_size`` rows at the first write, and its
    ``state_dict`` returns that whole tensor: a 1M-row online buffer made every
    checkpoint of a 10k-step SawyerReach run 180 MB (and about 1 GB with
    AntMaze's 29-d states). Here ``state_dict`` returns a copy of the filled rows
    (all of them once the buffer has wrapped) and ``load_state_dict`` allocates
    ``max_size`` rows again and writes them back, so a resumed buffer samples and
    grows exactly as the saved one. torchrl has no such option (0.14.1); the
    writer's cursor is the buffer's own ``state_dict``'s.
    """

    def state_dict(self) -> dict:
        n = len(self)
        rows = self._storage[:n].clone() if self.initialized and n else None  # a slice is a view: clone
        return {"rows": rows, "_len": n, "max_size": self.max_size}

    def load_state_dict(self, state_dict: dict) -> None:
        if "rows" not in state_dict:  # a checkpoint of the whole storage (LazyTensorStorage's format)
            return super().load_state_dict(state_dict)
        if int(state_dict["max_size"]) != self.max_size:
            raise ValueError(
                f"checkpointed buffer has {state_dict['max_size']} rows, this one {self.max_size}: "
                "resume with the same buffer size (egrpo-train: online.buffer_size)"
            )
        rows = state_dict["rows"]
        if rows is not None:
            if not self.initialized:
                self._init(rows[0])
            self._storage[: rows.shape[0]] = rows
        self._len = int(state_dict["_len"])
        self._bump_mutation_revision()


class HindsightReplayBuffer(HERReplayBuffer):
    """HER over the subgoal task with EGR-PO's reward, done and offset rules.

    Keyword Args:
        threshold: success radius in goal space.
        her_ratio: fraction of each batch relabelled to a future achieved goal (0.8).
        offsets: ``"exponential"`` (official: Exponential(scale=``offset_scale``),
            ``zero_offset_prob`` of them 0) or ``"future"`` (HER: uniform
            over the rest of the episode).
        offset_scale: the scale k of exponential offsets (the subgoal steps).
        zero_offset_prob: fraction of exponential offsets set to 0.
        goal_key: the stored goal (``"subgoal"``), relabelled at sample time.
        behavior_goal_key: where :meth:`extend` keeps a copy of the goal as collected
            (``"behavior_subgoal"``); sampling returns it untouched. ``None``: no copy.
        achieved_goal_key: where relabelled goals come from
            (``("next", "achieved_goal")``: offset 0 is the goal reached by this step).
        generator: ``torch.Generator`` for the exponential offsets (``"future"``
            offsets draw from torch's global RNG, as HERReplayBuffer's do).
        offset_key: where sampling writes each row's hindsight offset: the steps from the row
            to the one that reached its relabelled goal (0: this step); for a row that keeps its
            goal, the steps to its episode's last step if that step reaches the goal, else -1 (the
            episode, so far, does not end on it). ``None`` (default): not written. Cal-QL's return
            bound is exact from it.
        Other keyword arguments go to :class:`HERReplayBuffer` (``storage``,
        ``batch_size``, ``sampler``, ``transform``...).
    """

    def __init__(
        self,
        *,
        threshold: float,
        her_ratio: float = 0.8,
        offsets: str = "exponential",
        offset_scale: float = 25.0,
        zero_offset_prob: float = 0.3,
        goal_key: NestedKey = "subgoal",
        behavior_goal_key: NestedKey | None = "behavior_subgoal",
        achieved_goal_key: NestedKey = ("next", "achieved_goal"),
        generator: torch.Generator | None = None,
        offset_key: NestedKey | None = None,
        **kwargs,
    ):
        if offsets not in ("exponential", "future"):
            raise ValueError(f"offsets must be 'exponential' or 'future', got {offsets!r}")
        if not threshold > 0:
            raise ValueError(f"threshold must be > 0, got {threshold}")
        if not offset_scale > 0 or not 0 <= zero_offset_prob <= 1:
            raise ValueError("offset_scale must be > 0 and zero_offset_prob in [0, 1]")
        super().__init__(
            self._goal_reward,
            her_ratio=her_ratio,
            strategy="future",
            goal_key=goal_key,
            achieved_goal_key=achieved_goal_key,
            **kwargs,
        )
        self.threshold, self.offsets = float(threshold), offsets
        self.offset_scale, self.zero_offset_prob = float(offset_scale), float(zero_offset_prob)
        self.generator = generator
        self.behavior_goal_key, self.offset_key = behavior_goal_key, offset_key
        self._next_goal_key = ("next", *((goal_key,) if isinstance(goal_key, str) else goal_key))

    # ----------------------------------------------------------- the rules
    def _success(self, td: TensorDictBase) -> torch.Tensor:
        reached = td.get(("next", "achieved_goal"))
        return (reached - td.get(self.goal_key)).norm(dim=-1, keepdim=True) < self.threshold

    def _goal_reward(self, td: TensorDictBase) -> torch.Tensor:
        return self._success(td).float() - 1.0

    def _keep_behavior_goal(self, data: TensorDictBase) -> TensorDictBase:
        if self.behavior_goal_key is None or self.behavior_goal_key in data.keys(True):
            return data
        data = data.copy()  # a shallow copy: the caller's tensordict keeps its keys
        data.set(self.behavior_goal_key, data.get(self.goal_key).clone())
        return data

    def extend(self, tensordict: TensorDictBase, *args, **kwargs):
        """Write transitions, with their goal also kept as the behaviour goal (``behavior_goal_key``)."""
        return super().extend(self._keep_behavior_goal(tensordict), *args, **kwargs)

    def add(self, data: TensorDictBase):
        return super().add(self._keep_behavior_goal(data))

    def _get_episode_range(self, idx, episode_ends):
        """(start, end) of each index's episode, the end *unwrapped*: it may be ``>= len(storage)``.

        Once the storage is full, an episode written across its end has its
        last steps at the start of the storage, so its end index is smaller
        than the sampled one and HERReplayBuffer's lookup (the first boundary
        at or after the index) finds the next episode's end, or none. Such an
        index lies after the last boundary; its episode ends at the first
        boundary, one storage length later.
        """
        ep_start, ep_end = super()._get_episode_range(idx, episode_ends)
        if len(episode_ends):
            wrapped = idx.to(episode_ends.device) > episode_ends[-1]
            ep_end = torch.where(wrapped, episode_ends[0] + len(self._storage), ep_end)
        return ep_start, ep_end

    def _sample_goal_indices(self, her_idx, ep_starts, ep_ends, storage_len):
        return self._goal_sources(her_idx, ep_starts, ep_ends, storage_len)[0]

    def _goal_sources(self, her_idx, ep_starts, ep_ends, storage_len) -> tuple[torch.Tensor, torch.Tensor]:
        """(the rows the relabelled goals come from, their offsets from ``her_idx``)."""
        span = (ep_ends - her_idx).clamp_min(0)  # steps left in the episode (ends unwrapped)
        offsets = self._draw_offsets(span)
        return (her_idx + offsets) % storage_len, offsets

    def _episode_tail(self, idx, episode_ends) -> tuple[torch.Tensor, torch.Tensor]:
        """(the storage row of each index's episode's last step, the steps from the index to it)."""
        starts, ends = self._get_episode_range(idx, episode_ends)
        span = (ends - idx.to(ends.device)).clamp_min(0)
        return (idx.to(ends.device) + span) % len(self._storage), span

    def _steps_to_goal_at_end(self, idx, goal, episode_ends) -> torch.Tensor:
        """For rows that keep their goal: the steps to their episode's last step where that step reaches the
        goal (the episode ended on it), else -1. An online episode's return-to-go, as Cal-QL's replay
        computes it when the episode ends: a lower bound of the return, exact where the goal ends the episode."""
        end_rows, span = self._episode_tail(idx, episode_ends)
        stored = getattr(self._storage, "_storage", None)
        achieved = (
            stored.get(self.achieved_goal_key)[end_rows.to(goal.device)]
            if stored is not None
            else self._storage.get(end_rows).get(self.achieved_goal_key)
        )
        reached = (achieved - goal).norm(dim=-1) < self.threshold
        return torch.where(reached, span.to(goal.device), torch.full_like(span.to(goal.device), -1))

    def _draw_offsets(self, span: torch.Tensor) -> torch.Tensor:
        """Future offsets, each at most its ``span`` (the steps left in its episode)."""
        n = span.shape[0]
        if self.offsets == "exponential":
            u = torch.rand(n, generator=self.generator)
            offsets = torch.floor(-self.offset_scale * torch.log1p(-u)).long()  # Exponential(scale) by inverse CDF
            zero = torch.rand(n, generator=self.generator) < self.zero_offset_prob
            offsets = torch.where(zero, torch.zeros_like(offsets), offsets).minimum(span)
        else:  # HER "future": uniform over this step and the rest of the episode
            # torch's global RNG, the draws HERReplayBuffer makes: the same offsets as its draw from the same seed
            u = torch.rand(n)
            offsets = (u * (span + 1)).long().minimum(span)
        return offsets

    def _sample(self, batch_size: int):
        """HER's draw (HERReplayBuffer._sample: the same rows, episodes, offsets and random draws), then
        every row's reward and done against its goal.

        Written out rather than calling HERReplayBuffer._sample: that gathers every key of the
        goal-source rows (``storage.get(rows)``, ~30 leaves) to read one, and scores the relabelled
        rows' reward, which is then scored again for the whole batch here. One gather of the
        achieved goal and one scoring halve the draw (BENCHMARKS.md, "Where the sampling's time goes").
        """
        self._validate_storage_keys()
        data, info = TensorDictReplayBuffer._sample(self, batch_size)  # the rows, as HER draws them
        episode_ends = self._get_episode_ends(self._storage)
        idx = info["index"][0] if isinstance(info["index"], tuple) else torch.as_tensor(info["index"])
        n_her = int(idx.shape[0] * self.her_ratio)
        with data.unlock_():
            goal = data.get(self.goal_key)
            if len(episode_ends) and n_her:
                rows = idx[:n_her]
                starts, ends = self._get_episode_range(rows, episode_ends)
                source, offsets = self._goal_sources(rows, starts, ends, len(self._storage))
                stored = getattr(self._storage, "_storage", None)  # a TensorStorage's TensorDict of rows
                achieved = (
                    stored.get(self.achieved_goal_key)[source.to(goal.device)]
                    if stored is not None
                    else self._storage.get(source).get(self.achieved_goal_key)  # another storage: HER's gather
                )
                goal[:n_her] = achieved
            if self.offset_key is not None:
                offset = torch.full(goal.shape[:1], -1, dtype=torch.long, device=goal.device)
                if len(episode_ends) and n_her:
                    offset[:n_her] = offsets.to(goal.device)
                if len(episode_ends) and n_her < idx.shape[0]:  # the rows that keep their goal
                    offset[n_her:] = self._steps_to_goal_at_end(idx[n_her:], goal[n_her:], episode_ends)
                data.set(self.offset_key, offset)
            data.set(self.goal_key, goal)  # in place already, unless the batch is a lazy stack
            data.set(self._next_goal_key, goal)
            success = self._success(data)
            data.set(("next", "reward"), success.float() - 1.0)
            data.set(("next", "terminated"), success)
            data.set(("next", "done"), success | data.get(("next", "truncated"), torch.zeros_like(success)))
        return data, info


class StepHindsightReplayBuffer(HindsightReplayBuffer):
    """A :class:`HindsightReplayBuffer` that takes a batched collector's steps as they come.

    :class:`EpisodeWriter` holds each env's steps until its episode ends, so with
    long episodes (AntMaze: 700-1000 steps on 8 envs) nothing can be sampled for
    thousands of env steps, and every step waits up to an episode. Here every
    ``[num_envs, steps]`` batch is written at once (``extend``), env by env, and
    the buffer knows the layout: row ``r`` is step ``r % steps`` of env
    ``(r // steps) % num_envs`` in write ``r // (num_envs * steps)``, so each env's
    steps form a stream in write order, and a hindsight goal is drawn from the
    same env's stream, up to its episode's end or, for an unfinished episode, up
    to the last step written. Offsets never cross an episode's end, the write
    head, or the wrap of a full storage (the stream is ordered from its oldest
    write).

    Keyword Args:
        num_envs, steps: the shape of every batch written (the collector's
            ``[num_envs, frames_per_batch // num_envs]``).
        Other keyword arguments: :class:`HindsightReplayBuffer`'s; the storage's size
        must be a multiple of ``num_envs * steps``.

    :meth:`end_episodes` marks each env's last written step as the end of a
    (truncated) episode, as :meth:`EpisodeWriter.flush` does, e.g. when the
    envs restart after a resume.
    """

    def __init__(self, *, num_envs: int, steps: int, **kwargs):
        super().__init__(**kwargs)
        if num_envs < 1 or steps < 1:
            raise ValueError(f"num_envs and steps must be >= 1, got {num_envs}, {steps}")
        self.num_envs, self.steps = int(num_envs), int(steps)
        self.block = self.num_envs * self.steps  # rows per write
        capacity = int(self._storage.max_size)
        if capacity % self.block:
            raise ValueError(
                f"the storage's {capacity} rows must be a multiple of num_envs * steps = {self.block} "
                f"(e.g. {capacity // self.block * self.block})"
            )
        self.num_blocks = capacity // self.block
        self.stream_len = self.num_blocks * self.steps  # steps of one env the storage holds
        self.writes = 0

    def extend(self, tensordict: TensorDictBase, *args, **kwargs):
        """Write one ``[num_envs, steps]`` batch (env by env)."""
        if tuple(tensordict.shape) != (self.num_envs, self.steps):
            raise ValueError(
                f"StepHindsightReplayBuffer takes [num_envs, steps] = [{self.num_envs}, {self.steps}] batches, "
                f"got {list(tensordict.shape)}"
            )
        out = super().extend(tensordict.detach().reshape(-1), *args, **kwargs)
        self.writes += 1
        return out

    def add(self, data: TensorDictBase):
        raise NotImplementedError("StepHindsightReplayBuffer takes whole [num_envs, steps] batches: use extend")

    # ------------------------------------------------------------- layout
    def _head_block(self) -> int:
        """The oldest write's block (0 until the storage wraps)."""
        return self.writes % self.num_blocks if self.writes > self.num_blocks else 0

    def _env_and_position(self, rows: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        """(env, position in the env's stream from its oldest step) of storage rows."""
        rows = rows.long()
        block, within = rows // self.block, rows % self.block
        age = (block - self._head_block()) % self.num_blocks
        return within // self.steps, age * self.steps + within % self.steps

    def _row(self, env: torch.Tensor, position: torch.Tensor) -> torch.Tensor:
        block = (position // self.steps + self._head_block()) % self.num_blocks
        return block * self.block + env * self.steps + position % self.steps

    def _written_steps(self) -> int:
        """Steps of each env in the storage."""
        return min(self.writes, self.num_blocks) * self.steps

    # --------------------------------------------------- episodes (HER's hooks)
    def _get_episode_ends(self, storage) -> torch.Tensor:
        """The episode ends as sorted keys ``env * stream_len + position``, then a sentinel past them all.

        Rebuilt after every write.
        """
        key = (len(storage), self.writes)
        if key != self._last_cache_key:
            n = len(storage)
            done = storage[:].get(self.end_key)[:n].reshape(-1).bool()
            rows = done.nonzero(as_tuple=True)[0]
            env, position = self._env_and_position(rows)
            ends = torch.sort(env * self.stream_len + position).values
            self._episode_ends_cache = torch.cat([ends, torch.tensor([self.num_envs * self.stream_len])])
            self._last_cache_key = key
        return self._episode_ends_cache

    def _get_episode_range(self, idx, episode_ends):
        """(position, episode end's position) in the env's stream; an unfinished episode ends at the last step written."""
        env, position = self._env_and_position(torch.as_tensor(idx).to(episode_ends.device))
        first = episode_ends[torch.searchsorted(episode_ends, env * self.stream_len + position)]
        same_env = first < (env + 1) * self.stream_len
        end = torch.where(same_env, first - env * self.stream_len, torch.full_like(position, self._written_steps() - 1))
        return position, end

    def _episode_tail(self, idx, episode_ends) -> tuple[torch.Tensor, torch.Tensor]:
        position, end = self._get_episode_range(idx, episode_ends)
        env = (torch.as_tensor(idx).long().to(position.device) % self.block) // self.steps
        span = (end - position).clamp_min(0)
        return self._row(env, position + span), span

    def _goal_sources(self, her_idx, ep_starts, ep_ends, storage_len) -> tuple[torch.Tensor, torch.Tensor]:
        # ep_starts: the positions _get_episode_range found for these rows (HER passes them on)
        position, env = ep_starts, (torch.as_tensor(her_idx).long() % self.block) // self.steps
        offsets = self._draw_offsets((ep_ends - position).clamp_min(0))
        return self._row(env, position + offsets), offsets

    # ------------------------------------------------------------ episodes
    def end_episodes(self) -> None:
        """Mark each env's last written step ``truncated`` (and ``done``): the envs restart from here."""
        if self.writes == 0:
            return
        envs = torch.arange(self.num_envs)
        rows = self._row(envs, torch.full_like(envs, self._written_steps() - 1))
        # in place on the storage's tensors: Storage.set would count the rows as new ones (its length grows)
        data = self._storage._storage
        for key in ("truncated", "done"):
            if ("next", key) in data.keys(True):
                data.get(("next", key))[rows] = True
        self._last_cache_key = None

    def state_dict(self) -> dict:
        return {**super().state_dict(), "stream_writes": self.writes}

    def load_state_dict(self, state_dict: dict) -> None:
        state_dict = dict(state_dict)
        self.writes = int(state_dict.pop("stream_writes"))
        super().load_state_dict(state_dict)
        self._last_cache_key = None


class StepWriter:
    """:class:`EpisodeWriter`'s interface for a :class:`StepHindsightReplayBuffer`: every batch is written at once.

    ``flush`` ends each env's episode at its last written step (truncated); nothing is
    pending, so its state is empty.
    """

    def __init__(self, buffer: StepHindsightReplayBuffer):
        self.buffer = buffer

    def extend(self, data: TensorDictBase) -> int:
        self.buffer.extend(data)
        return data.numel()

    def flush(self) -> int:
        self.buffer.end_episodes()
        return 0

    num_pending = 0

    def state_dict(self) -> dict:
        return {}

    def load_state_dict(self, state: dict) -> None:
        pass


class EpisodeWriter:
    """Write a batched collector's steps into a buffer one whole episode at a time.

    ``extend(data)`` takes a ``[num_envs, T]`` batch (or ``[T]`` for one env),
    keeps each env's steps until a step with ``next.done``, then writes that
    env's episode contiguously. :meth:`flush` writes the unfinished episodes
    as truncated (e.g. before the envs are reset on resume); ``state_dict``
    keeps them in a checkpoint.
    """

    def __init__(self, buffer):
        self.buffer = buffer
        self.pending: dict[int, list[TensorDictBase]] = {}
        self.episodes_written = 0

    def extend(self, data: TensorDictBase) -> int:
        """Returns the number of transitions written."""
        data = data.detach()  # e.g. an env.rollout outside no_grad: the buffer must not keep graphs
        if data.ndim == 1:
            data = data.unsqueeze(0)
        done = data.get(("next", "done")).reshape(data.shape)
        written = 0
        for env in range(data.shape[0]):
            start = 0
            ends = done[env].nonzero().flatten().tolist()
            for end in ends:
                written += self._write(env, data[env, start : end + 1])
                start = end + 1
            if start < data.shape[1]:
                self.pending.setdefault(env, []).append(data[env, start:].clone())
        return written

    def _write(self, env: int, tail: TensorDictBase) -> int:
        parts = self.pending.pop(env, []) + [tail]
        episode = torch.cat(parts) if len(parts) > 1 else parts[0]
        self.buffer.extend(episode)
        self.episodes_written += 1
        return episode.shape[0]

    def flush(self) -> int:
        """Write every unfinished episode, marked truncated at its last step."""
        written = 0
        for env in sorted(self.pending):
            parts = self.pending.pop(env)
            episode = torch.cat(parts).clone()
            for key in ("truncated", "done"):
                if ("next", key) in episode.keys(True):
                    episode[-1].set_(("next", key), torch.ones_like(episode[-1].get(("next", key))))
            self.buffer.extend(episode)
            self.episodes_written += 1
            written += episode.shape[0]
        return written

    @property
    def num_pending(self) -> int:
        return sum(sum(p.shape[0] for p in parts) for parts in self.pending.values())

    def state_dict(self) -> dict:
        return {
            "pending": {env: torch.cat(parts) for env, parts in self.pending.items()},
            "episodes_written": self.episodes_written,
        }

    def load_state_dict(self, state: dict) -> None:
        self.pending = {int(env): [td] for env, td in state["pending"].items()}
        self.episodes_written = int(state["episodes_written"])


__all__ = ["EpisodeWriter", "FilledRowsStorage", "HindsightReplayBuffer", "StepHindsightReplayBuffer", "StepWriter"]
