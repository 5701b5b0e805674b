"""Open loop: a constant body-frame wrench demand, for identification experiments.

tau = [X, Y, Z, K, M, N] (N, N m), Fossen body frame, sent as given through the allocation (no
DOF selection: every component is passed on). The guidance still runs so that a run logs a
reference, but the law ignores it.
"""

from __future__ import annotations

import numpy as np

from ucat_twin.core.errors import ConfigError
from ucat_twin.control.laws.registry import register
from ucat_twin.control.laws.base import ControlLaw


@register("open_loop")
class OpenLoop(ControlLaw):
    """Constant wrench ``tau`` (6,) [X, Y, Z, K, M, N] in N and N m."""

    def __init__(self, *, tau=(0.0, 0.0, 0.0, 0.0, 0.0, 0.0), dt: float = 0.01):
        super().__init__(dofs=("x", "y", "z", "phi", "theta", "psi"), dt=dt)
        try:
            v = np.asarray(tau, dtype=float).reshape(-1)
        except (TypeError, ValueError):
            raise ConfigError(f"tau must be 6 numbers [X, Y, Z, K, M, N] (N, N m), got {tau!r}") from None
        if v.shape != (6,) or not np.all(np.isfinite(v)):
            raise ConfigError(f"tau must be 6 finite numbers [X, Y, Z, K, M, N] (N, N m), got {tau!r}")
        self.tau = v

    def compute(self, t: float, meas, ref) -> np.ndarray:
        return self.tau.copy()


__all__ = ["OpenLoop"]
