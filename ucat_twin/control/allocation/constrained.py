"""The constrained allocation (beyond the paper): the SciPy LP of a saturated demand.

Part of :mod:`ucat_twin.control.allocation` (its docstring describes the layouts and kernels)."""

from __future__ import annotations

import functools
import math

import numpy as np

from ucat_twin.core.robot import N_FINS
from ucat_twin.control.allocation.checks import _readonly
from ucat_twin.control.allocation.kernels import allocate_finish_kernel, heaviside_x_kernel, unit_demand_kernel
from ucat_twin.control.allocation.layout import (
    AO_NEED_LP, AO_SAT, AO_SCALE, P_F_MAX, P_LEVEL_DOFS, P_LEVEL_LEN, P_N_LEVELS, P_POLYGON,
)
from ucat_twin.control.allocation.matrices import _B_SIGNS, _PINV


# --------------------------------------------------------------------------------------------
# Constrained allocation (beyond the paper): the LP of a saturated demand, in Python (SciPy)


@functools.lru_cache(maxsize=16)
def _polygon(n_sides: int) -> tuple[np.ndarray, float]:
    """Unit normals (n, 2) and offset of the regular n-gon inscribed in the unit circle with a
    vertex at angle 0: c_k H + s_k V <= cos(pi / n)."""
    ang = (2.0 * np.arange(n_sides) + 1.0) * np.pi / n_sides
    return _readonly(np.stack([np.cos(ang), np.sin(ang)], axis=1)), math.cos(math.pi / n_sides)


def _polygon_constraints(n_sides: int, f_max: float, n_extra: int) -> tuple[np.ndarray, np.ndarray]:
    normals, off = _polygon(n_sides)
    g = np.zeros((4 * n_sides, 8 + n_extra))
    for i in range(N_FINS):
        g[i * n_sides : (i + 1) * n_sides, i] = normals[:, 0]
        g[i * n_sides : (i + 1) * n_sides, 4 + i] = normals[:, 1]
    return g, np.full(4 * n_sides, f_max * off)


def _constrained_one(
    u: np.ndarray, m0: float, levels, polygon_sides: int, f_max: float
) -> tuple[np.ndarray, bool]:
    """One saturated demand tau_n = m0 * u: lexicographic linear programmes, then a small QP.

    Stage k (levels in priority order): maximise beta_k in [0, |d_k|] such that some [H; V]
    inside the per-fin polygons gives B_Lj x = beta_j* e_j for the levels already solved, B_Lk x =
    beta_k e_k, and B_Lj x = 0 for the levels below (e_k = d_k / |d_k|, d_k the demand rows of
    level k). Each level therefore keeps its own direction and is scaled only when the levels
    above leave too little force. Final stage: among the x that give the achieved wrench r, the
    one nearest to the Heaviside allocation of r (unique, hence continuous in the demand), a
    2-variable QP on the null space of B: the projection of the unconstrained optimum onto the
    polygon, solved exactly as a least-distance programme with scipy.optimize.nnls.
    """
    from scipy.optimize import linprog, nnls

    b = _B_SIGNS
    g_ub, h_ub = _polygon_constraints(polygon_sides, f_max, 1)
    x_bounds = [(-f_max, f_max)] * 8
    dirs, norms = [], []
    for rows in levels:
        d = u[list(rows)]
        nd = float(np.linalg.norm(d))
        dirs.append(d / nd if nd > 0.0 else d)
        norms.append(nd * m0 if nd > 0.0 else 0.0)  # may be inf for m0 ~ 1e308: no upper bound
    betas = [0.0] * len(levels)
    x_lp = np.zeros(8)
    for k, rows in enumerate(levels):
        if norms[k] == 0.0:
            continue
        a_eq = np.zeros((6, 9))
        b_eq = np.zeros(6)
        for j, rj in enumerate(levels):
            a_eq[list(rj), :8] = b[list(rj)]
            if j < k:
                b_eq[list(rj)] = betas[j] * dirs[j]
            elif j == k:
                a_eq[list(rj), 8] = -dirs[k]
        c = np.zeros(9)
        c[8] = -1.0
        ub = norms[k] if math.isfinite(norms[k]) else None
        res = linprog(c, A_ub=g_ub, b_ub=h_ub, A_eq=a_eq, b_eq=b_eq, bounds=x_bounds + [(0.0, ub)], method="highs")
        if res.status == 0:  # else beta_k = 0: the previous x_lp already gives it
            betas[k] = min(float(res.x[8]), norms[k])
            x_lp = res.x[:8]
    achieved_n = np.zeros(6)
    for k, rows in enumerate(levels):
        achieved_n[list(rows)] = betas[k] * dirs[k]
    # Exact range part, null-space part from the LP: B x0 = achieved_n exactly.
    pinv = _PINV
    x0 = pinv @ achieved_n + (x_lp - pinv @ (b @ x_lp))
    # Final QP over z = (a, c): x = x0 + N z, N = [n_h, n_v] (orthonormal null space of B).
    null = np.zeros((8, 2))
    null[:4, 0] = 0.5
    null[4:, 1] = np.array([1.0, -1.0, 1.0, -1.0]) * 0.5
    x_ref = np.empty(8)
    heaviside_x_kernel(achieved_n, x_ref)
    z_star = null.T @ (x_ref - x0)
    g8 = g_ub[:, :8]
    slack = h_ub - g8 @ x0
    gn = g8 @ null
    z = np.zeros(2)
    if np.all(gn @ z_star <= slack + 1e-12):
        z = z_star
    else:
        # Projection of z* onto the polygon {z: gn z <= slack} as a least-distance programme,
        # min |w| s.t. -gn w >= -(slack - gn z*), solved exactly through SciPy's NNLS
        # (Lawson and Hanson, Solving Least Squares Problems, 1974, ch. 23).
        c = slack + 1e-12 * f_max - gn @ z_star
        e = np.vstack([-gn.T, -c[None, :]])
        rhs = np.zeros(3)
        rhs[2] = 1.0
        lam, _ = nnls(e, rhs, maxiter=50 * e.shape[1])
        resid = e @ lam - rhs
        if abs(resid[2]) > 1e-14:
            z_try = z_star - resid[:2] / resid[2]
            if np.all(gn @ z_try <= slack + 1e-9 * f_max):
                z = z_try
    x = x0 + null @ z
    saturated = any(norms[k] > 0.0 and betas[k] < norms[k] * (1.0 - 1e-6) for k in range(len(levels)))
    return x, saturated


def _levels_of_row(plan: np.ndarray) -> tuple[tuple[int, ...], ...]:
    """The priority levels packed in a plan row (P_N_LEVELS, P_LEVEL_LEN, P_LEVEL_DOFS)."""
    levels, k = [], 0
    for n in range(int(plan[P_N_LEVELS])):
        m = int(plan[P_LEVEL_LEN + n])
        levels.append(tuple(int(plan[P_LEVEL_DOFS + k + j]) for j in range(m)))
        k += m
    return tuple(levels)


def allocate_lp(plan: np.ndarray, tau: np.ndarray, prev: np.ndarray, has_prev: float, out: np.ndarray) -> None:
    """Finish a demand that :func:`allocate_kernel` flagged with out[AO_NEED_LP] = 1 (a saturated
    "constrained" demand): the prioritised linear programmes of :func:`_constrained_one` (SciPy,
    ~10 ms), then :func:`allocate_finish_kernel` on their [H; V] with gain 1. Sets
    out[AO_SAT] (some level not met in full), out[AO_SCALE] (= |tau_n achieved| / |tau_n|) and
    out[AO_NEED_LP] = 0. Needs only the plan row (levels, polygon sides and f_max are in it)."""
    u = np.empty(6)
    m0 = float(unit_demand_kernel(plan, tau, u))
    x, sat = _constrained_one(u, m0, _levels_of_row(plan), int(plan[P_POLYGON]), float(plan[P_F_MAX]))
    # |tau_n achieved| / |tau_n| with tau_n = m0 u, ordered to avoid under/overflow
    ratio = float(np.linalg.norm(_B_SIGNS @ x) / m0 / np.linalg.norm(u))
    allocate_finish_kernel(plan, np.ascontiguousarray(x, dtype=float), 1.0, prev, has_prev, out)
    out[AO_SAT] = 1.0 if sat else 0.0
    out[AO_SCALE] = min(1.0, max(ratio, 5e-324)) if sat else 1.0
    out[AO_NEED_LP] = 0.0
