"""RIS (Chane-Sane, Schmid and Laptev, ICML 2021): SAC-style actor pulled towards the target actor aimed at
subgoals imagined by a high-level policy trained online (:class:`~torchrl_egrpo.objectives.ris.RISLoss`); no
prior data, the agent acts on the final goal."""

from __future__ import annotations

from omegaconf import OmegaConf

from torchrl_egrpo.algorithms.common import refuse_rnd
from torchrl_egrpo.algorithms.registry import Algorithm, LearnerInputs, register
from torchrl_egrpo.learners.online import make_online_learner
from torchrl_egrpo.modules.baselines import LaplaceSubgoalNet
from torchrl_egrpo.objectives.ris import RISConfig


def ris_settings(algo) -> RISConfig:
    """``algo.ris`` as :class:`RISConfig` (which checks its values)."""
    return RISConfig(**OmegaConf.to_container(algo.ris, resolve=True))


def check_ris(algo, online) -> None:
    refuse_rnd(algo, online)
    if "ris" not in algo:
        raise ValueError("algo ris needs its settings in algo.ris (conf/algo/ris.yaml)")
    ris_settings(algo)


def build_ris(inputs: LearnerInputs):
    ris = ris_settings(inputs.algo)
    subgoal_net = LaplaceSubgoalNet(
        inputs.obs_dim,
        inputs.goal_dim,
        hidden=ris.hidden,
        depth=ris.depth,
        obs_normalizer=inputs.obs_normalizer,
        goal_normalizer=inputs.goal_normalizer,
    ).to(inputs.device)
    return make_online_learner(
        inputs.actor,
        inputs.qvalue,
        None,
        inputs.low_level,
        subgoal_net=subgoal_net,
        ris=ris,
        goal_dims=inputs.goal_dims,
    )


RIS = register(
    Algorithm(
        name="ris",
        summary="RIS: imagined subgoals shape the actor's objective",
        prior="none",
        learner="ris",
        check=check_ris,
        build=build_ris,
    )
)

__all__ = ["RIS"]
