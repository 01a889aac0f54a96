"""SPOT (Wu et al. 2022, "Supported Policy Optimization for Offline Reinforcement Learning"), goal-conditioned.

TD3 whose actor is kept on the data's support by a density model of the data's actions: a conditional VAE
of a given (s, g), trained first (``density_updates`` updates, then frozen), whose negative ELBO at the
actor's action is the penalty:

    L_pi = -Q_1(s, pi(s, g), g) / mean|Q_1| + lambda * (-ELBO(pi(s, g) | s, g)),

the actor and the targets updated every ``policy_delay`` critic updates; the critic is TD3's (target
policy noise 0.2 clipped at 0.5, twin minimum). Online, lambda is cooled as lambda * max(floor, 1 - t / T)
over the online updates. At the switch to online, as CORL's fine-tuning: the actor's and the critics'
optimiser states start afresh, and the discount rises to ``online_gamma`` (CORL: 0.99 offline, 0.995 online;
a discount already above it is kept). Settings as SPOT's code and CORL's ``algorithms/finetune/spot.py``: VAE hidden 750,
latent 2 |A|, KL weight 0.5, lr 1e-3; lambda 0.25 / 0.05 / 0.025 on small / medium / large mazes; exploration
noise 0.1. torchrl's :class:`~torchrl.objectives.TD3Loss` is the base (its critic, targets and noise); it
computes the actor's loss at every call, so the delay is kept here.
"""

from __future__ import annotations

import torch
from tensordict import TensorDict, TensorDictBase
from tensordict.nn import TensorDictModule, TensorDictSequential, dispatch
from torchrl.modules import AdditiveGaussianModule
from torchrl.objectives import TD3Loss

from torchrl_egrpo.modules.baselines import ActionVAE, TanhActor
from torchrl_egrpo.modules.ensemble import ensemble_forward, functional_forward, supports_ensemble
from torchrl_egrpo.objectives.ensemble_sac import LeanCalls


class SPOTLoss(LeanCalls, TD3Loss):
    """SPOT on a deterministic actor pi(s, g), twin Q(s, a, g) and an :class:`ActionVAE`.

    Keyword Args:
        lam: lambda, the density penalty's weight (0.25 / 0.05 / 0.025: small / medium / large mazes).
        density_updates: the VAE's own updates before any TD3 update (the first calls train it alone).
        policy_delay: critic updates per actor (and target) update (TD3: 2).
        lambda_floor: the online cooling's floor (0.2).
        exploration_noise: the acting policy's Gaussian noise (0.1 of the action range's half-width).
        vae_lr: the VAE's learning rate (SPOT: 1e-3).
        online_gamma: the discount from the switch to online on, when above the offline one (CORL: 0.995;
            default None: unchanged).
        **kwargs: TD3Loss's (``action_spec``, ``policy_noise``, ``noise_clip``...).

    The critic and actor terms are written once each, on the networks' calls :meth:`_pi` and :meth:`_q`: for
    :func:`make_deterministic_actor`'s actor and critics :func:`ensemble_forward` can evaluate
    (:func:`~torchrl_egrpo.modules.low_level.make_low_level_networks`') on the loss's parameters without swapping
    them into the modules, for other networks torchrl's way. The critic term is TD3Loss's ``value_loss``
    (``tests/test_reference_losses.py``).
    """

    _TREE_SETS = ("qvalue_network_params", "target_qvalue_network_params", "actor_network_params",
                  "target_actor_network_params")

    def __init__(self, actor_network, qvalue_network, vae: ActionVAE, *, lam: float = 0.05, density_updates: int = 0,
                 policy_delay: int = 2, lambda_floor: float = 0.2, exploration_noise: float = 0.1,
                 vae_lr: float = 1e-3, online_gamma: float | None = None, **kwargs):
        if not lam >= 0 or int(density_updates) < 0 or int(policy_delay) < 1 or not 0 <= lambda_floor <= 1:
            raise ValueError(
                f"SPOT needs lam >= 0, density_updates >= 0, policy_delay >= 1 and 0 <= lambda_floor <= 1; got "
                f"{lam}, {density_updates}, {policy_delay}, {lambda_floor}"
            )
        kwargs.setdefault("loss_function", "l2")
        if kwargs["loss_function"] != "l2":
            raise NotImplementedError(f"SPOTLoss's critic loss is an MSE; got loss_function {kwargs['loss_function']!r}")
        if online_gamma is not None and not 0 < online_gamma < 1:
            raise ValueError(f"SPOT's online_gamma must be in (0, 1), got {online_gamma}")
        super().__init__(actor_network, qvalue_network, **kwargs)
        self.online_gamma = None if online_gamma is None else float(online_gamma)
        q = qvalue_network  # the networks ensemble_forward / functional_forward evaluate on their parameters
        self._ensemble = {"qvalue": type(q) is TensorDictModule and supports_ensemble(q.module),
                          "actor": isinstance(getattr(actor_network, "module", None), TanhActor)
                          and supports_ensemble(actor_network.module.net)}
        self.vae = vae
        self.lam, self.lambda_floor = float(lam), float(lambda_floor)
        self.policy_delay, self.density_updates = int(policy_delay), int(density_updates)
        self.exploration_noise, self.vae_lr = float(exploration_noise), float(vae_lr)
        for name in ("updates", "online_start", "online_total"):  # counters: they travel with the state dict
            self.register_buffer(name, torch.zeros((), dtype=torch.long))
        self.__dict__["_policy"] = None
        self.vae.requires_grad_(self.density_phase)

    # ------------------------------------------------------------ schedule
    @property
    def density_phase(self) -> bool:
        return int(self.updates) < self.density_updates

    @property
    def targets_due(self) -> bool:
        """Whether this update moves the targets: with the actor, every ``policy_delay`` TD3 updates."""
        return not self.density_phase and (int(self.updates) - self.density_updates) % self.policy_delay == 0

    @property
    def lam_now(self) -> float:
        """lambda, cooled online as lambda * max(floor, 1 - t / T) over the online updates."""
        if int(self.online_total) == 0:
            return self.lam
        t = (int(self.updates) - int(self.online_start)) / int(self.online_total)
        return self.lam * max(self.lambda_floor, 1.0 - t)

    def step_schedule(self) -> None:
        self.updates += 1
        self.vae.requires_grad_(self.density_phase)  # frozen once trained

    def start_online(self, total_updates: int = 0) -> list:
        """The online phase begins: lambda cools from here over ``total_updates``, the discount rises to
        ``online_gamma``; returns the actor's and the critics' parameters, whose optimiser state the learner
        resets. Once: a loss already online (a resumed run, its discount in the state dict) is left as it is."""
        if int(self.online_total) != 0:
            return []
        self.online_start.fill_(int(self.updates))
        self.online_total.fill_(max(int(total_updates), 1))
        gamma = self.value_estimator.gamma
        if self.online_gamma is not None and self.online_gamma > float(gamma):
            gamma.fill_(self.online_gamma)
        return [*self.actor_network_params.flatten_keys().values(), *self.qvalue_network_params.flatten_keys().values()]

    def _load_from_state_dict(self, *args, **kwargs):
        super()._load_from_state_dict(*args, **kwargs)
        self.vae.requires_grad_(self.density_phase)

    @property
    def acting_policy(self):
        """The actor with Gaussian exploration noise (added only when exploring, as torchrl's module does)."""
        if self.__dict__["_policy"] is None:
            noise = AdditiveGaussianModule(self.actor_network.spec if hasattr(self.actor_network, "spec") else
                                           self._action_spec, sigma_init=self.exploration_noise,
                                           sigma_end=self.exploration_noise, annealing_num_steps=1)
            self.__dict__["_policy"] = TensorDictSequential(self.actor_network, noise)
        return self.__dict__["_policy"]

    # --------------------------------------------------------------- losses
    def density_loss(self, tensordict: TensorDictBase) -> torch.Tensor:
        obs, goal = (tensordict.get(k) for k in self.actor_network.in_keys)
        return self.vae.neg_elbo(obs, goal, tensordict.get(self.tensor_keys.action)).mean()

    def _pi(self, td: TensorDictBase, params) -> torch.Tensor:
        """pi(s, g) on ``params``: without swapping them into the module for :class:`TanhActor`'s layout."""
        if not self._ensemble["actor"]:
            with params.to_module(self.actor_network, preserve_module_state=False):
                return self.actor_network(td.select(*self.actor_network.in_keys, strict=False)).get(
                    self.tensor_keys.action)
        tree = self._module_tree(params)
        inputs = (td.get(k) for k in self.actor_network.in_keys)
        return tree["mid"] + tree["radius"] * torch.tanh(
            functional_forward(self.actor_network.module.net, tree["net"], *inputs)
        )

    def _q(self, td: TensorDictBase, action: torch.Tensor, params) -> torch.Tensor:
        """Q_i(s, action, g) of every head on ``params``: ``[E, *batch]``."""
        net, key = self.qvalue_network, self.tensor_keys.action
        if not self._ensemble["qvalue"]:  # torchrl's vmap over the stacked parameters
            q_td = td.select(*net.in_keys, strict=False).set(key, action)
            q_td = self._vmap_qvalue_network00(q_td.expand(self.num_qvalue_nets, *q_td.batch_size), params)
            return q_td.get(self.tensor_keys.state_action_value).squeeze(-1)
        inputs = (action if k == key else td.get(k) for k in net.in_keys)
        return ensemble_forward(net.module, self._module_tree(params), *inputs).squeeze(-1)

    def value_loss(self, tensordict: TensorDictBase) -> tuple[torch.Tensor, dict]:
        """TD3's critic loss: sum_i E[(Q_i(s, a, g) - r - gamma (1 - d) min_j Q'_j(s', pi'(s', g) + noise, g))^2],
        the target policy's noise clipped (TD3's target smoothing)."""
        action = tensordict.get(self.tensor_keys.action)
        noise = (torch.randn_like(action) * self.policy_noise).clamp(
            -self.noise_clip, self.noise_clip
        )  # TD3Loss's draw
        with torch.no_grad():
            next_td = tensordict.get("next")
            next_action = (self._pi(next_td, self.target_actor_network_params) + noise).clamp(
                self.min_action, self.max_action
            )
            next_value = self._q(next_td, next_action, self.target_qvalue_network_params).min(0)[0]
            target = self.value_estimator.value_estimate(tensordict, next_value=next_value.unsqueeze(-1)).squeeze(-1)
        q = self._q(tensordict, action, self.qvalue_network_params)
        return (q - target).pow(2).sum(0).mean(), {"td_error": (q - target).pow(2).detach()}

    def actor_loss(self, tensordict: TensorDictBase) -> tuple[torch.Tensor, dict]:
        """SPOT's actor loss: E[-Q_1(s, pi(s, g), g) / mean|Q_1| + lambda (-ELBO(pi(s, g) | s, g))]."""
        action = self._pi(tensordict, self.actor_network_params)
        q = self._q(tensordict, action, self._cached_detach_qvalue_network_params)[0]
        obs, goal = (tensordict.get(k) for k in self.actor_network.in_keys)
        penalty = self.vae.neg_elbo(obs, goal, action)
        loss = -q / q.abs().mean().detach() + self.lam_now * penalty
        return loss.mean(), {"spot_penalty": penalty.mean().detach(), "spot_lambda": torch.tensor(self.lam_now)}

    @dispatch
    def forward(self, tensordict: TensorDictBase) -> TensorDictBase:
        if self.density_phase:
            return TensorDict({"loss_vae": self.density_loss(tensordict)}, batch_size=[])
        loss_qvalue, _ = self.value_loss(tensordict)
        out = TensorDict({"loss_qvalue": loss_qvalue}, batch_size=[])
        if self.targets_due:  # the delayed actor: no loss term (no gradient) on the other updates
            loss_actor, info = self.actor_loss(tensordict)
            out.update({"loss_actor": loss_actor, **info})
        return out

    def param_groups(self, actor_lr: float, critic_lr: float) -> list[dict]:
        """Adam groups: the actor at ``actor_lr``, the critics at ``critic_lr``, the VAE at ``vae_lr``."""
        return [
            {"params": list(self.actor_network_params.flatten_keys().values()), "lr": actor_lr},
            {"params": list(self.qvalue_network_params.flatten_keys().values()), "lr": critic_lr},
            {"params": list(self.vae.parameters()), "lr": self.vae_lr},
        ]


__all__ = ["SPOTLoss"]
