"""How the report writes a file: the content is made in memory first (a figure is drawn and encoded
to PNG bytes, the slow part, with nothing on disk), then written through
:func:`ucat_twin.core.io.atomic_path` (temporary name in the final folder, then rename) with
SIGTERM, SIGHUP and SIGINT held back for those few milliseconds.

Why held back: ``ucat-twin``'s handlers turn TERM/HUP into an exception, and an exception that
lands between the temporary file's creation and the ``try`` that deletes it (or inside the
cleanup) would leave a ``.NAME.*.tmp.EXT`` behind. A signal that arrives while a file is written
is acted on right after it: the file is then complete, and nothing else is left. Outside the main
thread (where Python runs no signal handlers) the write is the same, without the deferral."""

from __future__ import annotations

import contextlib
import os
import signal
import threading
from pathlib import Path
from typing import Iterator

from ucat_twin.core import signals
from ucat_twin.core.io import atomic_path

DEFERRED_SIGNALS: tuple[int, ...] = tuple(
    getattr(signal, n) for n in ("SIGTERM", "SIGHUP", "SIGINT") if hasattr(signal, n))


@contextlib.contextmanager
def signals_deferred() -> Iterator[None]:
    """Hold TERM/HUP/INT back for the block; act on the first one that came once it ends (its
    previous handler runs: for ``ucat-twin`` that raises, as the signal would have)."""
    if threading.current_thread() is not threading.main_thread():
        yield
        return
    pending: list[int] = []

    def hold(signum, frame):
        pending.append(signum)

    previous = {}
    try:
        previous = signals.install({sig: hold for sig in DEFERRED_SIGNALS})  # (ignored ones stay ignored)
        yield
    finally:
        signals.restore(previous)
        if pending:
            signal.raise_signal(pending[0])  # delivered now, to the handler restored above


def write_bytes(path: str | os.PathLike, data: bytes) -> Path:
    """Write ``data`` to ``path`` atomically, signals deferred (see the module docstring)."""
    path = Path(path)
    with signals_deferred():
        with atomic_path(path) as tmp:
            tmp.write_bytes(data)
    return path


def write_text(path: str | os.PathLike, text: str) -> Path:
    return write_bytes(path, text.encode("utf-8"))


__all__ = ["DEFERRED_SIGNALS", "signals_deferred", "write_bytes", "write_text"]
