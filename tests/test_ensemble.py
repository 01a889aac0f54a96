"""ensemble_forward: the twin heads from their stacked parameters give vmap's values and gradients."""

import pytest
import torch
from tensordict import TensorDict
from tensordict.nn import TensorDictModule
from test_guided_sac import SPEC, _batch
from torch import nn

from torchrl_egrpo.modules.ensemble import ensemble_forward, functional_forward, parameter_tree, supports_ensemble
from torchrl_egrpo.modules.low_level import LowLevelConfig, make_low_level_networks
from torchrl_egrpo.modules.networks import ConcatMLP, GoalValueNetwork
from torchrl_egrpo.modules.normalization import Normalizer
from torchrl_egrpo.objectives import GoalValueLoss
from torchrl_egrpo.objectives.guided_sac import GuidedSACLoss


def _stacked(module: nn.Module, heads: int, seed: int = 0) -> TensorDict:
    """``heads`` perturbed copies of ``module``'s parameters and buffers, stacked, with gradients."""
    g = torch.Generator().manual_seed(seed)
    base = TensorDict.from_module(module).detach()

    def perturb(p):
        return p + 0.3 * torch.randn(p.shape, generator=g) if p.is_floating_point() else p

    copies = [base.apply(perturb) for _ in range(heads)]
    return torch.stack(copies).apply(lambda p: p.clone().requires_grad_(p.is_floating_point()))


def _vmapped(module: nn.Module, params: TensorDict, *inputs: torch.Tensor) -> torch.Tensor:
    """The reference: torch.vmap of functional_call over the stacked parameters."""
    flat = dict(params.flatten_keys(".").items())
    return torch.vmap(lambda p: torch.func.functional_call(module, p, inputs))(flat)


NETS = {
    "concat_mlp": lambda: ConcatMLP([4, 2, 2], 1, hidden=16, depth=2, normalizers=[Normalizer(4), None, Normalizer(2)]),
    "concat_mlp_no_ln_gelu": lambda: ConcatMLP([3, 2], 5, hidden=8, depth=3, act="gelu", layer_norm=False),
    "goal_value": lambda: GoalValueNetwork(4, 2, hidden=16, depth=3, obs_dims=[0, 1]),
    "goal_value_rep": lambda: GoalValueNetwork(4, 2, hidden=16, depth=2, goal_rep_dim=10),
}


@pytest.mark.parametrize("name", sorted(NETS))
@pytest.mark.parametrize("batch", [(7,), (3, 5)])
def test_matches_vmap_in_values_and_gradients(name, batch):
    torch.manual_seed(0)
    net = NETS[name]()
    assert supports_ensemble(net)
    dims = net.in_dims if isinstance(net, ConcatMLP) else [4, 2]
    inputs = [torch.randn(*batch, d) for d in dims]
    params = _stacked(net, heads=3)
    ours = ensemble_forward(net, params, *inputs)
    ref = _vmapped(net, params, *inputs)
    assert ours.shape == ref.shape == (3, *batch, ref.shape[-1])
    torch.testing.assert_close(ours, ref, atol=1e-5, rtol=1e-5)
    # the heads differ (each uses its own parameters, normalisers included)
    assert not torch.allclose(ours[0], ours[1])
    w = torch.randn_like(ref)
    leaves = [p for p in params.values(True, True) if p.requires_grad]
    g_ours = torch.autograd.grad((ours * w).sum(), leaves, allow_unused=True)
    g_ref = torch.autograd.grad((ref * w).sum(), leaves, allow_unused=True)
    for a, b in zip(g_ours, g_ref):
        if b is None:
            assert a is None or torch.count_nonzero(a) == 0
        else:
            torch.testing.assert_close(a, b, atol=1e-5, rtol=1e-4)


@pytest.mark.parametrize("name", sorted(NETS))
def test_plain_dict_parameters_and_one_head(name):
    """parameter_tree's dicts give the TensorDict's values and gradients; functional_forward is head e alone."""
    torch.manual_seed(0)
    module = NETS[name]()
    params = _stacked(module, 2)
    inputs = [torch.randn(6, d) for d in getattr(module, "in_dims", [4, 2])]
    ref, ours = ensemble_forward(module, params, *inputs), ensemble_forward(module, parameter_tree(params), *inputs)
    torch.testing.assert_close(ours, ref)
    leaves = [p for p in params.values(True, True) if p.requires_grad]
    for a, b in zip(torch.autograd.grad(ours.sum(), leaves), torch.autograd.grad(ref.sum(), leaves)):
        torch.testing.assert_close(a, b)
    head = params[1]
    torch.testing.assert_close(functional_forward(module, head, *inputs), ref[1])
    with head.to_module(module):
        torch.testing.assert_close(module(*inputs), ref[1])


def test_unsupported_modules_are_refused():
    net = nn.Sequential(nn.Linear(3, 4), nn.Dropout(0.1), nn.Linear(4, 1))
    assert not supports_ensemble(net)
    with pytest.raises(TypeError, match="Dropout"):
        ensemble_forward(net, _stacked(net, 2), torch.randn(5, 3))


def test_losses_are_unchanged_by_the_ensemble_path():
    """GuidedSACLoss and GoalValueLoss give the same losses and gradients with and without it."""
    cfg = LowLevelConfig(hidden=16, depth=2)
    batch = _batch(32)
    results = []
    for ensemble in (True, False):
        torch.manual_seed(0)
        actor, qnet, guide = make_low_level_networks(4, 2, SPEC, cfg)
        loss = GuidedSACLoss(actor, qnet, guide, action_spec=SPEC, ensemble_critics=ensemble)
        loss.make_value_estimator(gamma=0.99)
        assert (loss._vmap_qnetworkN0 == loss._ensemble_qvalues) is ensemble
        torch.manual_seed(1)  # the same actor samples
        out = loss(batch.clone())
        total = out["loss_actor"] + out["loss_qvalue"] + out["loss_guide"]
        leaves = [p for p in loss.qvalue_network_params.values(True, True) if p.requires_grad]
        grads = torch.autograd.grad(total, leaves)
        results.append((out.select("loss_actor", "loss_qvalue", "loss_guide"), grads))
    torch.testing.assert_close(results[0][0].to_dict(), results[1][0].to_dict(), atol=1e-5, rtol=1e-5)
    for a, b in zip(results[0][1], results[1][1]):
        torch.testing.assert_close(a, b, atol=1e-5, rtol=1e-4)

    td = TensorDict({"observation": torch.randn(9, 4), "goal": torch.randn(9, 2)}, [9])
    values = []
    for ensemble in (True, False):
        torch.manual_seed(0)
        net = TensorDictModule(GoalValueNetwork(4, 2, hidden=16, depth=2), ["observation", "goal"], ["state_value"])
        loss = GoalValueLoss(net, ensemble=ensemble)
        assert loss._ensemble is ensemble
        values.append(loss.estimate_value(td))
    torch.testing.assert_close(values[0], values[1], atol=1e-6, rtol=1e-6)
