"""SPOT (Wu et al. 2022), offline to online: TD3 kept on the data's support by a density model of its actions
(:class:`~torchrl_egrpo.objectives.spot.SPOTLoss`), trained on the dataset's transitions *with their actions*,
then online with the density weight cooled."""

from __future__ import annotations

from torchrl_egrpo.algorithms.common import refuse_rnd, settings
from torchrl_egrpo.algorithms.registry import Algorithm, LearnerInputs, register
from torchrl_egrpo.learners.online import offline_rl_learner
from torchrl_egrpo.modules.baselines import ActionVAE, make_deterministic_actor
from torchrl_egrpo.objectives.spot import SPOTLoss


def build_spot(inputs: LearnerInputs):
    """TD3's deterministic actor (in place of pi_l) and the VAE of the data's actions, then SPOT's loss."""
    kwargs, low, norms = settings(inputs), inputs.low_level, inputs.normalizers
    actor = make_deterministic_actor(
        inputs.obs_dim,
        inputs.goal_dim,
        inputs.action_spec,
        hidden=low.hidden,
        depth=low.depth,
        act=low.act,
        normalizers=norms,
    ).to(inputs.device)
    vae = ActionVAE(
        inputs.obs_dim,
        inputs.goal_dim,
        inputs.action_spec.shape[-1],
        hidden=int(kwargs.pop("vae_hidden", 750)),
        normalizers=norms,
        beta=float(kwargs.pop("vae_beta", 0.5)),
    ).to(inputs.device)
    return offline_rl_learner(SPOTLoss(actor, inputs.qvalue, vae, action_spec=inputs.action_spec, **kwargs), low)


SPOT = register(
    Algorithm(
        name="spot",
        summary="SPOT: TD3 with a density penalty from a VAE of the data's actions",
        prior="actions",
        learner="spot",
        check=refuse_rnd,
        build=build_spot,
    )
)

__all__ = ["SPOT"]
