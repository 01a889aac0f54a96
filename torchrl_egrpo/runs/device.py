"""Where the networks train: the apps' ``device`` setting, and the random streams that follow it.

Every training app takes ``device=auto|cpu|cuda`` (or ``cuda:N``), as TorchRL's
sota recipes do; ``auto`` is CUDA when torch sees a GPU, else the CPU. The
networks, losses, target updaters and optimisers live on that device; the envs,
the replay storage and the dataset stay on the CPU, and each update batch is
moved across after it is drawn (a 256-row batch is a few hundred kB).

The samplers' ``torch.Generator`` objects stay CPU generators whatever the
device (:func:`torchrl_egrpo.modules.noise.randn` and ``randint`` draw on the
generator's device and move the result), so a seed gives the same draws on every device and a
checkpoint's generator states load on any machine. What does follow the
device is the global stream of the SAC actor's action noise: on CUDA,
:func:`rng_state` adds CUDA's state to the checkpoint.
"""

from __future__ import annotations

import torch
from tensordict import TensorDictBase

DEVICES = ("auto", "cpu", "cuda")


def resolve_device(name: str | torch.device) -> torch.device:
    """``auto`` -> ``cuda`` when available, else ``cpu``; ``cpu`` / ``cuda`` / ``cuda:N`` as given, checked."""
    name = str(name).strip().lower()  # a torch.device too
    if name == "auto":
        return torch.device("cuda" if torch.cuda.is_available() else "cpu")
    if name.split(":")[0] not in DEVICES[1:]:
        raise ValueError(f"device must be one of {', '.join(DEVICES)} (or cuda:N), got {name!r}")
    device = torch.device(name)
    if device.type == "cuda":
        if not torch.cuda.is_available():
            raise ValueError(
                f"device={name} but torch sees no CUDA device (torch {torch.__version__}, "
                f"built with CUDA {torch.version.cuda}); use device=auto or device=cpu"
            )
        if device.index is not None and device.index >= torch.cuda.device_count():
            raise ValueError(f"device={name} but torch sees {torch.cuda.device_count()} CUDA device(s)")
    return device


def to_device(batch: TensorDictBase, device: torch.device) -> TensorDictBase:
    """``batch`` on ``device`` (non-blocking). For the CPU, a batch drawn from CPU storage (device ``cpu`` or
    None) is returned as it is: no new TensorDict on the CPU's update path."""
    if batch.device == device or (batch.device is None and device.type == "cpu"):
        return batch
    return batch.to(device, non_blocking=True)


def rng_state(device: torch.device) -> dict:
    """The global random streams a run on ``device`` draws from: the CPU's, and CUDA's on a CUDA device."""
    state = {"torch": torch.get_rng_state()}
    if device.type == "cuda":
        state["cuda"] = torch.cuda.get_rng_state(device)
    return state


def set_rng_state(state: dict, device: torch.device) -> None:
    """Restore :func:`rng_state`'s streams; CUDA's only when both the checkpoint and this run are on CUDA."""
    torch.set_rng_state(state["torch"])
    if device.type == "cuda" and "cuda" in state:
        torch.cuda.set_rng_state(state["cuda"].cpu(), device)


__all__ = ["DEVICES", "resolve_device", "rng_state", "set_rng_state", "to_device"]
