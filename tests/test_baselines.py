"""The baselines' pieces: final-goal 'subgoals', RND bonus, GCSL, ExPLORe's prior transitions, plain SAC."""

import pytest
import torch
from conftest import low_level_batch
from tensordict import TensorDict
from torchrl.data import Bounded
from torchrl.envs import TransformedEnv

from torchrl_egrpo.data.prior import PriorTransitions
from torchrl_egrpo.envs import SubgoalTransform, make_goal_env
from torchrl_egrpo.envs.transforms import final_goal_policy
from torchrl_egrpo.learners.gcsl import GCSLLearner
from torchrl_egrpo.learners.online import make_online_learner
from torchrl_egrpo.modules.low_level import LowLevelConfig, make_low_level_networks
from torchrl_egrpo.objectives.ensemble_sac import EnsembleSACLoss
from torchrl_egrpo.objectives.rnd import RNDBonus

SPEC = Bounded(-1.0, 1.0, shape=(2,))
CFG = LowLevelConfig(hidden=32, depth=2)


def test_final_goal_policy_makes_the_subgoal_the_task_goal():
    env = TransformedEnv(make_goal_env("pointmaze_umaze", num_envs=2, seed=0), SubgoalTransform(final_goal_policy()))
    td = env.rollout(5, break_when_any_done=False)
    assert torch.equal(td["subgoal"], td["desired_goal"])
    assert torch.equal(td["next", "subgoal"], td["next", "desired_goal"])
    env.close()


def test_rnd_bonus_drops_where_the_predictor_was_trained():
    torch.manual_seed(0)
    rnd = RNDBonus([("next", "observation")], [4], coef=1.0, hidden=64, update_fraction=1.0)
    seen, novel = low_level_batch(256, seed=1), low_level_batch(256, seed=2)
    novel.set(("next", "observation"), novel.get(("next", "observation")) * 3 + 5)
    optim = torch.optim.Adam(rnd.predictor.parameters(), lr=1e-3)
    for _ in range(300):
        loss = rnd.loss(seen)
        optim.zero_grad()
        loss.backward()
        optim.step()
    assert rnd.target[0].weight.grad is None  # the target network is never trained
    b_seen, b_novel = rnd(seen), rnd(novel)
    assert b_seen.shape == (256, 1) and (b_seen >= 0).all()
    assert b_novel.mean() > 2 * b_seen.mean()
    assert b_novel.max() <= rnd.coef * rnd.clip + 1e-6
    with pytest.raises(ValueError, match="coef"):
        RNDBonus(["observation"], [4], coef=0.0)


def test_online_learner_without_guide_is_plain_sac_and_bonus_goes_to_optimistic_rows_only():
    actor, qnet, guide = make_low_level_networks(4, 2, SPEC, CFG)
    rnd = RNDBonus(["observation", "action"], [4, 2], coef=0.5)
    learner = make_online_learner(actor, qnet, None, CFG, rnd=rnd)
    # torchrl's SACLoss, the critics evaluated as an ensemble; no guiding critic
    assert type(learner.loss) is EnsembleSACLoss and learner.guide_coef == 0.0
    batch = low_level_batch(64)
    flag = torch.zeros(64, 1, dtype=torch.bool)
    flag[32:] = True
    batch.set("optimistic", flag)
    before = [p.detach().clone() for p in rnd.predictor.parameters()]
    metrics = learner.update(batch)
    reward = batch.get(("next", "reward"))
    assert torch.equal(reward[:32], -torch.ones(32, 1))  # online rows keep the task reward
    assert (reward[32:] > -1).all()  # prior rows get the optimistic bonus
    assert "loss_guide" not in metrics and metrics["loss_rnd"] > 0
    assert metrics["rnd_bonus_mean"] == pytest.approx(float((reward[32:] + 1).mean()), rel=1e-5)  # prior rows only
    assert any(not torch.equal(a, b) for a, b in zip(before, rnd.predictor.parameters()))
    state = learner.state_dict()
    assert "rnd" in state
    fresh = make_online_learner(
        *make_low_level_networks(4, 2, SPEC, CFG)[:2],
        None,
        CFG,
        rnd=RNDBonus(["observation", "action"], [4, 2], coef=0.5),
    )
    fresh.load_state_dict(state)
    assert fresh.updates == 1
    assert torch.equal(fresh.rnd.error_stats.count, rnd.error_stats.count)


def test_gcsl_fits_the_actions_of_reached_goals():
    torch.manual_seed(0)
    actor, _, _ = make_low_level_networks(4, 2, SPEC, CFG)
    learner = GCSLLearner(actor, lr=3e-3)
    batch = low_level_batch(256)
    batch.set("action", torch.tanh(batch.get("subgoal")))  # the action that "reached" each goal
    first = learner.update(batch)["loss_actor"]
    for _ in range(200):
        last = learner.update(batch)["loss_actor"]
    assert last < first - 1.0
    batch.set("action", torch.ones(256, 2))  # at the bound: clamped inside, finite
    assert torch.isfinite(torch.tensor(learner.update(batch)["loss_actor"]))
    fresh = GCSLLearner(make_low_level_networks(4, 2, SPEC, CFG)[0])
    fresh.load_state_dict(learner.state_dict())
    assert fresh.updates == learner.updates


def test_prior_transitions_get_the_task_reward_for_the_given_goals():
    n = 50
    data = TensorDict(
        {
            "observation": torch.randn(n, 4),
            "action": torch.rand(n, 2),
            "next": {"observation": torch.randn(n, 4), "achieved_goal": torch.zeros(n, 2)},
        },
        batch_size=[n],
    )
    prior = PriorTransitions(data, threshold=0.5, generator=torch.Generator().manual_seed(0))
    goals = torch.tensor([[0.0, 0.1]] * 4 + [[3.0, 0.0]] * 4)
    td = prior.sample(goals)
    assert td.batch_size == (8,) and torch.equal(td["subgoal"], goals) and torch.equal(td["next", "subgoal"], goals)
    assert td["next", "reward"].squeeze(-1).tolist() == [0.0] * 4 + [-1.0] * 4
    assert td["next", "terminated"].squeeze(-1).tolist() == [True] * 4 + [False] * 4
    assert td["optimistic"].all()
    with pytest.raises(KeyError, match="with_actions=True"):
        PriorTransitions(data.exclude("action"), threshold=0.5)


def test_a_non_finite_loss_raises_before_the_weights_change():
    actor, qnet, guide = make_low_level_networks(4, 2, SPEC, CFG)
    learner = make_online_learner(actor, qnet, None, CFG)
    batch = low_level_batch(32)
    batch.set(("next", "reward"), torch.full((32, 1), float("nan")))
    before = [p.detach().clone() for p in learner.loss.parameters()]
    with pytest.raises(FloatingPointError, match="non-finite loss_qvalue .* at online update 1"):
        learner.update(batch)
    assert all(torch.equal(a, b) for a, b in zip(before, learner.loss.parameters())) and learner.updates == 0
