"""Mish: our one-exp form against torch's, values and gradients."""

import torch
from torch import nn

from torchrl_egrpo.modules import Mish, mlp


def test_mish_matches_torch_in_values_and_gradients():
    x = torch.cat([torch.randn(1000) * 4, torch.tensor([-100.0, -30.0, -20.0, 0.0, 19.9, 20.0, 20.1, 100.0])])
    x.requires_grad_(True)
    ours, ref = Mish()(x), nn.Mish()(x)
    torch.testing.assert_close(ours, ref, atol=2e-6, rtol=1e-5)
    g = torch.randn_like(x)
    (ga,), (gb,) = torch.autograd.grad(ours, x, g), torch.autograd.grad(ref, x, g)
    torch.testing.assert_close(ga, gb, atol=2e-5, rtol=1e-4)
    assert torch.autograd.gradcheck(Mish(), (torch.linspace(-25, 25, 41, dtype=torch.double, requires_grad=True),))
    # the input is not modified in place, with or without gradients
    y = torch.randn(5, 3)
    before = y.clone()
    with torch.no_grad():
        torch.testing.assert_close(Mish()(y), nn.Mish()(y), atol=2e-6, rtol=1e-5)
    assert torch.equal(y, before)


def test_mish_under_vmap_and_in_mlp():
    x = torch.randn(3, 4, 5)
    torch.testing.assert_close(torch.vmap(Mish())(x), nn.Mish()(x), atol=2e-6, rtol=1e-5)
    net = mlp(5, 2, hidden=8, depth=2, act="mish")
    assert any(isinstance(m, Mish) for m in net)
    assert net(x).shape == (3, 4, 2)
