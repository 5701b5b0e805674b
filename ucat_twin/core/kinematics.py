"""Fossen kinematics of Eqs. 1-3: R(eta), T(eta), J(eta) and J(eta)^-1 (pure NumPy).

Eq. 2 and Eq. 3 as printed have slips (against Fossen 2011, Handbook of Marine Craft Hydrodynamics and Motion Control, Section 2.2): R's elements (1,3) and (3,1)
are Fossen's zyx values here, and J^-1 = blockdiag(R^T, T^-1), since T is not orthogonal.
"""

from __future__ import annotations

import math

import numpy as np

from ucat_twin.core.jit import njit


def rotation(phi: float, theta: float, psi: float) -> np.ndarray:
    """R(eta) of Eq. 2 (corrected), body -> NED: R = Rz(psi) Ry(theta) Rx(phi)."""
    cf, sf = np.cos(phi), np.sin(phi)
    ct, st = np.cos(theta), np.sin(theta)
    cp, sp = np.cos(psi), np.sin(psi)
    return np.array(
        [
            [cp * ct, -sp * cf + cp * st * sf, sp * sf + cp * cf * st],
            [sp * ct, cp * cf + sf * st * sp, -cp * sf + st * sp * cf],
            [-st, ct * sf, ct * cf],
        ]
    )


def t_matrix(phi: float, theta: float) -> np.ndarray:
    """T(eta) of Eq. 2: Euler-angle rates = T [p, q, r] (singular at theta = +-pi/2)."""
    cf, sf = np.cos(phi), np.sin(phi)
    ct, tt = np.cos(theta), np.tan(theta)
    return np.array([[1.0, sf * tt, cf * tt], [0.0, cf, -sf], [0.0, sf / ct, cf / ct]])


def t_inverse(phi: float, theta: float) -> np.ndarray:
    """T(eta)^-1 (Eq. 3, corrected): [p, q, r] = T^-1 Euler-angle rates."""
    cf, sf = np.cos(phi), np.sin(phi)
    ct, st = np.cos(theta), np.sin(theta)
    return np.array([[1.0, 0.0, -st], [0.0, cf, ct * sf], [0.0, -sf, ct * cf]])


def jacobian(eta: np.ndarray) -> np.ndarray:
    """J(eta) of Eq. 2 (6x6): eta_dot = J(eta) nu (Eq. 1)."""
    _, _, _, phi, theta, psi = np.asarray(eta, dtype=float)
    j = np.zeros((6, 6))
    j[:3, :3] = rotation(phi, theta, psi)
    j[3:, 3:] = t_matrix(phi, theta)
    return j


def jacobian_inverse(eta: np.ndarray) -> np.ndarray:
    """J(eta)^-1 = blockdiag(R^T, T^-1) (Eq. 3, corrected)."""
    _, _, _, phi, theta, psi = np.asarray(eta, dtype=float).tolist()
    return jacobian_inverse_cs(math.cos(phi), math.sin(phi), math.cos(theta), math.sin(theta),
                               math.cos(psi), math.sin(psi))


@njit
def jacobian_inverse_kernel(cf, sf, ct, st, cp, sp, out, o):
    """J(eta)^-1 = blockdiag(R^T, T^-1) (Eq. 3, corrected) into out[o:o+36], row-major, from the
    cosines and sines of phi, theta, psi (the control laws compute them once per tick). The same
    entries, bit for bit, as ``rotation(...).T`` and ``t_inverse(...)``: R^T's rows are R's
    columns (Eq. 2, corrected)."""
    for k in range(36):
        out[o + k] = 0.0
    out[o + 0] = cp * ct
    out[o + 1] = sp * ct
    out[o + 2] = -st
    out[o + 6] = -sp * cf + cp * st * sf
    out[o + 7] = cp * cf + sf * st * sp
    out[o + 8] = ct * sf
    out[o + 12] = sp * sf + cp * cf * st
    out[o + 13] = -cp * sf + st * sp * cf
    out[o + 14] = ct * cf
    out[o + 21] = 1.0
    out[o + 23] = -st
    out[o + 28] = cf
    out[o + 29] = ct * sf
    out[o + 34] = -sf
    out[o + 35] = ct * cf


def jacobian_inverse_cs(cf: float, sf: float, ct: float, st: float, cp: float, sp: float) -> np.ndarray:
    """J(eta)^-1 (6, 6) from the cosines and sines of phi, theta, psi: :func:`jacobian_inverse_kernel`."""
    out = np.empty(36)
    jacobian_inverse_kernel(cf, sf, ct, st, cp, sp, out, 0)
    return out.reshape(6, 6)


def wrap_angle(a):
    """Angle(s) wrapped to [-pi, pi)."""
    return (np.asarray(a) + np.pi) % (2.0 * np.pi) - np.pi


@njit
def wrap_angle_float(a: float) -> float:
    """:func:`wrap_angle` of one float, the same value bit for bit (Python's and numba's float %
    have NumPy's floor-mod rule, all built on fmod); compiled, so kernels call it too."""
    return (a + math.pi) % (2.0 * math.pi) - math.pi


def wrap_pi(a) -> np.ndarray:
    """Angle(s) wrapped to (-pi, pi] (the allocation's and filters' convention, atan2's range);
    angles already inside are returned bit for bit."""
    a = np.asarray(a, dtype=float)
    return np.where((a > -np.pi) & (a <= np.pi), a, np.pi - np.mod(np.pi - a, 2.0 * np.pi))


@njit
def wrap_pi_float(a: float) -> float:
    """:func:`wrap_pi` of one float, the same value (Python's % is NumPy's floor mod); compiled,
    so kernels call it too."""
    return a if -math.pi < a <= math.pi else math.pi - (math.pi - a) % (2.0 * math.pi)
