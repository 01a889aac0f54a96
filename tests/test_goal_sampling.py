import pytest
import torch

from torchrl_egrpo.data.goal_sampling import GOAL_CURRENT, GOAL_RANDOM, GOAL_TRAJECTORY, GoalConditionedDataset


def _gcd(td, seed=0, **kw):
    return GoalConditionedDataset(td, generator=torch.Generator().manual_seed(seed), **kw)


def _episode_of(td_obs):
    return td_obs[:, 1].long()


def test_state_table_includes_final_states(synthetic):
    td = synthetic([3, 2])
    gcd = _gcd(td)
    assert gcd.num_states == 7 and gcd.num_rows == 5
    # state s holds observation [s, episode, step, 0]
    assert torch.equal(gcd.observations[:, 0], torch.arange(7.0))
    assert torch.equal(gcd.row_final_state, torch.tensor([3, 3, 3, 6, 6]))


def test_value_mixture_proportions(synthetic):
    gcd = _gcd(synthetic([200] * 20), value_mixture=(0.2, 0.5, 0.3))
    b = gcd.sample_value(50_000)
    frac = torch.bincount(b["goal_type"], minlength=3).float() / 50_000
    assert torch.allclose(frac, torch.tensor([0.2, 0.5, 0.3]), atol=0.01)
    gcd = _gcd(synthetic([200] * 20), value_mixture=(0.0, 0.0, 1.0))
    assert (gcd.sample_value(1000)["goal_type"] == GOAL_RANDOM).all()


def test_geometric_offset_mean(synthetic):
    gcd = _gcd(synthetic([50_000]), gamma=0.9)
    offsets = gcd.geometric_offsets(200_000).double()
    assert offsets.min() >= 1
    assert offsets.mean().item() == pytest.approx(1 / (1 - 0.9), rel=0.02)
    # P(offset = 1) = 1 - gamma
    assert (offsets == 1).double().mean().item() == pytest.approx(0.1, abs=0.005)
    # inside the value batch: trajectory goals far from episode ends have the same law
    b = _gcd(synthetic([50_000]), gamma=0.9, value_mixture=(0, 1, 0)).sample_value(50_000)
    gap = (b["goal_index"] - b["index"]).double()
    assert gap.mean().item() == pytest.approx(10.0, rel=0.05)


def test_value_goals_stay_in_their_episode_and_rewards_match(synthetic):
    td = synthetic([5, 9, 2, 30])
    gcd = _gcd(td, value_mixture=(0.2, 0.8, 0.0), success_threshold=0.5)
    b = gcd.sample_value(20_000)
    ep_s = b["observation"][:, 1]
    ep_g = gcd.observations[b["goal_index"], 1]
    assert torch.equal(ep_s, ep_g)
    assert (b["goal_index"] >= b["index"]).all()
    # s' is the next state of the same episode
    assert torch.equal(b["next", "observation"][:, 0], b["observation"][:, 0] + 1)
    assert torch.equal(b["next", "observation"][:, 1], ep_s)
    # success exactly when the goal is the current state (distinct states are >= 1 apart)
    success = b["goal_index"] == b["index"]
    assert torch.equal(b["next", "terminated"].squeeze(-1), success)
    assert torch.equal(b["next", "reward"].squeeze(-1), success.float() - 1)
    assert (success[b["goal_type"] == GOAL_CURRENT]).all()


def test_success_by_index_when_no_threshold(synthetic):
    td = synthetic([10, 10])
    td["achieved_goal"].zero_()  # every state at the same place: only index equality can tell
    td["next", "achieved_goal"].zero_()
    b = _gcd(td, success_threshold=None).sample_value(5000)
    assert torch.equal(b["next", "terminated"].squeeze(-1), b["goal_index"] == b["index"])
    b = _gcd(td, success_threshold=0.5).sample_value(5000)
    assert b["next", "terminated"].all()


def test_high_level_subgoal_indices_at_episode_edges(synthetic):
    lengths = [3, 40, 7, 100]
    td = synthetic(lengths)
    k = 5
    gcd = _gcd(td, subgoal_steps=k, high_level_mixture=(0.7, 0.3))
    b = gcd.sample_high_level(50_000)
    t, tg, sub = b["index"], b["goal_index"], b["subgoal_index"]
    final = gcd.row_final_state[torch.searchsorted(gcd.row_state, t)]
    traj = b["goal_type"] == GOAL_TRAJECTORY
    assert torch.equal(sub[traj], torch.minimum(t[traj] + k, tg[traj]))
    assert torch.equal(sub[~traj], torch.minimum(t[~traj] + k, final[~traj]))
    # trajectory goals are strictly in the future of the same episode, up to and including s_T
    assert ((tg[traj] > t[traj]) & (tg[traj] <= final[traj])).all()
    assert (tg[traj] == final[traj]).any()
    # the subgoal is the achieved goal (and full state) of that state
    assert torch.equal(b["subgoal"], gcd.achieved_goals[sub])
    assert torch.equal(b["subgoal_observation"], gcd.observations[sub])
    frac = traj.float().mean().item()
    assert frac == pytest.approx(0.7, abs=0.01)
    # short episode (length 3, k = 5): subgoals are clipped to its final state 3
    in_short = t < 3
    assert (sub[in_short] <= 3).all() and (sub[in_short & ~traj] == 3).all()


def test_trajectory_goals_are_uniform_over_the_future(synthetic):
    gcd = _gcd(synthetic([4]), high_level_mixture=(1.0, 0.0))
    b = gcd.sample_high_level(60_000)
    first = b["index"] == 0
    counts = torch.bincount(b["goal_index"][first], minlength=5)[1:].float()
    assert torch.allclose(counts / counts.sum(), torch.full((4,), 0.25), atol=0.02)


def test_same_generator_same_batches(synthetic):
    td = synthetic([20, 30])
    a = _gcd(td, seed=5).sample_value(256)
    b = _gcd(td, seed=5).sample_value(256)
    c = _gcd(td, seed=6).sample_value(256)
    assert (a == b).all()
    assert not torch.equal(a["goal_index"], c["goal_index"])


def test_composes_with_torchrl_storage_and_transform(synthetic):
    from torchrl.data import LazyTensorStorage, ReplayBuffer
    from torchrl.envs.transforms import RenameTransform

    td = synthetic([20, 30])
    rb = ReplayBuffer(storage=LazyTensorStorage(td.shape[0]))
    rb.extend(td)
    gcd = GoalConditionedDataset(
        rb, subgoal_steps=3, transform=RenameTransform(["goal"], ["desired_goal"], create_copy=True)
    )
    b = gcd.sample_value(32)
    assert "desired_goal" in b.keys() and torch.equal(b["desired_goal"], b["goal"])
    assert gcd.num_rows == 50


@pytest.mark.parametrize(
    "kwargs, match",
    [
        ({"value_mixture": (0.2, 0.5, 0.2)}, "sum to 1"),
        ({"value_mixture": (0.5, 0.5)}, "3 probabilities"),
        ({"value_mixture": (1.2, -0.2, 0.0)}, ">= 0"),
        ({"high_level_mixture": (0.7, 0.2)}, "sum to 1"),
        ({"subgoal_steps": 0}, "subgoal_steps"),
        ({"subgoal_steps": 2.5}, "subgoal_steps"),
        ({"gamma": 1.0}, "gamma"),
        ({"success_threshold": 0.0}, "success_threshold"),
    ],
)
def test_bad_config(synthetic, kwargs, match):
    with pytest.raises(ValueError, match=match):
        GoalConditionedDataset(synthetic([5]), **kwargs)


def test_rejects_non_tensordict_data():
    with pytest.raises(TypeError, match="TensorDict, TensorStorage or ReplayBuffer"):
        GoalConditionedDataset([[0.0, 1.0]])


def test_transition_batches_label_the_next_state_and_bound_the_datas_return(synthetic):
    td = synthetic([30, 20])
    td["action"] = torch.linspace(-1, 1, td.shape[0]).unsqueeze(-1).expand(-1, 2).clone()
    gamma = 0.9
    gcd = _gcd(td, gamma=gamma, value_mixture=(0.3, 0.4, 0.3))
    b = gcd.sample_transitions(4000, goal_key="subgoal", action_eps=1e-3)
    s, g, ns = b["observation"][:, 0], b["subgoal"][:, 0], b["next", "observation"][:, 0]
    assert torch.equal(ns, s + 1)  # the row's own next state
    assert torch.equal(b["next", "subgoal"], b["subgoal"])
    rows = (s - b["observation"][:, 1]).long()  # state index minus episode = row index
    assert torch.allclose(b["action"], td["action"][rows].clamp(-1 + 1e-3, 1 - 1e-3))
    kind = b["goal_type"]
    assert torch.equal(g[kind == GOAL_CURRENT], ns[kind == GOAL_CURRENT])  # current: the next state's goal
    reached = b["next", "terminated"].squeeze(-1)
    assert torch.equal(reached, g == ns) and torch.equal(b["next", "reward"].squeeze(-1), reached.float() - 1)
    # the bound: 0 on reaching, -(1 - gamma^(d - 1)) / (1 - gamma) for a goal d steps ahead in the episode,
    # -1 / (1 - gamma) for one the episode never reaches
    d = g - s
    final = torch.where(b["observation"][:, 1] == 0, 30.0, 51.0)  # state index of each episode's last state
    ahead = (d >= 1) & (g <= final)  # g > s lies in s's episode when g <= its last state
    expect = torch.where(ahead, -(1 - gamma ** (d - 1)) / (1 - gamma), torch.full_like(d, -1 / (1 - gamma)))
    assert torch.allclose(b["return_lower_bound"].squeeze(-1), expect)
    assert (kind == GOAL_TRAJECTORY).any() and (~ahead[kind == GOAL_RANDOM]).any()
    with pytest.raises(ValueError, match="with_actions=True"):
        _gcd(synthetic([5])).sample_transitions(4)
