"""Processes that die with their parent (issue 12: no orphaned render worker or ffmpeg).

On Linux a process can ask the kernel for a signal when its parent dies:
``prctl(PR_SET_PDEATHSIG, sig)`` (man 2 prctl), called here through :mod:`ctypes` on the C
library (no extra dependency). The setting survives ``execve``, so a child process that sets it
between ``fork`` and ``exec`` (``subprocess.Popen(preexec_fn=...)``) carries it into ffmpeg.
The kernel sends the signal when the *thread* that created the process exits; the render pool
and the video writer create their processes from the thread that owns them for their whole life.

There is a race the kernel cannot close: the parent may die before the child calls prctl. So
:func:`die_with_parent` checks, after the call, that the parent is still the expected one, and
ends the process at once when it is not. Elsewhere (macOS, Windows) these calls do nothing and
return False: the render pool's parent-pipe watchdog (:mod:`ucat_twin.viz.pool`) remains.
"""

from __future__ import annotations

import ctypes
import ctypes.util
import os
import signal
import sys

__all__ = ["PR_SET_PDEATHSIG", "set_parent_death_signal", "die_with_parent"]

PR_SET_PDEATHSIG = 1
"""prctl option number (linux/prctl.h)."""

_libc = None


def _prctl():
    global _libc
    if not sys.platform.startswith("linux"):
        return None
    if _libc is None:
        _libc = ctypes.CDLL(ctypes.util.find_library("c") or "libc.so.6", use_errno=True)
    return _libc.prctl


def set_parent_death_signal(sig: int = signal.SIGKILL) -> bool:
    """Ask the kernel to send ``sig`` to this process when its parent (thread) dies. Safe to call
    between fork and exec (no allocation beyond ctypes' own). True when the kernel accepted it."""
    prctl = _prctl()
    if prctl is None:
        return False
    return prctl(PR_SET_PDEATHSIG, int(sig), 0, 0, 0) == 0


def die_with_parent(parent_pid: int, sig: int = signal.SIGTERM) -> bool:
    """:func:`set_parent_death_signal` for this process, then check that ``parent_pid`` is still its
    parent: if it died before the call (the child was re-parented), exit now with 128 + sig."""
    ok = set_parent_death_signal(sig)
    if os.getppid() != int(parent_pid):
        os._exit(128 + int(sig))
    return ok
