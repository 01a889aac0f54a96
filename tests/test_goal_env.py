"""The goal-conditioned env factory and both online transforms."""

import pytest
import torch
from tensordict import TensorDict
from tensordict.nn import TensorDictModule
from torchrl.envs import Compose, TransformedEnv
from torchrl.envs.utils import check_env_specs

from torchrl_egrpo.envs import (
    ExplorationRewardTransform,
    MazeLayout,
    MazeTask,
    SubgoalTransform,
    achieved_goal_dims,
    make_goal_env,
)


def test_env_layout_and_tasks():
    env = make_goal_env("pointmaze_medium", seed=0)
    td = env.reset()
    assert td["observation"].dtype == torch.float32 and td["observation"].shape == (4,)
    assert td["success"].shape == (1,) and td["success"].dtype == torch.bool
    # OGBench's five medium tasks, one per episode in turn (start jittered in its cell by gym's reset noise)
    lay = MazeLayout.from_name("medium")
    seen = set()
    for _ in range(5):
        cells = [tuple(lay.rowcol_of(td[k].numpy()).tolist()) for k in ("achieved_goal", "desired_goal")]
        seen.add(tuple(cells))
        td = env.reset()
    assert seen == {(t.start, t.goal) for t in lay.eval_tasks}
    check_env_specs(env)


def test_batched_env_spreads_tasks_and_passes_specs():
    tasks = [MazeTask((3, 1), (1, 1)), MazeTask((1, 1), (3, 1))]
    env = make_goal_env("pointmaze_umaze", num_envs=2, seed=1, tasks=tasks, max_episode_steps=20)
    check_env_specs(env)
    td = env.reset()
    assert td.batch_size == (2,)
    # the copies start on different tasks: one at (3, 1) (y = -1), one at (1, 1) (y = +1)
    assert sorted(td["achieved_goal"][:, 1].sign().tolist()) == [-1.0, 1.0]
    rollout = env.rollout(25, break_when_any_done=False)
    assert rollout["next", "truncated"][:, 19].all()  # the step limit applies


def test_a_reseeded_env_runs_the_same_tasks_however_many_episodes_it_ran():
    """An evaluation env is seeded again before each evaluation: its copies must start the same tasks,
    not the next ones in their cycle (which advanced by every episode the last evaluation ran)."""
    env = make_goal_env("pointmaze_medium", num_envs=3, seed=0)
    env.set_seed(0)
    first = env.reset()["desired_goal"].clone()
    assert len({tuple(g) for g in first.round(decimals=3).tolist()}) == 3  # three tasks
    for _ in range(4):  # more episodes, a different number than a cycle's length
        env.reset()
    env.set_seed(0)
    torch.testing.assert_close(env.reset()["desired_goal"], first)
    env.close()


def test_unknown_benchmark_is_a_clear_error():
    with pytest.raises(ValueError, match="unknown benchmark 'pointmaze_spiral'"):
        make_goal_env("pointmaze_spiral")
    with pytest.raises(ValueError, match="unknown benchmark 'pointmaze_spiral'"):
        achieved_goal_dims("pointmaze_spiral")


def test_achieved_goal_dims_pick_the_achieved_goal_out_of_the_observation():
    env = make_goal_env("pointmaze_medium", seed=0)
    rollout = env.rollout(20)
    dims = list(achieved_goal_dims("pointmaze_medium"))
    for td in (rollout, rollout["next"]):
        assert torch.equal(td["observation"][..., dims], td["achieved_goal"])


class CountingPolicy(torch.nn.Module):
    """subgoal = achieved goal + 100 * (number of queries so far): shows when each query happened."""

    def __init__(self):
        super().__init__()
        self.calls = 0

    def forward(self, observation, goal):
        self.calls += 1
        return observation[..., :2] + 100.0 * self.calls


def _subgoal_env(interval, num_envs=2, steps=50):
    policy = TensorDictModule(CountingPolicy(), in_keys=["observation", "goal"], out_keys=["subgoal"])
    env = make_goal_env("pointmaze_umaze", num_envs=num_envs, seed=0, max_episode_steps=steps)
    return TransformedEnv(env, SubgoalTransform(policy, subgoal_interval=interval)), policy.module


@pytest.mark.parametrize("interval", [1, 3])
def test_subgoal_refreshed_every_interval_and_at_reset(interval):
    env, counter = _subgoal_env(interval, steps=7)
    check_env_specs(env)
    rollout = env.rollout(16, break_when_any_done=False)
    sub = rollout["subgoal"]  # [2, 16, 2], the subgoal in force at each step
    age = rollout["subgoal_age"].squeeze(-1)
    changed = (sub[:, 1:] != sub[:, :-1]).any(-1)
    # episodes of 7 steps: resets before steps 7 and 14 (rollout index), the age restarts there
    for t in range(1, 16):
        reset = t % 7 == 0
        due = (age[:, t - 1] + 1) % interval == 0
        assert (changed[:, t - 1] == (due | reset)).all(), t
        if reset:
            assert (age[:, t] == 0).all()
    assert (age < interval).all()


def test_partial_reset_refreshes_only_the_reset_env():
    env, counter = _subgoal_env(interval=1000, steps=1000)
    td = env.reset()
    before = td["subgoal"].clone()
    td["_reset"] = torch.tensor([[True], [False]])
    out = env.reset(td)
    assert (out["subgoal"][1] == before[1]).all()
    assert (out["subgoal"][0] != before[0]).all()


def _distance_value(td):
    # a hand-built V: minus the distance from the position to the goal
    return -(td["observation"][..., :2] - td["goal"]).norm(dim=-1)


def test_exploration_reward_on_a_hand_built_value():
    transform = ExplorationRewardTransform(_distance_value, eta=0.5)
    obs = torch.tensor([[0.0, 0.0, 0, 0], [1.0, 0.0, 0, 0]])
    nxt = torch.tensor([[1.0, 0.0, 0, 0], [3.0, 0.0, 0, 0]])
    sub = torch.tensor([[2.0, 0.0], [2.0, 0.0]])
    r = transform.guide_reward(obs, nxt, sub)
    # V(s) = -2, V(s') = -1 -> tanh(0.5); V(s) = -1, V(s') = -1 -> 0
    assert torch.allclose(r, torch.tensor([[torch.tanh(torch.tensor(0.5))], [0.0]]), atol=1e-6)
    # inside an env: the subgoal in force (root), not next's refreshed one
    td = TensorDict({"observation": obs, "subgoal": sub}, [2])
    nt = TensorDict({"observation": nxt, "subgoal": sub + 10}, [2])
    assert torch.allclose(transform._step(td, nt)["guide_reward"], r)


def test_both_transforms_pass_specs_on_a_batched_env():
    policy = TensorDictModule(CountingPolicy(), in_keys=["observation", "goal"], out_keys=["subgoal"])
    env = TransformedEnv(
        make_goal_env("pointmaze_umaze", num_envs=3, seed=0, max_episode_steps=10),
        Compose(SubgoalTransform(policy, subgoal_interval=2), ExplorationRewardTransform(_distance_value)),
    )
    check_env_specs(env)
    rollout = env.rollout(12, break_when_any_done=False)
    r = rollout["next", "guide_reward"]
    assert r.shape == (3, 12, 1) and (r.abs() <= 1).all()
    # r_g matches the formula on the stored transition
    ref = torch.tanh(
        0.5
        * (
            _distance_value({"observation": rollout["next", "observation"], "goal": rollout["subgoal"]})
            - _distance_value({"observation": rollout["observation"], "goal": rollout["subgoal"]})
        )
    )
    assert torch.allclose(r.squeeze(-1), ref, atol=1e-5)


def test_bad_transform_arguments():
    policy = TensorDictModule(CountingPolicy(), in_keys=["observation", "goal"], out_keys=["subgoal"])
    with pytest.raises(ValueError, match="subgoal_interval must be >= 1"):
        SubgoalTransform(policy, subgoal_interval=0)
    with pytest.raises(ValueError, match="eta must be > 0"):
        ExplorationRewardTransform(_distance_value, eta=0)
