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

import math

import numpy as np

from ucat_twin.core.kinematics import jacobian_inverse_cs
from ucat_twin.core.params import PIDGains
from ucat_twin.control.laws.registry import register
from ucat_twin.control.laws.base import DEFAULT_DOFS, ControlLaw, gain_vector, pose_error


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
        # J^-1 products stay NumPy products; the element-wise arithmetic on 6-vectors is done on
        # Python floats (cheaper than NumPy calls on tiny arrays, same rounding).
        eta = np.asarray(meas.eta, dtype=float)
        _, _, _, phi, theta, psi = eta.tolist()
        j_inv = jacobian_inverse_cs(math.cos(phi), math.sin(phi), math.cos(theta), math.sin(theta),
                                    math.cos(psi), math.sin(psi))
        e_arr = j_inv.dot(pose_error(ref.eta_d, eta))  # Eq. 40 in the body frame
        e = e_arr.tolist()
        v_tilde = [a - b for a, b in zip(j_inv.dot(np.asarray(ref.eta_d_dot, dtype=float)).tolist(),
                                         np.asarray(meas.nu, dtype=float).tolist())]  # Eq. 41
        mask = self.mask.tolist()
        dt = self.dt
        integral = [i + (ei if m else 0.0) * dt for i, ei, m in zip(self.integral.tolist(), e, mask)]
        self.integral = np.array(integral)
        self.last_error = e_arr
        return np.array([
            ((kp * ei + kd * vi) + ki * ii) if m else 0.0  # Eq. 42, masked
            for kp, kd, ki, ei, vi, ii, m in zip(self.kp.tolist(), self.kd.tolist(), self.ki.tolist(),
                                                  e, v_tilde, integral, mask)
        ])


__all__ = ["PID"]
