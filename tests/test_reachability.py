"""Subgoals that are reachable, not only closer; subgoals inside the data's support; the quality warnings."""

import pickle
from pathlib import Path

import numpy as np
import pytest
import torch
from tensordict import TensorDict

from torchrl_egrpo.data.goal_sampling import GoalConditionedDataset
from torchrl_egrpo.envs.mazes import MAZE_MAPS, MazeLayout
from torchrl_egrpo.evaluation.diagnostics import (
    antmaze_observation,
    data_reach,
    format_by_distance,
    pointmaze_observation,
    quality_shortfalls,
    random_free_positions,
    subgoal_quality,
    task_chains,
)
from torchrl_egrpo.learners.offline import OfflineStage, PolicyConfig, ValueConfig
from torchrl_egrpo.modules.diffusion import DiffusionSubgoalPolicy, NearestPoint, ReachableFrom


def _transitions(episodes: list[np.ndarray], observation_fn=pointmaze_observation) -> TensorDict:
    """Flat transitions of position trajectories (each ``[T + 1, 2]``), at rest at every position."""
    obs, nobs, ag, nag, ep = [], [], [], [], []
    for e, xy in enumerate(episodes):
        xy = torch.as_tensor(xy, dtype=torch.float32)
        ag.append(xy[:-1])
        nag.append(xy[1:])
        obs.append(observation_fn(xy[:-1]))
        nobs.append(observation_fn(xy[1:]))
        ep.append(torch.full((len(xy) - 1,), e))
    n = sum(len(x) for x in ag)
    done = torch.zeros(n, 1, dtype=torch.bool)
    return TensorDict(
        {
            "observation": torch.cat(obs),
            "achieved_goal": torch.cat(ag),
            "episode": torch.cat(ep),
            "next": {
                "observation": torch.cat(nobs),
                "achieved_goal": torch.cat(nag),
                "terminated": done,
                "truncated": done,
                "done": done,
            },
        },
        batch_size=[n],
    )


class NextCell:
    """The oracle: the centre of the next cell on the shortest path (or the goal itself in its cell)."""

    def __init__(self, layout):
        self.layout = layout

    def sample(self, obs, goal, ag=None, *, num_samples=None, generator=None):
        layout = self.layout
        c_s, c_g = layout.cell_ids(obs[:, :2].numpy()), layout.cell_ids(goal.numpy())
        nxt = layout.centers[layout.next_hop[c_s, c_g]]
        return torch.as_tensor(np.where((c_s == c_g)[:, None], goal.numpy(), nxt)).float().unsqueeze(-2)


class JumpToGoal(NextCell):
    """Proposes the goal itself: always closer, reachable only when the goal is near."""

    def sample(self, obs, goal, ag=None, **kw):
        return goal.unsqueeze(-2)


def test_data_reach_is_the_distance_the_data_covers_in_k_steps():
    layout = MazeLayout([[1] * 12, [1] + [0] * 10 + [1], [1] * 12], name="corridor")
    x = np.linspace(-4.8, 4.8, 97)  # 0.1 per step along the corridor's row
    back_and_forth = [np.stack([x, np.zeros_like(x)], -1), np.stack([x[::-1], np.zeros_like(x)], -1)]
    data = GoalConditionedDataset(_transitions(back_and_forth), subgoal_steps=5)
    reach = data_reach(data.achieved_goals, data.row_state, data.row_final_state, layout, 5)
    assert reach == pytest.approx(0.5, abs=1e-4)
    assert data_reach(data.achieved_goals, data.row_state, data.row_final_state, layout, 20) == pytest.approx(2.0, 1e-3)
    with pytest.raises(ValueError, match="longer than k = 200"):
        data_reach(data.achieved_goals, data.row_state, data.row_final_state, layout, 200)
    with pytest.raises(ValueError, match="quantile"):
        data_reach(data.achieved_goals, data.row_state, data.row_final_state, layout, 5, quantile=0.0)


def test_reachability_on_an_oracle_and_on_a_policy_that_jumps_across_walls():
    layout = MazeLayout.from_name("medium")
    reach = 2.0 * layout.scaling  # the next cell's centre is at most ~1.5 cells away
    q = subgoal_quality(NextCell(layout), layout, n_pairs=600, reach=reach)
    assert q["subgoal_reach"] == reach and q["subgoal_reachable"] == 1.0
    assert all(b["reachable"] == 1.0 and b["reachable_closer"] > 0.85 for b in q["subgoal_closer_by_distance"])

    # the goal as subgoal: closer in every bin (it is the goal), reachable only where the goal is within reach
    q = subgoal_quality(JumpToGoal(layout), layout, n_pairs=600, reach=reach)
    bins = q["subgoal_closer_by_distance"]
    assert q["subgoal_closer"] > 0.99 and all(b["closer"] > 0.99 for b in bins)
    assert bins[0]["to"] <= reach and bins[0]["reachable"] == 1.0
    far = [b for b in bins if b["from"] >= reach]
    assert far and all(b["reachable"] == 0.0 and b["reachable_closer"] == 0.0 for b in far)
    assert q["subgoal_reachable"] < 0.2
    assert format_by_distance(bins, "reachable").startswith(f"0-{bins[0]['to']:g}: 100%")


class Stay(NextCell):
    """Proposes s itself: a chain that never moves."""

    def sample(self, obs, goal, ag=None, **kw):
        return obs[:, :2].unsqueeze(-2)


def test_task_chains_on_an_oracle_a_wall_jumper_and_a_policy_that_stalls():
    layout = MazeLayout.from_name("large")
    tasks = layout.eval_tasks
    oracle = task_chains(NextCell(layout), layout, draws=2)
    assert oracle["chain_valid"] == 1.0 and oracle["chain_solved"] == 1.0
    assert [t["shortcut"] for t in oracle["chain_by_task"]] == [0.0] * len(tasks)
    # one jump per cell on the shortest path, and the path drawn from each start to its goal
    cells = [layout.cell_distance[layout.cell_ids(layout.cell_center(t.start)[None]),
                                  layout.cell_ids(layout.cell_center(t.goal)[None])][0] for t in tasks]
    assert oracle["chain_hops"] == pytest.approx(np.mean(cells))
    for path, t in zip(oracle["paths"], tasks):
        assert np.allclose(path[0], layout.cell_center(t.start)) and np.allclose(path[-1], layout.cell_center(t.goal))

    # the goal itself: every chain arrives in one jump, through the walls wherever the straight line is short
    jump = task_chains(JumpToGoal(layout), layout, draws=2)
    assert jump["chain_solved"] == 1.0 and jump["chain_hops"] == 1.0
    for t, row in zip(tasks, jump["chain_by_task"]):
        s, g = layout.cell_center(t.start), layout.cell_center(t.goal)
        crosses = layout.geodesic_distance(s, g) > 2 * np.linalg.norm(s - g) + layout.scaling
        assert row["shortcut"] == float(crosses) and row["valid"] == float(not crosses)
    assert 0 < jump["chain_valid"] < 1  # large's tasks have both

    stay = task_chains(Stay(layout), layout, draws=2, max_hops=5)
    assert stay["chain_solved"] == 0.0 and stay["chain_valid"] == 0.0 and stay["chain_hops"] is None
    assert all(t["shortcut"] == 0.0 for t in stay["chain_by_task"])
    assert all(len(p) == 6 for p in stay["paths"])  # the start and five jumps that went nowhere


def test_a_subgoal_across_a_wall_is_closer_but_not_reachable():
    layout = MazeLayout.from_name("umaze")  # (1, 1..3) over a wall (2, 1..2) over (3, 1..3), joined at (2, 3)
    start, goal, across = layout.cell_center((3, 1)), layout.cell_center((1, 1)), layout.cell_center((1, 2))

    class AcrossTheWall(NextCell):
        def sample(self, obs, g, ag=None, **kw):
            return torch.as_tensor(across).float().expand(obs.shape[0], 1, 2)

    # every pair from the bottom-left to the top-left end: the straight line crosses the wall
    s = torch.as_tensor(start).float().expand(50, 2)
    sub = AcrossTheWall(layout).sample(pointmaze_observation(s), s)[:, 0].numpy()
    d_sub = layout.geodesic_distance(sub, goal)
    assert (d_sub < layout.geodesic_distance(start, goal)).all()  # closer to the goal ...
    assert (layout.geodesic_distance(start, sub) > 4 * layout.scaling).all()  # ... but 5 cells of corridor away
    assert np.linalg.norm(sub - start, axis=-1).max() < 2.5  # though 2.2 cells in a straight line
    # over random pairs the same fixed subgoal is closer far more often than it is reachable
    q = subgoal_quality(AcrossTheWall(layout), layout, n_pairs=300, reach=2.0)
    assert q["subgoal_reachable_closer"] < q["subgoal_closer"] - 0.2


def _stage_on(layout: MazeLayout, observation_fn, support="data", seed=0) -> OfflineStage:
    rng = np.random.default_rng(seed)
    walks = [random_free_positions(layout, 41, rng) for _ in range(6)]  # jumps, not walks: only the box matters
    return OfflineStage.build(
        _transitions(walks, observation_fn),
        ValueConfig(hidden=16, depth=2),
        PolicyConfig(hidden=16, depth=2, subgoal_steps=5, obs_dims=[0, 1]),
        batch_size=32,
        success_threshold=0.5,
        seed=seed,
        num_samples=4,
        support=support,
    )


def _wild(stage: OfflineStage) -> None:
    """Make the denoiser's output huge: unclamped, its subgoals leave the map."""
    with torch.no_grad():
        last = [m for m in stage.policy.denoiser.modules() if isinstance(m, torch.nn.Linear)][-1]
        last.weight.mul_(300.0)
        last.bias.fill_(-50.0)


def _off_map(layout: MazeLayout, xy: np.ndarray) -> np.ndarray:
    rc = layout.rowcol_of(xy)
    return (rc[..., 0] < 0) | (rc[..., 0] >= layout.n_rows) | (rc[..., 1] < 0) | (rc[..., 1] >= layout.n_cols)


@torch.no_grad()
@pytest.mark.parametrize("maze", sorted(MAZE_MAPS))
@pytest.mark.parametrize("family", ["pointmaze", "antmaze"])
def test_no_subgoal_lies_outside_the_map_on_any_built_in_maze(maze, family):
    scaling, observation_fn = (1.0, pointmaze_observation) if family == "pointmaze" else (4.0, antmaze_observation)
    layout = MazeLayout.from_name(maze, scaling=scaling)
    rng = np.random.default_rng(1)
    s = torch.as_tensor(random_free_positions(layout, 300, rng)).float()
    g = torch.as_tensor(random_free_positions(layout, 300, rng)).float()
    g[:50] = 1e3  # goals far off the map too
    for mode in ("abs", "diff"):
        stage = _stage_on(layout, observation_fn)
        unclamped = _stage_on(layout, observation_fn, support=None)
        for st in (stage, unclamped):
            st.policy.mode = mode  # the same networks read either way; the clamp is after the offset
            _wild(st)
        sub = stage.policy.subgoal(observation_fn(s), g, s).numpy()
        assert not _off_map(layout, sub[50:]).any()
        low, high = stage.policy.support
        ag = stage.data.achieved_goals
        assert torch.equal(low, ag.amin(0)) and torch.equal(high, ag.amax(0))
        # inside the data's box, widened to hold each query's goal (the 50 goals off the map may be proposed)
        query = g.numpy()
        assert (sub >= np.minimum(low.numpy(), query)).all() and (sub <= np.maximum(high.numpy(), query)).all()
        assert _off_map(layout, unclamped.policy.subgoal(observation_fn(s), g, s).numpy()).any()  # the test can fail


def test_the_support_is_rebuilt_with_the_policy_not_saved(tmp_path):
    layout = MazeLayout.from_name("umaze")
    stage = _stage_on(layout, pointmaze_observation)
    assert not any("support" in k for k in stage.policy.state_dict())  # checkpoints from before it load as they are
    stage.save(tmp_path)
    again = _stage_on(layout, pointmaze_observation)
    again.load(tmp_path)
    assert torch.equal(again.policy.support[0], stage.policy.support[0])
    assert torch.equal(stage.policy.with_generator(torch.Generator()).support[1], stage.policy.support[1])
    with pytest.raises(ValueError, match="'data', 'points', 'reachable' or null"):
        _stage_on(layout, pointmaze_observation, support="box")


def test_nearest_point_on_hand_computed_queries():
    near = NearestPoint(torch.tensor([[0.0, 0.0], [2.0, 0.0], [0.0, 3.0]]))
    x = torch.tensor([[0.9, 0.2], [1.1, -0.5], [0.4, 2.0], [10.0, 10.0]])
    assert torch.equal(near(x), torch.tensor([[0.0, 0.0], [2.0, 0.0], [0.0, 3.0], [0.0, 3.0]]))
    # a per-query candidate is taken where it is nearer than every point: (1.2, 0.2) is 0.71 from (1.1, -0.5),
    # (2, 0) is 1.03 from it
    keep = torch.tensor([[5.0, 5.0], [1.2, 0.2], [5.0, 5.0], [9.0, 9.5]])
    assert torch.equal(near(x, keep=keep), torch.tensor([[0.0, 0.0], [1.2, 0.2], [0.0, 3.0], [9.0, 9.5]]))
    assert near(x.reshape(2, 2, 2)).shape == (2, 2, 2)  # any batch shape
    with pytest.raises(ValueError, match="queries of size 3"):
        near(torch.zeros(4, 3))
    with pytest.raises(ValueError, match="non-empty finite"):
        NearestPoint(torch.tensor([[0.0, float("nan")]]))


def test_reachable_from_keeps_to_the_states_the_data_reaches_from_the_origin():
    # two episodes: along y = 0 (states 0-2) and along x = 0 (states 3-5)
    points = torch.tensor([[0.0, 0.0], [1.0, 0.0], [2.0, 0.0], [0.0, 1.0], [0.0, 2.0], [0.0, 3.0]])
    final = torch.tensor([2, 2, 2, 5, 5, 5])
    x, origin = torch.tensor([[2.0, 0.1]]), torch.tensor([[0.0, 0.9]])  # the origin's nearest data state is 3
    assert torch.equal(NearestPoint(points)(x), torch.tensor([[2.0, 0.0]]))  # any state: the other episode's
    one = ReachableFrom(points, final, horizon=1, neighbours=1)  # candidates: states 3 and 4
    assert torch.equal(one(x, origin=origin), torch.tensor([[0.0, 1.0]]))
    assert torch.equal(one(torch.tensor([[0.0, 5.0]]), origin=origin), torch.tensor([[0.0, 2.0]]))  # 1 step ahead
    far = ReachableFrom(points, final, horizon=10, neighbours=1)  # clipped at the episode's end, never past it
    assert torch.equal(far(torch.tensor([[0.0, 5.0]]), origin=origin), torch.tensor([[0.0, 3.0]]))
    both = ReachableFrom(points, final, horizon=1, neighbours=2)  # states 3 and 0 start paths: 0, 1, 3, 4
    assert torch.equal(both(x, origin=torch.tensor([[0.0, 0.5]])), torch.tensor([[1.0, 0.0]]))
    keep = torch.tensor([[1.9, 0.1]])  # the query's goal, nearer than every candidate
    assert torch.equal(one(x, keep=keep, origin=origin), keep)
    with pytest.raises(ValueError, match="needs the query's own state"):
        one(x)
    with pytest.raises(ValueError, match="episode's last index"):
        ReachableFrom(points, torch.tensor([2, 2, 1, 5, 5, 5]), horizon=1)


@torch.no_grad()
@pytest.mark.parametrize("maze", sorted(MAZE_MAPS))
def test_points_support_puts_every_subgoal_on_a_data_state_or_its_goal_never_in_a_wall(maze):
    layout = MazeLayout.from_name(maze)
    rng = np.random.default_rng(2)
    s = torch.as_tensor(random_free_positions(layout, 300, rng)).float()
    g = torch.as_tensor(random_free_positions(layout, 300, rng)).float()
    for mode in ("abs", "diff"):
        stages = {}
        for support in ("points", "data"):
            stages[support] = _stage_on(layout, pointmaze_observation, support=support)
            stages[support].policy.mode = mode  # untrained: subgoals scattered over the box, walls included
        stages["reachable"] = _stage_on(layout, pointmaze_observation, support="reachable")
        stages["reachable"].policy.mode = mode
        for support in ("points", "reachable"):
            sub = stages[support].policy.subgoal(pointmaze_observation(s), g, s)
            ag = stages[support].data.achieved_goals
            on_data = ((sub[:, None] - ag[None]).abs().sum(-1).amin(-1) == 0) | (sub == g).all(-1)
            assert on_data.all()
            assert layout.is_free(sub.numpy()).all()  # the data's states are all in free space here
            if support == "reachable":  # and each is g or a state <= k steps on from one of s's neighbours
                reach = stages[support].policy.support_points
                near = reach.tree.query(s.numpy(), reach.neighbours)[1]
                for i in np.flatnonzero(~(sub == g).all(-1).numpy()):
                    ahead = {min(n + t, reach.final[n]) for n in near[i] for t in range(reach.horizon + 1)}
                    assert any(np.array_equal(reach.points[j], sub[i].numpy()) for j in ahead)
        boxed = stages["data"].policy.subgoal(pointmaze_observation(s), g, s).numpy()
        assert not layout.is_free(boxed).all()  # the box alone lets some into walls: the test can fail


def test_points_support_is_shared_by_copies_and_not_saved():
    stage = _stage_on(MazeLayout.from_name("umaze"), pointmaze_observation, support="points")
    assert isinstance(stage.policy.support_points, NearestPoint)
    assert stage.policy.with_generator(torch.Generator()).support_points is stage.policy.support_points
    assert not any("support" in k for k in stage.policy.state_dict())
    assert np.array_equal(stage.policy.support_points.points, stage.data.achieved_goals.numpy())
    x = torch.randn(7, 2)  # an evaluation worker gets a pickled copy: the tree travels with it
    assert torch.equal(pickle.loads(pickle.dumps(stage.policy.support_points))(x), stage.policy.support_points(x))
    reach = _stage_on(MazeLayout.from_name("umaze"), pointmaze_observation, support="reachable").policy
    origin = torch.randn(7, 2)  # ... and the episode ends too
    copy = pickle.loads(pickle.dumps(reach.support_points))
    assert torch.equal(copy(x, origin=origin), reach.support_points(x, origin=origin))
    with pytest.raises(ValueError, match="reads the query's own state"):
        DiffusionSubgoalPolicy(reach.denoiser, reach.schedule, reach.target_normalizer,
                               support_points=reach.support_points, in_keys=["observation", "goal"])
    assert isinstance(reach.support_points, ReachableFrom) and reach.in_keys[2] == "achieved_goal"  # in abs mode too
    assert reach.with_generator(torch.Generator()).in_keys == reach.in_keys
    td = TensorDict(
        {"observation": torch.zeros(3, 4), "goal": torch.ones(3, 2), "achieved_goal": torch.zeros(3, 2)}, [3]
    )
    assert reach(td)["subgoal"].shape == (3, 2)


def test_quality_shortfalls_name_the_knob_and_are_empty_when_targets_are_met():
    bins = [
        {"from": 0.0, "to": 2.0, "n": 100, "closer": 0.99, "reachable": 0.98},
        {"from": 2.0, "to": 4.0, "n": 100, "closer": 0.95, "reachable": 0.93},
        {"from": 4.0, "to": None, "n": 100, "closer": 0.70, "reachable": 0.50},
    ]
    good = {"value_spearman": 0.95, "subgoal_closer": 0.95, "subgoal_free": 0.99, "subgoal_reachable": 0.95}
    met = [dict(b, closer=0.95, reachable=0.95) for b in bins]
    assert quality_shortfalls({**good, "subgoal_closer_by_distance": met}) == []
    lines = quality_shortfalls({**good, "subgoal_closer_by_distance": bins})
    assert len(lines) == 2
    assert lines[0].startswith("subgoals closer") and "4+: 70%" in lines[0] and "value.gamma" in lines[0]
    assert "policy.advantage=steps" in lines[0]
    assert lines[1].startswith("subgoals reachable") and "4+: 50%" in lines[1]
    bad = {"value_spearman": 0.7, "subgoal_closer": 0.6, "subgoal_free": 0.8, "subgoal_closer_by_distance": []}
    lines = quality_shortfalls(bad)
    assert [line.split(" ")[0] for line in lines] == ["value", "subgoals", "subgoals"]
    assert "pretrain.updates" in lines[0] and "overall" in lines[1] and "policy.mode=diff" in lines[2]
    near_too = [dict(bins[0], closer=0.5), *bins[1:]]  # the nearest bin misses too: the budget, not gamma
    line = quality_shortfalls({**good, "subgoal_closer_by_distance": near_too})[0]
    assert "value.gamma" not in line and "pretrain.updates" in line
    assert quality_shortfalls({"value_spearman": 0.85}, targets={"value_spearman": 0.8}) == []
    # within its sampling noise of the target: a bin of 100 pairs at 89% (the demo's 0-2 m) is not a miss;
    # 400 pairs at 85% are
    noisy = [dict(bins[0], closer=0.89), dict(bins[1], n=400), dict(bins[2], closer=0.95, reachable=0.95)]
    assert quality_shortfalls({**good, "subgoal_closer_by_distance": noisy}) == []
    clear = [dict(noisy[0], n=400, closer=0.85), *noisy[1:]]
    assert "0-2: 85%" in quality_shortfalls({**good, "subgoal_closer_by_distance": clear})[0]
    few = [dict(b, n=10) for b in bins]  # too few pairs in every bin to judge one: the overall shares only
    assert quality_shortfalls({**good, "subgoal_closer_by_distance": few}) == []
    # a knob the run has turned already is not named again; gamma is named with its value
    turned = {"policy.mode": "diff", "policy.advantage": "steps", "value.gamma": 0.999}
    lines = quality_shortfalls({**bad, "subgoal_closer_by_distance": bins}, settings=turned)
    assert "policy.mode=diff" not in lines[-1] and "pretrain.updates" in lines[-1]
    assert "value.gamma (now 0.999)" in lines[1] and "policy.advantage=steps" not in lines[1]
    assert "policy.mode=diff" in quality_shortfalls(bad, settings={"policy.mode": "abs"})[-1]
    # pi_h's learning rate: named with its value below 1e-3, in every subgoal line; not once it is 1e-3
    lines = quality_shortfalls({**bad, "subgoal_closer_by_distance": bins}, settings={"policy.lr": 3e-4})
    assert all("policy.lr=1e-3 (pi_h under-trained; now 0.0003)" in line for line in lines[1:])
    lines = quality_shortfalls({**bad, "subgoal_closer_by_distance": bins}, settings={"policy.lr": 1e-3})
    assert not any("policy.lr" in line for line in lines)
    # the support first, in every subgoal line, until it is reachable (points: for the closer and free shares)
    lines = quality_shortfalls({**bad, "subgoal_closer_by_distance": bins})
    assert all("set subgoal.support=reachable" in line for line in lines[1:]) and "support" not in lines[0]
    assert lines[-1].startswith("subgoals in free space 80.0% < 95%: set subgoal.support=reachable")
    with_reach = {**bad, "subgoal_reachable": 0.5, "subgoal_closer_by_distance": bins}
    lines = quality_shortfalls(with_reach, settings={"subgoal.support": "points"})
    assert [line.split(" ")[1] for line in lines] == ["Spearman", "closer", "reachable", "in"]
    assert [("support" in line) for line in lines] == [False, False, True, False]  # the reachable line only
    assert not any(
        "support" in line for line in quality_shortfalls(with_reach, settings={"subgoal.support": "reachable"})
    )
    # the chains from the evaluation starts: the tasks below target, and why; the support until it is reachable
    chains = {"chain_valid": 0.6, "chain_by_task": [
        {"task": 0, "solved": 1.0, "shortcut": 0.0, "valid": 1.0},
        {"task": 1, "solved": 1.0, "shortcut": 1.0, "valid": 0.0},
        {"task": 2, "solved": 0.2, "shortcut": 0.0, "valid": 0.2}]}
    (line,) = quality_shortfalls({**good, **chains})
    assert line.startswith("subgoal chains from the evaluation starts valid 60% < 90% (task 1 0%, crosses a wall; "
                           "task 2 20%, stalls or wanders): set subgoal.support=reachable")
    assert "task 0" not in line and "pretrain.updates" in line
    (line,) = quality_shortfalls({**good, **chains}, settings={"subgoal.support": "reachable"})
    assert "support" not in line and "raise pretrain.updates" in line
    assert quality_shortfalls({**good, **chains, "chain_valid": 0.95}) == []


CORRIDOR = [[1] * 34, [1, *[0] * 32, 1], [1, *[0, 1] * 16, 1], [1] * 34]  # a 32-cell corridor with 16 dead-end stubs


def _pretrain_config(*overrides):
    from hydra import compose, initialize_config_module
    from omegaconf import OmegaConf

    with initialize_config_module("egrpo_recipes.conf", version_base="1.3"):
        return OmegaConf.to_container(compose("pretrain", overrides=["preset=cpu", *overrides]), resolve=True)


def test_a_custom_map_gets_offline_settings_scaled_to_its_size():
    from torchrl_egrpo.envs.mazes import scaled_offline_defaults

    sizes = {m: MazeLayout.from_name(m).diameter for m in MAZE_MAPS}
    assert sizes == {"umaze": 6, "medium": 11, "large": 19, "ultra": 22, "giant": 31}
    scaled = {m: scaled_offline_defaults(MazeLayout.from_name(m)) for m in MAZE_MAPS}
    # the rule reproduces the measured budgets of the built-in maps it is fitted on
    assert [scaled[m]["cpu_pretrain_updates"] for m in ("umaze", "medium", "large")] == [6000, 20000, 60000]
    assert [scaled[m]["subgoal_mode"] for m in ("umaze", "medium", "large", "giant")] == ["abs", "abs", "diff", "diff"]
    assert [scaled[m]["cpu_value_gamma"] for m in ("umaze", "medium", "large")] == [0.99, 0.99, 0.999]
    assert {scaled[m]["cpu_policy_lr"] for m in MAZE_MAPS} == {3e-4}  # 1e-3 helped ultra at 20k only, not at 80k

    corridor = MazeLayout(CORRIDOR)
    assert corridor.diameter == 32
    own = _pretrain_config("benchmark=pointmaze_medium")
    assert own["pretrain"]["updates"] == 20000 and own["policy"]["mode"] == "abs"  # the built-in map: its own
    custom = _pretrain_config("benchmark=pointmaze_medium", "benchmark.maze=corridor", f"benchmark.maze_map={CORRIDOR}")
    assert custom["pretrain"]["updates"] == 169000 == scaled_offline_defaults(corridor)["cpu_pretrain_updates"]
    assert custom["policy"]["mode"] == "diff" and custom["value"]["gamma"] == 0.999
    assert own["value"]["gamma"] == 0.99  # medium's own: the paper's
    # ultra's own settings (20k, diff, 0.999, pi_h's lr 1e-3) do not pass to a map of one's own on its base
    on_ultra = _pretrain_config(
        "benchmark=pointmaze_ultra", "benchmark.maze=corridor", f"benchmark.maze_map={CORRIDOR}"
    )
    assert (on_ultra["pretrain"]["updates"], on_ultra["policy"]["lr"]) == (169000, 3e-4)
    assert _pretrain_config("benchmark=pointmaze_ultra")["policy"]["lr"] == 1e-3
    # the same map under AntMaze (4 m cells): the same cell diameter, the same settings
    ant = _pretrain_config("benchmark=antmaze_umaze", "benchmark.maze=corridor", f"benchmark.maze_map={CORRIDOR}")
    assert ant["pretrain"]["updates"] == 169000 and ant["policy"]["mode"] == "diff"
    # what the user sets wins
    mine = _pretrain_config(
        "benchmark=pointmaze_medium", f"benchmark.maze_map={CORRIDOR}", "pretrain.updates=700", "policy.mode=abs"
    )
    assert mine["pretrain"]["updates"] == 700 and mine["policy"]["mode"] == "abs"
    large = _pretrain_config("benchmark=pointmaze_large")
    assert large["pretrain"]["updates"] == 120000 and large["value"]["gamma"] == 0.999  # the built-ins' own
    assert _pretrain_config("benchmark=pointmaze_large", "value.gamma=0.99")["value"]["gamma"] == 0.99  # the paper's
    assert _pretrain_config("benchmark=pointmaze_large", "preset=tiny")["value"]["gamma"] == 0.99  # cpu preset only
    assert _pretrain_config("benchmark=antmaze_large")["pretrain"]["updates"] == 40000


def test_print_diagnostics_warns_with_the_knob_when_targets_are_missed(tmp_path, capsys):
    from egrpo_recipes.stages import OfflineQualityWarning, print_diagnostics

    bins = [{"from": 0.0, "to": 2.0, "n": 100, "closer": 1.0, "reachable": 1.0},
            {"from": 2.0, "to": None, "n": 100, "closer": 0.6, "reachable": 0.4}]
    result = {"value_spearman": 0.95, "subgoal_closer": 0.8, "subgoal_free": 0.99, "subgoal_reach": 1.5,
              "subgoal_reachable": 0.7, "subgoal_reachable_closer": 0.6, "subgoal_closer_by_distance": bins}
    with pytest.warns(OfflineQualityWarning) as record:
        print_diagnostics(result, tmp_path)
    messages = [str(w.message) for w in record]
    assert len(messages) == 2 and all(str(tmp_path) in m and "value.gamma" in m for m in messages)
    out = capsys.readouterr().out
    assert "reachable 70.0% (within 1.50 of s" in out
    assert "Subgoals reachable, by maze distance (m): 0-2: 100%, 2+: 40%" in out
    chains = {"chain_valid": 0.5, "chain_solved": 1.0, "chain_by_task": [
        {"task": 0, "solved": 1.0, "shortcut": 0.0, "valid": 1.0}, {"task": 1, "solved": 1.0, "shortcut": 1.0, "valid": 0.0}]}
    with pytest.warns(OfflineQualityWarning, match="task 1 0%, crosses a wall"):
        print_diagnostics({**result, **chains}, tmp_path)
    assert "Subgoal chains from the evaluation starts valid 50% (by task 0: 100%, 1: 0%)" in capsys.readouterr().out


def test_the_subgoal_support_and_select_are_part_of_an_online_runs_identity():
    from torchrl_egrpo.runs.identity import changed_settings

    algo = {"name": "egrpo", "goal": "subgoal", "prior": "observations"}
    base = {**_pretrain_config("benchmark=pointmaze_umaze"), "algo": algo}  # the sections the identity reads
    old = {**base, "subgoal": {k: v for k, v in base["subgoal"].items() if k != "support"}}
    assert base["subgoal"]["support"] == "data"
    assert changed_settings(old, base) == ["subgoal"]  # a run without the key (no clamp) does not resume with it
    assert changed_settings(old, {**base, "subgoal": {**base["subgoal"], "support": None}}) == []
    assert changed_settings(base, {**base, "subgoal": {**base["subgoal"], "select": "path"}}) == ["subgoal"]


def test_the_advantage_units_are_part_of_the_offline_stage_and_old_stages_still_match():
    from torchrl_egrpo.runs.identity import changed_settings, check_same_offline_run

    algo = {"name": "egrpo", "goal": "subgoal", "prior": "observations"}
    base = {**_pretrain_config("benchmark=pointmaze_umaze"), "algo": algo}
    assert base["policy"]["advantage"] == "value"
    old = {**base, "policy": {k: v for k, v in base["policy"].items() if k != "advantage"}}  # without the key
    check_same_offline_run(Path("old"), old, base)  # a stage whose config lacks it continues
    assert changed_settings(old, base) == []
    steps = {**base, "policy": {**base["policy"], "advantage": "steps"}}
    with pytest.raises(ValueError, match="different policy"):
        check_same_offline_run(Path("old"), old, steps)
    assert changed_settings(old, steps) == ["offline"]


def _tiny_policy(**kw):
    from torchrl_egrpo.modules import DiffusionSubgoalPolicy, Normalizer, SubgoalDenoiser, VPSchedule

    return DiffusionSubgoalPolicy(SubgoalDenoiser(2, 4, 2, hidden=8, depth=1), VPSchedule(3), Normalizer(2), **kw)


def test_the_path_pick_takes_the_reachable_sample_on_the_shortest_path_not_a_detour_or_a_jump():
    layout = MazeLayout(CORRIDOR)

    gamma, steps_per_cell = 0.99, 10  # V as a discounted -1 per step, 10 steps per cell (far past the horizon)

    def oracle_value(td):  # what a perfect V would be: -(1 - gamma^d) / (1 - gamma), d steps by the maze
        a, b = np.broadcast_arrays(td["observation"][..., :2].numpy(), td["goal"].numpy())
        free = layout.is_free(a) & layout.is_free(b)
        d = np.full(free.shape, 1e3)
        d[free] = layout.geodesic_distance(a[free], b[free])
        v = -(1 - gamma ** (steps_per_cell * d)) / (1 - gamma)
        return torch.as_tensor(v, dtype=torch.float32).unsqueeze(-1)

    cell = lambda rc: torch.as_tensor(layout.cell_center(rc), dtype=torch.float32)  # noqa: E731
    s, g = cell((1, 1)), cell((1, 9))
    # a stub, a far jump, a step back (off the map's end: the start itself), on the way, a little on the way
    candidates = torch.stack([cell((2, 5)), cell((1, 20)), cell((1, 1)), cell((1, 5)), cell((1, 2))])
    policy = _tiny_policy(num_samples=5, select="path", value_fn=oracle_value, goal_dims=(0, 1), gamma=gamma)
    v_start = oracle_value(TensorDict({"observation": pointmaze_observation(s[None]), "goal": g[None]}, [1]))
    assert policy.steps(v_start).item() == pytest.approx(80, rel=1e-3)  # V back to steps: 8 cells of 10
    pick = policy.shortest_path_sample(pointmaze_observation(s[None]), g[None], candidates[None])
    # (1, 5), (1, 2) and the start are all on a shortest way: the tie goes to the one nearest the goal. A sum
    # of the V themselves would pick the start (for a fixed total, it is largest at the ends)
    assert torch.equal(pick[0], cell((1, 5)))
    v_sum = oracle_value(TensorDict({"observation": pointmaze_observation(s).expand(5, 4), "goal": candidates}, [5]))
    at = pointmaze_observation(candidates)
    v_sum = v_sum + oracle_value(TensorDict({"observation": at, "goal": g.expand(5, 2)}, [5]))
    assert v_sum.argmax() == 2  # the start: why the pick adds steps, not values
    # a stub and a far jump only: the stub's detour (10 cells) beats the jump's (30)
    pick = policy.shortest_path_sample(pointmaze_observation(s[None]), g[None], candidates[None, :2])
    assert torch.equal(pick[0], cell((2, 5)))
    # batched, and the same through subgoal() / forward(): one subgoal per input, one of the samples
    obs = pointmaze_observation(s.expand(3, 2))
    out = policy(TensorDict({"observation": obs, "goal": g.expand(3, 2)}, [3]))["subgoal"]
    assert out.shape == (3, 2)
    with torch.no_grad():
        sub = policy.subgoal(obs, g.expand(3, 2), generator=torch.Generator().manual_seed(5))
        samples = policy.sample(obs, g.expand(3, 2), generator=torch.Generator().manual_seed(5))
    assert samples.shape == (3, 5, 2) and all((samples[i] == sub[i]).all(-1).any() for i in range(3))
    with pytest.raises(ValueError, match="value_fn"):
        _tiny_policy(select="path")
    with pytest.raises(ValueError, match="'mean' or 'path'"):
        _tiny_policy(select="best")
    with pytest.raises(ValueError, match="gamma"):
        _tiny_policy(select="path", value_fn=oracle_value, goal_dims=(0, 1), gamma=1.0)


def test_the_mean_pick_is_the_samples_mean_as_before():
    policy = _tiny_policy(num_samples=5, generator=torch.Generator().manual_seed(0))
    obs, g = torch.randn(6, 4), torch.randn(6, 2)
    with torch.no_grad():
        mean = policy.sample(obs, g, generator=torch.Generator().manual_seed(3)).mean(-2)
    assert torch.equal(policy.subgoal(obs, g, generator=torch.Generator().manual_seed(3)), mean)
