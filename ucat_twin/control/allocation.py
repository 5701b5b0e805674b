"""Control allocation of U-CAT: body wrench -> fin forces, zero-directions and amplitudes.

Pure NumPy (SciPy only for the constrained method); no MuJoCo. Paper: Remmas, Chemori, Kruusmaa
(2023), Sec. 2.3 and 3, Eqs. 5-39, Tables 1-2. Conventions of :mod:`ucat_twin.core.params`: body
wrench tau = [X, Y, Z, K, M, N] (N, N m) in the body frame (x forward, y starboard, z down), fin
order FR, RR, RL, FL. Every function takes one demand (6,) or a batch (..., 6) and never loops in
Python over a batch (except the constrained method, which solves small linear programmes one
saturated demand at a time; see :func:`allocate`).

Fin i produces a mean force f_i >= 0 along its zero-direction phi_i. With H_i = f_i cos(phi_i)
and V_i = f_i sin(phi_i) the wrench is linear (Eq. 5): B [H; V] = tau_n (Eq. 6), where
tau_n = tau / [c psi_f, s psi_f, 1, M_Phi, M_theta, M_psi] is the normalised wrench.

Reading of the paper (see shared/paper_notes.md):
- Angles come from atan2(V_i, H_i), never atan(V_i / H_i) (Eqs. 16-19, 24-27, 39 print atan):
  with f_i >= 0, atan loses the sign of H_i and the fin pushes the wrong way.
- Eqs. 28-31 place the factor 2 ambiguously. The self-consistent form (the one for which Eq. 5
  applied to (f, phi) returns the demand) is f_i = 1/4 sqrt((2 h_i)^2 + v_i^2), i.e.
  H_i = h_i / 2 and V_i = v_i / 4 with h_i, v_i the bracketed terms of Eqs. 24-31.
- Heaviside H(0): every H(.) of Eqs. 24-31 multiplies its own argument, H(t) t = max(t, 0) and
  H(-t) t = min(t, 0), so the value chosen for H(0) never changes a result. We take H(0) = 0;
  a zero demand component contributes no force.
- Table 2 equals the inverse of Eq. 6's B with the faulty fin's two columns removed (checked in
  the tests, all entries); Eq. 35's printed pattern is garbled and not used.

Saturation (all methods except "constrained"): when the largest fin force exceeds
f_max = max_thrust() (the thrust at A_max), all four forces are multiplied by one common factor
``scale`` = f_max / max_i f_i, which keeps the zero-directions and therefore the direction of the
whole wrench (the produced wrench is exactly scale * tau). ``saturated`` and ``scale`` are
reported on every call.

Zero-force fins: the direction of a zero force is undefined; such a fin keeps the direction the
caller passes in ``previous_zero_direction`` (the allocation stays a pure function). A force at
or below ``AllocationParams.zero_force_tol`` times the demand's largest fin force is set to
exactly 0 and treated the same way (it is round-off). Faulty fins have force and amplitude
exactly 0.0 and also hold their previous direction.
"""

from __future__ import annotations

import functools
import math
from dataclasses import dataclass
from typing import Callable

import numpy as np

from ucat_twin.core.errors import ConfigError
from ucat_twin.core.kinematics import wrap_pi as _wrap_pi, wrap_pi_float as _wrap_pi_float
from ucat_twin.core.params import FIN_NAMES, AllocationParams, FinParams, WaterParams, thrust_constant

WRENCH_NAMES: tuple[str, ...] = ("surge", "sway", "heave", "roll", "pitch", "yaw")
"""Names of the components of tau = [X, Y, Z, K, M, N], as used by ``priorities``."""

NOMINAL_METHODS: tuple[str, ...] = ("heaviside", "pseudoinverse", "constrained")
"""Values of ``allocate(..., method=)`` (used with no faulty fin)."""

DEFAULT_PRIORITIES: dict[str, tuple[tuple[str, ...], ...]] = {
    "constrained": (("heave", "yaw"), ("surge",), ("sway", "roll", "pitch")),
    "two_fault": (("surge",), ("heave",), ("yaw",), ("sway", "roll", "pitch")),
}
"""Default degree-of-freedom priorities (highest first) of the two methods that use them."""



# --------------------------------------------------------------------------------------------
# Result


@dataclass(frozen=True)
class AllocationResult:
    """Output of :func:`allocate`; ``...`` is the batch shape of the demand ((): one demand).

    force:          (..., 4) N, >= 0, fin order FR, RR, RL, FL; faulty fins exactly 0.0;
                    never above max_thrust().
    zero_direction: (..., 4) rad in (-pi, pi]; a fin whose force is 0 keeps the previous one.
    amplitude:      (..., 4) rad in [0, a_max]: Eq. 32 of ``force``.
    saturated:      (...) bool: the demand exceeded what the fins can give.
    scale:          (...) in (0, 1]: the common factor applied to all forces (1 if not
                    saturated). For "constrained" (no common factor) it is the fraction of the
                    normalised demand's norm that is produced, |tau_n achieved| / |tau_n|.
    faulty:         fins treated as failed, () when nominal.
    method:         "heaviside" | "pseudoinverse" | "constrained" (nominal),
                    "column_elimination" (one faulty fin, Eqs. 35-39), "two_fault".
    achieved:       (..., 6) the wrench [X, Y, Z, K, M, N] that Eq. 5 gives for (force,
                    zero_direction): the demand itself unless saturated.
    """

    force: np.ndarray
    zero_direction: np.ndarray
    amplitude: np.ndarray
    saturated: np.ndarray
    scale: np.ndarray
    faulty: tuple[str, ...]
    method: str
    achieved: np.ndarray | None = None


# --------------------------------------------------------------------------------------------
# Validation helpers


def _check_allocation_params(params: AllocationParams) -> None:
    if not isinstance(params, AllocationParams):
        raise ConfigError(f"params must be an AllocationParams, got {type(params).__name__}")
    _check_allocation_params_cached(params)


@functools.lru_cache(maxsize=64)
def _check_allocation_params_cached(params: AllocationParams) -> None:
    if not (math.isfinite(params.psi_f) and 0.0 < params.psi_f < math.pi / 2):
        raise ConfigError(f"AllocationParams.psi_f = {params.psi_f!r} rad; allowed: 0 < psi_f < pi/2")
    for name in ("m_phi", "m_theta", "m_psi"):
        v = getattr(params, name)
        if not (math.isfinite(v) and v > 0.0):
            raise ConfigError(f"AllocationParams.{name} = {v!r} m; allowed: a finite value > 0")
    if not (math.isfinite(params.zero_force_tol) and 0.0 <= params.zero_force_tol <= 1e-3):
        raise ConfigError(
            f"AllocationParams.zero_force_tol = {params.zero_force_tol!r}; allowed: 0 <= tol <= 1e-3"
        )
    if not (isinstance(params.polygon_sides, int) and params.polygon_sides >= 8):
        raise ConfigError(
            f"AllocationParams.polygon_sides = {params.polygon_sides!r}; allowed: an integer >= 8"
        )


@functools.lru_cache(maxsize=64)
def _fin_model(fin: FinParams, water: WaterParams) -> tuple[float, float, float]:
    """(thrust constant K, a_max, f_max), validated."""
    if not isinstance(fin, FinParams):
        raise ConfigError(f"fin must be a FinParams, got {type(fin).__name__}")
    if not isinstance(water, WaterParams):
        raise ConfigError(f"water must be a WaterParams, got {type(water).__name__}")
    for name in ("c_d", "s_f", "r_c", "omega"):
        v = getattr(fin, name)
        if not (math.isfinite(v) and v > 0.0):
            raise ConfigError(f"FinParams.{name} = {v!r}; allowed: a finite value > 0")
    if not (math.isfinite(water.density) and water.density > 0.0):
        raise ConfigError(f"WaterParams.density = {water.density!r} kg/m^3; allowed: a finite value > 0")
    if not (math.isfinite(fin.a_max) and 0.0 < fin.a_max <= math.pi):
        raise ConfigError(f"FinParams.a_max = {fin.a_max!r} rad; allowed: 0 < a_max <= pi")
    k = thrust_constant(fin, water)
    return k, float(fin.a_max), 2.0 * k * math.sin(0.5 * fin.a_max) ** 2


def _as_float_array(x, name: str, last: int | None = None) -> np.ndarray:
    try:
        a = np.asarray(x, dtype=float)
    except (TypeError, ValueError):
        raise ConfigError(f"{name} must be numeric, got {x!r}") from None
    if last is not None and (a.ndim == 0 or a.shape[-1] != last):
        raise ConfigError(f"{name} must have shape ({last},) or (..., {last}), got shape {a.shape}")
    if not np.all(np.isfinite(a)):
        bad = a[~np.isfinite(a)].ravel()[0]
        raise ConfigError(f"{name} must be finite, got a value {bad!r}; allowed: finite numbers")
    return a


def _parse_faulty(faulty) -> tuple[int, ...]:
    """Sorted fin indices of the faulty fins (0, 1 or 2 of them)."""
    if faulty is None:
        return ()
    names = (faulty,) if isinstance(faulty, str) else tuple(faulty)
    idx = []
    for n in names:
        if not isinstance(n, str) or n not in FIN_NAMES:
            raise ConfigError(f"faulty fin {n!r} unknown; allowed: {', '.join(FIN_NAMES)}")
        i = FIN_NAMES.index(n)
        if i in idx:
            raise ConfigError(f"faulty = {faulty!r} names fin {n!r} twice; allowed: distinct fins")
        idx.append(i)
    if len(idx) > 2:
        raise ConfigError(f"faulty = {faulty!r} names {len(idx)} fins; allowed: at most 2")
    return tuple(sorted(idx))


def _parse_priorities(priorities, method: str) -> tuple[tuple[int, ...], ...]:
    """Levels of wrench indices, highest priority first; unlisted DOFs form a last level."""
    if priorities is None:
        priorities = DEFAULT_PRIORITIES[method]
    if isinstance(priorities, str):
        priorities = (priorities,)
    levels: list[tuple[int, ...]] = []
    seen: set[int] = set()
    for level in priorities:
        names = (level,) if isinstance(level, str) else tuple(level)
        if not names:
            raise ConfigError(f"priorities = {priorities!r} has an empty level; allowed: names of {WRENCH_NAMES}")
        lv = []
        for n in names:
            if n not in WRENCH_NAMES:
                raise ConfigError(f"priorities: unknown degree of freedom {n!r}; allowed: {', '.join(WRENCH_NAMES)}")
            j = WRENCH_NAMES.index(n)
            if j in seen:
                raise ConfigError(f"priorities: {n!r} listed twice in {priorities!r}; allowed: each at most once")
            seen.add(j)
            lv.append(j)
        levels.append(tuple(lv))
    rest = tuple(j for j in range(6) if j not in seen)
    if rest:
        levels.append(rest)
    return tuple(levels)



def _readonly(a: np.ndarray) -> np.ndarray:
    a.setflags(write=False)
    return a


# --------------------------------------------------------------------------------------------
# Matrices (Eqs. 6, 7, Table 2)


_B_SIGNS = np.array(
    [  # columns C_h^1..C_h^4, C_v^1..C_v^4 (Eq. 6)
        [1, -1, -1, 1, 0, 0, 0, 0],
        [-1, -1, 1, 1, 0, 0, 0, 0],
        [0, 0, 0, 0, 1, 1, 1, 1],
        [0, 0, 0, 0, 1, 1, -1, -1],
        [0, 0, 0, 0, -1, 1, 1, -1],
        [-1, 1, -1, 1, 0, 0, 0, 0],
    ],
    dtype=float,
)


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


@functools.lru_cache(maxsize=64)
def _pinv(params: AllocationParams) -> np.ndarray:
    _check_allocation_params(params)
    # B's rows are orthogonal with squared norm 4, so B^T (B B^T)^-1 = B^T / 4 (Eq. 7).
    return _readonly(_B_SIGNS.T / 4.0)


def pseudo_inverse(params: AllocationParams = AllocationParams()) -> np.ndarray:
    """B^dagger = B^T (B B^T)^-1 of Eq. 7, (8, 6) (= B^T / 4)."""
    return _pinv(params).copy()


def _fault_columns(i: int) -> list[int]:
    return [j for j in range(8) if j not in (i, i + 4)]


@functools.lru_cache(maxsize=64)
def _reduced_inverse(i: int, params: AllocationParams) -> np.ndarray:
    _check_allocation_params(params)
    return _readonly(np.linalg.inv(_B_SIGNS[:, _fault_columns(i)]))


def reduced_inverse(faulty: str, params: AllocationParams = AllocationParams()) -> np.ndarray:
    """B_r^-1 of Table 2, (6, 6): inverse of B (Eq. 6) without C_h^i and C_v^i of the faulty fin
    (Sec. 3.1, Eq. 35). Rows: H then V of the three healthy fins in ascending fin order."""
    idx = _parse_faulty(faulty)
    if len(idx) != 1:
        raise ConfigError(f"reduced_inverse: faulty = {faulty!r}; allowed: one of {', '.join(FIN_NAMES)}")
    return _reduced_inverse(idx[0], params).copy()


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
def _two_fault_map(pair: tuple[int, int], levels: tuple[tuple[int, ...], ...], params: AllocationParams) -> np.ndarray:
    """(8, 6) map tau_n -> [H; V] of the two-fault allocation (zero rows for the faulty fins)."""
    _check_allocation_params(params)
    keep = [j for j in range(8) if j % 4 not in pair]
    x_map = np.zeros((8, 6))
    x_map[keep] = _prioritised_least_squares(_B_SIGNS[:, keep], levels)
    return _readonly(x_map)


# --------------------------------------------------------------------------------------------
# Thrust model (drag model and Eq. 32)


def thrust_from_amplitude(A, fin: FinParams = FinParams(), water: WaterParams = WaterParams()) -> np.ndarray:
    """Mean thrust (N) of a fin flapping with amplitude A (rad): the drag model that Eq. 32
    inverts, f = 2 C_d rho S_f (r_c omega)^2 (1 - cos A), evaluated as K 2 sin^2(A / 2) (same
    value, no cancellation for small A). Even in A; meaningful for 0 <= A <= pi. Not clipped:
    this is the model, the allocation never commands more than a_max."""
    k, _, _ = _fin_model(fin, water)
    a = _as_float_array(A, "A")
    return 2.0 * k * np.sin(0.5 * a) ** 2


def amplitude_from_thrust(f, fin: FinParams = FinParams(), water: WaterParams = WaterParams()) -> np.ndarray:
    """Eq. 32: A = arccos(1 - f / (2 C_d rho S_f (r_c omega)^2)), in [0, a_max].

    Evaluated as A = 2 arcsin(sqrt(f / (2 K))), the same function without arccos's loss of
    precision near f = 0 (round trip exact to ~1e-16 rad). f is clipped to [0, max_thrust()]
    first, so the amplitude never leaves [0, a_max]."""
    k, a_max, f_max = _fin_model(fin, water)
    ff = np.clip(_as_float_array(f, "f"), 0.0, f_max)
    return np.minimum(2.0 * np.arcsin(np.sqrt(ff / (2.0 * k))), a_max)


def max_thrust(fin: FinParams = FinParams(), water: WaterParams = WaterParams()) -> float:
    """N, the thrust of one fin at A = a_max (about 9.23 N with Table 1 and a_max = 1.2 rad)."""
    return _fin_model(fin, water)[2]


# --------------------------------------------------------------------------------------------
# Eq. 5


def wrench_from_fins(force, zero_direction, params: AllocationParams = AllocationParams()) -> np.ndarray:
    """Eq. 5, (..., 6): the body wrench [X, Y, Z, K, M, N] of fin forces f_i (N) along
    zero-directions phi_i (rad), via H = f cos(phi), V = f sin(phi) and Eq. 6."""
    f = _as_float_array(force, "force", 4)
    phi = _as_float_array(zero_direction, "zero_direction", 4)
    return _wrench(f, phi, params)


def _wrench(f: np.ndarray, phi: np.ndarray, params: AllocationParams) -> np.ndarray:
    hv = np.concatenate(np.broadcast_arrays(f * np.cos(phi), f * np.sin(phi)), axis=-1)
    return (hv @ _B_SIGNS.T) * _row_scale(params)


# --------------------------------------------------------------------------------------------
# Allocation methods on the unit-scaled normalised demand u (..., 6), |u| <= ~7.
# Each returns x = [H; V] (..., 8) for tau_n = u (linear in u except for Heaviside's max/min,
# which is positively homogeneous: x(c u) = c x(u) for c >= 0).


def heaviside_terms(tau_n) -> tuple[np.ndarray, np.ndarray]:
    """The bracketed terms (h, v), each (..., 4), of Eqs. 24-31 written out for a normalised
    demand tau_n (..., 6); H(t) t = max(t, 0), H(-t) t = min(t, 0) (H(0) never matters).
    The self-consistent allocation is H_i = h_i / 2, V_i = v_i / 4, i.e.
    f_i = 1/4 sqrt((2 h_i)^2 + v_i^2) and phi_i = atan2(v_i, 2 h_i)."""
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


def _x_heaviside(u: np.ndarray, params: AllocationParams, _faulty) -> np.ndarray:
    """Eqs. 24-31 (self-consistent factor 2): [H; V] with H_i = h_i / 2, V_i = v_i / 4.
    Evaluated as max(u, 0) @ W+ + min(u, 0) @ W-, the same piecewise-linear map as
    :func:`heaviside_terms` (tested equal), in two matrix products."""
    return np.maximum(u, 0.0) @ _HEAVI_POS + np.minimum(u, 0.0) @ _HEAVI_NEG


def _x_pseudoinverse(u: np.ndarray, params: AllocationParams, _faulty) -> np.ndarray:
    """Eqs. 7-15: [H; V] = B^dagger tau_n."""
    return u @ _pinv(params).T


def _x_column_elimination(u: np.ndarray, params: AllocationParams, faulty) -> np.ndarray:
    """Eqs. 36-37 with Table 2: [H; V] of the healthy fins = B_r^-1 tau_n, faulty fin 0."""
    (i,) = faulty
    x = np.zeros(u.shape[:-1] + (8,))
    x[..., _fault_columns(i)] = u @ _reduced_inverse(i, params).T
    return x


_LINEAR_METHODS: dict[str, Callable[[np.ndarray, AllocationParams, tuple], np.ndarray]] = {
    "heaviside": _x_heaviside,
    "pseudoinverse": _x_pseudoinverse,
    "column_elimination": _x_column_elimination,
}


# --------------------------------------------------------------------------------------------
# Constrained allocation (beyond the paper)


@functools.lru_cache(maxsize=16)
def _polygon(n_sides: int) -> tuple[np.ndarray, float]:
    """Unit normals (n, 2) and offset of the regular n-gon inscribed in the unit circle with a
    vertex at angle 0: c_k H + s_k V <= cos(pi / n)."""
    ang = (2.0 * np.arange(n_sides) + 1.0) * np.pi / n_sides
    return _readonly(np.stack([np.cos(ang), np.sin(ang)], axis=1)), math.cos(math.pi / n_sides)


def _polygon_constraints(n_sides: int, f_max: float, n_extra: int) -> tuple[np.ndarray, np.ndarray]:
    normals, off = _polygon(n_sides)
    g = np.zeros((4 * n_sides, 8 + n_extra))
    for i in range(4):
        g[i * n_sides : (i + 1) * n_sides, i] = normals[:, 0]
        g[i * n_sides : (i + 1) * n_sides, 4 + i] = normals[:, 1]
    return g, np.full(4 * n_sides, f_max * off)


def _constrained_one(
    u: np.ndarray, m0: float, levels, params: AllocationParams, f_max: float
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
    g_ub, h_ub = _polygon_constraints(params.polygon_sides, f_max, 1)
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
    pinv = _pinv(params)
    x0 = pinv @ achieved_n + (x_lp - pinv @ (b @ x_lp))
    # Final QP over z = (a, c): x = x0 + N z, N = [n_h, n_v] (orthonormal null space of B).
    null = np.zeros((8, 2))
    null[:4, 0] = 0.5
    null[4:, 1] = np.array([1.0, -1.0, 1.0, -1.0]) * 0.5
    x_ref = _x_heaviside(achieved_n, params, ())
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


# --------------------------------------------------------------------------------------------
# allocate


def allocate(
    tau,
    faulty=None,
    *,
    method: str = "heaviside",
    previous_zero_direction=None,
    priorities=None,
    params: AllocationParams = AllocationParams(),
    fin: FinParams = FinParams(),
    water: WaterParams = WaterParams(),
) -> AllocationResult:
    """Fin forces, zero-directions and amplitudes for the body wrench ``tau``.

    tau: (6,) or (..., 6) [X, Y, Z, K, M, N] (N, N m), body frame. Finite (else ConfigError).
    faulty: None, one fin name ("FR", "RR", "RL", "FL") or a sequence of 0, 1 or 2 names.
      - none: ``method`` = "heaviside" (default, Eqs. 24-31, self-consistent factor 2),
        "pseudoinverse" (Eqs. 7-23) or "constrained" (beyond the paper, below);
      - one: column elimination, Eqs. 35-39 with Table 2, whatever ``method`` says;
      - two: the prioritised two-fault allocation (beyond the paper, below).
    previous_zero_direction: (4,) or (..., 4) rad, or None (= 0): the direction kept by fins
      whose force is zero (and by faulty fins). Pass the previous call's ``zero_direction``.
    priorities: degree-of-freedom levels, highest first, for "constrained" and the two-fault
      allocation (ignored by the others), e.g. (("heave", "yaw"), "surge"); names from
      WRENCH_NAMES; DOFs not listed form a last level. None: DEFAULT_PRIORITIES.

    Heaviside, pseudo-inverse, column elimination and two-fault allocations are followed by the
    common-scale saturation described in the module docstring, fully vectorised.

    "constrained": respects a_max with priorities (default heave and yaw, then surge, then
    sway, roll, pitch). A demand the Heaviside allocation meets without saturation is returned
    exactly as "heaviside" does. A saturated one is solved with SciPy (one demand at a time, a
    Python loop over the saturated demands of a batch, ~10 ms each): per level a linear
    programme (scipy.optimize.linprog, HiGHS) over [H; V] with each fin's force disc
    |(H_i, V_i)| <= f_max replaced by the inscribed regular polygon of
    ``params.polygon_sides`` sides (64: at most 0.12 % of f_max lost, never exceeded), which
    scales each level along its own direction as little as the levels above allow and uses the
    null space of B that the common scale ignores; then the allocation of that wrench nearest to
    Heaviside's (a 2-variable QP, least-distance form, scipy.optimize.nnls). Wrenches are met to ~1e-9
    relative; ``saturated`` is True when some level could not be met in full.

    Two faulty fins (the paper's future work): the four remaining columns of B cannot meet six
    DOFs. Lexicographic least squares on tau_n (default surge, then heave, then yaw, then sway,
    roll and pitch together, then the smallest [H; V]): surge and heave are always met; yaw is
    met too unless the two healthy fins are on the same side (FR+RR or RL+FL), where the pair's
    surge fixes its yaw moment (N = -+ M_psi X / c psi_f) and yaw is given up; sway, roll and
    pitch get what is left (in general not met). A linear map per fault pair, precomputed.
    """
    tau_a = _as_float_array(tau, "tau", 6)
    plan = plan_allocation(faulty, method=method, priorities=priorities, params=params, fin=fin, water=water)
    prev = None
    if previous_zero_direction is not None:
        prev = _as_float_array(previous_zero_direction, "previous_zero_direction", 4)
    if tau_a.shape == (6,) and (prev is None or prev.shape == (4,)):
        return allocate_one(plan, tau_a, prev)
    return _allocate_batch(plan, tau_a, prev)


# --------------------------------------------------------------------------------------------
# Plan: everything allocate() derives from its arguments other than the demand


@dataclass(frozen=True)
class AllocationPlan:
    """What :func:`allocate` derives from ``faulty``, ``method``, ``priorities`` and the
    parameters, validated once (see :func:`plan_allocation`). A caller that allocates one demand
    per control tick with fixed settings (the controller plugin) builds it once and calls
    :func:`allocate_one`, which then does no validation and no cache look-ups."""

    used: str  # the method applied (AllocationResult.method)
    fault_idx: tuple[int, ...]  # sorted indices of the faulty fins
    levels: tuple[tuple[int, ...], ...]  # priorities of "constrained" / "two_fault", else ()
    params: AllocationParams
    k_thrust: float  # N, thrust constant K of Eq. 32
    a_max: float  # rad
    f_max: float  # N, max_thrust()
    row_scale: np.ndarray  # (6,) [c psi_f, s psi_f, 1, M_Phi, M_theta, M_psi] (Eq. 6)
    x_map_t: np.ndarray | None  # (6, 8) u -> [H; V] of the linear methods as x = u @ x_map_t
    faulty: tuple[str, ...]  # names of the faulty fins (AllocationResult.faulty)


def plan_allocation(
    faulty=None,
    *,
    method: str = "heaviside",
    priorities=None,
    params: AllocationParams = AllocationParams(),
    fin: FinParams = FinParams(),
    water: WaterParams = WaterParams(),
) -> AllocationPlan:
    """The validated :class:`AllocationPlan` of :func:`allocate`'s arguments other than the
    demand and the previous zero-directions (same meaning, same ConfigErrors, same order)."""
    fault_idx = _parse_faulty(faulty)
    k_thrust, a_max, f_max = _fin_model(fin, water)
    _check_allocation_params(params)
    if not isinstance(method, str) or method not in NOMINAL_METHODS:
        raise ConfigError(f"method = {method!r}; allowed: {', '.join(NOMINAL_METHODS)}")
    if len(fault_idx) == 1:
        used = "column_elimination"
    elif len(fault_idx) == 2:
        used = "two_fault"
    else:
        used = method
    levels = _parse_priorities(priorities, used) if used in DEFAULT_PRIORITIES else ()
    if priorities is not None and used not in DEFAULT_PRIORITIES:
        _parse_priorities(priorities, "constrained")  # still validated
    # The same matrices (same objects, same memory layout) as the batch path multiplies by, so
    # that a single demand and a batch round identically.
    if used == "pseudoinverse":
        x_map_t = _pinv(params).T
    elif used == "column_elimination":
        x_map_t = _reduced_inverse(fault_idx[0], params).T
    elif used == "two_fault":
        x_map_t = _two_fault_map(fault_idx, levels, params).T
    else:  # heaviside, constrained: the piecewise-linear map of _x_heaviside
        x_map_t = None
    row_scale = _row_scale(params)
    return AllocationPlan(used, fault_idx, levels, params, k_thrust, a_max, f_max, row_scale, x_map_t,
                          tuple(FIN_NAMES[i] for i in fault_idx))



_B_SIGNS_T = _readonly(_B_SIGNS.T)  # the (8, 6) view that _wrench multiplies by


def allocate_one(plan: AllocationPlan, tau: np.ndarray, previous_zero_direction: np.ndarray | None = None
                 ) -> AllocationResult:
    """:func:`allocate` of one demand with a prepared plan, unchecked: ``tau`` a finite (6,)
    float array, ``previous_zero_direction`` a finite (4,) float array or None.

    The same computation as the batch path of :func:`allocate` (same result, bit for bit; a
    saturated "constrained" demand is handed to it), written for one demand: the matrix products
    and the functions whose NumPy and libm roundings differ (hypot, arctan2, arcsin) stay NumPy
    calls on arrays of the same shapes; the scalar logic (saturation, zero forces, wrapping) is
    done on Python floats, because NumPy's per-call cost dominates on arrays of 4 to 8 numbers."""
    # Unit scaling (see _allocate_batch): tau = m0 * tau_u with |tau_u| <= 1.
    m0 = max(map(abs, tau.tolist()))
    m0_safe = m0 if m0 > 0.0 else 1.0
    u = (tau / m0_safe) / plan.row_scale
    used = plan.used
    if plan.x_map_t is None:  # heaviside (and constrained below saturation): Eqs. 24-31
        x_u = np.maximum(u, 0.0).dot(_HEAVI_POS) + np.minimum(u, 0.0).dot(_HEAVI_NEG)
    elif used == "column_elimination":  # Eqs. 36-37, Table 2
        x_u = np.zeros(8)
        x_u[_fault_columns(plan.fault_idx[0])] = u.dot(plan.x_map_t)
    else:  # pseudoinverse (Eq. 7), two_fault
        x_u = u.dot(plan.x_map_t)
    fault_idx = plan.fault_idx
    for i in fault_idx:
        x_u[i] = x_u[i + 4] = 0.0
    x_h, x_v = x_u[:4], x_u[4:]
    f_u = np.hypot(x_h, x_v).tolist()
    f_u_max = max(f_u)
    f_max = plan.f_max
    # Common-scale saturation: gain = min(m0, f_max / max f_u), computed without m0 * f_u.
    saturated = f_u_max > f_max / m0_safe
    if saturated:
        if used == "constrained":
            return _allocate_batch(plan, tau, previous_zero_direction)
        gain = f_max / (f_u_max if f_u_max > 0.0 else 1.0)
        scale = max(gain / m0_safe, 5e-324)
    else:
        gain, scale = m0, 1.0
    angle = np.arctan2(x_v, x_h).tolist()
    tol = plan.params.zero_force_tol * f_u_max
    force, direction = [], []
    for i, (f_i, a_i) in enumerate(zip(f_u, angle)):
        f = min(f_i * gain, f_max)
        if f_i <= tol or f <= 0.0 or i in fault_idx:  # zero force: keep the previous direction
            force.append(0.0)
            direction.append(0.0 if previous_zero_direction is None
                             else _wrap_pi_float(float(previous_zero_direction[i])))
        else:
            force.append(f)
            # atan2 is in [-pi, pi]: only -pi needs wrapping to (-pi, pi]
            direction.append(a_i if a_i > -math.pi else _wrap_pi_float(a_i))
    force_a = np.array(force)
    half = np.arcsin(np.sqrt(force_a / (2.0 * plan.k_thrust)))  # Eq. 32 as 2 asin(sqrt(f / 2K))
    a_max = plan.a_max
    hv = np.array([f * math.cos(p) for f, p in zip(force, direction)]  # H = f cos(phi), V = f sin(phi)
                  + [f * math.sin(p) for f, p in zip(force, direction)])
    return AllocationResult(
        force=force_a,
        zero_direction=np.array(direction),
        amplitude=np.array([min(2.0 * a, a_max) for a in half.tolist()]),
        saturated=np.asarray(saturated, dtype=bool),
        scale=np.asarray(scale, dtype=float),
        faulty=plan.faulty,
        method=used,
        achieved=hv.dot(_B_SIGNS_T) * plan.row_scale,  # Eq. 5
    )


def _allocate_batch(plan: AllocationPlan, tau_a: np.ndarray, prev: np.ndarray | None) -> AllocationResult:
    """:func:`allocate` of a demand (6,) or a batch (..., 6), vectorised (validated inputs)."""
    used, fault_idx, levels, params = plan.used, plan.fault_idx, plan.levels, plan.params
    k_thrust, a_max, f_max = plan.k_thrust, plan.a_max, plan.f_max
    batch = tau_a.shape[:-1]
    if prev is None:
        prev = np.zeros(4)
    else:
        try:
            batch = np.broadcast_shapes(batch, prev.shape[:-1])
        except ValueError:
            raise ConfigError(
                f"previous_zero_direction shape {prev.shape} does not broadcast with tau shape {tau_a.shape}"
            ) from None
    tau_b = np.broadcast_to(tau_a, batch + (6,))
    prev_b = _wrap_pi(np.broadcast_to(prev, batch + (4,)))

    # Unit scaling: tau = m0 * tau_u with |tau_u| <= 1, so that no intermediate overflows or
    # underflows for any finite demand (1e-320 ... 1.7e308); everything up to the saturation is
    # positively homogeneous.
    m0 = np.max(np.abs(tau_b), axis=-1)
    m0_safe = np.where(m0 > 0.0, m0, 1.0)
    u = (tau_b / m0_safe[..., None]) / _row_scale(params)

    with np.errstate(over="ignore", under="ignore", divide="ignore", invalid="ignore"):
        if used == "two_fault":
            x_u = u @ _two_fault_map(fault_idx, levels, params).T
        elif used == "constrained":
            x_u = _x_heaviside(u, params, fault_idx)
        else:
            x_u = _LINEAR_METHODS[used](u, params, fault_idx)
        if fault_idx:
            x_u[..., list(fault_idx)] = 0.0
            x_u[..., [i + 4 for i in fault_idx]] = 0.0
        f_u = np.hypot(x_u[..., :4], x_u[..., 4:])
        f_u_max = np.max(f_u, axis=-1)
        # Common-scale saturation: gain = min(m0, f_max / max f_u), computed without m0 * f_u.
        saturated = f_u_max > f_max / m0_safe
        gain = np.where(saturated, f_max / np.where(f_u_max > 0.0, f_u_max, 1.0), m0)
        scale = np.where(saturated, np.maximum(gain / m0_safe, 5e-324), 1.0)

        if used == "constrained" and np.any(saturated):
            flat_idx = np.flatnonzero(saturated)
            x_u = np.array(np.broadcast_to(x_u, batch + (8,)))
            gain = np.array(np.broadcast_to(gain, batch), dtype=float)
            sat_out = np.array(np.broadcast_to(saturated, batch))
            scale = np.array(np.broadcast_to(scale, batch), dtype=float)
            xf, gf, sf, cf = x_u.reshape(-1, 8), gain.reshape(-1), sat_out.reshape(-1), scale.reshape(-1)
            uf, mf = u.reshape(-1, 6), m0.reshape(-1)
            for j in flat_idx:
                x, sat = _constrained_one(uf[j], float(mf[j]), levels, params, f_max)
                xf[j], gf[j], sf[j] = x, 1.0, sat
                # |tau_n achieved| / |tau_n| with tau_n = m0 u, ordered to avoid under/overflow
                ratio = float(np.linalg.norm(_B_SIGNS @ x) / mf[j] / np.linalg.norm(uf[j]))
                cf[j] = min(1.0, max(ratio, 5e-324)) if sat else 1.0
            f_u = np.hypot(x_u[..., :4], x_u[..., 4:])
            f_u_max = np.max(f_u, axis=-1)
            saturated = sat_out

        force = np.minimum(f_u * gain[..., None], f_max)
        tol = params.zero_force_tol * f_u_max[..., None]
        zero = (f_u <= tol) | (force <= 0.0)
        if fault_idx:
            zero[..., list(fault_idx)] = True
        force = np.where(zero, 0.0, force)
        direction = np.where(zero, prev_b, _wrap_pi(np.arctan2(x_u[..., 4:], x_u[..., :4])))
        amplitude = np.minimum(2.0 * np.arcsin(np.sqrt(force / (2.0 * k_thrust))), a_max)
        achieved = _wrench(force, direction, params)

    return AllocationResult(
        force=force,
        zero_direction=direction,
        amplitude=amplitude,
        saturated=np.asarray(saturated, dtype=bool),
        scale=np.asarray(scale, dtype=float),
        faulty=tuple(FIN_NAMES[i] for i in fault_idx),
        method=used,
        achieved=achieved,
    )


__all__ = [
    "WRENCH_NAMES",
    "NOMINAL_METHODS",
    "DEFAULT_PRIORITIES",
    "AllocationResult",
    "allocate",
    "AllocationPlan",
    "plan_allocation",
    "allocate_one",
    "allocation_matrix",
    "normalised_wrench",
    "heaviside_terms",
    "pseudo_inverse",
    "reduced_inverse",
    "wrench_from_fins",
    "thrust_from_amplitude",
    "amplitude_from_thrust",
    "max_thrust",
]
