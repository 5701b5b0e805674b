"""Atomic output: every file is written under a temporary name in its final folder and renamed
into place, so an interrupted run never leaves a truncated file under the final name and an
earlier good file is kept until the new one is complete.

Signals: the temporary file's whole life lies inside the ``try`` that deletes it. SIGINT, SIGTERM
and SIGHUP (which the CLI turns into exceptions) are held back while the file is created and
while it is deleted, so a signal can never land between ``mkstemp`` and the cleanup's reach (an
earlier version created the file before entering the ``try``: a signal in that window left a
hidden 0-byte ``.NAME.*.tmp.EXT`` behind). A signal that arrives meanwhile is delivered right
after, inside the ``try``. Only SIGKILL (which nothing can catch) can leave a temporary file.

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
from typing import Iterator

from ucat_twin.core.errors import OutputError

_HELD_SIGNALS = frozenset(getattr(signal, n) for n in ("SIGINT", "SIGTERM", "SIGHUP") if hasattr(signal, n))


@contextlib.contextmanager
def signals_held() -> Iterator[None]:
    """Hold SIGINT, SIGTERM and SIGHUP back in this thread for a few system calls; a signal sent
    meanwhile is delivered when the block ends (POSIX; elsewhere a no-op)."""
    if not hasattr(signal, "pthread_sigmask"):
        yield
        return
    old = signal.pthread_sigmask(signal.SIG_BLOCK, _HELD_SIGNALS)
    try:
        yield
    finally:
        signal.pthread_sigmask(signal.SIG_SETMASK, old)


def output_error(path: str | os.PathLike, err: OSError) -> OutputError:
    """One line naming the final path and the cause of an OSError (errno kept)."""
    if isinstance(err, OutputError):
        return err
    cause = err.strerror or str(err) or type(err).__name__
    out = OutputError(f"{os.fspath(path)}: cannot write ({cause})")
    out.errno = err.errno  # (strerror and filename stay unset: they would change the message)
    out.path = os.fspath(path)
    return out


@contextlib.contextmanager
def atomic_path(path: str | os.PathLike, suffix: str | None = None) -> Iterator[Path]:
    """Yield a temporary path beside ``path``; on success rename it to ``path``, else delete it.

    ``suffix`` defaults to the final file's suffix (some writers, such as ffmpeg, choose the
    format by extension). An OSError (full disk, no permission, ...) raised while creating,
    writing or renaming becomes an OutputError naming ``path``."""
    final = Path(path)
    sfx = final.suffix if suffix is None else suffix
    tmp_path: Path | None = None
    try:
        with signals_held():
            final.parent.mkdir(parents=True, exist_ok=True)
            fd, tmp = tempfile.mkstemp(prefix=f".{final.stem}.", suffix=f".tmp{sfx}", dir=final.parent)
            tmp_path = Path(tmp)
            os.close(fd)
            # mkstemp creates the file 0600; give it the mode an ordinary open() would (0666 & ~umask).
            umask = os.umask(0)
            os.umask(umask)
            os.chmod(tmp_path, 0o666 & ~umask)
        yield tmp_path
        os.replace(tmp_path, final)
        tmp_path = None
    except BaseException as err:
        with signals_held():
            if tmp_path is not None:
                with contextlib.suppress(OSError):
                    tmp_path.unlink()
        if isinstance(err, OSError) and not isinstance(err, OutputError):
            raise output_error(final, err) from err
        raise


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
