"""The fault-tolerant controller of the paper's Fig. 4: guidance -> control law -> allocation ->
command filters, one call per control period (0.01 s, the paper's Euler step), measurements in,
fin commands out.

It is plain Python, not a MuJoCo engine plugin and never touches MuJoCo: the project's own loop
(:mod:`ucat_twin.sim.loop`) calls :meth:`step` at the control rate; it is not installed as
MuJoCo's ``mjcb_control`` (global to the process, and refused by MuJoCo's batch rollout). The
same object drives headless runs, renders and the viewer.

Per tick (:meth:`FaultTolerantController.step`):
  1. ``ref = guidance.step(t, meas.eta)``                        (Eqs. 45-49)
  2. ``tau = law.compute(t, meas, ref)``                         (Eq. 42 / Eq. 44 / open loop)
  3. ``allocation = allocate(tau, faulty, ...)``                  (Eqs. 5-39, Table 2, Eq. 32)
  4. ``A_f, phi_f = filters.step(A_cmd, phi_cmd)``                (Eqs. 33-34)
  5. return ``FinCommand(A_f, phi_f)``; the twin's hinge i then follows Eq. 4,
     target_i(t) = A_f,i sin(omega t) + phi_f,i with the simulated time t.

Faults arrive as one validated :class:`~ucat_twin.core.types.FaultSpec` through
:meth:`notify_fault`, which may refuse one (:class:`FaultRefused`): a third dead or stuck fin,
since the allocation handles at most two. The loop asks the controller first and changes the
twin only when it accepted, so the two always agree on the faults (``faults``).

Fault modes (``fault_mode``):
  ``"known"`` (default, as the paper assumes): :meth:`notify_fault` tells the controller; the
      allocation switches to the fault-tolerant one for that fin (column elimination, Table 2)
      ``detection_delay`` seconds later. Kinds ``"dead"`` and ``"stuck"`` switch; ``"partial"``
      keeps the nominal allocation, because the paper's allocation only knows a fin as working or
      lost, and a fin that still gives some thrust is better used than dropped (the closed loop
      absorbs the missing thrust).
  ``"detector"``: :meth:`notify_fault` is ignored; a :class:`~ucat_twin.control.fault_detector.FaultDetector`
      watches each fin's residual (measured angle - the Eq. 4 target of the command the twin was
      following) and switches the allocation itself.
  ``info.detected`` maps fin -> the time its allocation switched (known mode) or the detector fired.
Fault state survives :meth:`reset` (it is the robot's condition); :meth:`heal` clears it.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from ucat_twin.control.allocation import (AO_AMP, AO_FORCE, AO_NEED_LP, AO_SAT, AO_SCALE, AO_SIZE, AO_ZERO, PLAN_SET_SIZE, PLAN_SIZE, AllocationResult,
                                          allocate, allocate_kernel, allocate_lp, plan_offset, plan_set_row,
                                          result_from_out)
from ucat_twin.control.allocation.layout import P_A_MAX, P_K_THRUST
from ucat_twin.control.laws import make_controller
from ucat_twin.control.laws.base import LAW_P_SIZE, LAW_S_SIZE, ControlLaw, fin_command_of, wrench_of
from ucat_twin.control.laws.kernels import law_step_kernel
from ucat_twin.core.errors import ConfigError
from ucat_twin.control.fault_detector import DET_P_SIZE, DET_S_SIZE, FaultDetector, detector_update_kernel
from ucat_twin.control.filters import FILTER_P_SIZE, FILTER_S_SIZE, CommandFilter, filter_step_kernel
from ucat_twin.control.guidance import GUIDANCE_P_SIZE, GUIDANCE_S_SIZE, R_SIZE, Guidance, Reference, guidance_step_kernel
from ucat_twin.core.constants import FAULT_KINDS, SWITCHING_KINDS
from ucat_twin.core.jit import njit
from ucat_twin.core.kinematics import wrap_angle_float, wrap_pi_float
from ucat_twin.core.layout import Layout
from ucat_twin.core.types import M_FIN, FaultSpec, FinCommand, Measurement, measurement_from_row, measurement_row
from ucat_twin.core.params import FIN_NAMES, AllocationParams, FilterParams, FinParams, WaterParams, fin_index
from ucat_twin.core.robot import N_FINS

FAULT_MODES: tuple[str, ...] = ("known", "detector")
"""How the controller learns of a fault (module docstring)."""
MAX_ALLOCATION_FAULTS = 2
"""The allocation handles at most two failed fins (one: Table 2; two: prioritised, beyond the paper)."""


class FaultRefused(ConfigError):
    """A fault the controller cannot take on (e.g. a third dead or stuck fin); nothing changed."""


@dataclass
class ControllerInfo:
    """Everything the loop logs about one control tick (fin arrays (4,) in FR, RR, RL, FL order).

    t: s; ref: the guidance Reference; tau: (6,) body wrench demand (N, N m); allocation: the
    AllocationResult; amplitude_cmd / zero_direction_cmd: the allocation's command (rad, the
    zero-direction wrapped); amplitude_f / zero_direction_f: the filtered command sent to the
    fins (rad, zero-direction continuous); faulty: fins the allocation treated as failed;
    detected: fin -> time (s) the allocation switched for it; residual: (4,) rad, measured hinge
    angle - Eq. 4 target of the previous command (wrapped).
    """

    t: float
    ref: Reference
    tau: np.ndarray
    allocation: AllocationResult
    amplitude_cmd: np.ndarray
    zero_direction_cmd: np.ndarray
    amplitude_f: np.ndarray
    zero_direction_f: np.ndarray
    faulty: tuple[str, ...]
    detected: dict[str, float] = field(default_factory=dict)
    residual: np.ndarray = field(default_factory=lambda: np.zeros(4))


def _check_time(name: str, value, *, positive: bool) -> float:
    try:
        v = float(value)
    except (TypeError, ValueError):
        raise ConfigError(f"{name} must be a time in s, got {value!r}") from None
    if not math.isfinite(v) or (v <= 0.0 if positive else v < 0.0):
        raise ConfigError(f"{name} must be a finite time {'> 0' if positive else '>= 0'} s, got {value!r}")
    return v


# --- packed rows of the controller kernel (ucat_twin.core.layout) -------------------------------
CTRL_P = Layout(("omega", 1), ("mode", 1), ("law_compiled", 1), ("guidance", GUIDANCE_P_SIZE), ("law", LAW_P_SIZE),
                ("filter", FILTER_P_SIZE), ("detector", DET_P_SIZE), ("plans", PLAN_SET_SIZE), ("cmd_mode", 1))
"""Controller parameters: omega (rad/s, Eq. 4), fault mode (0 known, 1 detector), whether the law
is compiled (1) or a Python ControlLaw (0), then the rows of guidance, law, command filters,
detector and the allocation plans of every fault set (control.allocation.plan_set_row), and the
command mode (CMD_LAW, CMD_WRENCH, CMD_FINS: where the command comes from, see EXTERNAL_INPUT)."""
CP_OMEGA, CP_MODE, CP_LAW_COMPILED = CTRL_P.offset("omega"), CTRL_P.offset("mode"), CTRL_P.offset("law_compiled")
CP_G, CP_LAW, CP_F, CP_DET, CP_PLANS = (CTRL_P.offset(n) for n in ("guidance", "law", "filter", "detector", "plans"))
CP_CMD_MODE = CTRL_P.offset("cmd_mode")
CP_SIZE = CTRL_P.size

CTRL_S = Layout(("last_amp", 4), ("last_zero", 4), ("prev_zero", 4), ("faulty", 4), ("pending", 4), ("detected", 4),
                ("fired", 4), ("guidance", GUIDANCE_S_SIZE), ("law", LAW_S_SIZE), ("filter", FILTER_S_SIZE),
                ("detector", DET_S_SIZE), ("external", 8))
"""Controller state: the last command sent (A_f, phi_f: rad), the last allocation's
zero-directions (rad), the fins the allocation treats as failed (1/0), the time each pending
switch is due (s, inf: none), the time each fin's allocation switched (s, nan: none), the
detector's scratch, then the rows of guidance, law, filters, detector, and the external command
buffer (EXTERNAL_INPUT)."""
CS_LAST_AMP, CS_LAST_ZERO, CS_PREV_ZERO, CS_FAULTY, CS_PENDING, CS_DETECTED, CS_FIRED = (
    CTRL_S.offset(n) for n in ("last_amp", "last_zero", "prev_zero", "faulty", "pending", "detected", "fired"))
CS_G, CS_LAW, CS_F, CS_DET = (CTRL_S.offset(n) for n in ("guidance", "law", "filter", "detector"))
CS_EXT = CTRL_S.offset("external")
CS_SIZE = CTRL_S.size

INFO = Layout(("t", 1), ("ref", R_SIZE), ("tau", 6), ("alloc", AO_SIZE), ("amp_cmd", 4), ("zero_cmd", 4),
              ("amp_f", 4), ("zero_f", 4), ("residual", 4))
"""One tick's controller outputs (what ControllerInfo shows and the log records): t (s), the
guidance Reference row, tau (N, N m), the allocation's output row, the allocation's command and
the filtered command (rad), the hinge residuals (rad)."""
I_T, I_REF, I_TAU, I_ALLOC = INFO.offset("t"), INFO.offset("ref"), INFO.offset("tau"), INFO.offset("alloc")
I_AMP_CMD, I_ZERO_CMD, I_AMP_F, I_ZERO_F, I_RESIDUAL = (
    INFO.offset(n) for n in ("amp_cmd", "zero_cmd", "amp_f", "zero_f", "residual"))
I_SIZE = INFO.size

ST_OK, ST_LAW, ST_LP, ST_BAD_TAU, ST_TOO_MANY = 0, 1, 2, 3, 4
"""Status codes of the controller kernels: done; a Python law must compute tau; a saturated
"constrained" allocation needs its LP (SciPy); the law's demand is not finite; a switch would
exceed MAX_ALLOCATION_FAULTS."""
_EPS_T = 1e-9  # s, tolerance on due times (tick times are products of floats)
_P_G_END, _P_LAW_END, _P_F_END, _P_DET_END = (CP_G + GUIDANCE_P_SIZE, CP_LAW + LAW_P_SIZE, CP_F + FILTER_P_SIZE,
                                            CP_DET + DET_P_SIZE)
_S_G_END, _S_LAW_END, _S_F_END, _S_DET_END = (CS_G + GUIDANCE_S_SIZE, CS_LAW + LAW_S_SIZE, CS_F + FILTER_S_SIZE,
                                            CS_DET + DET_S_SIZE)
_PLAN_SIZE = PLAN_SIZE

CMD_MODES: tuple[str, ...] = ("law", "wrench", "fins")
"""Where a tick's command comes from (CP_CMD_MODE, EXTERNAL_INPUT)."""
CMD_LAW, CMD_WRENCH, CMD_FINS = 0, 1, 2
EXTERNAL_INPUT = """The compiled external-action input: the command mode (params' cmd_mode) and an 8-slot
buffer (state's external, CS_EXT), written from NumPy for a whole engine at once
(:meth:`ucat_twin.sim.engine.Engine.set_command_mode`, :meth:`~ucat_twin.sim.engine.Engine.command`).

- ``law`` (0, default): the control law computes tau (Eq. 42 / Eq. 44 / open loop); the buffer
  is not read.
- ``wrench`` (1): tau = buffer[0:6] (N, N m, body frame, X Y Z K M N) instead of the law's
  output; it goes through the allocation of the current fault set (the fault-tolerant one of
  Table 2 once a fault is known) and the command filters (Eqs. 33-34) as the law's would.
- ``fins`` (2): the allocation is bypassed: amplitudes A_i = clip(buffer[i], 0, a_max) (rad) and
  zero-directions phi_i = buffer[4 + i] (rad, wrapped to (-pi, pi] as the allocation's are),
  then the command filters; the allocation's force slots hold the thrust model of the clipped
  amplitude (2 k sin^2(A / 2)), its saturation flag says whether an amplitude was clipped.

Guidance (the reference), the residuals and the detector run in every mode."""


@njit
def _n_faulty(cs):
    n = 0
    for i in range(N_FINS):
        if cs[CS_FAULTY + i] != 0.0:
            n += 1
    return n


@njit
def _switch(cs, i, t):
    """The allocation treats fin i as failed from time t on (no change if it already does)."""
    if cs[CS_FAULTY + i] != 0.0:
        return ST_OK
    if _n_faulty(cs) >= MAX_ALLOCATION_FAULTS:
        return ST_TOO_MANY
    cs[CS_FAULTY + i] = 1.0
    cs[CS_DETECTED + i] = t
    return ST_OK


@njit
def controller_begin_kernel(cp, cs, t, meas, info):
    """Stage 1 of a tick: hinge residuals, due allocation switches (known mode: in order of due
    time, then fin), the detector (detector mode), guidance (Eqs. 45-49) and, for a compiled
    law, tau (Eq. 42 / Eq. 44 / open loop). Returns a status code (ST_*)."""
    info[I_T] = t
    s_wt = math.sin(cp[CP_OMEGA] * t)
    for i in range(N_FINS):  # residual = wrap(measured angle - Eq. 4 target of the last command)
        info[I_RESIDUAL + i] = wrap_angle_float(meas[M_FIN + i] - (cs[CS_LAST_AMP + i] * s_wt + cs[CS_LAST_ZERO + i]))
    while True:
        best, t_best = -1, math.inf
        for i in range(N_FINS):
            tp = cs[CS_PENDING + i]
            if tp <= t + _EPS_T and tp < t_best:
                best, t_best = i, tp
        if best < 0:
            break
        cs[CS_PENDING + best] = math.inf
        st = _switch(cs, best, t_best)
        if st != ST_OK:
            return st
    if cp[CP_MODE] == 1.0:
        detector_update_kernel(cp[CP_DET:_P_DET_END], cs[CS_DET:_S_DET_END], t, info[I_RESIDUAL:I_RESIDUAL + 4],
                               cs[CS_LAST_AMP:CS_LAST_AMP + 4], cs[CS_FIRED:CS_FIRED + 4])
        for i in range(N_FINS):
            if cs[CS_FIRED + i] != 0.0 and _n_faulty(cs) < MAX_ALLOCATION_FAULTS:
                _switch(cs, i, t)
    ref = info[I_REF:I_REF + R_SIZE]
    guidance_step_kernel(cp[CP_G:_P_G_END], cs[CS_G:_S_G_END], t, meas[0:6], ref)
    if cp[CP_CMD_MODE] != CMD_LAW:
        return ST_OK  # the command comes from the external buffer (controller_command_kernel)
    if cp[CP_LAW_COMPILED] == 0.0:
        return ST_LAW
    law_step_kernel(cp[CP_LAW:_P_LAW_END], cs[CS_LAW:_S_LAW_END], t, meas, ref, info[I_TAU:I_TAU + 6])
    return ST_OK


@njit
def controller_allocate_kernel(cp, cs, info):
    """Stage 2: the allocation (Eqs. 5-32; with failed fins Eqs. 35-39, Table 2) of info's tau
    with the plan of the current fault set. Returns ST_OK, ST_BAD_TAU or ST_LP."""
    mask = 0
    for j in range(6):
        if not math.isfinite(info[I_TAU + j]):
            return ST_BAD_TAU
    for i in range(N_FINS):
        if cs[CS_FAULTY + i] != 0.0:
            mask += 1 << i
    off = CP_PLANS + plan_offset(mask)
    out = info[I_ALLOC:I_ALLOC + AO_SIZE]
    allocate_kernel(cp[off:off + _PLAN_SIZE], info[I_TAU:I_TAU + 6], cs[CS_PREV_ZERO:CS_PREV_ZERO + 4], True, out)
    if out[AO_NEED_LP] != 0.0:
        return ST_LP
    return ST_OK


@njit
def controller_finish_kernel(cp, cs, info):
    """Stage 3: the command filters (Eqs. 33-34) of the allocation's command; the filtered
    command (info's amp_f, zero_f) is what the fins follow (Eq. 4) until the next tick."""
    for i in range(N_FINS):
        z = info[I_ALLOC + AO_ZERO + i]
        cs[CS_PREV_ZERO + i] = z
        info[I_AMP_CMD + i] = info[I_ALLOC + AO_AMP + i]
        info[I_ZERO_CMD + i] = z
    filter_step_kernel(cp[CP_F:_P_F_END], cs[CS_F:_S_F_END], info[I_AMP_CMD:I_AMP_CMD + 4],
                       info[I_ZERO_CMD:I_ZERO_CMD + 4], info[I_AMP_F:I_AMP_F + 4], info[I_ZERO_F:I_ZERO_F + 4])
    for i in range(N_FINS):
        # Eq. 33 keeps A_f in [0, A_max] exactly; at the dead-beat limit gamma_A dt = 1 (a 0.1 s
        # period) rounding can leave -1 ulp around 0: clip it.
        if info[I_AMP_F + i] < 0.0:
            info[I_AMP_F + i] = 0.0
        cs[CS_LAST_AMP + i] = info[I_AMP_F + i]
        cs[CS_LAST_ZERO + i] = info[I_ZERO_F + i]


@njit
def controller_fins_kernel(cp, cs, info):
    """Stage 2 in the ``fins`` command mode (EXTERNAL_INPUT): the buffer's amplitudes (clipped to
    [0, a_max]) and zero-directions (wrapped) in the allocation's output slots, no allocation."""
    off = CP_PLANS + plan_offset(0)  # the nominal plan: a_max and the thrust constant
    plan = cp[off:off + _PLAN_SIZE]
    a_max, k_thrust = plan[P_A_MAX], plan[P_K_THRUST]
    out = info[I_ALLOC:I_ALLOC + AO_SIZE]
    out[:] = 0.0
    sat = 0.0
    for i in range(N_FINS):
        a = cs[CS_EXT + i]
        if a > a_max:
            a, sat = a_max, 1.0
        elif a < 0.0:
            a = 0.0
        out[AO_AMP + i] = a
        out[AO_ZERO + i] = wrap_pi_float(cs[CS_EXT + 4 + i])
        out[AO_FORCE + i] = 2.0 * k_thrust * math.sin(0.5 * a) ** 2
    out[AO_SAT] = sat
    out[AO_SCALE] = 1.0
    for j in range(6):
        info[I_TAU + j] = 0.0


@njit
def controller_command_kernel(cp, cs, info):
    """Stages 2-3 after controller_begin_kernel: the command of the tick's mode (EXTERNAL_INPUT):
    the law's tau (already in info) or the buffer's wrench through the allocation, or the buffer's
    fin commands; then the command filters. Returns ST_OK, ST_BAD_TAU or ST_LP."""
    mode = cp[CP_CMD_MODE]
    if mode == CMD_FINS:
        controller_fins_kernel(cp, cs, info)
    else:
        if mode == CMD_WRENCH:
            for j in range(6):
                info[I_TAU + j] = cs[CS_EXT + j]
        st = controller_allocate_kernel(cp, cs, info)
        if st != ST_OK:
            return st
    controller_finish_kernel(cp, cs, info)
    return ST_OK


@njit
def controller_step_kernel(cp, cs, t, meas, info):
    """One control period of the controller (the three stages); returns a status code (ST_*):
    ST_OK when the command is in info, else the stage that needs Python."""
    st = controller_begin_kernel(cp, cs, t, meas, info)
    if st != ST_OK:
        return st
    return controller_command_kernel(cp, cs, info)


class FaultTolerantController:
    """Guidance + control law + (fault-tolerant) allocation + command filters.

    ``controller``: a registered name ("pid", "smc", "open_loop") or a ControlLaw instance;
    ``controller_options``: keyword options for :func:`~ucat_twin.control.laws.make_controller`
    (``dt`` defaults to ``control_period``). ``guidance``: default ``Guidance(dt=control_period)``.
    ``allocation_method``: the nominal allocation of :func:`~ucat_twin.control.allocation.allocate`.
    ``filter_params``: gains of the command filters (Eqs. 33-34); their step ``dt`` defaults to
    ``control_period`` (default None: FilterParams() at the control period).
    ``fault_mode``: "known" or "detector" (module docstring); ``detection_delay`` (s, known mode);
    ``detector_options``: keyword options of :class:`~ucat_twin.control.fault_detector.FaultDetector`.

    The per-tick arithmetic is :func:`controller_step_kernel` over the rows ``params``
    (CTRL_P), ``state`` (CTRL_S) and ``info_row`` (INFO); the lockstep engine stacks N
    controllers' rows (:meth:`adopt`) and runs the same kernel over them.
    """

    def __init__(self, controller: str | ControlLaw = "smc", *, controller_options: dict | None = None,
                 guidance: Guidance | None = None, allocation_method: str = "heaviside",
                 fin: FinParams = FinParams(), alloc_params: AllocationParams = AllocationParams(),
                 filter_params: FilterParams | None = None, water: WaterParams = WaterParams(),
                 control_period: float = 0.01, fault_mode: str = "known", detection_delay: float = 0.0,
                 detector_options: dict | None = None):
        self.control_period = _check_time("control_period", control_period, positive=True)
        self.detection_delay = _check_time("detection_delay", detection_delay, positive=False)
        if fault_mode not in FAULT_MODES:
            raise ConfigError(f"fault_mode must be one of {', '.join(FAULT_MODES)}; got {fault_mode!r}")
        self.fault_mode = fault_mode

        if isinstance(controller, ControlLaw):
            if controller_options:
                raise ConfigError("controller_options apply to a controller given by name, not to an instance")
            self.controller = controller
        else:
            options = dict(controller_options or {})
            options.setdefault("dt", self.control_period)
            self.controller = make_controller(controller, **options)
        if not math.isclose(self.controller.dt, self.control_period, rel_tol=1e-9, abs_tol=1e-12):
            raise ConfigError(
                f"controller dt = {self.controller.dt!r} s differs from control_period = {self.control_period!r} s"
            )

        self.guidance = guidance if guidance is not None else Guidance(dt=self.control_period)
        if not isinstance(self.guidance, Guidance):
            raise ConfigError(f"guidance must be a Guidance, got {type(self.guidance).__name__}")
        if not math.isclose(self.guidance.dt, self.control_period, rel_tol=1e-9, abs_tol=1e-12):
            raise ConfigError(
                f"guidance dt = {self.guidance.dt!r} s differs from control_period = {self.control_period!r} s"
            )
        if filter_params is None:
            filter_params = FilterParams(dt=self.control_period)
        if not math.isclose(filter_params.dt, self.control_period, rel_tol=1e-9, abs_tol=1e-12):
            raise ConfigError(
                f"FilterParams.dt = {filter_params.dt!r} s differs from control_period = {self.control_period!r} s"
            )

        self.allocation_method = allocation_method
        self.fin = fin
        self.alloc_params = alloc_params
        self.filter_params = filter_params
        self.water = water
        # fail early on a bad method name (the allocation names what is allowed)
        allocate(np.zeros(6), None, method=allocation_method, params=alloc_params, fin=fin, water=water)

        self.filters = CommandFilter(filter_params, n=4)
        self.detector = FaultDetector(dt=self.control_period, fin=fin, max_faults=MAX_ALLOCATION_FAULTS,
                                      **(detector_options or {}))
        self.faults: dict[str, FaultSpec] = {}
        """Faults accepted by :meth:`notify_fault`: fin -> FaultSpec (kept in detector mode too)."""

        compiled = bool(getattr(type(self.controller), "compiled", False))
        p = CTRL_P.zeros()
        p[CP_OMEGA] = float(fin.omega)
        p[CP_MODE] = 1.0 if fault_mode == "detector" else 0.0
        p[CP_LAW_COMPILED] = 1.0 if compiled else 0.0
        p[CTRL_P.slice("plans")] = plan_set_row(allocation_method, None, alloc_params, fin, water)
        s = CTRL_S.zeros()
        s[CTRL_S.slice("pending")] = math.inf
        s[CTRL_S.slice("detected")] = math.nan
        info = INFO.zeros()
        info[I_T] = math.nan  # no tick yet
        self.params, self.state, self.info_row = p, s, info
        self._bind_parts()
        self._ready = False

    # -- rows ------------------------------------------------------------------------------
    def _bind_parts(self) -> None:
        """Hand the guidance, law, filters and detector their slices of the controller's rows."""
        p, s = self.params, self.state
        self.guidance.adopt(p[CP_G:_P_G_END], s[CS_G:_S_G_END])
        if getattr(type(self.controller), "compiled", False):
            self.controller.adopt(p[CP_LAW:_P_LAW_END], s[CS_LAW:_S_LAW_END])
        self.filters.adopt(p[CP_F:_P_F_END], s[CS_F:_S_F_END])
        self.detector.adopt(p[CP_DET:_P_DET_END], s[CS_DET:_S_DET_END])

    def adopt(self, params_view: np.ndarray, state_view: np.ndarray, info_view: np.ndarray) -> None:
        """Use the given views (rows of the engine's (N, size) arrays) as this controller's rows,
        copying the current values in."""
        params_view[:] = self.params
        state_view[:] = self.state
        info_view[:] = self.info_row
        self.params, self.state, self.info_row = params_view, state_view, info_view
        self._bind_parts()

    @property
    def info(self) -> ControllerInfo | None:
        """ControllerInfo of the last :meth:`step` (None before the first), read from info_row."""
        r = self.info_row
        if not math.isfinite(r[I_T]):
            return None
        faulty = self.allocation_faulty
        a = r[I_ALLOC:I_ALLOC + AO_SIZE].copy()
        return ControllerInfo(
            t=float(r[I_T]), ref=Reference.from_row(r[I_REF:I_REF + R_SIZE]), tau=r[I_TAU:I_TAU + 6].copy(),
            allocation=result_from_out(self._plan_row(), a),
            amplitude_cmd=r[I_AMP_CMD:I_AMP_CMD + 4].copy(), zero_direction_cmd=r[I_ZERO_CMD:I_ZERO_CMD + 4].copy(),
            amplitude_f=r[I_AMP_F:I_AMP_F + 4].copy(), zero_direction_f=r[I_ZERO_F:I_ZERO_F + 4].copy(),
            faulty=faulty, detected=self.detected, residual=r[I_RESIDUAL:I_RESIDUAL + 4].copy(),
        )

    @property
    def allocation_faulty(self) -> tuple[str, ...]:
        """Fins the allocation currently treats as failed (FR, RR, RL, FL order)."""
        f = self.state[CS_FAULTY:CS_FAULTY + 4]
        return tuple(n for n, v in zip(FIN_NAMES, f.tolist()) if v != 0.0)

    @property
    def detected(self) -> dict[str, float]:
        """fin -> time (s) its allocation switched, in the order they switched."""
        d = self.state[CS_DETECTED:CS_DETECTED + 4].tolist()
        order = sorted((t, i) for i, t in enumerate(d) if not math.isnan(t))
        return {FIN_NAMES[i]: float(t) for t, i in order}

    def _plan_row(self) -> np.ndarray:
        """The allocation plan row of the current fault set (a view of params)."""
        mask = sum(1 << i for i, v in enumerate(self.state[CS_FAULTY:CS_FAULTY + 4].tolist()) if v != 0.0)
        off = CP_PLANS + int(plan_offset(mask))
        return self.params[off:off + _PLAN_SIZE]

    @property
    def _pending(self) -> dict[str, float]:
        p = self.state[CS_PENDING:CS_PENDING + 4].tolist()
        return {FIN_NAMES[i]: t for i, t in enumerate(p) if t != math.inf}

    # -- life cycle ------------------------------------------------------------------------
    def reset(self, meas: Measurement) -> None:
        """Start from the measurement: guidance at meas.eta (x_i, y_i, t0 = meas.t), law state
        cleared, filters at rest (A = 0, zero-direction 0), detector windows emptied."""
        self.guidance.reset(meas.eta, t0=meas.t)
        self.controller.reset()
        self.filters.reset()
        s = self.state
        s[CS_PREV_ZERO:CS_PREV_ZERO + 4] = 0.0
        s[CS_LAST_AMP:CS_LAST_AMP + 4] = 0.0
        s[CS_LAST_ZERO:CS_LAST_ZERO + 4] = 0.0
        detected = self.detected
        self.detector.reset()
        for fin in self.allocation_faulty:  # a detection stays a detection
            if fin in detected:
                self.detector.detected[fin] = detected[fin]
        self.info_row[I_T] = math.nan
        self._ready = True

    def fin_target(self, t: float, command: FinCommand | None = None) -> np.ndarray:
        """Eq. 4 target angles (4,) rad at time t of ``command`` (default: the last one sent)."""
        if command is None:
            a, z = self.state[CS_LAST_AMP:CS_LAST_AMP + 4], self.state[CS_LAST_ZERO:CS_LAST_ZERO + 4]
        else:
            a, z = command.amplitude, command.zero_direction
        return a * np.sin(self.fin.omega * t) + z

    def step(self, t: float, meas: Measurement) -> FinCommand:
        """One control period at simulated time ``t`` (s): the fin command to follow until the next."""
        if not self._ready:
            raise ConfigError("FaultTolerantController.step called before reset(meas)")
        row = measurement_row(meas)
        t = float(t)
        status = controller_step_kernel(self.params, self.state, t, row, self.info_row)
        self.finish_step(status, t, row)
        r = self.info_row
        return FinCommand(r[I_AMP_F:I_AMP_F + 4].copy(), r[I_ZERO_F:I_ZERO_F + 4].copy())

    def finish_step(self, status: int, t: float, meas_row: np.ndarray) -> None:
        """Complete a tick that the kernel handed back (status != ST_OK): a Python law's tau, the
        LP of a saturated "constrained" allocation, or the ConfigError of a bad demand or switch."""
        p, s, r = self.params, self.state, self.info_row
        while status != ST_OK:
            if status == ST_LAW:
                status = self._python_law(t, meas_row)
            elif status == ST_LP:
                allocate_lp(self._plan_row(), r[I_TAU:I_TAU + 6].copy(), s[CS_PREV_ZERO:CS_PREV_ZERO + 4].copy(), 1.0,
                            r[I_ALLOC:I_ALLOC + AO_SIZE])
                controller_finish_kernel(p, s, r)
                status = ST_OK
            elif status == ST_BAD_TAU:
                allocate(r[I_TAU:I_TAU + 6].copy())  # raises the allocation's ConfigError naming the bad value
                raise ConfigError(f"the control law's demand {r[I_TAU:I_TAU + 6].tolist()} is not finite")
            else:  # ST_TOO_MANY
                raise ConfigError(
                    f"cannot treat another fin as failed: the allocation already treats "
                    f"{', '.join(self.allocation_faulty)} as failed and handles at most {MAX_ALLOCATION_FAULTS}")

    def _python_law(self, t: float, meas_row: np.ndarray) -> int:
        """A Python law's part of a tick: its ``compute`` with the measurement and the reference,
        its return checked (LawOutputError naming the value). A wrench then goes through the
        allocation and the command filters (returns the allocation's status); fin commands
        (``output = "fins"``) skip the allocation (tau and the allocation's forces logged as 0)
        and go through the command filters of Eqs. 33-34 unless the law's ``fin_filters`` is False."""
        p, s, r = self.params, self.state, self.info_row
        law = self.controller
        meas = measurement_from_row(t, meas_row)
        ref = Reference.from_row(r[I_REF:I_REF + R_SIZE])
        law.faulty = self.allocation_faulty
        out = law.compute(t, meas, ref)
        if law.output != "fins":
            r[I_TAU:I_TAU + 6] = wrench_of(law.name, t, out)
            status = controller_allocate_kernel(p, s, r)
            if status == ST_OK:
                controller_finish_kernel(p, s, r)
            return status
        amp, zero = fin_command_of(law.name, t, out, float(self.fin.a_max))
        r[I_TAU:I_TAU + 6] = 0.0
        a = r[I_ALLOC:I_ALLOC + AO_SIZE]
        a[:] = 0.0
        a[AO_AMP:AO_AMP + 4] = amp
        a[AO_ZERO:AO_ZERO + 4] = zero
        a[AO_SCALE] = 1.0
        controller_finish_kernel(p, s, r)
        if not law.fin_filters:
            r[I_AMP_F:I_AMP_F + 4] = amp
            r[I_ZERO_F:I_ZERO_F + 4] = zero
            s[CS_LAST_AMP:CS_LAST_AMP + 4] = amp
            s[CS_LAST_ZERO:CS_LAST_ZERO + 4] = zero
        return ST_OK

    # -- faults ----------------------------------------------------------------------------
    def refusal(self, fault: FaultSpec) -> str | None:
        """Why :meth:`notify_fault` would refuse ``fault`` (None: it would accept it). A dead or
        stuck fin is refused when, with it, more than MAX_ALLOCATION_FAULTS fins would be lost
        (told, or found by the detector): the allocation cannot hold a pose with three lost."""
        if not isinstance(fault, FaultSpec):
            raise ConfigError(f"a fault must be a FaultSpec, got {type(fault).__name__}")
        if not fault.switches_allocation:
            return None
        lost = {f for f, spec in self.faults.items() if spec.switches_allocation} | set(self.allocation_faulty)
        lost.discard(fault.fin)
        if len(lost) + 1 > MAX_ALLOCATION_FAULTS:
            names = ", ".join(n for n in FIN_NAMES if n in lost)
            return (f"cannot treat fin {fault.fin!r} as failed: {names} already are, and the allocation "
                    f"handles at most {MAX_ALLOCATION_FAULTS} failed fins")
        return None

    @property
    def notified(self) -> dict[str, str]:
        """The accepted faults as fin -> kind."""
        return {fin: spec.kind for fin, spec in self.faults.items()}

    def notify_fault(self, fault: FaultSpec, t: float) -> None:
        """Tell the controller that ``fault`` (a validated FaultSpec) happened at time ``t`` (s).

        Refused with :class:`FaultRefused`, changing nothing, when :meth:`refusal` gives a reason.
        A new fault on a fin replaces its old one. Known mode: dead/stuck switch the allocation
        at t + detection_delay (at the first step at or after it); partial keeps (or returns to)
        the nominal allocation for the fin. Detector mode: recorded, otherwise ignored (the
        detector decides)."""
        reason = self.refusal(fault)
        if reason is not None:
            raise FaultRefused(reason)
        t = _check_time("t", t, positive=False)
        fin = fault.fin
        i = fin_index(fin)
        self.faults[fin] = fault
        if self.fault_mode != "known":
            return
        s = self.state
        if not fault.switches_allocation:  # a partial fault replaces a lost fin: nominal again
            s[CS_PENDING + i] = math.inf
            if s[CS_FAULTY + i] != 0.0:
                s[CS_DETECTED + i] = math.nan
                s[CS_FAULTY + i] = 0.0
            return
        if s[CS_FAULTY + i] == 0.0 and s[CS_PENDING + i] == math.inf:
            s[CS_PENDING + i] = t + self.detection_delay

    def heal(self, fin: str | None = None) -> None:
        """Back to the nominal allocation for ``fin`` (all fins if None); forgets its fault."""
        if fin is None:
            names = FIN_NAMES
        else:
            fin_index(fin)  # ConfigError naming the fins
            names = (fin,)
        s = self.state
        for n in names:
            i = fin_index(n)
            s[CS_PENDING + i] = math.inf
            s[CS_DETECTED + i] = math.nan
            s[CS_FAULTY + i] = 0.0
            self.faults.pop(n, None)
            self.detector.clear(n)


__all__ = ["FaultTolerantController", "controller_step_kernel", "controller_begin_kernel",
           "controller_allocate_kernel", "controller_finish_kernel", "CTRL_P", "CTRL_S", "INFO", "CP_SIZE", "CS_SIZE", "I_SIZE",
           "controller_command_kernel", "controller_fins_kernel", "CMD_MODES", "CMD_LAW", "CMD_WRENCH", "CMD_FINS",
           "CP_CMD_MODE", "CS_EXT", "ST_OK", "ST_LAW", "ST_LP", "ST_BAD_TAU", "ST_TOO_MANY", "ControllerInfo", "FaultRefused", "FAULT_MODES", "FAULT_KINDS",
           "SWITCHING_KINDS", "MAX_ALLOCATION_FAULTS"]
