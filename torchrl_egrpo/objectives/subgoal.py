"""Diffusion subgoal loss: epsilon-prediction BC plus advantage-weighted regression (paper Sec. 4.1, Eqs. 5-7)."""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

import torch
from tensordict import TensorDict, TensorDictBase
from tensordict.utils import NestedKey
from torchrl.objectives import LossModule

from torchrl_egrpo.modules.diffusion import DiffusionSubgoalPolicy, value_to_steps
from torchrl_egrpo.modules.noise import randint, randn
from torchrl_egrpo.objectives.value import require

__all__ = ["SubgoalDiffusionLoss"]

AWR_VARIANTS = ("x0", "eps")
ADVANTAGES = ("value", "steps")


class SubgoalDiffusionLoss(LossModule):
    r"""J = J_BC + alpha * J_AWR for :class:`DiffusionSubgoalPolicy` (paper Sec. 4.1, Eq. 7).

    Eq. 7 is J_BC (Eq. 5) - alpha * J_I, with J_I the advantage-weighted log-likelihood of Eq. 6; J_AWR
    below is a weighted regression loss standing in for -J_I, and A is the advantage of paper App. A.3, Eq. 14.

    .. math::
        J_{BC} = \mathbb{E}\,\|\epsilon - \epsilon_\phi(\sqrt{\bar\alpha_i} x_0 + \sqrt{1-\bar\alpha_i}\epsilon, s, g, i)\|^2,
        \quad w = \min(e^{\beta A}, w_{max}),\quad A = V(s_{sub}, g) - V(s, g)

    * ``awr="x0"`` (official code, default): :math:`J_{AWR} = \mathbb{E}\, w \|\hat x_0 - x_0\|^2`
      where :math:`\hat x_0` is a full N-step reverse-chain sample with gradients through the chain;
    * ``awr="eps"``: :math:`J_{AWR} = \mathbb{E}\, w \cdot` (the per-sample denoising loss), i.e. log pi
      approximated by the negative ELBO surrogate.

    The advantage is in V's units (``advantage="value"``, paper Eq. 14) or in steps
    (``advantage="steps"``): :math:`A = d(s, g) - d(s_{sub}, g)`, the steps to the goal that
    V implies, :math:`d = \log(1 + (1-\gamma) V) / \log\gamma` (V is the discounted return of -1
    per step). Both agree near the goal, where V is about minus the steps; far from it a
    discounted V flattens (by :math:`\gamma^d`), and so does its advantage, so the weights there
    fall back to 1 and pi_h to behaviour cloning. In steps, a subgoal 25 steps nearer the goal
    weighs as much far from it as near it (and so does V's error there).

    ``x_0`` is the subgoal in the policy's normalised target space. The
    advantage comes from ``value_fn`` under ``torch.no_grad()`` (typically
    :meth:`GoalValueLoss.estimate_value`, the mean of the twin heads), so no
    gradient reaches V; ``s_sub`` is the full state at the subgoal
    (``subgoal_observation``).

    Args:
        policy: the :class:`DiffusionSubgoalPolicy` to train.
        value_fn: maps a TensorDict with ``observation`` and ``goal`` to V, ``[B, 1]``.

    Keyword Args:
        alpha: AWR weight (paper 0.5; official 1.0).
        beta: AWR inverse temperature (1.0).
        awr: ``"x0"`` or ``"eps"``.
        max_weight: weight clip (100).
        advantage: ``"value"`` (paper) or ``"steps"``.
        gamma: V's discount (``advantage="steps"`` only).
        generator: ``torch.Generator`` for diffusion steps and noise.

    Example:
        >>> loss = SubgoalDiffusionLoss(policy, value_loss.estimate_value, alpha=0.5, awr="x0")
        >>> out = loss(high_level_batch)   # GoalConditionedDataset.sample_high_level(...)
        >>> (out["loss_bc"] + out["loss_awr"]).backward()
    """

    @dataclass
    class _AcceptedKeys:
        """Tensordict keys; remap with ``set_keys``.

        Attributes:
            observation: the state s.
            goal: the goal g.
            subgoal: the target subgoal in goal space.
            subgoal_observation: the full state at the subgoal (for V(s_sub, g)).
            achieved_goal: achieved goal of s (``mode="diff"`` only).
        """

        observation: NestedKey = "observation"
        goal: NestedKey = "goal"
        subgoal: NestedKey = "subgoal"
        subgoal_observation: NestedKey = "subgoal_observation"
        achieved_goal: NestedKey = "achieved_goal"

    default_keys = _AcceptedKeys
    tensor_keys: _AcceptedKeys

    def __init__(
        self,
        policy: DiffusionSubgoalPolicy,
        value_fn: Callable[[TensorDictBase], torch.Tensor] | None,
        *,
        alpha: float = 0.5,
        beta: float = 1.0,
        awr: str = "x0",
        max_weight: float = 100.0,
        advantage: str = "value",
        gamma: float = 0.99,
        generator: torch.Generator | None = None,
    ):
        if awr not in AWR_VARIANTS:
            raise ValueError(f"awr must be one of {AWR_VARIANTS}, got {awr!r}")
        if advantage not in ADVANTAGES:
            raise ValueError(f"advantage must be one of {ADVANTAGES}, got {advantage!r}")
        if not 0.0 < gamma < 1.0:
            raise ValueError(f"gamma must be in (0, 1), got {gamma}")
        if alpha < 0 or beta < 0 or max_weight <= 0:
            raise ValueError(f"need alpha >= 0, beta >= 0, max_weight > 0; got {alpha}, {beta}, {max_weight}")
        if alpha > 0 and value_fn is None:
            raise ValueError("alpha > 0 needs a value_fn for the advantage")
        super().__init__()
        self.policy = policy
        # A plain attribute, not a submodule: V is frozen here and must not appear in loss.parameters().
        self.__dict__["value_fn"] = value_fn
        self.alpha, self.beta, self.awr, self.max_weight = alpha, beta, awr, max_weight
        self.advantage_units, self.gamma = advantage, float(gamma)
        self.generator = generator

    def _forward_value_estimator_keys(self, **kwargs) -> None:
        pass

    @property
    def in_keys(self):
        k = self.tensor_keys
        keys = [k.observation, k.goal, k.subgoal, k.subgoal_observation]
        return keys + ([k.achieved_goal] if self.policy.mode == "diff" else [])

    @property
    def out_keys(self):
        return ["loss_bc", "loss_awr", "bc_mse", "adv_mean", "awr_weight_mean", "awr_weight_max"]

    @torch.no_grad()
    def advantage(self, tensordict: TensorDictBase) -> torch.Tensor:
        """A = V(s_sub, g) - V(s, g), or d(s, g) - d(s_sub, g) in steps, ``[B]``."""
        k = self.tensor_keys
        name = "SubgoalDiffusionLoss"
        goal = require(tensordict, k.goal, name)
        # V(s_sub, g) and V(s, g) in one call
        obs = torch.cat([require(tensordict, k.subgoal_observation, name), require(tensordict, k.observation, name)])
        n = goal.shape[0]
        v = self._value(TensorDict({"observation": obs, "goal": torch.cat([goal, goal])}, [2 * n])).reshape(2 * n)
        if self.advantage_units == "steps":
            v = -value_to_steps(v, self.gamma)
        return (v[:n] - v[n:]).reshape(tensordict.batch_size)

    def _value(self, td: TensorDictBase) -> torch.Tensor:
        v = self.value_fn(td)
        return v.get("state_value") if isinstance(v, TensorDictBase) else v

    def forward(self, tensordict: TensorDictBase) -> TensorDict:
        k = self.tensor_keys
        pol = self.policy
        name = "SubgoalDiffusionLoss"
        obs, goal = require(tensordict, k.observation, name), require(tensordict, k.goal, name)
        ag = require(tensordict, k.achieved_goal, name) if pol.mode == "diff" else None
        x0 = pol.target(require(tensordict, k.subgoal, name), ag)
        batch = x0.shape[:-1]
        gen = self.generator
        i = randint(1, pol.schedule.num_steps + 1, batch, generator=gen, device=x0.device)
        eps = randn(x0.shape, generator=gen, device=x0.device)
        eps_hat = pol.denoiser(pol.schedule.add_noise(x0, i, eps), i, obs, goal)
        per_sample = (eps - eps_hat).pow(2).mean(-1)
        bc = per_sample.mean()
        out = {"loss_bc": bc, "bc_mse": bc.detach()}
        if self.alpha > 0:
            adv = self.advantage(tensordict)
            w = torch.exp(self.beta * adv).clamp_max(self.max_weight)
            if self.awr == "x0":
                x0_hat = pol.sample_chain(obs, goal, generator=gen)
                awr = (w * (x0_hat - x0).pow(2).mean(-1)).mean()
            else:
                awr = (w * per_sample).mean()
            out.update(loss_awr=self.alpha * awr, adv_mean=adv.mean(), awr_weight_mean=w.mean(), awr_weight_max=w.max())
        else:
            zero = bc.new_zeros(())
            out.update(loss_awr=zero, adv_mean=zero, awr_weight_mean=zero, awr_weight_max=zero)
        return TensorDict(out, batch_size=[])
