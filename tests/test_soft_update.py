"""ForeachSoftUpdate: torchrl's SoftUpdate's Polyak step, as one foreach call."""

import pytest
import torch
from tensordict import TensorDict
from tensordict.nn import TensorDictModule
from torchrl.data import Bounded
from torchrl.objectives import SoftUpdate

from torchrl_egrpo.modules.low_level import LowLevelConfig, make_low_level_networks
from torchrl_egrpo.modules.networks import GoalValueNetwork
from torchrl_egrpo.objectives import ForeachSoftUpdate, GoalValueLoss
from torchrl_egrpo.objectives.guided_sac import GuidedSACLoss

SPEC = Bounded(-1.0, 1.0, shape=(2,))


def _guided():
    torch.manual_seed(0)
    loss = GuidedSACLoss(*make_low_level_networks(4, 2, SPEC, LowLevelConfig(hidden=16, depth=2)), action_spec=SPEC)
    loss.make_value_estimator(gamma=0.99)
    return loss


def _value():
    torch.manual_seed(0)
    net = TensorDictModule(GoalValueNetwork(4, 2, hidden=16, depth=2), ["observation", "goal"], ["state_value"])
    return GoalValueLoss(net)


def _targets(loss):
    return {k: v.clone() for k, v in loss.state_dict().items() if k.startswith("target_")}


def _perturb(loss, seed):
    g = torch.Generator().manual_seed(seed)
    with torch.no_grad():
        for p in loss.parameters():
            if p.requires_grad:
                p.add_(torch.randn(p.shape, generator=g) * 0.1)


@pytest.mark.parametrize("make", [_guided, _value])
def test_steps_equal_softupdate(make):
    ours, ref = make(), make()
    up_ours, up_ref = ForeachSoftUpdate(ours, tau=0.05), SoftUpdate(ref, tau=0.05)
    before = _targets(ours)
    assert before, "the loss has target parameters"
    for step in range(3):
        _perturb(ours, step), _perturb(ref, step)  # an optimiser step on the online parameters
        up_ours.step(), up_ref.step()
    after, expected = _targets(ours), _targets(ref)
    assert after.keys() == expected.keys()
    for key in after:
        torch.testing.assert_close(after[key], expected[key], atol=1e-7, rtol=1e-6)
    assert any(not torch.equal(after[k], before[k]) for k in after)  # the targets moved


def test_step_follows_a_loaded_state_dict():
    """A resume loads the loss's state in place: the collected leaves still are the loss's own tensors."""
    ours, ref = _guided(), _guided()
    up_ours, up_ref = ForeachSoftUpdate(ours, tau=0.5), SoftUpdate(ref, tau=0.5)
    up_ours.step()  # leaves collected
    other = _guided()
    _perturb(other, 7)
    ours.load_state_dict(other.state_dict())
    ref.load_state_dict(other.state_dict())
    up_ours.step(), up_ref.step()
    for key, value in _targets(ref).items():
        torch.testing.assert_close(_targets(ours)[key], value)
    td = TensorDict({"observation": torch.zeros(2, 4), "subgoal": torch.zeros(2, 2)}, [2])
    assert torch.isfinite(ours.actor_rsample(td)[1]).all()


def test_step_follows_a_cast_of_the_loss():
    """Moving or casting the loss swaps its tensors: the step still moves the loss's own targets."""
    ours, ref = _guided(), _guided()
    up_ours, up_ref = ForeachSoftUpdate(ours, tau=0.5), SoftUpdate(ref, tau=0.5)
    up_ours.step(), up_ref.step()
    ours.double(), ref.double()
    _perturb(ours, 3), _perturb(ref, 3)
    up_ours.step(), up_ref.step()
    expected = _targets(ref)
    for key, value in _targets(ours).items():
        assert value.dtype == torch.float64
        torch.testing.assert_close(value, expected[key])
