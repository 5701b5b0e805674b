"""Processes that die with their parent (no orphaned render worker or ffmpeg).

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

__all__ = ["PR_SET_PDEATHSIG", "set_parent_death_signal", "die_with_parent", "own_process", "disown_process",
           "own_file", "disown_file", "exit_now", "stop_handler", "critical_section", "STOP_SIGNALS"]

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


# ---------------------------------------------------------------------------- leaving at once
# What a process must undo if it is told to stop at any moment: the child processes it owns
# (ffmpeg) and the temporary files it is writing. A render worker's stop-signal handler calls
# exit_now(): it kills and reaps the children, deletes the files and leaves with os._exit, at
# once, wherever the main thread was (no Python unwinding, so nothing can be half-done in a
# finaliser, and no wait for a safe point while OpenGL or an import is busy).
_owned_pids: set[int] = set()
_owned_files: set[str] = set()


def own_process(pid: int) -> None:
    """Register a child process that :func:`exit_now` must kill."""
    _owned_pids.add(int(pid))


def disown_process(pid: int) -> None:
    _owned_pids.discard(int(pid))


def own_file(path) -> None:
    """Register a temporary file that :func:`exit_now` must delete."""
    _owned_files.add(os.fspath(path))


def disown_file(path) -> None:
    _owned_files.discard(os.fspath(path))


def exit_now(code: int) -> None:
    """Kill and reap every owned child, delete every owned file, then ``os._exit(code)``."""
    for pid in list(_owned_pids):
        try:
            os.kill(pid, signal.SIGKILL)
        except OSError:
            pass
    for pid in list(_owned_pids):
        try:
            os.waitpid(pid, 0)  # gone before its file is deleted: it can no longer write it
        except OSError:
            pass
    for path in list(_owned_files):
        try:
            os.unlink(path)
        except OSError:
            pass
    try:
        sys.stderr.flush()
    except Exception:  # noqa: BLE001 - leaving anyway
        pass
    os._exit(int(code))


STOP_SIGNALS = tuple(getattr(signal, n) for n in ("SIGINT", "SIGTERM", "SIGHUP") if hasattr(signal, n))

_critical = 0
_pending: int | None = None


def stop_handler(signum, frame) -> None:
    """A stop-signal handler for a process that must leave at once: :func:`exit_now` with
    128 + signum, or, inside a :class:`critical_section`, as soon as the section ends."""
    global _pending
    if _critical:
        if _pending is None:
            _pending = 128 + int(signum)
        return
    exit_now(128 + int(signum))


class critical_section:
    """``with critical_section():`` defers :func:`stop_handler` to the end of the block (nestable;
    :meth:`release` ends it early, once). For what must not be cut: starting a child and
    registering it, creating a temporary file and registering it, writing a run folder.

    A Python-level deferral, not a signal mask: CPython runs every signal handler in the main
    thread, but the kernel may deliver a process-directed signal to any thread that does not
    block it, so blocking signals in the main thread alone would not keep the handler out.
    Where :func:`stop_handler` is not installed, signals behave as usual."""

    def __init__(self):
        self._held = False

    def __enter__(self):
        global _critical
        _critical += 1
        self._held = True
        return self

    def release(self) -> None:
        global _critical
        if not self._held:
            return
        self._held = False
        _critical -= 1
        if _critical == 0 and _pending is not None:
            exit_now(_pending)

    def __exit__(self, *exc):
        self.release()
        return False
