"""Run identity: what must match for a run directory to be resumed, or counted as finished.

A run's directory holds its resolved config (``config.yaml``, and in every
checkpoint). Run again, an app resumes only when the settings that change its
results are the same; settings that may change from one invocation to the next
(the budget, the logging and checkpoint cadence, per-preset budgets of other
apps) are left out. Stored configs that lack a key are read as the runs without
it behaved (:mod:`torchrl_egrpo.runs.migrations`), so archived runs keep
resuming and counting.
"""

from __future__ import annotations

import json
from pathlib import Path

from torchrl_egrpo.runs.migrations import (
    ONLINE_WITHOUT_KEY,
    POLICY_QUERY_KEYS,
    POLICY_WITHOUT_KEY,
    migrate_algo,
)

# The offline stage: what must match for its checkpoint to be continued (pretrain.updates may grow).
OFFLINE_IDENTITY = ("seed", "benchmark", "dataset", "value", "policy")
# The offline phase of an offline-to-online baseline (algo.prior=actions): what must match for it to be continued
# or shared across online seeds (offline_rl.updates may grow; its logging and checkpoint cadence may change).
OFFLINE_RL_FREE = ("updates", "log_every", "checkpoint_every", "eval_every")
# algo.settings that act only online, not in the offline phase: PEX's choice between its two policies and its
# evaluation's epsilon; SPOT's online discount, the floor its lambda cools to online and its acting noise
ONLINE_ONLY_SETTINGS = ("inv_temperature", "eval_epsilon", "online_gamma", "lambda_floor", "exploration_noise")
# Benchmark keys that only feed other sections (subgoal_mode -> policy.mode, dataset_name and
# dataset_version -> dataset.id; spot_lambda -> algo.settings.lam in stored configs), which count there.
_BENCHMARK_DEFAULTS_ONLY = ("subgoal_mode", "dataset_name", "dataset_version", "spot_lambda")
# online settings that may change from one invocation to the next (the budget grows; evaluation / checkpoint
# cadence and the final evaluation's episodes; where the envs are stepped: a run may continue in another
# collector mode, a comparison of modes takes a tag)
_ONLINE_FREE = (
    "env_steps",
    "eval_every",
    "checkpoint_every",
    "collector",
    "collector_workers",
    "collector_backend",
    "evaluation",
    "final_eval_episodes",
)


def section(config: dict, key: str):
    """``config[key]`` as it counts for identity: the benchmark without its per-preset budgets (``cpu_*``)
    and defaults-only keys, the policy without its query settings and without keys at the value of runs that
    lack them."""
    value = config.get(key)
    if key == "benchmark" and isinstance(value, dict):
        value = {k: v for k, v in value.items() if not k.startswith("cpu_") and k not in _BENCHMARK_DEFAULTS_ONLY}
    if key == "policy" and isinstance(value, dict):
        value = {
            k: v
            for k, v in value.items()
            if k not in POLICY_QUERY_KEYS and not (k in POLICY_WITHOUT_KEY and v == POLICY_WITHOUT_KEY[k])
        }
    return value


def check_same_offline_run(
    run_dir: Path, stored: dict, config: dict, identity=OFFLINE_IDENTITY, dir_key: str = "run_dir"
) -> None:
    """Raise if the checkpoint's config ``stored`` differs from ``config`` in a setting of ``identity``."""
    changed = [k for k in identity if k in stored and section(stored, k) != section(config, k)]
    if stored.get("pretrain", {}).get("batch_size") not in (None, config["pretrain"]["batch_size"]):
        changed.append("pretrain.batch_size")
    if changed:
        raise ValueError(
            f"{run_dir} holds a run with a different {', '.join(changed)}; "
            f"pass another {dir_key}=... or resume=false to start over there"
        )


def algo_config(config: dict) -> dict:
    """The run's ``algo`` section as today's code reads it (:func:`~torchrl_egrpo.runs.migrations.migrate_algo`)."""
    return migrate_algo(config)


def online_run_identity(config: dict) -> dict:
    """What must match for an egrpo-train run to be continued, or counted as finished: all that changes its results.

    Only the parts the algo uses count: a baseline without prior data does not
    depend on the dataset or the offline stage, one on the final goal not on
    pi_h's sampling. ``online.env_steps`` may grow from one invocation to the next.
    """
    algo = algo_config(config)
    ident = {
        "seed": config.get("seed"),
        "algo": algo,
        "benchmark": section(config, "benchmark"),
        "hindsight": config.get("hindsight"),
        "low_level": config.get("low_level"),
        "online": {
            k: v
            for k, v in (config.get("online") or {}).items()
            if k not in _ONLINE_FREE and not (k in ONLINE_WITHOUT_KEY and v in (None, ONLINE_WITHOUT_KEY[k]))
        },
    }
    if algo.get("prior") != "none":
        ident["dataset"] = config.get("dataset")
    elif isinstance(ident["benchmark"], dict):  # how the benchmark's dataset is generated (e.g. AntMaze's end_on_flip)
        ident["benchmark"] = {k: v for k, v in ident["benchmark"].items() if k != "generator"}
    if algo.get("prior") == "actions":
        ident["offline"] = {**offline_rl_identity(config), "updates": (config.get("offline_rl") or {}).get("updates")}
    if algo.get("prior") == "observations":
        pretrain = config.get("pretrain") or {}
        ident["offline"] = {
            "seed": config.get("pretrain_seed") if config.get("pretrain_seed") is not None else config.get("seed"),
            "value": config.get("value"),
            "policy": section(config, "policy"),
            "updates": pretrain.get("updates"),
            "batch_size": pretrain.get("batch_size"),
        }
    subgoal = config.get("subgoal") or {}
    ident["subgoal"] = {
        **(
            {
                "interval": subgoal.get("interval"),
                "num_samples": subgoal.get("num_samples"),
                "support": subgoal.get("support"),
                "select": subgoal.get("select", "mean"),
            }
            if algo.get("goal") == "subgoal"
            else {}
        ),
        **({"eta": subgoal.get("eta")} if algo.get("guidance") else {}),
    }
    return ident


def offline_phase_algo(config: dict) -> dict:
    """The part of the run's ``algo`` its offline phase depends on. ``algo.offline_phase`` names the loss the
    phase trains (PEX's is IQL's: the two share one phase); the algo's name, the online batches' mix
    (``offline_ratio``) and the settings of :data:`ONLINE_ONLY_SETTINGS` only act online."""
    algo = algo_config(config)
    phase = {k: v for k, v in algo.items() if k not in ("name", "learner", "offline_phase", "offline_ratio")}
    phase["phase"] = algo.get("offline_phase") or algo.get("learner") or algo.get("name")
    phase["settings"] = {k: v for k, v in (algo.get("settings") or {}).items() if k not in ONLINE_ONLY_SETTINGS}
    return phase


def offline_rl_identity(config: dict) -> dict:
    """What must match for an offline-to-online baseline's offline phase to be continued or shared: its seed
    (``pretrain_seed`` when set), the benchmark and dataset, the phase's loss and settings
    (:func:`offline_phase_algo`), the networks and the phase's own settings."""
    seed = config.get("pretrain_seed") if config.get("pretrain_seed") is not None else config.get("seed")
    phase = {k: v for k, v in (config.get("offline_rl") or {}).items() if k not in OFFLINE_RL_FREE}
    return {"seed": seed, "benchmark": section(config, "benchmark"), "dataset": config.get("dataset"),
            "algo": offline_phase_algo(config), "low_level": config.get("low_level"), "offline_rl": phase}


def check_same_offline_rl_run(run_dir: Path, stored: dict, config: dict) -> None:
    """Raise if the offline phase in ``run_dir`` (its stored config) was trained with other settings than ``config``."""
    old, new = offline_rl_identity(stored), offline_rl_identity(config)
    changed = [k for k in new if old.get(k) != new[k]]
    if changed:
        raise ValueError(
            f"{run_dir} holds an offline phase with a different {', '.join(changed)}; "
            "pass another offline_rl_dir=... or resume=false to start over there"
        )


def changed_settings(stored: dict, config: dict) -> list[str]:
    """The sections of :func:`online_run_identity` in which ``config`` differs from the stored run's."""
    old, new = online_run_identity(stored), online_run_identity(config)
    return [k for k in new if old.get(k) != new[k]]


def check_same_online_run(train_dir: Path, stored: dict, config: dict) -> None:
    """Raise if the checkpoint's config ``stored`` differs from ``config`` in what changes the run's results."""
    changed = changed_settings(stored, config)
    if changed:
        raise ValueError(
            f"{train_dir} holds a run with a different {', '.join(changed)}; "
            "pass another train_dir=... or resume=false to start over there"
        )


def complete_summary(train_dir: Path, config: dict) -> dict | None:
    """summary.json of a finished run of this same config with at least ``online.env_steps`` (or stopped by
    ``online.stop_success``: ``converged_at``), else None.

    What lets a sweep accumulate over several invocations: finished runs are not redone.
    """
    path = Path(train_dir) / "summary.json"
    if not path.exists():
        return None
    summary = json.loads(path.read_text())
    same = not changed_settings(summary.get("config", {}), config)
    done = int(summary["env_steps"]) >= int(config["online"]["env_steps"]) or summary.get("converged_at") is not None
    return summary if same and done else None


__all__ = [
    "OFFLINE_IDENTITY",
    "OFFLINE_RL_FREE",
    "ONLINE_ONLY_SETTINGS",
    "algo_config",
    "changed_settings",
    "offline_phase_algo",
    "check_same_online_run",
    "check_same_offline_rl_run",
    "check_same_offline_run",
    "complete_summary",
    "offline_rl_identity",
    "online_run_identity",
    "section",
]
