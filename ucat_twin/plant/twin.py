"""The physical U-CAT in MuJoCo: fin drive (Eq. 4), drag-model thrust from the realised fin motion,
added mass, buoyancy, faults, water current and sensors.

One control tick (``advance``) = ``n_substeps`` physics steps run in C by one ``mj_step(nstep=n)``
call; everything in Python happens once per tick (10 ms), never per physics step.

Fin drive (Eq. 4, phi_i(t) = A_i sin(omega t) + zero-direction_i): each hinge has an integrator
servo whose activation is the angle set-point and whose ctrl is the set-point's rate, plus a
velocity servo fed the same rate (velocity feed-forward). At the start of a tick the activation
is set to phi_i(t) and the rate to (phi_i(t + T) - phi_i(t)) / T, so inside the tick the set-point
runs along the chord of the sine (error <= A (omega T)^2 / 8 = 2.4 mrad at A = 1.2 rad). The servo
torque is limited (FinParams.servo_torque_max) like a real motor's.

Thrust (the drag model that Eq. 32 inverts, f = 2 C_d rho S_f (r_c omega)^2 (1 - cos A)): the hinge
angle is sampled at the end of every tick; over the last cycle (2 pi / omega = 0.5 s = 50 ticks) a
lock-in projection on sin and cos at omega gives the realised amplitude and the mean gives the
realised zero-direction. Each fin's thrust f_i = K (1 - cos A_meas,i) x effectiveness_i acts along
d_i(mean angle) (Eq. 5's direction) at the fin's hinge point on the hull, constant over the next
tick. A fin that does not oscillate (stuck, idle) gives no thrust without any special case.
MuJoCo's ellipsoid fluid model acting on the flapping blades adds the oscillating side forces that
the paper calls non-modelled (their cycle mean is about 1% of the thrust: tests/test_twin_fins.py)
and, with the body moving, the blades' damping: with the derived set's normal-force blades
(ucat_twin.core.paramsets.blade_fluid_coef) that is where the fall of thrust with inflow comes from
(tests/test_twin_rig.py); the thrust law has no inflow term, so the effect is counted once.

Added mass, M_A = diag(X_udot, Y_vdot, Z_wdot, K_pdot, M_qdot, N_rdot) (magnitudes) in the body
frame, so that the twin obeys Fossen's M_A nu_r' + C_A(nu_r) nu_r:

* the hull's six dofs are a ball joint (body-frame angular velocity) followed by three slides
  along the hull's own axes, under a mocap "anchor". After every tick the twin moves the anchor
  to the hull and zeroes the slides (the physical state is unchanged), so the translational
  dofs always start a tick at zero, along the body axes. Then M_A is the dofs' armature: constant,
  diagonal, implicit in MuJoCo's mass matrix, and therefore stable however large it is against
  the 19 kg hull (149 kg in heave). (An explicit added-mass force from the previous acceleration
  iterates with factor M_A / m = 7.8 in heave and diverges; a free joint's translational dofs are
  world-frame, where the added mass R M_A R^T is a full, attitude-dependent matrix that armature
  cannot hold.) Within a tick the slides move at most |v| T (3 mm at 0.3 m/s), which is the only
  approximation (relative error of order |omega| T);
* armature contributes no velocity terms. Fossen's C_A(nu_r) nu_r comes from MuJoCo's ellipsoid
  model on the hull with the reference added mass written into its virtual masses
  (ucat_twin.plant.mjcf.apply_model_overrides), in C at every step. The armature of a rotating slide
  gives -M_A s'' = -M_A (nu' - omega x nu) instead of -M_A nu_r'; the difference, the frame term
  -M_A (omega x (nu + c_b)) (c_b = the current in the body frame), is a velocity-dependent force
  applied once per tick, extrapolated from the last two ticks to the tick's middle (it is
  gyroscopic in size, |omega| T ~ 0.01 per tick, so holding it for a tick is stable).
  tests/test_twin_hydro.py checks the whole against Fossen's 6-DOF equations integrated by SciPy.

Buoyancy: a 1 g carrier body at the centre of buoyancy (hull.bg above the centre of gravity)
with gravcomp lifting the hull's weight plus hull.net_buoyancy; the fins are neutral
(gravcomp 1). So the net force is net_buoyancy up and the restoring moment is B' bg sin(angle),
B' = weight less the fins' + net_buoyancy (the fins are neutral by themselves), computed by
MuJoCo at every step. There is no free surface: above z = 0 nothing changes.

Faults: ``dead`` zeroes the fin's servo gains (the fin hangs free; the drag model, which is the
thrust of a driven fin, gives it none: a limp blade swung by the rocking hull meets only MuJoCo's
fluid forces), ``stuck`` holds the fin at the angle it had (set-point frozen, rate 0: a high-gain
hold; no oscillation, so no thrust), ``partial`` multiplies its thrust by an effectiveness in (0, 1).

Frames: every conversion goes through :mod:`ucat_twin.core.frames` (NED/Fossen <-> MuJoCo z-up).
"""

from __future__ import annotations

import math
from pathlib import Path

import mujoco
import numpy as np

from ucat_twin.plant import mjc as _mjc  # noqa: F401  (routes MuJoCo's warnings: plant/mjc.py)
from ucat_twin.plant import mjcf as mdl
from ucat_twin.core.errors import ConfigError, PhysicsError
from ucat_twin.core.frames import pose_to_mj, vec_to_ned, world_ned_to_mj
from ucat_twin.core.constants import FAULT_KINDS
from ucat_twin.core.faults import FAULT_TABLE, fault_kind
from ucat_twin.core.layout import adopt_rows
from ucat_twin.core.types import FaultSpec, FinCommand, Measurement, TrueState
from ucat_twin.core.params import FIN_NAMES, FinParams, HullParams, SimParams, WaterParams, fin_index, thrust_constant
from ucat_twin.plant.kernels import (
    DIVERGED_NONFINITE, PLANT_MAX_WINDOW, PLANT_P, PLANT_P_SIZE, PLANT_S, PLANT_S_SIZE, PP_ANCHOR_QUAT,
    PP_CURRENT, PP_EXTERNAL, PP_HAS_CURRENT, PP_HAS_EXTERNAL, PS_AMP, PS_AMP_REAL, PS_EFF, PS_ETA, PS_FIN,
    PS_MEAN_REAL, PS_NU, PS_RING, PS_STUCK, PS_STUCK_ANGLE, PS_THRUST, PS_THRUST_BODY, PS_TICK, PS_ZERO,
    diverged_one_kernel, plant_post_kernel, plant_pre_kernel, plant_state_kernel,
)
from ucat_twin.plant.sensors import SensorModel, SensorParams

DEFAULT_ETA0 = np.array([0.0, 0.0, 0.3, 0.0, 0.0, 0.0])
"""Initial pose without the pool (NED: 0.3 m deep, the paper's z_p); with the pool the scene's
recommended start is used (ucat_twin.plant.scene.POOL_START_NED)."""

_WARNING_NAMES = [
    name
    for name, _ in sorted(
        ((n, int(getattr(mujoco.mjtWarning, n))) for n in dir(mujoco.mjtWarning) if n.startswith("mjWARN_")),
        key=lambda p: p[1],
    )
]


def _finite_vector(name: str, value, n: int) -> np.ndarray:
    try:
        v = np.asarray(value, dtype=float).reshape(n)
    except (TypeError, ValueError):
        raise ConfigError(f"{name}={value!r} is invalid; allowed: {n} finite numbers") from None
    if not np.all(np.isfinite(v)):
        raise ConfigError(f"{name}={value!r} is invalid; allowed: {n} finite numbers")
    return v


class Twin:
    """The physical robot: build from parameters, ``command`` Eq. 4 parameters, ``advance`` one
    control period, ``measure`` the sensors. Controllers never see ``model``/``data``.

    ``model`` and ``data`` are public for renderers and viewers, to read: the hull's pose is in
    ``data.xpos[hull_body_id]`` / ``data.xmat[hull_body_id]`` (its joints are not a free joint).

    The per-tick arithmetic is :mod:`ucat_twin.plant.kernels`' kernels over ``params`` (PLANT_P
    row: rewritten only by ``reset``, ``set_current``, ``set_external_wrench``) and ``state``
    (PLANT_S row); :meth:`adopt` moves both into given views (the engine's stacked rows).
    """

    def __init__(
        self,
        *,
        hull: HullParams = HullParams(),
        fin: FinParams = FinParams(),
        water: WaterParams = WaterParams(),
        sim: SimParams = SimParams(),
        sensors: SensorParams = SensorParams(),
        current=(0.0, 0.0, 0.0),
        seed: int = 0,
        eta0=None,
        scene: bool | str = True,
        model_path: str | Path | None = None,
        clamped: bool = False,
        model: mujoco.MjModel | None = None,
    ):
        """``scene``: True or "pool" (the pool), "open_water", or False (the robot alone);
        ``clamped=True`` holds the hull in its initial pose by a stiff weld to the anchor (a
        thrust-measuring rig, like a load cell): :meth:`rig_wrench_body` reads what the robot exerts.
        ``model``: a model compiled from the same arguments (:attr:`model_key`), shared with other
        twins of a lockstep batch (ucat_twin.sim.engine), which then gives each twin its own
        per-sim model fields (:meth:`bind_model_fields`)."""
        self.hull, self.fin, self.water, self.sim = hull, fin, water, sim
        self.n_substeps = self._check_periods(sim)
        self.control_period = float(sim.control_period)
        self.scene = bool(scene)
        self.clamped = bool(clamped)
        if not isinstance(sensors, SensorParams):
            raise ConfigError(f"sensors={sensors!r} is invalid; allowed: a SensorParams")
        if eta0 is None:
            if scene:
                from ucat_twin.plant.scene import POOL_START_NED

                eta0 = POOL_START_NED
            else:
                eta0 = DEFAULT_ETA0
        self._eta0 = _finite_vector("eta0", eta0, 6)
        key_args = dict(hull=hull, fin=fin, water=water, sim=sim, scene=scene, model_path=model_path, rig=clamped)
        self.model_key = mdl.model_key(**key_args)
        """What the model is compiled from (ucat_twin.plant.mjcf.model_key): twins with equal keys
        can share one compiled model."""
        self.model: mujoco.MjModel = mdl.compiled_model(**key_args) if model is None else model
        m = self.model
        # the model fields a fault or the current changes: the model's own, or the sim's expanded
        # fields of a lockstep batch (bind_model_fields)
        self._gainprm, self._biasprm, self._wind = m.actuator_gainprm, m.actuator_biasprm, m.opt.wind
        self.data: mujoco.MjData = mujoco.MjData(m)
        d = self.data

        # ids and addresses
        self.hull_body_id = m.body(mdl.HULL_BODY).id
        self.fin_body_ids = tuple(m.body(mdl.fin_body_name(n)).id for n in FIN_NAMES)
        self._mocap = int(m.body_mocapid[m.body(mdl.ANCHOR_BODY).id])
        ball = m.joint(mdl.ATTITUDE_JOINT).id
        slides = [m.joint(n).id for n in mdl.SLIDE_JOINTS]
        qb, vb = int(m.jnt_qposadr[ball]), int(m.jnt_dofadr[ball])
        qs = [int(m.jnt_qposadr[j]) for j in slides]
        vs = [int(m.jnt_dofadr[j]) for j in slides]
        if qs != [qb + 4, qb + 5, qb + 6] or vs != [vb + 3, vb + 4, vb + 5]:
            raise ConfigError("the hull's joints must be the ball joint followed by the three slides")
        self._ball_q, self._hull_v = slice(qb, qb + 4), slice(vb, vb + 6)
        hinge_q = [int(m.jnt_qposadr[m.joint(mdl.hinge_name(n)).id]) for n in FIN_NAMES]
        self._servo = np.array([m.actuator(mdl.servo_name(n)).id for n in FIN_NAMES])
        self._damper = np.array([m.actuator(mdl.damper_name(n)).id for n in FIN_NAMES])
        servo_act = np.array([m.actuator_actadr[i] for i in self._servo])
        if np.any(servo_act < 0):
            raise ConfigError("the fin servos must be stateful (integrator) actuators")
        self._gain0 = (m.actuator_gainprm[:, :3].copy(), m.actuator_biasprm[:, :3].copy())
        self._warnings = d.warning

        # thrust model and its estimator
        omega = float(fin.omega)
        n = max(2, int(round(2.0 * math.pi / omega / self.control_period)))
        if n > PLANT_MAX_WINDOW:
            raise ConfigError(
                f"fin.omega={omega} rad/s with sim.control_period={self.control_period} s gives a lock-in "
                f"window of {n} ticks; allowed: at most {PLANT_MAX_WINDOW} (2 pi / (omega x control_period))"
            )
        self._n_window = n
        periodic = abs(n * self.control_period * omega - 2.0 * math.pi) < 1e-9
        # ring slot j holds the sample taken at the end of tick k with k % N == j, time (k + 1) T
        ph = omega * (np.arange(n) + 1) * self.control_period
        basis = np.zeros((3, PLANT_MAX_WINDOW))
        basis[:, :n] = np.vstack([np.full(n, 1.0 / n), np.sin(ph) * (2.0 / n), np.cos(ph) * (2.0 / n)])
        self.params = PLANT_P.pack(
            omega=omega, tc=self.control_period, k_thrust=thrust_constant(fin, water), n_window=n,
            periodic=1.0 if periodic else 0.0,
            wrench=mdl.fin_wrench_matrix(fin).T,  # (8, 6): column c of the (6, 8) Fossen body map
            added_lin=np.asarray(hull.added_mass[:3], dtype=float),  # MuJoCo body = Fossen (diagonal)
            basis=basis, clamped=1.0 if self.clamped else 0.0, act_adr=servo_act, servo_id=self._servo,
            damper_id=self._damper, hinge_q=hinge_q, hull_q=qb, hull_v=vb, hull_body=self.hull_body_id,
            mocap=self._mocap,
        )
        self.state = PLANT_S.zeros()

        self.sensors = SensorModel(sensors, seed, control_period=self.control_period)
        self._seed = seed
        self.set_current(current)
        self.faults: dict[str, str] = {}
        self.reset()

    def adopt(self, params_view: np.ndarray, state_view: np.ndarray) -> None:
        """Copy params and state into the given views (PLANT_P_SIZE, PLANT_S_SIZE) and use them
        as this twin's rows from now on (the engine's stacked (N, size) arrays)."""
        adopt_rows(self, params_view, state_view, PLANT_P_SIZE, PLANT_S_SIZE)

    # ------------------------------------------------------------------ construction checks
    @staticmethod
    def _check_periods(sim: SimParams) -> int:
        dt, tc = sim.timestep, sim.control_period
        for name, v in (("sim.timestep", dt), ("sim.control_period", tc)):
            if isinstance(v, bool) or not (isinstance(v, (int, float)) and math.isfinite(v) and v > 0):
                raise ConfigError(f"{name}={v!r} s is invalid; allowed: a finite number > 0")
        if dt > 0.002 + 1e-12:
            raise ConfigError(f"sim.timestep={dt} s is too long; allowed: at most 0.002 s")
        n = round(tc / dt)
        if n < 1 or abs(n * dt - tc) > 1e-9 * max(1.0, tc):
            raise ConfigError(
                f"sim.control_period={tc} s is not a whole multiple of sim.timestep={dt} s; "
                "allowed: control_period = n x timestep with n a positive integer"
            )
        return int(n)

    # ------------------------------------------------------------------ state
    def reset(self, eta0=None, seed=None) -> None:
        """Back to rest at eta0 (NED; default the constructor's), t = 0, fins idle at 0, all
        faults healed, external wrench cleared, sensors re-seeded (``seed`` replaces the
        constructor's when given)."""
        if eta0 is not None:
            self._eta0 = _finite_vector("eta0", eta0, 6)
        if seed is not None:
            self._seed = seed
        m, d = self.model, self.data
        self.heal()
        mujoco.mj_resetData(m, d)
        pos, quat = pose_to_mj(self._eta0)
        d.mocap_pos[self._mocap] = pos
        if self.clamped:
            # the rig holds the anchor's pose: the attitude goes into the anchor, the ball stays at 0
            d.mocap_quat[self._mocap] = quat
            self.params[PP_ANCHOR_QUAT:PP_ANCHOR_QUAT + 4] = quat
        else:
            d.mocap_quat[self._mocap] = (1.0, 0.0, 0.0, 0.0)
            d.qpos[self._ball_q] = quat
            self.params[PP_ANCHOR_QUAT:PP_ANCHOR_QUAT + 4] = 0.0
        mujoco.mj_forward(m, d)
        self.sensors.reset(self._seed)
        p, st = self.params, self.state
        p[PP_EXTERNAL:PP_EXTERNAL + 6] = 0.0
        p[PP_HAS_EXTERNAL] = 0.0
        st[:] = 0.0
        st[PS_EFF:PS_EFF + 4] = 1.0
        plant_state_kernel(p, st, d.qpos, d.qvel, d.mocap_pos)
        q = st[PS_FIN:PS_FIN + 4]
        # fins at rest: no oscillation; every ring slot holds the rest angles
        st[PS_RING:PS_RING + 4 * self._n_window] = np.tile(q, self._n_window)
        st[PS_MEAN_REAL:PS_MEAN_REAL + 4] = q
        self._rig = np.zeros(6)
        self._warn0 = d.warning.number.copy()
        self._meas_tick = -1
        self._meas = None

    @property
    def t(self) -> float:
        """s, simulated time (tick count x control period, exact)."""
        return int(self.state[PS_TICK]) * self.control_period

    @property
    def _tick(self) -> int:
        return int(self.state[PS_TICK])

    def true_state(self) -> TrueState:
        """The exact state (NED / Fossen body frame), for logs and metrics."""
        st = self.state
        return TrueState(t=self.t, eta=st[PS_ETA:PS_ETA + 6].copy(), nu=st[PS_NU:PS_NU + 6].copy(),
                         fin_angle=st[PS_FIN:PS_FIN + 4].copy())

    def measure(self) -> Measurement:
        """The sensors' reading at this tick (noise seeded; the same object for repeated calls
        within one tick, so that a viewer reading it does not change the run)."""
        if self._meas_tick != self._tick:
            st = self.state
            self._meas = self.sensors.measure(self.t, st[PS_ETA:PS_ETA + 6], st[PS_NU:PS_NU + 6], st[PS_FIN:PS_FIN + 4])
            self._meas_tick = self._tick
        return self._meas

    # ------------------------------------------------------------------ commands
    def command(self, cmd: FinCommand) -> None:
        """Eq. 4 parameters (amplitude, zero-direction per fin) for the next control period."""
        a = cmd.amplitude
        z = cmd.zero_direction
        al = a.tolist()
        amax = self.fin.a_max
        if not (math.isfinite(sum(al)) and min(al) >= 0.0 and max(al) <= amax * (1 + 1e-12)):
            raise ConfigError(f"FinCommand.amplitude={al} rad is invalid; allowed: each in [0, a_max={amax}]")
        if not math.isfinite(sum(z.tolist())):
            raise ConfigError(f"FinCommand.zero_direction={z.tolist()} rad is invalid; allowed: finite numbers")
        self.state[PS_AMP:PS_AMP + 4] = a
        self.state[PS_ZERO:PS_ZERO + 4] = z

    def set_current(self, current_ned) -> None:
        """Uniform water current (earth frame NED, m/s), through MuJoCo's ``wind`` option."""
        c = _finite_vector("current", current_ned, 3)
        self.current = c
        w = world_ned_to_mj(c)
        self._wind[:] = w
        self.params[PP_CURRENT:PP_CURRENT + 3] = c
        self.params[PP_HAS_CURRENT] = 1.0 if np.any(c != 0.0) else 0.0

    def set_external_wrench(self, wrench_body) -> None:
        """A body-frame wrench [X, Y, Z, K, M, N] (Fossen, N and N m, about the centre of gravity)
        applied from the next tick on, until changed (tests, disturbances); it turns with the
        robot (converted with the attitude at the start of each tick). Cleared by reset()."""
        w = _finite_vector("wrench_body", wrench_body, 6)
        self.params[PP_EXTERNAL:PP_EXTERNAL + 6] = w
        self.params[PP_HAS_EXTERNAL] = 1.0 if np.any(w != 0.0) else 0.0

    # ------------------------------------------------------------------ faults
    def inject_fault(self, fault: FaultSpec | str, kind: str = "dead", effectiveness: float | None = None) -> None:
        """Fail one fin now, as the validated ``fault`` (a FaultSpec) says: "dead" (servo off, fin
        hangs free), "stuck" (locked at the angle it has), "partial" (thrust x effectiveness in
        (0, 1)). A new fault replaces the fin's old one. ``inject_fault("FR", "dead")`` is
        short for ``inject_fault(FaultSpec("FR", "dead"))``."""
        if not isinstance(fault, FaultSpec):
            fault = FaultSpec(fault, kind, effectiveness)  # validates fin, kind and effectiveness
        fin, kind, effectiveness = fault.fin, fault.kind, fault.effectiveness
        i = fin_index(fin)
        self.heal(fin)
        getattr(self, _PLANT_ACTIONS[fault_kind(kind).plant])(i, effectiveness)  # the fault table's action
        self.faults[fin] = kind

    # the plant behaviour of each fault table action (ucat_twin.core.faults.FaultKind.plant)
    def _fault_servo_off(self, i: int, effectiveness: float | None) -> None:
        for a in (self._servo[i], self._damper[i]):
            self._gainprm[a, :3] = 0.0
            self._biasprm[a, :3] = 0.0
        # the drag model is the thrust of a *driven* fin: a limp one, swung by the rocking hull,
        # meets only MuJoCo's fluid forces on its blade (which the twin computes anyway)
        self.state[PS_EFF + i] = 0.0

    def _fault_lock(self, i: int, effectiveness: float | None) -> None:
        self.state[PS_STUCK_ANGLE + i] = self.state[PS_FIN + i]
        self.state[PS_STUCK + i] = 1.0

    def _fault_scale_thrust(self, i: int, effectiveness: float | None) -> None:
        self.state[PS_EFF + i] = float(effectiveness)

    def heal(self, fin: str | None = None) -> None:
        """Repair one fin (or all with None)."""
        if fin is None:
            names = list(self.faults)
        else:
            fin_index(fin)  # ConfigError naming the fins
            names = [fin] if fin in self.faults else []
        for name in names:
            i = fin_index(name)
            for a in (self._servo[i], self._damper[i]):
                self._gainprm[a, :3] = self._gain0[0][a]
                self._biasprm[a, :3] = self._gain0[1][a]
            self.state[PS_EFF + i] = 1.0
            self.state[PS_STUCK + i] = 0.0
            del self.faults[name]

    # ------------------------------------------------------------------ stepping
    def advance(self) -> None:
        """One control period: fin set-points, thrust and frame-term forces for the tick, then
        ``n_substeps`` physics steps in C, then the state (re-anchored) and the thrust estimate
        from the realised motion.

        Written with scalar arithmetic on purpose: it runs every 10 ms of simulated time, and the
        whole loop must stay close to the bare mj_step throughput."""
        d = self.data
        p, st = self.params, self.state
        tick = int(st[PS_TICK])
        plant_pre_kernel(p, st, tick, st[PS_AMP:PS_AMP + 4], st[PS_ZERO:PS_ZERO + 4], d.act, d.ctrl, d.xfrc_applied)
        m = self.model
        if self.clamped:
            # the rig reads the weld's force at every physics step and keeps the tick's mean
            acc = np.zeros(6)
            for _ in range(self.n_substeps):
                mujoco.mj_step(m, d)
                acc += d.qfrc_constraint[self._hull_v]
            self._rig = acc / self.n_substeps
        else:
            mujoco.mj_step(m, d, nstep=self.n_substeps)
        # --- divergence checks: NaN/inf state, MuJoCo warnings (MuJoCo resets the data on a bad
        # qacc, so the warning counters are the reliable signal)
        if diverged_one_kernel(d.qvel, self._warnings.number, self._warn0):
            st[PS_TICK] = tick + 1
            self._raise_divergence()
        # --- state (re-anchored), the ring of fin angles and the thrust lock-in
        if plant_post_kernel(p, st, tick, d.qpos, d.qvel, d.mocap_pos) == DIVERGED_NONFINITE:
            self._raise_divergence()

    def _raise_divergence(self) -> None:
        d = self.data
        err = divergence_error(self.t, (("qpos", d.qpos), ("qvel", d.qvel), ("qacc", d.qacc)), d.warning.number,
                               self._warn0)
        self._warn0 = d.warning.number.copy()
        raise err

    # ------------------------------------------------------------------ lockstep batches
    def bind_model_fields(self, gainprm: np.ndarray, biasprm: np.ndarray, wind: np.ndarray) -> None:
        """Use the given arrays (this sim's expanded ``actuator_gainprm``, ``actuator_biasprm``
        and ``opt.wind`` of a mujoco.batch.Batch) for faults and the current from now on, with
        this twin's values written in (healthy gains, faults so far, its current)."""
        gainprm[:] = self._gainprm
        biasprm[:] = self._biasprm
        wind[:] = world_ned_to_mj(self.current)
        self._gainprm, self._biasprm, self._wind = gainprm, biasprm, wind

    def capture_state(self) -> None:
        """Keep this twin's MuJoCo integration state (mjSTATE_INTEGRATION) for a batch, taken now,
        while the shared model holds this twin's own current (set by its constructor)."""
        spec = mujoco.mjtState.mjSTATE_INTEGRATION
        row = np.empty(mujoco.mj_stateSize(self.model, spec))
        mujoco.mj_getState(self.model, self.data, row, spec)
        self._state_row = row
        self.data = None  # a batch steps its own state rows; the MjData is not needed any more
        self._warnings = None  # (it held the MjData alive: 0.4 MiB per sim)

    def release_state(self) -> np.ndarray:
        """The state captured by :meth:`capture_state` (handed to the batch once)."""
        row, self._state_row = self._state_row, None
        return row

    @property
    def realised_amplitude(self) -> np.ndarray:
        """(4,) rad, oscillation amplitude of each fin over about the last cycle (lock-in)."""
        return self.state[PS_AMP_REAL:PS_AMP_REAL + 4].copy()

    @property
    def realised_zero_direction(self) -> np.ndarray:
        """(4,) rad, mean angle of each fin over about the last cycle (continuous, not wrapped)."""
        return self.state[PS_MEAN_REAL:PS_MEAN_REAL + 4].copy()

    @property
    def thrust(self) -> np.ndarray:
        """(4,) N, mean thrust of each fin applied during the next tick (drag model x effectiveness)."""
        return self.state[PS_THRUST:PS_THRUST + 4].copy()

    # ------------------------------------------------------------------ readouts
    def thrust_wrench_body(self) -> np.ndarray:
        """(6,) body wrench [X, Y, Z, K, M, N] (Fossen, about the centre of gravity) of the thrusts
        applied during the next tick (from the realised fin motion up to now)."""
        return self.state[PS_THRUST_BODY:PS_THRUST_BODY + 6].copy()

    def rig_wrench_body(self) -> np.ndarray:
        """(6,) body wrench (Fossen, about the centre of gravity) that the clamped robot exerted on
        the rig, mean over the last tick's physics steps (only with ``clamped=True``): minus the
        weld's constraint force on the hull's dofs (ball: body torque; slides: body force)."""
        if not self.clamped:
            raise ConfigError("rig_wrench_body() needs Twin(clamped=True)")
        return -np.concatenate([vec_to_ned(self._rig[3:]), vec_to_ned(self._rig[:3])])


def divergence_error(t: float, arrays, warn: np.ndarray, warn0: np.ndarray) -> PhysicsError:
    """The PhysicsError of a diverged tick ending at time t (s): the first non-finite array of
    ``arrays`` ((name, array) pairs), else the first MuJoCo warning counter that changed (MuJoCo
    resets the data on a bad qacc), else a non-finite state read."""
    for name, arr in arrays:
        if not np.isfinite(arr).all():
            return PhysicsError(f"non-finite {name} at t={t:.3f} s: the simulation diverged", t=t, quantity=name)
    changed = np.flatnonzero(np.asarray(warn).reshape(-1) != np.asarray(warn0).reshape(-1))
    if not changed.size:
        return PhysicsError(f"non-finite state at t={t:.3f} s: the simulation diverged", t=t, quantity="state")
    k = int(changed[0])
    name = _WARNING_NAMES[k] if k < len(_WARNING_NAMES) else f"warning {k}"
    return PhysicsError(f"MuJoCo warning {name} at t={t:.3f} s: the physics diverged (MuJoCo reset its state)",
                        t=t, quantity=name)


_PLANT_ACTIONS = {"servo_off": "_fault_servo_off", "lock": "_fault_lock", "scale_thrust": "_fault_scale_thrust"}
"""Method of :class:`Twin` that carries out each plant action of the fault table."""
_missing = sorted({k.plant for k in FAULT_TABLE} - set(_PLANT_ACTIONS))
if _missing:  # a fault table row whose plant behaviour is not written
    raise ImportError(f"fault table plant action(s) {_missing} have no behaviour in the twin; "
                      f"allowed: {', '.join(sorted(_PLANT_ACTIONS))}")

__all__ = ["Twin", "divergence_error", "FAULT_KINDS", "DEFAULT_ETA0"]
