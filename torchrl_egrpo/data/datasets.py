"""Minari datasets <-> TorchRL: ids, saving with metadata, loading flat transitions.

Our machines cannot download Minari's remote datasets, so datasets are
generated locally (``egrpo-data``) into the same Minari store
(``MINARI_DATASETS_PATH``, else ``~/.minari/datasets``) that
``minari download D4RL/pointmaze/large-v2`` fills on a machine with internet.
Both are read by :func:`load_transitions` through Minari's own episode API
(``minari.load_dataset(...).iterate_episodes()``) into TorchRL's flat TED
layout (see :func:`_read_episodes` for why not ``MinariExperienceReplay``).

Two views of a dataset, on purpose:

* :func:`load_observations` — what EGR-PO sees: states, achieved goals and
  episode boundaries; **no actions and no rewards** (the method learns from
  action-free observations; a test checks that neither key is present).
* :func:`load_transitions` ``(with_actions=True)`` — for offline-to-online
  baselines that need action labels.
"""

from __future__ import annotations

import json
import re
import shutil
import warnings
from collections.abc import Mapping, Sequence
from pathlib import Path

import numpy as np
import torch
from tensordict import TensorDict

from torchrl_egrpo.envs.goal_env import MAZE_FAMILIES

__all__ = [
    "DatasetError",
    "DatasetNotFoundError",
    "dataset_path",
    "dataset_exists",
    "dataset_lock",
    "egrpo_data_command",
    "save_minari_dataset",
    "read_generator_metadata",
    "load_transitions",
    "load_observations",
    "validate_transitions",
    "check_dataset_matches",
    "episode_bounds",
    "stitch_continuations",
    "drop_short_episodes",
]

GENERATOR_METADATA_KEY = "egrpo_generator"
# our maze datasets' ids (the data apps' dataset.id): egrpo/<maze family>/<maze>-<variant>[-<preset>]-v<version>
_ID_RE = re.compile(
    rf"^egrpo/(?P<family>{'|'.join(MAZE_FAMILIES)})/(?P<maze>[A-Za-z0-9_]+)-(?P<variant>play|diverse)(?:-(?P<preset>tiny|learn|cpu))?-v\d+$"
)
ACTION_KEYS = ("action", ("next", "reward"), "reward")


class DatasetError(ValueError):
    """A dataset exists but is unusable (malformed, NaNs, degenerate episodes, wrong dims)."""


class DatasetNotFoundError(FileNotFoundError):
    """No local Minari dataset with this id."""


def dataset_path(dataset_id: str) -> Path:
    """Directory of ``dataset_id`` in the local Minari store (need not exist)."""
    from minari.storage.datasets_root_dir import get_dataset_path

    return Path(get_dataset_path(dataset_id))


def dataset_exists(dataset_id: str) -> bool:
    return (dataset_path(dataset_id) / "data" / "metadata.json").exists()


def dataset_lock(dataset_id: str):
    """An inter-process lock for generating ``dataset_id`` (parallel sweep jobs that lack the same dataset).

    A ``filelock.FileLock`` (a torch dependency) beside the dataset's directory in the Minari store.
    """
    from filelock import FileLock

    path = dataset_path(dataset_id)
    path.parent.mkdir(parents=True, exist_ok=True)
    return FileLock(str(path) + ".lock")


def egrpo_data_command(dataset_id: str) -> str | None:
    """The ``egrpo-data`` command that creates one of our dataset ids, if it is one."""
    m = _ID_RE.match(dataset_id)
    if m is None:
        return None
    preset = m["preset"] or "paper"
    return f"egrpo-data benchmark={m['family']}_{m['maze']} dataset.variant={m['variant']} preset={preset}"


def _not_found(dataset_id: str) -> DatasetNotFoundError:
    from minari.storage.datasets_root_dir import get_dataset_path

    root = get_dataset_path()
    cmd = egrpo_data_command(dataset_id)
    hint = (
        f"Create it with:\n    {cmd}"
        if cmd
        else f"If it is a remote Minari dataset, run `minari download {dataset_id}` on a machine with internet "
        "and copy it into this directory, or point MINARI_DATASETS_PATH at a copy."
    )
    return DatasetNotFoundError(f"Minari dataset {dataset_id!r} not found under {root} (MINARI_DATASETS_PATH). {hint}")


def save_minari_dataset(
    dataset_id: str,
    episodes: Sequence,
    env,
    *,
    generator_metadata: Mapping,
    description: str,
    algorithm_name: str,
    overwrite: bool = False,
):
    """Write ``EpisodeBuffer`` s as an HDF5 Minari dataset plus our generator metadata.

    The generator parameters (seed, maze map, noise, code version, ...) are
    stored as JSON under the ``egrpo_generator`` key of Minari's metadata, so
    ``minari show <id>`` lists them and :func:`read_generator_metadata` reads
    them back.
    """
    import minari

    from torchrl_egrpo import __version__

    if dataset_exists(dataset_id) or dataset_path(dataset_id).exists():
        if not overwrite:
            raise FileExistsError(
                f"dataset {dataset_id!r} already exists at {dataset_path(dataset_id)}; pass overwrite=True"
            )
        shutil.rmtree(dataset_path(dataset_id))
    meta = dict(generator_metadata)
    meta.setdefault("code_version", __version__)
    with warnings.catch_warnings():
        # Minari's reminders ask nothing of the user who ran egrpo-data: a dataset made on this machine has no
        # author to e-mail, and its evaluation env is the env that made it (Minari's default; passing it
        # explicitly fails for envs without a registered spec, e.g. SawyerReach's)
        warnings.filterwarnings("ignore", message="`author_email` is set to None", category=UserWarning)
        warnings.filterwarnings("ignore", message="`eval_env` is set to None", category=UserWarning)
        dataset = minari.create_dataset_from_buffers(
            dataset_id=dataset_id,
            buffer=list(episodes),
            env=env,
            algorithm_name=algorithm_name,
            author={"torchrl_egrpo"},
            code_permalink="torchrl_egrpo (egrpo-data)",
            description=description,
            data_format="hdf5",
            requirements=["gymnasium-robotics==1.4.2", "mujoco>=3.3,<3.12"],
        )
    dataset.storage.update_metadata({GENERATOR_METADATA_KEY: json.dumps(meta, default=str)})
    return dataset


def read_generator_metadata(dataset_id: str) -> dict:
    """Our generator parameters of a dataset ({} for datasets we did not make)."""
    if not dataset_exists(dataset_id):
        raise _not_found(dataset_id)
    with open(dataset_path(dataset_id) / "data" / "metadata.json") as f:
        raw = json.load(f)
    return json.loads(raw.get(GENERATOR_METADATA_KEY, "{}"))


def _to_tensor_tree(value):
    if isinstance(value, dict):
        return {k: _to_tensor_tree(v) for k, v in value.items()}
    return torch.as_tensor(np.asarray(value))


def _slice_tree(value, sl: slice):
    if isinstance(value, dict):
        return {k: _slice_tree(v, sl) for k, v in value.items()}
    return value[sl]


def _read_episodes(dataset_id: str) -> TensorDict:
    """All episodes of a local Minari dataset as one flat TensorDict (TED layout).

    We read through Minari's own API instead of TorchRL's
    ``MinariExperienceReplay(load_from_local_minari=True)``: in torchrl 0.14.1
    that class fills a TensorDict with the episodes and then replaces it with
    ``memmap_like(...)``, which allocates an *empty* copy, so every value it
    returns is zero (checked here on our datasets; see tests/test_datasets.py).
    """
    import minari

    try:
        dataset = minari.load_dataset(dataset_id)
        episodes = []
        for ep in dataset.iterate_episodes():
            obs = _to_tensor_tree(ep.observations)
            first = obs if not isinstance(obs, dict) else next(iter(obs.values()))
            steps = int(np.asarray(ep.rewards).shape[0])
            if first.shape[0] != steps + 1:
                raise DatasetError(
                    f"episode {ep.id} has {first.shape[0]} observations for {steps} steps (expected steps + 1)"
                )
            td = TensorDict(
                {
                    "observation": _slice_tree(obs, slice(0, steps)),
                    "episode": torch.full((steps,), int(ep.id), dtype=torch.int64),
                    "next": {
                        "observation": _slice_tree(obs, slice(1, steps + 1)),
                        "reward": torch.as_tensor(np.asarray(ep.rewards)).reshape(steps, 1),
                        "terminated": torch.as_tensor(np.asarray(ep.terminations)).reshape(steps, 1),
                        "truncated": torch.as_tensor(np.asarray(ep.truncations)).reshape(steps, 1),
                    },
                },
                batch_size=[steps],
            )
            if ep.actions is not None:
                act = _to_tensor_tree(ep.actions)
                if isinstance(act, torch.Tensor):
                    td["action"] = act.reshape(steps, -1) if act.ndim == 1 else act
            td["next", "done"] = td["next", "terminated"] | td["next", "truncated"]
            episodes.append(td)
    except DatasetError:
        raise
    except FileNotFoundError as err:
        cmd = egrpo_data_command(dataset_id)
        raise DatasetError(
            f"dataset {dataset_id!r} at {dataset_path(dataset_id)} is malformed: {err}."
            + (f" Regenerate it with: {cmd} dataset.overwrite=true" if cmd else "")
        ) from err
    except Exception as err:  # h5py / json / minari errors on a damaged dataset
        raise DatasetError(
            f"could not read Minari dataset {dataset_id!r} at {dataset_path(dataset_id)}: {err!r}"
        ) from err
    if not episodes:
        raise DatasetError(f"dataset {dataset_id!r} is empty (0 episodes)")
    return torch.cat(episodes)


def _flatten(raw: TensorDict, goal_dims: Sequence[int] | None) -> TensorDict:
    """D4RL goal schema (dict observation) or flat observation -> flat keys."""

    def split(obs) -> dict:
        if isinstance(obs, TensorDict):
            if "observation" not in obs.keys():
                raise DatasetError(f"dict observations need an 'observation' entry, got keys {list(obs.keys())}")
            out = {"observation": obs["observation"]}
            for key in ("achieved_goal", "desired_goal"):
                if key in obs.keys():
                    out[key] = obs[key]
        else:
            out = {"observation": obs}
        if "achieved_goal" not in out:
            if goal_dims is None:
                raise DatasetError(
                    "the dataset has no 'achieved_goal'; pass goal_dims (which observation entries form the goal)"
                )
            out["achieved_goal"] = out["observation"][..., list(goal_dims)]
        return {k: v.to(torch.float32) if v.is_floating_point() else v for k, v in out.items()}

    n = raw.shape[0]
    td = TensorDict(split(raw["observation"]), batch_size=[n])
    td["episode"] = raw["episode"].to(torch.int64).reshape(n)
    nxt = TensorDict(split(raw["next", "observation"]), batch_size=[n])
    for key in ("terminated", "truncated", "done"):
        nxt[key] = raw["next", key].reshape(n, 1).bool()
    td["next"] = nxt
    if "action" in raw.keys():
        td["action"] = raw["action"].to(torch.float32)
    if ("next", "reward") in raw.keys(True):
        td["next", "reward"] = raw["next", "reward"].reshape(n, 1).to(torch.float32)
    return td


def episode_bounds(episode: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
    """Start row and length of each contiguous episode in a flat ``episode`` column."""
    change = torch.ones_like(episode, dtype=torch.bool)
    change[1:] = episode[1:] != episode[:-1]
    starts = torch.nonzero(change).squeeze(-1)
    lengths = torch.diff(torch.cat([starts, torch.tensor([episode.numel()])]))
    return starts, lengths


def validate_transitions(td: TensorDict, *, name: str = "dataset", min_episode_length: int = 2) -> None:
    """Raise :class:`DatasetError` for empty data, short episodes or non-finite values."""
    if td.batch_size.numel() == 0 or td.shape[0] == 0:
        raise DatasetError(f"{name} is empty (0 transitions)")
    starts, lengths = episode_bounds(td["episode"])
    short = (lengths < min_episode_length).nonzero().squeeze(-1)
    if short.numel():
        ids = td["episode"][starts[short]].tolist()
        raise DatasetError(
            f"{name} has {short.numel()} episode(s) with fewer than {min_episode_length} transitions "
            f"(episode ids {ids[:10]}{'...' if len(ids) > 10 else ''}); goal sampling needs at least {min_episode_length}"
        )
    for key, value in td.items(include_nested=True, leaves_only=True):
        if value.is_floating_point():
            bad = (~torch.isfinite(value)).sum().item()
            if bad:
                raise DatasetError(f"{name} has {bad} non-finite (NaN/inf) values in {key!r}")


def stitch_continuations(td: TensorDict, min_episode_length: int = 2) -> tuple[TensorDict, int]:
    """Join each episode shorter than ``min_episode_length`` to the episodes it continues and that continue it.

    Minari's D4RL maze datasets record a continuing task and cut (truncate)
    the episode at every success; Minari's ``DataCollector`` then starts the
    next episode from the last observation, without a reset. When the new
    goal lies in the agent's own cell, the next cut comes one step later: an
    episode of one transition, too short to sample a goal from. The
    trajectory goes on across such a cut, so the short episode and its
    neighbours are one trajectory for goal sampling: the cut's
    ``truncated``/``done`` flags are cleared and the episodes share one id.
    A cut joins only when it is a truncation (not a termination) and the next
    episode starts exactly where the previous one ended (no reset). Cuts
    between two long-enough episodes stay, so a dataset without short
    episodes is returned as it is.

    Returns the transitions (rows unchanged, ``episode`` renumbered 0..n-1 in
    order when any cut was joined) and the number of cuts joined.
    """
    starts, lengths = episode_bounds(td["episode"])
    if starts.numel() < 2:
        return td, 0
    last = starts + lengths - 1
    nxt = td.get("next")
    truncated = nxt.get("truncated")[last[:-1]].reshape(-1) & ~nxt.get("terminated")[last[:-1]].reshape(-1)
    same = torch.ones_like(truncated)
    for key in ("observation", "achieved_goal"):
        if key in td.keys():
            ended, began = nxt.get(key)[last[:-1]], td.get(key)[starts[1:]]
            same &= (ended == began).flatten(1).all(-1)
    short = lengths < min_episode_length
    join = truncated & same & (short[:-1] | short[1:])  # cut i joins episode i to episode i + 1
    if not join.any():
        return td, 0
    new_id = torch.cat([torch.zeros(1, dtype=torch.long), torch.cumsum((~join).long(), 0)])
    td = td.clone()
    td["episode"] = torch.repeat_interleave(new_id, lengths)
    rows = last[:-1][join]
    for key in ("truncated", "done"):
        td["next", key][rows] = False
    return td, int(join.sum())


def drop_short_episodes(td: TensorDict, min_episode_length: int = 2) -> tuple[TensorDict, int, int]:
    """The transitions without the episodes shorter than ``min_episode_length``; (td, episodes, rows) dropped."""
    starts, lengths = episode_bounds(td["episode"])
    short = lengths < min_episode_length
    if not short.any():
        return td, 0, 0
    keep = torch.repeat_interleave(~short, lengths)
    return td[keep], int(short.sum()), int(lengths[short].sum())


def check_dataset_matches(td: TensorDict, expected: Mapping[str, int], *, name: str = "dataset") -> None:
    """Check feature sizes, e.g. ``{"observation": 4, "achieved_goal": 2}`` from the env.

    Args:
        expected: key -> size of the last dimension, or a gymnasium ``Dict``
            observation space of the env (its sub-spaces' shapes are used).
    """
    if hasattr(expected, "spaces"):
        expected = {k: int(v.shape[-1]) for k, v in expected.spaces.items()}
    for key, size in expected.items():
        if key not in td.keys():
            raise DatasetError(f"{name} has no {key!r} entry but the env provides one of size {size}")
        got = td[key].shape[-1]
        if got != size:
            raise DatasetError(
                f"{name} does not match the env: {key!r} has size {got} in the dataset but {size} in the env "
                "(was it generated for another benchmark?)"
            )


def load_transitions(
    dataset_id: str,
    *,
    with_actions: bool = False,
    goal_dims: Sequence[int] | None = None,
    expected_dims: Mapping[str, int] | None = None,
) -> TensorDict:
    """Load a local Minari dataset as a flat TensorDict of transitions.

    Keys: ``observation``, ``achieved_goal`` (and ``desired_goal`` when the
    dataset has one), ``episode`` (episode id per row), and under ``next``
    the same observation keys plus ``terminated/truncated/done``. With
    ``with_actions=True`` also ``action`` and ``("next", "reward")``.

    Args:
        dataset_id: e.g. ``"egrpo/pointmaze/umaze-diverse-v0"`` or ``"D4RL/pointmaze/large-v2"``.
        with_actions: keep action and reward labels (baselines only).
        goal_dims: observation entries that form the goal, for datasets
            without an ``achieved_goal`` key.
        expected_dims: sizes to check against (see :func:`check_dataset_matches`).

    Episodes too short to sample goals from (one transition: Minari's D4RL
    maze datasets have them, where a new goal fell in the agent's own cell)
    are first joined to their continuation when the data continues them
    (:func:`stitch_continuations`), else dropped (:func:`drop_short_episodes`);
    a line says how many.

    Raises:
        DatasetNotFoundError: no such local dataset (the message says how to make it).
        DatasetError: malformed data, NaNs, no usable episode left, wrong sizes.
    """
    if not dataset_exists(dataset_id):
        raise _not_found(dataset_id)
    name = f"dataset {dataset_id!r}"
    td = _flatten(_read_episodes(dataset_id), goal_dims)
    if not with_actions:
        td = td.exclude(*ACTION_KEYS)
    _, lengths = episode_bounds(td["episode"])
    if (lengths < 2).any():
        episodes, short = lengths.numel(), int((lengths < 2).sum())
        td, stitched = stitch_continuations(td)
        td, dropped, rows = drop_short_episodes(td)
        print(
            f"{name}: {short} of {episodes} episodes have fewer than 2 transitions; {stitched} cuts joined to "
            f"their continuation (truncated, next episode starts where it ended), {dropped} episodes "
            f"({rows} transitions) dropped"
        )
        if td.shape[0] == 0:
            raise DatasetError(f"{name} has no episode of at least 2 transitions left to sample goals from")
    validate_transitions(td, name=name)
    if expected_dims is not None:
        check_dataset_matches(td, expected_dims, name=f"dataset {dataset_id!r}")
    return td


def load_observations(dataset_id: str, **kwargs) -> TensorDict:
    """The action-free, reward-free view EGR-PO trains on (see :func:`load_transitions`)."""
    return load_transitions(dataset_id, with_actions=False, **kwargs)
