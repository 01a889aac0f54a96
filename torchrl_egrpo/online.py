"""EGR-PO's online stage as one object: low-level actor, critics, guided SAC loss, optimiser.

SPEC Stage 2 / Algorithm 1 lines 8-16. The pieces are public and composable
(:func:`make_low_level_networks`, :class:`GuidedSACLoss`,
:class:`ForeachSoftUpdate`); :class:`OnlineLearner` wires them the way the
``egrpo-train`` recipe uses them and makes one update a single call.
"""

from __future__ import annotations

import copy
from collections.abc import Mapping, Sequence
from dataclasses import dataclass

import torch
from tensordict import TensorDictBase
from tensordict.nn import TensorDictModule
from torch import nn
from torchrl.data import TensorSpec
from torchrl.modules import ProbabilisticActor, TanhNormal

from torchrl_egrpo.modules.networks import ConcatMLP, GaussianHead
from torchrl_egrpo.modules.normalization import Normalizer
from torchrl_egrpo.objectives.guided_sac import EnsembleSACLoss, GuidedSACLoss
from torchrl_egrpo.objectives.ris import RISConfig, RISLoss
from torchrl_egrpo.objectives.soft_update import ForeachSoftUpdate


@dataclass
class LowLevelConfig:
    """The low-level SAC learner (official code defaults; the cpu preset shrinks the nets).

    Attributes:
        hidden, depth, act: actor and critic MLPs (official 3x512 ReLU + LayerNorm).
        actor_lr, critic_lr: Adam learning rates (official 3e-4 / 8e-4); Q and Q_g share critic_lr.
        alpha: SAC temperature (official 0.04); ``fixed_alpha=False`` tunes it to -|A|.
        gamma: discount of the hindsight TD target.
        polyak: target-critic Polyak rate.
        guide_coef_min, guide_decay: c = max(c_min, 1 - update / c_decay).
        guide_coef: a constant c instead (the paper's beta); 0 disables the guidance term.
    """

    hidden: int = 512
    depth: int = 3
    act: str = "relu"
    actor_lr: float = 3e-4
    critic_lr: float = 8e-4
    alpha: float = 0.04
    fixed_alpha: bool = True
    gamma: float = 0.99
    polyak: float = 0.005
    guide_coef_min: float = 0.3
    guide_decay: float = 1e5
    guide_coef: float | None = None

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
) -> tuple[ProbabilisticActor, TensorDictModule, TensorDictModule]:
    """pi_l(a | s, g) (tanh-Gaussian), Q(s, a, g) and Q_g(s, a, g_b).

    pi_l and Q read ``goal_key``, the goal hindsight relabels; Q_g reads
    ``behavior_goal_key``, the subgoal in force when the step was collected,
    which :class:`~torchrl_egrpo.data.hindsight.HindsightReplayBuffer` keeps
    (r_g was computed against it; see :class:`GuidedSACLoss`).
    The normalisers (fitted on the prior dataset, e.g. the offline stage's)
    are copied into each network, so each is self-contained in its state dict.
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
    return actor, qnet, guide


class OnlineLearner:
    """Loss, target updater and optimiser of the low-level learner; ``update(batch)`` is one step.

    With ``guide=None`` the loss is torchrl's :class:`SACLoss` (as :class:`EnsembleSACLoss`; the
    baselines and the ``egrpo_no_guidance`` ablation). With an ``rnd``
    (:class:`~torchrl_egrpo.baselines.RNDBonus`), its bonus is added to the
    batch's reward before the TD target (to every row, or only to the rows
    flagged ``optimistic``, ExPLORe's prior data, when the batch has that
    flag) and its predictor is trained in the same step. With a
    ``subgoal_net`` (and ``ris``, :class:`RISConfig`), the loss is
    :class:`RISLoss` instead (the RIS baseline) and pi_H is trained in the
    same step at ``ris.subgoal_lr``.
    """

    def __init__(
        self,
        actor,
        qnet,
        guide,
        cfg: LowLevelConfig,
        *,
        rnd=None,
        rnd_lr: float = 1e-4,
        subgoal_net: nn.Module | None = None,
        ris: RISConfig | None = None,
        goal_dims: Sequence[int] | None = None,
    ):
        self.cfg = cfg
        self.actor = actor
        common = dict(alpha_init=cfg.alpha, fixed_alpha=cfg.fixed_alpha, loss_function="l2", action_spec=actor.spec)
        if subgoal_net is not None:
            if guide is not None or ris is None or goal_dims is None:
                raise ValueError("RIS (a subgoal_net) needs ris=RISConfig(...) and goal_dims, and takes no guide")
            self.loss = RISLoss(
                actor,
                qnet,
                subgoal_net,
                goal_dims,
                kl_coef=ris.kl_coef,
                temperature=ris.temperature,
                num_subgoals=ris.num_subgoals,
                epsilon=ris.epsilon,
                gamma=cfg.gamma,
                action_spec=actor.spec,
            )
        elif guide is None:
            self.loss = EnsembleSACLoss(actor, qnet, **common)
        else:
            self.loss = GuidedSACLoss(
                actor,
                qnet,
                guide,
                guide_coef_min=cfg.guide_coef_min,
                guide_decay=cfg.guide_decay,
                guide_coef=cfg.guide_coef,
                **common,
            )
        self.loss.make_value_estimator(gamma=cfg.gamma)
        self.target_updater = ForeachSoftUpdate(self.loss, tau=cfg.polyak)
        critic_params = list(self.loss.qvalue_network_params.flatten_keys().values())
        if guide is not None:
            critic_params += list(self.loss.guide_network_params.flatten_keys().values())
        groups = [
            {"params": list(self.loss.actor_network_params.flatten_keys().values()), "lr": cfg.actor_lr},
            {"params": critic_params, "lr": cfg.critic_lr},
        ]
        if not cfg.fixed_alpha and subgoal_net is None:  # RIS's alpha is its fixed KL weight
            groups.append({"params": [self.loss.log_alpha], "lr": cfg.actor_lr})
        if subgoal_net is not None:
            groups.append({"params": list(subgoal_net.parameters()), "lr": ris.subgoal_lr})
        self.rnd = rnd
        if rnd is not None:
            groups.append({"params": list(rnd.predictor.parameters()), "lr": rnd_lr})
        self.optim = torch.optim.Adam(groups)
        self.updates = 0

    @property
    def guide_coef(self) -> float:
        return getattr(self.loss, "guide_coef", 0.0)

    def _add_bonus(self, batch: TensorDictBase) -> dict[str, float]:
        bonus = self.rnd(batch)
        flag = batch.get("optimistic", None)
        if flag is not None:
            bonus = bonus * flag.to(bonus.dtype)
        batch.set(("next", "reward"), batch.get(("next", "reward")) + bonus)
        rows = bonus if flag is None else bonus[flag]
        return {"rnd_bonus_mean": float(rows.mean()) if rows.numel() else 0.0}  # over the rows that get it

    def update(self, batch: TensorDictBase) -> dict[str, float]:
        extra = self._add_bonus(batch) if self.rnd is not None else {}
        out = self.loss(batch)
        total = out["loss_actor"] + out["loss_qvalue"]
        for key in ("loss_guide", "loss_subgoal"):
            if key in out.keys():
                total = total + out[key]
        if not self.cfg.fixed_alpha and not isinstance(self.loss, RISLoss):
            total = total + out["loss_alpha"]
        if self.rnd is not None:
            # ExPLORe trains RND on online rows only: prior data the agent has not visited stays novel
            flag = batch.get("optimistic", None)
            out.set("loss_rnd", self.rnd.loss(batch if flag is None else batch[~flag.reshape(batch.shape)]))
            total = total + out["loss_rnd"]
        metrics = {**extra, **{k: float(v.detach()) for k, v in out.items() if v.numel() == 1}}
        for key in ("loss_actor", "loss_qvalue", "loss_guide", "loss_subgoal", "loss_rnd"):
            if key in out.keys() and not torch.isfinite(out[key]):  # before the step: the weights stay finite
                raise FloatingPointError(
                    f"non-finite {key} ({metrics[key]}) at online update {self.updates + 1}: "
                    "lower low_level.actor_lr / critic_lr or check the environment"
                )
        self.optim.zero_grad(set_to_none=True)
        total.backward()
        self.optim.step()
        self.target_updater.step()
        if isinstance(self.loss, GuidedSACLoss):
            self.loss.step_schedule()
        self.updates += 1
        return metrics

    def state_dict(self) -> dict:
        state = {"loss": self.loss.state_dict(), "optim": self.optim.state_dict(), "updates": self.updates}
        if self.rnd is not None:
            state["rnd"] = self.rnd.state_dict()
        return state

    def load_state_dict(self, state: Mapping) -> None:
        self.loss.load_state_dict(state["loss"])
        if self.rnd is not None:
            self.rnd.load_state_dict(state["rnd"])
        self.optim.load_state_dict(state["optim"])
        self.updates = int(state["updates"])


__all__ = ["LowLevelConfig", "OnlineLearner", "make_low_level_networks"]
