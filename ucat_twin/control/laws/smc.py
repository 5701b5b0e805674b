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
- M, C, D, g come from :class:`~ucat_twin.control.nominal_model.NominalModel` (the controller's belief,
  HullParams); M includes the added mass, so K M is large (surge 1.4 x 59 = 83 N) and transients
  saturate the fins: the saturation strategy is the allocation's.
Angle errors are wrapped to [-pi, pi). Demands of the uncontrolled DOFs are 0.
"""

from __future__ import annotations

import math

import numpy as np

from ucat_twin.core.errors import ConfigError
from ucat_twin.core.kinematics import jacobian_inverse_cs
from ucat_twin.control.nominal_model import NominalModel
from ucat_twin.core.params import SMCGains
from ucat_twin.control.laws.registry import register
from ucat_twin.control.laws.base import DEFAULT_DOFS, ControlLaw, gain_vector, pose_error

JINV_DOT_MODES = ("analytic", "numerical")


def jacobian_inverse_dot(eta, nu) -> np.ndarray:
    """d/dt J(eta)^-1 (6, 6) along the motion eta' = J(eta) nu, analytic (see module docstring)."""
    eta = np.asarray(eta, dtype=float)
    nu = np.asarray(nu, dtype=float)
    _, _, _, phi, theta, psi = eta.tolist()
    cf, sf, ct, st = math.cos(phi), math.sin(phi), math.cos(theta), math.sin(theta)
    j_inv = jacobian_inverse_cs(cf, sf, ct, st, math.cos(psi), math.sin(psi))
    return _jacobian_inverse_dot_cs(theta, cf, sf, ct, st, nu, j_inv)


def _jacobian_inverse_dot_cs(theta: float, cf: float, sf: float, ct: float, st: float, nu: np.ndarray,
                             j_inv: np.ndarray) -> np.ndarray:
    """:func:`jacobian_inverse_dot` from the trig of phi and theta and J^-1 already computed.

    The matrix products are kept as NumPy products of the same (6, 6) / (3, 3) operands as the
    block-assignment form (so the result is the same bit for bit); the element-wise parts are
    written out on floats."""
    w1, w2, w3 = nu[3:].tolist()  # omega = [p, q, r]
    # d/dt R^T = (R S(omega))^T = -S(omega) R^T; -skew(omega) written out (-0.0: negated zeros)
    # (a flat list reshaped is cheaper than a nested one; same C-ordered array)
    neg_skew = np.array([-0.0, w3, -w2, -w3, -0.0, w1, w2, -w1, -0.0]).reshape(3, 3)
    r_dot = neg_skew.dot(j_inv[:3, :3]).tolist()
    tt = float(np.tan(theta))  # np.tan, as t_matrix: math.tan may differ by an ulp
    t_mat = np.array([1.0, sf * tt, cf * tt, 0.0, cf, -sf, 0.0, sf / ct, cf / ct]).reshape(3, 3)  # t_matrix(phi, theta)
    phi_dot, theta_dot, _ = t_mat.dot(nu[3:]).tolist()  # [phi', theta', psi'] = T omega
    # d/dt T^-1 = dT^-1/dphi phi' + dT^-1/dtheta theta', element by element:
    # dT^-1/dphi = [[0, 0, 0], [0, -sf, ct cf], [0, -cf, -ct sf]],
    # dT^-1/dtheta = [[0, 0, -ct], [0, 0, -st sf], [0, 0, -st cf]]
    z = 0.0 * phi_dot + 0.0 * theta_dot
    return np.array(
        [
            *r_dot[0], 0.0, 0.0, 0.0,
            *r_dot[1], 0.0, 0.0, 0.0,
            *r_dot[2], 0.0, 0.0, 0.0,
            0.0, 0.0, 0.0, z, z, 0.0 * phi_dot + -ct * theta_dot,
            0.0, 0.0, 0.0, z, -sf * phi_dot + 0.0 * theta_dot, ct * cf * phi_dot + -st * sf * theta_dot,
            0.0, 0.0, 0.0, z, -cf * phi_dot + 0.0 * theta_dot, -ct * sf * phi_dot + -st * cf * theta_dot,
        ]
    ).reshape(6, 6)


@register("smc")
class SMC(ControlLaw):
    """Eq. 44. ``gains``: SMCGains (Table 5 by default: K, alpha, A per DOF); ``model``: the
    nominal Fossen model (default ``NominalModel()`` from HullParams)."""

    def __init__(self, *, gains: SMCGains = SMCGains(), model: NominalModel | None = None,
                 dofs=DEFAULT_DOFS, dt: float = 0.01, jinv_dot: str = "analytic"):
        super().__init__(dofs=dofs, dt=dt)
        self.gains = gains
        self.k = gain_vector("SMCGains.k", gains.k)
        self.alpha = gain_vector("SMCGains.alpha", gains.alpha)
        self.a = gain_vector("SMCGains.a", gains.a)
        if model is None:
            model = NominalModel()
        if not isinstance(model, NominalModel):
            raise ConfigError(f"model must be a NominalModel, got {type(model).__name__}")
        self.model = model
        if jinv_dot not in JINV_DOT_MODES:
            raise ConfigError(f"jinv_dot must be one of {', '.join(JINV_DOT_MODES)}; got {jinv_dot!r}")
        self.jinv_dot = jinv_dot
        self._prev_j_inv: np.ndarray | None = None
        self.s = np.zeros(6)
        """The sliding variable of the last compute (body frame)."""

    def reset(self) -> None:
        self._prev_j_inv = None
        self.s = np.zeros(6)

    def _j_inv_dot(self, theta, cf, sf, ct, st, nu, j_inv) -> np.ndarray:
        if self.jinv_dot == "analytic":
            return _jacobian_inverse_dot_cs(theta, cf, sf, ct, st, nu, j_inv)
        prev = self._prev_j_inv
        self._prev_j_inv = j_inv
        if prev is None:
            return np.zeros((6, 6))
        return (j_inv - prev) / self.dt

    def compute(self, t: float, meas, ref) -> np.ndarray:
        # Per-tick path: the matrix products stay NumPy products (J^-1, d/dt J^-1, C and M are
        # (6, 6)); the element-wise arithmetic on 6-vectors is done on Python floats, which is
        # several times cheaper than NumPy calls on such tiny arrays and rounds identically.
        eta = np.asarray(meas.eta, dtype=float)
        nu = np.asarray(meas.nu, dtype=float)
        eta_d_dot = np.asarray(ref.eta_d_dot, dtype=float)
        _, _, _, phi, theta, psi = eta.tolist()
        cf, sf, ct, st = math.cos(phi), math.sin(phi), math.cos(theta), math.sin(theta)
        j_inv = jacobian_inverse_cs(cf, sf, ct, st, math.cos(psi), math.sin(psi))
        alpha = self.alpha.tolist()
        e = j_inv.dot(pose_error(ref.eta_d, eta)).tolist()  # Eq. 40 in the body frame
        v_tilde, s = [], []
        for jd, nu_i, al, e_i in zip(j_inv.dot(eta_d_dot).tolist(), nu.tolist(), alpha, e):
            v = jd - nu_i  # Eq. 41 = J^-1 (eta_d' - eta')
            v_tilde.append(v)
            s.append(v + al * e_i)  # sliding surface
        # K tanh(A s): np.tanh on the array, as before (math.tanh may differ by an ulp)
        tanh_as = np.tanh(np.array([a * s_i for a, s_i in zip(self.a.tolist(), s)])).tolist()
        jinv_dd = j_inv.dot(np.asarray(ref.eta_d_ddot, dtype=float)).tolist()
        jinv_dot_d = self._j_inv_dot(theta, cf, sf, ct, st, nu, j_inv).dot(eta_d_dot).tolist()
        # the bracket of Eq. 44: J^-1 eta_d'' + d/dt(J^-1) eta_d' + alpha v_tilde + K tanh(A s)
        accel = [((a + b) + al * v) + k * th
                 for a, b, al, v, k, th in zip(jinv_dd, jinv_dot_d, alpha, v_tilde, self.k.tolist(), tanh_as)]
        m_diag = self.model.m_diagonal()
        if m_diag is not None:  # M diagonal: M accel = m * accel, the same numbers as the product
            m_accel = [mi * ai for mi, ai in zip(m_diag, accel)]
        else:
            m_accel = self.model.M.dot(np.array(accel)).tolist()
        n = self.model.n_list(nu, cf, sf, ct, st)
        mask = self.mask.tolist()
        self.s = np.array([s_i if m else 0.0 for s_i, m in zip(s, mask)])
        return np.array([n_i + ma if m else 0.0 for n_i, ma, m in zip(n, m_accel, mask)])  # Eq. 44, masked


__all__ = ["SMC", "jacobian_inverse_dot", "JINV_DOT_MODES"]
