"""GuidedSACLoss: the c schedule, gradient routing, keys; the low-level networks."""

import pytest
import torch
from tensordict import TensorDict
from torchrl.data import Bounded, LazyTensorStorage
from torchrl.modules import TanhNormal

from torchrl_egrpo.data.hindsight import HindsightReplayBuffer
from torchrl_egrpo.learners.online import make_online_learner
from torchrl_egrpo.modules.low_level import LowLevelConfig, make_low_level_networks
from torchrl_egrpo.objectives.ensemble_sac import tanh_normal_rsample
from torchrl_egrpo.objectives.guided_sac import GuidedSACLoss, guide_coefficient

SPEC = Bounded(-1.0, 1.0, shape=(2,))


def _batch(n=16, reward_key="guide_reward"):
    g = torch.Generator().manual_seed(0)
    r = lambda *s: torch.randn(*s, generator=g)  # noqa: E731
    return TensorDict(
        {
            "observation": r(n, 4),
            "subgoal": r(n, 2),
            "behavior_subgoal": r(n, 2),  # the goal as collected: here unrelated to the relabelled one
            "action": torch.rand(n, 2, generator=g) * 2 - 1,
            "next": {
                "observation": r(n, 4),
                "subgoal": r(n, 2),
                "reward": -torch.ones(n, 1),
                "done": torch.zeros(n, 1, dtype=torch.bool),
                "terminated": torch.zeros(n, 1, dtype=torch.bool),
                reward_key: torch.tanh(r(n, 1)),
            },
        },
        [n],
    )


def _loss(**kw):
    cfg = LowLevelConfig(hidden=16, depth=2)
    actor, qnet, guide = make_low_level_networks(4, 2, SPEC, cfg)
    loss = GuidedSACLoss(actor, qnet, guide, action_spec=SPEC, **kw)
    loss.make_value_estimator(gamma=0.99)
    return loss


def test_guide_schedule():
    assert guide_coefficient(0) == 1.0
    assert guide_coefficient(50_000) == pytest.approx(0.5)
    assert guide_coefficient(90_000) == pytest.approx(0.3)  # floored at c_min
    assert guide_coefficient(10, constant=0.7) == 0.7
    loss = _loss(guide_decay=10, guide_coef_min=0.2)
    coefs = []
    for _ in range(12):
        coefs.append(loss.guide_coef)
        loss.step_schedule()
    assert coefs[:3] == pytest.approx([1.0, 0.9, 0.8]) and coefs[-1] == pytest.approx(0.2)
    # the counter is a buffer: it travels with the state dict
    other = _loss(guide_decay=10, guide_coef_min=0.2)
    other.load_state_dict(loss.state_dict())
    assert other.guide_coef == pytest.approx(0.2)


def test_loss_outputs_and_the_guided_actor_objective():
    loss = _loss(guide_coef=0.5)
    out = loss(_batch())
    for key in ("loss_actor", "loss_qvalue", "loss_guide", "loss_alpha", "guide_coef", "q_mean", "guide_q_mean"):
        assert key in out.keys(), key
    assert out["guide_coef"] == 0.5 and out["alpha"] == pytest.approx(0.04)
    # Q_g regression target: the stored r_g
    batch = _batch()
    with loss.guide_network_params.to_module(loss.guide_network):
        pred = loss.guide_network(batch.clone())["guide_value"].squeeze(-1)
    assert loss.guide_loss(batch)[0].item() == pytest.approx(
        (pred - batch["next", "guide_reward"].squeeze(-1)).pow(2).mean().item(), rel=1e-5
    )


def _grads(params):
    return [p.grad for p in params.values(True, True)]


def test_actor_loss_sends_no_gradient_into_the_critics():
    loss = _loss(guide_coef=1.0)
    out = loss(_batch())
    out["loss_actor"].backward()
    assert all(g is None or g.abs().sum() == 0 for g in _grads(loss.qvalue_network_params))
    assert all(g is None or g.abs().sum() == 0 for g in _grads(loss.guide_network_params))
    assert any(g is not None and g.abs().sum() > 0 for g in _grads(loss.actor_network_params))


def test_guide_loss_trains_only_the_guiding_critic_and_guidance_moves_the_actor():
    loss = _loss(guide_coef=1.0)
    loss(_batch())["loss_guide"].backward()
    assert any(g is not None and g.abs().sum() > 0 for g in _grads(loss.guide_network_params))
    assert all(g is None for g in _grads(loss.actor_network_params))
    assert all(g is None for g in _grads(loss.qvalue_network_params))
    # with c = 0 the actor loss does not depend on Q_g; with c = 1 it does
    torch.manual_seed(0)
    a0 = _loss(guide_coef=0.0)
    state = a0.state_dict()
    with torch.no_grad():
        for p in a0.guide_network_params.values(True, True):
            p.add_(1.0)
    torch.manual_seed(1)
    l0 = a0.actor_loss(_batch())[0]
    a1 = _loss(guide_coef=0.0)
    a1.load_state_dict(state)
    torch.manual_seed(1)
    assert torch.allclose(a1.actor_loss(_batch())[0], l0)
    a1.guide_coef_constant = 1.0
    torch.manual_seed(1)
    assert not torch.allclose(a1.actor_loss(_batch())[0], l0)


def test_set_keys_remaps_the_guide_reward():
    loss = _loss()
    loss.set_keys(guide_reward="r_g")
    assert ("next", "r_g") in loss.in_keys
    out = loss(_batch(reward_key="r_g"))
    assert torch.isfinite(out["loss_guide"])
    with pytest.raises(KeyError, match="r_g"):
        loss(_batch(reward_key="guide_reward"))


def _recording_guide(loss):
    """Record the goal Q_g's inner network is called with (its third input)."""
    seen = []
    loss._guide_functional = False  # the module's own call (same inputs), which a wrapper can see
    net = loss.guide_network.module
    forward = net.forward
    net.forward = lambda *inputs: (seen.append([x.detach().clone() for x in inputs]), forward(*inputs))[1]
    return seen


def test_the_guiding_critic_reads_the_behaviour_subgoal_after_hindsight():
    """In every row of a hindsight batch, relabelled or not, Q_g's goal is the subgoal stored at collection."""
    n, T = 6, 20
    g = torch.Generator().manual_seed(0)
    steps = []
    for e in range(n):
        done = torch.zeros(T, 1, dtype=torch.bool)
        done[-1] = True
        ag = torch.randn(T, 2, generator=g)
        steps.append(
            TensorDict(
                {
                    "observation": torch.randn(T, 4, generator=g),
                    "subgoal": torch.randn(T, 2, generator=g) + 10.0 * e,  # the behaviour subgoals
                    "action": torch.rand(T, 2, generator=g) * 2 - 1,
                    "next": {
                        "observation": torch.randn(T, 4, generator=g),
                        "achieved_goal": ag,
                        "subgoal": torch.randn(T, 2, generator=g),
                        "reward": -torch.ones(T, 1),
                        "guide_reward": torch.rand(T, 1, generator=g),
                        "done": done,
                        "terminated": done.clone(),
                        "truncated": torch.zeros(T, 1, dtype=torch.bool),
                    },
                },
                [T],
            )
        )
    rb = HindsightReplayBuffer(storage=LazyTensorStorage(1000), batch_size=64, threshold=0.5)
    for ep in steps:
        rb.extend(ep)
    stored = torch.cat(steps)["subgoal"]
    loss = _loss(guide_coef=1.0)
    seen = _recording_guide(loss)
    batch = rb.sample()
    assert (batch["subgoal"] != stored[batch["index"]]).any(-1).float().mean() > 0.6  # relabelled rows
    loss(batch)
    assert len(seen) == 2  # the guide loss and the actor's guide term
    for inputs in seen:
        assert torch.equal(inputs[2], stored[batch["index"]])


def test_the_guiding_critic_recovers_r_g_as_a_function_of_the_behaviour_subgoal():
    """r_g = f(s, g_b) with g_b hidden behind relabelled goals: Q_g fitted by the guide loss recovers f."""
    g = torch.Generator().manual_seed(0)
    n = 512
    batch = _batch(n)
    s, gb = batch["observation"], torch.randn(n, 2, generator=g)
    batch["behavior_subgoal"] = gb
    batch["subgoal"] = torch.randn(n, 2, generator=g)  # relabelled goals carry no information on r_g
    f = lambda s, gb: torch.tanh(s[:, 0] - 2 * gb[:, 1] + gb[:, 0] * s[:, 1]).unsqueeze(-1)  # noqa: E731
    batch["next", "guide_reward"] = f(s, gb)
    torch.manual_seed(0)
    cfg = LowLevelConfig(hidden=64, depth=2)
    loss = GuidedSACLoss(*make_low_level_networks(4, 2, SPEC, cfg), action_spec=SPEC)
    opt = torch.optim.Adam(loss.guide_network_params.values(True, True), lr=3e-3)
    for _ in range(400):
        opt.zero_grad()
        loss.guide_loss(batch)[0].backward()
        opt.step()
    test = _batch(256)
    test["behavior_subgoal"] = torch.randn(256, 2, generator=g)
    test["subgoal"] = torch.randn(256, 2, generator=g)
    target = f(test["observation"], test["behavior_subgoal"]).squeeze(-1)
    with torch.no_grad():
        pred = loss._guide_value(test, loss.guide_network_params)
    mse, var = (pred - target).pow(2).mean().item(), target.var().item()
    assert mse < 0.15 * var, (mse, var)  # on the relabelled goal it cannot beat the variance much


def test_the_guide_term_scores_the_mean_action_for_the_behaviour_subgoal():
    loss = _loss(guide_coef=1.0)
    batch = _batch()
    seen = _recording_guide(loss)
    loss.actor_loss(batch)
    loc, _ = loss.actor_network.module[0].module(batch["observation"], batch["behavior_subgoal"])
    torch.testing.assert_close(seen[0][1], torch.tanh(loc).detach())  # a_b
    torch.testing.assert_close(seen[0][2], batch["behavior_subgoal"])  # g_b
    # the term depends on g_b, and only through the actor when c > 0
    other = batch.clone()
    other["behavior_subgoal"] = other["behavior_subgoal"] + 1.0
    torch.manual_seed(0)
    a = loss.actor_loss(batch)[0]
    torch.manual_seed(0)
    assert not torch.allclose(a, loss.actor_loss(other)[0])
    loss.guide_coef_constant = 0.0
    torch.manual_seed(0)
    a = loss.actor_loss(batch)[0]
    torch.manual_seed(0)
    assert torch.allclose(a, loss.actor_loss(other)[0])


def test_a_guiding_critic_on_the_relabelled_goal_is_refused():
    actor, qnet, _ = make_low_level_networks(4, 2, SPEC, LowLevelConfig(hidden=16, depth=2))
    _, _, wrong = make_low_level_networks(4, 2, SPEC, LowLevelConfig(hidden=16, depth=2), behavior_goal_key="subgoal")
    with pytest.raises(ValueError, match="behaviour subgoal"):
        GuidedSACLoss(actor, qnet, wrong, action_spec=SPEC)
    loss = _loss()
    with pytest.raises(ValueError, match="behaviour subgoal"):
        loss.set_keys(behavior_goal="subgoal")


def test_learner_update_and_bad_config():
    cfg = LowLevelConfig(hidden=16, depth=2)
    learner = make_online_learner(*make_low_level_networks(4, 2, SPEC, cfg), cfg)
    before = [p.clone() for p in learner.loss.qvalue_network_params.values(True, True)]
    target_before = [p.clone() for p in learner.loss.target_qvalue_network_params.values(True, True)]
    m = learner.update(_batch())
    assert learner.updates == 1 and int(learner.loss.num_updates) == 1 and "loss_qvalue" in m
    after = list(learner.loss.qvalue_network_params.values(True, True))
    assert any(not torch.equal(a, b) for a, b in zip(after, before))
    # the Polyak target moved, by a small step
    target_after = list(learner.loss.target_qvalue_network_params.values(True, True))
    assert any(not torch.equal(a, b) for a, b in zip(target_after, target_before))
    with pytest.raises(ValueError, match="low_level.hidden"):
        LowLevelConfig(hidden=0)
    with pytest.raises(ValueError, match="guide_coef_min"):
        _loss(guide_coef_min=1.5)


@pytest.mark.parametrize("loc_shift", [0.0, 20.0])
@pytest.mark.parametrize("bounds", [None, (-2.0, 3.0)])
def test_tanh_normal_rsample_is_torchrls_tanh_normal(loc_shift, bounds):
    """Same action, log-probability and gradients as TanhNormal.rsample_and_log_prob, saturated tanh included."""
    low, high = (None, None) if bounds is None else (torch.full((3,), bounds[0]), torch.full((3,), bounds[1]))
    results = []
    for ours in (True, False):
        g = torch.Generator().manual_seed(0)
        loc = (torch.randn(64, 3, generator=g) * 3 + loc_shift).requires_grad_()
        scale = (torch.rand(64, 3, generator=g) + 0.05).requires_grad_()
        torch.manual_seed(1)
        if ours:
            action, log_prob = tanh_normal_rsample(loc, scale, low, high)
        else:
            kw = {} if bounds is None else {"low": low, "high": high}
            action, log_prob = TanhNormal(loc, scale, **kw).rsample_and_log_prob()
        w = torch.linspace(-1, 1, 64)
        grads = torch.autograd.grad((action.sum(-1) * w).sum() + (log_prob * w).sum(), [loc, scale])
        results.append((action, log_prob, *grads))
    assert results[0][0].shape == (64, 3) and results[0][1].shape == (64,)
    if bounds is not None:
        assert results[0][0].min() >= bounds[0] and results[0][0].max() <= bounds[1]
    for a, b in zip(*results):
        torch.testing.assert_close(a, b, atol=1e-5, rtol=1e-5)


def _loss_pair(spec, **kw):
    """Two identical GuidedSACLosses: one calling its actor leanly, one SACLoss's way (the distribution)."""
    losses = []
    for lean in (True, False):
        torch.manual_seed(0)
        actor, qnet, guide = make_low_level_networks(4, 2, spec, LowLevelConfig(hidden=16, depth=2))
        loss = GuidedSACLoss(actor, qnet, guide, action_spec=spec, guide_coef=0.5, **kw)
        loss.make_value_estimator(gamma=0.99)
        assert loss._lean_actor is not None  # make_low_level_networks' actor qualifies
        if not lean:
            loss._lean_actor = None  # SACLoss's way: parameters swapped in, TanhNormal built and drawn
        losses.append(loss)
    return losses


@pytest.mark.parametrize("bounds", [(-1.0, 1.0), (-2.0, 3.0)])
def test_lean_actor_and_target_paths_equal_sacloss_paths(bounds):
    """Losses and the gradients of every network are the same on both paths (same random state)."""
    spec = Bounded(bounds[0], bounds[1], shape=(2,))
    batch = _batch(32)
    batch["next", "terminated"][:5] = True  # the target's (1 - terminated) mask
    results = []
    for loss in _loss_pair(spec):
        torch.manual_seed(1)
        out = loss(batch.clone())
        total = out["loss_actor"] + out["loss_qvalue"] + out["loss_guide"]
        leaves = [
            p
            for params in (loss.actor_network_params, loss.qvalue_network_params, loss.guide_network_params)
            for p in params.values(True, True)
            if p.requires_grad
        ]
        results.append(
            (
                out.select("loss_actor", "loss_qvalue", "loss_guide", "q_mean").to_dict(),
                torch.autograd.grad(total, leaves),
            )
        )
    torch.testing.assert_close(results[0][0], results[1][0], atol=1e-5, rtol=1e-5)
    assert len(results[0][1]) == len(results[1][1]) > 10
    for a, b in zip(results[0][1], results[1][1]):
        torch.testing.assert_close(a, b, atol=1e-5, rtol=1e-4)


def test_lean_paths_follow_loaded_parameters():
    """After load_state_dict (a resume) the lean paths read the loaded weights, not stale copies."""
    lean, _ = _loss_pair(SPEC)
    batch = _batch(16)
    lean(batch.clone())  # fills the loss's caches of detached parameters
    other, _ = _loss_pair(SPEC)
    with torch.no_grad():
        for p in other.parameters():
            p.add_(0.1)
    lean.load_state_dict(other.state_dict())
    torch.manual_seed(3)
    a = lean(batch.clone())
    torch.manual_seed(3)
    b = other(batch.clone())
    for key in ("loss_actor", "loss_qvalue", "loss_guide", "guide_q_mean"):
        torch.testing.assert_close(a[key], b[key], atol=1e-6, rtol=1e-6)


def test_other_actors_fall_back_to_sacloss():
    actor, qnet, guide = make_low_level_networks(4, 2, SPEC, LowLevelConfig(hidden=16, depth=2))
    actor.module[-1].distribution_kwargs["tanh_loc"] = True  # a TanhNormal option the lean path does not do
    loss = GuidedSACLoss(actor, qnet, guide, action_spec=SPEC)
    loss.make_value_estimator(gamma=0.99)
    assert loss._lean_actor is None
    out = loss(_batch())
    assert torch.isfinite(out["loss_actor"]) and torch.isfinite(out["loss_qvalue"])
    with pytest.raises(ValueError, match="lean actor"):
        loss.actor_rsample(_batch(), loss.actor_network_params.clone())
