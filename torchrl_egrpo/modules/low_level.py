"""The low-level networks of the online stage: pi_l(a | s, g), Q(s, a, g) and Q_g(s, a, g_b), and their config."""

from __future__ import annotations

import copy
from dataclasses import dataclass

import torch
from tensordict.nn import TensorDictModule
from torchrl.data import TensorSpec
from torchrl.modules import ProbabilisticActor, TanhNormal

from torchrl_egrpo.modules.networks import ConcatMLP, GaussianHead
from torchrl_egrpo.modules.normalization import Normalizer


@dataclass
class LowLevelConfig:
    """The low-level SAC learner (pi_l, Q, Q_g of paper Sec. 4.2, Eqs. 8, 10, 11), set by ``low_level.*`` in
    recipes/conf/train.yaml. Defaults are the official code's; the cpu preset shrinks the nets."""

    hidden: int = 512
    """Width of each hidden layer of the actor and critics (official: 512; ``low_level.hidden``)."""
    depth: int = 3
    """Hidden layers of the actor and critics, each with LayerNorm (official: 3; ``low_level.depth``)."""
    act: str = "relu"
    """Hidden activation of the actor and critics (official: ReLU; ``low_level.act``)."""
    actor_lr: float = 3e-4
    """Adam learning rate of pi_l (official: 3e-4; ``low_level.actor_lr``)."""
    critic_lr: float = 8e-4
    """Adam learning rate of the twin critics Q and of Q_g, shared (official: 8e-4; ``low_level.critic_lr``)."""
    alpha: float = 0.04
    """SAC entropy temperature, its initial value when tuned (official: 0.04; ``low_level.alpha``)."""
    fixed_alpha: bool = True
    """Keep ``alpha`` fixed (official); ``False`` tunes it toward entropy -|A| (``low_level.fixed_alpha``)."""
    gamma: float = 0.99
    """Discount of Q's hindsight TD target, paper Eq. 8 (paper Table 1 and official: 0.99; ``low_level.gamma``)."""
    polyak: float = 0.005
    """Polyak rate of the target critics of paper Eq. 8 (official: 0.005; ``low_level.polyak``)."""
    guide_coef_min: float = 0.3
    """c_min of the guide weight c = max(c_min, 1 - update / c_decay) on Q_g in the actor loss
    (official: 0.3; ``low_level.guide_coef_min``)."""
    guide_decay: float = 1e5
    """c_decay of that schedule, in updates (official: 1e5; ``low_level.guide_decay``)."""
    guide_coef: float | None = None
    """A constant c instead (the paper's beta, Eq. 11); 0 disables guidance; ``None``: the official schedule
    (``low_level.guide_coef``)."""

    def __post_init__(self):
        for name in ("hidden", "depth"):
            if int(getattr(self, name)) < 1:
                raise ValueError(f"low_level.{name} must be >= 1, got {getattr(self, name)}")
        for name in ("actor_lr", "critic_lr", "alpha", "polyak"):
            if not float(getattr(self, name)) > 0:
                raise ValueError(f"low_level.{name} must be > 0, got {getattr(self, name)}")
        if not 0 < self.gamma <= 1:
            raise ValueError(f"low_level.gamma must be in (0, 1], got {self.gamma}")


def make_low_level_networks(
    obs_dim: int,
    goal_dim: int,
    action_spec: TensorSpec,
    cfg: LowLevelConfig,
    *,
    obs_normalizer: Normalizer | None = None,
    goal_normalizer: Normalizer | None = None,
    observation_key: str = "observation",
    goal_key: str = "subgoal",
    behavior_goal_key: str = "behavior_subgoal",
    device: torch.device | str = "cpu",
) -> tuple[ProbabilisticActor, TensorDictModule, TensorDictModule]:
    """pi_l(a | s, g) (tanh-Gaussian), Q(s, a, g) and Q_g(s, a, g_b), on ``device``.

    pi_l and Q read ``goal_key``, the goal hindsight relabels; Q_g reads
    ``behavior_goal_key``, the subgoal in force when the step was collected,
    which :class:`~torchrl_egrpo.data.hindsight.HindsightReplayBuffer` keeps
    (r_g was computed against it; see :class:`~torchrl_egrpo.objectives.guided_sac.GuidedSACLoss`).
    The normalisers (fitted on the prior dataset, e.g. the offline stage's)
    are copied into each network, so each is self-contained in its state dict.
    The weights are initialised on the CPU and moved, so a seed gives the same
    networks on every device; the action bounds are ``action_spec``'s, on its device.
    """
    action_dim = action_spec.shape[-1]

    def norms(with_action: bool):
        o = Normalizer(obs_dim) if obs_normalizer is None else copy.deepcopy(obs_normalizer)
        g = Normalizer(goal_dim) if goal_normalizer is None else copy.deepcopy(goal_normalizer)
        return [o, None, g] if with_action else [o, g]

    kw = dict(hidden=cfg.hidden, depth=cfg.depth, act=cfg.act)
    actor_net = GaussianHead(ConcatMLP([obs_dim, goal_dim], 2 * action_dim, normalizers=norms(False), **kw))
    actor = ProbabilisticActor(
        TensorDictModule(actor_net, in_keys=[observation_key, goal_key], out_keys=["loc", "scale"]),
        in_keys=["loc", "scale"],
        spec=action_spec,
        distribution_class=TanhNormal,
        distribution_kwargs={"low": action_spec.space.low, "high": action_spec.space.high},
        return_log_prob=False,
    )
    qnet = TensorDictModule(
        ConcatMLP([obs_dim, action_dim, goal_dim], 1, normalizers=norms(True), **kw),
        in_keys=[observation_key, "action", goal_key],
        out_keys=["state_action_value"],
    )
    guide = TensorDictModule(
        ConcatMLP([obs_dim, action_dim, goal_dim], 1, normalizers=norms(True), **kw),
        in_keys=[observation_key, "action", behavior_goal_key],
        out_keys=["guide_value"],
    )
    return actor.to(device), qnet.to(device), guide.to(device)


def make_state_value_network(
    obs_dim: int,
    goal_dim: int,
    cfg: LowLevelConfig,
    *,
    obs_normalizer: Normalizer | None = None,
    goal_normalizer: Normalizer | None = None,
    observation_key: str = "observation",
    goal_key: str = "subgoal",
    device: torch.device | str = "cpu",
) -> TensorDictModule:
    """V(s, g) beside the low-level critics (IQL's and PEX's state value), the same width, depth and inputs."""
    o = Normalizer(obs_dim) if obs_normalizer is None else copy.deepcopy(obs_normalizer)
    g = Normalizer(goal_dim) if goal_normalizer is None else copy.deepcopy(goal_normalizer)
    net = ConcatMLP([obs_dim, goal_dim], 1, normalizers=[o, g], hidden=cfg.hidden, depth=cfg.depth, act=cfg.act)
    return TensorDictModule(net, in_keys=[observation_key, goal_key], out_keys=["state_value"]).to(device)


__all__ = ["LowLevelConfig", "make_low_level_networks", "make_state_value_network"]
