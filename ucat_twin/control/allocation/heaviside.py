"""The Heaviside allocation (Eqs. 24-31) as two constant matrices.

Part of :mod:`ucat_twin.control.allocation` (its docstring describes the layouts and kernels)."""

from __future__ import annotations


import numpy as np

from ucat_twin.control.allocation.checks import _readonly


# --------------------------------------------------------------------------------------------
# Heaviside allocation (Eqs. 24-31) as two constant matrices


def heaviside_terms(tau_n) -> tuple[np.ndarray, np.ndarray]:
    """The bracketed terms (h, v), each (..., 4), of Eqs. 24-31 written out for a normalised
    demand tau_n (..., 6); H(t) t = max(t, 0), H(-t) t = min(t, 0) (H(0) never matters).
    The self-consistent allocation is H_i = h_i / 2, V_i = v_i / 4, i.e.
    f_i = 1/4 sqrt((2 h_i)^2 + v_i^2) and phi_i = atan2(v_i, 2 h_i).

    This literal form defines the constant matrices _HEAVI_POS / _HEAVI_NEG that the kernels
    use (x = max(u, 0) W+ + min(u, 0) W-, the same piecewise-linear map, tested equal); it is
    not evaluated per tick."""
    u = np.asarray(tau_n, dtype=float)
    tx, ty, tz, tk, tm, tn = (u[..., j] for j in range(6))
    px, nx = np.maximum(tx, 0.0), np.minimum(tx, 0.0)  # H(tau_x) tau_x, H(-tau_x) tau_x
    py, ny = np.maximum(ty, 0.0), np.minimum(ty, 0.0)
    pn, nn = np.maximum(tn, 0.0), np.minimum(tn, 0.0)
    h = np.stack(
        [
            px - ny - nn,  # Eqs. 24, 28 (FR)
            -nx - ny + pn,  # Eqs. 25, 29 (RR)
            -nx + py - nn,  # Eqs. 26, 30 (RL)
            px + py + pn,  # Eqs. 27, 31 (FL)
        ],
        axis=-1,
    )
    v = np.stack([tz + tk - tm, tz + tk + tm, tz - tk + tm, tz - tk - tm], axis=-1)  # Eqs. 12-15 x 4
    return h, v


def _heaviside_literal(u: np.ndarray) -> np.ndarray:
    h, v = heaviside_terms(u)
    return np.concatenate([0.5 * h, 0.25 * v], axis=-1)


_EYE6 = np.eye(6)
_HEAVI_POS = _readonly(_heaviside_literal(_EYE6))  # (6, 8): x of tau_n = +e_j
_HEAVI_NEG = _readonly(-_heaviside_literal(-_EYE6))  # (6, 8): x of tau_n = -e_j, per unit of tau_n_j
