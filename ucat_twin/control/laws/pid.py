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

Kernels: ``pid_step_kernel(p, s, t, meas, ref, tau_out)`` and ``pid_reset_kernel(p, s)`` over the
PID_P / PID_S rows of :mod:`ucat_twin.control.laws.base` (the class packs and calls them).
"""

from __future__ import annotations

import math

import numpy as np

from ucat_twin.core.jit import njit
from ucat_twin.core.params import PIDGains
from ucat_twin.core.types import M_ETA, M_NU
from ucat_twin.control.laws.registry import register
from ucat_twin.control.laws.base import (
    DEFAULT_DOFS, LAW_PID, LP_DT, LP_MASK, PID_KD, PID_KI, PID_KP, PS_INTEGRAL, PS_J_INV, PS_LAST_ERROR,
    R_ETA_D, R_ETA_D_DOT, ControlLaw, gain_vector, jacobian_inverse_kernel, matvec6_kernel, pose_error_at_kernel,
)


@njit
def pid_reset_kernel(p, s):
    """Clear the integral and the last error."""
    for i in range(6):
        s[PS_INTEGRAL + i] = 0.0
        s[PS_LAST_ERROR + i] = 0.0


@njit
def pid_step_kernel(p, s, t, meas, ref, tau_out):
    """Eq. 42 with the errors of Eqs. 40-41 in the body frame, into ``tau_out`` (6,).

    ``p`` PID_P, ``s`` PID_S, ``meas`` a MEAS row, ``ref`` a REF row."""
    phi = meas[M_ETA + 3]
    theta = meas[M_ETA + 4]
    psi = meas[M_ETA + 5]
    jacobian_inverse_kernel(math.cos(phi), math.sin(phi), math.cos(theta), math.sin(theta),
                            math.cos(psi), math.sin(psi), s, PS_J_INV)
    # the pose error eta_tilde (Eq. 40) goes through last_error as scratch, then e = J^-1 eta_tilde
    pose_error_at_kernel(ref, R_ETA_D, meas, M_ETA, tau_out, 0)
    matvec6_kernel(s, PS_J_INV, tau_out, 0, s, PS_LAST_ERROR)  # e, Eq. 40 in the body frame
    dt = p[LP_DT]
    for i in range(6):
        r = PS_J_INV + 6 * i
        jd = s[r] * ref[R_ETA_D_DOT]
        for j in range(1, 6):
            jd += s[r + j] * ref[R_ETA_D_DOT + j]
        v = jd - meas[M_NU + i]  # v_tilde, Eq. 41
        m = p[LP_MASK + i] != 0.0
        e = s[PS_LAST_ERROR + i]
        integral = s[PS_INTEGRAL + i] + (e if m else 0.0) * dt
        s[PS_INTEGRAL + i] = integral
        tau_out[i] = ((p[PID_KP + i] * e + p[PID_KD + i] * v) + p[PID_KI + i] * integral) if m else 0.0  # Eq. 42


@register("pid")
class PID(ControlLaw):
    """Eq. 42. ``gains``: PIDGains (Table 4 by default), per DOF x, y, z, phi, theta, psi."""

    compiled = True
    law_code = LAW_PID

    def __init__(self, *, gains: PIDGains = PIDGains(), dofs=DEFAULT_DOFS, dt: float = 0.01):
        super().__init__(dofs=dofs, dt=dt)
        self.gains = gains
        self.params[PID_KP:PID_KP + 6] = gain_vector("PIDGains.kp", gains.kp)
        self.params[PID_KD:PID_KD + 6] = gain_vector("PIDGains.kd", gains.kd)
        self.params[PID_KI:PID_KI + 6] = gain_vector("PIDGains.ki", gains.ki)

    kp = property(lambda self: self.params[PID_KP:PID_KP + 6].copy(), doc="Kp (6,), per DOF")
    kd = property(lambda self: self.params[PID_KD:PID_KD + 6].copy(), doc="Kd (6,), per DOF")
    ki = property(lambda self: self.params[PID_KI:PID_KI + 6].copy(), doc="Ki (6,), per DOF")

    @property
    def integral(self) -> np.ndarray:
        """Integral of the body-frame pose error (m s, rad s), controlled DOFs only."""
        return self.state[PS_INTEGRAL:PS_INTEGRAL + 6].copy()

    @property
    def last_error(self) -> np.ndarray:
        """Body-frame pose error e of the last compute (m, rad)."""
        return self.state[PS_LAST_ERROR:PS_LAST_ERROR + 6].copy()

    def reset(self) -> None:
        pid_reset_kernel(self.params, self.state)

    def compute(self, t: float, meas, ref) -> np.ndarray:
        tau = np.empty(6)
        pid_step_kernel(self.params, self.state, float(t), *self._rows(meas, ref), tau)
        return tau


__all__ = ["PID", "pid_step_kernel", "pid_reset_kernel"]
