import math

import pytest
import torch
from tensordict import TensorDict
from tensordict.nn import TensorDictModule

from torchrl_egrpo.modules import DiffusionSubgoalPolicy, GoalValueNetwork, Normalizer, SubgoalDenoiser, VPSchedule
from torchrl_egrpo.modules.diffusion import sinusoidal_embedding, value_to_steps
from torchrl_egrpo.objectives import GoalValueLoss, SubgoalDiffusionLoss


def test_vp_schedule_matches_formula():
    n, bmin, bmax = 5, 0.1, 10.0
    s = VPSchedule(n, bmin, bmax)
    for i in range(1, n + 1):
        beta = 1 - math.exp(-bmin / n - 0.5 * (bmax - bmin) * (2 * i - 1) / n**2)
        assert s.betas[i].item() == pytest.approx(beta, rel=1e-6)
    assert s.betas[0] == 0 and s.alpha_bars[0] == 1
    assert torch.allclose(s.alpha_bars[1:], torch.cumprod(1 - s.betas[1:].double(), 0).float())
    x0, eps = torch.randn(4, 2), torch.randn(4, 2)
    i = torch.tensor([1, 2, 3, 5])
    xi = s.add_noise(x0, i, eps)
    assert torch.allclose(s.predict_x0(xi, i, eps), x0, atol=1e-5)
    with pytest.raises(ValueError, match="N must be >= 1"):
        VPSchedule(0)


def test_reverse_step_with_exact_noise_recovers_x0():
    s = VPSchedule(5)
    x0, eps = torch.randn(3, 2), torch.randn(3, 2)
    i = torch.ones(3, dtype=torch.long)
    # at i = 1 the posterior has zero variance and mean x0 when eps_hat is exact
    x1 = s.add_noise(x0, i, eps)
    assert torch.allclose(s.step(x1, i, eps, torch.randn(3, 2)), x0, atol=1e-5)


def test_time_embedding():
    e = sinusoidal_embedding(torch.tensor([0, 1, 5]), 16)
    assert e.shape == (3, 16)
    assert torch.allclose(e[0, :8], torch.zeros(8)) and torch.allclose(e[0, 8:], torch.ones(8))
    assert not torch.allclose(e[1], e[2])


def _policy(mode="abs", m=4, seed=0):
    return DiffusionSubgoalPolicy(
        SubgoalDenoiser(2, 4, 2, hidden=32, depth=2),
        VPSchedule(5),
        Normalizer(2),
        mode=mode,
        num_samples=m,
        generator=torch.Generator().manual_seed(seed),
    )


def test_same_generator_same_samples():
    torch.manual_seed(0)
    policy = _policy()
    obs, goal = torch.randn(6, 4), torch.randn(6, 2)
    a = policy.sample(obs, goal, generator=torch.Generator().manual_seed(3))
    b = policy.sample(obs, goal, generator=torch.Generator().manual_seed(3))
    c = policy.sample(obs, goal, generator=torch.Generator().manual_seed(4))
    assert a.shape == (6, 4, 2) and torch.equal(a, b) and not torch.equal(a, c)
    noise = torch.randn(6, 6, 2)
    assert torch.equal(policy.sample_chain(obs, goal, noise=noise), policy.sample_chain(obs, goal, noise=noise))


def test_reverse_chain_equals_the_per_row_denoiser_and_step():
    """sample_chain (condition once, time features and coefficients per step) is forward + step per row."""
    torch.manual_seed(0)
    policy = _policy()
    obs, goal = torch.randn(5, 3, 4), torch.randn(5, 3, 2)
    noise = torch.randn(6, 5, 3, 2) * 2  # large enough that some x0 are clipped
    params = [p for p in policy.denoiser.parameters() if p.requires_grad]

    def reference():
        x = noise[0]
        for step in range(5, 0, -1):
            i = torch.full((5, 3), step, dtype=torch.long)
            z = noise[step] if step > 1 else torch.zeros_like(x)
            x = policy.schedule.step(x, i, policy.denoiser(x, i, obs, goal), z, policy.clip_denoised)
        return x

    ours, ref = policy.sample_chain(obs, goal, noise=noise), reference()
    torch.testing.assert_close(ours, ref, atol=1e-5, rtol=1e-5)
    w = torch.randn_like(ref)
    for a, b in zip(torch.autograd.grad((ours * w).sum(), params), torch.autograd.grad((ref * w).sum(), params)):
        torch.testing.assert_close(a, b, atol=1e-5, rtol=1e-4)


def test_policy_module_writes_subgoal_and_diff_mode():
    torch.manual_seed(0)
    td = TensorDict(
        {"observation": torch.randn(5, 4), "goal": torch.randn(5, 2), "achieved_goal": torch.full((5, 2), 10.0)}, [5]
    )
    out = _policy(m=1)(td.clone())
    assert out["subgoal"].shape == (5, 2)
    torch.manual_seed(0)
    diff = _policy(mode="diff", m=1)
    absol = _policy(mode="abs", m=1)
    absol.load_state_dict(diff.state_dict())
    d = diff(td.clone())["subgoal"]
    a = absol(td.clone())["subgoal"]
    assert torch.allclose(d - a, torch.full((5, 2), 10.0), atol=1e-5)
    assert diff.in_keys == ["observation", "goal", "achieved_goal"]
    with pytest.raises(ValueError, match="mode"):
        _policy(mode="relative")


def _value_loss():
    return GoalValueLoss(
        TensorDictModule(GoalValueNetwork(4, 2, hidden=16, depth=2), ["observation", "goal"], ["state_value"])
    )


def _hl_batch(n=16):
    return TensorDict(
        {
            "observation": torch.randn(n, 4),
            "goal": torch.randn(n, 2),
            "subgoal": torch.randn(n, 2),
            "subgoal_observation": torch.randn(n, 4),
            "achieved_goal": torch.randn(n, 2),
        },
        [n],
    )


@pytest.mark.parametrize("awr", ["x0", "eps"])
def test_awr_sends_no_gradient_into_the_value(awr):
    torch.manual_seed(0)
    vloss = _value_loss()
    policy = _policy()
    loss = SubgoalDiffusionLoss(
        policy, vloss.estimate_value, alpha=0.5, awr=awr, generator=torch.Generator().manual_seed(0)
    )
    value_ids = {id(p) for p in vloss.parameters()}
    assert not value_ids & {id(p) for p in loss.parameters()}
    out = loss(_hl_batch())
    (out["loss_bc"] + out["loss_awr"]).backward()
    assert all(p.grad is None for p in vloss.parameters())
    assert all(p.grad is not None for p in policy.denoiser.net.parameters())
    for key in ("bc_mse", "adv_mean", "awr_weight_mean", "awr_weight_max"):
        assert key in out.keys()


def test_awr_weights_and_eps_variant():
    torch.manual_seed(0)
    policy = _policy()
    zero_adv = SubgoalDiffusionLoss(
        policy, lambda td: torch.zeros(td.shape[0], 1), alpha=0.5, awr="eps", generator=torch.Generator().manual_seed(1)
    )
    out = zero_adv(_hl_batch())
    # A = 0 -> w = 1 and the eps-AWR term is the BC term on the same draws
    assert out["awr_weight_max"].item() == 1.0
    assert out["loss_awr"].item() == pytest.approx(0.5 * out["loss_bc"].item(), rel=1e-6)

    batch = _hl_batch()
    loss = SubgoalDiffusionLoss(policy, lambda td: 10.0 * td["observation"][:, :1], alpha=1.0, beta=1.0, awr="x0")
    batch["subgoal_observation"] = batch["observation"] + 1.0  # A = 10 for all -> exp(10) clipped to 100
    out = loss(batch)
    assert out["awr_weight_max"].item() == 100.0 and out["awr_weight_mean"].item() == 100.0
    assert out["adv_mean"].item() == pytest.approx(10.0)
    with pytest.raises(ValueError, match="awr"):
        SubgoalDiffusionLoss(policy, None, alpha=0.0, awr="log")


def test_value_to_steps_inverts_the_discounted_return():
    for gamma in (0.99, 0.999):
        d = torch.tensor([0.0, 1.0, 25.0, 400.0])
        v = -(1 - gamma**d) / (1 - gamma)
        assert torch.allclose(value_to_steps(v, gamma), d, rtol=1e-3, atol=1e-3)
    # at or past the horizon's bound -1 / (1 - gamma): max_steps; a positive V: 0 steps
    capped = value_to_steps(torch.tensor([-100.0, -150.0, 0.5]), 0.99, max_steps=500)
    assert capped[:2].tolist() == pytest.approx([500.0, 500.0], rel=1e-4) and capped[2].item() == 0.0
    with pytest.raises(ValueError, match="gamma"):
        value_to_steps(torch.zeros(1), 1.0)


def test_advantage_in_steps_does_not_flatten_far_from_the_goal():
    """The same 25 steps gained, near the goal (40 -> 15 steps) and far from it (400 -> 375): in V's units
    the far gain is gamma^375 as large; in steps it is 25 both times."""
    gamma = 0.99
    policy = _policy()
    steps_now = torch.tensor([40.0, 400.0])
    value_of = lambda d: -(1 - gamma**d) / (1 - gamma)  # noqa: E731
    # V reads the steps to the goal from the observation's first entry
    value_fn = lambda td: value_of(td["observation"][:, :1])  # noqa: E731
    batch = _hl_batch(2)
    batch["observation"] = torch.stack([steps_now, torch.zeros(2), torch.zeros(2), torch.zeros(2)], -1)
    batch["subgoal_observation"] = batch["observation"].clone()
    batch["subgoal_observation"][:, 0] -= 25.0
    in_value = SubgoalDiffusionLoss(policy, value_fn, gamma=gamma).advantage(batch)
    in_steps = SubgoalDiffusionLoss(policy, value_fn, advantage="steps", gamma=gamma).advantage(batch)
    assert in_value.tolist() == pytest.approx(
        [value_of(15.0) - value_of(40.0), value_of(375.0) - value_of(400.0)], rel=1e-4
    )
    assert in_value[1] < 0.05 * in_value[0]  # flattened far away
    assert in_steps.tolist() == pytest.approx([25.0, 25.0], rel=1e-3)
    with pytest.raises(ValueError, match="advantage"):
        SubgoalDiffusionLoss(policy, value_fn, advantage="rank")


def test_step_coefficients_are_kept_and_recomputed_after_a_load():
    s = VPSchedule(5)
    first = s.step_coefficients()
    assert s.step_coefficients() is first and len(first) == 6
    other = VPSchedule(5, beta_max=20.0)
    s.load_state_dict(other.state_dict())
    flat = lambda sched: [c for row in sched.step_coefficients() for c in row]  # noqa: E731
    assert s.step_coefficients() is not first
    assert flat(s) == pytest.approx(flat(other)) and flat(s) != pytest.approx([c for row in first for c in row])
    s.double()
    assert flat(s) == pytest.approx(flat(other))
