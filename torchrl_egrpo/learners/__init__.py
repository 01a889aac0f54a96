"""Learners: the offline stage (V and pi_h), the baselines' offline phase, the online low-level learner, GCSL, and
the online loop."""

from torchrl_egrpo.learners.gcsl import GCSLLearner
from torchrl_egrpo.learners.loop import OnlineLoop
from torchrl_egrpo.learners.offline import OfflineStage, PolicyConfig, ValueConfig
from torchrl_egrpo.learners.offline_rl import OfflineRLPhase
from torchrl_egrpo.learners.online import OnlineLearner, make_online_learner, offline_rl_learner

__all__ = [
    "GCSLLearner",
    "OfflineRLPhase",
    "OfflineStage",
    "OnlineLearner",
    "OnlineLoop",
    "PolicyConfig",
    "ValueConfig",
    "make_online_learner",
    "offline_rl_learner",
]
