"""The online stage's low-level learner: a loss, its target updater and its optimiser, one ``update`` call.

Algorithm 1, lines 8-16 of the paper. :class:`OnlineLearner` receives its loss
(:class:`~torchrl_egrpo.objectives.guided_sac.GuidedSACLoss` for EGR-PO,
:class:`~torchrl_egrpo.objectives.ensemble_sac.EnsembleSACLoss` for SAC and the
ablations, :class:`~torchrl_egrpo.objectives.ris.RISLoss` for RIS) and treats
them alike: it sums the loss's ``loss_*`` terms, as TorchRL's recipes do, and
takes the optimiser's groups from the loss (``param_groups``).
:func:`make_online_learner` picks the loss from the networks it is given.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence

import torch
from tensordict import TensorDictBase
from torch import nn

from torchrl_egrpo.learners.optim import adam
from torchrl_egrpo.modules.low_level import LowLevelConfig
from torchrl_egrpo.objectives.ensemble_sac import EnsembleSACLoss
from torchrl_egrpo.objectives.guided_sac import GuidedSACLoss
from torchrl_egrpo.objectives.ris import RISConfig, RISLoss
from torchrl_egrpo.objectives.rnd import RNDBonus
from torchrl_egrpo.objectives.soft_update import ForeachSoftUpdate


class OnlineLearner:
    """Loss, target updater and optimiser of the low-level learner; ``update(batch)`` is one step.

    Args:
        loss: an :class:`EnsembleSACLoss` (or a subclass), its value estimator made. Another
            TorchRL loss works too: without ``param_groups`` all its parameters train at
            ``critic_lr``, without ``step_schedule`` nothing is scheduled.
        polyak: the target networks' Polyak rate.
        actor_lr, critic_lr: the learning rates of the loss's ``param_groups``.

    Keyword Args:
        rnd: an :class:`RNDBonus`: its bonus is added to the batch's reward before
            the TD target (to every row, or only to the rows flagged ``optimistic``,
            ExPLORe's prior data, when the batch has that flag) and its predictor is
            trained in the same step at ``rnd_lr``, on the online rows only.

    Every update sums the loss's ``loss_*`` terms, checks them for non-finite
    values before the step, steps the optimiser and the targets, then calls the
    loss's ``step_schedule`` (the guiding critic's coefficient).
    """

    def __init__(
        self,
        loss: EnsembleSACLoss,
        *,
        polyak: float,
        actor_lr: float,
        critic_lr: float,
        rnd: RNDBonus | None = None,
        rnd_lr: float = 1e-4,
    ):
        self.loss = loss
        self.device = next(loss.actor_network.parameters()).device  # where the update batches go (the loop moves them)
        self.target_updater = ForeachSoftUpdate(loss, tau=polyak)
        if hasattr(loss, "param_groups"):
            groups = loss.param_groups(actor_lr, critic_lr)
        else:  # another torchrl loss: every trainable parameter at the critic's rate
            groups = [{"params": [p for p in loss.parameters() if p.requires_grad], "lr": critic_lr}]
        self.rnd = rnd
        if rnd is not None:
            groups.append({"params": list(rnd.predictor.parameters()), "lr": rnd_lr})
        self.optim = adam(groups)
        self.updates = 0

    @property
    def actor(self):
        """The policy that collects and is evaluated: the loss's actor, or the loss's own ``acting_policy``
        (PEX's policy set once it is expanded)."""
        return getattr(self.loss, "acting_policy", self.loss.actor_network)

    def start_online(self, total_updates: int = 0) -> None:
        """The offline-to-online switch, for the losses that have one (``start_online``: PEX's policy set,
        SPOT's cooling over ``total_updates``): the parameters a loss starts afresh get a fresh optimiser state."""
        fresh = self.loss.start_online(total_updates) if hasattr(self.loss, "start_online") else []
        for p in fresh:
            self.optim.state.pop(p, None)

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
        if self.rnd is not None:
            # ExPLORe trains RND on online rows only: prior data the agent has not visited stays novel
            flag = batch.get("optimistic", None)
            out.set("loss_rnd", self.rnd.loss(batch if flag is None else batch[~flag.reshape(batch.shape)]))
        losses = {k: v for k, v in out.items() if k.startswith("loss_")}
        metrics = {**extra, **{k: float(v.detach()) for k, v in out.items() if v.numel() == 1}}
        for key, value in losses.items():
            if not torch.isfinite(value):  # before the step: the weights stay finite
                raise FloatingPointError(
                    f"non-finite {key} ({metrics[key]}) at online update {self.updates + 1}: "
                    "lower low_level.actor_lr / critic_lr or check the environment"
                )
        self.optim.zero_grad(set_to_none=True)
        sum(losses.values()).backward()
        self.optim.step()
        if getattr(self.loss, "targets_due", True):  # TD3 and SPOT move their targets with the delayed actor
            self.target_updater.step()
        if hasattr(self.loss, "step_schedule"):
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


def make_online_learner(
    actor,
    qnet,
    guide,
    cfg: LowLevelConfig,
    *,
    rnd: RNDBonus | None = None,
    rnd_lr: float = 1e-4,
    subgoal_net: nn.Module | None = None,
    ris: RISConfig | None = None,
    goal_dims: Sequence[int] | None = None,
) -> OnlineLearner:
    """The learner of the networks given: SAC (``guide=None``), SAC + Q_g (a ``guide``), or RIS (a ``subgoal_net``).

    The networks are :func:`~torchrl_egrpo.modules.low_level.make_low_level_networks`', on one device
    (the loss joins them there); RIS also needs its :class:`RISConfig` and the state dims that are the achieved goal.
    """
    common = dict(alpha_init=cfg.alpha, fixed_alpha=cfg.fixed_alpha, loss_function="l2", action_spec=actor.spec)
    if subgoal_net is not None:
        if guide is not None or ris is None or goal_dims is None:
            raise ValueError("RIS (a subgoal_net) needs ris=RISConfig(...) and goal_dims, and takes no guide")
        loss = RISLoss(
            actor,
            qnet,
            subgoal_net,
            goal_dims,
            kl_coef=ris.kl_coef,
            temperature=ris.temperature,
            num_subgoals=ris.num_subgoals,
            epsilon=ris.epsilon,
            gamma=cfg.gamma,
            subgoal_lr=ris.subgoal_lr,
            action_spec=actor.spec,
        )
    elif guide is None:
        loss = EnsembleSACLoss(actor, qnet, **common)
    else:
        loss = GuidedSACLoss(
            actor,
            qnet,
            guide,
            guide_coef_min=cfg.guide_coef_min,
            guide_decay=cfg.guide_decay,
            guide_coef=cfg.guide_coef,
            **common,
        )
    loss = loss.to(next(actor.parameters()).device)  # the loss's own buffers (e.g. Q_g's schedule) beside the networks
    loss.make_value_estimator(gamma=cfg.gamma)
    return OnlineLearner(
        loss, polyak=cfg.polyak, actor_lr=cfg.actor_lr, critic_lr=cfg.critic_lr, rnd=rnd, rnd_lr=rnd_lr
    )


def offline_rl_learner(loss, cfg: LowLevelConfig) -> OnlineLearner:
    """The learner of an offline-to-online baseline's ``loss`` (:class:`~torchrl_egrpo.objectives.iql.GoalIQLLoss`,
    AWAC, CQL, Cal-QL, PEX or SPOT's), for both of its phases: the same loss trains on the dataset's transitions
    first, then on the online mix. ``cfg`` gives the discount, the Polyak rate and the learning rates."""
    loss = loss.to(next(loss.actor_network.parameters()).device)
    loss.make_value_estimator(gamma=cfg.gamma)
    return OnlineLearner(loss, polyak=cfg.polyak, actor_lr=cfg.actor_lr, critic_lr=cfg.critic_lr)


__all__ = ["OnlineLearner", "make_online_learner", "offline_rl_learner"]
