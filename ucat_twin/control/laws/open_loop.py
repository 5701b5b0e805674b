"""Open loop: a constant body-frame wrench demand, for identification experiments.

tau = [X, Y, Z, K, M, N] (N, N m), Fossen body frame, sent as given through the allocation (no
DOF selection: every component is passed on). The guidance still runs so that a run logs a
reference, but the law ignores it.

Kernels: ``open_loop_step_kernel(p, s, t, meas, ref, tau_out)`` copies the OPEN_P row's tau;
``open_loop_reset_kernel(p, s)`` does nothing (no state).
"""

from __future__ import annotations

import numpy as np

from ucat_twin.core.errors import ConfigError
from ucat_twin.core.jit import njit
from ucat_twin.control.laws.registry import register
from ucat_twin.control.laws.base import LAW_OPEN_LOOP, OPEN_TAU, ControlLaw


@njit
def open_loop_reset_kernel(p, s):
    """No state."""


@njit
def open_loop_step_kernel(p, s, t, meas, ref, tau_out):
    """tau = the configured constant wrench (every component, no DOF mask)."""
    for i in range(6):
        tau_out[i] = p[OPEN_TAU + i]


@register("open_loop")
class OpenLoop(ControlLaw):
    """Constant wrench ``tau`` (6,) [X, Y, Z, K, M, N] in N and N m."""

    compiled = True
    law_code = LAW_OPEN_LOOP

    def __init__(self, *, tau=(0.0, 0.0, 0.0, 0.0, 0.0, 0.0), dt: float = 0.01):
        super().__init__(dofs=("x", "y", "z", "phi", "theta", "psi"), dt=dt)
        try:
            v = np.asarray(tau, dtype=float).reshape(-1)
        except (TypeError, ValueError):
            raise ConfigError(f"tau must be 6 numbers [X, Y, Z, K, M, N] (N, N m), got {tau!r}") from None
        if v.shape != (6,) or not np.all(np.isfinite(v)):
            raise ConfigError(f"tau must be 6 finite numbers [X, Y, Z, K, M, N] (N, N m), got {tau!r}")
        self.params[OPEN_TAU:OPEN_TAU + 6] = v

    @property
    def tau(self) -> np.ndarray:
        """The constant wrench (6,) [X, Y, Z, K, M, N] (N, N m)."""
        return self.params[OPEN_TAU:OPEN_TAU + 6].copy()

    def compute(self, t: float, meas, ref) -> np.ndarray:
        tau = np.empty(6)
        open_loop_step_kernel(self.params, self.state, float(t), *self._rows(meas, ref), tau)
        return tau


__all__ = ["OpenLoop", "open_loop_step_kernel", "open_loop_reset_kernel"]
