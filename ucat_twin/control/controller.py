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

from ucat_twin.control.allocation import AllocationPlan, AllocationResult, allocate, allocate_one, plan_allocation
from ucat_twin.control.laws import make_controller
from ucat_twin.control.laws.base import ControlLaw
from ucat_twin.core.errors import ConfigError
from ucat_twin.control.fault_detector import FaultDetector
from ucat_twin.control.filters import CommandFilter
from ucat_twin.control.guidance import Guidance, Reference
from ucat_twin.core.constants import FAULT_KINDS, SWITCHING_KINDS
from ucat_twin.core.types import FaultSpec, FinCommand, Measurement
from ucat_twin.core.kinematics import wrap_angle_float
from ucat_twin.core.params import FIN_NAMES, AllocationParams, FilterParams, FinParams, WaterParams, fin_index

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
        self.allocation_faulty: tuple[str, ...] = ()
        """Fins the allocation currently treats as failed (FR, RR, RL, FL order)."""
        self.faults: dict[str, FaultSpec] = {}
        """Faults accepted by :meth:`notify_fault`: fin -> FaultSpec (kept in detector mode too)."""
        self.detected: dict[str, float] = {}
        self._pending: dict[str, float] = {}  # fin -> time at which the allocation switches
        self.info: ControllerInfo | None = None
        """ControllerInfo of the last :meth:`step` (None before the first)."""
        self._prev_zero_direction = np.zeros(4)
        self._last_cmd = FinCommand(np.zeros(4), np.zeros(4))
        self._ready = False
        self._plan_key: tuple | None = None
        self._plan: AllocationPlan | None = None

    # -- life cycle ------------------------------------------------------------------------
    def reset(self, meas: Measurement) -> None:
        """Start from the measurement: guidance at meas.eta (x_i, y_i, t0 = meas.t), law state
        cleared, filters at rest (A = 0, zero-direction 0), detector windows emptied."""
        self.guidance.reset(meas.eta, t0=meas.t)
        self.controller.reset()
        self.filters.reset()
        self._prev_zero_direction = np.zeros(4)
        self._last_cmd = FinCommand(np.zeros(4), np.zeros(4))
        self.detector.reset()
        for fin in self.allocation_faulty:  # a detection stays a detection
            if fin in self.detected:
                self.detector.detected[fin] = self.detected[fin]
        self.info = None
        self._ready = True

    def fin_target(self, t: float, command: FinCommand | None = None) -> np.ndarray:
        """Eq. 4 target angles (4,) rad at time t of ``command`` (default: the last one sent)."""
        c = self._last_cmd if command is None else command
        return c.amplitude * np.sin(self.fin.omega * t) + c.zero_direction

    def step(self, t: float, meas: Measurement) -> FinCommand:
        """One control period at simulated time ``t`` (s): the fin command to follow until the next."""
        if not self._ready:
            raise ConfigError("FaultTolerantController.step called before reset(meas)")
        t = float(t)
        # residual = wrap(measured angle - fin_target(t)), on floats (same values, cheaper)
        s_wt = math.sin(self.fin.omega * t)
        c = self._last_cmd
        residual = np.array([
            wrap_angle_float(f - (a * s_wt + z))
            for f, a, z in zip(np.asarray(meas.fin_angle, dtype=float).reshape(4).tolist(),
                               c.amplitude.tolist(), c.zero_direction.tolist())
        ])
        self._apply_due(t, residual)

        ref = self.guidance.step(t, meas.eta)
        tau = np.asarray(self.controller.compute(t, meas, ref), dtype=float).reshape(6)
        if not all(map(math.isfinite, tau.tolist())):
            allocate(tau)  # raises the allocation's ConfigError naming the bad value
        # The allocation settings are validated once per fault configuration (the plan); the
        # demand is a finite (6,) array and the previous directions the last allocation's.
        alloc = allocate_one(self._allocation_plan(), tau, self._prev_zero_direction)
        self._prev_zero_direction = alloc.zero_direction
        a_cmd = alloc.amplitude
        phi_cmd = self._prev_zero_direction
        a_f, phi_f = self.filters.step_unchecked(a_cmd, phi_cmd)  # fresh arrays, finite
        # Eq. 33 keeps A_f in [0, A_max] exactly (control.filters); at the dead-beat limit
        # gamma_A dt = 1 (a 0.1 s period) rounding can leave -1 ulp around 0: clip it.
        if a_f.min() < 0.0:
            np.maximum(a_f, 0.0, out=a_f)
        cmd = FinCommand(a_f, phi_f)
        self._last_cmd = cmd
        self.info = ControllerInfo(
            t=t, ref=ref, tau=tau, allocation=alloc, amplitude_cmd=a_cmd.copy(), zero_direction_cmd=phi_cmd.copy(),
            amplitude_f=cmd.amplitude.copy(), zero_direction_f=cmd.zero_direction.copy(),
            faulty=tuple(alloc.faulty), detected=dict(self.detected), residual=residual,
        )
        return cmd

    # -- faults ----------------------------------------------------------------------------
    def _switch(self, fin: str, t: float) -> None:
        if fin in self.allocation_faulty:
            return
        if len(self.allocation_faulty) >= MAX_ALLOCATION_FAULTS:
            raise ConfigError(
                f"cannot treat fin {fin!r} as failed: the allocation already treats "
                f"{', '.join(self.allocation_faulty)} as failed and handles at most {MAX_ALLOCATION_FAULTS}"
            )
        self.allocation_faulty = tuple(n for n in FIN_NAMES if n in self.allocation_faulty or n == fin)
        self.detected[fin] = float(t)

    def _allocation_plan(self) -> AllocationPlan:
        """The allocation plan of the current faults and settings (rebuilt when they change)."""
        k = self._plan_key
        if (k is None or k[0] != self.allocation_faulty or k[1] != self.allocation_method
                or k[2] is not self.alloc_params or k[3] is not self.fin or k[4] is not self.water):
            self._plan = plan_allocation(list(self.allocation_faulty) or None, method=self.allocation_method,
                                         params=self.alloc_params, fin=self.fin, water=self.water)
            self._plan_key = (self.allocation_faulty, self.allocation_method, self.alloc_params, self.fin, self.water)
        return self._plan

    def _apply_due(self, t: float, residual: np.ndarray) -> None:
        eps = 1e-9
        if not self._pending and self.fault_mode != "detector":
            return
        for fin, t_switch in sorted(self._pending.items(), key=lambda kv: (kv[1], fin_index(kv[0]))):
            if t_switch <= t + eps:
                del self._pending[fin]
                self._switch(fin, t_switch)
        if self.fault_mode == "detector":
            for fin in self.detector.update(t, residual, self._last_cmd.amplitude):
                if len(self.allocation_faulty) < MAX_ALLOCATION_FAULTS:
                    self._switch(fin, t)

    @property
    def notified(self) -> dict[str, str]:
        """The accepted faults as fin -> kind."""
        return {fin: spec.kind for fin, spec in self.faults.items()}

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
        self.faults[fin] = fault
        if self.fault_mode != "known":
            return
        if not fault.switches_allocation:  # a partial fault replaces a lost fin: nominal again
            self._pending.pop(fin, None)
            if fin in self.allocation_faulty:
                self.detected.pop(fin, None)
                self.allocation_faulty = tuple(n for n in self.allocation_faulty if n != fin)
            return
        if fin not in self.allocation_faulty and fin not in self._pending:
            self._pending[fin] = t + self.detection_delay

    def heal(self, fin: str | None = None) -> None:
        """Back to the nominal allocation for ``fin`` (all fins if None); forgets its fault."""
        if fin is None:
            names = FIN_NAMES
        else:
            try:
                fin_index(fin)
            except ValueError as err:
                raise ConfigError(str(err)) from None
            names = (fin,)
        for n in names:
            self._pending.pop(n, None)
            self.faults.pop(n, None)
            self.detected.pop(n, None)
            self.detector.clear(n)
        self.allocation_faulty = tuple(n for n in self.allocation_faulty if n not in names)


__all__ = ["FaultTolerantController", "ControllerInfo", "FaultRefused", "FAULT_MODES", "FAULT_KINDS",
           "SWITCHING_KINDS", "MAX_ALLOCATION_FAULTS"]
