"""Stored configs of runs written before a key existed, read as the code reads today's.

Each entry below names what it migrates: the key a stored config may lack (or hold elsewhere) and the behaviour
of the runs written without it, so that archived runs keep resuming, counting as finished and loading in
notebooks. :mod:`torchrl_egrpo.runs.identity` compares runs through them, ``load_run`` builds a run with them.
"""

from __future__ import annotations

# An algo section that is only {name: egrpo}: those runs ran EGR-PO with these settings.
EGRPO_ONLY_ALGO = {"prior": "observations", "goal": "subgoal", "guidance": True, "learner": "sac", "rnd_coef": 0.0,
                   "rnd_input": "next_state", "prior_ratio": 0.0}
# PEX without algo.offline_phase: its phase trained IQL's loss (in a directory of its own), as offline_phase iql.
PEX_OFFLINE_PHASE = "iql"
# Guidance without algo.guide_goal: Q_g was fitted and evaluated on the relabelled goal.
GUIDE_GOAL_WITHOUT_KEY = "relabelled"
# online keys a stored config may lack, and the behaviour of the runs without them (null means that too):
# eval_max_episode_steps (evaluation episodes as long as training's), write (a step reached the buffer when
# its episode ended)
ONLINE_WITHOUT_KEY = {"eval_max_episode_steps": None, "write": "episodes"}
# policy keys a stored offline stage may lack, and what its pi_h did without them: advantage (the AWR advantage
# from V's difference)
POLICY_WITHOUT_KEY = {"advantage": "value"}
# keys that stored offline stages hold under policy and that are query settings of the online stage now
# (M, the pi_h samples per query, is subgoal.num_samples): not part of the offline stage
POLICY_QUERY_KEYS = ("num_samples",)


def migrate_algo(config: dict) -> dict:
    """The run's ``algo`` section with the settings of runs written without a key (see the constants above)."""
    algo = dict(config.get("algo") or {})
    if set(algo) == {"name"} and algo["name"] == "egrpo":
        algo.update(EGRPO_ONLY_ALGO)
    if algo.get("name") == "pex" and "offline_phase" not in algo:
        algo["offline_phase"] = PEX_OFFLINE_PHASE
    if algo.get("guidance") and "guide_goal" not in algo:
        algo["guide_goal"] = GUIDE_GOAL_WITHOUT_KEY
    return algo


def policy_settings(policy: dict) -> dict:
    """A stored ``policy`` section without the online stage's query settings (:data:`POLICY_QUERY_KEYS`)."""
    return {k: v for k, v in policy.items() if k not in POLICY_QUERY_KEYS}


__all__ = [
    "EGRPO_ONLY_ALGO",
    "GUIDE_GOAL_WITHOUT_KEY",
    "ONLINE_WITHOUT_KEY",
    "PEX_OFFLINE_PHASE",
    "POLICY_QUERY_KEYS",
    "POLICY_WITHOUT_KEY",
    "migrate_algo",
    "policy_settings",
]
