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

from ucat_twin.plant import mjcf as mdl
from ucat_twin.core.errors import ConfigError, PhysicsError
from ucat_twin.core.frames import (
    body_state_to_ned,
    body_wrench_to_mj_world_r9,
    pose_to_mj,
    vec_to_ned,
    world_ned_to_body_ned_r9,
    world_ned_to_mj,
)
from ucat_twin.core.constants import FAULT_KINDS
from ucat_twin.core.types import FaultSpec, FinCommand, Measurement, TrueState
from ucat_twin.core.params import FIN_NAMES, FinParams, HullParams, SimParams, WaterParams, fin_index, thrust_constant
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


def _as_index(ids) -> slice | np.ndarray:
    """A slice when the addresses are consecutive (faster to assign through), else the array."""
    ids = np.asarray(ids, dtype=int)
    if ids.size and np.array_equal(ids, np.arange(ids[0], ids[0] + ids.size)):
        return slice(int(ids[0]), int(ids[0]) + ids.size)
    return ids


def _finite_vector(name: str, value, n: int) -> np.ndarray:
    try:
        v = np.asarray(value, dtype=float).reshape(n)
    except (TypeError, ValueError):
        raise ConfigError(f"{name}={value!r} is invalid; allowed: {n} finite numbers") from None
    if not np.all(np.isfinite(v)):
        raise ConfigError(f"{name}={value!r} is invalid; allowed: {n} finite numbers")
    return v


def _quat_mul(a, b) -> list[float]:
    aw, ax, ay, az = a
    bw, bx, by, bz = b
    return [
        aw * bw - ax * bx - ay * by - az * bz,
        aw * bx + ax * bw + ay * bz - az * by,
        aw * by - ax * bz + ay * bw + az * bx,
        aw * bz + ax * by - ay * bx + az * bw,
    ]


class Twin:
    """The physical robot: build from parameters, ``command`` Eq. 4 parameters, ``advance`` one
    control period, ``measure`` the sensors. Controllers never see ``model``/``data``.

    ``model`` and ``data`` are public for renderers and viewers, to read: the hull's pose is in
    ``data.xpos[hull_body_id]`` / ``data.xmat[hull_body_id]`` (its joints are not a free joint).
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
    ):
        """``scene``: True or "pool" (the pool), "open_water", or False (the robot alone);
        ``clamped=True`` holds the hull in its initial pose by a stiff weld to the anchor (a
        thrust-measuring rig, like a load cell): :meth:`rig_wrench_body` reads what the robot exerts."""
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
        self.model: mujoco.MjModel = mdl.build_model(hull=hull, fin=fin, water=water, sim=sim, scene=scene,
                                                     model_path=model_path, rig=clamped)
        m = self.model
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
        self._ball_q, self._slide_q = slice(qb, qb + 4), slice(qb + 4, qb + 7)
        self._ball_v, self._slide_v = slice(vb, vb + 3), slice(vb + 3, vb + 6)
        self._hull_v = slice(vb, vb + 6)
        self._hull_q = slice(qb, qb + 7)
        hinge_q = [m.jnt_qposadr[m.joint(mdl.hinge_name(n)).id] for n in FIN_NAMES]
        self._servo = np.array([m.actuator(mdl.servo_name(n)).id for n in FIN_NAMES])
        self._damper = np.array([m.actuator(mdl.damper_name(n)).id for n in FIN_NAMES])
        servo_act = np.array([m.actuator_actadr[i] for i in self._servo])
        if np.any(servo_act < 0):
            raise ConfigError("the fin servos must be stateful (integrator) actuators")
        self._gain0 = (m.actuator_gainprm[:, :3].copy(), m.actuator_biasprm[:, :3].copy())
        self._added_lin = tuple(float(v) for v in hull.added_mass[:3])  # MuJoCo body = Fossen (diagonal)
        # views and index objects used every tick (slices where the addresses are contiguous)
        self._act_idx = _as_index(servo_act)
        self._servo_idx = _as_index(self._servo)
        self._damper_idx = _as_index(self._damper)
        self._hinge_q = _as_index(hinge_q)
        self._qpos, self._qvel = d.qpos, d.qvel
        self._act, self._ctrl, self._xfrc = d.act, d.ctrl, d.xfrc_applied
        self._mocap_pos, self._mocap_quat = d.mocap_pos, d.mocap_quat
        self._warnings = d.warning

        # thrust model and its estimator
        self._k_thrust = thrust_constant(fin, water)
        wmap = mdl.fin_wrench_matrix(fin)  # (6, 8) Fossen body
        self._wrench_cols = wmap.T.tolist()  # 8 columns: H_1..H_4, V_1..V_4
        self._omega = float(fin.omega)
        n = max(2, int(round(2.0 * math.pi / self._omega / self.control_period)))
        self._n_window = n
        self._periodic_window = abs(n * self.control_period * self._omega - 2.0 * math.pi) < 1e-9
        # ring slot j holds the sample taken at the end of tick k with k % N == j, time (k + 1) T
        ph = self._omega * (np.arange(n) + 1) * self.control_period
        self._basis = np.vstack([np.full(n, 1.0 / n), np.sin(ph) * (2.0 / n), np.cos(ph) * (2.0 / n)])  # (3, N)

        self.sensors = SensorModel(sensors, seed)
        self._seed = seed
        self.set_current(current)
        self.faults: dict[str, str] = {}
        self.reset()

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
        self._mocap_pos[self._mocap] = pos
        if self.clamped:
            # the rig holds the anchor's pose: the attitude goes into the anchor, the ball stays at 0
            self._mocap_quat[self._mocap] = quat
            self._anchor_quat = quat.tolist()
        else:
            self._mocap_quat[self._mocap] = (1.0, 0.0, 0.0, 0.0)
            d.qpos[self._ball_q] = quat
            self._anchor_quat = None
        mujoco.mj_forward(m, d)
        self.sensors.reset(self._seed)
        self._tick = 0
        self._amp = np.zeros(4)
        self._zero = np.zeros(4)
        self._stuck_angle = np.zeros(4)
        self._stuck: list[int] = []
        self._effectiveness = [1.0] * 4
        q = d.qpos[self._hinge_q].copy()
        self._ring = np.tile(q, (self._n_window, 1))  # (N, 4), fins at rest: no oscillation
        self._ring_t = np.zeros(self._n_window)
        self._amp_list, self._mean_list, self._thrust_f = [0.0] * 4, q.tolist(), [0.0] * 4
        self._thrust_list = [0.0] * 6
        self._external_list = [0.0] * 6
        self._has_external = False
        self._rig = np.zeros(6)
        self._frame_prev = (0.0, 0.0, 0.0)
        self._warn0 = d.warning.number.tobytes()
        self._update_state()
        self._meas_tick = -1
        self._meas = None

    @property
    def t(self) -> float:
        """s, simulated time (tick count x control period, exact)."""
        return self._tick * self.control_period

    def _update_state(self) -> None:
        """Read the hull's state after a tick and re-anchor: anchor <- hull position, slides <- 0,
        slide rates <- the body-frame velocity (the physical state does not change)."""
        qp, qv = self._qpos, self._qvel
        qw, qx, qy, qz, sx, sy, sz = qp[self._hull_q].tolist()
        wx, wy, wz, ux, uy, uz = qv[self._hull_v].tolist()
        # body-frame velocity of the hull origin: s' + omega x s
        vb = (ux + wy * sz - wz * sy, uy + wz * sx - wx * sz, uz + wx * sy - wy * sx)
        quat = (qw, qx, qy, qz) if self._anchor_quat is None else _quat_mul(self._anchor_quat, (qw, qx, qy, qz))
        ap = self._mocap_pos[self._mocap]
        ax, ay, az = ap.tolist()
        eta, nu, r = body_state_to_ned((ax, ay, az), quat, vb, (wx, wy, wz))
        if sx or sy or sz:
            r00, r01, r02, r10, r11, r12, r20, r21, r22 = r
            ax += r00 * sx + r01 * sy + r02 * sz  # world position = anchor + R s (MuJoCo)
            ay += r10 * sx + r11 * sy + r12 * sz
            az += r20 * sx + r21 * sy + r22 * sz
            eta[0], eta[1], eta[2] = ax, -ay, -az
            if self._anchor_quat is None:
                ap[:] = (ax, ay, az)
                qp[self._slide_q] = 0.0
                qv[self._slide_v] = vb
        self._eta, self._nu, self._r = eta, nu, r
        self._nu_list = nu.tolist()
        self._fin_angle = qp[self._hinge_q]

    def true_state(self) -> TrueState:
        """The exact state (NED / Fossen body frame), for logs and metrics."""
        return TrueState(t=self.t, eta=self._eta.copy(), nu=self._nu.copy(), fin_angle=self._fin_angle.copy())

    def measure(self) -> Measurement:
        """The sensors' reading at this tick (noise seeded; the same object for repeated calls
        within one tick, so that a viewer reading it does not change the run)."""
        if self._meas_tick != self._tick:
            self._meas = self.sensors.measure(self.t, self._eta, self._nu, self._fin_angle)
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
        self._amp = a.copy()
        self._zero = z.copy()

    def set_current(self, current_ned) -> None:
        """Uniform water current (earth frame NED, m/s), through MuJoCo's ``wind`` option."""
        c = _finite_vector("current", current_ned, 3)
        self.current = c
        w = world_ned_to_mj(c)
        self.model.opt.wind[:] = w
        self._current_list = c.tolist() if np.any(c != 0.0) else None

    def set_external_wrench(self, wrench_body) -> None:
        """A body-frame wrench [X, Y, Z, K, M, N] (Fossen, N and N m, about the centre of gravity)
        applied from the next tick on, until changed (tests, disturbances); it turns with the
        robot (converted with the attitude at the start of each tick). Cleared by reset()."""
        w = _finite_vector("wrench_body", wrench_body, 6)
        self._external_list = w.tolist()
        self._has_external = bool(np.any(w != 0.0))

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
        m = self.model
        if kind == "dead":
            for a in (self._servo[i], self._damper[i]):
                m.actuator_gainprm[a, :3] = 0.0
                m.actuator_biasprm[a, :3] = 0.0
            # the drag model is the thrust of a *driven* fin: a limp one, swung by the rocking hull,
            # meets only MuJoCo's fluid forces on its blade (which the twin computes anyway)
            self._effectiveness[i] = 0.0
        elif kind == "stuck":
            self._stuck_angle[i] = float(self._fin_angle[i])
            self._stuck.append(i)
        else:
            self._effectiveness[i] = float(effectiveness)
        self.faults[fin] = kind

    def heal(self, fin: str | None = None) -> None:
        """Repair one fin (or all with None)."""
        if fin is None:
            names = list(self.faults)
        else:
            try:
                fin_index(fin)
            except ValueError as e:
                raise ConfigError(str(e)) from None
            names = [fin] if fin in self.faults else []
        m = self.model
        for name in names:
            i = fin_index(name)
            for a in (self._servo[i], self._damper[i]):
                m.actuator_gainprm[a, :3] = self._gain0[0][a]
                m.actuator_biasprm[a, :3] = self._gain0[1][a]
            self._effectiveness[i] = 1.0
            if i in self._stuck:
                self._stuck.remove(i)
            del self.faults[name]

    # ------------------------------------------------------------------ stepping
    def advance(self) -> None:
        """One control period: fin set-points, thrust and frame-term forces for the tick, then
        ``n_substeps`` physics steps in C, then the state (re-anchored) and the thrust estimate
        from the realised motion.

        Written with scalar arithmetic on purpose: it runs every 10 ms of simulated time, and the
        whole loop must stay close to the bare mj_step throughput (issue 6)."""
        d = self.data
        tc = self.control_period
        t0 = self._tick * tc
        # --- fin drive (Eq. 4) along the chord of the sine over this tick
        s0 = math.sin(self._omega * t0)
        target0 = self._amp * s0 + self._zero
        rate = self._amp * ((math.sin(self._omega * (t0 + tc)) - s0) / tc)
        if self._stuck:
            for i in self._stuck:
                target0[i] = self._stuck_angle[i]
                rate[i] = 0.0
        self._act[self._act_idx] = target0
        ctrl = self._ctrl
        ctrl[self._servo_idx] = rate
        ctrl[self._damper_idx] = rate

        # --- frame term of the added mass (module docstring): -M_A (omega x (nu + c_b)), Fossen body
        r = self._r
        u, v, w, p, q, rr = self._nu_list
        if self._current_list is not None:  # + the current seen from the body
            cu, cv, cw = world_ned_to_body_ned_r9(self._current_list, r)
            u, v, w = u + cu, v + cv, w + cw
        m0, m1, m2 = self._added_lin
        fx = -m0 * (q * w - rr * v)
        fy = -m1 * (rr * u - p * w)
        fz = -m2 * (p * v - q * u)
        # held for the whole tick: extrapolated to the tick's middle (Adams-Bashforth 2), which
        # halves the error of holding the start value against Fossen's equations (tests)
        gx, gy, gz = self._frame_prev
        self._frame_prev = (fx, fy, fz)
        fx, fy, fz = 1.5 * fx - 0.5 * gx, 1.5 * fy - 0.5 * gy, 1.5 * fz - 0.5 * gz

        # --- thrust (+ external) + frame term: body wrench (Fossen) -> MuJoCo world (frames)
        X, Y, Z, K, M, N = self._thrust_list
        if self._has_external:
            X, Y, Z, K, M, N = (a + b for a, b in zip(self._thrust_list, self._external_list))
        self._xfrc[self.hull_body_id] = body_wrench_to_mj_world_r9((X + fx, Y + fy, Z + fz, K, M, N), r)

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
        self._tick += 1

        # --- divergence checks: NaN/inf state, MuJoCo warnings (MuJoCo resets the data on a bad
        # qacc, so the warning counters are the reliable signal)
        qv = self._qvel
        if not math.isfinite(qv.dot(qv)) or self._warnings.number.tobytes() != self._warn0:
            self._raise_divergence()

        # --- state (re-anchored) and the realised fin motion
        self._update_state()
        slot = (self._tick - 1) % self._n_window
        self._ring[slot] = self._fin_angle
        if not self._periodic_window:
            self._ring_t[slot] = self._tick * tc
        self._estimate_thrust()

    def _raise_divergence(self) -> None:
        d = self.data
        t = self.t
        for name, arr in (("qpos", d.qpos), ("qvel", d.qvel), ("qacc", d.qacc)):
            if not np.isfinite(arr).all():
                raise PhysicsError(f"non-finite {name} at t={t:.3f} s: the simulation diverged", t=t, quantity=name)
        wn = d.warning.number
        w0 = np.frombuffer(self._warn0, dtype=wn.dtype)
        k = int(np.flatnonzero(wn != w0)[0])
        self._warn0 = wn.tobytes()
        name = _WARNING_NAMES[k] if k < len(_WARNING_NAMES) else f"warning {k}"
        raise PhysicsError(
            f"MuJoCo warning {name} at t={t:.3f} s: the physics diverged (MuJoCo reset its state)",
            t=t,
            quantity=name,
        )

    def _estimate_thrust(self) -> None:
        """Lock-in over the last cycle -> realised amplitude and mean angle -> drag-model thrust
        along d_i(mean) at the hinge point (scalar loop: 4 fins, faster than NumPy at this size)."""
        ring = self._ring
        if self._periodic_window:
            mean, ina, quad = (self._basis @ ring).tolist()  # mean, in-phase, quadrature
        else:
            # the window is not a whole cycle: least-squares fit of mean + a sin + b cos
            ph = self._omega * self._ring_t
            x = np.column_stack([np.ones_like(ph), np.sin(ph), np.cos(ph)])
            coef, *_ = np.linalg.lstsq(x, ring, rcond=None)
            mean, ina, quad = coef.tolist()
        k = self._k_thrust
        eff = self._effectiveness
        w = self._wrench_cols
        tb = [0.0] * 6
        amps, thrusts = [0.0] * 4, [0.0] * 4
        for i in range(4):
            a = math.hypot(ina[i], quad[i])
            amps[i] = a
            f = k * eff[i] * (1.0 - math.cos(a))
            thrusts[i] = f
            if f:
                h, v = f * math.cos(mean[i]), f * math.sin(mean[i])
                wh, wv = w[i], w[4 + i]
                for j in range(6):
                    tb[j] += wh[j] * h + wv[j] * v
        self._amp_list, self._mean_list, self._thrust_f = amps, mean, thrusts
        self._thrust_list = tb

    @property
    def realised_amplitude(self) -> np.ndarray:
        """(4,) rad, oscillation amplitude of each fin over about the last cycle (lock-in)."""
        return np.array(self._amp_list)

    @property
    def realised_zero_direction(self) -> np.ndarray:
        """(4,) rad, mean angle of each fin over about the last cycle (continuous, not wrapped)."""
        return np.array(self._mean_list)

    @property
    def thrust(self) -> np.ndarray:
        """(4,) N, mean thrust of each fin applied during the next tick (drag model x effectiveness)."""
        return np.array(self._thrust_f)

    # ------------------------------------------------------------------ readouts
    def thrust_wrench_body(self) -> np.ndarray:
        """(6,) body wrench [X, Y, Z, K, M, N] (Fossen, about the centre of gravity) of the thrusts
        applied during the next tick (from the realised fin motion up to now)."""
        return np.array(self._thrust_list)

    def rig_wrench_body(self) -> np.ndarray:
        """(6,) body wrench (Fossen, about the centre of gravity) that the clamped robot exerted on
        the rig, mean over the last tick's physics steps (only with ``clamped=True``): minus the
        weld's constraint force on the hull's dofs (ball: body torque; slides: body force)."""
        if not self.clamped:
            raise ConfigError("rig_wrench_body() needs Twin(clamped=True)")
        return -np.concatenate([vec_to_ned(self._rig[3:]), vec_to_ned(self._rig[:3])])


__all__ = ["Twin", "FAULT_KINDS", "DEFAULT_ETA0"]
