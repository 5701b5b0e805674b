"""Plans: everything allocate() derives from its arguments other than the demand.

Part of :mod:`ucat_twin.control.allocation` (its docstring describes the layouts and kernels)."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ucat_twin.core.errors import ConfigError
from ucat_twin.core.params import AllocationParams, FIN_NAMES, FinParams, WaterParams
from ucat_twin.core.robot import N_FINS
from ucat_twin.control.allocation.checks import (
    _check_allocation_params, _fin_model, _parse_faulty, _parse_priorities,
)
from ucat_twin.control.allocation.layout import (
    AllocationResult, DEFAULT_PRIORITIES, FAULT_SETS, METHOD_NAMES, NOMINAL_METHODS, PLAN, PLAN_SET_SIZE, PLAN_SIZE, P_FAULT, P_METHOD,
)
from ucat_twin.control.allocation.matrices import _PINV, _fault_columns, _reduced_inverse, _row_scale
from ucat_twin.control.allocation.two_fault import _two_fault_map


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
        fault=[1.0 if i in fault_idx else 0.0 for i in range(N_FINS)],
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
    fault_idx = tuple(i for i in range(N_FINS) if plan[P_FAULT + i] != 0.0)
    return AllocationResult.from_out(out, tuple(FIN_NAMES[i] for i in fault_idx), METHOD_NAMES[int(plan[P_METHOD])])


# --------------------------------------------------------------------------------------------
# allocate
