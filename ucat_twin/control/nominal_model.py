"""The controller's belief about the robot: Fossen's model of Eq. 1, M nu' + n(eta, nu) = tau,
n(eta, nu) = C(nu) nu + D(nu) nu + g(eta), built from :class:`ucat_twin.core.params.HullParams`.

This model is used by the sliding-mode law (Eq. 44) and by simple test simulations only. It is
kept apart from the twin's MuJoCo physics on purpose: their difference is the model uncertainty
that the paper's robustness claim is about.

Frames (see :mod:`ucat_twin.core.params`): body x forward, y starboard, z down; the body origin is the
centre of gravity (r_g = 0), the centre of buoyancy is BG above it, r_b = [0, 0, -BG].

- M = M_RB + M_A (Fossen 2011, Eqs. 3.44 and 6.50): M_RB = diag(m, m, m, Ixx, Iyy, Izz) at the
  CG (products of inertia below 6e-4 kg m^2 are neglected, ../shared/ucat_parameters.md),
  M_A = diag(-X_udot, -Y_vdot, -Z_wdot, -K_pdot, -M_qdot, -N_rdot).
- C(nu) = C_RB(nu) + C_A(nu), the skew-symmetric form (Fossen 2011, Eq. 6.43), which for a
  diagonal M = blockdiag(M11, M22) is
  C(nu) = [[0, -S(M11 nu1)], [-S(M11 nu1), -S(M22 nu2)]]  (linear in M, so C_RB + C_A = C(M)).
  It contains the rigid-body Coriolis terms and the Munk moment of the added mass.
- D(nu) = D_l + diag(d_q) |nu| (Lab sim: purely quadratic, D_l = 0 by default).
- g(eta) (Fossen 2011, Eq. 4.6) with W = m g, B = W + net_buoyancy and r_b = [0, 0, -BG]:
  g = [-(B - W) s theta, (B - W) c theta s phi, (B - W) c theta c phi,
       BG B c theta s phi, BG B s theta, 0].
  With B > W, g_z > 0: the robot floats up unless tau_z = g_z; roll and pitch are restoring.
"""

from __future__ import annotations

import numpy as np

from ucat_twin.core.errors import ConfigError
from ucat_twin.core.params import GRAVITY, HullParams


def skew(a) -> np.ndarray:
    """S(a) with S(a) b = a x b (Fossen 2011, Eq. 2.10)."""
    a1, a2, a3 = np.asarray(a, dtype=float)
    return np.array([[0.0, -a3, a2], [a3, 0.0, -a1], [-a2, a1, 0.0]])


def _vec6(name: str, value) -> np.ndarray:
    v = np.asarray(value, dtype=float).reshape(-1)
    if v.shape != (6,) or not np.all(np.isfinite(v)):
        raise ConfigError(f"{name} must be 6 finite numbers, got {value!r}")
    return v


class NominalModel:
    """Fossen model of Eq. 1 from HullParams (the controller's belief, not the twin's physics).

    Attributes: ``M`` (6, 6) = M_RB + M_A, ``M_rb``, ``M_a``, ``weight`` W (N), ``buoyancy`` B
    (N), ``r_b`` (3,) m, ``quadratic_damping`` (6,), ``linear_damping`` (6,).
    """

    def __init__(self, hull: HullParams = HullParams(), *, gravity: float = GRAVITY, linear_damping=None):
        if not isinstance(hull, HullParams):
            raise ConfigError(f"hull must be a HullParams, got {type(hull).__name__}")
        if not (np.isfinite(hull.mass) and hull.mass > 0):
            raise ConfigError(f"HullParams.mass must be a finite number > 0 kg, got {hull.mass!r}")
        inertia = np.asarray(hull.inertia, dtype=float)
        if inertia.shape != (3,) or not np.all(np.isfinite(inertia)) or np.any(inertia <= 0):
            raise ConfigError(f"HullParams.inertia must be 3 finite numbers > 0 kg m^2, got {hull.inertia!r}")
        added = _vec6("HullParams.added_mass", hull.added_mass)
        if np.any(added < 0):
            raise ConfigError(f"HullParams.added_mass must be >= 0 (magnitudes), got {hull.added_mass!r}")
        dq = _vec6("HullParams.quadratic_damping", hull.quadratic_damping)
        if np.any(dq < 0):
            raise ConfigError(f"HullParams.quadratic_damping must be >= 0, got {hull.quadratic_damping!r}")
        dl = np.zeros(6) if linear_damping is None else _vec6("linear_damping", linear_damping)
        if np.any(dl < 0):
            raise ConfigError(f"linear_damping must be >= 0, got {linear_damping!r}")
        self.hull = hull
        m = float(hull.mass)
        self.M_rb = np.diag([m, m, m, *inertia])  # Fossen Eq. 3.44 at the CG
        self.M_a = np.diag(added)  # Fossen Eq. 6.50, diagonal
        self.M = self.M_rb + self.M_a  # Eq. 1's M
        self.M.setflags(write=False)  # constant: M_inv and m_diagonal() are derived from it
        self.M_inv = np.linalg.inv(self.M)
        self.quadratic_damping = dq
        self.linear_damping = dl
        self.weight = m * float(gravity)  # W, N
        self.buoyancy = self.weight + float(hull.net_buoyancy)  # B, N
        self.r_b = np.array([0.0, 0.0, -float(hull.bg)])  # m, CB above CG (z down)
        self._m_diag: tuple = (None, None)  # (M, its diagonal as floats or None), for n_list

    def coriolis(self, nu) -> np.ndarray:
        """C(nu) = C_RB(nu) + C_A(nu), (6, 6), Fossen 2011 Eq. 6.43 (skew-symmetric)."""
        nu = np.asarray(nu, dtype=float)
        m11, m22 = self.M[:3, :3], self.M[3:, 3:]
        a = skew(m11 @ nu[:3])
        c = np.zeros((6, 6))
        c[:3, 3:] = -a
        c[3:, :3] = -a
        c[3:, 3:] = -skew(m22 @ nu[3:])
        return c

    def damping(self, nu) -> np.ndarray:
        """D(nu) = D_l + diag(d_q |nu|), (6, 6)."""
        nu = np.asarray(nu, dtype=float)
        return np.diag(self.linear_damping + self.quadratic_damping * np.abs(nu))

    def restoring(self, eta) -> np.ndarray:
        """g(eta), (6,), Fossen 2011 Eq. 4.6 with r_g = 0, r_b = [0, 0, -BG]."""
        _, _, _, phi, theta, _ = np.asarray(eta, dtype=float)
        w, b = self.weight, self.buoyancy
        zb = self.r_b[2]
        cf, sf, ct, st = np.cos(phi), np.sin(phi), np.cos(theta), np.sin(theta)
        return np.array(
            [
                (w - b) * st,
                -(w - b) * ct * sf,
                -(w - b) * ct * cf,
                (-zb * b) * ct * sf,  # (z_g W - z_b B) c theta s phi, z_g = 0, y_g = y_b = 0
                (-zb * b) * st,  # (z_g W - z_b B) s theta, x_g = x_b = 0
                0.0,
            ]
        )

    def n(self, eta, nu) -> np.ndarray:
        """n(eta, nu) = C(nu) nu + D(nu) nu + g(eta), (6,) (Eq. 1)."""
        nu = np.asarray(nu, dtype=float)
        return self.coriolis(nu) @ nu + self.damping(nu) @ nu + self.restoring(eta)

    def m_diagonal(self) -> list[float] | None:
        """M's diagonal as 6 floats when M is diagonal (else None): M x = m * x element-wise,
        exactly, since the off-diagonal zeros add nothing to the matrix product."""
        if self._m_diag[0] is not self.M:  # first call, or M replaced
            d = np.diagonal(self.M)
            self._m_diag = (self.M, d.tolist() if np.array_equal(self.M, np.diag(d)) else None)
        return self._m_diag[1]

    def n_list(self, nu: np.ndarray, cf: float, sf: float, ct: float, st: float) -> list[float]:
        """n(eta, nu) of Eq. 1 as 6 floats, for a control law's per-tick use: ``nu`` a (6,) float
        array, cf..st = cos/sin of phi and theta. The same numbers as :meth:`n` (the reference
        form above) at a fraction of the cost: C nu keeps the matrix product of :meth:`n`; the
        products with the diagonal D(nu) (and M11, M22 when M is diagonal) are written as
        element-wise products, which is exact, since the off-diagonal zeros add nothing (at most
        the sign of a zero result could differ, for a velocity component that is exactly 0)."""
        m_diag = self.m_diagonal()
        nu_l = nu.tolist()
        if m_diag is not None:  # diagonal M (always, from HullParams): M11 nu1 = m * nu exactly
            a1, a2, a3, b1, b2, b3 = [mi * v for mi, v in zip(m_diag, nu_l)]
        else:
            a1, a2, a3 = self.M[:3, :3].dot(nu[:3]).tolist()
            b1, b2, b3 = self.M[3:, 3:].dot(nu[3:]).tolist()
        # C(nu) = [[0, -S(M11 nu1)], [-S(M11 nu1), -S(M22 nu2)]] (Fossen 2011, Eq. 6.43), entries
        # written as -skew() gives them (-0.0 on the diagonals of the blocks), row-major.
        c = np.array(
            [
                0.0, 0.0, 0.0, -0.0, a3, -a2,
                0.0, 0.0, 0.0, -a3, -0.0, a1,
                0.0, 0.0, 0.0, a2, -a1, -0.0,
                -0.0, a3, -a2, -0.0, b3, -b2,
                -a3, -0.0, a1, -b3, -0.0, b1,
                a2, -a1, -0.0, b2, -b1, -0.0,
            ]
        ).reshape(6, 6)
        w, b = self.weight, self.buoyancy
        zb = float(self.r_b[2])
        g = [  # restoring(eta), Fossen 2011 Eq. 4.6, same expressions
            (w - b) * st,
            -(w - b) * ct * sf,
            -(w - b) * ct * cf,
            (-zb * b) * ct * sf,
            (-zb * b) * st,
            0.0,
        ]
        # n = C nu + D nu + g, with D nu = (D_l + d_q |nu|) nu
        return [(c_i + (dl + dq * abs(v)) * v) + g_i for c_i, dl, dq, v, g_i in
                zip(c.dot(nu).tolist(), self.linear_damping.tolist(), self.quadratic_damping.tolist(), nu_l, g)]

    def acceleration(self, eta, nu, tau) -> np.ndarray:
        """nu' = M^-1 (tau - n(eta, nu)), (6,) (Eq. 1): for test simulations of the loop."""
        return self.M_inv @ (np.asarray(tau, dtype=float) - self.n(eta, nu))


__all__ = ["NominalModel", "skew"]
