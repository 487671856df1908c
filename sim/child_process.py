"""Child processes that never outlive their parent.

Both the SITL's ffmpeg encoder and ``uav-oa demo``'s SITL child must end with the process that
started them, even when that process is killed with SIGKILL and gets no chance to clean up.
"""

from __future__ import annotations

import ctypes
import os
import signal
import sys
from collections.abc import Callable

__all__ = ["parent_death_preexec"]

_PR_SET_PDEATHSIG = 1


def parent_death_preexec() -> Callable[[], None] | None:
    """A ``preexec_fn`` making the child get SIGKILL when its parent dies (Linux), else ``None``.

    The libc function is looked up here, in the parent, so the child only makes one system call
    between fork and exec. If the parent is already gone when that call runs, the child exits.
    The death signal follows the *thread* that forked the child: start children from a thread that
    lives as long as they should (the main thread, typically).
    """
    if not sys.platform.startswith("linux"):
        return None
    try:
        libc = ctypes.CDLL(None, use_errno=True)
        prctl = libc.prctl
    except (OSError, AttributeError):
        return None
    prctl.argtypes = [ctypes.c_int, ctypes.c_ulong, ctypes.c_ulong, ctypes.c_ulong, ctypes.c_ulong]
    prctl.restype = ctypes.c_int
    parent = os.getpid()
    sig = int(signal.SIGKILL)

    def preexec() -> None:
        prctl(_PR_SET_PDEATHSIG, sig, 0, 0, 0)
        if os.getppid() != parent:  # the parent died before prctl took effect
            os._exit(1)

    return preexec
