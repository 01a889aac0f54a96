"""The pieces the baselines add to the online pipeline (the sample-efficiency comparison).

Every baseline runs through the same env, collector, hindsight buffer,
evaluation and low-level networks as EGR-PO (``egrpo-train algo=<name>``);
what differs is assembled from these parts:

- :func:`final_goal_policy`: a "high-level policy" that proposes the task's
  final goal, so a low-level learner conditioned on ``subgoal`` becomes a
  plain goal-conditioned learner (SAC, SAC+HER, GCSL, ExPLORe and the
  ``egrpo_no_subgoal`` ablation);
- :class:`RNDBonus`: a random-network-distillation novelty bonus (Burda et
  al. 2019) whose predictor is trained by torchrl's :class:`RNDLoss`
  (``sac_rnd`` on next states, ExPLORe on state-action pairs);
- :class:`GCSLLearner`: goal-conditioned supervised learning (Ghosh et al.
  2021), maximum likelihood of the agent's own actions for the goals it
  reached later (hindsight relabelling with ``her_ratio = 1``);
- :class:`PriorTransitions`: ExPLORe's (Li et al. 2023) use of the unlabelled
  prior data: transitions sampled from the dataset, given the task's goals
  and an optimistic reward label, mixed into every batch.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence

import torch
from tensordict import TensorDict, TensorDictBase
from tensordict.nn import TensorDictModule
from tensordict.utils import NestedKey
from torch import nn
from torchrl.envs.transforms.rnd import RunningMeanStd
from torchrl.objectives import RNDLoss

from torchrl_egrpo.modules.networks import mlp
from torchrl_egrpo.modules.normalization import Normalizer


# ------------------------------------------------------------ final goal
class _FinalGoal(nn.Module):
    def forward(self, observation: torch.Tensor, goal: torch.Tensor) -> torch.Tensor:
        return goal.clone()


def final_goal_policy(out_key: NestedKey = "subgoal") -> TensorDictModule:
    """A subgoal "policy" for :class:`SubgoalTransform` that returns the final goal itself.

    Example:
        >>> env = TransformedEnv(make_goal_env("pointmaze_umaze"), SubgoalTransform(final_goal_policy()))
        >>> td = env.reset()   # td["subgoal"] == td["desired_goal"]
    """
    return TensorDictModule(_FinalGoal(), in_keys=["observation", "goal"], out_keys=[out_key])


# ------------------------------------------------------------------- RND
class RNDBonus(nn.Module):
    """Random network distillation: bonus = ||f(x) - f_target(x)||^2 / running std, times ``coef``.

    ``x`` is the concatenation of ``in_keys`` read from a batch, each normalised
    by its own :class:`Normalizer` (or passed through). The predictor is
    trained with torchrl's :class:`~torchrl.objectives.RNDLoss` on the same
    inputs (on ``update_fraction`` of each batch, the paper's 25%). The bonus
    is computed at update time with the current predictor (off-policy, so a
    stored bonus would go stale) and divided by the running standard
    deviation of the raw errors (:class:`RunningMeanStd`), then clipped at
    ``clip`` so that one novel state cannot dominate the TD targets.

    Args:
        in_keys: batch entries to concatenate (e.g. ``[("next", "observation")]``
            for RND on next states, ``["observation", "action"]`` for ExPLORe).
        in_dims: their sizes.
        normalizers: one per key (``None`` for none).

    Keyword Args:
        coef: bonus scale. hidden, depth, feature_dim: predictor and target MLPs.
        clip: upper bound of the normalised error.
    """

    def __init__(
        self,
        in_keys: Sequence[NestedKey],
        in_dims: Sequence[int],
        normalizers: Sequence[Normalizer | None] | None = None,
        *,
        coef: float = 1.0,
        hidden: int = 256,
        depth: int = 2,
        feature_dim: int = 64,
        clip: float = 5.0,
        update_fraction: float = 0.25,
    ):
        super().__init__()
        if not coef > 0:
            raise ValueError(f"RND coef must be > 0, got {coef}")
        self.in_keys = [tuple(k) if not isinstance(k, str) else k for k in in_keys]
        normalizers = list(normalizers) if normalizers is not None else [None] * len(in_keys)
        self.normalizers = nn.ModuleList([n if n is not None else nn.Identity() for n in normalizers])
        dim = sum(int(d) for d in in_dims)
        self.predictor = mlp(dim, feature_dim, hidden, depth, act="relu", layer_norm=False)
        self.target = mlp(dim, feature_dim, hidden, depth, act="relu", layer_norm=False)
        self.loss_module = RNDLoss(self.predictor, self.target, update_fraction=update_fraction)
        self.loss_module.set_keys(observation="rnd_input")
        self.error_stats = RunningMeanStd(shape=())
        self.coef, self.clip = float(coef), float(clip)

    def inputs(self, batch: TensorDictBase) -> torch.Tensor:
        return torch.cat([n(batch.get(k).float()) for n, k in zip(self.normalizers, self.in_keys)], -1)

    def loss(self, batch: TensorDictBase) -> torch.Tensor:
        x = self.inputs(batch)
        return self.loss_module(TensorDict({"rnd_input": x}, batch_size=x.shape[:-1]))["loss_predictor"]

    @torch.no_grad()
    def forward(self, batch: TensorDictBase) -> torch.Tensor:
        """The bonus of every row, ``[*batch, 1]`` (also updates the error statistics)."""
        x = self.inputs(batch)
        error = (self.predictor(x) - self.target(x)).pow(2).mean(-1)
        self.error_stats.update(error)
        scaled = error / self.error_stats.var.clamp_min(1e-8).sqrt()
        return self.coef * scaled.clamp_max(self.clip).unsqueeze(-1)


# ------------------------------------------------------------------ GCSL
class GCSLLearner:
    """Goal-conditioned supervised learning: maximise log pi(a | s, g) on hindsight-relabelled goals.

    The batch's goal (``subgoal``) is a state the agent reached later in the
    same episode (``HindsightReplayBuffer(her_ratio=1, offsets="future")``),
    so the stored action is a good action for it (Ghosh et al. 2021). The
    tanh-Gaussian actor is fitted by maximum likelihood; actions are kept
    just inside the bounds, where the tanh's inverse is finite.

    Same interface as :class:`OnlineLearner`: ``update(batch)``, ``actor``,
    ``updates``, ``state_dict`` / ``load_state_dict``.
    """

    guide_coef = 0.0

    def __init__(self, actor, lr: float = 3e-4, action_margin: float = 1e-3):
        self.actor = actor
        self.optim = torch.optim.Adam(actor.parameters(), lr=lr)
        spec = actor.spec["action"] if "action" in actor.spec.keys() else actor.spec
        low, high = spec.space.low, spec.space.high
        span = high - low
        self._low, self._high = low + action_margin * span, high - action_margin * span
        self.updates = 0

    def update(self, batch: TensorDictBase) -> dict[str, float]:
        dist = self.actor.get_dist(batch)
        action = batch.get("action").clamp(self._low, self._high)
        loss = -dist.log_prob(action).mean()
        if not torch.isfinite(loss):
            raise FloatingPointError(f"non-finite GCSL loss ({float(loss)}) at online update {self.updates + 1}")
        self.optim.zero_grad(set_to_none=True)
        loss.backward()
        self.optim.step()
        self.updates += 1
        return {"loss_actor": float(loss.detach())}

    def state_dict(self) -> dict:
        return {"actor": self.actor.state_dict(), "optim": self.optim.state_dict(), "updates": self.updates}

    def load_state_dict(self, state: Mapping) -> None:
        self.actor.load_state_dict(state["actor"])
        self.optim.load_state_dict(state["optim"])
        self.updates = int(state["updates"])


# ---------------------------------------------------------------- ExPLORe
class PriorTransitions:
    """The prior dataset's transitions, labelled for the online task on the fly (ExPLORe).

    ``sample(goals)`` draws ``len(goals)`` transitions uniformly, gives them the
    given goals (the online batch's task goals, so the prior data is labelled
    for the tasks being solved), the sparse reward of the goal-reaching task
    against them (-1, or 0 with termination within ``threshold``) and the
    flag ``optimistic = True``; the learner adds its RND bonus to those rows
    (the optimistic label). ExPLORe learns a reward model from the online
    data; here the task's reward is a known function of (achieved goal,
    goal), so it is used exactly, which can only help the baseline.

    Args:
        data: flat transitions with ``observation``, ``action``,
            ``achieved_goal`` and ``("next", "observation" / "achieved_goal")``
            (:func:`load_transitions` with ``with_actions=True``).
        threshold: success radius.
        goal_key: the key the learner reads the goal from.
        generator: for the indices.
    """

    def __init__(self, data: TensorDictBase, *, threshold: float, goal_key: str = "subgoal", generator=None):
        needed = ["observation", "action", ("next", "observation"), ("next", "achieved_goal")]
        keys = data.keys(True)
        missing = [k for k in needed if k not in keys]
        if missing:
            raise KeyError(f"prior transitions need {missing} (load them with with_actions=True)")
        self.data = data.select(*needed)
        self.threshold, self.goal_key, self.generator = float(threshold), goal_key, generator

    def __len__(self) -> int:
        return self.data.shape[0]

    def sample(self, goals: torch.Tensor) -> TensorDict:
        idx = torch.randint(len(self), (goals.shape[0],), generator=self.generator)
        td = self.data[idx].clone()
        success = (td.get(("next", "achieved_goal")) - goals).norm(dim=-1, keepdim=True) < self.threshold
        td.set(self.goal_key, goals)
        td.set(("next", self.goal_key), goals)
        td.set(("next", "reward"), success.float() - 1.0)
        td.set(("next", "terminated"), success)
        td.set(("next", "done"), success)
        td.set("optimistic", torch.ones_like(success))
        return td


__all__ = ["GCSLLearner", "PriorTransitions", "RNDBonus", "final_goal_policy"]
