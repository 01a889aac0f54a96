"""EGR-PO's offline stage (Algorithm 1, lines 1-7): V and pi_h trained together.

:class:`OfflineStage` builds the networks from a config and the dataset
(normalisers fitted on the data, saved with the models), runs one update of
both losses, and saves/loads complete checkpoints (models, optimisers, step,
every RNG stream), so a killed run resumes exactly. The Hydra app
``egrpo-pretrain`` (``recipes/pretrain.py``) drives it.
"""

from __future__ import annotations

import copy
from collections.abc import Mapping
from dataclasses import dataclass, field
from pathlib import Path

import torch
from tensordict import TensorDict
from tensordict.nn import TensorDictModule

from torchrl_egrpo.data.goal_sampling import GoalConditionedDataset
from torchrl_egrpo.modules import DiffusionSubgoalPolicy, GoalValueNetwork, Normalizer, SubgoalDenoiser, VPSchedule
from torchrl_egrpo.modules.networks import ObservationSelect
from torchrl_egrpo.objectives import GoalValueLoss, SubgoalDiffusionLoss
from torchrl_egrpo.objectives.soft_update import ForeachSoftUpdate
from torchrl_egrpo.runs.checkpoint import CHECKPOINT, atomic_save

__all__ = ["ValueConfig", "PolicyConfig", "OfflineStage"]

@dataclass
class ValueConfig:
    """V(s, g) (SPEC 1a). Paper: 512 x 3, lr 3e-4, batch 1024, gamma 0.99, tau 0.7, Polyak 0.005."""

    hidden: int = 512
    depth: int = 3
    act: str = "gelu"
    goal_rep_dim: int | None = None
    obs_dims: list | None = None  # observation entries V sees (None: all)
    gamma: float = 0.99
    expectile: float = 0.7
    polyak: float = 0.005
    lr: float = 3e-4
    mixture: tuple = (0.2, 0.5, 0.3)
    # The twin heads evaluated from their stacked parameters (modules/ensemble.py); the
    # vmap settings below apply only when that is off or the network is not one of ours.
    ensemble: bool = True
    # With ensemble off: loop over the twin heads instead of vmapping them (0.85 vs 0.87 of a plain loop
    # on 2 CPU cores; 1.02 vs 0.94 at the paper size, BENCHMARKS.md).
    deactivate_vmap: bool = True


@dataclass
class PolicyConfig:
    """pi_h (SPEC 1b). Official: 3 x 512 Mish, N = 5, alpha 1, awr x0; paper: 256 x 2, alpha 0.5."""

    hidden: int = 512
    depth: int = 3
    act: str = "mish"
    diffusion_steps: int = 5
    beta_min: float = 0.1
    beta_max: float = 10.0
    lr: float = 3e-4
    alpha: float = 0.5
    beta: float = 1.0
    awr: str = "x0"
    max_weight: float = 100.0
    mode: str = "abs"
    clip_denoised: float | None = 5.0
    obs_dims: list | None = None  # observation entries pi_h sees (None: all)
    mixture: tuple = (0.7, 0.3)
    subgoal_steps: int = 25


@dataclass
class OfflineStage:
    """Networks, losses, optimisers and RNG streams of the offline stage."""

    data: GoalConditionedDataset
    value_loss: GoalValueLoss
    target_updater: ForeachSoftUpdate
    policy: DiffusionSubgoalPolicy
    subgoal_loss: SubgoalDiffusionLoss
    value_optim: torch.optim.Optimizer
    policy_optim: torch.optim.Optimizer
    loss_generator: torch.Generator
    batch_size: int
    step: int = 0
    extra: dict = field(default_factory=dict)

    @classmethod
    def build(
        cls,
        observations: TensorDict,
        value_cfg: ValueConfig,
        policy_cfg: PolicyConfig,
        *,
        batch_size: int,
        success_threshold: float | None,
        seed: int,
        num_samples: int = 32,
    ) -> OfflineStage:
        """Fit normalisers on ``observations`` (the action-free dataset) and build everything.

        ``num_samples`` is M, the pi_h samples averaged per subgoal query (official: 32). It
        is not a training setting: the offline stage's updates do not depend on it, only its
        queries (the diagnostics, the online stage's subgoals) do.
        """
        if batch_size < 1:
            raise ValueError(f"batch_size must be >= 1, got {batch_size}")
        torch.manual_seed(seed)  # network initialisation
        data = GoalConditionedDataset(
            observations,
            gamma=value_cfg.gamma,
            value_mixture=value_cfg.mixture,
            high_level_mixture=policy_cfg.mixture,
            subgoal_steps=policy_cfg.subgoal_steps,
            success_threshold=success_threshold,
            generator=torch.Generator().manual_seed(seed),
        )
        obs_dim, goal_dim = data.observations.shape[-1], data.achieved_goals.shape[-1]

        def obs_normalizer(dims) -> Normalizer:
            select = ObservationSelect(obs_dim, dims)
            return Normalizer(select.out_dim).fit(select(data.observations))

        goal_norm = Normalizer(goal_dim).fit(data.achieved_goals)
        value_net = TensorDictModule(
            GoalValueNetwork(
                obs_dim,
                goal_dim,
                hidden=value_cfg.hidden,
                depth=value_cfg.depth,
                act=value_cfg.act,
                goal_rep_dim=value_cfg.goal_rep_dim,
                obs_dims=value_cfg.obs_dims,
                obs_normalizer=obs_normalizer(value_cfg.obs_dims),
                goal_normalizer=goal_norm,
            ),
            in_keys=["observation", "goal"],
            out_keys=["state_value"],
        )
        value_loss = GoalValueLoss(
            value_net,
            expectile=value_cfg.expectile,
            gamma=value_cfg.gamma,
            deactivate_vmap=value_cfg.deactivate_vmap,
            ensemble=value_cfg.ensemble,
        )
        target_updater = ForeachSoftUpdate(value_loss, tau=value_cfg.polyak)

        loss_generator = torch.Generator().manual_seed(seed + 1)
        probe = data.sample_high_level(min(20_000, 50 * data.num_rows))
        target = probe["subgoal"] - probe["achieved_goal"] if policy_cfg.mode == "diff" else probe["subgoal"]
        denoiser = SubgoalDenoiser(
            goal_dim,
            obs_dim,
            goal_dim,
            hidden=policy_cfg.hidden,
            depth=policy_cfg.depth,
            act=policy_cfg.act,
            obs_dims=policy_cfg.obs_dims,
            obs_normalizer=obs_normalizer(policy_cfg.obs_dims),
            goal_normalizer=copy.deepcopy(goal_norm),
        )
        policy = DiffusionSubgoalPolicy(
            denoiser,
            VPSchedule(policy_cfg.diffusion_steps, policy_cfg.beta_min, policy_cfg.beta_max),
            Normalizer(goal_dim).fit(target),
            mode=policy_cfg.mode,
            num_samples=num_samples,
            clip_denoised=policy_cfg.clip_denoised,
            generator=torch.Generator().manual_seed(seed + 2),
        )
        subgoal_loss = SubgoalDiffusionLoss(
            policy,
            value_loss.estimate_value,
            alpha=policy_cfg.alpha,
            beta=policy_cfg.beta,
            awr=policy_cfg.awr,
            max_weight=policy_cfg.max_weight,
            generator=loss_generator,
        )
        return cls(
            data=data,
            value_loss=value_loss,
            target_updater=target_updater,
            policy=policy,
            subgoal_loss=subgoal_loss,
            value_optim=torch.optim.Adam(value_loss.parameters(), lr=value_cfg.lr),
            policy_optim=torch.optim.Adam(policy.parameters(), lr=policy_cfg.lr),
            loss_generator=loss_generator,
            batch_size=batch_size,
        )

    # ------------------------------------------------------------------ update
    def update(self) -> dict[str, float]:
        """One gradient step of V (then its Polyak target) and one of pi_h."""
        value_batch = self.data.sample_value(self.batch_size)
        high_batch = self.data.sample_high_level(self.batch_size)
        v = self.value_loss(value_batch)
        self.value_optim.zero_grad(set_to_none=True)
        v["loss_value"].backward()
        self.value_optim.step()
        self.target_updater.step()
        p = self.subgoal_loss(high_batch)
        self.policy_optim.zero_grad(set_to_none=True)
        (p["loss_bc"] + p["loss_awr"]).backward()
        self.policy_optim.step()
        self.step += 1
        metrics = {**v.detach().to_dict(), **p.detach().to_dict()}
        for key, value in metrics.items():
            if not torch.isfinite(value):
                raise FloatingPointError(
                    f"non-finite {key} ({value.item()}) at update {self.step}: lower the learning rates or check the data"
                )
        return {k: float(val) for k, val in metrics.items()}

    # ------------------------------------------------------------- checkpoints
    def state_dict(self) -> dict:
        return {
            "step": self.step,
            "value_loss": self.value_loss.state_dict(),
            "policy": self.policy.state_dict(),
            "value_optim": self.value_optim.state_dict(),
            "policy_optim": self.policy_optim.state_dict(),
            "rng": {
                "torch": torch.get_rng_state(),
                "sampler": self.data.generator.get_state(),
                "loss": self.loss_generator.get_state(),
                "policy": self.policy.generator.get_state(),
            },
            "extra": self.extra,
        }

    def load_state_dict(self, state: Mapping) -> None:
        self.value_loss.load_state_dict(state["value_loss"])
        self.policy.load_state_dict(state["policy"])
        self.value_optim.load_state_dict(state["value_optim"])
        self.policy_optim.load_state_dict(state["policy_optim"])
        torch.set_rng_state(state["rng"]["torch"])
        self.data.generator.set_state(state["rng"]["sampler"])
        self.loss_generator.set_state(state["rng"]["loss"])
        self.policy.generator.set_state(state["rng"]["policy"])
        self.step = int(state["step"])
        self.extra = dict(state.get("extra", {}))

    def save(self, run_dir: str | Path, config: Mapping | None = None) -> Path:
        """Write ``checkpoint.pt`` atomically (a kill mid-write leaves the previous one intact)."""
        return atomic_save({**self.state_dict(), "config": dict(config or {})}, Path(run_dir) / CHECKPOINT)

    def load(self, run_dir: str | Path) -> dict:
        path = Path(run_dir) / CHECKPOINT
        try:
            state = torch.load(path, map_location="cpu", weights_only=False)
        except FileNotFoundError:
            raise FileNotFoundError(f"no pretrain checkpoint at {path}: run egrpo-pretrain first") from None
        self.load_state_dict(state)
        return state
