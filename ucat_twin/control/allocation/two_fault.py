"""Two faulty fins: prioritised least squares (beyond the paper), a linear map per fault pair.

Part of :mod:`ucat_twin.control.allocation` (its docstring describes the layouts and kernels)."""

from __future__ import annotations

import functools

import numpy as np

from ucat_twin.control.allocation.checks import _readonly
from ucat_twin.control.allocation.matrices import _B_SIGNS


# --------------------------------------------------------------------------------------------
# Two faulty fins: prioritised least squares (beyond the paper), a linear map per fault pair


def _pinv_abs(a: np.ndarray, tol: float) -> np.ndarray:
    """Moore-Penrose inverse that drops singular values below the absolute ``tol`` (a task
    already fully constrained by higher levels has a round-off-sized, not an invertible, part)."""
    uu, s, vt = np.linalg.svd(a, full_matrices=False)
    keep = s > tol
    return (vt[keep].T / s[keep]) @ uu[:, keep].T


def _prioritised_least_squares(a: np.ndarray, levels: tuple[tuple[int, ...], ...]) -> np.ndarray:
    """Linear map X with x = X t solving the lexicographic least-squares problem
    min |a_L1 x - t_L1|, then min |a_L2 x - t_L2| among those minimisers, ..., then min |x|
    (the classic task-priority recursion with null-space projectors)."""
    n = a.shape[1]
    x_map = np.zeros((n, a.shape[0]))
    null = np.eye(n)
    for rows in levels:
        ak = a[list(rows)]
        akn = ak @ null
        p = _pinv_abs(akn, 1e-9)
        sel = np.zeros((len(rows), a.shape[0]))
        sel[np.arange(len(rows)), list(rows)] = 1.0
        x_map = x_map + p @ (sel - ak @ x_map)
        null = null - p @ akn
    x_map[np.abs(x_map) < 1e-15] = 0.0
    return x_map


@functools.lru_cache(maxsize=256)
def _two_fault_map(pair: tuple[int, int], levels: tuple[tuple[int, ...], ...]) -> np.ndarray:
    """(8, 6) map tau_n -> [H; V] of the two-fault allocation (zero rows for the faulty fins)."""
    keep = [j for j in range(8) if j % 4 not in pair]
    x_map = np.zeros((8, 6))
    x_map[keep] = _prioritised_least_squares(_B_SIGNS[:, keep], levels)
    return _readonly(x_map)
