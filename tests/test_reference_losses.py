"""Each loss's one implementation against torchrl's reference loss on the same networks, weights and batch.

Our losses compute their terms once each, on the loss's own parameters (no parameter swaps, the critics as one
ensemble call); torchrl's IQLLoss, SACLoss and TD3Loss are the reference for what those terms are. Values and
gradients must agree to float precision (the only differences: the order of a few float operations).
"""

from __future__ import annotations

import pytest
import torch
from conftest import goal_batch
from torchrl.data import Bounded
from torchrl.objectives import IQLLoss, SACLoss, TD3Loss

from torchrl_egrpo.modules.baselines import ActionVAE, make_deterministic_actor
from torchrl_egrpo.modules.low_level import LowLevelConfig, make_low_level_networks, make_state_value_network
from torchrl_egrpo.objectives import EnsembleSACLoss, GoalIQLLoss, GuidedSACLoss, SPOTLoss

SPEC = Bounded(-1.0, 1.0, shape=(2,))
CFG = LowLevelConfig(hidden=16, depth=2)


def _batch(n=64, seed=0):
    return goal_batch(n, seed)


def _same_weights(ours, reference):
    """The reference loss on our loss's parameters and targets (its own keys; ours may have more)."""
    missing, _ = reference.load_state_dict(ours.state_dict(), strict=False)
    assert not [k for k in missing if "params" in k], missing


def _values_and_grads(loss, td, terms, seed):
    torch.manual_seed(seed)
    out = loss(td.clone())
    leaves = [p for p in loss.parameters() if p.requires_grad]
    grads = torch.autograd.grad(sum(out[t] for t in terms), leaves, allow_unused=True)
    return {t: out[t].detach() for t in terms}, [g for g in grads if g is not None]


def _assert_close(ours, reference, rtol=1e-5):
    (v1, g1), (v2, g2) = ours, reference
    for key in v1:
        torch.testing.assert_close(v1[key], v2[key], rtol=rtol, atol=1e-6, msg=key)
    assert len(g1) == len(g2) > 0
    for a, b in zip(g1, g2):
        torch.testing.assert_close(a, b, rtol=1e-3, atol=1e-5)


def test_goal_iql_loss_is_torchrls_iql_loss():
    actor, qnet, _ = make_low_level_networks(4, 2, SPEC, CFG)
    value = make_state_value_network(4, 2, CFG)
    ours = GoalIQLLoss(actor, qnet, value, expectile=0.9, temperature=3.0)
    reference = IQLLoss(actor, qnet, value, expectile=0.9, temperature=3.0, num_qvalue_nets=2, loss_function="l2")
    for loss in (ours, reference):
        loss.make_value_estimator(gamma=0.95)
    _same_weights(ours, reference)
    terms = ("loss_actor", "loss_qvalue", "loss_value")
    _assert_close(_values_and_grads(ours, _batch(), terms, 0), _values_and_grads(reference, _batch(), terms, 0))


def test_ensemble_sac_loss_is_torchrls_sac_loss():
    actor, qnet, _ = make_low_level_networks(4, 2, SPEC, CFG)
    common = dict(alpha_init=0.2, fixed_alpha=True, loss_function="l2", action_spec=SPEC)
    ours, reference = EnsembleSACLoss(actor, qnet, **common), SACLoss(actor, qnet, **common)
    for loss in (ours, reference):
        loss.make_value_estimator(gamma=0.99)
    _same_weights(ours, reference)
    terms = ("loss_actor", "loss_qvalue", "loss_alpha")
    # the same draws in the same order; our action's log-probability differs from TanhNormal's in its last bits
    _assert_close(_values_and_grads(ours, _batch(), terms, 1), _values_and_grads(reference, _batch(), terms, 1),
                  rtol=1e-4)


def test_guided_sac_loss_without_its_guide_is_sac():
    actor, qnet, guide = make_low_level_networks(4, 2, SPEC, CFG)
    common = dict(alpha_init=0.2, fixed_alpha=True, loss_function="l2", action_spec=SPEC)
    ours = GuidedSACLoss(actor, qnet, guide, guide_coef=0.0, **common)
    reference = SACLoss(actor, qnet, **common)
    for loss in (ours, reference):
        loss.make_value_estimator(gamma=0.99)
    _same_weights(ours, reference)
    td = _batch()
    td["behavior_subgoal"] = td["subgoal"]
    td["next", "guide_reward"] = torch.zeros(64, 1)
    torch.manual_seed(2)
    a = ours(td.clone())
    torch.manual_seed(2)
    b = reference(td.clone())
    for key in ("loss_actor", "loss_qvalue"):
        torch.testing.assert_close(a[key], b[key], rtol=1e-4, atol=1e-6, msg=key)


def test_spot_critic_term_is_td3s():
    _, qnet, _ = make_low_level_networks(4, 2, SPEC, CFG)
    actor = make_deterministic_actor(4, 2, SPEC, hidden=16, depth=2)
    ours = SPOTLoss(actor, qnet, ActionVAE(4, 2, 2, hidden=16), action_spec=SPEC)
    reference = TD3Loss(actor, qnet, action_spec=SPEC, loss_function="l2", num_qvalue_nets=2)
    for loss in (ours, reference):
        loss.make_value_estimator(gamma=0.9)
    _same_weights(ours, reference)
    values = []
    for loss in (ours, reference):
        torch.manual_seed(3)  # the target policy's noise: drawn first by both
        q_loss, _ = loss.value_loss(_batch())
        params = [p for p in loss.qvalue_network_params.values(True, True) if p.requires_grad]
        grads = torch.autograd.grad(q_loss, params)
        values.append((q_loss.detach(), grads))
    torch.testing.assert_close(values[0][0], values[1][0], rtol=1e-5, atol=1e-6)
    for a, b in zip(values[0][1], values[1][1]):
        torch.testing.assert_close(a, b, rtol=1e-4, atol=1e-6)


def test_losses_refuse_settings_their_one_implementation_does_not_compute():
    actor, qnet, _ = make_low_level_networks(4, 2, SPEC, CFG)
    value = make_state_value_network(4, 2, CFG)
    with pytest.raises(NotImplementedError, match="MSE"):
        GoalIQLLoss(actor, qnet, value, loss_function="smooth_l1")
    with pytest.raises(NotImplementedError, match="MSE"):
        SPOTLoss(make_deterministic_actor(4, 2, SPEC, hidden=16, depth=2), qnet, ActionVAE(4, 2, 2, hidden=16),
                 action_spec=SPEC, loss_function="smooth_l1")
    from torchrl.objectives import ValueEstimators

    sac = EnsembleSACLoss(actor, qnet, loss_function="l2", action_spec=SPEC)
    sac.make_value_estimator(ValueEstimators.TDLambda, gamma=0.99, lmbda=0.9)
    with pytest.raises(NotImplementedError, match="TD\\(0\\)"):
        sac(_batch())
