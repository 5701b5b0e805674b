"""Control allocation of U-CAT: body wrench -> fin forces, zero-directions and amplitudes.

Compiled kernels (numba, :mod:`ucat_twin.core.jit`) over packed float64 rows; SciPy only for the
linear programmes of the constrained method; no MuJoCo. Paper: Remmas, Chemori, Kruusmaa (2023),
Sec. 2.3 and 3, Eqs. 5-39, Tables 1-2. Conventions of :mod:`ucat_twin.core.params`: body wrench
tau = [X, Y, Z, K, M, N] (N, N m) in the body frame (x forward, y starboard, z down), fin order
FR, RR, RL, FL.

Fin i produces a mean force f_i >= 0 along its zero-direction phi_i. With H_i = f_i cos(phi_i)
and V_i = f_i sin(phi_i) the wrench is linear (Eq. 5): B [H; V] = tau_n (Eq. 6), where
tau_n = tau / [c psi_f, s psi_f, 1, M_Phi, M_theta, M_psi] is the normalised wrench.

Reading of the paper (docs/paper-map.md):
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

Kernels (the one implementation of Eqs. 5-32 and 35-39; :func:`allocate`, :func:`allocate_one`
and the lockstep engine all go through them)
--------------------------------------------------------------------------------------------
Everything :func:`allocate` derives from its arguments other than the demand is validated once
(:func:`plan_allocation`) and packed into a **plan row** (:func:`plan_row`), ``PLAN_SIZE``
float64, layout :data:`PLAN`, offsets ``P_*``:

  ``P_METHOD``      1   method code: METHOD_HEAVISIDE 0, METHOD_PSEUDOINVERSE 1,
                        METHOD_CONSTRAINED 2, METHOD_COLUMN_ELIMINATION 3, METHOD_TWO_FAULT 4
  ``P_FAULT``       4   1.0 for a faulty fin (FR, RR, RL, FL), else 0.0
  ``P_ROW_SCALE``   6   [c psi_f, s psi_f, 1, M_Phi, M_theta, M_psi] (Eq. 6)
  ``P_X_MAP``      48   (6, 8) row-major map u -> x = [H; V]: x_i = sum_j u_j X[j, i] of the
                        linear methods (Eq. 7's B^dagger^T, Table 2's B_r^-1^T in the healthy
                        fins' columns, the two-fault map^T); zeros for heaviside / constrained
                        (their map, Eqs. 24-31, is the module constant pair _HEAVI_POS/_NEG)
  ``P_K_THRUST``    1   N, thrust constant K of Eq. 32
  ``P_A_MAX``       1   rad, a_max
  ``P_F_MAX``       1   N, max_thrust() = 2 K sin^2(a_max / 2)
  ``P_ZERO_TOL``    1   AllocationParams.zero_force_tol
  ``P_POLYGON``     1   AllocationParams.polygon_sides (constrained LP only)
  ``P_N_LEVELS``    1   number of priority levels (constrained, two_fault; else 0)
  ``P_LEVEL_LEN``   6   DOFs in each level, highest priority first (0 past n_levels)
  ``P_LEVEL_DOFS``  6   the DOF indices (0..5 = X..N) of the levels, concatenated in order

The **output row** of one allocation, ``AO_SIZE`` float64, layout :data:`ALLOC_OUT`:

  ``AO_FORCE``    4   N, fin forces (>= 0, faulty fins 0.0)
  ``AO_ZERO``     4   rad, zero-directions in (-pi, pi]
  ``AO_AMP``      4   rad, amplitudes (Eq. 32) in [0, a_max]
  ``AO_SAT``      1   1.0 saturated, else 0.0
  ``AO_SCALE``    1   the common scale in (0, 1] (constrained: achieved / demanded norm)
  ``AO_ACHIEVED`` 6   the wrench Eq. 5 gives for (force, zero_direction)
  ``AO_NEED_LP``  1   1.0 when a saturated "constrained" demand needs the Python LP
                      (:func:`allocate_lp`); the other slots are then scratch, not results

Kernels (``@njit``; they trust their inputs, validation is :func:`plan_allocation`'s):

- ``allocate_kernel(plan, tau(6,), prev(4,), has_prev, out(AO_SIZE,))``: one demand; ``prev``
  the previous zero-directions (read only when ``has_prev`` is nonzero, else 0 is held).
- ``allocate_batch_kernel(plan, taus(n, 6), prevs(n, 4), outs(n, AO_SIZE))``: the same kernel
  over n demands (previous directions always given).
- ``allocate_finish_kernel(plan, x(8,), gain, prev(4,), has_prev, out)``: forces, directions,
  amplitudes and wrench of a given [H; V] (times ``gain``), as ``allocate_kernel`` finishes.
- ``unit_demand_kernel(plan, tau(6,), u_out(6,)) -> m0``: the unit-scaled normalised demand.
- ``heaviside_x_kernel(u(6,), x_out(8,))``: Eqs. 24-31 as [H; V].
- ``wrench_kernel(force(4,), phi(4,), row_scale(6,), out(6,))``: Eq. 5.
- ``plan_offset(fault_mask_bits) -> int``: offset of a fault set's plan inside a
  :func:`plan_set_row` (bit i set = fin i faulty, FR = bit 0 .. FL = bit 3; -1 if more than
  two bits); ``fault_bits(mask(4,)) -> int`` the bits of a 0/1 mask.

A **plan set row** (:func:`plan_set_row`, ``PLAN_SET_SIZE`` = 11 * PLAN_SIZE) holds the plans of
every fault set the controller can meet, in :data:`FAULT_SETS` order (none, FR, RR, RL, FL, then
the pairs in itertools.combinations order), so that a compiled controller switches plans by
slicing ``row[plan_offset(bits):plan_offset(bits) + PLAN_SIZE]``.

Floating-point order: the kernels sum in the order of the NumPy code they replaced
(``u @ W`` products summed in ascending j; Eq. 5's rows as ((p0 + p4) + (p2 + p6)) +
((p1 + p5) + (p3 + p7)), OpenBLAS's order for that product on this machine): forces and scales
are those of the former NumPy implementation bit for bit; zero-directions, amplitudes and the
achieved wrench differ from it by an ulp at most (libm's atan2 / asin, which numba calls, vs
NumPy's own SIMD versions).
"""

from __future__ import annotations

import functools
import itertools
import math
from dataclasses import dataclass

import numpy as np

from ucat_twin.core.errors import ConfigError
from ucat_twin.core.jit import njit
from ucat_twin.core.kinematics import wrap_pi_float
from ucat_twin.core.layout import Layout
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

METHOD_HEAVISIDE = 0
METHOD_PSEUDOINVERSE = 1
METHOD_CONSTRAINED = 2
METHOD_COLUMN_ELIMINATION = 3
METHOD_TWO_FAULT = 4
METHOD_NAMES: tuple[str, ...] = ("heaviside", "pseudoinverse", "constrained", "column_elimination", "two_fault")
"""Method names by code (``plan[P_METHOD]``); AllocationResult.method."""

PLAN = Layout(
    ("method", 1),
    ("fault", 4),
    ("row_scale", 6),
    ("x_map", 48),
    ("k_thrust", 1),
    ("a_max", 1),
    ("f_max", 1),
    ("zero_force_tol", 1),
    ("polygon_sides", 1),
    ("n_levels", 1),
    ("level_len", 6),
    ("level_dofs", 6),
)
"""Layout of a plan row (module docstring)."""
P_METHOD = PLAN.offset("method")
P_FAULT = PLAN.offset("fault")
P_ROW_SCALE = PLAN.offset("row_scale")
P_X_MAP = PLAN.offset("x_map")
P_K_THRUST = PLAN.offset("k_thrust")
P_A_MAX = PLAN.offset("a_max")
P_F_MAX = PLAN.offset("f_max")
P_ZERO_TOL = PLAN.offset("zero_force_tol")
P_POLYGON = PLAN.offset("polygon_sides")
P_N_LEVELS = PLAN.offset("n_levels")
P_LEVEL_LEN = PLAN.offset("level_len")
P_LEVEL_DOFS = PLAN.offset("level_dofs")
PLAN_SIZE = PLAN.size

ALLOC_OUT = Layout(
    ("force", 4),
    ("zero_direction", 4),
    ("amplitude", 4),
    ("saturated", 1),
    ("scale", 1),
    ("achieved", 6),
    ("need_lp", 1),
)
"""Layout of an allocation's output row (module docstring)."""
AO_FORCE = ALLOC_OUT.offset("force")
AO_ZERO = ALLOC_OUT.offset("zero_direction")
AO_AMP = ALLOC_OUT.offset("amplitude")
AO_SAT = ALLOC_OUT.offset("saturated")
AO_SCALE = ALLOC_OUT.offset("scale")
AO_ACHIEVED = ALLOC_OUT.offset("achieved")
AO_NEED_LP = ALLOC_OUT.offset("need_lp")
AO_SIZE = ALLOC_OUT.size
# The kernels keep x = [H; V] in the zero-direction and amplitude slots (8 consecutive floats)
# until they are overwritten fin by fin, and the unit demand u in the achieved slots.
assert AO_AMP == AO_ZERO + 4

FAULT_SETS: tuple[tuple[int, ...], ...] = ((),) + tuple((i,) for i in range(4)) + tuple(
    itertools.combinations(range(4), 2))
"""The 11 fault sets of a plan set row, in order: none, each fin, each pair."""
PLAN_SET_SIZE = len(FAULT_SETS) * PLAN_SIZE

_MASK_SLOT = np.full(16, -1, dtype=np.int64)
for _k, _set in enumerate(FAULT_SETS):
    _MASK_SLOT[sum(1 << i for i in _set)] = _k
_MASK_SLOT.setflags(write=False)
del _k, _set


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


# --------------------------------------------------------------------------------------------
# Kernels


@njit
def _eq32(f, k_thrust, a_max):
    """Eq. 32, A = arccos(1 - f / K) evaluated as 2 asin(sqrt(f / 2K)) (no loss near f = 0),
    capped at a_max; f in [0, f_max]."""
    return min(2.0 * math.asin(math.sqrt(f / (2.0 * k_thrust))), a_max)


@njit
def unit_demand_kernel(plan, tau, u_out):
    """Unit scaling of the demand: tau = m0 * tau_u with |tau_u| <= 1, u = tau_u / row_scale
    (the normalised demand of Eq. 6, unit-scaled), so that nothing overflows or underflows for
    any finite demand (1e-320 ... 1.7e308); everything up to the saturation is positively
    homogeneous. Writes u (6,) into ``u_out``, returns m0 = max |tau_j| (0 for a zero demand)."""
    m0 = 0.0
    for j in range(6):
        a = abs(tau[j])
        if a > m0:
            m0 = a
    m0_safe = m0 if m0 > 0.0 else 1.0
    for j in range(6):
        u_out[j] = (tau[j] / m0_safe) / plan[P_ROW_SCALE + j]
    return m0


@njit
def heaviside_x_kernel(u, x_out):
    """Eqs. 24-31 (self-consistent factor 2): x = [H; V] (8,) of the normalised demand u (6,),
    H_i = h_i / 2, V_i = v_i / 4, as max(u, 0) W+ + min(u, 0) W- (H(0) = 0 never matters)."""
    for i in range(8):
        acc_p = 0.0
        acc_n = 0.0
        for j in range(6):
            uj = u[j]
            acc_p += (uj if uj >= 0.0 else 0.0) * _HEAVI_POS[j, i]
            acc_n += (uj if uj <= 0.0 else 0.0) * _HEAVI_NEG[j, i]
        x_out[i] = acc_p + acc_n


@njit
def wrench_kernel(force, phi, row_scale, out):
    """Eq. 5: the body wrench [X, Y, Z, K, M, N] (6,) of fin forces f_i along zero-directions
    phi_i, via H_i = f_i cos(phi_i), V_i = f_i sin(phi_i) and tau = row_scale * (B [H; V])."""
    h0 = force[0] * math.cos(phi[0])
    h1 = force[1] * math.cos(phi[1])
    h2 = force[2] * math.cos(phi[2])
    h3 = force[3] * math.cos(phi[3])
    v0 = force[0] * math.sin(phi[0])
    v1 = force[1] * math.sin(phi[1])
    v2 = force[2] * math.sin(phi[2])
    v3 = force[3] * math.sin(phi[3])
    for r in range(6):
        b = _B_SIGNS[r]
        acc = ((h0 * b[0] + v0 * b[4]) + (h2 * b[2] + v2 * b[6])) + ((h1 * b[1] + v1 * b[5]) + (h3 * b[3] + v3 * b[7]))
        out[r] = acc * row_scale[r]


@njit
def _fin_norms(out):
    """f_u,i = hypot(H_i, V_i) of x held in out[AO_ZERO:AO_ZERO + 8] into the force slots;
    returns the largest."""
    f_u_max = 0.0
    for i in range(4):
        f = math.hypot(out[AO_ZERO + i], out[AO_ZERO + 4 + i])
        out[AO_FORCE + i] = f
        if i == 0 or f > f_u_max:
            f_u_max = f
    return f_u_max


@njit
def _finish(plan, gain, f_u_max, prev, has_prev, out):
    """Forces f_i = min(gain f_u,i, f_max) (zero forces below the tolerance, and faulty fins,
    hold the previous direction), zero-directions atan2(V_i, H_i) in (-pi, pi], amplitudes
    (Eq. 32) and the achieved wrench (Eq. 5); x and f_u as left by _fin_norms."""
    f_max = plan[P_F_MAX]
    tol = plan[P_ZERO_TOL] * f_u_max
    k_thrust = plan[P_K_THRUST]
    a_max = plan[P_A_MAX]
    for i in range(4):
        f_i = out[AO_FORCE + i]
        h = out[AO_ZERO + i]
        v = out[AO_AMP + i]
        f = min(f_i * gain, f_max)
        if f_i <= tol or f <= 0.0 or plan[P_FAULT + i] != 0.0:  # zero force: keep the previous direction
            out[AO_FORCE + i] = 0.0
            out[AO_ZERO + i] = wrap_pi_float(prev[i]) if has_prev != 0 else 0.0
        else:
            out[AO_FORCE + i] = f
            a = math.atan2(v, h)  # Eqs. 16-19, 24-27, 39 read as atan2; in [-pi, pi]
            out[AO_ZERO + i] = a if a > -math.pi else wrap_pi_float(a)
        out[AO_AMP + i] = _eq32(out[AO_FORCE + i], k_thrust, a_max)
    wrench_kernel(out[AO_FORCE:AO_FORCE + 4], out[AO_ZERO:AO_ZERO + 4], plan[P_ROW_SCALE:P_ROW_SCALE + 6],
                  out[AO_ACHIEVED:AO_ACHIEVED + 6])


@njit
def allocate_kernel(plan, tau, prev, has_prev, out):
    """The allocation of one demand ``tau`` (6,) with the plan row ``plan`` into ``out``
    (AO_SIZE,): unit scaling, [H; V] of the plan's method (heaviside / constrained: Eqs. 24-31;
    pseudoinverse: Eq. 7; column elimination: Eqs. 36-37 with Table 2; two_fault: the
    prioritised map), faulty fins zeroed, f_u = |(H, V)| per fin, common-scale saturation
    (gain = min(m0, f_max / max f_u), computed without m0 f_u), forces, directions (Eqs. 38-39
    as atan2), amplitudes (Eq. 32), achieved wrench (Eq. 5). ``prev`` (4,): previous
    zero-directions, used when ``has_prev`` != 0 (else 0 is held). A saturated "constrained"
    demand sets out[AO_NEED_LP] = 1.0 and returns (see allocate_lp)."""
    out[AO_NEED_LP] = 0.0
    u = out[AO_ACHIEVED:AO_ACHIEVED + 6]
    x = out[AO_ZERO:AO_ZERO + 8]
    m0 = unit_demand_kernel(plan, tau, u)
    m0_safe = m0 if m0 > 0.0 else 1.0
    method = plan[P_METHOD]
    if method == METHOD_HEAVISIDE or method == METHOD_CONSTRAINED:
        heaviside_x_kernel(u, x)
    else:  # pseudoinverse (Eq. 7), column elimination (Eqs. 36-37, Table 2), two_fault
        for i in range(8):
            acc = 0.0
            for j in range(6):
                acc += u[j] * plan[P_X_MAP + 8 * j + i]
            x[i] = acc
    for i in range(4):
        if plan[P_FAULT + i] != 0.0:
            x[i] = 0.0
            x[i + 4] = 0.0
    f_u_max = _fin_norms(out)
    f_max = plan[P_F_MAX]
    saturated = f_u_max > f_max / m0_safe
    if saturated:
        if method == METHOD_CONSTRAINED:
            out[AO_NEED_LP] = 1.0
            out[AO_SAT] = 1.0
            return
        gain = f_max / (f_u_max if f_u_max > 0.0 else 1.0)
        scale = max(gain / m0_safe, 5e-324)
        out[AO_SAT] = 1.0
    else:
        gain = m0
        scale = 1.0
        out[AO_SAT] = 0.0
    out[AO_SCALE] = scale
    _finish(plan, gain, f_u_max, prev, has_prev, out)


@njit
def allocate_batch_kernel(plan, taus, prevs, outs):
    """:func:`allocate_kernel` over n demands: taus (n, 6), prevs (n, 4), outs (n, AO_SIZE)."""
    for n in range(taus.shape[0]):
        allocate_kernel(plan, taus[n], prevs[n], 1.0, outs[n])


@njit
def allocate_finish_kernel(plan, x, gain, prev, has_prev, out):
    """Forces, directions, amplitudes and wrench of the given x = [H; V] (8,) times ``gain``,
    exactly as allocate_kernel finishes (used after the constrained LP, with gain 1). Leaves
    out[AO_SAT], out[AO_SCALE], out[AO_NEED_LP] as they are."""
    for i in range(8):
        out[AO_ZERO + i] = x[i]
    f_u_max = _fin_norms(out)
    _finish(plan, gain, f_u_max, prev, has_prev, out)


@njit
def fault_bits(mask):
    """The 4-bit fault mask of a (4,) 0/1 mask (nonzero = faulty): bit i for fin i (FR = bit 0)."""
    bits = 0
    for i in range(4):
        if mask[i] != 0.0:
            bits |= 1 << i
    return bits


@njit
def plan_offset(fault_mask_bits):
    """Offset of the plan of the fault set ``fault_mask_bits`` (bit i set = fin i faulty,
    FR = bit 0 .. FL = bit 3) inside a plan set row; -1 for a set the allocation cannot handle
    (three or four fins, or bits outside 0..15)."""
    b = int(fault_mask_bits)
    if b < 0 or b > 15:
        return -1
    k = _MASK_SLOT[b]
    if k < 0:
        return -1
    return k * PLAN_SIZE


@njit
def _amplitude_loop(f, k_thrust, a_max, f_max, out):
    for n in range(f.shape[0]):
        fn = min(max(f[n], 0.0), f_max)
        out[n] = _eq32(fn, k_thrust, a_max)


@njit
def _thrust_loop(a, k_thrust, out):
    for n in range(a.shape[0]):
        out[n] = 2.0 * k_thrust * math.sin(0.5 * a[n]) ** 2


@njit
def _wrench_loop(force, phi, row_scale, out):
    for n in range(force.shape[0]):
        wrench_kernel(force[n], phi[n], row_scale, out[n])


# --------------------------------------------------------------------------------------------
# Thrust model (drag model and Eq. 32)


def thrust_from_amplitude(A, fin: FinParams = FinParams(), water: WaterParams = WaterParams()) -> np.ndarray:
    """Mean thrust (N) of a fin flapping with amplitude A (rad): the drag model that Eq. 32
    inverts, f = 2 C_d rho S_f (r_c omega)^2 (1 - cos A), evaluated as K 2 sin^2(A / 2) (same
    value, no cancellation for small A). Even in A; meaningful for 0 <= A <= pi. Not clipped:
    this is the model, the allocation never commands more than a_max."""
    k, _, _ = _fin_model(fin, water)
    a = _as_float_array(A, "A")
    flat = np.ascontiguousarray(a).reshape(-1)
    out = np.empty_like(flat)
    _thrust_loop(flat, k, out)
    return out.reshape(a.shape)


def amplitude_from_thrust(f, fin: FinParams = FinParams(), water: WaterParams = WaterParams()) -> np.ndarray:
    """Eq. 32: A = arccos(1 - f / (2 C_d rho S_f (r_c omega)^2)), in [0, a_max].

    Evaluated as A = 2 arcsin(sqrt(f / (2 K))), the same function without arccos's loss of
    precision near f = 0 (round trip exact to ~1e-16 rad). f is clipped to [0, max_thrust()]
    first, so the amplitude never leaves [0, a_max]. The allocation kernels' Eq. 32."""
    k, a_max, f_max = _fin_model(fin, water)
    ff = _as_float_array(f, "f")
    flat = np.ascontiguousarray(ff).reshape(-1)
    out = np.empty_like(flat)
    _amplitude_loop(flat, k, a_max, f_max, out)
    return out.reshape(ff.shape)


def max_thrust(fin: FinParams = FinParams(), water: WaterParams = WaterParams()) -> float:
    """N, the thrust of one fin at A = a_max (about 9.23 N with Table 1 and a_max = 1.2 rad)."""
    return _fin_model(fin, water)[2]


# --------------------------------------------------------------------------------------------
# Eq. 5


def wrench_from_fins(force, zero_direction, params: AllocationParams = AllocationParams()) -> np.ndarray:
    """Eq. 5, (..., 6): the body wrench [X, Y, Z, K, M, N] of fin forces f_i (N) along
    zero-directions phi_i (rad), via H = f cos(phi), V = f sin(phi) and Eq. 6 (wrench_kernel)."""
    f = _as_float_array(force, "force", 4)
    phi = _as_float_array(zero_direction, "zero_direction", 4)
    try:
        shape = np.broadcast_shapes(f.shape[:-1], phi.shape[:-1])
    except ValueError:
        raise ConfigError(f"force shape {f.shape} does not broadcast with zero_direction shape {phi.shape}") from None
    fb = np.ascontiguousarray(np.broadcast_to(f, shape + (4,))).reshape(-1, 4)
    pb = np.ascontiguousarray(np.broadcast_to(phi, shape + (4,))).reshape(-1, 4)
    out = np.empty((fb.shape[0], 6))
    _wrench_loop(fb, pb, _row_scale(params), out)
    return out.reshape(shape + (6,))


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
    for i in range(4):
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


# --------------------------------------------------------------------------------------------
# Plan: everything allocate() derives from its arguments other than the demand


@dataclass(frozen=True)
class AllocationPlan:
    """What :func:`allocate` derives from ``faulty``, ``method``, ``priorities`` and the
    parameters, validated once (see :func:`plan_allocation`). A caller that allocates one demand
    per control tick with fixed settings (the controller) builds it once and calls
    :func:`allocate_one`, which then does no validation and no cache look-ups; ``row`` is the
    packed plan row the kernels read (:data:`PLAN`; do not mutate it, :func:`plan_row` gives a
    copy)."""

    used: str  # the method applied (AllocationResult.method)
    fault_idx: tuple[int, ...]  # sorted indices of the faulty fins
    levels: tuple[tuple[int, ...], ...]  # priorities of "constrained" / "two_fault", else ()
    params: AllocationParams
    k_thrust: float  # N, thrust constant K of Eq. 32
    a_max: float  # rad
    f_max: float  # N, max_thrust()
    row_scale: np.ndarray  # (6,) [c psi_f, s psi_f, 1, M_Phi, M_theta, M_psi] (Eq. 6)
    row: np.ndarray  # (PLAN_SIZE,) the plan row of the kernels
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
    row_scale = _row_scale(params)
    # x_map[j, i]: x_i = sum_j u_j x_map[j, i] (the linear methods; heaviside's is constant)
    x_map = np.zeros((6, 8))
    if used == "pseudoinverse":  # Eq. 7
        x_map[:] = _PINV.T
    elif used == "column_elimination":  # Eqs. 36-37, Table 2
        x_map[:, _fault_columns(fault_idx[0])] = _reduced_inverse(fault_idx[0]).T
    elif used == "two_fault":
        x_map[:] = _two_fault_map(fault_idx, levels).T
    row = PLAN.pack(
        method=METHOD_NAMES.index(used),
        fault=[1.0 if i in fault_idx else 0.0 for i in range(4)],
        row_scale=row_scale,
        x_map=x_map,
        k_thrust=k_thrust,
        a_max=a_max,
        f_max=f_max,
        zero_force_tol=params.zero_force_tol,
        polygon_sides=params.polygon_sides,
        n_levels=len(levels),
        level_len=[len(lv) for lv in levels] or [0],
        level_dofs=[j for lv in levels for j in lv] or [0],
    )
    return AllocationPlan(used, fault_idx, levels, params, k_thrust, a_max, f_max, row_scale, row,
                          tuple(FIN_NAMES[i] for i in fault_idx))


def plan_row(plan: AllocationPlan) -> np.ndarray:
    """The plan row (PLAN_SIZE,) of ``plan`` (a copy): what the kernels read (module docstring)."""
    if not isinstance(plan, AllocationPlan):
        raise ConfigError(f"plan must be an AllocationPlan, got {type(plan).__name__}")
    return plan.row.copy()


def plan_set_row(
    method: str = "heaviside",
    priorities=None,
    params: AllocationParams = AllocationParams(),
    fin: FinParams = FinParams(),
    water: WaterParams = WaterParams(),
) -> np.ndarray:
    """(PLAN_SET_SIZE,): the plan rows of every fault set of :data:`FAULT_SETS` (none, each fin,
    each pair: 11 plans), concatenated; the plan of fault bits b starts at plan_offset(b). Each
    is :func:`plan_allocation` (``method`` for no fault, column elimination for one, two_fault
    for two; ``priorities`` as there), validated here (ConfigError)."""
    row = np.empty(PLAN_SET_SIZE)
    for k, fault_set in enumerate(FAULT_SETS):
        plan = plan_allocation([FIN_NAMES[i] for i in fault_set] or None, method=method, priorities=priorities,
                               params=params, fin=fin, water=water)
        row[k * PLAN_SIZE:(k + 1) * PLAN_SIZE] = plan.row
    return row


def result_from_out(plan: np.ndarray, out: np.ndarray) -> AllocationResult:
    """The AllocationResult of one output row ``out`` (AO_SIZE,) of the plan row ``plan``
    (views into ``out``; method and faulty fins from the plan)."""
    fault_idx = tuple(i for i in range(4) if plan[P_FAULT + i] != 0.0)
    return AllocationResult(
        force=out[AO_FORCE:AO_FORCE + 4],
        zero_direction=out[AO_ZERO:AO_ZERO + 4],
        amplitude=out[AO_AMP:AO_AMP + 4],
        saturated=np.asarray(out[AO_SAT] != 0.0),
        scale=np.asarray(float(out[AO_SCALE])),
        faulty=tuple(FIN_NAMES[i] for i in fault_idx),
        method=METHOD_NAMES[int(plan[P_METHOD])],
        achieved=out[AO_ACHIEVED:AO_ACHIEVED + 6],
    )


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
    common-scale saturation described in the module docstring; a batch is one compiled loop
    (:func:`allocate_batch_kernel`).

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


_ZERO4 = np.zeros(4)


def allocate_one(plan: AllocationPlan, tau: np.ndarray, previous_zero_direction: np.ndarray | None = None
                 ) -> AllocationResult:
    """:func:`allocate` of one demand with a prepared plan, unchecked: ``tau`` a finite (6,)
    float array, ``previous_zero_direction`` a finite (4,) float array or None.

    :func:`allocate_kernel` on the plan's row (a saturated "constrained" demand then goes
    through :func:`allocate_lp`), wrapped as an AllocationResult (arrays are views into one
    fresh output row)."""
    out = np.empty(AO_SIZE)
    if previous_zero_direction is None:
        prev, has_prev = _ZERO4, 0.0
    else:
        prev, has_prev = previous_zero_direction, 1.0
    allocate_kernel(plan.row, tau, prev, has_prev, out)
    if out[AO_NEED_LP] != 0.0:
        allocate_lp(plan.row, tau, prev, has_prev, out)
    return AllocationResult(
        force=out[AO_FORCE:AO_FORCE + 4],
        zero_direction=out[AO_ZERO:AO_ZERO + 4],
        amplitude=out[AO_AMP:AO_AMP + 4],
        saturated=np.asarray(out[AO_SAT] != 0.0),
        scale=np.asarray(float(out[AO_SCALE])),
        faulty=plan.faulty,
        method=plan.used,
        achieved=out[AO_ACHIEVED:AO_ACHIEVED + 6],
    )


def _allocate_batch(plan: AllocationPlan, tau_a: np.ndarray, prev: np.ndarray | None) -> AllocationResult:
    """:func:`allocate` of a batch (..., 6) of validated demands: :func:`allocate_batch_kernel`
    over the flattened batch, then :func:`allocate_lp` for the demands it flags."""
    batch = tau_a.shape[:-1]
    if prev is None:
        prev = _ZERO4
    else:
        try:
            batch = np.broadcast_shapes(batch, prev.shape[:-1])
        except ValueError:
            raise ConfigError(
                f"previous_zero_direction shape {prev.shape} does not broadcast with tau shape {tau_a.shape}"
            ) from None
    taus = np.ascontiguousarray(np.broadcast_to(tau_a, batch + (6,)), dtype=float).reshape(-1, 6)
    prevs = np.ascontiguousarray(np.broadcast_to(prev, batch + (4,)), dtype=float).reshape(-1, 4)
    outs = np.empty((taus.shape[0], AO_SIZE))
    # (compiled kernels never warn; run as Python, NUMBA_DISABLE_JIT=1, NumPy scalars would warn
    # where the kernels rely on IEEE overflow to inf, e.g. f_max / 5e-324)
    with np.errstate(over="ignore", under="ignore", divide="ignore", invalid="ignore"):
        allocate_batch_kernel(plan.row, taus, prevs, outs)
        for j in np.flatnonzero(outs[:, AO_NEED_LP]):
            allocate_lp(plan.row, taus[j], prevs[j], 1.0, outs[j])
    outs = outs.reshape(batch + (AO_SIZE,))
    return AllocationResult(
        force=outs[..., AO_FORCE:AO_FORCE + 4],
        zero_direction=outs[..., AO_ZERO:AO_ZERO + 4],
        amplitude=outs[..., AO_AMP:AO_AMP + 4],
        saturated=np.asarray(outs[..., AO_SAT] != 0.0, dtype=bool),
        scale=np.array(outs[..., AO_SCALE], dtype=float),
        faulty=plan.faulty,
        method=plan.used,
        achieved=outs[..., AO_ACHIEVED:AO_ACHIEVED + 6],
    )


__all__ = [
    "WRENCH_NAMES",
    "NOMINAL_METHODS",
    "DEFAULT_PRIORITIES",
    "METHOD_NAMES",
    "METHOD_HEAVISIDE",
    "METHOD_PSEUDOINVERSE",
    "METHOD_CONSTRAINED",
    "METHOD_COLUMN_ELIMINATION",
    "METHOD_TWO_FAULT",
    "PLAN",
    "PLAN_SIZE",
    "ALLOC_OUT",
    "AO_SIZE",
    "FAULT_SETS",
    "PLAN_SET_SIZE",
    "AllocationResult",
    "allocate",
    "AllocationPlan",
    "plan_allocation",
    "plan_row",
    "plan_set_row",
    "plan_offset",
    "fault_bits",
    "allocate_one",
    "allocate_kernel",
    "allocate_batch_kernel",
    "allocate_finish_kernel",
    "allocate_lp",
    "unit_demand_kernel",
    "heaviside_x_kernel",
    "wrench_kernel",
    "result_from_out",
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
