"""The operating system's name for the calling thread.

Python's thread names stay inside Python: ``top -H``, ``htop``, ``ps -L`` and ``/proc/PID/task``
show every thread of a ``stepclimb-bringup`` process as ``python``. The package's own threads
(the physics, each node's spin thread, the emulated drives) call :func:`name_this_thread` first,
so a user (and ``bench/bench_bringup.py``) can see which of them uses the CPU.
"""

from __future__ import annotations

import ctypes
import ctypes.util
import sys
import threading

PR_SET_NAME = 15
"""prctl(2): name the calling thread (16 bytes with the terminating NUL)."""
NAME_BYTES = 15


def _prctl() -> object | None:
    if not sys.platform.startswith("linux"):
        return None
    try:
        return ctypes.CDLL(ctypes.util.find_library("c") or "libc.so.6", use_errno=True).prctl
    except (OSError, AttributeError):
        return None


_PRCTL = _prctl()


def name_this_thread(name: str | None = None) -> bool:
    """Name the calling thread ``name`` (default: its Python name), cut to the 15 bytes Linux
    keeps. False where the platform has no prctl or refuses: the name is for people, nothing
    depends on it."""
    if _PRCTL is None:
        return False
    raw = (name if name is not None else threading.current_thread().name).encode("utf-8", "replace")[:NAME_BYTES]
    return bool(_PRCTL(PR_SET_NAME, ctypes.c_char_p(raw), 0, 0, 0) == 0)  # type: ignore[operator]
