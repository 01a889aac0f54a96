"""Hindsight replay on the subgoal task and whole-episode writing."""

import pytest
import torch
from conftest import replay_episodes as _episodes
from tensordict import TensorDict
from torchrl.data import LazyTensorStorage

from torchrl_egrpo.data.hindsight import EpisodeWriter, FilledRowsStorage, HindsightReplayBuffer
from torchrl_egrpo.runs.checkpoint import load_checkpoint


@pytest.mark.parametrize("offsets", ["exponential", "future"])
def test_relabelled_goals_rewards_and_dones(offsets):
    rb = HindsightReplayBuffer(
        storage=LazyTensorStorage(1000),
        batch_size=4000,
        threshold=0.5,
        her_ratio=0.8,
        offsets=offsets,
        offset_scale=3.0,
        generator=torch.Generator().manual_seed(0),
        offset_key="hindsight_offset",
    )
    for ep in _episodes([8, 9, 7]):
        rb.extend(ep)
    b = rb.sample()
    goal, ag_next = b["subgoal"], b["next", "achieved_goal"]
    relabelled = goal[:, 0] < 1000
    # the offset: how many steps on the relabelled goal was reached (its row's next achieved goal), -1: not relabelled
    offset = b["hindsight_offset"]
    assert offset.dtype == torch.long and torch.equal(offset[~relabelled], torch.full_like(offset[~relabelled], -1))
    assert torch.equal(offset[relabelled], (goal[relabelled, 0] - ag_next[relabelled, 0]).long())
    assert relabelled.float().mean() == pytest.approx(0.8, abs=0.01)
    # a relabelled goal is a future achieved goal of the same episode: same tens digit, not earlier
    ep = b["observation"][:, 2]
    assert (torch.div(goal[relabelled, 0] - 1, 10, rounding_mode="floor") == ep[relabelled]).all()
    assert (goal[relabelled, 0] >= ag_next[relabelled, 0]).all()
    # reward -1, or 0 with terminated = done = True when reached; next goal = goal
    reached = (ag_next - goal).norm(dim=-1) < 0.5
    assert torch.equal(b["next", "reward"].squeeze(-1), reached.float() - 1)
    assert torch.equal(b["next", "terminated"].squeeze(-1), reached)
    assert torch.equal(b["next", "done"].squeeze(-1), reached)
    assert torch.equal(b["next", "subgoal"], goal)
    assert (~reached[~relabelled]).all()
    if offsets == "exponential":  # 30% zero offsets (+ clipped ones): reached right away
        assert reached[relabelled].float().mean() > 0.3


def test_exponential_offsets_follow_their_distribution():
    rb = HindsightReplayBuffer(
        storage=LazyTensorStorage(10),
        batch_size=1,
        threshold=0.5,
        offset_scale=5.0,
        zero_offset_prob=0.3,
        generator=torch.Generator().manual_seed(1),
    )
    n = 200_000
    idx = torch.zeros(n, dtype=torch.long)
    goal = rb._sample_goal_indices(idx, idx, torch.full((n,), 10**6), 10**6)
    assert (goal == 0).float().mean().item() == pytest.approx(
        0.3 + 0.7 * (1 - torch.exp(torch.tensor(-0.2)).item()), abs=0.01
    )
    # floor(Exp(5)) has mean 1 / (e^(1/5) - 1) ~ 4.52
    nonzero_mean = 0.7 * (1 / (torch.exp(torch.tensor(0.2)).item() - 1))
    assert goal.float().mean().item() == pytest.approx(nonzero_mean, rel=0.03)
    # never past the episode's end
    assert (rb._sample_goal_indices(idx, idx, torch.full((n,), 3), 10) <= 3).all()


@pytest.mark.parametrize("offsets", ["exponential", "future"])
def test_relabelled_goals_never_leave_an_episode_that_wraps_the_storage(offsets):
    # 20 rows, three 8-step episodes: the third is written over rows 16-19 then 0-3
    torch.manual_seed(0)
    rb = HindsightReplayBuffer(
        storage=LazyTensorStorage(20),
        batch_size=20_000,
        threshold=0.5,
        her_ratio=1.0,
        offsets=offsets,
        offset_scale=4.0,
        zero_offset_prob=0.0,
        generator=torch.Generator().manual_seed(0),
    )
    for ep in _episodes([8, 8, 8]):
        rb.extend(ep)
    b = rb.sample()
    episode, step = b["observation"][:, 2], b["observation"][:, 3]
    goal_episode = torch.div(b["subgoal"][:, 0] - 1, 10, rounding_mode="floor")
    goal_step = b["subgoal"][:, 0] - 1 - 10 * goal_episode
    assert (goal_episode == episode).all()  # none from another episode
    assert (goal_step >= step).all()
    wrapped = episode == 2
    assert wrapped.any() and (goal_step[wrapped & (step < 4)] >= 4).any()  # goals past the wrap are reached


def test_the_behaviour_goal_survives_relabelling():
    rb = HindsightReplayBuffer(storage=LazyTensorStorage(100), batch_size=500, threshold=0.5)
    episodes = _episodes([8, 9])
    for e, ep in enumerate(episodes):
        ep.set("subgoal", torch.full((ep.shape[0], 2), 1000.0 + e))  # each episode its own behaviour goal
        rb.extend(ep)
    assert "behavior_subgoal" not in episodes[0].keys()  # the caller's data keeps its keys
    b = rb.sample()
    relabelled = b["subgoal"][:, 0] < 1000
    assert 0.7 < relabelled.float().mean() < 0.9
    expected = 1000.0 + b["observation"][:, 2]
    assert torch.equal(b["behavior_subgoal"][:, 0], expected) and torch.equal(b["behavior_subgoal"][:, 1], expected)
    off = HindsightReplayBuffer(storage=LazyTensorStorage(100), batch_size=8, threshold=0.5, behavior_goal_key=None)
    off.extend(episodes[0])
    assert "behavior_subgoal" not in off.sample().keys()


def test_bad_hindsight_arguments():
    with pytest.raises(ValueError, match="offsets must be"):
        HindsightReplayBuffer(storage=LazyTensorStorage(10), threshold=0.5, offsets="final-ish")
    with pytest.raises(ValueError, match="threshold"):
        HindsightReplayBuffer(storage=LazyTensorStorage(10), threshold=0.0)


def test_episode_writer_makes_interleaved_batches_contiguous():
    a, b = _episodes([5, 7])
    rb = HindsightReplayBuffer(storage=LazyTensorStorage(100), batch_size=8, threshold=0.5)
    writer = EpisodeWriter(rb)
    # two envs, batches of 3 steps: env 0 runs episode a (5 steps), env 1 episode b (7 steps)
    extra = a[:2].clone()  # env 0 starts a new episode after its done, unfinished at the end
    both = torch.stack([torch.cat([a, extra]), b])
    for start in range(0, 7, 3):
        writer.extend(both[:, start : start + 3])
    stored = rb.storage[: len(rb)]
    assert len(rb) == 12  # a (5) then b (7), each in one piece
    assert torch.equal(stored["observation"][:5], a["observation"])
    assert torch.equal(stored["observation"][5:], b["observation"])
    assert writer.num_pending == 2  # env 0's two padded steps
    state = writer.state_dict()
    other = EpisodeWriter(rb)
    other.load_state_dict(state)
    assert other.flush() == 2 and len(rb) == 14
    assert rb.storage[13]["next", "truncated"].item() and rb.storage[13]["next", "done"].item()


def test_checkpoint_holds_the_filled_rows_and_resumes_the_same_buffer(tmp_path):
    def buffer(seed):
        return HindsightReplayBuffer(
            storage=FilledRowsStorage(10_000),
            batch_size=16,
            threshold=0.5,
            generator=torch.Generator().manual_seed(seed),
        )

    rb = buffer(0)
    for ep in _episodes([7, 5, 9]):
        rb.extend(ep)
    torch.save(rb.state_dict(), tmp_path / "rb.pt")
    assert (tmp_path / "rb.pt").stat().st_size < 100_000  # 21 rows, not the 10k allocated
    fresh = buffer(0)
    fresh.load_state_dict(load_checkpoint(tmp_path / "rb.pt"))
    assert len(fresh) == 21 and fresh._storage._storage.shape[0] == 10_000
    assert (fresh[:21] == rb[:21]).all()
    torch.manual_seed(1)
    a = rb.sample()
    torch.manual_seed(1)
    b = fresh.sample()
    assert (a == b).all()  # the same episodes, offsets and relabelled rewards
    for target in (rb, fresh):  # both grow the same way after the resume
        target.extend(_episodes([4])[0])
    assert len(fresh) == 25 and (fresh[:25] == rb[:25]).all()
    with pytest.raises(ValueError, match="buffer_size"):
        HindsightReplayBuffer(storage=FilledRowsStorage(50), batch_size=4, threshold=0.5).load_state_dict(
            load_checkpoint(tmp_path / "rb.pt")
        )
    empty = buffer(0)
    empty.load_state_dict(buffer(0).state_dict())  # nothing written yet
    assert len(empty) == 0


def _stream_batch(write: int, num_envs: int, steps: int, done_at: set) -> TensorDict:
    """Write ``write`` of a [num_envs, steps] stream: step t of env e achieves the goal (e, t); done where asked."""
    t = torch.arange(write * steps, (write + 1) * steps).expand(num_envs, steps)
    env = torch.arange(num_envs).unsqueeze(-1).expand(num_envs, steps)
    done = torch.tensor([[(e, int(s)) in done_at for s in row] for e, row in enumerate(t)]).unsqueeze(-1)
    goal = torch.stack([env, t], -1).float()
    return TensorDict(
        {
            "observation": goal.clone(),
            "subgoal": torch.full_like(goal, -100.0),
            "next": {
                "achieved_goal": goal,
                "reward": torch.zeros(num_envs, steps, 1),
                "done": done,
                "truncated": done.clone(),
                "terminated": torch.zeros_like(done),
            },
        },
        batch_size=[num_envs, steps],
    )


@pytest.mark.parametrize("offsets", ["exponential", "future"])
def test_streamed_steps_relabel_within_their_env_and_episode_up_to_the_last_written_step(offsets):
    from torchrl_egrpo.data.hindsight import StepHindsightReplayBuffer

    num_envs, steps, done_at = 3, 4, {(0, 5), (1, 2), (1, 9), (2, 13)}
    rb = StepHindsightReplayBuffer(
        storage=FilledRowsStorage(3 * num_envs * steps), batch_size=600, threshold=0.5, her_ratio=1.0,
        offsets=offsets, offset_scale=3.0, zero_offset_prob=0.0, num_envs=num_envs, steps=steps,
        generator=torch.Generator().manual_seed(0), offset_key="hindsight_offset",
    )
    for write in range(5):  # 5 writes into 3 blocks: the storage wraps twice
        rb.extend(_stream_batch(write, num_envs, steps, done_at))
        last = (write + 1) * steps - 1
        oldest = max(0, write - 2) * steps
        batch = rb.sample()
        env, t = batch["observation"].long().unbind(-1)
        goal_env, goal_t = batch["subgoal"].long().unbind(-1)
        assert torch.equal(batch["hindsight_offset"], goal_t - t)  # the steps from the row to its goal's row
        assert (goal_env == env).all() and (goal_t >= t).all() and (goal_t <= last).all()
        assert (t >= oldest).all()  # only rows still in the storage
        for e, s, g in zip(env.tolist(), t.tolist(), goal_t.tolist()):  # never past the episode's end
            assert not any((e, d) in done_at for d in range(s, g)), (e, s, g)
        if write == 4:  # an unfinished episode reaches its last written step
            assert ((goal_env == 0) & (goal_t == last)).any()
    # before any episode ended, the first batch can already be sampled (nothing waits for an episode's end)
    fresh = StepHindsightReplayBuffer(
        storage=FilledRowsStorage(num_envs * steps), batch_size=8, threshold=0.5, num_envs=num_envs, steps=steps
    )
    fresh.extend(_stream_batch(0, num_envs, steps, set()))
    assert len(fresh) == num_envs * steps and fresh.sample().shape == (8,)


def test_streamed_buffer_refuses_other_shapes_and_marks_restarts():
    from torchrl_egrpo.data.hindsight import StepHindsightReplayBuffer

    with pytest.raises(ValueError, match="multiple of num_envs"):
        StepHindsightReplayBuffer(storage=FilledRowsStorage(10), batch_size=2, threshold=0.5, num_envs=2, steps=3)
    rb = StepHindsightReplayBuffer(storage=FilledRowsStorage(12), batch_size=4, threshold=0.5, num_envs=2, steps=3)
    with pytest.raises(ValueError, match=r"\[num_envs, steps\] = \[2, 3\]"):
        rb.extend(_stream_batch(0, 2, 4, set()))
    rb.extend(_stream_batch(0, 2, 3, set()))
    rb.end_episodes()  # a resume: each env's last step ends its episode
    done = rb[:6]["next", "done"].reshape(2, 3)
    assert done[:, -1].all() and not done[:, :-1].any()
    state = rb.state_dict()
    again = StepHindsightReplayBuffer(storage=FilledRowsStorage(12), batch_size=4, threshold=0.5, num_envs=2, steps=3)
    again.load_state_dict(state)
    assert again.writes == 1 and len(again) == 6


def _reference_sample(rb, batch_size):
    """The reference draw: torchrl's HERReplayBuffer._sample, then every row scored against its goal."""
    from torchrl.data import HERReplayBuffer

    data, info = HERReplayBuffer._sample(rb, batch_size)
    with data.unlock_():
        goal = data.get(rb.goal_key)
        data.set(("next", rb.goal_key), goal)
        success = rb._success(data)
        data.set(("next", "reward"), success.float() - 1.0)
        data.set(("next", "terminated"), success)
        data.set(("next", "done"), success | data.get(("next", "truncated")))
    return data


@pytest.mark.parametrize("streamed", [False, True])
@pytest.mark.parametrize("offsets", ["exponential", "future"])
def test_the_one_gather_draw_is_herreplaybuffers_draw(streamed, offsets):
    """The same rows, relabelled goals, rewards and dones as HERReplayBuffer's draw, from the same random draws."""
    from torchrl_egrpo.data.hindsight import StepHindsightReplayBuffer

    def filled():
        common = dict(batch_size=64, threshold=0.5, her_ratio=0.8, offsets=offsets, offset_scale=3.0,
                      generator=torch.Generator().manual_seed(1))
        if streamed:
            rb = StepHindsightReplayBuffer(storage=FilledRowsStorage(36), num_envs=3, steps=4, **common)
            for write in range(4):  # wraps once
                rb.extend(_stream_batch(write, 3, 4, {(0, 5), (1, 2), (2, 9)}))
        else:
            rb = HindsightReplayBuffer(storage=LazyTensorStorage(50), **common)
            for td in _episodes([7, 12, 9, 15, 11]):  # 54 steps into 50 rows: wraps
                rb.extend(td)
        return rb

    new, old = filled(), filled()
    for draw in range(3):
        torch.manual_seed(draw)
        a = new.sample()
        torch.manual_seed(draw)
        b = _reference_sample(old, 64)
        assert (a["next", "reward"] == 0).any()  # relabelled goals reached: the stored ones never are
        for key in b.keys(True, True):
            assert torch.equal(a.get(key), b.get(key)), (draw, key)


def test_rows_that_keep_their_goal_get_the_steps_to_an_episode_end_that_reaches_it():
    """Cal-QL's online return-to-go: the offset of a kept-goal row is the steps to its episode's last step where
    that step reaches the goal, else -1 (the plain buffer, whole episodes)."""
    episodes = _episodes([8, 9, 7])
    reached = episodes[1]  # its goal: the achieved goal of its last step, [19, 0]
    for key in ("subgoal", ("next", "subgoal")):
        reached.set(key, torch.tensor([19.0, 0.0]).expand(9, 2).clone())
    rb = HindsightReplayBuffer(storage=LazyTensorStorage(100), batch_size=2000, threshold=0.5, her_ratio=0.0,
                               offset_key="hindsight_offset")
    for ep in episodes:
        rb.extend(ep)
    b = rb.sample()
    episode, t = b["observation"][:, 2].long(), b["observation"][:, 3].long()
    expect = torch.where(episode == 1, 8 - t, torch.full_like(t, -1))
    assert torch.equal(b["hindsight_offset"], expect) and (episode == 1).any() and (episode != 1).any()


def test_streamed_rows_that_keep_their_goal_count_the_steps_to_their_own_env_s_episode_end():
    from torchrl_egrpo.data.hindsight import StepHindsightReplayBuffer

    num_envs, steps = 2, 4
    rb = StepHindsightReplayBuffer(storage=FilledRowsStorage(2 * num_envs * steps), batch_size=400, threshold=0.5,
                                   her_ratio=0.0, num_envs=num_envs, steps=steps, offset_key="hindsight_offset")
    data = _stream_batch(0, num_envs, steps, {(0, 2), (1, 3)})
    data["subgoal"] = torch.tensor([[0.0, 2.0], [5.0, 5.0]]).unsqueeze(1).expand(num_envs, steps, 2).clone()
    rb.extend(data)  # env 0's episode ends at step 2 on its goal (0, 2); env 1's at step 3, away from (5, 5)
    rb.extend(_stream_batch(1, num_envs, steps, set()))  # goal (-100, -100): unfinished episodes, never reached
    b = rb.sample()
    env, t = b["observation"].long().unbind(-1)
    expect = torch.where((env == 0) & (t <= 2), 2 - t, torch.full_like(t, -1))
    assert torch.equal(b["hindsight_offset"], expect) and ((env == 0) & (t <= 2)).any()
