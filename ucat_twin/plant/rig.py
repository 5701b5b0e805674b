"""Test rigs around the twin: fin tracking, the towing rig (linear damping of the flapping fins) and
the thrust-against-inflow rig. They measure the twin as a test tank would; nothing here is used
by a closed-loop run.

The towing rig holds the robot on a load cell (``Twin(clamped=True)``: the hull welded to the mocap
anchor at the level pose, heading 0, so body and earth axes coincide) and

* for a translation V (Fossen body, m/s) makes the water flow past it at -V (MuJoCo's ``wind``,
  which every fluid force sees: the same relative flow as the robot moving at V in still water);
* for a yaw rate r (a load cell cannot turn: MuJoCo gives a mocap body no velocity, so fluid
  forces would not see it) the robot floats free and a stiff PD loop of the rig's own (a turntable,
  not the robot's controller: it reads the true state) turns it at r about its centre, holding
  its position; the mean torque the loop applies over whole fin cycles balances the water's.

The rig wrench (what the water and the thrust model exert on the robot, mean over whole fin
cycles) at +V and -V, less the same with the fins idle, gives the fins' linear damping
d = -(F(+V) - F(-V) - F_idle(+V) + F_idle(-V)) / (2 V): the hull's own drag and the net buoyancy
cancel in the difference, and what is left is the change of the blades' fluid force with the
body's motion, at zero net thrust (all four fins at zero-direction 0, their Eq. 5 thrusts cancel).
"""

from __future__ import annotations

import math

import numpy as np

from ucat_twin.core.errors import ConfigError
from ucat_twin.core.frames import pose_to_mj
from ucat_twin.core.params import FinParams, HullParams, WaterParams, thrust_constant
from ucat_twin.core.types import FinCommand
from ucat_twin.plant import mjcf as mdl
from ucat_twin.plant.twin import DEFAULT_ETA0, Twin

RIG_AXES: dict[str, int] = {"surge": 0, "sway": 1, "heave": 2, "yaw": 5}
"""Axes of the towing rig -> index in nu and in the Fossen wrench."""


def measure_fin_tracking(amplitude: float = 1.2, cycles: int = 3, **twin_kwargs) -> dict[str, np.ndarray]:
    """Drive all four fins with Eq. 4 at ``amplitude`` (zero-direction 0: the thrusts cancel, the
    robot stays put) for ``cycles`` cycles and lock in on the hinge angles of the last cycle.

    Returns per fin (FR, RR, RL, FL): ``amplitude_ratio`` (realised / commanded), ``lag_ms``
    (phase lag of the fundamental behind the set-point, ms) and ``max_error`` (rad, largest
    |set-point - angle| at the tick ends of the last cycle)."""
    twin_kwargs.setdefault("scene", False)
    tw = Twin(**twin_kwargs)
    omega = float(tw.fin.omega)
    per_cycle = int(round(2.0 * math.pi / omega / tw.control_period))
    cmd = FinCommand(np.full(4, amplitude), np.zeros(4))
    n = cycles * per_cycle
    t, q = [], []
    for k in range(n):
        tw.command(cmd)
        tw.advance()
        if k >= n - per_cycle:
            t.append(tw.t)
            q.append(tw.true_state().fin_angle)
    t, q = np.array(t), np.array(q)
    s, c = np.sin(omega * t), np.cos(omega * t)
    a = 2.0 * (s @ q) / len(t)
    b = 2.0 * (c @ q) / len(t)
    lag = -np.arctan2(b, a) / omega
    err = np.abs(amplitude * s[:, None] - q).max(axis=0)
    return {"amplitude_ratio": np.hypot(a, b) / amplitude, "lag_ms": lag * 1e3, "max_error": err}


def _cycle_ticks(tw: Twin) -> int:
    n = 2.0 * math.pi / tw.fin.omega / tw.control_period
    if abs(n - round(n)) > 1e-9:
        raise ConfigError(f"a fin cycle (2 pi / omega = {2 * math.pi / tw.fin.omega} s) is not a whole number of "
                          f"control periods ({tw.control_period} s); the rig averages whole cycles")
    return int(round(n))


def towed_wrench(
    amplitudes,
    *,
    velocity=(0.0, 0.0, 0.0),
    yaw_rate: float = 0.0,
    zero_directions=(0.0, 0.0, 0.0, 0.0),
    hull: HullParams = HullParams(),
    fin: FinParams = FinParams(),
    water: WaterParams = WaterParams(),
    settle_cycles: int = 1,
    average_cycles: int = 1,
) -> np.ndarray:
    """(6,) mean body wrench (Fossen, N and N m about the centre of gravity) on the clamped robot moving
    at ``velocity`` (body m/s, through the water) and turning at ``yaw_rate`` (rad/s) with the fins
    at ``amplitudes`` (4,) and ``zero_directions`` (4,), averaged over ``average_cycles`` whole fin
    cycles after ``settle_cycles`` (module docstring)."""
    amps = np.broadcast_to(np.asarray(amplitudes, dtype=float), (4,)).copy()
    zeros = np.asarray(zero_directions, dtype=float).reshape(4)
    vel = np.asarray(velocity, dtype=float).reshape(3)
    if not (np.all(np.isfinite(vel)) and math.isfinite(yaw_rate)):
        raise ConfigError(f"velocity={vel.tolist()}, yaw_rate={yaw_rate!r} are invalid; allowed: finite numbers")
    if yaw_rate:
        if np.any(vel != 0.0):
            raise ConfigError("the turntable turns the robot in still water; give velocity or yaw_rate, not both")
        return _turntable(amps, zeros, float(yaw_rate), hull, fin, water, settle_cycles, average_cycles)
    tw = Twin(scene=False, clamped=True, hull=hull, fin=fin, water=water, eta0=DEFAULT_ETA0, current=-vel)
    tw.command(FinCommand(amps, zeros))
    n_cycle = _cycle_ticks(tw)
    acc = np.zeros(6)
    n_settle, n_avg = settle_cycles * n_cycle, average_cycles * n_cycle
    for k in range(n_settle + n_avg):
        tw.advance()
        if k >= n_settle:
            acc += tw.rig_wrench_body()
    return acc / n_avg


TURNTABLE_TIME_CONSTANT = 0.05
"""s, time constant of the turntable's PD loops (5 control ticks; K = m / tau^2, D = 2 m / tau with
m the axis's rigid + added inertia: critically damped, stiff against any damping measured here)."""


def _turntable(amps, zeros, rate: float, hull: HullParams, fin: FinParams, water: WaterParams,
               settle_cycles: int, average_cycles: int) -> np.ndarray:
    """Mean wrench of the water on the robot turning at ``rate`` about its vertical axis (module
    docstring): minus the mean of what the turntable applies (the buoyancy's share left out)."""
    tw = Twin(scene=False, hull=hull, fin=fin, water=water, eta0=DEFAULT_ETA0)
    tw.command(FinCommand(amps, zeros))
    # start turning at the rate (MuJoCo z up: a Fossen yaw rate r is -r about the body's z)
    d = tw.data
    ball = tw.model.jnt_dofadr[tw.model.joint(mdl.ATTITUDE_JOINT).id]
    d.qvel[ball + 2] = -rate
    tw.advance()  # re-reads the state
    n_cycle = _cycle_ticks(tw)
    tau = TURNTABLE_TIME_CONSTANT
    m = [hull.mass + a for a in hull.added_mass[:3]] + [i + a for i, a in zip(hull.inertia, hull.added_mass[3:])]
    kp = [mi / tau**2 for mi in m]
    kd = [2.0 * mi / tau for mi in m]
    t0 = tw.t
    acc = np.zeros(6)
    n_settle, n_avg = settle_cycles * n_cycle, average_cycles * n_cycle
    for k in range(n_settle + n_avg):
        st = tw.true_state()
        eta, nu = st.eta, st.nu
        psi_ref = rate * (tw.t - t0 + tw.control_period / 2.0)
        c, s_ = math.cos(eta[5]), math.sin(eta[5])
        ex, ey = DEFAULT_ETA0[0] - eta[0], DEFAULT_ETA0[1] - eta[1]
        w = np.zeros(6)
        w[0] = kp[0] * (c * ex + s_ * ey) - kd[0] * nu[0]
        w[1] = kp[1] * (-s_ * ex + c * ey) - kd[1] * nu[1]
        w[2] = kp[2] * (DEFAULT_ETA0[2] - eta[2]) - kd[2] * nu[2]
        err = math.remainder(psi_ref - eta[5], 2.0 * math.pi)
        w[5] = kp[5] * err + kd[5] * (rate - nu[5])
        tw.set_external_wrench(w)
        tw.advance()
        if k >= n_settle:
            acc += w
    out = -acc / n_avg
    out[2] -= hull.net_buoyancy  # the loop also holds the buoyancy (up, -z): not the water's drag
    return out


def linear_damping(
    axis: str,
    amplitude: float,
    *,
    speed: float | None = None,
    hull: HullParams = HullParams(),
    fin: FinParams = FinParams(),
    water: WaterParams = WaterParams(),
    settle_cycles: int = 1,
    average_cycles: int = 1,
) -> float:
    """The fins' linear damping on ``axis`` (surge, sway, heave: N s/m; yaw: N m s/rad) with all four
    fins flapping at ``amplitude``, zero-direction 0 (zero net thrust), towed at +-``speed``
    (default 0.02 m/s or 0.05 rad/s), the idle fins' part subtracted (module docstring)."""
    if axis not in RIG_AXES:
        raise ConfigError(f"axis={axis!r} is invalid; allowed: {', '.join(RIG_AXES)}")
    i = RIG_AXES[axis]
    s = (0.02 if axis == "yaw" else 0.005) if speed is None else float(speed)
    if not (math.isfinite(s) and s > 0):
        raise ConfigError(f"speed={speed!r} is invalid; allowed: a finite number > 0")

    def force(a: float, sign: float) -> float:
        kw = dict(hull=hull, fin=fin, water=water, settle_cycles=settle_cycles, average_cycles=average_cycles)
        if axis == "yaw":
            return float(towed_wrench(a, yaw_rate=sign * s, **kw)[i])
        v = np.zeros(3)
        v[i] = sign * s
        return float(towed_wrench(a, velocity=v, **kw)[i])

    flap = force(amplitude, 1.0) - force(amplitude, -1.0)
    idle = force(0.0, 1.0) - force(0.0, -1.0)
    return -(flap - idle) / (2.0 * s)


def fin_thrust_inflow(
    fin_name: str,
    amplitude: float,
    inflows,
    *,
    hull: HullParams = HullParams(),
    fin: FinParams = FinParams(),
    water: WaterParams = WaterParams(),
    settle_cycles: int = 1,
    average_cycles: int = 2,
) -> np.ndarray:
    """Cycle-mean force (N) of one fin along its zero-direction d_i(0) (Eq. 5) with the robot moving
    along d_i(0) at each speed in ``inflows`` (m/s): the water flows past at -U d_i(0). The fin flaps
    at ``amplitude`` with zero-direction 0, the other three are idle; the same rig with all fins
    idle at the same inflow is subtracted (hull and idle blades' drag, net buoyancy). At U = 0 it
    is the thrust law's f = K (1 - cos A) (Eq. 32's model) plus the blade's mean fluid force."""
    i = mdl._index(fin_name)
    d = mdl.thrust_direction(i, 0.0, fin)
    amps = np.zeros(4)
    amps[i] = amplitude
    out = []
    for u in np.asarray(inflows, dtype=float).reshape(-1):
        kw = dict(velocity=u * d, hull=hull, fin=fin, water=water, settle_cycles=settle_cycles,
                  average_cycles=average_cycles)
        w = towed_wrench(amps, **kw)[:3] - towed_wrench(np.zeros(4), **kw)[:3]
        out.append(float(w @ d))
    return np.array(out)


def eq32_thrust(amplitude: float, fin: FinParams = FinParams(), water: WaterParams = WaterParams()) -> float:
    """N, the still-water thrust of one fin that Eq. 32 inverts: 2 C_d rho S_f (r_c omega)^2 (1 - cos A)."""
    return thrust_constant(fin, water) * (1.0 - math.cos(amplitude))


__all__ = [
    "RIG_AXES",
    "measure_fin_tracking",
    "towed_wrench",
    "linear_damping",
    "fin_thrust_inflow",
    "eq32_thrust",
]
