"""Names, method codes, the packed plan and output rows, the fault sets and
:class:`AllocationResult`.

Part of :mod:`ucat_twin.control.allocation` (its docstring describes the layouts and kernels)."""

from __future__ import annotations

from dataclasses import dataclass
import itertools

import numpy as np

from ucat_twin.core.layout import Layout
from ucat_twin.core.robot import N_FINS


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
    ("fault", N_FINS),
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
    ("force", N_FINS),
    ("zero_direction", N_FINS),
    ("amplitude", N_FINS),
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

FAULT_SETS: tuple[tuple[int, ...], ...] = ((),) + tuple((i,) for i in range(N_FINS)) + tuple(
    itertools.combinations(range(N_FINS), 2))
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

    @classmethod
    def from_out(cls, out: np.ndarray, faulty: tuple[str, ...], method: str) -> "AllocationResult":
        """The result of output rows ``out`` (..., AO_SIZE) of the kernels: force, zero_direction,
        amplitude and achieved are views into ``out``; saturated and scale fresh arrays of the
        batch shape. The one place an AllocationResult is built from the kernels' rows."""
        return cls(
            force=out[..., AO_FORCE:AO_FORCE + N_FINS],
            zero_direction=out[..., AO_ZERO:AO_ZERO + N_FINS],
            amplitude=out[..., AO_AMP:AO_AMP + N_FINS],
            saturated=np.asarray(out[..., AO_SAT] != 0.0, dtype=bool),
            scale=np.array(out[..., AO_SCALE], dtype=float),
            faulty=faulty,
            method=method,
            achieved=out[..., AO_ACHIEVED:AO_ACHIEVED + 6],
        )
