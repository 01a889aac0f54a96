"""RIS (imagined subgoals): TD target, KL to the subgoal prior, pi_H's advantage weighting, gradient routing."""

import pytest
import torch
from conftest import low_level_batch
from tensordict import TensorDict
from torch.distributions import Independent, Laplace
from torchrl.data import Bounded
from torchrl.envs.utils import ExplorationType, set_exploration_type

from torchrl_egrpo.learners.online import make_online_learner
from torchrl_egrpo.modules.baselines import LaplaceSubgoalNet
from torchrl_egrpo.modules.low_level import LowLevelConfig, make_low_level_networks
from torchrl_egrpo.objectives.ris import RISConfig, RISLoss

SPEC = Bounded(-1.0, 1.0, shape=(2,))
CFG = LowLevelConfig(hidden=32, depth=2)


def _loss(subgoal_net=None, **kw):
    torch.manual_seed(0)
    actor, qnet, _ = make_low_level_networks(4, 2, SPEC, CFG)
    loss = RISLoss(actor, qnet, subgoal_net or LaplaceSubgoalNet(4, 2, hidden=32), goal_dims=[0, 1],
                   action_spec=SPEC, **kw)
    loss.make_value_estimator(gamma=0.99)
    return loss


class _PointMass(torch.nn.Module):
    """A pi_H stub: all its mass on the state (g, 0, 0), i.e. the goal itself."""

    def forward(self, observation, goal):
        loc = torch.cat([goal, torch.zeros_like(goal)], -1)
        return Independent(Laplace(loc, torch.full_like(loc, 1e-6)), 1)


def test_td_target_is_sacs_without_the_entropy_term():
    loss, batch = _loss(), low_level_batch()
    torch.manual_seed(1)
    target = loss._compute_target_v2(batch)
    torch.manual_seed(1)
    with set_exploration_type(ExplorationType.RANDOM), loss.actor_network_params.to_module(loss.actor_network):
        next_td = batch["next"].copy()
        next_td["action"] = loss.actor_network.get_dist(next_td).rsample()
    q = loss._vmap_qnetworkN0(next_td, loss.target_qvalue_network_params)["state_action_value"].min(0)[0].squeeze(-1)
    expected = batch["next", "reward"].squeeze(-1) + 0.99 * q
    torch.testing.assert_close(target, expected)
    # a terminal transition's target is its reward alone
    batch["next", "terminated"][:] = True
    batch["next", "done"][:] = True
    torch.testing.assert_close(loss._compute_target_v2(batch), batch["next", "reward"].squeeze(-1))


def test_kl_vanishes_when_every_imagined_subgoal_is_the_goal():
    # the target actor starts as a copy of the actor, so with s_g = g the prior is the policy itself
    loss = _loss(subgoal_net=_PointMass())
    assert abs(float(loss(low_level_batch())["kl"])) < 1e-4  # the actor loss's info, in forward's output
    # a subgoal net that proposes other states gives a positive KL on average
    loss = _loss()
    assert float(loss(low_level_batch())["kl"]) > 0


def test_each_loss_sends_gradient_only_to_its_own_network():
    loss = _loss()
    out = loss(low_level_batch())
    groups = {
        "actor": list(loss.actor_network_params.flatten_keys().values()),
        "critic": list(loss.qvalue_network_params.flatten_keys().values()),
        "subgoal": list(loss.subgoal_network.parameters()),
    }
    owner = {"loss_actor": "actor", "loss_qvalue": "critic", "loss_subgoal": "subgoal"}
    for key, own in owner.items():
        loss.zero_grad(set_to_none=True)
        for params in groups.values():
            for p in params:
                p.grad = None
        out = loss(low_level_batch())
        out[key].backward()
        for name, params in groups.items():
            touched = any(p.grad is not None and p.grad.abs().sum() > 0 for p in params)
            assert touched == (name == own), f"{key} {'missed' if name == own else 'reached'} the {name}"
    # target parameters are never trained
    assert all(not p.requires_grad for p in loss.target_actor_network_params.flatten_keys().values())


def test_high_level_policy_learns_to_propose_the_midpoint():
    # a hand-built value: V(s, g) = -10 * ||s_xy - g|| (10 steps per metre), so the cost
    # max(|V(s, s_g)|, |V(s_g, g)|) is smallest halfway between s and g
    loss = _loss()

    def value(states, goals):
        return -10.0 * (states[..., :2] - goals).norm(dim=-1)

    loss.value = value
    g = torch.Generator().manual_seed(0)
    n = 512
    obs = torch.cat(
        [torch.rand(n, 1, generator=g) * 6 - 1, torch.rand(n, 1, generator=g) * 2 - 1, torch.zeros(n, 2)], -1
    )
    goal = torch.tensor([[4.0, 0.0]]).expand(n, 2)
    batch = TensorDict({"observation": obs, "subgoal": goal}, batch_size=[n])
    optim = torch.optim.Adam(loss.subgoal_network.parameters(), lr=3e-3)
    first = None
    for _ in range(400):
        sub_loss, info = loss.subgoal_loss(batch)
        first = first or info
        optim.zero_grad()
        sub_loss.backward()
        optim.step()
    start = torch.tensor([[0.0, 0.0, 0.0, 0.0]])
    proposed = loss.subgoal_network(start, goal[:1]).mean[0, :2]
    assert (proposed - torch.tensor([2.0, 0.0])).norm() < 0.6, proposed
    # the proposal got cheaper than the candidates: their advantage over it fell
    assert float(info["subgoal_adv_mean"]) < float(first["subgoal_adv_mean"])
    assert float(info["subgoal_adv_positive"]) < float(first["subgoal_adv_positive"])


def test_online_learner_with_ris_trains_pi_h_and_moves_the_target_actor():
    torch.manual_seed(0)
    actor, qnet, _ = make_low_level_networks(4, 2, SPEC, CFG)
    net = LaplaceSubgoalNet(4, 2, hidden=32)
    learner = make_online_learner(actor, qnet, None, CFG, subgoal_net=net, ris=RISConfig(), goal_dims=[0, 1])
    before_h = [p.detach().clone() for p in net.parameters()]
    before_target = [p.clone() for p in learner.loss.target_actor_network_params.flatten_keys().values()]
    metrics = learner.update(low_level_batch())
    for key in ("loss_actor", "loss_qvalue", "loss_subgoal", "kl", "subgoal_adv_mean"):
        assert key in metrics and torch.isfinite(torch.tensor(metrics[key])), key
    assert any(not torch.equal(a, b) for a, b in zip(before_h, net.parameters()))
    after = learner.loss.target_actor_network_params.flatten_keys().values()
    assert any(not torch.equal(a, b) for a, b in zip(before_target, after))
    # the checkpointed state restores pi_H too
    state = learner.state_dict()
    other_net = LaplaceSubgoalNet(4, 2, hidden=32)
    a2, q2, _ = make_low_level_networks(4, 2, SPEC, CFG)
    other = make_online_learner(a2, q2, None, CFG, subgoal_net=other_net, ris=RISConfig(), goal_dims=[0, 1])
    other.load_state_dict(state)
    for a, b in zip(net.parameters(), other_net.parameters()):
        assert torch.equal(a, b)


@pytest.mark.parametrize(
    ("kwargs", "message"),
    [({"kl_coef": 0.0}, "kl_coef"), ({"temperature": -1.0}, "temperature"), ({"num_subgoals": 0}, "num_subgoals")],
)
def test_bad_ris_settings_get_a_clear_error(kwargs, message):
    with pytest.raises(ValueError, match=message):
        RISConfig(**kwargs)


def test_ris_without_its_config_is_refused():
    actor, qnet, _ = make_low_level_networks(4, 2, SPEC, CFG)
    with pytest.raises(ValueError, match="RISConfig"):
        make_online_learner(actor, qnet, None, CFG, subgoal_net=LaplaceSubgoalNet(4, 2))
