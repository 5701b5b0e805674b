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
- M, C, D, g come from :class:`~ucat_twin.nominal_model.NominalModel` (the controller's belief,
  HullParams); M includes the added mass, so K M is large (surge 1.4 x 59 = 83 N) and transients
  saturate the fins: the saturation strategy is the allocation's.
Angle errors are wrapped to [-pi, pi). Demands of the uncontrolled DOFs are 0.
"""

from __future__ import annotations

import numpy as np

from ..errors import ConfigError
from ..kinematics import jacobian_inverse, t_matrix
from ..nominal_model import NominalModel, skew
from ..params import SMCGains
from . import register
from .base import DEFAULT_DOFS, ControlLaw, gain_vector, pose_error

JINV_DOT_MODES = ("analytic", "numerical")


def jacobian_inverse_dot(eta, nu) -> np.ndarray:
    """d/dt J(eta)^-1 (6, 6) along the motion eta' = J(eta) nu, analytic (see module docstring)."""
    eta = np.asarray(eta, dtype=float)
    nu = np.asarray(nu, dtype=float)
    phi, theta = eta[3], eta[4]
    omega = nu[3:]
    j_inv = jacobian_inverse(eta)
    out = np.zeros((6, 6))
    out[:3, :3] = -skew(omega) @ j_inv[:3, :3]  # d/dt R^T = (R S(omega))^T = -S(omega) R^T
    phi_dot, theta_dot, _ = t_matrix(phi, theta) @ omega
    cf, sf, ct, st = np.cos(phi), np.sin(phi), np.cos(theta), np.sin(theta)
    d_dphi = np.array([[0.0, 0.0, 0.0], [0.0, -sf, ct * cf], [0.0, -cf, -ct * sf]])
    d_dtheta = np.array([[0.0, 0.0, -ct], [0.0, 0.0, -st * sf], [0.0, 0.0, -st * cf]])
    out[3:, 3:] = d_dphi * phi_dot + d_dtheta * theta_dot
    return out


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

    def _j_inv_dot(self, eta, nu, j_inv) -> np.ndarray:
        if self.jinv_dot == "analytic":
            return jacobian_inverse_dot(eta, nu)
        prev = self._prev_j_inv
        self._prev_j_inv = j_inv
        if prev is None:
            return np.zeros((6, 6))
        return (j_inv - prev) / self.dt

    def compute(self, t: float, meas, ref) -> np.ndarray:
        eta = np.asarray(meas.eta, dtype=float)
        nu = np.asarray(meas.nu, dtype=float)
        eta_d_dot = np.asarray(ref.eta_d_dot, dtype=float)
        j_inv = jacobian_inverse(eta)
        e = j_inv @ pose_error(ref.eta_d, eta)  # Eq. 40 in the body frame
        v_tilde = j_inv @ eta_d_dot - nu  # Eq. 41 = J^-1 (eta_d' - eta')
        s = v_tilde + self.alpha * e  # sliding surface
        accel = (
            j_inv @ np.asarray(ref.eta_d_ddot, dtype=float)
            + self._j_inv_dot(eta, nu, j_inv) @ eta_d_dot
            + self.alpha * v_tilde
            + self.k * np.tanh(self.a * s)
        )
        tau = self.model.n(eta, nu) + self.model.M @ accel  # Eq. 44
        self.s = np.where(self.mask, s, 0.0)
        return self._masked(tau)


__all__ = ["SMC", "jacobian_inverse_dot", "JINV_DOT_MODES"]
