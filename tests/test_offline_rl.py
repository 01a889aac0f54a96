"""The offline-to-online baselines' losses: hand-computed values, gradient routing, errors."""

import math

import pytest
import torch
from conftest import goal_batch as _batch
from tensordict.nn import TensorDictModule
from torch import nn
from torchrl.data import Bounded
from torchrl.modules import TanhNormal

from torchrl_egrpo.modules.low_level import LowLevelConfig, make_low_level_networks
from torchrl_egrpo.objectives.awac import AWACLoss
from torchrl_egrpo.objectives.cql import CalQLLoss, CQLLoss
from torchrl_egrpo.objectives.ensemble_sac import tanh_normal_log_prob
from torchrl_egrpo.objectives.iql import GoalIQLLoss

SPEC = Bounded(-1.0, 1.0, shape=(2,))


class ActionSumQ(nn.Module):
    """Q(s, a, g) = k * sum(a) + m * s_0 + c: a critic whose values are known by hand."""

    def __init__(self, k=1.0, c=0.0, m=0.0):
        super().__init__()
        self.k, self.c = nn.Parameter(torch.tensor(float(k))), nn.Parameter(torch.tensor(float(c)))
        self.m = nn.Parameter(torch.tensor(float(m)))

    def forward(self, obs, action, goal):
        return self.k * action.sum(-1, keepdim=True) + self.m * obs[..., :1] + self.c + 0 * goal[..., :1]


def _actor():
    actor, qnet, _ = make_low_level_networks(4, 2, SPEC, LowLevelConfig(hidden=16, depth=2))
    return actor, qnet


def _hand_q(k=1.0, c=0.0, m=0.0):
    return TensorDictModule(
        ActionSumQ(k, c, m), in_keys=["observation", "action", "subgoal"], out_keys=["state_action_value"]
    )


def test_tanh_normal_log_prob_is_torchrls():
    loc, scale = torch.randn(64, 2), torch.rand(64, 2) + 0.1
    low, high = torch.tensor([-1.0, -2.0]), torch.tensor([1.0, 3.0])
    dist = TanhNormal(loc, scale, low=low, high=high)
    action = dist.sample()
    assert torch.allclose(tanh_normal_log_prob(action, loc, scale, low, high), dist.log_prob(action), atol=1e-4)
    unit = TanhNormal(loc, scale)
    a = unit.sample()
    assert torch.allclose(tanh_normal_log_prob(a, loc, scale), unit.log_prob(a), atol=1e-4)
    assert torch.isfinite(tanh_normal_log_prob(torch.ones(3, 2), loc[:3], scale[:3])).all()  # on the bound


def test_awac_backup_has_no_entropy_and_weights_are_the_clipped_exponentiated_advantage():
    actor, _ = _actor()
    k, c, lam = 2.0, -3.0, 0.5
    loss = AWACLoss(actor, _hand_q(k, c), lam=lam, max_weight=20.0, action_spec=SPEC, alpha_init=0.7)
    loss.make_value_estimator(gamma=0.9)
    td = _batch()
    # y = r + gamma (1 - d) min Q'(s', a'): with Q' = k sum(a') + c, a' the actor's draw at s'
    torch.manual_seed(1)
    y = loss._compute_target_v2(td.clone())
    torch.manual_seed(1)
    a_next, _ = loss.actor_rsample(td.get("next"))
    expect = td["next", "reward"].squeeze(-1) + 0.9 * (~td["next", "done"]).squeeze(-1) * (k * a_next.sum(-1) + c)
    assert torch.allclose(y, expect, atol=1e-5)
    # w = min(exp((Q(s, a) - Q(s, a_pi)) / lambda), w_max)
    torch.manual_seed(2)
    w, _ = loss.advantage_weights(td)
    torch.manual_seed(2)
    a_pi, _ = loss.actor_rsample(td)
    hand = torch.exp(k * (td["action"].sum(-1) - a_pi.sum(-1)) / lam).clamp_max(20.0)
    assert torch.allclose(w, hand, rtol=1e-4) and (w == 20.0).any() and (w < 1).any()
    # the actor's loss: -mean(w log pi(a | s, g)) of the batch's own actions
    torch.manual_seed(2)
    loss_actor, _ = loss.actor_loss(td)
    loc, scale = actor.module[0](td)["loc"], actor.module[0](td)["scale"]
    expect = -(hand * tanh_normal_log_prob(td["action"], loc, scale)).mean()
    assert loss_actor.item() == pytest.approx(expect.item(), rel=1e-4)


def _grads(params):
    return [p.grad for p in params.values(True, True)]


def test_awac_gradients_reach_only_their_own_networks():
    def fresh():
        actor, qnet = _actor()
        loss = AWACLoss(actor, qnet, action_spec=SPEC)
        loss.make_value_estimator(gamma=0.99)
        return loss

    loss = fresh()
    out = loss(_batch())
    out["loss_actor"].backward()
    assert all(g is None or g.abs().sum() == 0 for g in _grads(loss.qvalue_network_params))  # w is detached
    assert any(g is not None and g.abs().sum() > 0 for g in _grads(loss.actor_network_params))
    assert 0 < out["awac_weight_mean"] <= out["awac_weight_max"] <= 100
    loss = fresh()
    loss(_batch())["loss_qvalue"].backward()
    assert any(g is not None and g.abs().sum() > 0 for g in _grads(loss.qvalue_network_params))
    assert all(g is None for g in _grads(loss.actor_network_params))  # the backup's a' is detached
    assert all(g is None for g in _grads(loss.target_qvalue_network_params))


def test_awac_rejects_bad_settings():
    actor, qnet = _actor()
    with pytest.raises(ValueError, match="lambda and max_weight"):
        AWACLoss(actor, qnet, lam=0.0, action_spec=SPEC)


class ConstV(nn.Module):
    def __init__(self, c):
        super().__init__()
        self.c = nn.Parameter(torch.tensor(float(c)))

    def forward(self, obs, goal):
        return self.c + 0 * obs[..., :1] + 0 * goal[..., :1]


def _value(c):
    return TensorDictModule(ConstV(c), in_keys=["observation", "subgoal"], out_keys=["state_value"])


def test_iql_losses_on_hand_values():
    actor, _ = _actor()
    k, c, v, tau, beta = 1.5, -2.0, -1.0, 0.9, 3.0
    loss = GoalIQLLoss(actor, _hand_q(k, c), _value(v), expectile=tau, temperature=beta)
    loss.make_value_estimator(gamma=0.9)
    td = _batch(64)
    out = loss(td.clone())
    q = k * td["action"].sum(-1) + c
    diff = q - v
    expect_v = (torch.where(diff > 0, tau, 1 - tau) * diff**2).mean()
    assert out["loss_value"].item() == pytest.approx(expect_v.item(), rel=1e-5)
    y = td["next", "reward"].squeeze(-1) + 0.9 * (~td["next", "terminated"]).squeeze(-1) * v
    assert out["loss_qvalue"].item() == pytest.approx((2 * (q - y) ** 2).mean().item(), rel=1e-5)  # both heads
    loc, scale = actor.module[0](td)["loc"], actor.module[0](td)["scale"]
    weights = torch.exp(beta * diff).clamp_max(100.0)
    expect_pi = -(weights * tanh_normal_log_prob(td["action"], loc, scale)).mean()
    assert out["loss_actor"].item() == pytest.approx(expect_pi.item(), rel=1e-4)
    assert (weights == 100).any() and (weights < 1).any()  # both ends of the weights are exercised


def test_iql_at_zero_temperature_is_behaviour_cloning():
    actor, _ = _actor()
    td = _batch(64)
    loc, scale = actor.module[0](td)["loc"], actor.module[0](td)["scale"]
    nll = -tanh_normal_log_prob(td["action"], loc, scale).mean()
    loss = GoalIQLLoss(actor, _hand_q(1.5, -2.0), _value(-1.0), temperature=0.0)  # hand networks: vmap, to_module
    loss.make_value_estimator(gamma=0.9)
    assert loss(td.clone())["loss_actor"].item() == pytest.approx(nll.item(), rel=1e-4)  # every weight 1
    with pytest.raises(ValueError, match="temperature >= 0"):
        GoalIQLLoss(actor, _hand_q(1.5, -2.0), _value(-1.0), temperature=-1.0)


def test_iql_needs_the_goal_under_next_and_q_inputs_the_actor_has():
    actor, qnet = _actor()
    loss = GoalIQLLoss(actor, qnet, _value(0.0))
    td = _batch()
    del td["next", "subgoal"]
    with pytest.raises(KeyError, match="next"):
        loss(td)
    other = TensorDictModule(ActionSumQ(), in_keys=["observation", "action", "other"], out_keys=["state_action_value"])
    with pytest.raises(ValueError, match="other"):
        GoalIQLLoss(actor, other, _value(0.0))
    with pytest.raises(ValueError, match="expectile"):
        GoalIQLLoss(actor, qnet, _value(0.0), expectile=1.0)


def _hand_q_of(td, action, k, c, m):
    return k * action.sum(-1) + m * td["observation"][..., 0] + c


def _cql(cls=CQLLoss, k=1.0, c=0.0, m=0.5, **kw):
    actor, _ = _actor()
    loss = cls(actor, _hand_q(k, c, m), action_spec=SPEC, **{"num_actions": 3, **kw})
    loss.make_value_estimator(gamma=0.9)
    return loss, actor


def _hand_gap(loss, td, k, c, m, seed, bound=None):
    """The regulariser's gap by hand: the same draws (seed), every action scored at s."""
    n, b = loss.num_actions, td.shape[0]
    torch.manual_seed(seed)
    rep, rep_next = loss._repeat(td), loss._repeat(td.get("next"))
    a_cur, lp_cur = loss.actor_rsample(rep)
    a_next, lp_next = loss.actor_rsample(rep_next)
    a_rand = -1 + 2 * torch.rand_like(a_cur)
    q = lambda a: _hand_q_of(rep, a, k, c, m).view(n, b)  # noqa: E731  (at s: rep holds s's rows)
    lift = (lambda x: torch.maximum(x, bound)) if bound is not None else (lambda x: x)  # noqa: E731
    cat = torch.cat([q(a_rand) + 2 * math.log(2.0), lift(q(a_next)) - lp_next.view(n, b),
                     lift(q(a_cur)) - lp_cur.view(n, b)])
    return (torch.logsumexp(cat, 0) - _hand_q_of(td, td["action"], k, c, m)).clamp_min(-200.0)


def test_cql_regularizer_scores_every_action_at_s_over_all_3n():
    k, c, m, alpha = 1.0, 0.5, 0.7, 5.0
    loss, _ = _cql(k=k, c=c, m=m, cql_alpha=alpha, lagrange=False)
    td = _batch(8)
    q_data = loss.critic_values(td, td["action"], loss.qvalue_network_params)
    torch.manual_seed(3)
    reg, info = loss.regularizer(td, q_data)
    gap = _hand_gap(loss, td, k, c, m, seed=3)
    assert reg.item() == pytest.approx((alpha * 2 * gap).mean().item(), rel=1e-5)  # two heads
    assert info["cql_gap"].item() == pytest.approx(gap.mean().item(), rel=1e-5)
    # the gap is clipped below at clip_min
    low, _ = _cql(k=k, c=c + 1000.0, m=m, lagrange=False, clip_min=-2.0)
    q_low = low.critic_values(td, td["action"], low.qvalue_network_params) + 1000.0  # data far above the rest
    assert low.regularizer(td, q_low)[1]["cql_gap"].item() == pytest.approx(-2.0)


def test_cal_ql_bounds_the_policys_q_below_and_needs_the_bound():
    k, c, m = 1.0, 0.0, 0.0
    loss, _ = _cql(CalQLLoss, k=k, c=c, m=m, lagrange=False, cql_alpha=1.0)
    td = _batch(8)
    td["return_lower_bound"] = torch.linspace(-5.0, 5.0, 8).unsqueeze(-1)  # above Q for some rows only
    q_data = loss.critic_values(td, td["action"], loss.qvalue_network_params)
    torch.manual_seed(4)
    reg, _ = loss.regularizer(td, q_data)
    gap = _hand_gap(loss, td, k, c, m, seed=4, bound=td["return_lower_bound"].view(1, -1))
    assert reg.item() == pytest.approx((2 * gap).mean().item(), rel=1e-5)
    plain, _ = _cql(k=k, c=c, m=m, lagrange=False, cql_alpha=1.0)
    torch.manual_seed(4)
    assert plain.regularizer(td, q_data)[0] < reg  # the bound only raises the policy's Q
    del td["return_lower_bound"]
    with pytest.raises(KeyError, match="return_lower_bound"):
        loss.regularizer(td, q_data)


def test_cql_rescales_the_reward_and_cal_ql_its_bound_as_the_return_of_the_rescaled_reward():
    g, scale, bias = 0.9, 10.0, 5.0
    loss, _ = _cql(CalQLLoss, reward_scale=scale, reward_bias=bias)
    loss.make_value_estimator(gamma=g)
    # a goal reached (the episode ending) n steps on: rewards -1 (n - 1 times) then 0, rescaled
    for n in (1, 2, 5, 40):
        rewards = [scale * -1.0 + bias] * (n - 1) + [bias]
        direct = sum(r * g**t for t, r in enumerate(rewards))
        bound = -(1 - g ** (n - 1)) / (1 - g)
        assert loss.scaled_bound(torch.tensor(bound)).item() == pytest.approx(direct, rel=1e-5)
    never = loss.scaled_bound(torch.tensor(-1 / (1 - g))).item()
    assert never == pytest.approx((bias - scale) / (1 - g), rel=1e-5)  # -5 every step, forever
    td = _batch(8)
    scaled = loss.scaled_reward(td)
    assert torch.equal(scaled["next", "reward"], scale * td["next", "reward"] + bias)
    assert torch.equal(td["next", "reward"], _batch(8)["next", "reward"])  # the batch itself is left alone
    # the backup sees the rescaled reward: the same loss as a plain CQL on a batch rescaled beforehand
    plain, _ = _cql()
    plain.make_value_estimator(gamma=g)
    plain.load_state_dict(loss.state_dict(), strict=False)
    torch.manual_seed(9)
    y = loss._compute_target_v2(loss.scaled_reward(td))
    torch.manual_seed(9)
    assert torch.allclose(y, plain._compute_target_v2(scaled))
    with pytest.raises(ValueError, match="reward_scale"):
        _cql(reward_scale=0.0)


def test_cql_lagrange_trains_alpha_prime_alone_towards_the_target_gap():
    loss, _ = _cql(cql_alpha=5.0, lagrange=True, target_gap=0.8)
    out = loss(_batch(8))
    gap = out["cql_gap"].item()
    assert out["alpha_prime"].item() == pytest.approx(1.0)  # log alpha' starts at 0
    assert out["loss_alpha_prime"].item() == pytest.approx(-5.0 * (gap - 0.8), rel=1e-5)
    (grad,) = torch.autograd.grad(out["loss_alpha_prime"], [loss.log_alpha_prime], retain_graph=True)
    assert (grad < 0) == (gap > 0.8)  # gradient descent raises alpha' while the gap is above its target
    critic = list(loss.qvalue_network_params.flatten_keys().values())
    grads = torch.autograd.grad(out["loss_alpha_prime"], critic, allow_unused=True)
    assert all(g is None or not g.any() for g in grads)  # the gap is detached in alpha''s loss
    assert any(g["params"][0] is loss.log_alpha_prime for g in loss.param_groups(1e-4, 3e-4))


def test_cql_max_target_backup_takes_the_best_of_n_next_actions_without_entropy():
    k, c, m = 2.0, -1.0, 0.3
    loss, _ = _cql(k=k, c=c, m=m)
    td = _batch(8)
    torch.manual_seed(5)
    y = loss._compute_target_v2(td)
    torch.manual_seed(5)
    rep = loss._repeat(td.get("next"))
    a, _ = loss.actor_rsample(rep)
    best = _hand_q_of(rep, a, k, c, m).view(3, 8).max(0)[0]
    expect = td["next", "reward"].squeeze(-1) + 0.9 * (~td["next", "done"]).squeeze(-1) * best
    assert torch.allclose(y, expect, atol=1e-5)
    with pytest.raises(ValueError, match="num_actions"):
        _cql(num_actions=0)


class ConstActor(nn.Module):
    def __init__(self, action):
        super().__init__()
        self.register_buffer("a", torch.as_tensor(action, dtype=torch.float32))

    def forward(self, obs, goal):
        return self.a.expand(*obs.shape[:-1], -1)


def _const_actor(action):
    return TensorDictModule(ConstActor(action), in_keys=["observation", "subgoal"], out_keys=["action"])


def test_pex_picks_between_its_two_policies_by_the_softmax_of_their_values():
    from torchrl.envs.utils import ExplorationType, set_exploration_type

    from torchrl_egrpo.objectives.pex import PEXLoss, PolicyExpansion

    actor, _ = _actor()
    k, alpha = 1.0, 2.0
    loss = PEXLoss(actor, _hand_q(k, 0.0), _value(0.0), inv_temperature=alpha)
    a_off, a_on = torch.tensor([0.1, 0.1]), torch.tensor([0.3, 0.2])  # Q = 0.2 and 0.5
    pex = PolicyExpansion(_const_actor(a_off), _const_actor(a_on), loss.__dict__["qvalue_network"],
                          loss.qvalue_network_params, alpha, generator=torch.Generator().manual_seed(0))
    td = _batch(4000)
    p_on = torch.softmax(alpha * torch.tensor([0.2, 0.5]), 0)[1]
    probs = pex.choice_probs(td, a_off.expand(4000, 2), a_on.expand(4000, 2))
    assert torch.allclose(probs[:, 1], p_on.expand(4000), atol=1e-5)
    with set_exploration_type(ExplorationType.RANDOM):
        out = pex(td.clone())
    picked_on = out["pex_choice"].squeeze(-1) == 1
    assert picked_on.float().mean().item() == pytest.approx(p_on.item(), abs=0.03)
    assert torch.equal(out["action"][picked_on], a_on.expand(int(picked_on.sum()), 2))
    with set_exploration_type(ExplorationType.DETERMINISTIC):
        evaluated = pex(td.clone())["pex_choice"].squeeze(-1) == 1
    # an evaluation is epsilon-greedy at 0.1: the better-valued one, the softmax's draw on a tenth of the rows
    assert evaluated.float().mean().item() == pytest.approx(0.9 + 0.1 * p_on.item(), abs=0.02)
    pex.eval_epsilon = 0.0
    with set_exploration_type(ExplorationType.DETERMINISTIC):
        assert (pex(td.clone())["pex_choice"] == 1).all()


def _pex(k=1.0, c=0.0, v=0.0):
    from torchrl_egrpo.objectives.pex import PEXLoss

    torch.manual_seed(0)
    actor, _ = _actor()
    loss = PEXLoss(actor, _hand_q(k, c), _value(v))
    loss.make_value_estimator(gamma=0.9)
    for p in actor.parameters():  # a trained-looking pi_off whose modes differ from row to row
        p.data.normal_(0.0, 0.5)
    loss.start_online()
    return loss


def test_pex_acts_with_pi_off_s_mode_and_pi_on_s_sample_and_evaluates_pi_on_s_mode():
    from torchrl.envs.utils import ExplorationType, set_exploration_type

    loss = _pex()
    pex, td = loss.acting_policy, _batch(400)
    with set_exploration_type(ExplorationType.DETERMINISTIC):
        mode_off = loss.offline_actor(td.clone())["action"]
        mode_on = loss.actor_network(td.clone())["action"]
    with set_exploration_type(ExplorationType.RANDOM):
        out = pex(td.clone())
    on = out["pex_choice"].squeeze(-1) == 1
    assert on.any() and (~on).any()
    assert torch.allclose(out["action"][~on], mode_off[~on])  # pi_off: its mode, also when collecting
    assert not torch.allclose(out["action"][on], mode_on[on], atol=1e-3)  # pi_on: a sample
    pex.eval_epsilon = 0.0
    with set_exploration_type(ExplorationType.DETERMINISTIC):
        out = pex(td.clone())
    on = out["pex_choice"].squeeze(-1) == 1
    assert torch.allclose(out["action"][on], mode_on[on]) and torch.allclose(out["action"][~on], mode_off[~on])


def test_pex_online_regresses_pi_on_onto_the_policy_set_s_own_actions():
    from torchrl.envs.utils import ExplorationType, set_exploration_type

    k, c, v = 2.0, 0.5, -1.0
    loss = _pex(k, c, v)
    td = _batch(64)
    q_target, value = torch.zeros(64), torch.full((64,), v)
    torch.manual_seed(7)
    action, advantage = loss.regression_targets(td, q_target, value)
    torch.manual_seed(7)
    with set_exploration_type(ExplorationType.RANDOM):
        drawn = loss.acting_policy(td.clone())["action"]
    assert torch.equal(action, drawn) and not torch.allclose(action, td["action"])
    # advantage: the target critics' minimum at the policy set's action (Q = k sum(a) + c) minus V
    assert torch.allclose(advantage, k * action.sum(-1) + c - v, atol=1e-5)
    out = loss(td)
    pi_on = [p for p in loss.actor_network_params.flatten_keys().values() if p.requires_grad]
    grads = torch.autograd.grad(out["loss_actor"], pi_on, allow_unused=True)
    assert any(g is not None and g.abs().sum() > 0 for g in grads)  # pi_on learns; pi_off stays frozen
    assert not any(p.requires_grad for p in loss.offline_actor.parameters())


def test_pex_expansion_freezes_the_trained_actor_and_starts_a_new_one_once():
    from torchrl_egrpo.learners.online import offline_rl_learner
    from torchrl_egrpo.modules.low_level import make_state_value_network
    from torchrl_egrpo.objectives.pex import PEXLoss, PolicyExpansion

    cfg = LowLevelConfig(hidden=16, depth=2)
    actor, qnet, _ = make_low_level_networks(4, 2, SPEC, cfg)
    learner = offline_rl_learner(PEXLoss(actor, qnet, make_state_value_network(4, 2, cfg)), cfg)
    for _ in range(3):
        learner.update(_batch(32))
    trained = {k: v.clone() for k, v in actor.state_dict().items()}
    assert learner.actor is actor  # before the expansion the actor acts
    learner.start_online()
    off = learner.loss.offline_actor.state_dict()
    assert all(torch.equal(off[k], trained[k]) for k in trained)
    changed = [k for k, v in actor.state_dict().items() if not torch.equal(v, trained[k])]
    assert any("weight" in k for k in changed) and not any(".loc" in k or ".scale" in k for k in changed)
    assert all(p not in learner.optim.state for p in actor.parameters())  # fresh Adam moments for pi_on
    assert isinstance(learner.actor, PolicyExpansion)
    learner.update(_batch(32))
    assert all(torch.equal(v, off[k]) for k, v in learner.loss.offline_actor.state_dict().items())  # frozen
    learner.start_online()  # once: a resumed run's loss is already expanded
    assert torch.equal(learner.loss.offline_actor.state_dict()[next(iter(off))], off[next(iter(off))])


def test_pex_before_its_expansion_has_iql_s_state_so_the_two_share_an_offline_phase():
    from torchrl_egrpo.learners.online import offline_rl_learner
    from torchrl_egrpo.modules.low_level import make_state_value_network
    from torchrl_egrpo.objectives.iql import GoalIQLLoss
    from torchrl_egrpo.objectives.pex import PEXLoss

    cfg = LowLevelConfig(hidden=16, depth=2)

    def learner(loss_cls, seed):
        torch.manual_seed(seed)
        actor, qnet, _ = make_low_level_networks(4, 2, SPEC, cfg)
        return offline_rl_learner(loss_cls(actor, qnet, make_state_value_network(4, 2, cfg)), cfg)

    iql, pex = learner(GoalIQLLoss, 0), learner(PEXLoss, 1)
    for _ in range(2):
        iql.update(_batch(32))
    state = iql.state_dict()
    assert pex.state_dict()["loss"].keys() == state["loss"].keys()  # pi_off and the flag only once expanded
    pex.load_state_dict(state)  # an IQL phase continues as PEX's
    assert all(torch.equal(v, state["loss"][k]) for k, v in pex.state_dict()["loss"].items())
    pex.update(_batch(32))
    learner(GoalIQLLoss, 2).load_state_dict(pex.state_dict())  # and a PEX-written phase as IQL's
    pex.start_online()
    expanded = pex.state_dict()
    assert any(k.startswith("offline_actor.") for k in expanded["loss"]) and bool(expanded["loss"]["expanded"])
    again = learner(PEXLoss, 3)
    again.load_state_dict(expanded)  # a resumed online run: expanded, with its pi_off
    assert bool(again.loss.expanded)
    assert all(torch.equal(v, expanded["loss"][k]) for k, v in again.state_dict()["loss"].items())
    with pytest.raises(RuntimeError, match="Missing key"):
        learner(GoalIQLLoss, 4).load_state_dict(
            {**state, "loss": {k: v for k, v in state["loss"].items() if "value" not in k}}
        )


def test_the_offline_phase_s_identity_is_the_phase_s_loss_and_settings():
    from torchrl_egrpo.runs.identity import offline_rl_identity

    def config(name, **algo):
        settings = {"expectile": 0.9, "temperature": 10.0, **algo.pop("settings", {})}
        return {"seed": 0, "algo": {"name": name, "learner": name, "prior": "actions", "settings": settings, **algo}}

    iql = offline_rl_identity(config("iql", offline_ratio="proportional"))
    pex = offline_rl_identity(config("pex", offline_phase="iql", offline_ratio=0.5, settings={"inv_temperature": 10.0}))
    assert pex == iql  # the mix of the online batches and PEX's choice act online only
    assert offline_rl_identity(config("pex", settings={"inv_temperature": 3.0})) == iql  # without offline_phase
    assert offline_rl_identity(config("iql", settings={"expectile": 0.8})) != iql
    spot = offline_rl_identity(config("spot", settings={"lam": 0.05, "lambda_floor": 0.2, "online_gamma": 0.995}))
    # SPOT's cooling floor, its acting noise and its online discount act online only; lambda acts offline too
    assert offline_rl_identity(config("spot", settings={"lam": 0.05, "lambda_floor": 1.0, "exploration_noise": 0.3,
                                                        "online_gamma": None})) == spot
    assert offline_rl_identity(config("spot", settings={"lam": 0.1, "lambda_floor": 0.2})) != spot
    assert offline_rl_identity(config("awac")) != iql and offline_rl_identity(config("cal_ql")) != offline_rl_identity(
        config("cql")
    )


def _spot(lam=0.5, density_updates=2, policy_delay=2, q=None):
    from torchrl_egrpo.modules.baselines import ActionVAE, make_deterministic_actor
    from torchrl_egrpo.objectives.spot import SPOTLoss

    actor = make_deterministic_actor(4, 2, SPEC, hidden=16, depth=2)
    vae = ActionVAE(4, 2, 2, hidden=16)
    loss = SPOTLoss(actor, q if q is not None else _hand_q(1.0, 0.0, 0.5), vae, action_spec=SPEC, lam=lam,
                    density_updates=density_updates, policy_delay=policy_delay)
    loss.make_value_estimator(gamma=0.9)
    return loss, actor, vae


def test_spot_neg_elbo_and_actor_loss_on_hand_values():
    loss, actor, vae = _spot(lam=0.5, density_updates=0)
    td = _batch(16)
    obs, goal, a = td["observation"], td["subgoal"], td["action"]
    torch.manual_seed(7)
    neg = vae.neg_elbo(obs, goal, a)
    torch.manual_seed(7)
    mean, log_std = vae.encoder(obs, goal, a).chunk(2, -1)
    std = log_std.clamp(-4, 15).exp()
    recon = torch.tanh(vae.decoder(obs, goal, mean + std * torch.randn_like(std)))
    kl = -0.5 * (1 + 2 * std.log() - mean**2 - std**2).mean(-1)
    assert torch.allclose(neg, (recon - a).pow(2).mean(-1) + 0.5 * kl, atol=1e-6)
    # -Q_1 / mean|Q_1| + lambda * (-ELBO) at the actor's action, Q = sum(a) + 0.5 s_0
    torch.manual_seed(8)
    loss_actor, info = loss.actor_loss(td)
    pi = actor(td.clone())["action"]
    q = pi.sum(-1) + 0.5 * obs[:, 0]
    torch.manual_seed(8)
    penalty = vae.neg_elbo(obs, goal, pi)
    assert loss_actor.item() == pytest.approx((-q / q.abs().mean() + 0.5 * penalty).mean().item(), rel=1e-5)
    assert info["spot_penalty"].item() == pytest.approx(penalty.mean().item(), rel=1e-5)


def test_spot_trains_its_density_model_first_then_delays_the_actor_and_cools_lambda():
    from torchrl_egrpo.learners.online import offline_rl_learner
    from torchrl_egrpo.objectives.spot import SPOTLoss

    cfg = LowLevelConfig(hidden=16, depth=2)
    loss, actor, vae = _spot(lam=0.4, density_updates=2, policy_delay=2)
    spot = SPOTLoss(actor, loss.qvalue_network, vae, action_spec=SPEC, lam=0.4, density_updates=2, policy_delay=2)
    learner = offline_rl_learner(spot, cfg)
    loss = learner.loss
    target = loss.target_qvalue_network_params.clone()
    keys = []
    for _ in range(6):
        keys.append(sorted(k for k in learner.update(_batch(32)) if k.startswith("loss_")))
        if len(keys) == 2:  # the density phase is over: the VAE is frozen from here on
            assert not any(p.requires_grad for p in loss.vae.parameters())
            assert (loss.target_qvalue_network_params == target).all()  # no target step in the density phase
    assert keys[:2] == [["loss_vae"], ["loss_vae"]]
    assert keys[2:] == [["loss_actor", "loss_qvalue"], ["loss_qvalue"]] * 2  # the actor every other update
    assert loss.lam_now == pytest.approx(0.4)  # offline: constant
    loss.start_online(total_updates=10)
    for _ in range(5):
        learner.update(_batch(32))
    assert loss.lam_now == pytest.approx(0.4 * 0.5)
    for _ in range(4):
        learner.update(_batch(32))
    assert loss.lam_now == pytest.approx(0.4 * 0.2)  # floored at 0.2 of lambda
    state = loss.state_dict()
    fresh, _, _ = _spot(lam=0.4, density_updates=2)
    fresh.load_state_dict(state)
    assert int(fresh.updates) == 15 and not any(p.requires_grad for p in fresh.vae.parameters())
    with pytest.raises(ValueError, match="policy_delay"):
        _spot(policy_delay=0)
    with pytest.raises(ValueError, match="online_gamma"):
        SPOTLoss(actor, loss.qvalue_network, vae, action_spec=SPEC, online_gamma=1.0)


@pytest.mark.parametrize("gamma, online", [(0.99, 0.995), (0.999, 0.999)])
def test_spot_goes_online_with_fresh_optimisers_and_its_discount_raised_never_lowered(gamma, online):
    from torchrl_egrpo.learners.online import offline_rl_learner
    from torchrl_egrpo.objectives.spot import SPOTLoss

    cfg = LowLevelConfig(hidden=16, depth=2, gamma=gamma)
    loss, actor, vae = _spot(density_updates=1, policy_delay=1)
    spot = SPOTLoss(actor, loss.qvalue_network, vae, action_spec=SPEC, density_updates=1, policy_delay=1,
                    online_gamma=0.995)
    learner = offline_rl_learner(spot, cfg)
    for _ in range(3):
        learner.update(_batch(32))
    trained = [p for p in (*spot.actor_network_params.flatten_keys().values(),
                           *spot.qvalue_network_params.flatten_keys().values()) if p.requires_grad]
    assert trained and all(p in learner.optim.state for p in trained)
    learner.start_online(10)
    assert not any(p in learner.optim.state for p in trained)  # CORL: new optimisers for actor and critics
    assert float(spot.value_estimator.gamma) == pytest.approx(online)
    learner.update(_batch(32))
    resumed = offline_rl_learner(SPOTLoss(actor, loss.qvalue_network, vae, action_spec=SPEC, density_updates=1,
                                          policy_delay=1, online_gamma=0.995), LowLevelConfig(hidden=16, depth=2))
    resumed.load_state_dict(learner.state_dict())  # a resumed online run keeps the online discount
    assert float(resumed.loss.value_estimator.gamma) == pytest.approx(online)
    state = {id(p): v for p, v in learner.optim.state.items()}
    learner.start_online(10)  # once: the optimisers and the discount are left as they are
    assert {id(p) for p in learner.optim.state} == set(state)


def _learner(kind):
    from torchrl_egrpo.learners.online import offline_rl_learner
    from torchrl_egrpo.modules.baselines import ActionVAE, make_deterministic_actor
    from torchrl_egrpo.modules.low_level import make_state_value_network
    from torchrl_egrpo.objectives import AWACLoss, CalQLLoss, CQLLoss, GoalIQLLoss, PEXLoss, SPOTLoss

    cfg = LowLevelConfig(hidden=16, depth=2, polyak=0.1)
    actor, qnet, _ = make_low_level_networks(4, 2, SPEC, cfg)
    sac_like = dict(action_spec=actor.spec, loss_function="l2")
    if kind in ("iql", "pex"):
        loss = {"iql": GoalIQLLoss, "pex": PEXLoss}[kind](actor, qnet, make_state_value_network(4, 2, cfg))
    elif kind == "spot":
        actor = make_deterministic_actor(4, 2, SPEC, hidden=16, depth=2)
        loss = SPOTLoss(actor, qnet, ActionVAE(4, 2, 2, hidden=16), action_spec=SPEC, policy_delay=1)
    elif kind == "awac":
        loss = AWACLoss(actor, qnet, **sac_like)
    else:
        loss = {"cql": CQLLoss, "cal_ql": CalQLLoss}[kind](actor, qnet, num_actions=2, **sac_like)
    return offline_rl_learner(loss, cfg)


@pytest.mark.parametrize("kind", ["iql", "awac", "cql", "cal_ql", "pex", "spot"])
def test_each_term_trains_only_its_own_networks_and_targets_move_only_by_polyak(kind):
    learner = _learner(kind)
    loss = learner.loss
    td = _batch(32)
    td["return_lower_bound"] = -torch.rand(32, 1)
    out = loss(td.clone())
    groups = {"actor": loss.actor_network_params, "qvalue": loss.qvalue_network_params}
    if getattr(loss, "value_network_params", None) is not None:  # IQL's and PEX's V (SAC's v2 has none)
        groups["value"] = loss.value_network_params
    owner = {"loss_actor": "actor", "loss_qvalue": "qvalue", "loss_value": "value"}
    for term, own in owner.items():
        if term not in out.keys():
            continue
        params = {name: list(g.flatten_keys().values()) for name, g in groups.items()}
        flat = [p for ps in params.values() for p in ps if p.requires_grad]
        grads = dict(zip(map(id, flat), torch.autograd.grad(out[term], flat, allow_unused=True, retain_graph=True)))
        for name, ps in params.items():
            moved = any(grads.get(id(p)) is not None and grads[id(p)].abs().sum() > 0 for p in ps)
            assert moved == (name == own), (term, name)
    # one update: every target moves to (1 - tau) target + tau online, nothing else moves it
    before = loss.target_qvalue_network_params.clone()
    learner.update(td.clone())
    after, online = loss.target_qvalue_network_params, loss.qvalue_network_params
    expect = before.apply(lambda t, o: t + 0.1 * (o - t), online)
    assert all(torch.allclose(a, e, atol=1e-6) for a, e in zip(after.values(True, True), expect.values(True, True)))
