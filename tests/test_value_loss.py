import pytest
import torch
from tensordict import TensorDict
from tensordict.nn import TensorDictModule
from torch import nn
from torchrl.objectives import SoftUpdate, ValueEstimators

from torchrl_egrpo.modules.networks import GoalValueNetwork, LengthNormalizedGoalEncoder
from torchrl_egrpo.objectives.value import GoalValueLoss, expectile_loss


class LinearV(nn.Module):
    def __init__(self):
        super().__init__()
        self.lin = nn.Linear(2, 1)

    def forward(self, observation, goal):
        return self.lin(torch.cat([observation, goal], -1))


def _set_heads(params, heads):
    """heads: list of (a, c, b) for V = a * s + c * g + b."""
    w = torch.tensor([[[a, c]] for a, c, _ in heads])
    b = torch.tensor([[b] for _, _, b in heads])
    params["module", "lin", "weight"].data.copy_(w)
    params["module", "lin", "bias"].data.copy_(b)


def _batch():
    return TensorDict(
        {
            "observation": torch.tensor([[1.0], [2.0]]),
            "goal": torch.zeros(2, 1),
            "next": {
                "observation": torch.tensor([[2.0], [3.0]]),
                "reward": torch.tensor([[-1.0], [0.0]]),
                "terminated": torch.tensor([[False], [True]]),
                "done": torch.tensor([[False], [True]]),
            },
        },
        batch_size=[2],
    )


def _loss(gamma=0.5):
    loss = GoalValueLoss(
        TensorDictModule(LinearV(), ["observation", "goal"], ["state_value"]), expectile=0.7, gamma=gamma
    )
    _set_heads(loss.value_network_params, [(1.0, 0.0, 0.0), (2.0, 0.0, 0.0)])
    _set_heads(loss.target_value_network_params, [(1.0, 0.0, -5.0), (0.0, 0.0, 0.0)])
    return loss


def test_expectile_weights():
    out = expectile_loss(torch.tensor([-1.0, 2.0, 0.0]), torch.tensor([2.0, 3.0, 1.0]), 0.7)
    assert torch.allclose(out, torch.tensor([0.3 * 4, 0.7 * 9, 0.7 * 1]))


def test_loss_on_hand_computed_values():
    # Online V1 = s, V2 = 2 s; target V1 = s - 5, V2 = 0; gamma 0.5.
    # q1 = [-1 + .5 * -3, 0] = [-2.5, 0]; q2 = [-1, 0]
    # adv = [-1 + .5 * min(-3, 0) - mean(-4, 0), 0 - mean(-3, 0)] = [-0.5, 1.5] -> weights [0.3, 0.7]
    # L1 = mean(0.3 * 3.5^2, 0.7 * 2^2) = 3.2375; L2 = mean(0.3 * 3^2, 0.7 * 4^2) = 6.95
    out = _loss()(_batch())
    assert out["loss_value"].item() == pytest.approx(10.1875)
    assert out["adv_mean"].item() == pytest.approx(0.5)
    assert out["v_min"].item() == 1.0 and out["v_max"].item() == 4.0 and out["v_mean"].item() == pytest.approx(2.25)


def test_gamma_through_make_value_estimator():
    loss = _loss(gamma=0.5)
    loss.make_value_estimator(ValueEstimators.TD0, gamma=0.0)
    assert loss.gamma == 0.0
    # gamma 0: q1 = q2 = r = [-1, 0]; adv = r - mean(Vt(s)) = [1, 1.5] -> weight 0.7
    # L1 = mean(.7 * 4, .7 * 4) = 2.8; L2 = mean(.7 * 9, .7 * 16) = 8.75
    assert loss(_batch())["loss_value"].item() == pytest.approx(11.55)
    with pytest.raises(NotImplementedError, match="TD0"):
        loss.make_value_estimator(ValueEstimators.GAE)


def test_targets_untouched_by_the_gradient_step():
    loss = GoalValueLoss(
        TensorDictModule(GoalValueNetwork(4, 2, hidden=16, depth=2), ["observation", "goal"], ["state_value"])
    )
    heads = loss.value_network_params["module", "net", "0", "weight"]
    assert not torch.allclose(heads[0], heads[1]), "twin heads must be initialised independently"
    target_before = loss.target_value_network_params.clone()
    online_before = loss.value_network_params.clone()
    opt = torch.optim.Adam(loss.parameters(), lr=1e-2)
    batch = TensorDict(
        {
            "observation": torch.randn(32, 4),
            "goal": torch.randn(32, 2),
            "next": {
                "observation": torch.randn(32, 4),
                "reward": -torch.ones(32, 1),
                "terminated": torch.zeros(32, 1, dtype=torch.bool),
                "done": torch.zeros(32, 1, dtype=torch.bool),
            },
        },
        [32],
    )
    loss(batch)["loss_value"].backward()
    assert all(p.grad is None for p in loss.target_value_network_params.values(True, True))
    opt.step()
    assert (loss.target_value_network_params == target_before).all()
    assert not (loss.value_network_params == online_before).all()
    updater = SoftUpdate(loss, tau=0.5)
    before_step = loss.target_value_network_params.clone()
    with torch.no_grad():
        loss.value_network_params["module", "net", "0", "weight"].add_(1.0)
    updater.step()
    w_t = loss.target_value_network_params["module", "net", "0", "weight"]
    online = loss.value_network_params["module", "net", "0", "weight"]
    assert torch.allclose(w_t, 0.5 * before_step["module", "net", "0", "weight"] + 0.5 * online)


def test_set_keys_remaps_inputs():
    loss = _loss()
    loss.set_keys(observation="obs", goal="desired", reward="r", terminated="term", done="d")
    b = _batch()
    renamed = TensorDict(
        {
            "obs": b["observation"],
            "desired": b["goal"],
            "next": {
                "obs": b["next", "observation"],
                "r": b["next", "reward"],
                "term": b["next", "terminated"],
                "d": b["next", "done"],
            },
        },
        [2],
    )
    assert loss(renamed)["loss_value"].item() == pytest.approx(10.1875)
    with pytest.raises(KeyError):
        loss(b)


def test_goal_representation_is_length_normalised():
    enc = LengthNormalizedGoalEncoder(2, rep_dim=10, hidden=16)
    z = enc(torch.randn(7, 2) * 100)
    assert z.shape == (7, 10) and torch.allclose(z.norm(dim=-1), torch.full((7,), 10**0.5), atol=1e-5)
    net = GoalValueNetwork(4, 2, hidden=16, depth=2, goal_rep_dim=10)
    assert net(torch.zeros(3, 4), torch.zeros(3, 2)).shape == (3, 1)


def test_bad_arguments():
    net = TensorDictModule(LinearV(), ["observation", "goal"], ["state_value"])
    with pytest.raises(ValueError, match="expectile"):
        GoalValueLoss(net, expectile=1.0)
    with pytest.raises(ValueError, match="depth"):
        GoalValueNetwork(4, 2, depth=0)


def test_observation_selection_ignores_other_entries():
    net = GoalValueNetwork(4, 2, hidden=16, depth=2, obs_dims=[0, 1])
    obs, goal = torch.randn(5, 4), torch.randn(5, 2)
    moved = obs.clone()
    moved[:, 2:] += 10.0  # velocities change, positions do not
    assert torch.equal(net(obs, goal), net(moved, goal))
    assert "select.index" in net.state_dict()
    with pytest.raises(ValueError, match="subset"):
        GoalValueNetwork(4, 2, obs_dims=[0, 4])


def test_frozen_value_matches_the_loss_heads_and_is_detached():
    net = TensorDictModule(
        GoalValueNetwork(4, 2, hidden=16, depth=2), in_keys=["observation", "goal"], out_keys=["state_value"]
    )
    loss = GoalValueLoss(net)
    with torch.no_grad():  # make the two heads differ
        for p in loss.value_network_params.values(True, True):
            if p.is_floating_point():
                p.add_(torch.randn_like(p) * 0.1)
    td = TensorDict({"observation": torch.randn(7, 4), "goal": torch.randn(7, 2)}, [7])
    frozen = loss.frozen_value()
    assert torch.allclose(frozen(td.clone())["state_value"], loss.estimate_value(td), atol=1e-6)
    assert all(not p.requires_grad for p in frozen.parameters())
    # a copy: later updates of the loss do not move it
    before = frozen.module(td["observation"], td["goal"]).clone()
    with torch.no_grad():
        for p in loss.value_network_params.values(True, True):
            if p.is_floating_point():
                p.add_(1.0)
    assert torch.equal(frozen.module(td["observation"], td["goal"]), before)
