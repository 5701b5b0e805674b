"""Eq. 6's matrix B (from the robot description's sign pairs), Eq. 7's pseudo-inverse and
Table 2's reduced inverses.

Part of :mod:`ucat_twin.control.allocation` (its docstring describes the layouts and kernels)."""

from __future__ import annotations

import functools
import math

import numpy as np

from ucat_twin.core.errors import ConfigError
from ucat_twin.core.params import AllocationParams, FIN_NAMES
from ucat_twin.core.robot import ROBOT
from ucat_twin.control.allocation.checks import _as_float_array, _check_allocation_params, _parse_faulty, _readonly


# --------------------------------------------------------------------------------------------
# Matrices (Eqs. 6, 7, Table 2)


# columns C_h^1..C_h^4, C_v^1..C_v^4 (Eq. 6), from the robot description's sign pairs (X: sx,
# Y: sy, Z: 1, K: -sy, M: -sx, N: sx sy; ucat_twin.core.robot)
_B_SIGNS = np.array(ROBOT.allocation_signs(), dtype=float)
_readonly(_B_SIGNS)
# B's rows are orthogonal with squared norm 4, so B^dagger = B^T (B B^T)^-1 = B^T / 4 (Eq. 7).
_PINV = _readonly(_B_SIGNS.T / 4.0)


@functools.lru_cache(maxsize=64)
def _row_scale(params: AllocationParams) -> np.ndarray:
    """[c psi_f, s psi_f, 1, M_Phi, M_theta, M_psi]: tau = row_scale * tau_n (Eq. 6)."""
    _check_allocation_params(params)
    return _readonly(
        np.array([math.cos(params.psi_f), math.sin(params.psi_f), 1.0, params.m_phi, params.m_theta, params.m_psi])
    )


def allocation_matrix(params: AllocationParams = AllocationParams()) -> np.ndarray:
    """B of Eq. 6, (6, 8): B [H_c; V_c] = tau_n, columns C_h^1..4 then C_v^1..4.

    B's entries are +-1 and 0 whatever the parameters: psi_f and the moment arms enter only
    through tau_n (:func:`normalised_wrench`)."""
    _check_allocation_params(params)
    return _B_SIGNS.copy()


def normalised_wrench(tau, params: AllocationParams = AllocationParams()) -> np.ndarray:
    """tau_n of Eq. 6, (..., 6): [X / c psi_f, Y / s psi_f, Z, K / M_Phi, M / M_theta, N / M_psi]."""
    t = _as_float_array(tau, "tau", 6)
    return t / _row_scale(params)


def pseudo_inverse(params: AllocationParams = AllocationParams()) -> np.ndarray:
    """B^dagger = B^T (B B^T)^-1 of Eq. 7, (8, 6) (= B^T / 4)."""
    _check_allocation_params(params)
    return _PINV.copy()


def _fault_columns(i: int) -> list[int]:
    return [j for j in range(8) if j not in (i, i + 4)]


@functools.lru_cache(maxsize=8)
def _reduced_inverse(i: int) -> np.ndarray:
    return _readonly(np.linalg.inv(_B_SIGNS[:, _fault_columns(i)]))


def reduced_inverse(faulty: str, params: AllocationParams = AllocationParams()) -> np.ndarray:
    """B_r^-1 of Table 2, (6, 6): inverse of B (Eq. 6) without C_h^i and C_v^i of the faulty fin
    (Sec. 3.1, Eq. 35). Rows: H then V of the three healthy fins in ascending fin order."""
    idx = _parse_faulty(faulty)
    if len(idx) != 1:
        raise ConfigError(f"reduced_inverse: faulty = {faulty!r}; allowed: one of {', '.join(FIN_NAMES)}")
    _check_allocation_params(params)
    return _reduced_inverse(idx[0]).copy()
