"""The lockstep engine: N twins of one compiled model, each with its own scenario, stepped together.

This is the only stepping path. A normal run, a render and the viewer are a batch of one
(:class:`~ucat_twin.sim.loop.Simulation` wraps an Engine of one); a campaign chunk is a batch of
many. Per control tick k (time t = k T), for every active simulation i::

    faults due at this tick       Python (rare): Simulation.fail -> controller, then twin rows/gains
    camera frame                  Python, only with [sensors] position_source = "camera", once per
                                  frame (E_CAMERA): render, detect, queue the fix (Engine._camera_frame)
    tick_pre_kernel               compiled: sensors (Measurement row; the state estimator, when on,
                                  inside the sensors' kernel: ucat_twin.plant.estimator), controller (guidance ->
                                  law -> allocation -> command filters), fin set-points and the
                                  hull's applied wrench written into row i of the MuJoCo arrays
    hooks                         Python, only for a sim whose law is a Python ControlLaw or
                                  whose "constrained" allocation saturated (an LP in SciPy)
    physics                       mujoco.batch.Batch.step(nstep) over the active sims (N > 1),
                                  or MuJoCo's C mj_step on the twin's own MjData (N = 1)
    tick_post_kernel              compiled: divergence check, re-anchoring, lock-in thrust, the
                                  log row, the running metrics, the log (full or decimated)

Every per-tick equation is a compiled kernel (ucat_twin.core.jit) of the module it belongs to;
the Python objects (Twin, SensorModel, FaultTolerantController and its parts) validate and
configure them and own parameter/state rows that are views of the engine's (N, size) arrays.
With N = 1 the whole stretch of ticks up to the next event (a scheduled fault, the end, a
divergence, a noise-buffer refill, a Python hook) runs inside one compiled kernel that calls
MuJoCo's C ``mj_step`` (ucat_twin.plant.mjc): no Python per tick.

Per-sim values: the scenario (faults and their times, current, seed, initial pose, sensors,
controller, duration) and the plant's ParameterSet. Sims of one engine share one compiled
model, so they must agree on everything the model is compiled from (:func:`engine_key`); the
campaign runner groups samples by it. Per-sim model fields (a dead fin's servo gains, the current
through ``opt.wind``) are MuJoCo's expanded fields. Sims must share the control period and the
time step (lockstep); durations may differ (a finished sim leaves the batch).

Divergence, faults and signals stay per sim: a diverging sim stops alone (its PhysicsError with
time and quantity kept) and the others finish; a fault changes one sim's controller and twin.
"""

from __future__ import annotations

import math

import mujoco
import numpy as np

from ucat_twin.control.controller import (CP_SIZE, CS_FAULTY, CS_SIZE, I_ALLOC, I_AMP_F, I_REF, I_SIZE, I_TAU,
                                          I_ZERO_F, ST_OK, controller_step_kernel)
from ucat_twin.control.controller import (CMD_MODES, CP_CMD_MODE, CS_EXT, controller_begin_kernel,
                                          controller_command_kernel)
from ucat_twin.control.allocation import AO_FORCE, AO_SAT, AO_SCALE
from ucat_twin.control.guidance import R_ETA_D
from ucat_twin.core.constants import DEFAULT_DECIMATE, LOG_MODES
from ucat_twin.core.errors import ConfigError, PhysicsError
from ucat_twin.core.jit import njit
from ucat_twin.core.params import FIN_NAMES
from ucat_twin.core.robot import N_FINS
from ucat_twin.core.types import M_SIZE, measurement_row
from ucat_twin.plant import kernels as pk
from ucat_twin.plant.mjc import MJ_STEP, pointers
from ucat_twin.plant.sensors import SENS_PER_TICK_MAX, SP_CAMERA, SP_IDEAL, SS_CURSOR, SS_EST, SS_NEXT_FRAME, sensors_kernel
from ucat_twin.plant import estimator as est
from ucat_twin.plant.twin import divergence_error
from ucat_twin.sim import runlog as rl
from ucat_twin.sim.build import build_controller, build_twin
from ucat_twin.sim.metrics import MA_SIZE, metrics_accumulate_kernel, metrics_reset_kernel

from ucat_twin.core.faults import FAULT_CODE  # noqa: E402  (the fault table: the log's fault codes)
"""The log's fault_F column: 0 healthy, 1 dead, 2 stuck, 3 partial."""

# status codes of the engine kernels, per sim (beside the controller's ST_*)
LANE_TICKS = 100
"""Ticks a multi-lane batch runs in its threads before the calling thread looks again (signals)."""
E_OK, E_DIVERGED, E_REFILL, E_HOOK = 0, 1, 2, 10
"""E_HOOK + the controller kernel's status (ucat_twin.control.controller.ST_*)."""
E_CAMERA = 3
"""A camera frame is due (``[sensors] position_source = "camera"``): Python renders the sim's
MjData, detects the markers and queues the fix (Engine._camera_frame), then calls again."""
SENSOR_REQUESTS = (E_REFILL, E_CAMERA)
"""The statuses with which a kernel asks Python to serve a sim's sensors (Engine.serve_sensors)."""


def check_log_mode(log: str, decimate: int) -> tuple[str, int]:
    if log not in LOG_MODES:
        raise ConfigError(f"log = {log!r} is invalid; allowed: {', '.join(LOG_MODES)}")
    if isinstance(decimate, bool) or not isinstance(decimate, (int, np.integer)) or not 1 <= decimate <= 100000:
        raise ConfigError(f"decimate = {decimate!r} is invalid; allowed: an integer in [1, 100000]")
    return log, int(decimate)


# ------------------------------------------------------------------------------------ kernels
@njit
def _log_row(k1, T, ps, info, cs, fault_code, row, ss):
    """The log row after tick k1 - 1 (time k1 T): ucat_twin.sim.runlog's columns."""
    row[rl.L_T] = k1 * T
    for j in range(6):
        row[rl.L_ETA + j] = ps[pk.PS_ETA + j]
        row[rl.L_ETA_D + j] = info[I_REF + R_ETA_D + j]
        row[rl.L_NU + j] = ps[pk.PS_NU + j]
        row[rl.L_TAU + j] = info[I_TAU + j]
    for i in range(N_FINS):
        row[rl.L_AMP_CMD + i] = info[I_AMP_F + i]
        row[rl.L_ZERO_CMD + i] = info[I_ZERO_F + i]
        row[rl.L_AMP_REAL + i] = ps[pk.PS_AMP_REAL + i]
        row[rl.L_ZERO_REAL + i] = ps[pk.PS_MEAN_REAL + i]
        row[rl.L_THRUST + i] = ps[pk.PS_THRUST + i]
        row[rl.L_FORCE_ALLOC + i] = info[I_ALLOC + AO_FORCE + i]
        row[rl.L_FAULT + i] = fault_code[i]
        row[rl.L_ALLOC_FAULTY + i] = cs[CS_FAULTY + i]
    row[rl.L_SATURATED] = info[I_ALLOC + AO_SAT]
    row[rl.L_SCALE] = info[I_ALLOC + AO_SCALE]
    for j in range(6):  # the estimator's error trace of tick k1 - 1 (0 without the estimator)
        row[rl.L_EST_ERR + j] = ss[SS_EST + est.ES_ERR + j]
    row[rl.L_FIX_ERR] = ss[SS_EST + est.ES_FIX_ERR]
    row[rl.L_FIX_FUSED] = ss[SS_EST + est.ES_FIX_FUSED]


@njit
def _measure_one(i, k, T, MT, SP, SS, ZB, PS, MEAS):
    """Sim i's measurement of tick k into MEAS[i], once per tick (MT[i] is the tick MEAS[i] was
    taken at); E_REFILL or E_CAMERA when Python must first top up the sim's normals
    (SensorModel.refill) or take its camera frame (Engine._camera_frame), then call again."""
    if MT[i] != k:
        t = k * T
        if SP[i, SP_IDEAL] == 0.0 and SS[i, SS_CURSOR] > ZB.shape[1] - SENS_PER_TICK_MAX:
            return E_REFILL
        if SP[i, SP_CAMERA] != 0.0 and t + 1e-9 >= SS[i, SS_NEXT_FRAME]:
            return E_CAMERA
        ps = PS[i]
        sensors_kernel(SP[i], SS[i], t, ps[pk.PS_ETA:pk.PS_ETA + 6], ps[pk.PS_NU:pk.PS_NU + 6],
                       ps[pk.PS_FIN:pk.PS_FIN + 4], ZB[i], MEAS[i])
        MT[i] = k
    return E_OK


@njit
def _pre_one(i, k, T, MT, SP, SS, ZB, PP, PS, CP, CS, MEAS, INFO, act, ctrl, xfrc):
    """Tick k of sim i up to the physics: sensors (once per tick: MT[i] is the tick MEAS[i] was
    taken at), controller, fin drive and wrench."""
    t = k * T
    st = _measure_one(i, k, T, MT, SP, SS, ZB, PS, MEAS)
    if st != E_OK:
        return st
    st = controller_step_kernel(CP[i], CS[i], t, MEAS[i], INFO[i])
    if st != ST_OK:
        return E_HOOK + st  # the controller's status: Python finishes the tick (Engine._hooks)
    pk.plant_pre_kernel(PP[i], PS[i], k, INFO[i, I_AMP_F:I_AMP_F + 4], INFO[i, I_ZERO_F:I_ZERO_F + 4],
                        act[i], ctrl[i], xfrc[i])
    return E_OK


@njit
def _post_one(i, k, T, PP, PS, CS, INFO, FC, ACC, LOG, log_every, qpos, qvel, mocap, warn, warn0, row, SS):
    """After the physics of tick k: divergence, plant state and thrust, log row, metrics."""
    code = E_OK
    ps = PS[i]
    if pk.diverged_one_kernel(qvel[i], warn[i], warn0[i]) != 0:
        code = E_DIVERGED
        ps[pk.PS_TICK] = k + 1  # the state stays the last good one
    elif pk.plant_post_kernel(PP[i], ps, k, qpos[i], qvel[i], mocap[i]) != 0:
        code = E_DIVERGED
    _log_row(k + 1, T, ps, INFO[i], CS[i], FC[i], row, SS[i])
    metrics_accumulate_kernel(ACC[i], row)
    if log_every > 0 and k % log_every == 0:
        r = k // log_every
        if r < LOG.shape[1]:
            LOG[i, r, :] = row
    return code


@njit
def tick_pre_kernel(k, T, active, status, MT, SP, SS, ZB, PP, PS, CP, CS, MEAS, INFO, act, ctrl, xfrc):
    """Tick k up to the physics for every active sim; status[i] = E_* (E_HOOK/E_REFILL: Python
    must finish sim i's tick). Returns the number of sims that need Python."""
    n = 0
    for i in range(active.shape[0]):
        if active[i]:
            status[i] = _pre_one(i, k, T, MT, SP, SS, ZB, PP, PS, CP, CS, MEAS, INFO, act, ctrl, xfrc)
            if status[i] != E_OK:
                n += 1
    return n


@njit
def tick_post_kernel(k, T, active, status, PP, PS, CS, INFO, FC, ACC, LOG, log_every, qpos, qvel, mocap, warn,
                     warn0, row, SS):
    """After the physics of tick k for every active sim; status[i] = E_DIVERGED for a sim whose
    state diverged. Returns the number of diverged sims."""
    n = 0
    for i in range(active.shape[0]):
        if active[i]:
            status[i] = _post_one(i, k, T, PP, PS, CS, INFO, FC, ACC, LOG, log_every, qpos, qvel, mocap, warn,
                                  warn0, row, SS)
            if status[i] != E_OK:
                n += 1
    return n


@njit
def run_single_kernel(step, mp, dp, nsub, k0, k1, T, MT, SP, SS, ZB, PP, PS, CP, CS, MEAS, INFO, FC, ACC, LOG,
                      log_every, act, ctrl, xfrc, qpos, qvel, mocap, warn, warn0, row, out):
    """Ticks k0 .. k1 - 1 of one sim (row 0 of the arrays) entirely compiled, the physics through
    MuJoCo's C mj_step (``step``, ucat_twin.plant.mjc) on the model/data at mp/dp. Stops early at
    a tick that needs Python (before its physics) or after a divergence; out = [next tick, code]."""
    k = k0
    while k < k1:
        code = _pre_one(0, k, T, MT, SP, SS, ZB, PP, PS, CP, CS, MEAS, INFO, act, ctrl, xfrc)
        if code != E_OK:
            out[0], out[1] = k, code
            return
        for _ in range(nsub):
            step(mp, dp)
        code = _post_one(0, k, T, PP, PS, CS, INFO, FC, ACC, LOG, log_every, qpos, qvel, mocap, warn, warn0, row, SS)
        k += 1
        if code != E_OK:
            out[0], out[1] = k, code
            return
    out[0], out[1] = k, E_OK


# ---------------------------------------------------------- split ticks (external-action input)
# The same tick as _pre_one + _post_one, cut where an external command enters (the Gymnasium
# environments, ucat_twin.envs): observe (sensors, guidance: the measurement and reference the
# agent sees), act (the buffer's command, ucat_twin.control.controller.EXTERNAL_INPUT, through the
# allocation and filters; fin drive), physics, post. Each sim has its own tick K[i] (its episode's).
@njit
def observe_one(i, k, T, MT, SP, SS, ZB, PS, CP, CS, MEAS, INFO):
    """Tick k of sim i up to its command: sensors (once per tick) and controller_begin_kernel."""
    st = _measure_one(i, k, T, MT, SP, SS, ZB, PS, MEAS)
    if st != E_OK:
        return st
    st = controller_begin_kernel(CP[i], CS[i], k * T, MEAS[i], INFO[i])
    if st != ST_OK:
        return E_HOOK + st
    return E_OK


@njit
def act_kernel(K, active, status, PP, PS, CP, CS, INFO, act, ctrl, xfrc):
    """The command stage of tick K[i] for every active sim (its buffer, allocation, filters, fin
    drive); status[i] = E_HOOK + the controller's status where Python must finish. Returns how many."""
    n = 0
    for i in range(active.shape[0]):
        if active[i]:
            st = controller_command_kernel(CP[i], CS[i], INFO[i])
            if st != ST_OK:
                status[i] = E_HOOK + st
                n += 1
                continue
            pk.plant_pre_kernel(PP[i], PS[i], K[i], INFO[i, I_AMP_F:I_AMP_F + 4], INFO[i, I_ZERO_F:I_ZERO_F + 4],
                                act[i], ctrl[i], xfrc[i])
            status[i] = E_OK
    return n


# ------------------------------------------------------------------------------------ engine
def _due_tick(time: float, T: float) -> int:
    """The first tick k whose start time k T is >= time - 1e-9 (a fault at time acts from it)."""
    k = max(0, int(math.floor(time / T)) - 1)
    while not time <= k * T + 1e-9:
        k += 1
    return k


class Engine:
    """N scenarios stepped in lockstep (see the module docstring).

    ``scenarios``: the sims' scenarios; ``parameters``: None, or one ucat_twin.core.paramsets
    ParameterSet (or None) per sim, replacing the scenario's named set; ``log``: "full",
    "decimated" (every ``decimate``-th row) or "none" (metrics only); ``nthread``: MuJoCo batch
    threads (N > 1); ``scene``: False for the robot alone; ``twins``/``controllers``: prebuilt
    objects for a batch of one (Simulation's arguments).
    """

    def __init__(self, scenarios, *, parameters=None, log: str = "full", decimate: int = DEFAULT_DECIMATE,
                 nthread: int = 1, scene: bool = True, twins=None, controllers=None):
        self.scenarios = list(scenarios)
        n = len(self.scenarios)
        if n < 1:
            raise ConfigError("an engine needs at least one scenario")
        self.log_mode, self.decimate = check_log_mode(log, decimate)
        self._scene = scene
        if parameters is None:
            parameters = [None] * n
        parameters = list(parameters)
        if len(parameters) != n:
            raise ConfigError(f"parameters: {len(parameters)} sets for {n} scenarios")
        s0 = self.scenarios[0]
        self.T = float(s0.sim.control_period)
        for sc in self.scenarios[1:]:
            if sc.sim.control_period != s0.sim.control_period or sc.sim.timestep != s0.sim.timestep:
                raise ConfigError(
                    f"scenario {sc.name!r}: sim.control_period/timestep {sc.sim.control_period}/{sc.sim.timestep} s "
                    f"differ from {s0.name!r}'s {s0.sim.control_period}/{s0.sim.timestep} s; a lockstep batch "
                    "needs one control period and time step")
        self.n = n
        self.n_ticks = np.array([int(round(sc.duration / self.T)) for sc in self.scenarios], dtype=np.int64)

        # the twins (one shared compiled model for a batch) and the controllers
        self.batched = n > 1
        if twins is None:
            twins = []
            shared = None
            for sc, pset in zip(self.scenarios, parameters):
                tw = build_twin(sc, scene=scene, parameters=pset, model=shared)
                if self.batched:
                    if shared is None:
                        shared = tw.model
                    elif tw.model_key != twins[0].model_key:
                        raise ConfigError(
                            f"scenario {sc.name!r}: its plant model differs from {self.scenarios[0].name!r}'s "
                            "(parameters, net buoyancy, time step, scene or model file); one engine steps one model")
                    tw.capture_state()  # its initial MuJoCo state, taken with its own current
                twins.append(tw)
        if controllers is None:
            controllers = [build_controller(sc) for sc in self.scenarios]
        self.twins, self.controllers = list(twins), list(controllers)

        # the stacked rows; each object adopts its views
        tw0 = self.twins[0]
        self.PP = np.zeros((n, tw0.params.size))
        self.PS = np.zeros((n, tw0.state.size))
        self.SP = np.zeros((n, tw0.sensors.params.size))
        self.SS = np.zeros((n, tw0.sensors.state.size))
        self.ZB = np.zeros((n, tw0.sensors.z_buf.size))
        self.CP = np.zeros((n, CP_SIZE))
        self.CS = np.zeros((n, CS_SIZE))
        self.INFO = np.zeros((n, I_SIZE))
        self.MEAS = np.zeros((n, M_SIZE))
        self.ACC = np.zeros((n, MA_SIZE))
        self.FC = np.zeros((n, 4))
        self.MT = np.full(n, -1, dtype=np.int64)
        for i, (tw, c) in enumerate(zip(self.twins, self.controllers)):
            tw.adopt(self.PP[i], self.PS[i])
            tw.sensors.adopt(self.SP[i], self.SS[i], self.ZB[i])
            c.adopt(self.CP[i], self.CS[i], self.INFO[i])
            meas = tw.measure()  # tick 0's measurement: the controller starts from it and tick 0 uses it
            c.reset(meas)
            self.MEAS[i] = measurement_row(meas)
            self.MT[i] = tw._tick
            self._fault_codes(i)
        for i in range(n):
            metrics_reset_kernel(self.ACC[i])
        max_ticks = int(self.n_ticks.max())
        if self.log_mode == "none":
            self.log_every, rows = 0, 1
        else:
            self.log_every = 1 if self.log_mode == "full" else self.decimate
            rows = (max_ticks + self.log_every - 1) // self.log_every + 1
        self.LOG = np.zeros((n, rows, rl.L_SIZE))
        self.status = np.zeros(n, dtype=np.int64)
        self.active = self.n_ticks > 0
        self.ticks_done = np.zeros(n, dtype=np.int64)
        self.errors: list[PhysicsError | None] = [None] * n
        self.tick_count = 0
        self.refused: list[list] = [[] for _ in range(n)]
        self._schedule = self._fault_schedule()
        self._camera_sims = [i for i, sc in enumerate(self.scenarios) if sc.sensors.position_source == "camera"]
        if self._camera_sims:
            nthread = 1  # the camera's GL context lives in the calling thread: one lane
        self._setup_physics(nthread)
        self.cameras: dict[int, object] = {}
        self.camera_fixes: dict[int, list] = {i: [] for i in self._camera_sims}
        """Per camera sim, per fix: (t_image, n_markers, reproj_px, horizontal error against the truth in m)."""
        self.camera_rejected: dict[int, int] = {i: 0 for i in self._camera_sims}
        """Per camera sim, the frames whose fix the camera rejected (ucat_twin.plant.camera.REPROJ_REJECT_PX)."""
        for i in self._camera_sims:  # the frame at t = 0 (tick 0's measurement is taken above)
            self._camera_frame(i, 0)

    # -- physics backends --------------------------------------------------------------------
    def _setup_physics(self, nthread: int) -> None:
        n = self.n
        tw0 = self.twins[0]
        self.nsub = tw0.n_substeps
        if isinstance(nthread, bool) or not isinstance(nthread, (int, np.integer)) or nthread < 1:
            raise ConfigError(f"nthread = {nthread!r} is invalid; allowed: an integer >= 1")
        if not self.batched:
            self.lanes = [_Lane(0, 1, data=tw0.data)]
            self._ptrs = pointers(tw0.model, tw0.data)
        else:
            # nthread lanes of contiguous sims, each its own one-thread Batch: a lane's kernels and
            # physics run in its own Python thread (both release the GIL), so the per-sim kernels
            # run on every core, not only MuJoCo's physics
            bounds = np.linspace(0, n, min(int(nthread), n) + 1).round().astype(int)
            self.lanes = [_Lane(int(a), int(b), model=tw0.model, twins=self.twins[a:b])
                          for a, b in zip(bounds[:-1], bounds[1:])]
        lane = self.lanes[0]
        if len(self.lanes) == 1:  # the arrays of the one lane, by their engine names
            self.qpos, self.qvel, self.act, self.ctrl = lane.qpos, lane.qvel, lane.act, lane.ctrl
            self.xfrc, self.mocap, self.warn, self.warn0 = lane.xfrc, lane.mocap, lane.warn, lane.warn0

    def get_data(self, i: int) -> mujoco.MjData:
        """Sim i's MuJoCo state as an MjData (for rendering one sim of a batch)."""
        if not self.batched:
            return self.twins[0].data
        lane = self._lane_of(i)
        d = lane.batch.get_data(i - lane.a)
        mujoco.mj_forward(lane.batch.get_model(i - lane.a), d)
        return d

    # -- the camera in the loop (position_source = "camera") -------------------------------------
    def camera(self, i: int):
        """Sim i's onboard camera (ucat_twin.plant.camera.CameraSensor), made on first use."""
        cam = self.cameras.get(i)
        if cam is None:
            from ucat_twin.sim.build import build_camera

            cam = self.cameras[i] = build_camera(self.scenarios[i], self.twins[i].model)
        return cam

    def serve_sensors(self, i: int, k: int, status: int) -> None:
        """What a kernel's E_REFILL or E_CAMERA (SENSOR_REQUESTS) for sim i at tick k asks of
        Python: top up the sim's normals, or take its camera frame; the caller then calls again."""
        if status == E_REFILL:
            self.twins[i].sensors.refill()
        else:
            self._camera_frame(i, k)

    def _camera_frame(self, i: int, k: int) -> None:
        """The frame due at tick k of sim i: render its state (time k T), detect, queue the fix
        with its ready time and its error against the true pose (the estimator fuses it when it is
        due); the next frame one period later."""
        t = k * self.T
        es = self.SS[i, SS_EST:SS_EST + est.EST_S_SIZE]
        period = float(self.scenarios[i].sensors.fix_period)
        es[est.ES_NEXT_FRAME] = period * (math.floor((t + 1e-9) / period) + 1)  # frames at j / rate, no drift
        es[est.ES_FRAMES] += 1.0
        fix = self.camera(i).fix(self.get_data(i), t)
        self.camera_rejected[i] = int(self.camera(i).rejected)
        if fix is not None:
            eta = self.PS[i, pk.PS_ETA:pk.PS_ETA + 2]  # the true pose at the image's time
            est.push_fix_kernel(es, float(fix.t_image), float(fix.t_ready), float(fix.x), float(fix.y),
                                float(fix.x) - float(eta[0]), float(fix.y) - float(eta[1]))
            ex, ey = float(fix.x) - float(eta[0]), float(fix.y) - float(eta[1])
            self.camera_fixes[i].append((float(fix.t_image), int(fix.n_markers), float(fix.reproj_px),
                                         math.hypot(ex, ey)))

    def close(self) -> None:
        """Free the cameras' GL contexts (a run without a camera holds none)."""
        for cam in self.cameras.values():
            cam.close()
        self.cameras.clear()

    def _lane_of(self, i: int) -> "_Lane":
        for lane in self.lanes:
            if lane.a <= i < lane.b:
                return lane
        raise IndexError(i)

    # -- faults --------------------------------------------------------------------------------
    def _fault_schedule(self) -> dict[int, list[tuple[int, object]]]:
        sched: dict[int, list] = {}
        for i, sc in enumerate(self.scenarios):
            for f in sorted(sc.faults, key=lambda f: f.time):  # stable: equal times keep the file's order
                sched.setdefault(_due_tick(f.time, self.T), []).append((i, f))
        return sched

    def fail(self, i: int, fault, tick: int | None = None) -> None:
        """Fail a fin of sim i now (at the start of ``tick``, default the engine's): the controller
        first (it may refuse: FaultRefused, nothing changes), the twin second, so that the two
        always agree."""
        tw = self.twins[i]
        k = self.tick_count if tick is None else tick
        self.controllers[i].notify_fault(fault, k * self.T)
        tw.inject_fault(fault)
        self._fault_codes(i)

    def heal(self, i: int, fin: str | None = None) -> None:
        self.controllers[i].heal(fin)
        self.twins[i].heal(fin)
        self._fault_codes(i)

    def _fault_codes(self, i: int) -> None:
        """Sim i's log fault_F codes (FC row) from its twin's faults."""
        faults = self.twins[i].faults
        self.FC[i, :] = [FAULT_CODE[faults.get(f)] for f in FIN_NAMES]

    def _apply_due_faults(self, k: int, a: int = 0, b: int | None = None) -> None:
        """The scheduled faults of tick k for sims a .. b - 1 (default all)."""
        from ucat_twin.control.controller import FaultRefused

        b = self.n if b is None else b
        for i, f in self._schedule.get(k, ()):
            if not (a <= i < b) or not self.active[i]:
                continue
            try:
                self.fail(i, f.spec, k)
            except FaultRefused as err:
                self.refused[i].append((k * self.T, f.spec, str(err)))

    def _next_event(self, k: int) -> int:
        later = [t for t in self._schedule if t > k]
        return min(later) if later else int(self.n_ticks.max())

    # -- stepping ------------------------------------------------------------------------------
    def _hooks(self, k: int, lane: "_Lane") -> None:
        """Finish, in Python, the ticks of a lane's sims that the pre kernel handed back (noise
        refills, Python laws, LPs), then their fin drive."""
        t = k * self.T
        a, b = lane.a, lane.b
        for j in np.flatnonzero(self.active[a:b] & (self.status[a:b] != E_OK)):
            i = a + int(j)
            st = int(self.status[i])
            while st in SENSOR_REQUESTS:
                self.serve_sensors(i, k, st)
                st = _pre_single(self, lane, i, k)
            if st >= E_HOOK:
                self.controllers[i].finish_step(st - E_HOOK, t, self.MEAS[i])
                pk.plant_pre_kernel(self.PP[i], self.PS[i], k, self.INFO[i, I_AMP_F:I_AMP_F + 4],
                                    self.INFO[i, I_ZERO_F:I_ZERO_F + 4], lane.act[j], lane.ctrl[j], lane.xfrc[j])
            self.status[i] = E_OK

    def _diverged(self, i: int, k: int, lane: "_Lane") -> None:
        t = (k + 1) * self.T
        j = i - lane.a
        arrays = [("qpos", lane.qpos[j]), ("qvel", lane.qvel[j])]
        if not self.batched:
            arrays.append(("qacc", self.twins[0].data.qacc))
        self.errors[i] = divergence_error(t, arrays, lane.warn[j], lane.warn0[j])
        self.active[i] = False

    def _lane_tick(self, lane: "_Lane", k: int) -> None:
        """Tick k of one lane's active sims: faults, pre kernel, hooks, physics, post kernel."""
        a, b = lane.a, lane.b
        self._apply_due_faults(k, a, b)
        act = self.active[a:b]
        if not act.any():
            return
        if tick_pre_kernel(k, self.T, act, self.status[a:b], self.MT[a:b], self.SP[a:b], self.SS[a:b], self.ZB[a:b],
                           self.PP[a:b], self.PS[a:b], self.CP[a:b], self.CS[a:b], self.MEAS[a:b], self.INFO[a:b],
                           lane.act, lane.ctrl, lane.xfrc):
            self._hooks(k, lane)
        self._lane_finish(lane, k)

    def _lane_finish(self, lane: "_Lane", k: int) -> None:
        """The rest of tick k of a lane whose pre stage is done: physics, post kernel, counts."""
        a, b = lane.a, lane.b
        act, st = self.active[a:b], self.status[a:b]
        if lane.batch is not None:
            lane.batch.step(None if act.all() else np.flatnonzero(act), nstep=self.nsub)
        else:
            tw = self.twins[0]
            mujoco.mj_step(tw.model, tw.data, nstep=self.nsub)
        n_div = tick_post_kernel(k, self.T, act, st, self.PP[a:b], self.PS[a:b], self.CS[a:b], self.INFO[a:b],
                                 self.FC[a:b], self.ACC[a:b], self.LOG[a:b], self.log_every, lane.qpos, lane.qvel,
                                 lane.mocap, lane.warn, lane.warn0, lane.row, self.SS[a:b])
        done = self.ticks_done[a:b]
        done[act] += 1
        if n_div:
            for j in np.flatnonzero(act & (st == E_DIVERGED)):
                self._diverged(a + int(j), k, lane)
        act &= done < self.n_ticks[a:b]

    def tick(self) -> None:
        """One control period for every active sim (tick by tick, with Python between stages)."""
        k = self.tick_count
        for lane in self.lanes:
            self._lane_tick(lane, k)
        self.tick_count = k + 1

    def _run_lanes(self, k_end: int) -> None:
        """Ticks up to k_end of a batch, each lane in its own thread (lanes share no sim)."""
        import threading

        k0 = self.tick_count
        errors: list[BaseException] = []

        def work(lane):
            try:
                for k in range(k0, k_end):
                    self._lane_tick(lane, k)
            except BaseException as err:  # re-raised in the calling thread
                errors.append(err)

        threads = [threading.Thread(target=work, args=(lane,), daemon=True) for lane in self.lanes[1:]]
        for th in threads:
            th.start()
        work(self.lanes[0])
        for th in threads:
            th.join()
        if errors:
            raise errors[0]
        self.tick_count = k_end

    def run_until(self, k_end: int) -> None:
        """Step to tick k_end (or until every sim is done); a batch of one runs compiled between
        events (module docstring)."""
        while self.tick_count < k_end and self.active.any():
            if self.batched and len(self.lanes) > 1:
                # in stretches of LANE_TICKS, so that the calling thread sees signals promptly
                self._run_lanes(min(k_end, self.tick_count + LANE_TICKS))
                continue
            if self.batched or MJ_STEP is None:
                self.tick()
                continue
            k = self.tick_count
            self._apply_due_faults(k)
            if not self.active[0]:
                break
            stop = min(k_end, self._next_event(k), int(self.n_ticks[0]))
            if stop <= k:
                stop = k + 1
            out = np.zeros(2, dtype=np.int64)
            ln = self.lanes[0]
            run_single_kernel(MJ_STEP, *self._ptrs, self.nsub, k, stop, self.T, self.MT, self.SP, self.SS, self.ZB, self.PP,
                              self.PS, self.CP, self.CS, self.MEAS, self.INFO, self.FC, self.ACC, self.LOG,
                              self.log_every, ln.act, ln.ctrl, ln.xfrc, ln.qpos, ln.qvel, ln.mocap,
                              ln.warn, ln.warn0, ln.row, out)
            k_next, code = int(out[0]), int(out[1])
            self.ticks_done[0] += k_next - k
            self.tick_count = k_next
            if code == E_DIVERGED:
                self._diverged(0, k_next - 1, self.lanes[0])
            elif code != E_OK:  # a tick that needs Python: do it the slow way (same kernels)
                self.status[0] = code
                self._finish_slow_tick(k_next)
            self.active &= self.ticks_done < self.n_ticks

    def _finish_slow_tick(self, k: int) -> None:
        """Tick k of the batch of one, whose pre stage stopped for Python (faults were applied)."""
        self._hooks(k, self.lanes[0])
        self._lane_finish(self.lanes[0], k)
        self.tick_count = k + 1

    def run(self) -> None:
        self.run_until(int(self.n_ticks.max()))

    def restart(self, i: int, scenario, parameters=None) -> None:
        """Start sim i afresh at its tick 0 from ``scenario`` (a new twin on the engine's compiled
        model and a new controller), the other sims untouched: an environment resetting one sim of
        a batch (ucat_twin.envs). The scenario must share the engine's model and periods; its
        [[faults]] are not scheduled (the caller fails fins with :meth:`fail`); the command mode
        is back to "law"."""
        sc = scenario
        if sc.sim.control_period != self.scenarios[0].sim.control_period or sc.sim.timestep != self.scenarios[0].sim.timestep:
            raise ConfigError(f"scenario {sc.name!r}: its control period/time step differ from the engine's")
        if (sc.sensors.position_source == "camera") != (i in self.camera_fixes):
            raise ConfigError(f"scenario {sc.name!r}: position_source = {sc.sensors.position_source!r} differs from "
                              f"sim {i}'s; a restart keeps whether a sim has a camera")
        self.twins[i].heal()  # a batch of one: the old twin's faults are in the model's own fields
        tw0 = self.twins[0]
        tw = build_twin(sc, scene=self._scene, parameters=parameters, model=tw0.model)
        if tw.model_key != tw0.model_key:
            raise ConfigError(f"scenario {sc.name!r}: its plant model differs from the engine's; one engine steps one model")
        c = build_controller(sc)
        lane = self._lane_of(i)
        j = i - lane.a
        self.scenarios[i], self.twins[i], self.controllers[i] = sc, tw, c
        if self.batched:
            tw.capture_state()
            lane.batch.state[j] = tw.release_state()
            tw.bind_model_fields(*(f[j] for f in lane.fields))
        else:
            self._setup_physics(1)  # the new twin's own MjData
        tw.adopt(self.PP[i], self.PS[i])
        tw.sensors.adopt(self.SP[i], self.SS[i], self.ZB[i])
        c.adopt(self.CP[i], self.CS[i], self.INFO[i])
        meas = tw.measure()
        c.reset(meas)
        self.MEAS[i] = measurement_row(meas)
        self.MT[i] = tw._tick
        self._fault_codes(i)
        metrics_reset_kernel(self.ACC[i])
        self.n_ticks[i] = int(round(sc.duration / self.T))
        self.ticks_done[i] = 0
        self.active[i] = self.n_ticks[i] > 0
        self.errors[i] = None
        self.refused[i] = []
        self.status[i] = E_OK
        lane.warn0[j] = lane.warn[j]
        if i in self.camera_fixes:  # a camera sim: its fixes start afresh, with the frame at t = 0
            self.camera_fixes[i] = []
            self._camera_frame(i, 0)

    # -- the external-action input (ucat_twin.control.controller.EXTERNAL_INPUT) ----------------
    def set_command_mode(self, mode: str, sims=None) -> None:
        """Where the command of sims ``sims`` (default all) comes from: "law", "wrench" or "fins"."""
        if mode not in CMD_MODES:
            raise ConfigError(f"command mode = {mode!r} is invalid; allowed: {', '.join(CMD_MODES)}")
        self.CP[slice(None) if sims is None else sims, CP_CMD_MODE] = float(CMD_MODES.index(mode))

    def command(self, values, sims=None) -> None:
        """Write the external command buffer of sims ``sims`` (default all; one row each): (n, 6) body
        wrenches (N, N m; mode "wrench") or (n, 8) fin amplitudes then zero-directions (rad; mode
        "fins"). Refused (ConfigError, nothing written) unless finite and of one of these shapes."""
        v = np.asarray(values, dtype=float)
        idx = slice(None) if sims is None else sims
        n = self.CS[idx].shape[0]
        if v.ndim != 2 or v.shape[0] != n or v.shape[1] not in (6, 8):
            raise ConfigError(f"command of shape {v.shape} is invalid; allowed: ({n}, 6) wrenches or ({n}, 8) fin commands")
        if not np.isfinite(v).all():
            bad = v[~np.isfinite(v)][0]
            raise ConfigError(f"command value {bad} is invalid; allowed: finite numbers")
        self.CS[idx, CS_EXT:CS_EXT + v.shape[1]] = v

    # -- results -------------------------------------------------------------------------------
    def log(self, i: int) -> "rl.RunLog":
        """Sim i's log (rows so far; decimated or empty per the log mode)."""
        if self.log_mode == "none":
            return rl.RunLog.over(self.LOG[i, :0])
        rows = (int(self.ticks_done[i]) + self.log_every - 1) // self.log_every
        return rl.RunLog.over(self.LOG[i, :rows], n=rows)

    def metrics(self, i: int) -> dict:
        from ucat_twin.sim.metrics import metrics_from_acc

        m = metrics_from_acc(self.ACC[i], self.scenarios[i], error=self.errors[i], ticks=int(self.ticks_done[i]))
        m["detected"] = {k: float(v) for k, v in self.controllers[i].detected.items()}
        sp = self.scenarios[i].sensors
        if sp.estimator:  # the fixes' error and the estimate's (ucat_twin.plant.estimator)
            es = self.SS[i, SS_EST:SS_EST + est.EST_S_SIZE]
            m["fix_error"] = est.fix_error_summary(es)
            recs = self.camera_fixes.get(i)
            if recs:  # the camera's fixes: markers matched and reprojection error
                m["fix_error"]["markers_mean"] = float(np.mean([r[1] for r in recs]))
                m["fix_error"]["markers_min"] = int(min(r[1] for r in recs))
                m["fix_error"]["reproj_px_mean"] = float(np.mean([r[2] for r in recs]))
            if i in self.camera_rejected:  # fixes the camera's reprojection rule rejected
                m["fix_error"]["rejected"] = int(self.camera_rejected[i])
            m["estimator"] = {"position_source": sp.position_source, "velocity_source": sp.velocity_source,
                              **est.estimate_error_summary(es)}
        return m


def _pre_single(engine: Engine, lane: "_Lane", i: int, k: int) -> int:
    """Tick k of sim i (of ``lane``) up to the physics (after a noise refill)."""
    e, a, b = engine, lane.a, lane.b
    return int(_pre_one(i - a, k, e.T, e.MT[a:b], e.SP[a:b], e.SS[a:b], e.ZB[a:b], e.PP[a:b], e.PS[a:b], e.CP[a:b],
                        e.CS[a:b], e.MEAS[a:b], e.INFO[a:b], lane.act, lane.ctrl, lane.xfrc))


class _Lane:
    """Sims a .. b - 1 of an engine with their physics: the twin's own MjData (a batch of one) or
    a one-thread mujoco.batch.Batch over the shared model, whose expanded servo gains and wind
    the lane's twins write (faults, current); the arrays are (b - a, ...) views."""

    def __init__(self, a: int, b: int, *, data: mujoco.MjData | None = None, model=None, twins=()):
        self.a, self.b = a, b
        self.row = np.zeros(rl.L_SIZE)  # the post kernel's scratch log row (one per lane: threads)
        if data is not None:
            self.batch = None
            self.qpos, self.qvel, self.act, self.ctrl = (x.reshape(1, -1) for x in (data.qpos, data.qvel, data.act, data.ctrl))
            self.xfrc = data.xfrc_applied.reshape(1, *data.xfrc_applied.shape)
            self.mocap = data.mocap_pos.reshape(1, *data.mocap_pos.shape)
            self.warn = data.warning.number.reshape(1, -1)
        else:
            from mujoco.batch import Batch

            bt = Batch(model, nsim=b - a, nthread=1)
            self.batch = bt
            gain, bias, wind = bt.expand("actuator_gainprm"), bt.expand("actuator_biasprm"), bt.expand("opt.wind")
            for j, tw in enumerate(twins):
                bt.state[j] = tw.release_state()
                tw.bind_model_fields(gain[j], bias[j], wind[j])  # faults and current write the sim's own fields
            self.qpos, self.qvel, self.act, self.ctrl = (bt.bind(f) for f in ("qpos", "qvel", "act", "ctrl"))
            self.xfrc, self.mocap = bt.bind("xfrc_applied"), bt.bind("mocap_pos")
            self.warn = bt.warning[:, :, 1]  # mjWarningStat = {lastinfo, number}: the counters, a live view
            self.fields = (gain, bias, wind)  # the per-sim model fields (Engine.restart binds a new twin to them)
        self.warn0 = self.warn.copy()


__all__ = ["Engine", "LOG_MODES", "DEFAULT_DECIMATE", "FAULT_CODE", "check_log_mode", "tick_pre_kernel", "tick_post_kernel",
           "run_single_kernel", "observe_one", "act_kernel"]
