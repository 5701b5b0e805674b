"""The lockstep engine: N twins of one compiled model, each with its own scenario, stepped together.

This is the only stepping path. A normal run, a render and the viewer are a batch of one
(:class:`~ucat_twin.sim.loop.Simulation` wraps an Engine of one); a campaign chunk is a batch of
many. Per control tick, for every active simulation i::

    faults due at this tick          Python (rare): Simulation.fail -> controller, then twin rows/gains
    tick_pre_kernel                  compiled: sensors (Measurement row), controller (guidance ->
                                     law -> allocation -> command filters), fin set-points, the
                                     hull's applied wrench, into row i of the MuJoCo arrays
    [hooks]                          Python, only for a sim whose law is a Python ControlLaw or
                                     whose "constrained" allocation saturated (an LP in SciPy)
    physics                          mujoco.batch.Batch.step(nstep) over the active sims (N > 1),
                                     or mj_step(m, d, nstep) on the twin's own MjData (N = 1)
    tick_post_kernel                 compiled: divergence check, re-anchoring, lock-in thrust, the
                                     log row, the running metrics, the log (full or decimated)

Everything per tick is arithmetic in compiled kernels over the batch axis (ucat_twin.core.jit);
the Python objects (Twin, FaultTolerantController, SensorModel ...) configure them and own their
parameter/state rows, which are views of the engine's (N, size) arrays.

Per-sim values: scenario (faults and their times, current, seed, initial pose, sensors,
controller, durations), and the plant's ParameterSet. Sims of one engine share one compiled
model, so they must agree on everything the model is compiled from (the plant's parameters,
net buoyancy, time step, scene, model file): :func:`model_key` says what that is, and the
campaign runner groups samples by it. Per-sim model fields (a dead fin's servo gains, the
current through ``opt.wind``) are MuJoCo's expanded fields.

Divergence, faults and signals stay per sim: a diverging sim stops alone (its PhysicsError, time
and quantity kept) and the others finish; a fault changes one sim's controller and twin.
Lockstep needs one control period and time step for all sims (checked).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import mujoco
import numpy as np

from ucat_twin.core.errors import ConfigError, PhysicsError

LOG_MODES: tuple[str, ...] = ("full", "decimated", "none")
"""What an engine keeps per sim: every tick's log row, every ``decimate``-th row, or only the
running metrics (campaigns)."""
DEFAULT_DECIMATE = 10
"""Rows kept by ``log="decimated"``: one every 10 ticks (0.1 s at the default 10 ms period)."""


def check_log_mode(log: str, decimate: int) -> tuple[str, int]:
    if log not in LOG_MODES:
        raise ConfigError(f"log = {log!r} is invalid; allowed: {', '.join(LOG_MODES)}")
    if isinstance(decimate, bool) or not isinstance(decimate, (int, np.integer)) or not 1 <= decimate <= 100000:
        raise ConfigError(f"decimate = {decimate!r} is invalid; allowed: an integer in [1, 100000]")
    return log, int(decimate)


@dataclass
class SimOutcome:
    """How one sim of a batch ended."""

    ticks: int
    error: PhysicsError | None


__all__ = ["LOG_MODES", "DEFAULT_DECIMATE", "check_log_mode", "SimOutcome"]
