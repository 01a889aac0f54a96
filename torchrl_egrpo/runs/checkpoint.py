"""Checkpoint files: one name, a write that a kill cannot leave half done, and a load that runs no code.

:func:`load_checkpoint` reads with ``torch.load(weights_only=True)``: tensors, the Python builtins (dicts,
lists, tuples, numbers, strings, None) and the few torch types ``weights_only`` allows (``torch.Size``,
``torch.device``, ``OrderedDict``...), plus :data:`SAFE_GLOBALS`, the non-tensor types the project's
checkpoints hold. Opening someone else's run then cannot execute code. A file it cannot read (truncated,
corrupt) raises :class:`CheckpointError`, one that holds any other type :class:`CheckpointTypeError`.
"""

from __future__ import annotations

import os
import pickle
import re
from pathlib import Path

import torch
from tensordict import TensorDict
from tensordict._reductions import _make_td

CHECKPOINT = "checkpoint.pt"

# The non-tensor globals of the project's checkpoints, from loading real ones (every egrpo-train algo, its
# offline phase, online.evaluation=worker, egrpo-pretrain's offline stage, egrpo-ant-controller's checkpoint,
# learner.pt and controller.pt, the committed torchrl_egrpo/assets/*.pt) with weights_only=True:
# - TensorDict: the replay buffer's storage rows (state["buffer"]) and the weights of the evaluations pending
#   in the evaluation worker (state["pending_evaluations"][i]["weights"], TensorDict.from_module(actor).data);
# - _make_td: tensordict's pickle reducer for a TensorDict, _make_td(cls, state) = cls.__new__(cls) then
#   __setstate__(state): it builds only a class allowed here, from state that weights_only itself loaded.
# Everything else (optimizer and loss state dicts, torch.Generator states, rng_state(), configs, metrics rows)
# is tensors and builtins, which weights_only loads without an allow-list.
SAFE_GLOBALS = (TensorDict, _make_td)

_DEFAULT_HINT = (
    "delete it (or move it away) to start that run over, or run with resume=false (egrpo-train, "
    "egrpo-pretrain: starts over in place) or with another train_dir / run_dir"
)
# RuntimeErrors of torch.load that are not the file's: a map_location device this machine lacks
_NOT_THE_FILE = ("deserialize object on", "device module is not registered")
# torch's weights_only refusals of a global: "Unsupported global: GLOBAL mod.name was not an allowed global",
# "Trying to load unsupported GLOBAL mod.name whose module mod is blocked"
_GLOBAL = re.compile(r"(?:Unsupported global: GLOBAL|unsupported GLOBAL) (\S+)")


class CheckpointError(RuntimeError):
    """A checkpoint file that cannot be loaded: unreadable (truncated, corrupt), or see :class:`CheckpointTypeError`."""

    def __init__(self, message: str, path: str | Path):
        super().__init__(message)
        self.path = Path(path)


class CheckpointTypeError(CheckpointError):
    """A readable checkpoint that holds a type outside :data:`SAFE_GLOBALS`: refused, nothing of it executed."""

    def __init__(self, message: str, path: str | Path, type_name: str):
        super().__init__(message, path)
        self.type_name = type_name


def atomic_save(obj, path: str | Path) -> Path:
    """``torch.save`` to a temporary file, then rename: a kill mid-write leaves the previous file intact."""
    path = Path(path)
    tmp = path.with_suffix(".tmp")
    torch.save(obj, tmp)
    os.replace(tmp, path)
    return path


def load_checkpoint(path: str | Path, map_location="cpu", *, hint: str | None = None):
    """What :func:`atomic_save` wrote at ``path``, loaded with ``weights_only=True`` under :data:`SAFE_GLOBALS`.

    Raises :class:`CheckpointError` (its message names the file and what to do: ``hint``, by default delete
    it or use another run directory) when the file cannot be read: truncated, corrupt, not a torch file; and
    :class:`CheckpointTypeError`, naming the type, when it holds a type outside :data:`SAFE_GLOBALS` (never
    loaded with ``weights_only=False`` in its place). A missing file raises ``FileNotFoundError`` as it is.
    """
    path = Path(path)
    hint = _DEFAULT_HINT if hint is None else hint
    try:
        with torch.serialization.safe_globals(list(SAFE_GLOBALS)):
            return torch.load(path, map_location=map_location, weights_only=True)
    except FileNotFoundError:
        raise
    except pickle.UnpicklingError as e:
        found = _GLOBAL.search(str(e))
        if found is None:  # a weights_only refusal of no global: bytes that are no pickle of a checkpoint
            raise _unreadable(path, e, hint) from None
        name = found.group(1).rstrip(".")
        raise CheckpointTypeError(
            f"checkpoint {path} holds {name}, which no checkpoint of this project holds: refused, not loaded "
            f"(loading it could run code). If you wrote this file and trust it, read it yourself with "
            f"torch.load({str(path)!r}, weights_only=False); otherwise {hint}.",
            path,
            name,
        ) from None
    except RuntimeError as e:
        if any(s in str(e) for s in _NOT_THE_FILE):  # map_location names a device this machine lacks
            raise
        raise _unreadable(path, e, hint) from None  # the zip reader: no central directory, a bad record...
    except Exception as e:
        # past weights_only's checks only torch's own code runs: what fails there is the file's bytes. OSError
        # (EINVAL on bytes the OS cannot read, a directory, no permission), EOFError (an empty file),
        # UnicodeDecodeError, KeyError, MemoryError (a damaged pickle or length field)...
        raise _unreadable(path, e, hint) from None


def _detail(error: BaseException) -> str:
    """torch's own words on what failed, without its advice (which for weights_only is to turn it off)."""
    text = str(error)
    if "WeightsUnpickler error:" in text:
        text = text.split("WeightsUnpickler error:", 1)[1]
    elif text.startswith("Weights only load failed.") and "\n\n" in text:
        text = text.split("\n\n", 1)[1]
    text = text.strip().split("\n", 1)[0]
    return text.split(" This is an internal miniz error.", 1)[0].strip()


def _unreadable(path: Path, error: BaseException, hint: str) -> CheckpointError:
    detail = _detail(error)
    reason = f"{type(error).__name__}: {detail}" if detail else type(error).__name__
    if isinstance(error, (IsADirectoryError, NotADirectoryError, PermissionError)):
        what = "cannot be opened"
    else:
        what = "is unreadable: the file is truncated or corrupt (a write or copy cut short, a full disk)"
    return CheckpointError(f"checkpoint {path} {what} [{reason}]. To go on, {hint}.", path)


__all__ = [
    "CHECKPOINT",
    "SAFE_GLOBALS",
    "CheckpointError",
    "CheckpointTypeError",
    "atomic_save",
    "load_checkpoint",
]
