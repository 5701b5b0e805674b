"""Control allocation of U-CAT: body wrench -> fin forces, zero-directions and amplitudes.

The package (like :mod:`ucat_twin.control.laws`), each module one job, all public names
re-exported here:

  ``layout``       names, method codes, the plan and output row layouts, the fault sets,
                   :class:`AllocationResult` (built in one place, ``AllocationResult.from_out``)
  ``checks``       validation of the arguments
  ``matrices``     Eq. 6's B (from the robot description), Eq. 7's pseudo-inverse, Table 2
  ``two_fault``    the prioritised least squares of two faulty fins (beyond the paper)
  ``heaviside``    Eqs. 24-31 as two constant matrices
  ``kernels``      the compiled kernels
  ``thrust``       the thrust model (Eq. 32) and Eq. 5's wrench of fin forces
  ``constrained``  the SciPy LP of a saturated "constrained" demand
  ``plans``        plans and plan rows
  ``api``          :func:`allocate` and :func:`allocate_one`

Compiled kernels (numba, :mod:`ucat_twin.core.jit`) over packed float64 rows; SciPy only for the
linear programmes of the constrained method; no MuJoCo. Paper: Remmas, Chemori, Kruusmaa (2023),
Sec. 2.3 and 3, Eqs. 5-39, Tables 1-2. Conventions of :mod:`ucat_twin.core.params`: body wrench
tau = [X, Y, Z, K, M, N] (N, N m) in the body frame (x forward, y starboard, z down), fin order
FR, RR, RL, FL.

Fin i produces a mean force f_i >= 0 along its zero-direction phi_i. With H_i = f_i cos(phi_i)
and V_i = f_i sin(phi_i) the wrench is linear (Eq. 5): B [H; V] = tau_n (Eq. 6), where
tau_n = tau / [c psi_f, s psi_f, 1, M_Phi, M_theta, M_psi] is the normalised wrench.

Reading of the paper:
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

from ucat_twin.core.errors import ConfigError  # noqa: F401  (what the allocation raises, as before)
from ucat_twin.control.allocation.layout import (  # noqa: F401
    WRENCH_NAMES,
    NOMINAL_METHODS,
    DEFAULT_PRIORITIES,
    METHOD_HEAVISIDE,
    METHOD_PSEUDOINVERSE,
    METHOD_CONSTRAINED,
    METHOD_COLUMN_ELIMINATION,
    METHOD_TWO_FAULT,
    METHOD_NAMES,
    PLAN,
    P_METHOD,
    P_FAULT,
    P_ROW_SCALE,
    P_X_MAP,
    P_K_THRUST,
    P_A_MAX,
    P_F_MAX,
    P_ZERO_TOL,
    P_POLYGON,
    P_N_LEVELS,
    P_LEVEL_LEN,
    P_LEVEL_DOFS,
    PLAN_SIZE,
    ALLOC_OUT,
    AO_FORCE,
    AO_ZERO,
    AO_AMP,
    AO_SAT,
    AO_SCALE,
    AO_ACHIEVED,
    AO_NEED_LP,
    AO_SIZE,
    FAULT_SETS,
    PLAN_SET_SIZE,
    _MASK_SLOT,
    AllocationResult,
)
from ucat_twin.control.allocation.checks import (  # noqa: F401
    _check_allocation_params,
    _check_allocation_params_cached,
    _fin_model,
    _as_float_array,
    _parse_faulty,
    _parse_priorities,
    _readonly,
)
from ucat_twin.control.allocation.matrices import (  # noqa: F401
    _B_SIGNS,
    _PINV,
    _row_scale,
    allocation_matrix,
    normalised_wrench,
    pseudo_inverse,
    _fault_columns,
    _reduced_inverse,
    reduced_inverse,
)
from ucat_twin.control.allocation.two_fault import (  # noqa: F401
    _pinv_abs,
    _prioritised_least_squares,
    _two_fault_map,
)
from ucat_twin.control.allocation.heaviside import (  # noqa: F401
    heaviside_terms,
    _heaviside_literal,
    _EYE6,
    _HEAVI_POS,
    _HEAVI_NEG,
)
from ucat_twin.control.allocation.kernels import (  # noqa: F401
    _eq32,
    unit_demand_kernel,
    heaviside_x_kernel,
    wrench_kernel,
    _fin_norms,
    _finish,
    allocate_kernel,
    allocate_batch_kernel,
    allocate_finish_kernel,
    fault_bits,
    plan_offset,
    _amplitude_loop,
    _thrust_loop,
    _wrench_loop,
)
from ucat_twin.control.allocation.thrust import (  # noqa: F401
    thrust_from_amplitude,
    amplitude_from_thrust,
    max_thrust,
    wrench_from_fins,
)
from ucat_twin.control.allocation.constrained import (  # noqa: F401
    _polygon,
    _polygon_constraints,
    _constrained_one,
    _levels_of_row,
    allocate_lp,
)
from ucat_twin.control.allocation.plans import (  # noqa: F401
    AllocationPlan,
    plan_allocation,
    plan_row,
    plan_set_row,
    result_from_out,
)
from ucat_twin.control.allocation.api import (  # noqa: F401
    allocate,
    _ZERO4,
    allocate_one,
    _allocate_batch,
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

