"""MuJoCo's C ``mj_step`` callable from compiled kernels (for the engine's batch-of-one path).

A run of one robot spends about 23 us per 10 ms tick in ``mj_step`` and, driven from Python,
several more in the calls around it. The engine's batch-of-one path therefore runs whole
stretches of ticks (until the next fault, the end, or a divergence) inside one compiled kernel,
which calls MuJoCo's own ``mj_step`` through ctypes on the twin's ``MjModel``/``MjData``
pointers: the same C function that ``mujoco.mj_step`` wraps, on the same structures, so the
states are bit-identical to stepping from Python (tests/test_engine.py).

``MJ_STEP`` is None where the shared library cannot be found (a MuJoCo build laid out
differently); the engine then steps from Python, tick by tick, with the same kernels.

MuJoCo's warnings (``Nan, Inf or huge value in QACC at DOF 5. The simulation is unstable. ...``)
are routed here (``mujoco.set_mju_user_warning``) when the package's plant is imported: MuJoCo's
default handler prints them to the terminal and appends them to ``MUJOCO_LOG.TXT`` in the current
directory. They are kept in :data:`WARNINGS` instead (the latest 100, one line each) and a run's
record names the warning through its counters (a diverged run's error: ``MuJoCo warning
mjWARN_BADQACC at t=...``), so a failing command prints its one error line and nothing else.
"""

from __future__ import annotations

import collections
import ctypes
import glob
import os

import mujoco


def _load():
    here = os.path.dirname(mujoco.__file__)
    names = sorted(glob.glob(os.path.join(here, "libmujoco.so*")) + glob.glob(os.path.join(here, "libmujoco*.dylib"))
                   + glob.glob(os.path.join(here, "mujoco.dll")))
    for name in names:
        try:
            lib = ctypes.CDLL(name)
            fn = lib.mj_step
        except (OSError, AttributeError):
            continue
        fn.restype = None
        fn.argtypes = [ctypes.c_void_p, ctypes.c_void_p]
        return fn
    return None


MJ_STEP = _load()
"""ctypes ``void mj_step(const mjModel*, mjData*)``, or None."""


WARNINGS: collections.deque = collections.deque(maxlen=100)
"""MuJoCo's warning texts in this process, latest last (one line each, at most 100)."""


def _record_warning(message) -> None:
    WARNINGS.append(" ".join(str(message).split()))


def route_warnings() -> None:
    """Send MuJoCo's warnings to :data:`WARNINGS` (not to the terminal or MUJOCO_LOG.TXT)."""
    mujoco.set_mju_user_warning(_record_warning)


route_warnings()


def pointers(model: mujoco.MjModel, data: mujoco.MjData) -> tuple[int, int]:
    """The C addresses of a model and its data, for kernels that call :data:`MJ_STEP`."""
    return int(model._address), int(data._address)


__all__ = ["MJ_STEP", "WARNINGS", "pointers", "route_warnings"]
