"""The allocation API: allocate (any batch shape) and allocate_one (one demand, a plan).

Part of :mod:`ucat_twin.control.allocation` (its docstring describes the layouts and kernels)."""

from __future__ import annotations


import numpy as np

from ucat_twin.core.errors import ConfigError
from ucat_twin.core.params import AllocationParams, FinParams, WaterParams
from ucat_twin.control.allocation.checks import _as_float_array
from ucat_twin.control.allocation.constrained import allocate_lp
from ucat_twin.control.allocation.kernels import allocate_batch_kernel, allocate_kernel
from ucat_twin.control.allocation.layout import AO_NEED_LP, AO_SIZE, AllocationResult
from ucat_twin.control.allocation.plans import AllocationPlan, plan_allocation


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
    return AllocationResult.from_out(out, plan.faulty, plan.used)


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
    return AllocationResult.from_out(outs, plan.faulty, plan.used)
