"""The control-law interface and the helpers every law shares (no MuJoCo, no MjData).

A control law maps (time, measurement, reference) to a body-frame wrench demand
tau = [X, Y, Z, K, M, N] (N, N m), Fossen body frame (x forward, y starboard, z down).
It keeps its own state (an integral, say), which :meth:`ControlLaw.reset` clears.

Degrees of freedom: ``dofs`` selects the controlled ones by name, earth-frame names
("x", "y", "z", "phi", "theta", "psi") or body-frame names ("u", "v", "w", "p", "q", "r"), which
select the same six slots of tau (surge, sway, heave, roll, pitch, yaw). The default is the paper's
("x", "z", "psi") = surge, heave and yaw (Sec. 4.1); the demands of the others are 0. Every law is
written for all six.

Compiled kernels: each built-in law is a pair of ``@njit`` kernels over one packed
parameter row ``p`` (float64, ``LAW_P_SIZE``) and one state row ``s`` (``LAW_S_SIZE``); the class
packs ``params`` at construction and its :meth:`~ControlLaw.compute` packs the measurement
(``ucat_twin.core.types.MEAS``) and the reference (``REF`` below) into rows and calls its kernel.
:mod:`ucat_twin.control.laws.kernels` has the dispatchers ``law_step_kernel(p, s, t, meas, ref,
tau_out) -> int`` and ``law_reset_kernel(p, s) -> int`` on the law code ``p[0]``.

Parameter rows (all ``LAW_P_SIZE`` long, zero-padded; a common header)::

    offset  slots  header     LP_CODE 0: law code (LAW_OPEN_LOOP 0, LAW_PID 1, LAW_SMC 2,
                                         LAW_PYTHON -1: a Python-only law, no kernel)
                              LP_MASK 1..6: 1.0 for the controlled DOFs, 0.0 elsewhere
                              LP_DT 7: control period dt (s)
    PID_P   8 kp(6)  14 kd(6)  20 ki(6)                         (PIDGains, per DOF)
    SMC_P   8 k(6)   14 alpha(6)  20 a(6)  26 jinv_dot(1)       (SMCGains; 0 analytic, 1 numerical)
            27 nominal(NOMINAL_P_SIZE = 52): the NominalModel's row (ucat_twin.control.nominal_model)
    OPEN_P  8 tau(6)                                             (N, N m)

State rows (``LAW_S_SIZE`` long)::

    PID_S   0 integral(6)  6 last_error(6)  12 j_inv(36, scratch: J^-1 of the last tick)
    SMC_S   0 s(6)  6 j_inv(36: J^-1 of the last tick, the numerical mode's previous one)
            42 jinv_dot(36: d/dt J^-1 of the last tick)  78 have_prev(1: numerical mode)
            79 accel(6: the bracket of Eq. 44)  85 n(6: n(eta, nu) of the nominal model)
            (all but s, and j_inv/have_prev in the numerical mode, are per-tick scratch)
    OPEN_S  (unused)

Reference row ``REF`` (must equal control.guidance's REF layout): eta_p 0, eta_d 6, eta_d_dot 12,
eta_d_ddot 18, size 24 (R_ETA_P, R_ETA_D, R_ETA_D_DOT, R_ETA_D_DDOT, R_SIZE).
"""

from __future__ import annotations

import math
from abc import ABC, abstractmethod
from typing import ClassVar

import numpy as np

from ucat_twin.core.errors import ConfigError
from ucat_twin.core.jit import njit
from ucat_twin.core.kinematics import jacobian_inverse_kernel, wrap_angle_float
from ucat_twin.core.layout import Layout, adopt_rows
from ucat_twin.core.types import Measurement, measurement_row
from ucat_twin.core.params import DOF_NAMES, FIN_NAMES, NU_NAMES
from ucat_twin.control.nominal_model import NOMINAL_P_SIZE

DEFAULT_DOFS: tuple[str, ...] = ("x", "z", "psi")
"""The paper's controlled degrees of freedom: surge, heave, yaw (Sec. 4.1)."""

# --- packed rows (see the module docstring) ----------------------------------------------------
# The reference row: must equal control.guidance's REF layout (tests/test_reference_layout.py checks it).
R_ETA_P, R_ETA_D, R_ETA_D_DOT, R_ETA_D_DDOT, R_SIZE = 0, 6, 12, 18, 24

LAW_OPEN_LOOP, LAW_PID, LAW_SMC = 0, 1, 2
"""Law codes in p[LP_CODE] of the built-in laws."""
LAW_PYTHON = -1
"""Law code of a Python-only law (``compiled = False``): the kernels leave it alone (status 1)."""

_HEADER = (("code", 1), ("mask", 6), ("dt", 1))
PID_P = Layout(*_HEADER, ("kp", 6), ("kd", 6), ("ki", 6))
SMC_P = Layout(*_HEADER, ("k", 6), ("alpha", 6), ("a", 6), ("jinv_dot", 1), ("nominal", NOMINAL_P_SIZE))
OPEN_P = Layout(*_HEADER, ("tau", 6))
PID_S = Layout(("integral", 6), ("last_error", 6), ("j_inv", 36))
SMC_S = Layout(("s", 6), ("j_inv", 36), ("jinv_dot", 36), ("have_prev", 1), ("accel", 6), ("n", 6))
OPEN_S = Layout(("unused", 1))
LAW_P_SIZE = max(PID_P.size, SMC_P.size, OPEN_P.size)
"""One parameter-row size for every built-in law (the largest, SMC's 79), so laws stack."""
LAW_S_SIZE = max(PID_S.size, SMC_S.size, OPEN_S.size)
"""One state-row size for every built-in law (the largest, SMC's 91)."""

LP_CODE = PID_P.offset("code")
LP_MASK = PID_P.offset("mask")
LP_DT = PID_P.offset("dt")
PID_KP, PID_KD, PID_KI = (PID_P.offset(n) for n in ("kp", "kd", "ki"))
SMC_K, SMC_ALPHA, SMC_A = (SMC_P.offset(n) for n in ("k", "alpha", "a"))
SMC_JINV_DOT = SMC_P.offset("jinv_dot")
SMC_NOMINAL = SMC_P.offset("nominal")
OPEN_TAU = OPEN_P.offset("tau")
PS_INTEGRAL, PS_LAST_ERROR, PS_J_INV = (PID_S.offset(n) for n in ("integral", "last_error", "j_inv"))
SS_S, SS_J_INV, SS_JINV_DOT, SS_HAVE_PREV, SS_ACCEL, SS_N = (
    SMC_S.offset(n) for n in ("s", "j_inv", "jinv_dot", "have_prev", "accel", "n"))
for _lay in (SMC_P, OPEN_P):  # the header is shared
    assert all(_lay.offset(n) == PID_P.offset(n) for n, _ in _HEADER)


def reference_row(ref, out: np.ndarray | None = None) -> np.ndarray:
    """The packed REF row (R_SIZE,) of a guidance Reference (eta_p, eta_d, eta_d_dot, eta_d_ddot)."""
    row = np.empty(R_SIZE) if out is None else out
    row[R_ETA_P:R_ETA_P + 6] = ref.eta_p
    row[R_ETA_D:R_ETA_D + 6] = ref.eta_d
    row[R_ETA_D_DOT:R_ETA_D_DOT + 6] = ref.eta_d_dot
    row[R_ETA_D_DDOT:R_ETA_D_DDOT + 6] = ref.eta_d_ddot
    return row


# --- kernels shared by the laws ----------------------------------------------------------------
wrap_angle_kernel = wrap_angle_float
"""One angle wrapped to [-pi, pi) (ucat_twin.core.kinematics.wrap_angle_float, compiled)."""


@njit
def pose_error_kernel(eta_d, eta, out):
    """Eq. 40, eta_tilde = eta_d - eta into ``out`` (6,), the three angle errors wrapped to [-pi, pi)."""
    for i in range(3):
        out[i] = eta_d[i] - eta[i]
    for i in range(3, 6):
        out[i] = wrap_angle_kernel(eta_d[i] - eta[i])


@njit
def pose_error_at_kernel(eta_d, od, eta, oe, out, oo):
    """:func:`pose_error_kernel` of eta_d[od:od+6] and eta[oe:oe+6] into out[oo:oo+6]."""
    for i in range(3):
        out[oo + i] = eta_d[od + i] - eta[oe + i]
    for i in range(3, 6):
        out[oo + i] = wrap_angle_kernel(eta_d[od + i] - eta[oe + i])


@njit
def matvec6_kernel(a, oa, x, ox, out, oo):
    """out[oo:oo+6] = A x with A = a[oa:oa+36] row-major (6, 6) and x = x[ox:ox+6], each row
    summed left to right over all six columns."""
    for i in range(6):
        r = oa + 6 * i
        acc = a[r] * x[ox]
        for j in range(1, 6):
            acc += a[r + j] * x[ox + j]
        out[oo + i] = acc


def parse_dofs(dofs) -> np.ndarray:
    """(6,) bool mask of the controlled DOFs named in ``dofs`` (see the module docstring)."""
    if isinstance(dofs, str):
        dofs = (dofs,)
    try:
        names = tuple(dofs)
    except TypeError:
        raise ConfigError(f"dofs must be a sequence of names, got {dofs!r}") from None
    mask = np.zeros(6, dtype=bool)
    for name in names:
        if name in DOF_NAMES:
            mask[DOF_NAMES.index(name)] = True
        elif name in NU_NAMES:
            mask[NU_NAMES.index(name)] = True
        else:
            raise ConfigError(
                f"unknown degree of freedom {name!r} in dofs; allowed: {', '.join(DOF_NAMES + NU_NAMES)}"
            )
    return mask


def gain_vector(name: str, value, *, positive_where=None) -> np.ndarray:
    """A (6,) gain vector: finite and >= 0; > 0 where ``positive_where`` (6,) bool is True."""
    try:
        v = np.asarray(value, dtype=float).reshape(-1)
    except (TypeError, ValueError):
        raise ConfigError(f"{name} must be 6 numbers, got {value!r}") from None
    if v.shape != (6,) or not np.all(np.isfinite(v)) or np.any(v < 0):
        raise ConfigError(f"{name} must be 6 finite numbers >= 0 (one per DOF x, y, z, phi, theta, psi), got {value!r}")
    if positive_where is not None and np.any(v[positive_where] <= 0):
        bad = [DOF_NAMES[i] for i in np.flatnonzero(positive_where & (v <= 0))]
        raise ConfigError(f"{name} must be > 0 for the controlled DOFs; it is {value!r}, zero for {', '.join(bad)}")
    return v


def check_dt(dt) -> float:
    try:
        v = float(dt)
    except (TypeError, ValueError):
        raise ConfigError(f"dt must be a control period in s, got {dt!r}") from None
    if not (math.isfinite(v) and v > 0):
        raise ConfigError(f"dt must be a finite control period > 0 s, got {dt!r}")
    return v


def pose_error(eta_d, eta) -> np.ndarray:
    """Eq. 40, eta_tilde = eta_d - eta (6,) (or (n, 6) for stacked poses), earth frame; the three
    angle errors wrapped to [-pi, pi), so an unwrapped reference and a wrapped measurement never
    differ by 2 pi. Through :func:`pose_error_kernel`, row by row.

    Args:
        eta_d: the desired pose(s) [x, y, z, phi, theta, psi] (m, rad), (6,) or (n, 6).
        eta: the measured pose(s), same shape (or broadcastable).

    Returns:
        eta_d - eta as a float array of the broadcast shape, angles wrapped to [-pi, pi).

    Example::

        >>> import numpy as np, ucat_twin
        >>> e = ucat_twin.pose_error([1.0, 0, 0.5, 0, 0, 3.0], [0.0, 0, 0.25, 0, 0, -3.0])
        >>> e[:3].tolist(), round(float(e[5]), 4)
        ([1.0, 0.0, 0.25], -0.2832)
    """
    a, b = np.broadcast_arrays(np.asarray(eta_d, dtype=float), np.asarray(eta, dtype=float))
    if a.shape[-1:] != (6,):
        raise ConfigError(f"pose_error needs poses of 6 numbers (x, y, z, phi, theta, psi), got shape {a.shape}")
    a2 = np.ascontiguousarray(a.reshape(-1, 6))
    b2 = np.ascontiguousarray(b.reshape(-1, 6))
    out = np.empty_like(a2)
    for i in range(a2.shape[0]):
        pose_error_kernel(a2[i], b2[i], out[i])
    return out.reshape(a.shape)


LAW_OUTPUTS: tuple[str, ...] = ("wrench", "fins")
"""What a Python law's compute may return (ControlLaw.output)."""


class LawOutputError(ConfigError):
    """A Python law returned something that is not a command: names the law, the time and the value.

    Example::

        >>> import ucat_twin
        >>> from ucat_twin.control.laws.base import wrench_of
        >>> wrench_of("mine", 1.0, [0.0, float("nan"), 0, 0, 0, 0])
        Traceback (most recent call last):
        ucat_twin.control.laws.base.LawOutputError: controller 'mine' at t = 1 s returned [0.0, nan, 0, 0, 0, 0]; a wrench must be 6 finite numbers [X, Y, Z, K, M, N] (N, N m) (not finite)
    """


def _shown_value(value) -> str:
    text = " ".join(repr(value).split())
    return text if len(text) <= 200 else text[:197] + "..."


def _numbers(law: str, t: float, value, shape: tuple[int, ...], what: str) -> np.ndarray:
    """``value`` as a float array of ``shape`` with finite entries, else a LawOutputError naming it
    (the message is only built for a bad value: this runs every tick)."""

    def bad(why: str = "") -> LawOutputError:
        return LawOutputError(f"controller {law!r} at t = {t:.6g} s returned {_shown_value(value)}; {what}{why}")

    if isinstance(value, (str, bytes)):
        raise bad()
    try:
        arr = np.asarray(value)
    except (TypeError, ValueError):
        raise bad() from None
    if arr.dtype.kind not in "iuf":
        raise bad()
    arr = arr.astype(float)
    if arr.shape != shape:
        raise bad(f" (got shape {arr.shape})")
    if not np.isfinite(arr).all():
        raise bad(" (not finite)")
    return arr


def wrench_of(law: str, t: float, value) -> np.ndarray:
    """A Python law's wrench return checked: (6,) finite floats [X, Y, Z, K, M, N] (N, N m), else
    a one-line LawOutputError naming the law ``law``, the time ``t`` (s) and the value."""
    return _numbers(law, t, value, (6,), "a wrench must be 6 finite numbers [X, Y, Z, K, M, N] (N, N m)")


def fin_command_of(law: str, t: float, value, a_max: float) -> tuple[np.ndarray, np.ndarray]:
    """A Python law's fin-command return checked: a FinCommand, or a pair (amplitude (4,),
    zero_direction (4,)) in fin order FR, RR, RL, FL (rad); amplitudes in [0, a_max], every value
    finite (a zero-direction may be any finite angle: the command filters take the short way, or
    the hinge follows it as given). Returns (amplitude, zero_direction) as float arrays, else a
    one-line LawOutputError naming the law, the time, the fin and the value."""
    what = ("fin commands must be a FinCommand or a pair (amplitude (4,), zero_direction (4,)) of finite "
            f"numbers in rad, fins FR, RR, RL, FL, amplitudes in [0, {a_max:g}]")
    if hasattr(value, "amplitude") and hasattr(value, "zero_direction"):
        value = (value.amplitude, value.zero_direction)
    if isinstance(value, (tuple, list)) and len(value) == 2:
        amp = _numbers(law, t, value[0], (4,), what)
        zero = _numbers(law, t, value[1], (4,), what)
    else:
        both = _numbers(law, t, value, (2, 4), what)
        amp, zero = both[0], both[1]
    for i, a in enumerate(amp.tolist()):
        if not 0.0 <= a <= a_max:
            raise LawOutputError(f"controller {law!r} at t = {t:.6g} s returned the amplitude {a!r} rad for fin "
                                 f"{FIN_NAMES[i]}; allowed: [0, {a_max:g}] rad (controller.a_max)")
    return amp, zero


class ControlLaw(ABC):
    """Base class of the registered control laws.

    ``name``: the registry name. ``mask``: (6,) bool of the controlled DOFs. ``dt``: the control
    period (s) the law assumes between two :meth:`compute` calls.

    ``compiled``: True for the built-in laws, whose arithmetic is a kernel over ``params`` /
    ``state`` (the engine steps them with :func:`ucat_twin.control.laws.kernels.law_step_kernel`
    over its batch axis). A user law that only overrides :meth:`compute` in Python keeps
    ``compiled = False`` (its ``params`` carry the code LAW_PYTHON): the engine then calls its
    ``compute`` in Python for that simulation (the slow path). Such a law may return fin
    commands instead of a wrench (``output = "fins"``, see ``output`` and ``fin_filters``); its
    return is checked each tick (:func:`wrench_of`, :func:`fin_command_of`).

    ``params`` (LAW_P_SIZE,) and ``state`` (LAW_S_SIZE,): the packed rows (module docstring);
    ``params`` is never mutated after construction. :meth:`adopt` moves both into views of the
    engine's stacked arrays.

    Args:
        dofs: the controlled DOFs by name (default the paper's x, z, psi).
        dt: s, the control period (the scenario's, passed by the controller).

    Example::

        >>> import numpy as np, ucat_twin
        >>> class Heave(ucat_twin.ControlLaw):
        ...     def compute(self, t, meas, ref):
        ...         return self._masked(np.full(6, 4.0 * (ref.eta_d[2] - meas.eta[2])))
        >>> law = Heave(dofs=("z",))
        >>> law.dofs, law.output, law.compiled
        (('z',), 'wrench', False)
    """

    name: ClassVar[str] = "base"
    compiled: ClassVar[bool] = False
    law_code: ClassVar[int] = LAW_PYTHON
    output: ClassVar[str] = "wrench"
    """What :meth:`compute` returns (a Python law only; LAW_OUTPUTS): "wrench", a body wrench
    tau (6,) that then goes through the (fault-tolerant) allocation and the command filters; or
    "fins", fin commands (amplitudes and zero-directions of FR, RR, RL, FL) that bypass the
    allocation (:func:`fin_command_of`)."""
    fin_filters: ClassVar[bool] = True
    """For ``output = "fins"``: True (default) sends the commands through the command filters of
    Eqs. 33-34, as the allocation's are; False makes them the fins' Eq. 4 parameters as given."""
    faulty: tuple[str, ...] = ()
    """A Python law only: the fins the controller treats as failed at this tick (FR, RR, RL, FL
    order; known mode: the faults it was told, after the detection delay; detector mode: what its
    detector found), set before each :meth:`compute`. The allocation drops their columns for a
    wrench; a law returning fin commands decides itself what a failed fin is asked."""

    def __init__(self, *, dofs=DEFAULT_DOFS, dt: float = 0.01):
        mask = parse_dofs(dofs)
        self.dofs = tuple(DOF_NAMES[i] for i in np.flatnonzero(mask))
        dt = check_dt(dt)
        self.params = np.zeros(LAW_P_SIZE)
        self.params[LP_CODE] = float(self.law_code)
        self.params[LP_MASK:LP_MASK + 6] = mask
        self.params[LP_DT] = dt
        self.state = np.zeros(LAW_S_SIZE)

    @property
    def mask(self) -> np.ndarray:
        """(6,) bool of the controlled DOFs (from ``params``)."""
        return self.params[LP_MASK:LP_MASK + 6] != 0.0

    @property
    def dt(self) -> float:
        return float(self.params[LP_DT])

    def adopt(self, params_view: np.ndarray, state_view: np.ndarray) -> None:
        """Copy ``params`` and ``state`` into the given (LAW_P_SIZE,) / (LAW_S_SIZE,) float64
        views and use the views as this law's rows from now on."""
        adopt_rows(self, params_view, state_view, LAW_P_SIZE, LAW_S_SIZE)

    def reset(self) -> None:
        """Clear the law's internal state (integrals, memories)."""

    @abstractmethod
    def compute(self, t: float, meas: Measurement, ref) -> np.ndarray:
        """Body-frame wrench demand tau (6,) [X, Y, Z, K, M, N] (N, N m) at time ``t`` (s) from
        the measurement and the guidance :class:`~ucat_twin.control.guidance.Reference`."""

    def _masked(self, tau: np.ndarray) -> np.ndarray:
        """tau with the demands of the uncontrolled DOFs set to 0."""
        return np.where(self.mask, tau, 0.0)

    @staticmethod
    def _rows(meas, ref) -> tuple[np.ndarray, np.ndarray]:
        """The packed MEAS and REF rows of a measurement and a reference."""
        return measurement_row(meas), reference_row(ref)


__all__ = ["ControlLaw", "LAW_OUTPUTS", "LawOutputError", "wrench_of", "fin_command_of", "DEFAULT_DOFS", "parse_dofs", "gain_vector", "check_dt", "pose_error",
           "reference_row", "pose_error_kernel", "pose_error_at_kernel", "wrap_angle_kernel",
           "jacobian_inverse_kernel", "matvec6_kernel", "LAW_P_SIZE", "LAW_S_SIZE", "LAW_OPEN_LOOP",
           "LAW_PID", "LAW_SMC", "LAW_PYTHON", "R_ETA_P", "R_ETA_D", "R_ETA_D_DOT", "R_ETA_D_DDOT", "R_SIZE",
           "LP_CODE", "LP_MASK", "LP_DT", "PID_P", "SMC_P", "OPEN_P", "PID_S", "SMC_S", "OPEN_S"]
