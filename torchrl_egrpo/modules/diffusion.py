"""Diffusion high-level policy pi_h(g_sub | s, g) (paper Sec. 4.1, Eq. 4; noise schedule App. A.1, Eq. 12).

Three separable parts, as in diffusion-policy codebases:

* :class:`VPSchedule` — the discretised VP-SDE noise schedule (Xiao et al. 2021)
  with ``N`` steps, ``add_noise`` and the DDPM reverse ``step``;
* :class:`SubgoalDenoiser` — ``eps_phi(x_i, i, s, g)``, an MLP with a sinusoidal
  time embedding;
* :class:`DiffusionSubgoalPolicy` — a TensorDict module reading ``observation``
  and ``goal`` and writing ``subgoal`` (goal space), sampling the reverse chain
  with an explicit ``torch.Generator`` (or injected noise).

Why not ``torchrl.modules.DiffusionActor`` / ``torchrl.objectives.DiffusionBCLoss``
(torchrl 0.14.1): the actor has a fixed linear DDPM schedule, a single
conditioning key, draws noise from the global RNG and offers no reverse chain
with gradients; the loss has no per-sample weights. EGR-PO needs the VP
schedule with N = 5, two conditioning inputs, seeded sampling, advantage
weights and (for ``awr: x0``) back-propagation through the whole chain.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence

import numpy as np
import torch
from scipy.spatial import cKDTree
from tensordict import TensorDict, TensorDictBase
from tensordict.nn import TensorDictModuleBase
from tensordict.utils import NestedKey
from torch import nn

from torchrl_egrpo.modules.networks import Mish, ObservationSelect, mlp
from torchrl_egrpo.modules.noise import randn
from torchrl_egrpo.modules.normalization import Normalizer

__all__ = [
    "VPSchedule",
    "sinusoidal_embedding",
    "SubgoalDenoiser",
    "DiffusionSubgoalPolicy",
    "NearestPoint",
    "ReachableFrom",
    "value_to_steps",
]


class NearestPoint:
    """The nearest of a fixed point set (e.g. the dataset's achieved goals) to each query, by Euclidean distance.

    A subgoal projected onto it lies where the data has been: in free space on PointMaze (its states
    never are inside walls; an ant's torso can brush into a wall's margin, so AntMaze's data has a few
    positions there), which a box clamp does not ensure. scipy's KD-tree answers the queries (a batch of
    a few thousand against a million points in milliseconds); the queries move to the CPU and back.
    ``keep`` (optional, ``[*batch, d]``) are per-query candidates taken instead wherever they are nearer,
    e.g. the query's own goal, which the data may never have reached.
    """

    def __init__(self, points: torch.Tensor | np.ndarray):
        points = np.asarray(torch.as_tensor(points, dtype=torch.float32).cpu())
        if points.ndim != 2 or len(points) == 0 or not np.isfinite(points).all():
            raise ValueError(f"support points must be a non-empty finite [N, d] array, got shape {points.shape}")
        self.points, self.tree = points, cKDTree(points)

    @property
    def dim(self) -> int:
        return self.points.shape[1]

    def __call__(
        self, x: torch.Tensor, keep: torch.Tensor | None = None, *, origin: torch.Tensor | None = None
    ) -> torch.Tensor:
        """The nearest point to each query (``origin``, the query's own state, is for :class:`ReachableFrom`)."""
        if x.shape[-1] != self.dim:
            raise ValueError(f"queries of size {x.shape[-1]} against {self.dim}-d support points")
        _, index = self.tree.query(x.detach().reshape(-1, self.dim).cpu().double().numpy())
        return self._or_keep(x, index, keep)

    def _or_keep(self, x: torch.Tensor, index: np.ndarray, keep: torch.Tensor | None) -> torch.Tensor:
        """The points at ``index`` (one per query), or ``keep`` where it is nearer to the query."""
        near = torch.as_tensor(self.points[index], dtype=x.dtype, device=x.device).reshape(x.shape)
        if keep is None:
            return near
        keep = keep.to(x.device, x.dtype).expand_as(x)
        nearer = (x - keep).norm(dim=-1) < (x - near).norm(dim=-1)
        return torch.where(nearer.unsqueeze(-1), keep, near)


class ReachableFrom(NearestPoint):
    """The nearest of the data states the data reaches from near an origin within ``horizon`` steps.

    For an origin o (the query's state), the candidates are the ``horizon + 1`` states from each of the
    ``neighbours`` data states nearest o, along their own episodes (up to each episode's last state):
    the data's subgoals of o, pi_h's own training targets (paper App. A.2: the state k steps ahead in
    the trajectory) for states like o. A query ``x`` moved onto them is where the data has gone from o
    in k steps, so mostly on the side of a wall that o reaches, which the nearest of all the data's
    states (:class:`NearestPoint`) often is not. Mostly: the neighbours are the nearest by straight line,
    so near a thin wall some start on its other side, and ``keep`` (taken where nearer, as there) may
    lie across a wall.

    Args:
        points: the state table, ``[N, d]`` (an episode's states at consecutive indices).
        final: each state's episode's last index, ``[N]``.
        horizon: the steps ahead (k, the subgoal steps).
        neighbours: how many data states near the origin start a candidate path.
    """

    def __init__(self, points, final, horizon: int, neighbours: int = 32):
        super().__init__(points)
        final = np.asarray(torch.as_tensor(final).cpu(), dtype=np.int64)
        if final.shape != (len(self.points),) or (final < np.arange(len(final))).any() or (final >= len(final)).any():
            raise ValueError("final must give each state's episode's last index, at or after the state's own")
        if horizon < 1 or neighbours < 1:
            raise ValueError(f"horizon and neighbours must be >= 1, got {horizon} and {neighbours}")
        self.final, self.horizon, self.neighbours = final, int(horizon), min(int(neighbours), len(self.points))

    def __call__(self, x: torch.Tensor, keep: torch.Tensor | None = None, *, origin: torch.Tensor | None = None):
        if origin is None:
            raise ValueError("the reachable support needs the query's own state (origin: its achieved goal)")
        if x.shape[-1] != self.dim or origin.shape != x.shape:
            raise ValueError(f"queries {tuple(x.shape)} and origins {tuple(origin.shape)} against {self.dim}-d states")
        flat = x.detach().reshape(-1, self.dim).cpu().double().numpy()
        start = origin.detach().reshape(-1, self.dim).cpu().double().numpy()
        _, near = self.tree.query(start, self.neighbours)  # [B, n]
        near = near.reshape(len(start), -1)
        path = near[..., None] + np.arange(self.horizon + 1)  # [B, n, H + 1], clipped at each episode's end
        cand = np.minimum(path, self.final[near][..., None]).reshape(len(start), -1)
        dist = ((self.points[cand] - flat[:, None]) ** 2).sum(-1)  # [B, n (H + 1)]
        return self._or_keep(x, cand[np.arange(len(cand)), dist.argmin(-1)], keep)


class VPSchedule(nn.Module):
    r"""Discretised VP-SDE schedule: :math:`\beta_i = 1 - \exp(-\beta_{min}/N - \tfrac12(\beta_{max}-\beta_{min})(2i-1)/N^2)`.

    Indices ``i`` run over ``1..N`` (``i = 0`` is clean data). Buffers are
    indexed by ``i`` directly (entry 0 is the clean-data convention:
    ``alpha_bar[0] = 1``).

    Example:
        >>> s = VPSchedule(5)
        >>> s.betas.shape, float(s.alpha_bars[0])
        (torch.Size([6]), 1.0)
    """

    def __init__(self, num_steps: int = 5, beta_min: float = 0.1, beta_max: float = 10.0):
        super().__init__()
        if num_steps < 1:
            raise ValueError(f"number of diffusion steps N must be >= 1, got {num_steps}")
        if not 0 < beta_min < beta_max:
            raise ValueError(f"need 0 < beta_min < beta_max, got {beta_min}, {beta_max}")
        self.num_steps = num_steps
        i = torch.arange(1, num_steps + 1, dtype=torch.float64)
        betas = 1 - torch.exp(-beta_min / num_steps - 0.5 * (beta_max - beta_min) * (2 * i - 1) / num_steps**2)
        betas = torch.cat([torch.zeros(1, dtype=torch.float64), betas])
        alphas = 1 - betas
        alpha_bars = torch.cumprod(alphas, 0)
        prev = torch.cat([torch.ones(1, dtype=torch.float64), alpha_bars[:-1]])
        # posterior q(x_{i-1} | x_i, x_0) = N(c0 x_0 + ci x_i, var)
        post_var = betas * (1 - prev) / (1 - alpha_bars).clamp_min(1e-12)
        self._coefficients: list | None = None  # step_coefficients' floats, from the buffers below
        for name, value in {
            "betas": betas,
            "alphas": alphas,
            "alpha_bars": alpha_bars,
            "post_coef_x0": betas * prev.sqrt() / (1 - alpha_bars).clamp_min(1e-12),
            "post_coef_xt": (1 - prev) * alphas.sqrt() / (1 - alpha_bars).clamp_min(1e-12),
            "post_std": post_var.clamp_min(0).sqrt(),
        }.items():
            self.register_buffer(name, value.float())

    def _at(self, buf: torch.Tensor, i: torch.Tensor, like: torch.Tensor) -> torch.Tensor:
        return buf[i].reshape(*i.shape, *([1] * (like.ndim - i.ndim)))

    def add_noise(self, x0: torch.Tensor, i: torch.Tensor, eps: torch.Tensor) -> torch.Tensor:
        """``sqrt(abar_i) x0 + sqrt(1 - abar_i) eps``."""
        ab = self._at(self.alpha_bars, i, x0)
        return ab.sqrt() * x0 + (1 - ab).sqrt() * eps

    def predict_x0(self, x_i: torch.Tensor, i: torch.Tensor, eps_hat: torch.Tensor) -> torch.Tensor:
        ab = self._at(self.alpha_bars, i, x_i)
        return (x_i - (1 - ab).sqrt() * eps_hat) / ab.sqrt()

    def step(
        self, x_i: torch.Tensor, i: torch.Tensor, eps_hat: torch.Tensor, noise: torch.Tensor, clip: float | None = None
    ) -> torch.Tensor:
        """One DDPM reverse step x_i -> x_{i-1} (no noise is added at i = 1)."""
        x0 = self.predict_x0(x_i, i, eps_hat)
        if clip is not None:
            x0 = x0.clamp(-clip, clip)
        mean = self._at(self.post_coef_x0, i, x_i) * x0 + self._at(self.post_coef_xt, i, x_i) * x_i
        return mean + self._at(self.post_std, i, x_i) * noise

    def step_coefficients(self) -> list[tuple[float, float, float, float, float]]:
        """Per index i (entry 0 unused): (sqrt(1 - abar), 1 / sqrt(abar), c_x0, c_xt, std) as Python floats.

        For :meth:`step_at`: a chain where every row is at the same index needs
        no per-row gathers of the buffers (a fifth of a subgoal query's ops at
        M = 32). Computed once (reading the buffers syncs a GPU) and again after
        the schedule is moved, cast or loaded.
        """
        if self._coefficients is None:
            self._coefficients = self._step_coefficients()
        return self._coefficients

    def _apply(self, fn, *args, **kwargs):
        self._coefficients = None
        return super()._apply(fn, *args, **kwargs)

    def _load_from_state_dict(self, *args, **kwargs):
        self._coefficients = None
        return super()._load_from_state_dict(*args, **kwargs)

    def _step_coefficients(self) -> list[tuple[float, float, float, float, float]]:
        cols = (
            (1 - self.alpha_bars).sqrt(),
            self.alpha_bars.sqrt().reciprocal(),
            self.post_coef_x0,
            self.post_coef_xt,
            self.post_std,
        )
        return list(zip(*(c.tolist() for c in cols)))

    @staticmethod
    def step_at(
        x_i: torch.Tensor,
        coefficients: tuple[float, float, float, float, float],
        eps_hat: torch.Tensor,
        noise: torch.Tensor | None,
        clip: float | None = None,
    ) -> torch.Tensor:
        """:meth:`step` with every row at one index, from that index's :meth:`step_coefficients`."""
        sqrt_one_minus, inv_sqrt, c_x0, c_xt, std = coefficients
        x0 = torch.add(x_i, eps_hat, alpha=-sqrt_one_minus) * inv_sqrt
        if clip is not None:
            x0 = x0.clamp(-clip, clip)
        mean = torch.add(x0 * c_x0, x_i, alpha=c_xt)
        return mean if noise is None else torch.add(mean, noise, alpha=std)


def sinusoidal_embedding(i: torch.Tensor, dim: int) -> torch.Tensor:
    """Transformer-style sin/cos embedding of (float) step indices, ``[..., dim]``."""
    half = dim // 2
    freqs = torch.exp(-math.log(10000.0) * torch.arange(half, device=i.device, dtype=torch.float32) / max(half - 1, 1))
    angles = i.float().unsqueeze(-1) * freqs
    return torch.cat([angles.sin(), angles.cos()], dim=-1)


class SubgoalDenoiser(nn.Module):
    """eps_phi(x_i, i, s, g): MLP over concat(x_i, time embedding, norm(s), norm(g)).

    ``obs_dims`` selects the observation entries it sees (all when ``None``).

    Official EGR-PO code: 3 x 512 Mish; paper Table 1: 2 x 256.
    """

    def __init__(
        self,
        subgoal_dim: int,
        obs_dim: int,
        goal_dim: int,
        *,
        hidden: int = 512,
        depth: int = 3,
        act: str = "mish",
        time_dim: int = 16,
        obs_dims: Sequence[int] | None = None,
        obs_normalizer: Normalizer | None = None,
        goal_normalizer: Normalizer | None = None,
    ):
        super().__init__()
        self.time_dim = time_dim
        self.select = ObservationSelect(obs_dim, obs_dims)
        obs_dim = self.select.out_dim
        self.obs_normalizer = obs_normalizer if obs_normalizer is not None else Normalizer(obs_dim)
        self.goal_normalizer = goal_normalizer if goal_normalizer is not None else Normalizer(goal_dim)
        self.time_mlp = nn.Sequential(nn.Linear(time_dim, 2 * time_dim), Mish(), nn.Linear(2 * time_dim, time_dim))
        self.net = mlp(subgoal_dim + time_dim + obs_dim + goal_dim, subgoal_dim, hidden, depth, act, layer_norm=False)

    def forward(
        self, x_i: torch.Tensor, i: torch.Tensor, observation: torch.Tensor, goal: torch.Tensor
    ) -> torch.Tensor:
        return self.denoise(x_i, self.time_features(i), self.condition(observation, goal))

    def time_features(self, i: torch.Tensor) -> torch.Tensor:
        """The embedded step index, ``[*i.shape, time_dim]``."""
        return self.time_mlp(sinusoidal_embedding(i, self.time_dim))

    def condition(self, observation: torch.Tensor, goal: torch.Tensor) -> torch.Tensor:
        """The normalised (s, g) the denoiser is conditioned on, ``[..., obs + goal]``."""
        return torch.cat([self.obs_normalizer(self.select(observation)), self.goal_normalizer(goal)], dim=-1)

    def denoise(self, x_i: torch.Tensor, time_features: torch.Tensor, condition: torch.Tensor) -> torch.Tensor:
        """eps_phi from the parts :meth:`forward` computes (a reverse chain computes the condition once)."""
        return self.net(torch.cat([x_i, time_features, condition], dim=-1))


def value_to_steps(value: torch.Tensor, gamma: float, max_steps: float = 1e4) -> torch.Tensor:
    """The steps to the goal a discounted V implies: V is the return of -1 per step until the goal,
    V = -(1 - gamma^d) / (1 - gamma), so d = log(1 + (1 - gamma) V) / log(gamma).

    A V at or past the horizon's bound -1 / (1 - gamma) counts as ``max_steps``.
    """
    if not 0.0 < gamma < 1.0:
        raise ValueError(f"gamma must be in (0, 1), got {gamma}")
    inside = (1.0 + (1.0 - gamma) * value).clamp(min=gamma**max_steps, max=1.0)
    return torch.log(inside) / math.log(gamma)


class DiffusionSubgoalPolicy(TensorDictModuleBase):
    """pi_h(g_sub | s, g): reads ``observation`` and ``goal``, writes ``subgoal`` (goal space).

    The chain runs in the normalised target space of ``target_normalizer``:
    the absolute subgoal (``mode="abs"``) or its offset from the achieved goal
    of ``s`` (``mode="diff"``, official maze2d ``pred_goal=diff``; reads
    ``achieved_goal``). Online, the subgoal is the mean of ``num_samples``
    samples (official: 32), one sample (``num_samples=1``) or, with
    ``select="path"``, the sample V puts on the shortest way (:meth:`subgoal`).

    Args:
        denoiser: a :class:`SubgoalDenoiser`.
        schedule: a :class:`VPSchedule`.
        target_normalizer: a fitted :class:`Normalizer` of the regression target.

    Keyword Args:
        mode: ``"abs"`` or ``"diff"``.
        num_samples: M, samples averaged per query.
        generator: the ``torch.Generator`` used when ``sample`` gets none.
        clip_denoised: clamp each predicted x0 to +-clip (normalised units); ``None`` disables.
        support: ``(low, high)`` goal-space bounds the subgoal (:meth:`subgoal`, what ``forward``
            writes) is clamped to, e.g. the box of the dataset's achieved goals (so no subgoal
            leaves the region the data covers: off the map, or far outside the normaliser's range,
            which ``clip_denoised`` alone allows: 5 normalised units is several maze cells);
            ``None`` disables. The box is widened to hold the query's goal (a task goal the data
            never reached stays proposable). The subgoal is clamped, not each sample: a sample
            outside moves the mean as it did, and the clamp acts only when the mean (or the pick)
            itself lies outside. (Clamping each sample first would pull the samples of a barely
            trained pi_h to the box's corners, and their mean to its centre.) :meth:`sample`
            returns the chain's samples as they are.
        support_points: the dataset's achieved goals (``[N, goal_dim]``, or a :class:`NearestPoint` of them): the
            subgoal becomes the nearest of them, or the query's goal where that is nearer (after the box clamp).
            A subgoal then lies where the data has been: never inside a PointMaze wall, which a box does not
            ensure (a diffusion sample near a wall lands in it as readily as beside it). A :class:`ReachableFrom` keeps it
            to the states the data reaches from the query's state within k steps (reads ``achieved_goal``).
            ``None`` (default, the paper's) leaves the subgoal where the mean (or the pick) is.
        select: how the M samples of a query become one subgoal: ``"mean"`` (official) or ``"path"``,
            the sample on the shortest estimated way, argmin_j d(s, g_j) + d(s_j, g), where s_j is s
            with its goal entries (``goal_dims``) set to g_j and d the steps V implies: V is the
            discounted return of -1 per step, V = -(1 - gamma^d) / (1 - gamma), so
            d = log(1 + (1 - gamma) V) / log(gamma). (Summing the V themselves would not add the
            path lengths: for a fixed total it is largest at the ends, and favours samples that
            do not move.) d(s, g_j) is short-range, so it scores whether g_j is reachable from s
            (a sample across a wall is far from s by V) even where V(s_j, g) is flat.
        value_fn: V, a TensorDict (``observation``, ``goal``) -> ``[..., 1]`` on the policy's device
            (e.g. :meth:`~torchrl_egrpo.objectives.GoalValueLoss.estimate_value`, live weights: a
            pickled policy carries its loss along); ``select="path"`` only.
        goal_dims: the observation entries the achieved goal is (PointMaze: ``(0, 1)``); ``"path"`` only.
        gamma: V's discount (``"path"`` only; default 0.99).
        in_keys: (observation, goal[, achieved_goal]) keys; out_keys: (subgoal,).

    Example:
        >>> policy = DiffusionSubgoalPolicy(SubgoalDenoiser(2, 4, 2, hidden=32, depth=2), VPSchedule(5),
        ...                                 Normalizer(2), num_samples=4,
        ...                                 generator=torch.Generator().manual_seed(0))
        >>> td = policy(TensorDict({"observation": torch.zeros(3, 4), "goal": torch.ones(3, 2)}, [3]))
        >>> td["subgoal"].shape
        torch.Size([3, 2])
    """

    def __init__(
        self,
        denoiser: SubgoalDenoiser,
        schedule: VPSchedule,
        target_normalizer: Normalizer,
        *,
        mode: str = "abs",
        num_samples: int = 32,
        generator: torch.Generator | None = None,
        clip_denoised: float | None = 5.0,
        support: tuple[torch.Tensor, torch.Tensor] | None = None,
        support_points: torch.Tensor | NearestPoint | None = None,
        select: str = "mean",
        value_fn: Callable[[TensorDictBase], torch.Tensor] | None = None,
        goal_dims: Sequence[int] | None = None,
        gamma: float = 0.99,
        in_keys: Sequence[NestedKey] | None = None,
        out_keys: Sequence[NestedKey] | None = None,
    ):
        super().__init__()
        if mode not in ("abs", "diff"):
            raise ValueError(f"subgoal mode must be 'abs' or 'diff', got {mode!r}")
        if num_samples < 1:
            raise ValueError(f"num_samples must be >= 1, got {num_samples}")
        if select not in ("mean", "path"):
            raise ValueError(f"subgoal select must be 'mean' or 'path', got {select!r}")
        if select == "path" and (value_fn is None or goal_dims is None):
            raise ValueError("select='path' needs value_fn (V) and goal_dims (the observation's goal entries)")
        if not 0.0 < gamma < 1.0:
            raise ValueError(f"gamma must be in (0, 1), got {gamma}")
        self.select, self.goal_dims, self.gamma = select, None if goal_dims is None else list(goal_dims), float(gamma)
        self.__dict__["value_fn"] = value_fn  # not a submodule: V belongs to its loss (and moves with it)
        self.denoiser, self.schedule, self.target_normalizer = denoiser, schedule, target_normalizer
        self.mode, self.num_samples, self.generator, self.clip_denoised = mode, num_samples, generator, clip_denoised
        reads_state = mode == "diff" or isinstance(support_points, ReachableFrom)
        default_in = ["observation", "goal"] + (["achieved_goal"] if reads_state else [])
        self.in_keys = list(in_keys) if in_keys is not None else default_in
        self.out_keys = list(out_keys) if out_keys is not None else ["subgoal"]
        self.subgoal_dim = target_normalizer.loc.numel()
        # not persistent: the box is the data's, rebuilt with the policy (checkpoints from before it load as they are)
        low, high = (None, None) if support is None else (torch.as_tensor(b, dtype=torch.float32) for b in support)
        if low is not None:
            shape = torch.Size([self.subgoal_dim])
            if low.shape != shape or high.shape != shape or (low > high).any():
                raise ValueError(f"support must be (low, high) of shape ({self.subgoal_dim},) with low <= high")
        self.register_buffer("support_low", low, persistent=False)
        self.register_buffer("support_high", high, persistent=False)
        if support_points is not None and not isinstance(support_points, NearestPoint):
            support_points = NearestPoint(support_points)
        if support_points is not None and support_points.dim != self.subgoal_dim:
            raise ValueError(f"support points of size {support_points.dim}, subgoals of size {self.subgoal_dim}")
        if isinstance(support_points, ReachableFrom) and len(self.in_keys) < 3:
            raise ValueError(
                "the reachable support reads the query's own state: in_keys needs (observation, goal, achieved_goal)"
            )
        self.support_points = support_points  # not a buffer either: the data's, rebuilt with the policy

    @property
    def support(self) -> tuple[torch.Tensor, torch.Tensor] | None:
        """The goal-space box subgoals are clamped to, or ``None``."""
        return None if self.support_low is None else (self.support_low, self.support_high)

    def with_generator(self, generator: torch.Generator) -> DiffusionSubgoalPolicy:
        """The same pi_h (shared networks, settings and keys) drawing from ``generator``.

        E.g. an evaluation env's own copy, so that its draws leave the training
        env's random stream as it is.
        """
        return DiffusionSubgoalPolicy(
            self.denoiser,
            self.schedule,
            self.target_normalizer,
            mode=self.mode,
            num_samples=self.num_samples,
            generator=generator,
            clip_denoised=self.clip_denoised,
            support=self.support,
            support_points=self.support_points,  # the same tree: not rebuilt per copy
            select=self.select,
            value_fn=self.value_fn,
            goal_dims=self.goal_dims,
            gamma=self.gamma,
            in_keys=self.in_keys,
            out_keys=self.out_keys,
        )

    def to_goal_space(self, x0: torch.Tensor, achieved_goal: torch.Tensor | None) -> torch.Tensor:
        """The goal-space subgoal of a normalised chain output (before the :attr:`support` clamp)."""
        g = self.target_normalizer.inverse(x0)
        if self.mode == "diff":
            if achieved_goal is None:
                raise ValueError("mode='diff' needs the achieved goal of the current state")
            g = g + achieved_goal
        return g

    def target(self, subgoal: torch.Tensor, achieved_goal: torch.Tensor | None) -> torch.Tensor:
        """The normalised regression target of a goal-space subgoal."""
        if self.mode == "diff":
            subgoal = subgoal - achieved_goal
        return self.target_normalizer(subgoal)

    def sample_chain(
        self,
        observation: torch.Tensor,
        goal: torch.Tensor,
        *,
        generator: torch.Generator | None = None,
        noise: torch.Tensor | None = None,
    ) -> torch.Tensor:
        """Run the N-step reverse chain; returns x0 in normalised target space.

        Gradients flow through the chain (used by the ``awr: x0`` loss); wrap
        in ``torch.no_grad()`` for acting. ``noise`` (``[N + 1, *batch, d]``:
        x_N and the N step noises) makes the draw fully deterministic.
        """
        gen = generator if generator is not None else self.generator
        n = self.schedule.num_steps
        shape = (*observation.shape[:-1], self.subgoal_dim)
        if noise is None:
            noise = randn((n + 1, *shape), generator=gen, device=observation.device)
        # every row is at the same step: the condition once per chain, the time features and the
        # schedule's coefficients once per step (the same values as SubgoalDenoiser.forward / step)
        den = self.denoiser
        condition = den.condition(observation, goal)
        steps = torch.arange(n + 1, device=observation.device)
        times = den.time_features(steps)  # [N + 1, time_dim]
        coefficients = self.schedule.step_coefficients()
        x = noise[0]
        for step in range(n, 0, -1):
            eps_hat = den.denoise(x, times[step].expand(*shape[:-1], times.shape[-1]), condition)
            x = self.schedule.step_at(
                x, coefficients[step], eps_hat, noise[step] if step > 1 else None, self.clip_denoised
            )
        return x

    def sample(
        self,
        observation: torch.Tensor,
        goal: torch.Tensor,
        achieved_goal: torch.Tensor | None = None,
        *,
        num_samples: int | None = None,
        generator: torch.Generator | None = None,
    ) -> torch.Tensor:
        """``num_samples`` goal-space subgoals per input, ``[*batch, M, goal_dim]``.

        The inputs may be on any device: the chain runs on the policy's, and the
        subgoals come back on the observation's (a CPU env querying a CUDA pi_h)."""
        m = num_samples or self.num_samples
        back, device = observation.device, self.target_normalizer.loc.device
        if back != device:
            observation, goal = observation.to(device), goal.to(device)
            achieved_goal = achieved_goal.to(device) if achieved_goal is not None else None
        obs = observation.unsqueeze(-2).expand(*observation.shape[:-1], m, observation.shape[-1])
        g = goal.unsqueeze(-2).expand(*goal.shape[:-1], m, goal.shape[-1])
        x0 = self.sample_chain(obs, g, generator=generator)
        ag = achieved_goal.unsqueeze(-2) if achieved_goal is not None else None
        return self.to_goal_space(x0, ag).to(back)

    @torch.no_grad()
    def subgoal(
        self,
        observation: torch.Tensor,
        goal: torch.Tensor,
        achieved_goal: torch.Tensor | None = None,
        *,
        num_samples: int | None = None,
        generator: torch.Generator | None = None,
    ) -> torch.Tensor:
        """One subgoal per input, ``[*batch, goal_dim]``: the M samples' mean or the ``"path"`` pick, in the support."""
        samples = self.sample(observation, goal, achieved_goal, num_samples=num_samples, generator=generator)
        sub = samples.mean(-2) if self.select == "mean" else self.shortest_path_sample(observation, goal, samples)
        return self.to_support(sub, goal, achieved_goal)

    def to_support(
        self, subgoal: torch.Tensor, goal: torch.Tensor, achieved_goal: torch.Tensor | None = None
    ) -> torch.Tensor:
        """``subgoal`` inside :attr:`support`, widened to hold ``goal`` (a task goal the data never reached
        stays proposable), then onto the nearest of :attr:`support_points` (or ``goal``, where nearer; of the
        states reachable from ``achieved_goal``, the query's own, for a :class:`ReachableFrom`); as it is
        without either."""
        goal = goal.to(subgoal.device)
        if self.support_low is not None:
            low, high = self.support_low.to(subgoal.device), self.support_high.to(subgoal.device)
            subgoal = torch.clamp(subgoal, torch.minimum(low, goal), torch.maximum(high, goal))
        if self.support_points is not None:
            subgoal = self.support_points(subgoal, keep=goal, origin=achieved_goal)
        return subgoal

    def steps(self, value: torch.Tensor) -> torch.Tensor:
        """The steps to the goal V implies (:func:`value_to_steps` with V's ``gamma``)."""
        return value_to_steps(value, self.gamma)

    def shortest_path_sample(self, observation: torch.Tensor, goal: torch.Tensor, samples: torch.Tensor):
        """The sample of ``samples`` (``[*batch, M, d]``) with the fewest steps d(s, g_j) + d(s_j, g) by V;
        ties (e.g. several samples on a shortest way) go to the one nearer the goal."""
        back, device = samples.device, self.target_normalizer.loc.device
        obs = observation.to(device).unsqueeze(-2).expand(*samples.shape[:-1], observation.shape[-1])
        g = goal.to(device).unsqueeze(-2).expand_as(samples)
        cand = samples.to(device)
        at_cand = obs.clone()
        at_cand[..., self.goal_dims] = cand
        batch = cand.shape[:-1]
        to_cand = self.value_fn(TensorDict({"observation": obs, "goal": cand}, batch)).reshape(batch)
        from_cand = self.value_fn(TensorDict({"observation": at_cand, "goal": g}, batch)).reshape(batch)
        from_steps = self.steps(from_cand)
        total = self.steps(to_cand) + from_steps
        # the shortest way, then the one nearest the goal: a tie-break of 1e-3 steps per step left
        best = (total + 1e-3 * from_steps).argmin(-1, keepdim=True)  # [*batch, 1]
        return cand.gather(-2, best.unsqueeze(-1).expand(*best.shape, cand.shape[-1])).squeeze(-2).to(back)

    @torch.no_grad()
    def forward(self, tensordict: TensorDictBase) -> TensorDictBase:
        obs, goal = tensordict.get(self.in_keys[0]), tensordict.get(self.in_keys[1])
        ag = tensordict.get(self.in_keys[2]) if len(self.in_keys) > 2 else None
        tensordict.set(self.out_keys[0], self.subgoal(obs, goal, ag))
        return tensordict
