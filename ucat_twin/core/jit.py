"""Compiled per-tick kernels: numba's ``njit`` with the project's settings, in one place.

Every equation that runs at the control rate (guidance, control laws, allocation, command
filters, fault detector, fin drive, thrust lock-in, re-anchoring, metrics) is written once, as a
kernel compiled by numba (https://numba.readthedocs.io) over plain float64 arrays. The Python
classes configure the kernels (validated parameters packed into arrays) and call them; the
lockstep engine (:mod:`ucat_twin.sim.engine`) calls the same kernels over a batch axis. There is
no second, NumPy implementation beside them.

Why numba (a dependency added for this): the per-tick arithmetic of one robot is a few hundred
floating-point operations on arrays of 4 to 36 numbers, where NumPy's per-call cost (about 1 us a
call) is 30-100x the arithmetic; compiled, one robot's tick costs a few microseconds, so the loop
runs near the bare ``mj_step`` floor and a batch of thousands of robots costs what the physics
costs. A C extension would do the same at the price of a build step on every install; numba
ships wheels for the Pythons and platforms MuJoCo does.

Settings: ``cache=True`` (compiled code is kept beside the module, or in numba's user cache
when the package folder is read-only, so a second process starts in milliseconds);
``error_model="numpy"`` (a division by zero gives inf/nan as NumPy does, it does not raise);
no ``fastmath`` (IEEE semantics: the same operations in the same order give the same numbers,
which the determinism and equivalence tests rely on); ``nogil`` (a kernel can run beside
MuJoCo's threads). ``NUMBA_DISABLE_JIT=1`` runs the same kernels as Python (for coverage tools
and debuggers; slow).
"""

from __future__ import annotations

import functools
import hashlib
import importlib.machinery
import importlib.util
import os
from pathlib import Path

import numba

KERNEL_OPTIONS = {"cache": True, "nogil": True, "error_model": "numpy", "fastmath": False}


def njit(fn=None, **overrides):
    """``numba.njit`` with :data:`KERNEL_OPTIONS` (``@njit`` or ``@njit(inline="always")``); the
    kernel's cache entries are stamped with :func:`code_stamp` as well as its own file."""
    opts = {**KERNEL_OPTIONS, **overrides}
    if fn is None:
        return lambda f: _stamped(numba.njit(**opts)(f))
    return _stamped(numba.njit(**opts)(fn))


KERNEL_LAYERS = ("core", "control", "plant", "sim")
"""The package's folders whose modules kernels are built from (their code and the layouts and
constants they compile in)."""


@functools.lru_cache(maxsize=None)
def code_stamp(root: str | None = None) -> str:
    """A digest (sha256) of every module of :data:`KERNEL_LAYERS`, their paths and bytes.

    numba keeps a cached kernel as long as the kernel's own source file is unchanged, but a
    kernel compiles in what it calls and the constants it reads from other modules (a layout's
    offsets, another module's kernel): after an edit there, numba would load the old machine
    code, with the old offsets, for every caller in an unchanged file. Every kernel's cache
    entry is therefore stamped with this digest as well: any change to the code kernels are
    built from makes every kernel compile afresh (once; ``ucat-twin warm``). ``root``: the
    package folder (default: this package's)."""
    root = Path(root) if root is not None else Path(__file__).resolve().parents[1]
    h = hashlib.sha256()
    for layer in KERNEL_LAYERS:
        for path in sorted((root / layer).rglob("*.py")):
            h.update(path.relative_to(root).as_posix().encode())
            h.update(b"\0")
            try:
                h.update(path.read_bytes())
            except OSError:  # pragma: no cover - a file that went away while reading
                h.update(b"?")
            h.update(b"\0")
    return h.hexdigest()


def _stamped(dispatcher):
    """The dispatcher with its cache index stamped (numba's own stamp of the kernel's file, and
    :func:`code_stamp`): an entry saved under another stamp is not loaded, the kernel compiles.
    Where numba keeps no cache (``NUMBA_DISABLE_JIT``) or its internals are not the ones this was
    written for, the dispatcher is returned as it is."""
    cache_file = getattr(getattr(dispatcher, "_cache", None), "_cache_file", None)
    stamp = getattr(cache_file, "_source_stamp", None)
    if stamp is not None:
        cache_file._source_stamp = (stamp, code_stamp())
    return dispatcher


def _blas_present() -> None:
    """numba's BLAS check (``numba.np.linalg.ensure_blas``) without importing ``scipy.linalg``.

    When numba's CPU target loads its first kernel it imports its array-math lowering, whose
    module-level check imports ``scipy.linalg.cython_blas`` only to learn whether a BLAS is
    there (``np.dot`` on floats compiles to a BLAS call if so). Importing it runs
    ``scipy.linalg``'s whole package, a large part of a command's start-up. This check
    finds the same extension module on disk instead and keeps numba's own integer-width guard;
    the answer is the same, so every kernel compiles as before. numba's C helpers import
    ``cython_blas`` themselves when a compiled BLAS call first runs."""
    spec = importlib.util.find_spec("scipy")
    names = ["cython_blas" + sfx for sfx in importlib.machinery.EXTENSION_SUFFIXES]
    found = spec is not None and any(os.path.isfile(os.path.join(loc, "linalg", n))
                                     for loc in (spec.submodule_search_locations or ()) for n in names)
    if not found:
        raise ImportError("scipy 0.16+ is required for linear algebra")
    from numba.np import linalg

    linalg._check_lapack_int_width()


def _defer_scipy_linalg() -> None:
    """Put :func:`_blas_present` in place of numba's check when numba's CPU target first loads
    its registries (where it imports ``numba.np.linalg`` and the array-math module that runs the
    check), not before: a command that calls no kernel imports neither. Nothing is changed
    where numba's internals are not the ones this was written for (the check stays numba's)."""
    from numba.core import cpu

    original = getattr(cpu.CPUContext, "load_additional_registries", None)
    if original is None or getattr(original, "_ucat_blas", False):
        return

    def load_additional_registries(self):
        cpu.CPUContext.load_additional_registries = original
        import sys

        if "numba.np.arraymath" not in sys.modules:
            from numba.np import linalg

            if callable(getattr(linalg, "ensure_blas", None)) and callable(
                    getattr(linalg, "_check_lapack_int_width", None)):
                linalg.ensure_blas = _blas_present
        return original(self)

    load_additional_registries._ucat_blas = True
    cpu.CPUContext.load_additional_registries = load_additional_registries


_defer_scipy_linalg()

__all__ = ["njit", "KERNEL_OPTIONS", "KERNEL_LAYERS", "code_stamp"]
