"""Identification of the twin's effective damping with the fins flapping, and the Routh test of the
PID loops of Eq. 42 with Table 4's gains (docs/model.md, "The PID's
Routh condition on both plants").

One axis of Eq. 42's loop, with effective inertia m (rigid body + added mass, HullParams.mass +
added_mass or inertia + added_mass), linear damping d and gains (Kp, Kd, Ki), closes as

    m s^3 + (Kd + d) s^2 + Kp s + Ki = 0,

which is stable iff every coefficient is positive and (Kd + d) Kp > m Ki (Routh-Hurwitz, third
order). The reference damping is purely quadratic (HullParams.quadratic_damping, Fossen's
D(nu) = diag(d2) |nu|), so its d at zero speed is 0; what the twin adds with the fins flapping is
what this module measures.

Experiment (open water, scene=False, the robot level): all four fins flap at the same amplitude A
with zero-direction 0. The four mean thrusts of Eq. 5 then cancel in every axis (the fins' mirror
symmetric placement; the twin's thrust wrench stays below 0.2 mN, from the fins' slight sag), so
the fins flap without net thrust and only MuJoCo's fluid forces on the
sweeping blades (ellipsoid model: blunt/slender drag, angular drag, Kutta lift; FinParams.fluid_coef)
change the hull's slow motion. The net buoyancy (HullParams.net_buoyancy, up) is cancelled by an
equal body force down, so that the hull does not rise during a surge or yaw test and the heave
force is the applied one. The other translations and yaw are held at rest by stiff PI velocity
loops of the rig (HELD_AXES; a carriage on rails), so the robot keeps its place and heading while
one axis moves: where the linear damping is negative, round-off would otherwise seed a slow
self-propelled drift in the free axes. Roll and pitch are left to the restoring moment (the fits
report the largest tilt).

Two ways to get the force-velocity curve F(v) of one axis:

* :func:`effective_damping` (the free-running test): a constant body force/torque, wait until the
  velocity has settled, average the velocity over whole fin cycles (2 pi / omega = 0.5 s each).
  It sees only stable steady states: where d < 0 (see below) a small force takes the robot to the
  self-propelled branch and the points near v = 0 are unreachable; d then comes from the fit's
  extrapolation.
* :func:`towed_damping` (a towing carriage): a stiff PI velocity loop on one axis holds a given
  speed (the rig, not a controller of the robot: it reads the twin's true velocity), and the mean
  force it applies over whole fin cycles is the hydrodynamic drag at that speed. It reaches any
  speed, stable branch or not, so small speeds give d at v -> 0 directly.

Both fit F = d v + d2 |v| v (linear + quadratic, odd in v) by least squares on F / v = d + d2 |v|
(the F form weighted by 1 / v^2: the slow points, which carry the linear term, count as much as the
fast ones).

What the twin gives with the ``lab_sim`` plant (the defaults of these functions, HullParams() and
FinParams(); ``python -m ucat_twin.app.identify``; towed d near v = 0, N s/m and N m s/rad; for the
default ``derived`` plant use ``--rig``, the towing rig of ucat_twin.plant.rig, see docs/model.md):

    A (rad)   0.0    0.4    0.6    0.8    1.0    1.2     Routh needs d >
    surge    0.006  -5.17  -5.73  -3.76   0.72   7.35    8.03  (m = 59 kg)
    heave    0.006  20.7   29.7   36.9   41.6   44.1    17.57 (m = 168 kg)
    yaw      0.000  -0.22  -0.23  -0.14   0.05   0.33    4.94  (m = 2.8175 kg m^2)

At A = 0 the fit returns the reference quadratic damping (56 surge, 361 heave, 0.7226 yaw, from
the hull calibration) with d ~ 0. Flapping adds positive linear heave damping (the blades sweep up
and down, so a heave inflow adds to their normal velocity and the blunt drag linearised about the
sweep gives d ~ rho C_blunt A_blade <|U_blade|> (1 + cos^2 phi) per blade). In surge and yaw the
inflow lies nearly in the blade planes and MuJoCo's Kutta lift on a plate flapping in a stream
gives thrust along the motion (a flapping foil): at A = 0.4-0.8 rad the linear damping is negative
(free, the robot self-propels in surge and spins in yaw under a vanishing load); with the Kutta
lift switched off (FinParams.fluid_coef[3] = 0) it is positive (surge +27 N s/m at A = 0.8).
MuJoCo's stateless lift does not know which blade edge is the hinge, so the foils push in
whichever direction the robot moves. The twin's drag-model thrust ignores the inflow (it depends on
the realised fin motion only), so the real fins' loss of thrust with inflow, a further positive
damping, is not in these numbers.
"""

from __future__ import annotations

import argparse
import math
from dataclasses import dataclass

import numpy as np

from ucat_twin.core.errors import ConfigError
from ucat_twin.core.types import FinCommand
from ucat_twin.core.params import NU_NAMES, FinParams, HullParams, PIDGains
from ucat_twin.plant.twin import DEFAULT_ETA0, Twin

AXES: dict[str, int] = {"surge": 0, "heave": 2, "yaw": 5}
"""Identified axes -> index in nu = [u, v, w, p, q, r] (and in Fossen's tau, Table 4's gains)."""

AMPLITUDES: tuple[float, ...] = (0.0, 0.4, 0.8, 1.2)
"""rad, the fin amplitudes of the identification (the closed-loop runs use about 0.5-1.2 rad)."""

DEFAULT_FORCES: dict[str, tuple[float, ...]] = {
    "surge": (0.1, 0.25, 0.5, 1.0),  # N
    "heave": (0.25, 0.5, 1.0, 2.0),  # N
    "yaw": (0.005, 0.01, 0.02, 0.05),  # N m
}
"""Magnitudes of the steady body loads of :func:`effective_damping`; each is applied with both signs."""

DEFAULT_SPEEDS: dict[str, tuple[float, ...]] = {
    "surge": (0.0025, 0.005, 0.01, 0.02),  # m/s
    "heave": (0.0025, 0.005, 0.01, 0.02),  # m/s
    "yaw": (0.01, 0.02, 0.04, 0.08),  # rad/s
}
"""Magnitudes of the towed speeds of :func:`towed_damping`; each is towed with both signs."""

SETTLE_TIME_CONSTANTS = 6.0
"""-, default settling time of a free-running test in time constants of the reference model at that
load, tau = m / sqrt(|F| d2) (the slowest case, A = 0: v(t) = v_inf tanh(t / tau), 6 tau -> 1e-5)."""

TOW_TIME_CONSTANT = 0.2
"""s, the towing loop's proportional gain is m / TOW_TIME_CONSTANT (identification rig, not a
physical parameter: 20 control ticks, stable at the 10 ms period, much stiffer than any d here)."""

TOW_INTEGRAL_TIME = 1.0
"""s, the towing loop's integral gain is its proportional gain / TOW_INTEGRAL_TIME (rig)."""

HELD_AXES: tuple[int, ...] = (0, 1, 2, 5)
"""Components of nu (u, v, w, r) that the rig holds at rest while another one is identified (the
translations and yaw; roll and pitch are kept level by the restoring moment). Without it, a long
free-running yaw test at A = 0.6-1.0 rad drifts into the self-propelled surge/sway motion that
round-off seeds (negative linear damping, see the module docstring)."""


@dataclass(frozen=True)
class DampingFit:
    """F = linear v + quadratic |v| v fitted on one axis at one fin amplitude.

    axis:       "surge", "heave" or "yaw".
    amplitude:  rad, the common amplitude A of the four fins (zero-direction 0).
    linear:     d, N s/m (surge, heave) or N m s/rad (yaw): the effective linear damping near v = 0.
    quadratic:  d2, N s^2/m^2 or N m s^2/rad^2.
    points:     (n, 2) [force, velocity] of the measurements (N or N m; m/s or rad/s), body frame.
    method:     "steady-force" (:func:`effective_damping`) or "towed" (:func:`towed_damping`).
    residual:   -, rms of (fit - F) / F over the points: how well linear + quadratic describes F(v).
    max_change: -, largest relative change of the measured mean (velocity for steady-force, force for
                towed) between the last two averaging windows: how well the runs had settled.
    max_tilt:   rad, largest |roll| or |pitch| seen at the end of a run (the robot stays level).
    """

    axis: str
    amplitude: float
    linear: float
    quadratic: float
    points: np.ndarray
    method: str = "steady-force"
    residual: float = 0.0
    max_change: float = 0.0
    max_tilt: float = 0.0


def effective_inertia(axis: str, hull: HullParams = HullParams()) -> float:
    """m of the axis's loop: rigid body + added mass (kg for surge/heave, kg m^2 for yaw)."""
    i = _axis_index(axis)
    if i < 3:
        return hull.mass + hull.added_mass[i]
    return hull.inertia[i - 3] + hull.added_mass[i]


# ------------------------------------------------------------------------------ checks
def _axis_index(axis) -> int:
    if axis not in AXES:
        raise ConfigError(f"axis={axis!r} is invalid; allowed: {', '.join(AXES)}")
    return AXES[axis]


def _check_amplitude(amplitude, fin: FinParams) -> float:
    ok = isinstance(amplitude, (int, float)) and not isinstance(amplitude, bool)
    if not (ok and math.isfinite(amplitude) and 0.0 <= amplitude <= fin.a_max):
        raise ConfigError(f"amplitude={amplitude!r} rad is invalid; allowed: a number in [0, a_max={fin.a_max}]")
    return float(amplitude)


def _check_loads(name: str, values) -> list[float]:
    try:
        v = [float(x) for x in values]
    except (TypeError, ValueError):
        raise ConfigError(f"{name}={values!r} is invalid; allowed: a sequence of finite non-zero numbers") from None
    if not v or not all(math.isfinite(x) and x != 0.0 for x in v):
        raise ConfigError(f"{name}={values!r} is invalid; allowed: a sequence of finite non-zero numbers")
    if len({abs(x) for x in v}) < 2:
        raise ConfigError(f"{name}={values!r} has fewer than two distinct magnitudes; allowed: at least two "
                          "(two unknowns, d and d2)")
    return v


def _cycle_ticks(name: str, seconds, tw: Twin) -> int:
    """Ticks of a duration that must be a whole number of fin cycles (2 pi / omega)."""
    period = 2.0 * math.pi / tw.fin.omega
    ok = isinstance(seconds, (int, float)) and not isinstance(seconds, bool) and math.isfinite(seconds)
    cycles = round(seconds / period) if ok else -1
    if not ok or seconds < 0 or cycles == 0 or abs(cycles * period - seconds) > 1e-9:
        raise ConfigError(f"{name}={seconds!r} s is invalid; allowed: a whole positive number of fin cycles "
                          f"({period:g} s each)")
    n = round(seconds / tw.control_period)
    if abs(n * tw.control_period - seconds) > 1e-9:
        raise ConfigError(f"{name}={seconds!r} s is not a whole number of control periods ({tw.control_period} s)")
    return int(n)


def _check_settle(settle_s) -> float | None:
    if settle_s is None:
        return None
    ok = isinstance(settle_s, (int, float)) and not isinstance(settle_s, bool)
    if not (ok and math.isfinite(settle_s) and settle_s >= 0):
        raise ConfigError(f"settle_s={settle_s!r} s is invalid; allowed: None (automatic) or a number >= 0")
    return float(settle_s)


# ------------------------------------------------------------------------------ experiments
def _twin(hull: HullParams, fin: FinParams, amplitude: float) -> Twin:
    tw = Twin(scene=False, hull=hull, fin=fin, eta0=DEFAULT_ETA0)
    tw.command(FinCommand(np.full(4, amplitude), np.zeros(4)))  # Eq. 4, held for the whole run
    return tw


def _rig_inertia(j: int, hull: HullParams) -> float:
    """Rigid + added inertia of nu's component j (kg or kg m^2): scales the rig's loop gains."""
    return hull.mass + hull.added_mass[j] if j < 3 else hull.inertia[j - 3] + hull.added_mass[j]


def _run_rig(tw: Twin, hull: HullParams, i: int, *, load: float | None, speed: float | None,
             n_settle: int, n_avg: int) -> tuple[list[float], list[float]]:
    """Run the twin on the rig and return the mean force on axis i (N or N m, net buoyancy left out)
    and the mean velocity of axis i over each of two averaging windows after ``n_settle`` ticks.

    The rig: every tick it applies a body wrench (Twin.set_external_wrench) made of net_buoyancy
    down (cancels the buoyancy), on axis i either the constant ``load`` or a PI velocity loop to
    ``speed`` (towing), and PI velocity loops to 0 on the HELD_AXES other than i (a carriage on
    rails: the robot keeps its place and heading while one axis moves). Roll and pitch are left to
    the restoring moment. Loop gains: Kp_j = m_j / TOW_TIME_CONSTANT, Ki_j = Kp_j / TOW_INTEGRAL_TIME."""
    dt = tw.control_period
    loops = {j: 0.0 for j in HELD_AXES if j != i}
    if speed is not None:
        loops[i] = speed
    gains = {j: (_rig_inertia(j, hull) / TOW_TIME_CONSTANT,
                 _rig_inertia(j, hull) / TOW_TIME_CONSTANT / TOW_INTEGRAL_TIME) for j in loops}
    integral = dict.fromkeys(loops, 0.0)
    nu = [0.0] * 6
    forces, speeds = [0.0, 0.0], [0.0, 0.0]
    for k in range(n_settle + 2 * n_avg):
        w = [0.0] * 6
        w[2] = hull.net_buoyancy
        for j, target in loops.items():
            kp, ki = gains[j]
            e = target - nu[j]
            integral[j] += ki * e * dt
            w[j] += integral[j] + kp * e
        if load is not None:
            w[i] += load
        tw.set_external_wrench(w)
        tw.advance()
        nu = tw.true_state().nu.tolist()
        if k >= n_settle:
            window = (k - n_settle) // n_avg
            forces[window] += w[i] - (hull.net_buoyancy if i == 2 else 0.0)
            speeds[window] += nu[i]
    return [f / n_avg for f in forces], [v / n_avg for v in speeds]


def _fit(axis: str, amplitude: float, points: np.ndarray, method: str, max_change: float, max_tilt: float):
    f, v = points[:, 0], points[:, 1]
    keep = np.abs(v) > 0.0
    if np.unique(np.round(np.abs(v[keep]), 12)).size < 2:
        raise ConfigError(f"the {axis} loads gave fewer than two distinct non-zero speeds ({v.tolist()}); "
                          "allowed: loads that move the robot at two speeds at least")
    f, v = f[keep], v[keep]
    x = np.column_stack([np.ones_like(v), np.abs(v)])
    (d, d2), *_ = np.linalg.lstsq(x, f / v, rcond=None)
    fit_f = d * v + d2 * np.abs(v) * v
    residual = float(np.sqrt(np.mean(((fit_f - f) / f) ** 2)))
    return DampingFit(axis, amplitude, float(d), float(d2), points, method, residual, max_change, max_tilt)


def effective_damping(
    axis: str,
    amplitude: float,
    *,
    forces=None,
    settle_s: float | None = None,
    average_s: float = 2.0,
    hull: HullParams = HullParams(),
    fin: FinParams = FinParams(),
) -> DampingFit:
    """Free-running identification of one axis at fin amplitude ``amplitude`` (rad).

    For each load in ``forces`` (N for surge/heave, N m for yaw; default DEFAULT_FORCES[axis], each
    with both signs), a fresh twin in open water flaps all fins at ``amplitude``, zero-direction 0
    (net thrust zero by Eq. 5's symmetry), carries the load as a constant body wrench on the rig of
    :func:`_run_rig` (buoyancy cancelled, the other held axes at rest), runs ``settle_s`` (default:
    SETTLE_TIME_CONSTANTS reference time constants m / sqrt(|F| d2), rounded up to whole fin
    cycles), then two windows of ``average_s`` (a whole number of fin cycles). The last window's
    mean velocity is the point; its change from the window before is the settling check
    (``max_change``). Fit: F = d v + d2 |v| v (module docstring)."""
    i = _axis_index(axis)
    a = _check_amplitude(amplitude, fin)
    loads = _check_loads("forces", forces if forces is not None else
                         [s * x for x in DEFAULT_FORCES[axis] for s in (1.0, -1.0)])
    settle = _check_settle(settle_s)
    m = effective_inertia(axis, hull)
    d2_ref = hull.quadratic_damping[i]
    points, changes, tilts = [], [], []
    for load in loads:
        tw = _twin(hull, fin, a)
        n_avg = _cycle_ticks("average_s", average_s, tw)
        n_cycle = round(2.0 * math.pi / fin.omega / tw.control_period)
        if settle is None:
            s = SETTLE_TIME_CONSTANTS * m / math.sqrt(abs(load) * d2_ref)
            n_settle = n_cycle * math.ceil(s / (n_cycle * tw.control_period))
        else:
            n_settle = round(settle / tw.control_period)
        _, (v0, v1) = _run_rig(tw, hull, i, load=load, speed=None, n_settle=n_settle, n_avg=n_avg)
        points.append((load, v1))
        changes.append(abs(v1 - v0) / max(abs(v1), 1e-12))
        tilts.append(float(np.abs(tw.true_state().eta[3:5]).max()))
    return _fit(axis, a, np.array(points), "steady-force", max(changes), max(tilts))


def towed_damping(
    axis: str,
    amplitude: float,
    *,
    speeds=None,
    settle_s: float = 20.0,
    average_s: float = 4.0,
    hull: HullParams = HullParams(),
    fin: FinParams = FinParams(),
) -> DampingFit:
    """Towing-carriage identification of one axis at fin amplitude ``amplitude`` (rad).

    For each speed in ``speeds`` (m/s or rad/s; default DEFAULT_SPEEDS[axis], each with both signs)
    a fresh twin (fins as in :func:`effective_damping`) is held at that speed on the axis by the
    rig's PI velocity loop (:func:`_run_rig`); after ``settle_s`` the mean force the loop applies
    over the last of two ``average_s`` windows (whole fin cycles) is the drag at that window's mean
    speed. Fit as :func:`effective_damping`; ``max_change`` compares the two windows' forces."""
    i = _axis_index(axis)
    a = _check_amplitude(amplitude, fin)
    targets = _check_loads("speeds", speeds if speeds is not None else
                           [s * x for x in DEFAULT_SPEEDS[axis] for s in (1.0, -1.0)])
    settle = _check_settle(settle_s)
    points, changes, tilts = [], [], []
    for target in targets:
        tw = _twin(hull, fin, a)
        n_avg = _cycle_ticks("average_s", average_s, tw)
        (f0, f1), (_, v1) = _run_rig(tw, hull, i, load=None, speed=target,
                                     n_settle=round(settle / tw.control_period), n_avg=n_avg)
        points.append((f1, v1))
        changes.append(abs(f1 - f0) / max(abs(f1), 1e-12))
        tilts.append(float(np.abs(tw.true_state().eta[3:5]).max()))
    return _fit(axis, a, np.array(points), "towed", max(changes), max(tilts))


# ------------------------------------------------------------------------------ Routh
def routh_margins(fits, *, gains: PIDGains = PIDGains(), hull: HullParams = HullParams()) -> list[dict]:
    """Routh test of Eq. 42's loop per fit: m s^3 + (Kd + d) s^2 + Kp s + Ki (module docstring).

    Returns one dict per fit: axis, amplitude, m (HullParams: rigid + added), d (fit.linear),
    Kp, Kd, Ki (``gains``, Table 4 by default), lhs = (Kd + d) Kp, rhs = m Ki, d_required
    = m Ki / Kp - Kd (the d at which lhs = rhs; inf when Kp = 0), stable (all coefficients positive
    and lhs > rhs; with Ki = 0 the loop is a PD loop, stable when Kd + d > 0 and Kp > 0).

    The third-order model leaves out the fins' own lags (the 0.5 s lock-in of the realised thrust,
    the filters of Eqs. 33-34), which only remove phase margin: a failed test is conclusive, a
    passed one is necessary, not sufficient."""
    rows = []
    for fit in fits:
        if not isinstance(fit, DampingFit):
            raise ConfigError(f"fits contains {fit!r}; allowed: DampingFit objects")
        i = _axis_index(fit.axis)
        m = effective_inertia(fit.axis, hull)
        kp, kd, ki = float(gains.kp[i]), float(gains.kd[i]), float(gains.ki[i])
        d = float(fit.linear)
        lhs, rhs = (kd + d) * kp, m * ki
        stable = (kd + d) > 0.0 and kp > 0.0 and ki >= 0.0 and lhs > rhs
        rows.append(dict(axis=fit.axis, amplitude=fit.amplitude, m=m, d=d, Kp=kp, Kd=kd, Ki=ki,
                         lhs=lhs, rhs=rhs, d_required=(rhs / kp - kd) if kp > 0 else math.inf,
                         stable=bool(stable)))
    return rows


# ------------------------------------------------------------------------------ per parameter set
RIG_AMPLITUDES: tuple[float, ...] = (0.2, 0.4, 0.8, 1.2)
"""rad, amplitudes of the towing-rig table."""


def rig_damping_table(set_name: str = "derived", amplitudes=RIG_AMPLITUDES) -> dict[str, list[float]]:
    """The four flapping fins' linear damping per axis (surge, sway, heave N s/m; yaw N m s/rad) on the
    towing rig of :mod:`ucat_twin.plant.rig` for the named parameter set."""
    from ucat_twin.core.paramsets import parameter_set
    from ucat_twin.plant import rig

    p = parameter_set(set_name)
    return {axis: [rig.linear_damping(axis, a, hull=p.hull, fin=p.fin) for a in amplitudes] for axis in rig.RIG_AXES}


def routh_table(set_name: str = "derived", amplitudes=RIG_AMPLITUDES, gains: PIDGains = PIDGains()) -> list[dict]:
    """Routh test of Eq. 42 per axis (surge, heave, yaw) and amplitude with the set's inertia and the
    rig's linear damping (:func:`rig_damping_table`): rows as :func:`routh_margins`."""
    from ucat_twin.core.paramsets import parameter_set

    p = parameter_set(set_name)
    table = rig_damping_table(set_name, amplitudes)
    fits = [DampingFit(axis, a, d, 0.0, np.zeros((0, 2)), "towed-rig")
            for axis in AXES for a, d in zip(amplitudes, table[axis])]
    return routh_margins(fits, gains=gains, hull=p.hull)


def fin_thrust_against_inflow(set_name: str = "derived", amplitudes=(0.4, 0.8, 1.2),
                              inflows=tuple(np.linspace(0.0, 0.4, 9))) -> dict:
    """Cycle-mean force of the FR fin along its zero-direction at each inflow speed (m/s) and
    amplitude (rad), beside Eq. 32's still-water value (:func:`ucat_twin.plant.rig.fin_thrust_inflow`)."""
    from ucat_twin.core.paramsets import parameter_set
    from ucat_twin.plant import rig

    p = parameter_set(set_name)
    out = {"inflow": list(map(float, inflows)), "amplitudes": list(amplitudes), "force": {}, "eq32": {}}
    for a in amplitudes:
        out["force"][a] = rig.fin_thrust_inflow("FR", a, inflows, hull=p.hull, fin=p.fin).tolist()
        out["eq32"][a] = rig.eq32_thrust(a, p.fin)
    return out


def thrust_inflow_figure(path, curves: dict[str, dict]) -> None:
    """renders/fin_thrust_inflow.png: one fin's thrust against inflow per set and amplitude, Eq. 32's
    still-water value dashed."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from ucat_twin.core.io import atomic_path

    fig, ax = plt.subplots(figsize=(8.0, 5.0), dpi=100)
    colors = {0.4: "#1f77b4", 0.8: "#2ca02c", 1.2: "#d62728"}
    styles = {"derived": "-", "lab_sim": ":"}
    for name, c in curves.items():
        for a in c["amplitudes"]:
            ax.plot(c["inflow"], c["force"][a], styles.get(name, "-"), marker="o", ms=3, color=colors.get(a),
                    label=f"{name}, A = {a} rad")
    for a, f in next(iter(curves.values()))["eq32"].items():
        ax.axhline(f, color=colors.get(a), ls="--", lw=0.9)
    ax.axvspan(0.045, 0.072, color="0.85", zorder=0, label="ellipse speed (Table 3)")
    ax.set_xlabel("inflow along the fin's zero-direction (robot speed), m/s")
    ax.set_ylabel("cycle-mean force along the zero-direction, N")
    ax.set_title("One fin (FR) on the towing rig; dashed: Eq. 32's still-water thrust")
    ax.grid(True, alpha=0.3)
    ax.legend(fontsize=7, ncol=2)
    with atomic_path(path) as tmp:
        fig.savefig(tmp, format="png")
    plt.close(fig)


def open_loop_surge_check(set_name: str = "derived", demand: float = 5.0) -> dict:
    """The 5 N surge demand of scenario open_loop_surge: Eq. 28's two front fins at f = X / (2 cos psi_f)
    (Eq. 32's amplitude), the rear fins idle. Predicted steady speeds: the Lab sim reference drag
    sqrt(X / 56); the set's own hull drag sqrt(X / X_uu); and the rig's force balance (the speed at
    which the towing rig's mean surge force with these fin commands is zero: hull drag, the blades'
    damping and the thrust law together)."""
    from ucat_twin.core.paramsets import fluid_drag_of, parameter_set
    from ucat_twin.core.params import HullParams, thrust_constant
    from ucat_twin.plant import rig
    from scipy.optimize import brentq

    p = parameter_set(set_name)
    f = demand / (2.0 * math.cos(p.fin.psi_f))
    a = math.acos(1.0 - f / thrust_constant(p.fin))
    amps = [a, 0.0, 0.0, a]

    def x_force(u: float) -> float:
        return float(rig.towed_wrench(amps, velocity=(u, 0.0, 0.0), hull=p.hull, fin=p.fin)[0])

    x_uu = fluid_drag_of(p.hull)[0]
    return {"set": set_name, "fin_force_N": f, "amplitude_rad": a,
            "reference_drag_speed": math.sqrt(demand / HullParams().quadratic_damping[0]),
            "hull_drag_speed": math.sqrt(demand / x_uu), "hull_x_uu": x_uu,
            "rig_balance_speed": brentq(x_force, 0.02, 1.0, xtol=1e-4)}


def rig_markdown(set_names=None, amplitudes=RIG_AMPLITUDES) -> str:
    """``--rig --markdown``: the towing rig's linear damping per axis and amplitude and the Routh
    verdict of Eq. 42 per axis, for every parameter set, as Markdown tables."""
    from ucat_twin.core.paramsets import PARAMETER_SETS
    from ucat_twin.plant import rig

    units = {"surge": "N s/m", "sway": "N s/m", "heave": "N s/m", "yaw": "N m s/rad"}
    out = []
    for name in set_names or PARAMETER_SETS:
        table = rig_damping_table(name, amplitudes)
        out += [f"**`{name}`**: the four flapping fins' linear damping on the towing rig", "",
                "| A (rad) | " + " | ".join(f"{ax} ({units.get(ax, '-')})" for ax in rig.RIG_AXES) + " |",
                "|---:|" + "---:|" * len(rig.RIG_AXES)]
        out += [f"| {a:g} | " + " | ".join(f"{table[ax][k]:.4g}" for ax in rig.RIG_AXES) + " |"
                for k, a in enumerate(amplitudes)]
        rows = routh_table(name, amplitudes)
        out += ["", f"Routh test of Eq. 42 on `{name}` (Table 4's gains; m: rigid + added inertia)", "",
                "| axis | m | needs d > | " + " | ".join(f"A = {a:g}" for a in amplitudes) + " |",
                "|---|---:|---:|" + "---|" * len(amplitudes)]
        for axis in AXES:
            r = [x for x in rows if x["axis"] == axis]
            out.append(f"| {axis} | {r[0]['m']:.4g} | {r[0]['d_required']:.4g} | " + " | ".join(
                f"d {x['d']:.4g}: {'stable' if x['stable'] else 'UNSTABLE'}" for x in r) + " |")
        out.append("")
    return "\n".join(out)


def thrust_inflow_markdown(curves: dict[str, dict], checks: list[dict]) -> str:
    """``--thrust-inflow --markdown``: one fin's cycle-mean force against inflow per set and
    amplitude beside Eq. 32's still-water value, and the open-loop surge check of each set."""
    out = []
    for name, c in curves.items():
        out += [f"**`{name}`**: cycle-mean force of fin FR along its zero-direction (N) against the inflow (m/s)", "",
                "| A (rad) | Eq. 32 | " + " | ".join(f"U = {u:.2f}" for u in c["inflow"]) + " |",
                "|---:|---:|" + "---:|" * len(c["inflow"])]
        out += [f"| {a:g} | {c['eq32'][a]:.3f} | " + " | ".join(f"{f:.3f}" for f in c["force"][a]) + " |"
                for a in c["amplitudes"]]
        out.append("")
    out += ["Open-loop surge check (scenario `open_loop_surge`'s demand through Eq. 28 and Eq. 32): predicted "
            "steady speeds (m/s)", "",
            "| set | front fin force (N) | amplitude (rad) | Lab sim reference drag | the set's hull drag | "
            "rig force balance |", "|---|---:|---:|---:|---:|---:|"]
    out += [f"| `{c['set']}` | {c['fin_force_N']:.4g} | {c['amplitude_rad']:.4g} | {c['reference_drag_speed']:.4g} | "
            f"{c['hull_drag_speed']:.4g} | {c['rig_balance_speed']:.4g} |" for c in checks]
    return "\n".join(out) + "\n"


def _write_markdown(path: str, command: str, body: str) -> None:
    from ucat_twin.core.io import write_text

    write_text(path, f"<!-- written by `{command}`; regenerate it rather than edit it -->\n{body}")


# ------------------------------------------------------------------------------ CLI
def main(argv=None) -> int:
    """``python -m ucat_twin.app.identify [--amplitudes 0 0.4 0.8 1.2] [--no-tow]``: the damping table
    (steady-force fit, and the towed fit at small speeds) and the Routh verdict per axis/amplitude;
    ``--rig [--parameters derived]``: the towing-rig damping and Routh table of a parameter set;
    ``--thrust-inflow FILE.png``: the thrust-against-inflow figure of both sets and the open-loop
    surge check."""
    p = argparse.ArgumentParser(prog="python -m ucat_twin.app.identify", description=__doc__.split("\n\n")[0])
    p.add_argument("--amplitudes", type=float, nargs="+", default=list(AMPLITUDES), help="fin amplitudes, rad")
    p.add_argument("--no-tow", action="store_true", help="skip the towed (velocity-held) identification")
    p.add_argument("--rig", action="store_true", help="towing-rig damping and Routh table of --parameters")
    p.add_argument("--parameters", default="derived", choices=("derived", "lab_sim"), help="parameter set")
    p.add_argument("--thrust-inflow", type=str, default=None, metavar="PNG",
                   help="write the thrust-against-inflow figure and print the open-loop surge check")
    p.add_argument("--markdown", type=str, default=None, metavar="FILE.md",
                   help="with --rig (every parameter set) or --thrust-inflow: also write the tables as Markdown")
    args = p.parse_args(argv)
    if args.markdown is not None and (not args.markdown.endswith(".md") or not (args.rig or args.thrust_inflow)):
        p.error(f"--markdown {args.markdown!r}: a FILE.md, with --rig or --thrust-inflow")
    if args.thrust_inflow:
        curves = {name: fin_thrust_against_inflow(name) for name in ("derived", "lab_sim")}
        thrust_inflow_figure(args.thrust_inflow, curves)
        for name, c in curves.items():
            for a in c["amplitudes"]:
                print(f"{name:8s} A={a:.1f} Eq.32 {c['eq32'][a]:.3f} N; " +
                      ", ".join(f"U={u:.2f}: {f:.3f}" for u, f in zip(c["inflow"], c["force"][a])))
        checks = [open_loop_surge_check(name) for name in ("derived", "lab_sim")]
        for c in checks:
            print(c)
        if args.markdown:
            _write_markdown(args.markdown, f"python -m ucat_twin.app.identify --thrust-inflow {args.thrust_inflow} "
                            f"--markdown {args.markdown}", thrust_inflow_markdown(curves, checks))
        return 0
    if args.rig:
        table = rig_damping_table(args.parameters)
        print(f"{args.parameters}: towing-rig linear damping at A = {RIG_AMPLITUDES} rad")
        for axis, vals in table.items():
            print(f"  {axis:6s} " + " ".join(f"{v:9.4f}" for v in vals))
        for r in routh_table(args.parameters):
            print(f"  {r['axis']:6s} A={r['amplitude']:.1f} m={r['m']:.3f} d={r['d']:.4f} needs d > "
                  f"{r['d_required']:.3f}: {'stable' if r['stable'] else 'UNSTABLE'}")
        if args.markdown:
            _write_markdown(args.markdown, f"python -m ucat_twin.app.identify --rig --markdown {args.markdown}",
                            rig_markdown())
        return 0
    units = {"surge": ("N s/m", "N s2/m2"), "heave": ("N s/m", "N s2/m2"), "yaw": ("N m s/rad", "N m s2/rad2")}
    print(f"{'A rad':>6} {'axis':>5} {'method':>12} {'d':>9} {'d2':>9} {'resid':>6} {'settle':>8} "
          f"{'tilt':>7}  {'d_req':>6} {'(Kd+d)Kp':>9} {'m Ki':>7} routh   units")
    for a in args.amplitudes:
        for axis in AXES:
            fits = [effective_damping(axis, a)]
            if not args.no_tow:
                fits.append(towed_damping(axis, a))
            for fit, r in zip(fits, routh_margins(fits)):
                print(f"{a:6.2f} {axis:>5} {fit.method:>12} {fit.linear:9.3f} {fit.quadratic:9.3f} "
                      f"{fit.residual:6.3f} {fit.max_change:8.1e} {fit.max_tilt:7.1e}  {r['d_required']:6.2f} "
                      f"{r['lhs']:9.3f} {r['rhs']:7.3f} {'stable' if r['stable'] else 'UNSTABLE'} "
                      f"{units[axis][0]}, {units[axis][1]} ({NU_NAMES[AXES[axis]]})", flush=True)
    return 0


__all__ = [
    "AXES",
    "AMPLITUDES",
    "DEFAULT_FORCES",
    "DEFAULT_SPEEDS",
    "DampingFit",
    "effective_inertia",
    "effective_damping",
    "towed_damping",
    "routh_margins",
    "RIG_AMPLITUDES",
    "rig_damping_table",
    "routh_table",
    "fin_thrust_against_inflow",
    "thrust_inflow_figure",
    "open_loop_surge_check",
    "rig_markdown",
    "thrust_inflow_markdown",
    "main",
]

if __name__ == "__main__":  # pragma: no cover
    raise SystemExit(main())
