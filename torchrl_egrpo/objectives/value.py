"""Action-free goal-conditioned expectile value loss (paper Sec. 4.1, Eq. 3; "GCIVL")."""

from __future__ import annotations

import copy
from dataclasses import dataclass

import torch
from tensordict import TensorDict, TensorDictBase, TensorDictParams
from tensordict.nn import TensorDictModule
from tensordict.utils import NestedKey
from torch import nn
from torchrl.objectives import LossModule, ValueEstimators
from torchrl.objectives.utils import _vmap_func
from torchrl.objectives.value import TD0Estimator

from torchrl_egrpo.modules.ensemble import ensemble_forward, supports_ensemble

__all__ = ["GoalValueLoss", "expectile_loss", "require"]


def require(tensordict: TensorDictBase, key: NestedKey, loss: str) -> torch.Tensor:
    """``tensordict[key]``, or a KeyError that says which loss wanted it and how to remap."""
    value = tensordict.get(key, None)
    if value is None:
        raise KeyError(f"{loss} needs {key!r} in its input tensordict (remap keys with loss.set_keys(...))")
    return value


def expectile_loss(adv: torch.Tensor, diff: torch.Tensor, expectile: float) -> torch.Tensor:
    """``|tau - 1(adv < 0)| * diff^2``, elementwise.

    The asymmetric weight comes from ``adv`` (computed with the *target*
    networks) while the square uses the online error ``diff``: with an
    action-free value there is no Q to regress against, so the target
    advantage tells whether this transition is better than the value's
    average (weight tau) or worse (1 - tau), which makes V an upper
    expectile of the dataset's returns, i.e. close to the best path.
    """
    weight = torch.where(adv < 0, 1.0 - expectile, expectile)
    return weight * diff.pow(2)


class _MeanOfHeads(nn.Module):
    def __init__(self, heads):
        super().__init__()
        self.heads = nn.ModuleList(heads)

    @torch.no_grad()
    def forward(self, observation: torch.Tensor, goal: torch.Tensor) -> torch.Tensor:
        out = self.heads[0](observation, goal)
        for head in self.heads[1:]:
            out = out + head(observation, goal)
        return out / len(self.heads)


class GoalValueLoss(LossModule):
    r"""Expectile regression of twin state-goal values V_1, V_2 without actions (paper Sec. 4.1, Eq. 3).

    Eq. 3 has a single V; the twin heads and the expectile weight taken from the target advantage ``A``
    follow HIQL's GCIVL (Park et al. 2024), whose settings the paper says it mostly follows (App. B).

    .. math::
        q_i = r + \gamma m \bar V_i(s', g), \quad
        A = r + \gamma m \min_j \bar V_j(s', g) - \tfrac12 \sum_j \bar V_j(s, g), \quad
        L = \sum_i \mathbb{E}\,|\tau - 1(A < 0)|\,(q_i - V_i(s, g))^2

    with target networks :math:`\bar V` (update them with
    ``SoftUpdate(loss, tau=0.005)``), ``r = success - 1`` and the mask
    ``m = 1 - terminated``. The TD(0) targets come from TorchRL's
    :class:`~torchrl.objectives.value.TD0Estimator` (``loss.make_value_estimator(gamma=...)``),
    fed the twin target values.

    Args:
        value_network: a TensorDictModule with two in_keys (state, goal, in that
            order) and one out_key (the value); it is copied into ``num_value_nets`` independently
            initialised heads, evaluated with ``vmap``.

    Keyword Args:
        num_value_nets: number of heads (2).
        expectile: tau (0.7).
        gamma: discount, forwarded to the TD(0) estimator (0.99).
        deactivate_vmap: evaluate the heads in a Python loop instead of ``vmap``.
        ensemble: evaluate the heads functionally on views of the stacked parameters
            (:func:`~torchrl_egrpo.modules.ensemble.ensemble_forward`) when the network allows
            it (our :class:`GoalValueNetwork`); the vmap settings then apply to other networks only.

    Example:
        >>> from torchrl_egrpo.modules.networks import GoalValueNetwork
        >>> net = TensorDictModule(GoalValueNetwork(4, 2, hidden=32, depth=2),
        ...                        in_keys=["observation", "goal"], out_keys=["state_value"])
        >>> loss = GoalValueLoss(net, expectile=0.7, gamma=0.99)
        >>> out = loss(batch)          # a GoalConditionedDataset.sample_value(...) batch
        >>> out["loss_value"].backward()
    """

    @dataclass
    class _AcceptedKeys:
        """Tensordict keys; remap with ``set_keys``.

        Attributes:
            observation: the state s (and, under ``"next"``, s').
            goal: the goal g (shared by s and s').
            reward, done, terminated: read under ``"next"``.
        """

        observation: NestedKey = "observation"
        goal: NestedKey = "goal"
        reward: NestedKey = "reward"
        done: NestedKey = "done"
        terminated: NestedKey = "terminated"

    default_keys = _AcceptedKeys
    tensor_keys: _AcceptedKeys
    default_value_estimator = ValueEstimators.TD0
    value_network: TensorDictModule
    value_network_params: TensorDictParams
    target_value_network_params: TensorDictParams

    def __init__(
        self,
        value_network: TensorDictModule,
        *,
        num_value_nets: int = 2,
        expectile: float = 0.7,
        gamma: float = 0.99,
        deactivate_vmap: bool = False,
        ensemble: bool = True,
    ):
        if not 0.0 < expectile < 1.0:
            raise ValueError(f"expectile must be in (0, 1), got {expectile}")
        if num_value_nets < 1:
            raise ValueError(f"num_value_nets must be >= 1, got {num_value_nets}")
        super().__init__()
        self.expectile = expectile
        self.num_value_nets = num_value_nets
        if len(value_network.in_keys) != 2 or len(value_network.out_keys) != 1:
            raise ValueError(
                f"value_network needs in_keys (state, goal) and one out_key, got {value_network.in_keys} -> {value_network.out_keys}"
            )
        self._net_keys = (value_network.in_keys[0], value_network.in_keys[1], value_network.out_keys[0])
        self.convert_to_functional(value_network, "value_network", expand_dim=num_value_nets, create_target_params=True)
        # deactivate_vmap (as in TorchRL's losses) loops over the heads instead of vmapping them.
        self._vmap_value = _vmap_func(self.value_network, (None, 0), randomness="error", pseudo_vmap=deactivate_vmap)
        # A plain TensorDictModule is called on its inner module directly: writing the outputs
        # into a TensorDict costs about as much as a small MLP's forward (profiled on CPU).
        self._direct = type(value_network) is TensorDictModule
        # Our networks go further: each head runs on views of the stacked parameters,
        # with no vmap and no parameter swapping (modules/ensemble.py).
        self._ensemble = ensemble and self._direct and supports_ensemble(value_network.module)
        if self._direct:
            self._vmap_direct = _vmap_func(
                self.value_network, (None, None, 0), func="module", randomness="error", pseudo_vmap=deactivate_vmap
            )
        self.make_value_estimator(ValueEstimators.TD0, gamma=gamma)

    # ------------------------------------------------------------ plumbing
    def _forward_value_estimator_keys(self, **kwargs) -> None:
        if self._value_estimator is not None:
            self._value_estimator.set_keys(
                reward=self.tensor_keys.reward, done=self.tensor_keys.done, terminated=self.tensor_keys.terminated
            )

    def make_value_estimator(self, value_type: ValueEstimators | None = None, **hyperparams) -> None:
        """Only TD(0) applies: the value is trained on single transitions with hindsight goals."""
        value_type = value_type or self.default_value_estimator
        if value_type is not ValueEstimators.TD0:
            raise NotImplementedError(f"GoalValueLoss supports ValueEstimators.TD0 only, got {value_type}")
        self._value_estimator = TD0Estimator(value_network=None, **hyperparams)
        self._forward_value_estimator_keys()

    @property
    def gamma(self) -> float:
        return float(self._value_estimator.gamma)

    @property
    def in_keys(self):
        k = self.tensor_keys
        return [
            k.observation,
            k.goal,
            ("next", k.observation),
            ("next", k.reward),
            ("next", k.terminated),
            ("next", k.done),
        ]

    @property
    def out_keys(self):
        return ["loss_value", "v_mean", "v_min", "v_max", "adv_mean"]

    def _heads(self, observation: torch.Tensor, goal: torch.Tensor, params: TensorDictBase) -> torch.Tensor:
        """All heads' values, shape ``[num_value_nets, *batch, 1]``."""
        if self._ensemble:
            return ensemble_forward(self.value_network.module, params["module"], observation, goal)
        if self._direct:
            return self._vmap_direct(observation, goal, params)
        obs_key, goal_key, out_key = self._net_keys
        td = TensorDict({obs_key: observation, goal_key: goal}, batch_size=observation.shape[:-1])
        return self._vmap_value(td, params).get(out_key)

    @torch.no_grad()
    def estimate_value(self, tensordict: TensorDictBase, observation_key: NestedKey | None = None) -> torch.Tensor:
        """Mean of the online heads, no gradient: the V used for advantages (AWR, exploration reward)."""
        k = self.tensor_keys
        obs = require(tensordict, observation_key or k.observation, "GoalValueLoss")
        return self._heads(obs, require(tensordict, k.goal, "GoalValueLoss"), self.value_network_params).mean(0)

    def frozen_value(self) -> TensorDictModule:
        """A standalone, frozen copy of V (mean of the online heads) as a plain module.

        For acting with a pretrained V (the online stage's exploration reward
        queries it at every env step): the heads are ordinary modules with
        their own weights, so a call swaps no parameters. Reads and writes the
        same keys as the value network; ``.module(observation, goal)`` skips
        the TensorDict.
        """
        heads = []
        for i in range(self.num_value_nets):
            head = copy.deepcopy(self.value_network.module)
            self.value_network_params[i].detach().clone()["module"].to_module(head)
            heads.append(head.requires_grad_(False))
        obs_key, goal_key, out_key = self._net_keys
        return TensorDictModule(_MeanOfHeads(heads), in_keys=[obs_key, goal_key], out_keys=[out_key])

    # ------------------------------------------------------------ the loss
    def value_loss(self, tensordict: TensorDictBase) -> tuple[torch.Tensor, dict]:
        k = self.tensor_keys
        obs, goal = require(tensordict, k.observation, "GoalValueLoss"), require(tensordict, k.goal, "GoalValueLoss")
        next_obs = require(tensordict, ("next", k.observation), "GoalValueLoss")
        for key in (k.reward, k.terminated):
            require(tensordict, ("next", key), "GoalValueLoss")
        with torch.no_grad():
            # V-bar(s', g) and V-bar(s, g) in one vmapped call (half the per-call overhead)
            both = self._heads(torch.cat([next_obs, obs]), torch.cat([goal, goal]), self.target_value_network_params)
            next_v, cur_v_target = both.split(obs.shape[0], dim=1)
            est = self._value_estimator
            q = torch.stack([est.value_estimate(tensordict, next_value=v) for v in next_v.unbind(0)])
            adv = est.value_estimate(tensordict, next_value=next_v.min(0).values) - cur_v_target.mean(0)
        v = self._heads(obs, goal, self.value_network_params)
        loss = expectile_loss(adv, q - v, self.expectile).mean(dim=tuple(range(1, v.ndim))).sum()
        info = {
            "v_mean": v.mean().detach(),
            "v_min": v.min().detach(),
            "v_max": v.max().detach(),
            "adv_mean": adv.mean(),
        }
        return loss, info

    def forward(self, tensordict: TensorDictBase) -> TensorDict:
        loss, info = self.value_loss(tensordict)
        return TensorDict({"loss_value": loss, **info}, batch_size=[])
