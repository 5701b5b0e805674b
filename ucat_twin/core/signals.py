"""The command's signals, in one place: which were received, and installing and restoring handlers.

``ucat-twin`` turns SIGTERM and SIGHUP into :class:`Terminated` and SIGINT into KeyboardInterrupt
while a command runs (the CLI installs the handlers with :func:`install` and restores them with
:func:`restore`). Each signal is also recorded in :data:`RECEIVED`, because Python swallows an
exception that a handler raises while it runs a weakref callback or a ``__del__`` (it prints
"Exception ignored" and goes on), and so does numba's compiler: code that works through many
items (the report's figures, a run's stretches of ticks) calls :func:`check` between them, so that
a swallowed signal still stops the command at the next item, not after the last.
"""

from __future__ import annotations

import signal
import threading

RECEIVED: list[int] = []
"""Signals received while a command runs (SIGINT/SIGTERM/SIGHUP), in order."""


class Terminated(KeyboardInterrupt):
    """SIGTERM or SIGHUP, raised in the main thread so that it unwinds exactly like Ctrl-C:
    every atomic output in progress deletes its temporary file, complete earlier files stay."""

    def __init__(self, signum: int):
        super().__init__(signum)
        self.signum = signum


def check() -> None:
    """Raise the signal already received again (KeyboardInterrupt for SIGINT, Terminated for the
    others); nothing when none was received."""
    if RECEIVED:
        if RECEIVED[0] == signal.SIGINT:
            raise KeyboardInterrupt
        raise Terminated(RECEIVED[0])


def install(handlers: dict, keep_ignored: bool = True) -> dict:
    """Set each ``signal -> handler`` of ``handlers`` (in the main thread only: elsewhere nothing
    is set); a signal ignored on purpose (nohup's SIGHUP, SIG_IGN) stays ignored when
    ``keep_ignored``, and a handler set outside Python (None) is left alone. Returns the handlers
    replaced, for :func:`restore`."""
    if threading.current_thread() is not threading.main_thread():
        return {}
    previous = {}
    try:
        for sig, handler in handlers.items():
            before = signal.getsignal(sig)
            if before is None or (keep_ignored and before is signal.SIG_IGN):
                continue
            previous[sig] = signal.signal(sig, handler)
    except BaseException:  # a signal while the handlers are swapped: put them back first
        restore(previous)
        raise
    return previous


def restore(previous: dict) -> None:
    """Put back the handlers :func:`install` replaced; a signal that arrives meanwhile (its
    handler raising) does not stop the others from being restored."""
    pending: BaseException | None = None
    for sig, handler in previous.items():
        try:
            signal.signal(sig, handler)
        except BaseException as exc:  # e.g. KeyboardInterrupt from the handler just restored
            signal.signal(sig, handler)
            pending = pending or exc
    if pending is not None:
        raise pending


__all__ = ["RECEIVED", "Terminated", "check", "install", "restore"]
