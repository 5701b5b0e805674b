"""Atomic output: every file is written under a temporary name in its final folder and renamed
into place, so an interrupted run never leaves a truncated file under the final name and an
earlier good file is kept until the new one is complete.

Signals: the temporary file's whole life lies inside the ``try`` that deletes it. SIGINT, SIGTERM
and SIGHUP (which the CLI turns into exceptions) are held back (:class:`signals_held`) while the
file is created and recorded, while the files are renamed and while they are deleted, so a
signal can never land between ``mkstemp`` and the cleanup's reach (an earlier version created
the file before entering the ``try``: a signal in that window left a hidden 0-byte
``.NAME.*.tmp.EXT`` behind). A signal that arrives meanwhile is handled right after, inside the
``try``. Only SIGKILL (which nothing can catch) can leave a temporary file.

Failures of the world (full disk, no permission, read-only file system) become an
:class:`~ucat_twin.core.errors.OutputError` naming the final path and the cause, with the
temporary file removed.
"""

from __future__ import annotations

import contextlib
import json
import os
import signal
import tempfile
from pathlib import Path

from ucat_twin.core import signals
from ucat_twin.core.errors import OutputError

_HELD_SIGNALS = frozenset(getattr(signal, n) for n in ("SIGINT", "SIGTERM", "SIGHUP") if hasattr(signal, n))


class signals_held:
    """Hold SIGINT, SIGTERM and SIGHUP back for a few system calls: a signal that arrives inside
    the block is recorded and handed to its handler when the block ends (so the handler's
    exception, e.g. the CLI's Terminated, is raised there, where the caller's cleanup can see it).

    Done at the level of Python's handlers, not with ``pthread_sigmask``: a mask holds a signal
    back from one thread only, and the kernel then gives it to another thread (tqdm's monitor
    thread, a pool's threads), whose C handler still makes Python run the handler in the main
    thread at once. Python runs signal handlers only in the main thread, so in any other thread
    this is a no-op (no handler can interrupt that thread anyway)."""

    def __enter__(self) -> None:
        self._pending: list[int] = []
        # (main thread only; an ignored signal is recorded too, and dropped at the end)
        self._saved: dict = signals.install({sig: self._record for sig in _HELD_SIGNALS}, keep_ignored=False)

    def _record(self, signum, frame) -> None:
        self._pending.append(signum)

    def __exit__(self, *exc) -> bool:
        signals.restore(self._saved)
        for sig in dict.fromkeys(self._pending):
            handler = self._saved.get(sig)
            if callable(handler):
                handler(sig, None)  # e.g. raises Terminated or KeyboardInterrupt here
            elif handler == signal.SIG_DFL:
                os.kill(os.getpid(), sig)  # the default action (ends the process)
        return False


def output_error(path: str | os.PathLike, err: OSError) -> OutputError:
    """One line naming the final path and the cause of an OSError (errno kept)."""
    if isinstance(err, OutputError):
        return err
    cause = err.strerror or str(err) or type(err).__name__
    out = OutputError(f"{os.fspath(path)}: cannot write ({cause})")
    out.errno = err.errno  # (strerror and filename stay unset: they would change the message)
    out.path = os.fspath(path)
    return out


class atomic_paths:
    """Write several files as one: ``with atomic_paths([a, b]) as (ta, tb): ...`` yields a
    temporary path beside each final path; when the block ends normally every temporary is
    renamed to its final name (all renames with the signals held, so none lands between them),
    otherwise every temporary is deleted and the final files stay as they were.

    A class rather than a generator on purpose: the temporaries are made, and their names
    recorded, inside ``__enter__``'s own ``try`` with the signals held, so no signal can be
    delivered between a file's creation and the code that deletes it (a generator-based
    context manager can receive a signal in contextlib's ``__enter__`` after its ``yield``,
    where the ``with`` statement never calls ``__exit__``).

    ``suffix`` defaults to each final file's suffix (some writers, such as ffmpeg, choose the
    format by extension). An OSError (full disk, no permission, ...) while creating, writing or
    renaming becomes an OutputError naming the final path."""

    _single = False

    def __init__(self, paths, suffix: str | None = None):
        self.finals = [Path(p) for p in paths]
        self.suffix = suffix
        self.temps: list[Path] = []

    def __enter__(self):
        final = self.finals[0] if self.finals else Path(".")
        try:
            with signals_held():
                for final in self.finals:
                    final.parent.mkdir(parents=True, exist_ok=True)
                    sfx = final.suffix if self.suffix is None else self.suffix
                    fd, tmp = tempfile.mkstemp(prefix=f".{final.stem}.", suffix=f".tmp{sfx}", dir=final.parent)
                    self.temps.append(Path(tmp))
                    os.close(fd)
                    # mkstemp creates the file 0600; give it the mode an ordinary open() would.
                    umask = os.umask(0)
                    os.umask(umask)
                    os.chmod(tmp, 0o666 & ~umask)
            # (still inside the try: a signal delivered as the block ends is cleaned up here)
            result = self.temps[0] if self._single else list(self.temps)
        except BaseException as err:
            self._discard()
            if isinstance(err, OSError):
                raise output_error(final, err) from err
            raise
        return result

    def __exit__(self, exc_type, exc, tb) -> bool:
        if exc_type is None:
            final = self.finals[0] if self.finals else Path(".")
            try:
                with signals_held():
                    for final, tmp in zip(self.finals, list(self.temps)):
                        os.replace(tmp, final)
                        self.temps.remove(tmp)
            except BaseException as err:
                self._discard()
                if isinstance(err, OSError):
                    raise output_error(final, err) from err
                raise
            return False
        self._discard()
        if isinstance(exc, OSError) and not isinstance(exc, OutputError):
            raise output_error(self.finals[0], exc) from exc
        return False

    def _discard(self) -> None:
        with signals_held():
            for tmp in self.temps:
                with contextlib.suppress(OSError):
                    tmp.unlink()
            self.temps.clear()


class atomic_path(atomic_paths):
    """``with atomic_path(path) as tmp:`` write ``tmp``; on success it is renamed to ``path``,
    else deleted (:class:`atomic_paths` for one file)."""

    _single = True

    def __init__(self, path: str | os.PathLike, suffix: str | None = None):
        super().__init__([path], suffix)


def make_dirs(folder: str | os.PathLike) -> list[Path]:
    """Create ``folder`` and its missing parents; return the folders created, outermost first
    (for :func:`remove_empty_dirs` after a failure). OSError -> OutputError naming the folder."""
    folder = Path(folder)
    missing = []
    p = folder
    while not p.exists() and p != p.parent:
        missing.append(p)
        p = p.parent
    try:
        folder.mkdir(parents=True, exist_ok=True)
    except OSError as err:
        remove_empty_dirs(missing[::-1])
        raise output_error(folder, err) from err
    return missing[::-1]


def remove_empty_dirs(created: list[Path]) -> None:
    """Remove the folders of :func:`make_dirs` that are still empty, innermost first."""
    for d in reversed(created):
        with contextlib.suppress(OSError):
            d.rmdir()


def json_text(obj) -> str:
    """The project's JSON layout: indented, sorted keys, a final newline."""
    return json.dumps(obj, indent=2, sort_keys=True) + "\n"


def write_text(path: str | os.PathLike, text: str) -> None:
    with atomic_path(path) as tmp:
        tmp.write_text(text)


def write_json(path: str | os.PathLike, obj) -> None:
    write_text(path, json_text(obj))
