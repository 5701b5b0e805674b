"""PID control of Eq. 42 with Table 4's gains (model-free, Sec. 3.2.1).

    tau_PID = Kp e + Kd v_tilde + Ki integral(e dt)                               (Eq. 42)

with the errors of Eqs. 40-41 taken into the body frame (tau is a body-frame wrench):

    e       = J(eta)^-1 eta_tilde,     eta_tilde = eta_d - eta                    (Eq. 40)
    v_tilde = J(eta)^-1 eta_d' - nu                                               (Eq. 41)

J^-1 = blockdiag(R^T, T^-1) (Eq. 3, corrected). Angle errors are wrapped to [-pi, pi) before the
rotation. The integral is of the body-frame error e, accumulated by a forward rectangle rule
(integral += e dt, then the output) and only for the controlled DOFs, so an uncontrolled error
(sway, the cross-track error that only the heading corrects) never winds up through the rotation
into the surge integral. No anti-windup: the paper states none. Demands of the uncontrolled DOFs
are 0.
"""

from __future__ import annotations

import numpy as np

from ..kinematics import jacobian_inverse
from ..params import PIDGains
from . import register
from .base import DEFAULT_DOFS, ControlLaw, gain_vector, pose_error


@register("pid")
class PID(ControlLaw):
    """Eq. 42. ``gains``: PIDGains (Table 4 by default), per DOF x, y, z, phi, theta, psi."""

    def __init__(self, *, gains: PIDGains = PIDGains(), dofs=DEFAULT_DOFS, dt: float = 0.01):
        super().__init__(dofs=dofs, dt=dt)
        self.gains = gains
        self.kp = gain_vector("PIDGains.kp", gains.kp)
        self.kd = gain_vector("PIDGains.kd", gains.kd)
        self.ki = gain_vector("PIDGains.ki", gains.ki)
        self.integral = np.zeros(6)
        """Integral of the body-frame pose error (m s, rad s), controlled DOFs only."""
        self.last_error = np.zeros(6)
        """Body-frame pose error e of the last compute (m, rad)."""

    def reset(self) -> None:
        self.integral = np.zeros(6)
        self.last_error = np.zeros(6)

    def compute(self, t: float, meas, ref) -> np.ndarray:
        j_inv = jacobian_inverse(meas.eta)
        e = j_inv @ pose_error(ref.eta_d, meas.eta)  # Eq. 40 in the body frame
        v_tilde = j_inv @ np.asarray(ref.eta_d_dot, dtype=float) - np.asarray(meas.nu, dtype=float)  # Eq. 41
        self.integral = self.integral + np.where(self.mask, e, 0.0) * self.dt
        tau = self.kp * e + self.kd * v_tilde + self.ki * self.integral  # Eq. 42
        self.last_error = e
        return self._masked(tau)


__all__ = ["PID"]
