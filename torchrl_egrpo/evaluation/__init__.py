"""Evaluation: rollouts (success rate, progress), the offline stage's diagnostics, statistics over runs."""

from torchrl_egrpo.evaluation.rollouts import euclidean, evaluate_success, goal_progress, progress_from_distances

__all__ = ["euclidean", "evaluate_success", "goal_progress", "progress_from_distances"]
