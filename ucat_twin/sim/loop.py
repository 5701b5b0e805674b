"""A scenario's run: a batch of one of the lockstep engine (ucat_twin.sim.engine).

Per control tick (``SimParams.control_period``, 10 ms by default), in compiled kernels::

    measurement row = sensors(true state)        # ideal or noisy, seeded
    command = controller(t, measurement)         # guidance -> control law -> allocation -> filters
    fin drive + wrench; n physics substeps       # thrust from the realised fin motion
    log row, running metrics

A fault (one validated :class:`~ucat_twin.core.types.FaultSpec`, from the scenario's schedule, a
viewer key or user code) goes through :meth:`Simulation.fail`: the controller is asked first
(it may refuse, e.g. a third dead fin: the allocation handles at most two) and the twin is
changed second, only when the controller accepted, so the two never disagree. In the default
"known" mode the controller then switches to the fault-tolerant allocation after the detection
delay. The loop knows nothing of rendering: renderers and the viewer call
:meth:`Simulation.tick` and read the state, so a run gives the same numbers with or without
frames (and :meth:`Simulation.run` without ``on_tick`` runs compiled between events, with the
same kernels, bit for bit).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Callable

from ucat_twin.core.errors import ConfigError, PhysicsError
from ucat_twin.core.types import FaultSpec
from ucat_twin.sim.build import build_controller, build_twin
from ucat_twin.sim.engine import DEFAULT_DECIMATE, Engine
from ucat_twin.sim.runlog import RunLog



@dataclass
class RunResult:
    """What a finished (or stopped) run leaves: its log, metrics and, if it failed, the error.

    ``log``: a :class:`~ucat_twin.sim.runlog.RunLog` (columns by name, ``log.columns``);
    ``metrics``: the dict that ``metrics.json`` holds; ``error``: the PhysicsError of a diverged
    run (None otherwise); ``complete``: no error.

    Example::

        >>> import ucat_twin
        >>> r = ucat_twin.run("nominal_pid", duration=1.0, scene=False)
        >>> r.scenario_name, r.complete, float(r.log["t"][-1]), "rms_position" in r.metrics
        ('nominal_pid', True, 1.0, True)
    """

    scenario_name: str
    log: RunLog
    metrics: dict
    error: PhysicsError | None = None

    @property
    def complete(self) -> bool:
        return self.error is None


class Simulation:
    """A scenario being run: a batch of one of the lockstep engine (:mod:`ucat_twin.sim.engine`).

    ``tick()`` advances one control period; ``run()`` runs to the scenario's duration (compiled
    between events when nothing watches every tick). The twin and the controller are public so
    that a renderer or viewer can read them, and ``fail``/``heal`` are the same calls a
    scenario's fault schedule makes. ``log``: "full" (default), "decimated" or "none" (metrics only).

    Args:
        scenario: a validated Scenario (``ucat_twin.load_scenario``).
        scene: False builds the robot alone (faster; the robot's physics is the same).
        log: "full", "decimated" (every ``decimate``-th tick) or "none".

    Returns:
        a Simulation at t = 0; ``run()`` returns a :class:`RunResult`.

    Example::

        >>> import ucat_twin
        >>> sim = ucat_twin.Simulation(ucat_twin.load_scenario("nominal_smc", duration=4.0), scene=False)
        >>> while sim.t < 1.0:
        ...     sim.tick()
        >>> sim.fail(ucat_twin.FaultSpec("RL", "dead"))
        >>> result = sim.run()
        >>> result.complete, float(result.log["fault_RL"][-1]), sorted(result.metrics["detected"])
        (True, 1.0, ['RL'])
    """

    def __init__(self, scenario, *, scene: bool = True, twin=None, controller=None, log: str = "full",
                 decimate: int | None = None):
        self.scenario = scenario
        twin = twin if twin is not None else build_twin(scenario, scene=scene)
        controller = controller if controller is not None else build_controller(scenario)
        self.engine = Engine([scenario], twins=[twin], controllers=[controller], log=log,
                             decimate=DEFAULT_DECIMATE if decimate is None else decimate)
        self.twin, self.controller = twin, controller
        self.control_period = float(scenario.sim.control_period)
        self.n_ticks = int(self.engine.n_ticks[0])

    # -- fault control, shared by the schedule, the viewer and user code ---------------------
    def fail(self, fault: FaultSpec) -> None:
        """Fail a fin now. The controller is asked first and may refuse (FaultRefused, nothing
        changes: e.g. a third dead fin); only when it accepted is the twin's fin failed, so the
        twin and the controller always agree on the faults."""
        if not isinstance(fault, FaultSpec):
            raise ConfigError(f"a fault must be a FaultSpec, got {type(fault).__name__}")
        self.engine.fail(0, fault)

    def heal(self, fin: str | None = None) -> None:
        """Repair ``fin`` (every fin if None) in the controller and the twin."""
        self.engine.heal(0, fin)

    def faults_agree(self) -> bool:
        """True when the twin and the controller hold the same faults (fin -> kind)."""
        return dict(self.twin.faults) == self.controller.notified

    @property
    def refused(self) -> list[tuple[float, FaultSpec, str]]:
        """Scheduled faults the controller refused (time, fault, reason): possible only when a
        viewer key or user code failed other fins first; neither the twin nor the controller
        changed for them."""
        return self.engine.refused[0]

    @property
    def t(self) -> float:
        return self.twin.t

    @property
    def tick_count(self) -> int:
        return int(self.engine.ticks_done[0])

    @property
    def error(self) -> PhysicsError | None:
        return self.engine.errors[0]

    @property
    def log(self) -> RunLog:
        return self.engine.log(0)

    @property
    def done(self) -> bool:
        return self.tick_count >= self.n_ticks or self.error is not None

    def tick(self) -> None:
        """One control period: faults due, measure, control, command, physics, log. Raises the
        PhysicsError of a diverged state (the run then stops)."""
        if self.error is not None:
            raise self.error
        self.engine.tick()
        if self.error is not None:
            raise self.error

    def run(self, on_tick: Callable[["Simulation"], None] | None = None, progress=None,
            check: Callable[[], None] | None = None) -> RunResult:
        """Run to the scenario's duration. ``on_tick`` is called after every tick (renderers use
        it to grab frames); ``progress`` is an optional tqdm-like object updated per tick;
        ``check`` is called between compiled stretches (at most every ``CHUNK_TICKS`` ticks; a
        signal handler's flag, say). A PhysicsError stops the run; the result then carries it and
        the log so far."""
        if on_tick is None:
            while not self.done:
                before = self.tick_count
                self.engine.run_until(min(self.n_ticks, before + CHUNK_TICKS))
                if progress is not None:
                    progress.update(self.tick_count - before)
                if check is not None:
                    check()
            return self.result()
        while not self.done:
            try:
                self.tick()
            except PhysicsError:
                break
            on_tick(self)
            if progress is not None:
                progress.update(1)
            if check is not None:
                check()
        return self.result()

    def result(self) -> RunResult:
        return RunResult(self.scenario.name, self.log, self.engine.metrics(0), self.error)


CHUNK_TICKS = 100
"""Ticks a batch of one runs compiled before Python looks again (1 s of simulated time at the
default period: a few milliseconds of wall time), so that signals and progress stay prompt."""


__all__ = ["Simulation", "RunResult", "build_twin", "build_controller", "CHUNK_TICKS"]
