"""The simulation loop: the one place that owns stepping.

Per control tick (``SimParams.control_period``, 10 ms by default)::

    meas = twin.measure()                 # sensors (ideal or noisy, seeded)
    cmd  = controller.step(t, meas)       # guidance -> control law -> allocation -> filters
    twin.command(cmd); twin.advance()     # n physics substeps, thrust from realised fin motion
    log one row                           # t, eta, eta_d, nu, per-fin commands/realised/thrust

A fault (one validated :class:`~ucat_twin.core.types.FaultSpec`, from the scenario's schedule, a
viewer key or user code) goes through :meth:`Simulation.fail`: the controller is asked first
(it may refuse, e.g. a third dead fin: the allocation handles at most two) and the twin is
changed second, only when the controller accepted, so the two never disagree. In the default
"known" mode the controller then switches to the fault-tolerant allocation after the detection
delay. The loop knows nothing of rendering: renderers and the viewer call
:meth:`Simulation.tick` and read the state, so a run gives the same numbers with or without
frames.
"""

from __future__ import annotations

from dataclasses import dataclass, replace
from typing import Callable

import numpy as np

from ucat_twin.control.controller import FaultRefused
from ucat_twin.core.errors import ConfigError, PhysicsError
from ucat_twin.core.types import FaultSpec, FinCommand
from ucat_twin.sim.metrics import compute_metrics
from ucat_twin.core.paramsets import parameter_set  # at import: its SciPy import precedes any run output
from ucat_twin.core.params import FIN_NAMES, FilterParams, FinParams, GuidanceParams, HullParams, SimParams
from ucat_twin.sim.runlog import RunLog

FAULT_CODE = {None: 0, "dead": 1, "stuck": 2, "partial": 3}


@dataclass
class RunResult:
    """What a finished (or stopped) run leaves: its log, metrics and, if it failed, the error."""

    scenario_name: str
    log: RunLog
    metrics: dict
    error: PhysicsError | None = None

    @property
    def complete(self) -> bool:
        return self.error is None


def build_twin(scenario, *, scene: bool = True, parameters=None):
    """The physical twin that a scenario describes (parameters from ucat_twin.core.params, overridden
    by the scenario's fields). ``parameters``: a ucat_twin.core.paramsets.ParameterSet to use instead
    of the scenario's named set (sensitivity studies: a set with varied uncertain values)."""
    from ucat_twin.plant.twin import Twin

    s = scenario
    pset = parameters if parameters is not None else parameter_set(s.model.parameters)  # [model] parameters
    hull = replace(pset.hull, net_buoyancy=s.water.net_buoyancy)
    fin = replace(pset.fin, a_max=s.controller.a_max)
    sim = SimParams(timestep=s.sim.timestep, control_period=s.sim.control_period)
    eta0 = None if s.initial.eta is None else np.asarray(s.initial.eta, dtype=float)
    return Twin(
        hull=hull,
        fin=fin,
        sim=sim,
        sensors=s.sensors,  # the [sensors] section is a SensorParams
        current=tuple(s.water.current),
        seed=s.seed,
        eta0=eta0,
        scene=s.scene.kind if scene else False,  # the scenario's [scene] kind; False: the robot alone
        model_path=s.model.path,
    )


def build_controller(scenario):
    """The fault-tolerant controller that a scenario describes; every period in it (control law,
    guidance, command filters, detector) is the scenario's control period."""
    from ucat_twin.control.controller import FaultTolerantController
    from ucat_twin.control.guidance import Guidance

    s = scenario
    c = s.controller
    options: dict = {"dofs": tuple(c.dofs)}
    if c.type == "open_loop":
        options = {"tau": tuple(c.tau)}
    fin = replace(FinParams(), a_max=c.a_max)
    return FaultTolerantController(
        c.type,
        controller_options=options,
        guidance=Guidance(replace(GuidanceParams(), lookahead_distance=c.lookahead_distance),
                          dt=s.sim.control_period, heading=c.heading),
        allocation_method=c.allocation,
        fin=fin,
        filter_params=replace(FilterParams(), dt=s.sim.control_period),
        control_period=s.sim.control_period,
        fault_mode=s.fault_handling.mode,
        detection_delay=s.fault_handling.detection_delay,
    )


class Simulation:
    """A scenario being run: twin + controller + fault schedule + log.

    ``tick()`` advances one control period; ``run()`` runs to the scenario's duration.
    The twin and the controller are public so that a renderer or viewer can read them, and
    ``fail``/``heal`` are the same calls a scenario's fault schedule makes.
    """

    def __init__(self, scenario, *, scene: bool = True, twin=None, controller=None):
        self.scenario = scenario
        self.twin = twin if twin is not None else build_twin(scenario, scene=scene)
        self.controller = controller if controller is not None else build_controller(scenario)
        self.control_period = float(scenario.sim.control_period)
        self.n_ticks = int(round(scenario.duration / self.control_period))
        self.log = RunLog(capacity=self.n_ticks + 1)
        self.error: PhysicsError | None = None
        # the schedule, by time (stable: equal times keep the file's order)
        self._faults = sorted(scenario.faults, key=lambda f: f.time)
        self._next_fault = 0
        self.refused: list[tuple[float, FaultSpec, str]] = []
        """Scheduled faults the controller refused (time, fault, reason): possible only when a
        viewer key or user code failed other fins first; neither the twin nor the controller
        changed for them."""
        self.tick_count = 0
        self.controller.reset(self.twin.measure())

    # -- fault control, shared by the schedule, the viewer and user code ---------------------
    def fail(self, fault: FaultSpec) -> None:
        """Fail a fin now. The controller is asked first and may refuse (FaultRefused, nothing
        changes: e.g. a third dead fin); only when it accepted is the twin's fin failed, so the
        twin and the controller always agree on the faults."""
        if not isinstance(fault, FaultSpec):
            raise ConfigError(f"a fault must be a FaultSpec, got {type(fault).__name__}")
        self.controller.notify_fault(fault, self.twin.t)
        self.twin.inject_fault(fault)

    def heal(self, fin: str | None = None) -> None:
        """Repair ``fin`` (every fin if None) in the controller and the twin."""
        self.controller.heal(fin)
        self.twin.heal(fin)

    def faults_agree(self) -> bool:
        """True when the twin and the controller hold the same faults (fin -> kind)."""
        return dict(self.twin.faults) == self.controller.notified

    @property
    def t(self) -> float:
        return self.twin.t

    @property
    def done(self) -> bool:
        return self.tick_count >= self.n_ticks or self.error is not None

    def _apply_due_faults(self) -> None:
        # A fault scheduled at time T acts from the first tick whose start time is >= T - eps.
        eps = 1e-9
        while self._next_fault < len(self._faults) and self._faults[self._next_fault].time <= self.twin.t + eps:
            f = self._faults[self._next_fault]
            self._next_fault += 1
            try:
                self.fail(f.spec)
            except FaultRefused as err:
                self.refused.append((float(self.twin.t), f.spec, str(err)))

    def tick(self) -> None:
        """One control period: faults due, measure, control, command, physics, log."""
        self._apply_due_faults()
        meas = self.twin.measure()
        cmd: FinCommand = self.controller.step(meas.t, meas)
        self.twin.command(cmd)
        try:
            self.twin.advance()
        except PhysicsError as err:
            self.error = err
            raise
        finally:
            self._log_row()
        self.tick_count += 1

    def _log_row(self) -> None:
        twin, info = self.twin, self.controller.info
        st = twin.true_state()
        faults = twin.faults
        fault_code = np.array([FAULT_CODE[faults.get(n)] for n in FIN_NAMES], dtype=float)
        alloc_faulty = np.array([1.0 if n in self.controller.allocation_faulty else 0.0 for n in FIN_NAMES])
        alloc = info.allocation
        self.log.append(
            t=st.t,
            eta=st.eta,
            eta_d=info.ref.eta_d,
            nu=st.nu,
            tau=info.tau,
            amplitude_cmd=info.amplitude_f,
            zero_direction_cmd=info.zero_direction_f,
            amplitude_real=twin.realised_amplitude,
            zero_direction_real=twin.realised_zero_direction,
            thrust=twin.thrust,
            force_alloc=np.asarray(alloc.force, dtype=float),
            fault=fault_code,
            alloc_faulty=alloc_faulty,
            saturated=float(bool(np.any(alloc.saturated))),
            scale=float(np.min(alloc.scale)),
        )

    def run(self, on_tick: Callable[["Simulation"], None] | None = None, progress=None) -> RunResult:
        """Run to the scenario's duration. ``on_tick`` is called after every tick (renderers use
        it to grab frames); ``progress`` is an optional tqdm-like object updated per tick.
        A PhysicsError stops the run; the result then carries it and the log so far."""
        while not self.done:
            try:
                self.tick()
            except PhysicsError:
                break
            if on_tick is not None:
                on_tick(self)
            if progress is not None:
                progress.update(1)
        return self.result()

    def result(self) -> RunResult:
        metrics = compute_metrics(self.log, self.scenario, error=self.error)
        metrics["detected"] = {k: float(v) for k, v in getattr(self.controller.info, "detected", {}).items()}
        return RunResult(self.scenario.name, self.log, metrics, self.error)


__all__ = ["Simulation", "RunResult", "build_twin", "build_controller", "FAULT_CODE"]
