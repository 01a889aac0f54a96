"""What several algorithms share: the SAC learner (with or without the guiding critic and an RND bonus),
and the checks of settings an algorithm does not use."""

from __future__ import annotations

from omegaconf import OmegaConf

from torchrl_egrpo.algorithms.registry import LearnerInputs
from torchrl_egrpo.learners.online import OnlineLearner, make_online_learner
from torchrl_egrpo.objectives.rnd import RNDBonus

# what RND's predictor reads: the next state (Burda et al. 2019) or the state and action (ExPLORe)
RND_INPUTS = ("next_state", "state_action")


def settings(inputs: LearnerInputs) -> dict:
    """``algo.settings``: the loss's own keyword arguments (empty when the section is absent)."""
    return OmegaConf.to_container(inputs.algo.get("settings") or {}, resolve=True)


def rnd_bonus(inputs: LearnerInputs) -> RNDBonus | None:
    """The RND novelty bonus of ``algo.rnd_coef`` > 0 on ``algo.rnd_input``, else None."""
    coef = float(inputs.algo.get("rnd_coef", 0.0))
    if coef <= 0:
        return None
    if inputs.algo.rnd_input == "next_state":
        keys, dims, norms = [("next", "observation")], [inputs.obs_dim], [inputs.obs_normalizer]
    else:
        keys, dims, norms = (
            ["observation", "action"],
            [inputs.obs_dim, inputs.action_spec.shape[-1]],
            [inputs.obs_normalizer, None],
        )
    return RNDBonus(keys, dims, norms, coef=coef).to(inputs.device)


def sac_learner(inputs: LearnerInputs, *, guidance: bool = False) -> OnlineLearner:
    """SAC on pi_l and the twin critics, with the guiding critic Q_g (``guidance``) and the RND bonus of
    ``algo.rnd_coef``."""
    guide = inputs.guide if guidance else None
    return make_online_learner(inputs.actor, inputs.qvalue, guide, inputs.low_level, rnd=rnd_bonus(inputs))


def check_rnd(algo, online) -> None:
    """``algo.rnd_coef`` >= 0 and ``algo.rnd_input`` one of :data:`RND_INPUTS`."""
    if float(algo.get("rnd_coef", 0.0)) < 0:
        raise ValueError(f"algo.rnd_coef must be >= 0, got {algo.rnd_coef}")
    if algo.get("rnd_input", "next_state") not in RND_INPUTS:
        raise ValueError(f"algo.rnd_input must be one of {RND_INPUTS}, got {algo.rnd_input!r}")


def refuse_rnd(algo, online) -> None:
    """An algorithm without an RND bonus: ``algo.rnd_coef`` must be 0 (or absent)."""
    if float(algo.get("rnd_coef", 0.0)) != 0:
        raise ValueError(f"algo {algo.name!r} takes no RND bonus: algo.rnd_coef must be 0, got {algo.rnd_coef}")


__all__ = ["RND_INPUTS", "check_rnd", "refuse_rnd", "rnd_bonus", "sac_learner", "settings"]
