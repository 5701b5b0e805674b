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

import numba

KERNEL_OPTIONS = {"cache": True, "nogil": True, "error_model": "numpy", "fastmath": False}


def njit(fn=None, **overrides):
    """``numba.njit`` with :data:`KERNEL_OPTIONS` (``@njit`` or ``@njit(inline="always")``)."""
    opts = {**KERNEL_OPTIONS, **overrides}
    if fn is None:
        return lambda f: numba.njit(**opts)(f)
    return numba.njit(**opts)(fn)


__all__ = ["njit", "KERNEL_OPTIONS"]
