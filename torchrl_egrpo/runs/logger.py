"""One logger factory for every app: our ``logger=`` key onto TorchRL's ``get_logger``.

The apps take ``logger: csv | tensorboard | wandb``; this module is the one
place that turns that key into a TorchRL :class:`~torchrl.record.loggers.Logger`
(through :func:`torchrl.record.loggers.get_logger`), so every app writes the
same layout: ``<log_dir>/<exp_name>/scalars/*.csv`` for csv, TensorBoard
events under ``<log_dir>/<exp_name>/``, and the W&B run under
``<log_dir>/wandb/``. W&B is offline by default, so a run on a machine without
network (a cluster node, CI) still logs, and ``wandb sync`` uploads it later.
"""

from __future__ import annotations

import importlib.util
import os
from pathlib import Path

from torchrl.record.loggers import Logger, get_logger

LOGGERS = ("csv", "tensorboard", "wandb")
_EXTRAS = {"tensorboard": "tensorboard", "wandb": "wandb"}  # kind -> the package it imports, also our pip extra


def make_logger(
    kind: str,
    log_dir: str | Path,
    *,
    exp_name: str = "logs",
    project: str = "torchrl_egrpo",
    config: dict | None = None,
    wandb_mode: str | None = None,
) -> Logger:
    """The TorchRL logger ``kind`` (``csv``, ``tensorboard`` or ``wandb``) writing under ``log_dir``.

    Args:
        kind: the app's ``logger=`` value.
        log_dir: the run directory; csv and tensorboard write to ``log_dir/exp_name``,
            W&B to ``log_dir/wandb/``.
        exp_name: TorchRL's experiment name (the subfolder for csv / tensorboard, the W&B run name).
        project: the W&B project.
        config: the run's config, recorded as the W&B run config (ignored by csv / tensorboard).
        wandb_mode: W&B's ``mode`` (``offline``, ``online``, ``disabled``). ``None`` takes the
            ``WANDB_MODE`` environment variable when it is set, else ``"offline"``: nothing is
            sent unless asked for (``wandb_mode="online"`` or ``WANDB_MODE=online``).

    Raises:
        ValueError: ``kind`` is not one of :data:`LOGGERS`.
        ImportError: the tensorboard / wandb package is missing; the message names the pip extra.
    """
    if kind not in LOGGERS:
        raise ValueError(f"logger must be one of {', '.join(LOGGERS)}; got {kind!r}")
    if kind in _EXTRAS and importlib.util.find_spec(_EXTRAS[kind]) is None:
        raise ImportError(
            f"logger={kind} needs the {_EXTRAS[kind]} package: pip install 'torchrl_egrpo[{_EXTRAS[kind]}]'"
        )
    kwargs = {}
    if kind == "wandb":
        mode = wandb_mode or os.environ.get("WANDB_MODE") or "offline"
        kwargs["wandb_kwargs"] = dict(project=project, config=dict(config or {}), mode=mode)
    return get_logger(kind, str(log_dir), exp_name, **kwargs)
