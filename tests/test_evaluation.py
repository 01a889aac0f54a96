"""evaluate_success's progress metric: how far towards the goal an episode got, in the maze's distance."""

import numpy as np
import pytest
import torch
from tensordict import TensorDict

from torchrl_egrpo.envs.mazes import MazeLayout
from torchrl_egrpo.evaluation import euclidean, goal_progress


def _rollout(paths, goal, start=(0.0, 0.0)):
    """[num_envs, T] rollout of 2-d achieved goals: paths[i] = positions after each step, from ``start``."""
    paths = torch.as_tensor(np.asarray(paths, dtype=np.float32))
    n, t = paths.shape[:2]
    start = torch.as_tensor(start, dtype=torch.float32).expand(n, 1, 2)
    return TensorDict(
        {
            "achieved_goal": torch.cat([start, paths[:, :-1]], 1),
            "desired_goal": torch.as_tensor(goal, dtype=torch.float32).expand(n, t, 2),
            "next": {"achieved_goal": paths},
        },
        batch_size=[n, t],
    )


def test_progress_is_the_closest_approach_of_the_first_episode():
    goal = [4.0, 0.0]
    td = _rollout(
        [[[1, 0], [2, 0], [1, 0], [0, 0]], [[1, 0], [0, 0], [4, 0], [4, 0]], [[0, 3], [0, 1], [0, 0], [0, 0]]], goal
    )
    first = torch.tensor([[True] * 4, [True, True, False, False], [True] * 4])  # env 1's second episode: not counted
    reached = torch.tensor([False, False, False])
    p = goal_progress(td, first, reached)
    # env 0 came to 2 of 4 (then walked back), env 1 to 3 of 4 in its first episode, env 2 never closer than 4
    assert p.tolist() == pytest.approx([0.5, 0.25, 0.0])
    assert goal_progress(td, first, torch.tensor([False, True, False])).tolist() == pytest.approx([0.5, 1.0, 0.0])


def test_maze_progress_counts_the_way_round_a_wall():
    """In the U-maze the first step from start to goal moves away from it in a straight line."""
    layout = MazeLayout.from_name("umaze")
    start, goal = layout.cell_center((3, 1)), layout.cell_center((1, 1))
    td = _rollout([[layout.cell_center((3, 2))]], goal, start)  # one step to the next cell of the path
    first, reached = torch.ones(1, 1, dtype=torch.bool), torch.zeros(1, dtype=torch.bool)
    assert goal_progress(td, first, reached, euclidean).item() == 0.0  # farther in a straight line
    assert goal_progress(td, first, reached, layout.geodesic_distance).item() == pytest.approx(1 / 6)  # 1 of 6 cells


def test_progress_in_a_recipe_evaluation():
    """evaluate_success on a real maze env logs progress next to success."""
    from torchrl_egrpo.envs.goal_env import make_goal_env
    from torchrl_egrpo.evaluation import evaluate_success

    env = make_goal_env("pointmaze_umaze")
    layout = MazeLayout.from_name("umaze")
    m, rollout = evaluate_success(env, None, 30, distance=layout.geodesic_distance)  # random actions
    assert 0.0 <= m["progress"] <= 1.0 and rollout.shape[-1] == 30
    assert np.isnan(evaluate_success(env, None, 5, distance=None)[0]["progress"])
    env.close()


def test_evaluation_builds_no_graph():
    """The rollout runs under no_grad: a policy with parameters leaves no autograd history behind."""
    import torch
    from tensordict.nn import TensorDictModule

    from torchrl_egrpo.envs.goal_env import make_goal_env
    from torchrl_egrpo.evaluation import evaluate_success

    env = make_goal_env("pointmaze_umaze")
    net = torch.nn.Sequential(torch.nn.Linear(4, 2), torch.nn.Tanh())
    policy = TensorDictModule(net, in_keys=["observation"], out_keys=["action"])
    _, rollout = evaluate_success(env, policy, 5, distance=None)
    assert not rollout["action"].requires_grad and rollout["action"].grad_fn is None
    env.close()


def test_the_evaluation_stops_once_every_first_episode_ended_with_torchrls_first_episodes():
    """Three copies whose first episodes end at step 12 (their limit): the rollout stops there, not at
    max_steps, and holds the same steps as TorchRL's full-length rollout from the same seeds."""
    from torchrl_egrpo.envs.goal_env import make_goal_env
    from torchrl_egrpo.evaluation import evaluate_success

    env = make_goal_env("pointmaze_umaze", num_envs=3, seed=0, max_episode_steps=12)
    env.set_seed(0)
    torch.manual_seed(0)
    metrics, rollout = evaluate_success(env, None, 40)
    assert rollout.shape == (3, 12) and metrics["episode_steps"] == 12.0
    env.set_seed(0)
    torch.manual_seed(0)
    full = env.rollout(40, None, break_when_any_done=False)
    assert full.shape == (3, 40)
    for key in (("next", "achieved_goal"), "action", ("next", "done"), ("next", "success")):
        assert torch.equal(rollout.get(key), full.get(key)[:, :12]), key
    env.close()


def test_step_means_average_what_the_policy_wrote_over_the_first_episodes():
    """A policy that flags its first 3 of 6 steps: the flag's mean is 0.5; a key the rollout lacks is left out."""
    from tensordict import TensorDictBase

    from torchrl_egrpo.envs.goal_env import make_goal_env
    from torchrl_egrpo.evaluation import evaluate_success

    env = make_goal_env("pointmaze_umaze", num_envs=2, seed=0, max_episode_steps=6)
    calls = []

    def policy(td: TensorDictBase) -> TensorDictBase:
        td = env.rand_action(td)
        td.set("flag", torch.full((2, 1), float(len(calls) < 3)))
        calls.append(1)
        return td

    metrics, rollout = evaluate_success(env, policy, 20, distance=None, step_means=("flag", "absent"))
    assert rollout.shape == (2, 6) and metrics["flag"] == pytest.approx(0.5) and "absent" not in metrics
    env.close()
