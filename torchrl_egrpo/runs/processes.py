"""Worker processes that do not outlive their run.

A collector's or an evaluation worker's process waits on its parent for work. When
the parent dies without shutting it down (``SIGKILL``, the out-of-memory killer, a
scheduler's preemption), such a process would wait, and hold its memory, for ever:
measured with TorchRL's collector workers, which have no such check. Each worker of
ours calls :func:`die_with_parent` first (TorchRL's ``init_fn`` for collector workers).
"""

from __future__ import annotations

import ctypes
import signal
import sys

_PR_SET_PDEATHSIG = 1  # linux/prctl.h


def die_with_parent() -> None:
    """Have the kernel send this process ``SIGKILL`` when its parent dies (Linux; elsewhere a no-op)."""
    if not sys.platform.startswith("linux"):
        return
    libc = ctypes.CDLL(None, use_errno=True)
    if libc.prctl(_PR_SET_PDEATHSIG, signal.SIGKILL) != 0:
        raise OSError(ctypes.get_errno(), "prctl(PR_SET_PDEATHSIG) failed")


__all__ = ["die_with_parent"]
