"""ExPLORe's (Li et al. 2023) use of the unlabelled prior data: dataset transitions labelled for the online task."""

from __future__ import annotations

import torch
from tensordict import TensorDict, TensorDictBase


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


__all__ = ["PriorTransitions"]
