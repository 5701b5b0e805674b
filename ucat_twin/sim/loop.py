"""The simulation loop: the one place that owns stepping.

Per control tick (``SimParams.control_period``, 10 ms by default)::

    meas = twin.measure()                 # sensors (ideal or noisy, seeded)
    cmd  = plugin.step(t, meas)           # guidance -> control law -> allocation -> filters
    twin.command(cmd); twin.advance()     # n physics substeps, thrust from realised fin motion
    log one row                           # t, eta, eta_d, nu, per-fin commands/realised/thrust

Faults of the scenario are injected into the twin at their time and announced to the plugin
(which, in the default "known" mode, switches to the fault-tolerant allocation after the
detection delay). The loop knows nothing of rendering: renderers and the viewer call
:meth:`Simulation.tick` and read the state, so a run gives the same numbers with or without
frames.
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass, field, replace
from typing import Callable

import numpy as np

from ucat_twin.core.errors import PhysicsError
from ucat_twin.core.types import FinCommand
from ucat_twin.sim.metrics import compute_metrics
from ucat_twin.core.params import FIN_NAMES, FinParams, GuidanceParams, HullParams, SimParams, fin_index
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


@dataclass(order=True)
class _PendingFault:
    time: float
    order: int
    fin: str = field(compare=False)
    kind: str = field(compare=False)
    effectiveness: float | None = field(compare=False, default=None)


def build_twin(scenario, *, scene: bool = True, parameters=None):
    """The physical twin that a scenario describes (parameters from ucat_twin.core.params, overridden
    by the scenario's fields). ``parameters``: a ucat_twin.core.paramsets.ParameterSet to use instead
    of the scenario's named set (sensitivity studies: a set with varied uncertain values)."""
    from ucat_twin.plant.sensors import SensorParams
    from ucat_twin.plant.twin import Twin

    from ucat_twin.core.paramsets import parameter_set

    s = scenario
    pset = parameters if parameters is not None else parameter_set(s.model.parameters)  # [model] parameters
    hull = replace(pset.hull, net_buoyancy=s.water.net_buoyancy)
    fin = replace(pset.fin, a_max=s.controller.a_max)
    sim = SimParams(timestep=s.sim.timestep, control_period=s.sim.control_period)
    sensors = SensorParams(**dataclasses.asdict(s.sensors))  # the same fields, by construction
    eta0 = None if s.initial.eta is None else np.asarray(s.initial.eta, dtype=float)
    return Twin(
        hull=hull,
        fin=fin,
        sim=sim,
        sensors=sensors,
        current=tuple(s.water.current),
        seed=s.seed,
        eta0=eta0,
        scene=s.scene.kind if scene else False,  # the scenario's [scene] kind; False: the robot alone
        model_path=s.model.path,
    )


def build_plugin(scenario):
    """The controller plugin that a scenario describes."""
    from ucat_twin.control.controller import ControllerPlugin
    from ucat_twin.control.guidance import Guidance

    s = scenario
    c = s.controller
    options: dict = {"dofs": tuple(c.dofs)}
    if c.type == "open_loop":
        options = {"tau": tuple(c.tau)}
    fin = replace(FinParams(), a_max=c.a_max)
    return ControllerPlugin(
        c.type,
        controller_options=options,
        guidance=Guidance(replace(GuidanceParams(), lookahead_distance=c.lookahead_distance),
                          dt=s.sim.control_period, heading=c.heading),
        allocation_method=c.allocation,
        fin=fin,
        control_period=s.sim.control_period,
        fault_mode=s.fault_handling.mode,
        detection_delay=s.fault_handling.detection_delay,
    )


class Simulation:
    """A scenario being run: twin + plugin + fault schedule + log.

    ``tick()`` advances one control period; ``run()`` runs to the scenario's duration.
    The twin and the plugin are public so that a renderer or viewer can read them, and
    ``fail_fin``/``heal`` are the same calls a scenario's fault schedule makes.
    """

    def __init__(self, scenario, *, scene: bool = True, twin=None, plugin=None):
        self.scenario = scenario
        self.twin = twin if twin is not None else build_twin(scenario, scene=scene)
        self.plugin = plugin if plugin is not None else build_plugin(scenario)
        self.control_period = float(scenario.sim.control_period)
        self.n_ticks = int(round(scenario.duration / self.control_period))
        self.log = RunLog(capacity=self.n_ticks + 1)
        self.error: PhysicsError | None = None
        self._faults = sorted(
            _PendingFault(f.time, i, f.fin, f.kind, f.effectiveness) for i, f in enumerate(scenario.faults)
        )
        self._next_fault = 0
        self.tick_count = 0
        self.plugin.reset(self.twin.measure())

    # -- fault control, shared by the schedule, the viewer and user code ---------------------
    def fail_fin(self, fin: str, kind: str = "dead", effectiveness: float | None = None) -> None:
        """Fail a fin now: the twin's fin fails and the plugin is told (as in the paper)."""
        fin_index(fin)
        self.twin.inject_fault(fin, kind, effectiveness)
        self.plugin.notify_fault(fin, kind, self.twin.t)

    def heal(self, fin: str | None = None) -> None:
        self.twin.heal(fin)
        self.plugin.heal(fin)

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
            self.fail_fin(f.fin, f.kind, f.effectiveness)
            self._next_fault += 1

    def tick(self) -> None:
        """One control period: faults due, measure, control, command, physics, log."""
        self._apply_due_faults()
        meas = self.twin.measure()
        cmd: FinCommand = self.plugin.step(meas.t, meas)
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
        twin, info = self.twin, self.plugin.info
        st = twin.true_state()
        faults = twin.faults
        fault_code = np.array([FAULT_CODE[faults.get(n)] for n in FIN_NAMES], dtype=float)
        alloc_faulty = np.array([1.0 if n in self.plugin.allocation_faulty else 0.0 for n in FIN_NAMES])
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
        metrics["detected"] = {k: float(v) for k, v in getattr(self.plugin.info, "detected", {}).items()}
        return RunResult(self.scenario.name, self.log, metrics, self.error)


def run_scenario(scenario, *, scene: bool = True, progress=None) -> RunResult:
    """Build and run a scenario headless."""
    return Simulation(scenario, scene=scene).run(progress=progress)


__all__ = ["Simulation", "RunResult", "run_scenario", "build_twin", "build_plugin", "FAULT_CODE"]
