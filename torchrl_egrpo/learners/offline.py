"""EGR-PO's offline stage (Algorithm 1, lines 1-7): V and pi_h trained together.

:class:`OfflineStage` builds the networks from a config and the dataset
(normalisers fitted on the data, saved with the models), runs one update of
both losses, and saves/loads complete checkpoints (models, optimisers, step,
every RNG stream), so a killed run resumes exactly. ``egrpo-pretrain`` and
``egrpo-train`` (when the stage is missing) drive it through
``recipes/stages.py: train_offline_stage``.
"""

from __future__ import annotations

import copy
from collections.abc import Mapping
from dataclasses import dataclass, field
from pathlib import Path

import torch
from tensordict import TensorDict, TensorDictBase
from tensordict.nn import TensorDictModule

from torchrl_egrpo.data.goal_sampling import GoalConditionedDataset
from torchrl_egrpo.learners.optim import adam
from torchrl_egrpo.modules import (
    DiffusionSubgoalPolicy,
    GoalValueNetwork,
    NearestPoint,
    Normalizer,
    ReachableFrom,
    SubgoalDenoiser,
    VPSchedule,
)
from torchrl_egrpo.modules.networks import ObservationSelect
from torchrl_egrpo.objectives import GoalValueLoss, SubgoalDiffusionLoss
from torchrl_egrpo.objectives.soft_update import ForeachSoftUpdate
from torchrl_egrpo.runs.checkpoint import CHECKPOINT, atomic_save, load_checkpoint
from torchrl_egrpo.runs.device import rng_state, set_rng_state, to_device

__all__ = ["ValueConfig", "PolicyConfig", "OfflineStage"]


@dataclass
class ValueConfig:
    """The state-goal value V(s, g) of paper Sec. 4.1, Eq. 3 (twin heads with target copies), set by ``value.*``
    in recipes/conf/pretrain.yaml. Defaults are the paper's sizes; the cpu preset shrinks them."""

    hidden: int = 512
    """Width of each hidden layer of the MLP on concat(s, g) (paper Table 1: 512; ``value.hidden``)."""
    depth: int = 3
    """Hidden layers, each with LayerNorm (paper Table 1: 3; ``value.depth``)."""
    act: str = "gelu"
    """Hidden activation (paper Table 1: GELU; ``value.act``)."""
    goal_rep_dim: int | None = None
    """Output size of an optional length-normalised goal encoder (paper App. B: 10); ``None``: V reads the env's
    goal space, as the official code does on the mazes (``value.goal_rep_dim``)."""
    obs_dims: list | None = None
    """Observation entries V sees; ``None``: the whole state (``value.obs_dims`` = ``benchmark.offline_obs_dims``)."""
    gamma: float = 0.99
    """Discount of Eq. 3, also the trajectory goals' Geometric(1 - gamma) offset of paper App. A.2
    (paper Table 1: 0.99; ``value.gamma``)."""
    expectile: float = 0.7
    """IQL expectile tau of the loss L_2^tau in Eq. 3 (paper Table 1: 0.7; ``value.expectile``)."""
    polyak: float = 0.005
    """Polyak rate of the target value V-bar of Eq. 3 (paper Table 1: 0.005; ``value.polyak``, cpu preset 0.05)."""
    lr: float = 3e-4
    """Adam learning rate (paper Table 1: 3e-4; ``value.lr``, cpu preset 1e-3)."""
    mixture: tuple = (0.2, 0.5, 0.3)
    """Goal mixture (current state, future state of the trajectory, random state), summing to 1
    (paper App. A.2: 0.2 / 0.5 / 0.3; ``value.mixture``)."""
    ensemble: bool = True
    """Evaluate the twin heads from their stacked parameters (modules/ensemble.py); ``deactivate_vmap`` applies only
    when this is off or the network is not one of ours (``value.ensemble``: not in pretrain.yaml, add it with
    ``+value.ensemble=false``)."""
    deactivate_vmap: bool = True
    """With ``ensemble`` off: loop over the twin heads instead of vmapping them (0.85 vs 0.87 of a plain loop on
    2 CPU cores; 1.02 vs 0.94 at the paper size, BENCHMARKS.md); false on GPU (``value.deactivate_vmap``)."""


@dataclass
class PolicyConfig:
    """The diffusion subgoal policy pi_h(g_sub | s, g) of paper Sec. 4.1, Eqs. 4-7, set by ``policy.*`` in
    recipes/conf/pretrain.yaml. M, the number of pi_h samples averaged per subgoal query, is not here: it is
    ``subgoal.num_samples``, passed to ``OfflineStage.build(num_samples=...)``."""

    hidden: int = 512
    """Width of each hidden layer of the denoiser eps_phi (official: 512; paper Table 1: 256; ``policy.hidden``)."""
    depth: int = 3
    """Hidden layers of the denoiser (official: 3; paper Table 1: 2; ``policy.depth``)."""
    act: str = "mish"
    """Hidden activation of the denoiser (official: Mish; paper Table 1: GELU; ``policy.act``)."""
    diffusion_steps: int = 5
    """N, the denoising steps of Eq. 4, kept small in paper App. A.1 (official: 5; ``policy.diffusion_steps``)."""
    beta_min: float = 0.1
    """beta_min of the VP-SDE noise schedule, paper App. A.1, Eq. 12 (0.1; ``policy.beta_min``)."""
    beta_max: float = 10.0
    """beta_max of that schedule (paper App. A.1: 10; ``policy.beta_max``)."""
    lr: float = 3e-4
    """Adam learning rate (paper Table 1: 3e-4; ``policy.lr``)."""
    alpha: float = 0.5
    """alpha of Eq. 7, the weight of the AWR term, "diversity of subgoals" (paper Table 1: 0.5; official code: 1.0;
    ``policy.alpha``)."""
    beta: float = 1.0
    """AWR inverse temperature beta of Eq. 6 (paper Table 1: 1.0; ``policy.beta``)."""
    awr: str = "x0"
    """How the AWR term of Eq. 6 is computed: ``x0`` (official code: the weighted error of full N-step reverse-chain
    samples, with gradients through the chain) or ``eps`` (log pi as the negative ELBO surrogate, i.e. the weighted
    denoising loss) (``policy.awr``)."""
    max_weight: float = 100.0
    """Upper clip of the AWR weight exp(beta * A) (100; ``policy.max_weight``)."""
    advantage: str = "value"
    """The units of AWR's advantage A: ``value`` (paper App. A.3, Eq. 14: V(s_sub, g) - V(s, g)) or ``steps``
    (the steps nearer the goal V implies, which a discounted V's flattening far from the goal does not shrink;
    ``policy.advantage``)."""
    mode: str = "abs"
    """What the chain predicts: ``abs``, the subgoal, or ``diff``, its offset from achieved_goal(s) (official maze2d:
    ``pred_goal=diff``) (``policy.mode``, from ``benchmark.subgoal_mode``, default abs)."""
    clip_denoised: float | None = 5.0
    """Clamp of the predicted x0, in normalised units; ``None`` disables it (``policy.clip_denoised``)."""
    obs_dims: list | None = None
    """Observation entries pi_h sees; ``None``: the whole state
    (``policy.obs_dims`` = ``benchmark.offline_obs_dims``)."""
    mixture: tuple = (0.7, 0.3)
    """Goal mixture (future state of the trajectory, random state), summing to 1 (paper App. B: 0.7 / 0.3; official
    maze2d: 0.5 / 0.5; ``policy.mixture``)."""
    subgoal_steps: int = 25
    """k: the subgoal target is the state min(k, steps to the goal) ahead (paper App. A.2); paper App. B: 50 on
    AntMaze-Ultra, 15 on FetchReach, FetchPickAndPlace and SawyerReach, 25 elsewhere (``policy.subgoal_steps``,
    from ``benchmark.subgoal_steps``)."""


def _obs_normalizer(data: GoalConditionedDataset, dims) -> Normalizer:
    """A normaliser of the observation entries ``dims`` (None: all), fitted on the dataset."""
    select = ObservationSelect(data.observations.shape[-1], dims)
    return Normalizer(select.out_dim).fit(select(data.observations))


def _value_loss(data: GoalConditionedDataset, cfg: ValueConfig, goal_norm: Normalizer, device) -> GoalValueLoss:
    """V(s, g) and its expectile loss (paper Sec. 4.1, Eq. 3) on ``device``, the normalisers fitted on the data."""
    value_net = TensorDictModule(
        GoalValueNetwork(
            data.observations.shape[-1],
            data.achieved_goals.shape[-1],
            hidden=cfg.hidden,
            depth=cfg.depth,
            act=cfg.act,
            goal_rep_dim=cfg.goal_rep_dim,
            obs_dims=cfg.obs_dims,
            obs_normalizer=_obs_normalizer(data, cfg.obs_dims),
            goal_normalizer=goal_norm,
        ),
        in_keys=["observation", "goal"],
        out_keys=["state_value"],
    ).to(device)  # before the loss takes its parameters
    return GoalValueLoss(
        value_net, expectile=cfg.expectile, gamma=cfg.gamma, deactivate_vmap=cfg.deactivate_vmap, ensemble=cfg.ensemble
    ).to(device)


def _support_points(data: GoalConditionedDataset, support: str | None) -> NearestPoint | None:
    """The point set ``support`` moves subgoals onto: every state of the data, or those reachable in k steps."""
    if support == "points":
        return NearestPoint(data.achieved_goals)
    if support != "reachable":
        return None
    final = torch.arange(len(data.achieved_goals))  # each state's episode's last state (the last ones: themselves)
    final[data.row_state] = data.row_final_state
    return ReachableFrom(data.achieved_goals, final, horizon=data.subgoal_steps)


def _subgoal_policy(
    data: GoalConditionedDataset,
    cfg: PolicyConfig,
    goal_norm: Normalizer,
    num_samples: int,
    seed: int,
    support: str | None = "data",
    **query,
) -> DiffusionSubgoalPolicy:
    """pi_h (paper Sec. 4.1, Eq. 4); its output normaliser fitted on subgoals drawn from the data, its
    subgoals clamped to the box of the data's achieved goals (``support="data"``), then also moved onto the
    nearest of them (``"points"``) or of those the data reaches from the query's state in k steps
    (``"reachable"``), or left as they are (``None``)."""
    if support not in ("data", "points", "reachable", None):
        raise ValueError(f"subgoal support must be 'data', 'points', 'reachable' or null (None), got {support!r}")
    box = None if support is None else (data.achieved_goals.amin(0), data.achieved_goals.amax(0))
    probe = data.sample_high_level(min(20_000, 50 * data.num_rows))
    target = probe["subgoal"] - probe["achieved_goal"] if cfg.mode == "diff" else probe["subgoal"]
    obs_dim, goal_dim = data.observations.shape[-1], data.achieved_goals.shape[-1]
    denoiser = SubgoalDenoiser(
        goal_dim,
        obs_dim,
        goal_dim,
        hidden=cfg.hidden,
        depth=cfg.depth,
        act=cfg.act,
        obs_dims=cfg.obs_dims,
        obs_normalizer=_obs_normalizer(data, cfg.obs_dims),
        goal_normalizer=goal_norm,
    )
    return DiffusionSubgoalPolicy(
        denoiser,
        VPSchedule(cfg.diffusion_steps, cfg.beta_min, cfg.beta_max),
        Normalizer(goal_dim).fit(target),
        mode=cfg.mode,
        num_samples=num_samples,
        clip_denoised=cfg.clip_denoised,
        support=box,
        support_points=_support_points(data, support),
        generator=torch.Generator().manual_seed(seed),
        **query,
    )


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
    device: torch.device = torch.device("cpu")
    """Where the networks train; the dataset and the generators stay on the CPU, batches move across."""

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
        support: str | None = "data",
        select: str = "mean",
        goal_dims: tuple[int, ...] | None = None,
        device: torch.device | str = "cpu",
    ) -> OfflineStage:
        """Fit normalisers on ``observations`` (the action-free dataset) and build everything, the networks,
        losses and optimisers on ``device``.

        ``num_samples`` is M, the pi_h samples averaged per subgoal query (official: 32). It
        is not a training setting: the offline stage's updates do not depend on it, only its
        queries (the diagnostics, the online stage's subgoals) do. So is ``support``: ``"data"``
        clamps every subgoal pi_h returns to the box of the dataset's achieved goals, ``"points"`` then moves
        it onto the nearest of them (or the query's goal, where nearer), ``"reachable"`` onto the nearest of
        the states the data reaches in k steps from the data states nearest s, ``None`` leaves them as the
        chain gives them. And ``select``: how a query's M samples become one subgoal,
        their ``"mean"`` or the ``"path"`` pick by V (:class:`DiffusionSubgoalPolicy`; ``goal_dims``,
        the observation entries that are the achieved goal, is what it needs besides V).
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
        goal_norm = Normalizer(data.achieved_goals.shape[-1]).fit(data.achieved_goals)
        device = torch.device(device)
        value_loss = _value_loss(data, value_cfg, goal_norm, device)
        target_updater = ForeachSoftUpdate(value_loss, tau=value_cfg.polyak)
        loss_generator = torch.Generator().manual_seed(seed + 1)
        query = {
            "select": select,
            "goal_dims": goal_dims,
            "gamma": value_cfg.gamma,
            "value_fn": value_loss.estimate_value if select == "path" else None,  # the live V, trained with pi_h
        }
        policy = _subgoal_policy(data, policy_cfg, copy.deepcopy(goal_norm), num_samples, seed + 2, support, **query)
        policy = policy.to(device)
        subgoal_loss = SubgoalDiffusionLoss(
            policy,
            value_loss.estimate_value,
            alpha=policy_cfg.alpha,
            beta=policy_cfg.beta,
            awr=policy_cfg.awr,
            max_weight=policy_cfg.max_weight,
            advantage=policy_cfg.advantage,
            gamma=value_cfg.gamma,
            generator=loss_generator,
        )
        return cls(
            data=data,
            value_loss=value_loss,
            target_updater=target_updater,
            policy=policy,
            subgoal_loss=subgoal_loss,
            value_optim=adam(value_loss.parameters(), lr=value_cfg.lr),
            policy_optim=adam(policy.parameters(), lr=policy_cfg.lr),
            loss_generator=loss_generator,
            batch_size=batch_size,
            device=device,
        )

    # ------------------------------------------------------------------ update
    def update(self) -> dict[str, float]:
        """One gradient step of V (then its Polyak target) and one of pi_h."""
        value_batch = to_device(self.data.sample_value(self.batch_size), self.device)
        high_batch = to_device(self.data.sample_high_level(self.batch_size), self.device)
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

    def value(self, tensordict: TensorDictBase) -> torch.Tensor:
        """V(s, g) of ``tensordict`` (``observation``, ``goal``) on any device, returned on the input's
        (the diagnostics query a CUDA stage with CPU states)."""
        back = tensordict.device or torch.device("cpu")
        return self.value_loss.estimate_value(to_device(tensordict, self.device)).to(back)

    # ------------------------------------------------------------- checkpoints
    def state_dict(self) -> dict:
        return {
            "step": self.step,
            "value_loss": self.value_loss.state_dict(),
            "policy": self.policy.state_dict(),
            "value_optim": self.value_optim.state_dict(),
            "policy_optim": self.policy_optim.state_dict(),
            "rng": {
                **rng_state(self.device),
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
        set_rng_state(state["rng"], self.device)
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
            state = load_checkpoint(
                path, hint="delete it to train the offline stage again (egrpo-pretrain), or pass another run_dir"
            )
        except FileNotFoundError:
            raise FileNotFoundError(f"no pretrain checkpoint at {path}: run egrpo-pretrain first") from None
        self.load_state_dict(state)
        return state
