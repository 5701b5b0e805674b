"""Sliding-mode control of Eq. 44 with Table 5's gains and a tanh boundary layer (Sec. 3.2.2).

    tau_SM = n(eta, nu) + M (J^-1 eta_d'' + d/dt(J^-1) eta_d' + alpha v_tilde + K tanh(A s))  (Eq. 44)

    v_tilde = J(eta)^-1 eta_d' - nu                 (Eq. 41)
    s       = v_tilde + alpha J(eta)^-1 eta_tilde   (sliding surface, body frame)

Readings (../shared/paper_notes.md):
- The surface is printed s = v' + alpha eta_tilde; dimensionally it is the velocity error plus the
  weighted position error, in one frame: here both in the body frame.
- Eq. 44's alpha(eta_d' - eta') is an earth-frame velocity error; it is taken into the body frame,
  J^-1 (eta_d' - J nu) = v_tilde, so that every term in the bracket is a body-frame acceleration.
  With M nu' = tau - n this gives v_tilde' = -alpha v_tilde - K tanh(A s) and
  s' = -K tanh(A s) + alpha d/dt(J^-1) eta_tilde: s -> 0 (up to the small rotation term), then
  e = J^-1 eta_tilde -> 0 with rate alpha.
- d/dt(J^-1) is computed analytically from the measured state (default, ``jinv_dot="analytic"``):
  d/dt R^T = -S(omega) R^T with omega = [p, q, r], and d/dt T^-1 = dT^-1/dphi phi' + dT^-1/dtheta
  theta' with [phi', theta', psi'] = T omega. ``jinv_dot="numerical"`` uses the backward
  difference (J^-1(eta_k) - J^-1(eta_k-1)) / dt instead (zero at the first call after reset).
- M, C, D, g come from :class:`~ucat_twin.control.nominal_model.NominalModel`, the controller's belief
  (default :func:`~ucat_twin.control.nominal_model.controller_model`: the nominal values of the default
  plant, the ``derived`` set; a scenario chooses it with ``[controller] nominal_model`` and
  ``nominal_scale``). M includes the added mass and K M grows with it (surge 1.4 x 22.5 = 32 N on the
  derived model, 1.4 x 59 = 83 N on the ``lab_sim`` one); transients saturate the fins: the
  saturation strategy is the allocation's.
Angle errors are wrapped to [-pi, pi). Demands of the uncontrolled DOFs are 0.

Kernels: ``smc_step_kernel(p, s, t, meas, ref, tau_out)`` and ``smc_reset_kernel(p, s)`` over the
SMC_P / SMC_S rows of :mod:`ucat_twin.control.laws.base` (the nominal model's NOMINAL_P row sits
inside SMC_P at SMC_NOMINAL, read by :func:`~ucat_twin.control.nominal_model.nominal_n_kernel`);
``jacobian_inverse_dot_kernel`` is d/dt J^-1. The jinv_dot mode is the code p[SMC_JINV_DOT]:
JINV_ANALYTIC 0, JINV_NUMERICAL 1.
"""

from __future__ import annotations

import math

import numpy as np

from ucat_twin.core.errors import ConfigError
from ucat_twin.core.jit import njit
from ucat_twin.core.types import M_ETA, M_NU
from ucat_twin.control.nominal_model import (NM_DIAG, NM_M, NOMINAL_P_SIZE, NominalModel, controller_model,
                                             nominal_n_kernel)
from ucat_twin.core.params import SMCGains
from ucat_twin.control.laws.registry import register
from ucat_twin.control.laws.base import (
    DEFAULT_DOFS, LAW_SMC, LP_DT, LP_MASK, R_ETA_D, R_ETA_D_DDOT, R_ETA_D_DOT, SMC_A, SMC_ALPHA, SMC_JINV_DOT,
    SMC_K, SMC_NOMINAL, SS_ACCEL, SS_HAVE_PREV, SS_J_INV, SS_JINV_DOT, SS_N, SS_S, ControlLaw, gain_vector,
    jacobian_inverse_kernel, matvec6_kernel, pose_error_at_kernel,
)

JINV_DOT_MODES = ("analytic", "numerical")
JINV_ANALYTIC, JINV_NUMERICAL = 0, 1
"""Codes of JINV_DOT_MODES in p[SMC_JINV_DOT]."""


@njit
def jacobian_inverse_dot_kernel(theta, cf, sf, ct, st, nu, on, j, oj, out, oo):
    """d/dt J(eta)^-1 along eta' = J(eta) nu, analytic (module docstring), into out[oo:oo+36]
    row-major, from theta and the cos/sin of phi and theta, nu = nu[on:on+6] and J^-1 =
    j[oj:oj+36] (row-major, as :func:`~ucat_twin.control.laws.base.jacobian_inverse_kernel`)."""
    w1 = nu[on + 3]  # omega = [p, q, r]
    w2 = nu[on + 4]
    w3 = nu[on + 5]
    for k in range(36):
        out[oo + k] = 0.0
    # d/dt R^T = (R S(omega))^T = -S(omega) R^T, -S(omega) = [[-0, r, -q], [-r, -0, p], [q, -p, -0]]
    for c in range(3):
        r0 = j[oj + c]
        r1 = j[oj + 6 + c]
        r2 = j[oj + 12 + c]
        out[oo + c] = (-0.0 * r0 + w3 * r1) + (-w2) * r2
        out[oo + 6 + c] = (-w3 * r0 + -0.0 * r1) + w1 * r2
        out[oo + 12 + c] = (w2 * r0 + (-w1) * r1) + -0.0 * r2
    tt = math.tan(theta)
    phi_dot = (1.0 * w1 + (sf * tt) * w2) + (cf * tt) * w3  # [phi', theta', psi'] = T(phi, theta) omega
    theta_dot = (0.0 * w1 + cf * w2) + (-sf) * w3
    # d/dt T^-1 = dT^-1/dphi phi' + dT^-1/dtheta theta', element by element:
    # dT^-1/dphi = [[0, 0, 0], [0, -sf, ct cf], [0, -cf, -ct sf]],
    # dT^-1/dtheta = [[0, 0, -ct], [0, 0, -st sf], [0, 0, -st cf]]
    z = 0.0 * phi_dot + 0.0 * theta_dot
    out[oo + 21] = z
    out[oo + 22] = z
    out[oo + 23] = 0.0 * phi_dot + -ct * theta_dot
    out[oo + 27] = z
    out[oo + 28] = -sf * phi_dot + 0.0 * theta_dot
    out[oo + 29] = ct * cf * phi_dot + -st * sf * theta_dot
    out[oo + 33] = z
    out[oo + 34] = -cf * phi_dot + 0.0 * theta_dot
    out[oo + 35] = -ct * sf * phi_dot + -st * cf * theta_dot


def jacobian_inverse_dot(eta, nu) -> np.ndarray:
    """d/dt J(eta)^-1 (6, 6) along the motion eta' = J(eta) nu, analytic (see module docstring)."""
    _, _, _, phi, theta, psi = np.asarray(eta, dtype=float).reshape(6).tolist()
    nu = np.ascontiguousarray(np.asarray(nu, dtype=float).reshape(6))
    cf, sf, ct, st = math.cos(phi), math.sin(phi), math.cos(theta), math.sin(theta)
    j_inv = np.empty(36)
    jacobian_inverse_kernel(cf, sf, ct, st, math.cos(psi), math.sin(psi), j_inv, 0)
    out = np.empty(36)
    jacobian_inverse_dot_kernel(theta, cf, sf, ct, st, nu, 0, j_inv, 0, out, 0)
    return out.reshape(6, 6)


@njit
def smc_reset_kernel(p, s):
    """Clear the sliding variable and the numerical mode's previous J^-1."""
    for i in range(6):
        s[SS_S + i] = 0.0
    s[SS_HAVE_PREV] = 0.0


@njit
def smc_step_kernel(p, s, t, meas, ref, tau_out):
    """Eq. 44 into ``tau_out`` (6,); ``p`` SMC_P, ``s`` SMC_S, ``meas`` a MEAS row, ``ref`` a REF row."""
    phi = meas[M_ETA + 3]
    theta = meas[M_ETA + 4]
    psi = meas[M_ETA + 5]
    cf, sf, ct, st = math.cos(phi), math.sin(phi), math.cos(theta), math.sin(theta)
    cp, sp = math.cos(psi), math.sin(psi)
    if p[SMC_JINV_DOT] == JINV_ANALYTIC:
        jacobian_inverse_kernel(cf, sf, ct, st, cp, sp, s, SS_J_INV)
        jacobian_inverse_dot_kernel(theta, cf, sf, ct, st, meas, M_NU, s, SS_J_INV, s, SS_JINV_DOT)
    else:  # backward difference (J^-1(eta_k) - J^-1(eta_k-1)) / dt, zero at the first call
        jacobian_inverse_kernel(cf, sf, ct, st, cp, sp, s, SS_JINV_DOT)  # the new J^-1, for now
        dt = p[LP_DT]
        have_prev = s[SS_HAVE_PREV] != 0.0
        for k in range(36):
            new = s[SS_JINV_DOT + k]
            s[SS_JINV_DOT + k] = (new - s[SS_J_INV + k]) / dt if have_prev else 0.0
            s[SS_J_INV + k] = new
        s[SS_HAVE_PREV] = 1.0
    pose_error_at_kernel(ref, R_ETA_D, meas, M_ETA, tau_out, 0)  # eta_tilde (Eq. 40), scratch
    matvec6_kernel(s, SS_J_INV, tau_out, 0, s, SS_S)  # e = J^-1 eta_tilde, the body frame, scratch
    for i in range(6):
        rj = SS_J_INV + 6 * i
        rd = SS_JINV_DOT + 6 * i
        jd = s[rj] * ref[R_ETA_D_DOT]
        jdd = s[rj] * ref[R_ETA_D_DDOT]
        jdot_d = s[rd] * ref[R_ETA_D_DOT]
        for j in range(1, 6):
            jd += s[rj + j] * ref[R_ETA_D_DOT + j]
            jdd += s[rj + j] * ref[R_ETA_D_DDOT + j]
            jdot_d += s[rd + j] * ref[R_ETA_D_DOT + j]
        al = p[SMC_ALPHA + i]
        v = jd - meas[M_NU + i]  # v_tilde, Eq. 41 = J^-1 (eta_d' - eta')
        s_i = v + al * s[SS_S + i]  # sliding surface
        # the bracket of Eq. 44: J^-1 eta_d'' + d/dt(J^-1) eta_d' + alpha v_tilde + K tanh(A s)
        s[SS_ACCEL + i] = ((jdd + jdot_d) + al * v) + p[SMC_K + i] * math.tanh(p[SMC_A + i] * s_i)
        s[SS_S + i] = s_i if p[LP_MASK + i] != 0.0 else 0.0
    nm = p[SMC_NOMINAL:SMC_NOMINAL + NOMINAL_P_SIZE]
    nominal_n_kernel(nm, meas[M_NU:M_NU + 6], cf, sf, ct, st, s[SS_N:SS_N + 6])
    if nm[NM_DIAG] != 0.0:  # M diagonal: M accel = m * accel, the same numbers as the product
        for i in range(6):
            tau_out[i] = nm[NM_M + 7 * i] * s[SS_ACCEL + i]
    else:
        matvec6_kernel(nm, NM_M, s, SS_ACCEL, tau_out, 0)
    for i in range(6):  # Eq. 44, masked
        tau_out[i] = s[SS_N + i] + tau_out[i] if p[LP_MASK + i] != 0.0 else 0.0


@register("smc")
class SMC(ControlLaw):
    """Eq. 44. ``gains``: SMCGains (Table 5 by default: K, alpha, A per DOF); ``model``: the
    controller's Fossen model (default ``controller_model()``: the default plant's nominal values,
    the ``derived`` set; ``NominalModel()`` is the ``lab_sim`` set), packed into ``params`` at
    construction (a model changed later is not seen)."""

    compiled = True
    law_code = LAW_SMC

    def __init__(self, *, gains: SMCGains = SMCGains(), model: NominalModel | None = None,
                 dofs=DEFAULT_DOFS, dt: float = 0.01, jinv_dot: str = "analytic"):
        super().__init__(dofs=dofs, dt=dt)
        self.gains = gains
        k = gain_vector("SMCGains.k", gains.k)
        alpha = gain_vector("SMCGains.alpha", gains.alpha)
        a = gain_vector("SMCGains.a", gains.a)
        if model is None:
            model = controller_model()
        if not isinstance(model, NominalModel):
            raise ConfigError(f"model must be a NominalModel, got {type(model).__name__}")
        self.model = model
        if jinv_dot not in JINV_DOT_MODES:
            raise ConfigError(f"jinv_dot must be one of {', '.join(JINV_DOT_MODES)}; got {jinv_dot!r}")
        self.jinv_dot = jinv_dot
        self.params[SMC_K:SMC_K + 6] = k
        self.params[SMC_ALPHA:SMC_ALPHA + 6] = alpha
        self.params[SMC_A:SMC_A + 6] = a
        self.params[SMC_JINV_DOT] = JINV_DOT_MODES.index(jinv_dot)
        self.params[SMC_NOMINAL:SMC_NOMINAL + NOMINAL_P_SIZE] = model.params

    k = property(lambda self: self.params[SMC_K:SMC_K + 6].copy(), doc="K (6,), per DOF")
    alpha = property(lambda self: self.params[SMC_ALPHA:SMC_ALPHA + 6].copy(), doc="alpha (6,), per DOF")
    a = property(lambda self: self.params[SMC_A:SMC_A + 6].copy(), doc="A (6,), per DOF")

    @property
    def s(self) -> np.ndarray:
        """The sliding variable of the last compute (body frame), 0 for the uncontrolled DOFs."""
        return self.state[SS_S:SS_S + 6].copy()

    def reset(self) -> None:
        smc_reset_kernel(self.params, self.state)

    def compute(self, t: float, meas, ref) -> np.ndarray:
        tau = np.empty(6)
        smc_step_kernel(self.params, self.state, float(t), *self._rows(meas, ref), tau)
        return tau


__all__ = ["SMC", "jacobian_inverse_dot", "jacobian_inverse_dot_kernel", "JINV_DOT_MODES", "JINV_ANALYTIC",
           "JINV_NUMERICAL", "smc_step_kernel", "smc_reset_kernel"]
