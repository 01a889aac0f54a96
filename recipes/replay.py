"""egrpo-train's replay: the hindsight replay buffer, how collected batches reach it, and the update batches
drawn from it (mixed with ExPLORe's prior transitions, or with the offline-to-online baselines' dataset rows)."""

from __future__ import annotations

import torch
from omegaconf import DictConfig
from tensordict import TensorDictBase

from torchrl_egrpo.data.goal_sampling import GoalConditionedDataset
from torchrl_egrpo.data.hindsight import (
    EpisodeWriter,
    FilledRowsStorage,
    HindsightReplayBuffer,
    StepHindsightReplayBuffer,
    StepWriter,
)
from torchrl_egrpo.data.prior import PriorTransitions
from torchrl_egrpo.learners.offline_rl import sample_offline

HINDSIGHT_OFFSET = "hindsight_offset"  # the replay rows' relabelling offsets (Cal-QL's bound online)


def make_buffer(
    online: DictConfig, hindsight: DictConfig, *, threshold: float, num_prior: int | None, generator: torch.Generator,
    offset_key: str | None = None,
) -> HindsightReplayBuffer:
    """The hindsight replay buffer; its batches are the online part of each update batch.

    ``online.write``: ``steps`` (every collected batch is sampled from at once,
    :class:`StepHindsightReplayBuffer`; its size rounded down to whole batches) or
    ``episodes`` (null: a step waits for its episode's end,
    :class:`EpisodeWriter`). ``num_prior=None``: the sampler asks for each batch's size itself (the
    offline-to-online baselines' share of dataset rows varies). ``offset_key``: where batches get each row's
    hindsight offset (Cal-QL's return bound).
    """
    size, common = int(online.buffer_size), {}
    if online.get("write") == "steps":
        # a multi-sync collector's batch stacks its workers' envs: num_envs per worker
        workers = int(online.get("collector_workers", 1)) if online.get("collector") == "multisync" else 1
        frames, num_envs = int(online.frames_per_batch), int(online.num_envs) * workers
        size = size // frames * frames
        common = dict(num_envs=num_envs, steps=frames // num_envs)
    cls = StepHindsightReplayBuffer if common else HindsightReplayBuffer
    return cls(
        **common,
        storage=FilledRowsStorage(size),  # checkpoints hold only the filled rows
        batch_size=None if num_prior is None else int(online.batch_size) - num_prior,
        threshold=float(threshold),
        her_ratio=float(hindsight.her_ratio),
        offsets=str(hindsight.offsets),
        offset_scale=float(hindsight.offset_scale),
        zero_offset_prob=float(hindsight.zero_offset_prob),
        generator=generator,
        offset_key=offset_key,
    )


def batch_sampler(buffer, prior: PriorTransitions | None, n_prior: int, generator, guide_goal: str = "behavior"):
    """``sample()``: a replay batch, or (ExPLORe) online rows plus ``n_prior`` prior rows.

    The prior rows get goals drawn from the online rows' task goals (``desired_goal``).
    ``guide_goal="relabelled"`` (an ablation of the guiding critic's wiring) hands Q_g
    the relabelled goal in place of the behaviour subgoal.
    """
    if prior is None:
        sample = buffer.sample
    else:

        def sample() -> TensorDictBase:
            online = buffer.sample()
            tasks = online.get("desired_goal")
            mixed = prior.sample(tasks[torch.randint(tasks.shape[0], (n_prior,), generator=generator)])
            online = online.select(*mixed.keys(True, True), strict=False)
            online.set("optimistic", torch.zeros((*online.shape, 1), dtype=torch.bool))
            return torch.cat([online, mixed])

    if guide_goal == "behavior":
        return sample

    def relabelled() -> TensorDictBase:
        batch = sample()
        batch.set(buffer.behavior_goal_key, batch.get(buffer.goal_key))
        return batch

    return relabelled


def make_writer(buffer: HindsightReplayBuffer):
    """How collected batches reach ``buffer``: as they come, or one whole episode at a time (see :func:`make_buffer`)."""
    return StepWriter(buffer) if isinstance(buffer, StepHindsightReplayBuffer) else EpisodeWriter(buffer)


def offline_rl_sampler(buffer, data: GoalConditionedDataset, cfg: DictConfig, generator: torch.Generator,
                       lower_bound_key: str | None = None):
    """``sample()``: an online batch of ``online.batch_size`` rows, hindsight replay mixed with dataset rows.

    ``algo.offline_ratio``: the dataset's share of each batch, or ``proportional``: each row drawn from the
    union of the dataset and the replay buffer, as the references' one buffer holding both (CORL's
    fine-tuning scripts). At least one row is online. The rows keep the keys both sources have.

    ``lower_bound_key`` (Cal-QL's return bound; the buffer must write ``HINDSIGHT_OFFSET``): a replay row
    whose goal was relabelled to the one its episode reached Δ steps later gets that path's return,
    -(1 - gamma^Δ) / (1 - gamma), as the dataset rows do (0 where this step reaches it). A row that keeps
    its episode's goal gets its episode's return-to-go, as Cal-QL's online replay: the same path's return when
    the episode ends on that goal Δ steps on, -1 / (1 - gamma) when it does not (or not yet). The bound is of
    the -1 / 0 reward; a loss that rescales the reward (CQL's ``reward_scale``) rescales the bound with it.
    """
    batch, share, gamma = int(cfg.online.batch_size), cfg.algo.offline_ratio, float(cfg.low_level.gamma)
    never = -1.0 / (1.0 - gamma)

    def sample() -> TensorDictBase:
        p = len(data) / (len(data) + len(buffer)) if share == "proportional" else float(share)
        n_off = int(torch.binomial(torch.tensor(float(batch)), torch.tensor(p), generator=generator))
        n_off = min(n_off, batch - 1)
        online = buffer.sample(batch - n_off)
        if lower_bound_key is not None:
            reached, offset = online.get(("next", "terminated")), online.get(HINDSIGHT_OFFSET).unsqueeze(-1)
            dtype = online.get(("next", "reward")).dtype
            path = -(1.0 - gamma ** offset.clamp_min(0).to(dtype)) / (1.0 - gamma)  # reached Δ steps on
            online.set(lower_bound_key, torch.where(reached, 0.0, torch.where(offset >= 0, path, never)).to(dtype))
        if n_off == 0:
            return online
        offline = sample_offline(data, n_off, float(cfg.offline_rl.action_eps))
        keys = set(online.keys(True, True)) & set(offline.keys(True, True))
        return torch.cat([online.select(*keys), offline.select(*keys)])

    return sample


__all__ = ["HINDSIGHT_OFFSET", "batch_sampler", "make_buffer", "make_writer", "offline_rl_sampler"]
