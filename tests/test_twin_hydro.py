"""Hydrodynamics of the twin: calibrated drag per axis (terminal velocities), added mass (step
responses at several headings, the stability of the method, what it relies on in MuJoCo),
Fossen's C_A terms, restoring moments, buoyant rise, water current, determinism."""

from __future__ import annotations

import math
from dataclasses import replace

import mujoco
import numpy as np
import pytest

from ucat_twin.plant import mjcf as mdl
from ucat_twin.core.frames import pose_to_mj
from ucat_twin.core.types import FinCommand
from ucat_twin.core.kinematics import rotation
from ucat_twin.core.params import GRAVITY, FinParams, HullParams
from ucat_twin.plant.twin import Twin

HULL = HullParams()
REF_DAMPING = dict(zip("XYZKMN", HULL.quadratic_damping))
# what the calibration gives for the axes it cannot match (the lab sim's sway is inconsistent with
# its own projected areas: side 0.124 m^2 < top 0.164 m^2, yet 551 > 361)
TWIN_DAMPING = {"Y": 108.6, "K": 0.402, "M": 2.26}


def terminal_coefficient(axis: int, load: float, duration: float, **hull_changes) -> float:
    """Quadratic damping coefficient load / v^2 from the terminal velocity under a constant body
    force (axis 0-2) or torque (3-5), fins idle at zero-direction 0."""
    hull = replace(HULL, net_buoyancy=0.0, **hull_changes)
    tw = Twin(scene=False, hull=hull, eta0=[0, 0, 0.5, 0, 0, 0])
    w = np.zeros(6)
    w[axis] = load
    tw.set_external_wrench(w)
    for _ in range(int(round(duration / tw.control_period))):
        tw.advance()
    v = tw.true_state().nu[axis]
    return load / v**2


@pytest.mark.parametrize("axis, load, duration", [(0, 40.0, 8.0), (2, 60.0, 6.0), (5, 1.0, 10.0)])
def test_drag_matches_reference_within_15_percent(axis, load, duration):
    """Hull + idle fins reproduce 56|u|u surge, 361|w|w heave, 0.7226|r|r yaw within 15%
    (measured: -0.05%, +0.02%, +0.7%)."""
    k = terminal_coefficient(axis, load, duration)
    ref = HULL.quadratic_damping[axis]
    assert k == pytest.approx(ref, rel=0.15)
    assert k == pytest.approx(ref, rel=0.02)  # the calibration is tighter than the requirement


@pytest.mark.parametrize("axis, load, duration, key", [(1, 30.0, 6.0, "Y"), (3, 0.2, 8.0, "K"), (4, 0.5, 10.0, "M")])
def test_other_axes_have_the_documented_damping(axis, load, duration, key):
    """Sway, roll and pitch cannot all be matched by one ellipsoid (docs/model.md): they stay where the
    calibration puts them (roll and pitch measured without the restoring moment, bg = 0)."""
    k = terminal_coefficient(axis, load, duration, bg=0.0)
    assert k == pytest.approx(TWIN_DAMPING[key], rel=0.05)


# ------------------------------------------------------------------------------- added mass
def step_response(axis: int, load: float, heading_deg: float, ticks: int = 20) -> np.ndarray:
    """Mean body-frame acceleration over the first ``ticks`` ticks from rest under a step wrench."""
    hull = replace(HULL, net_buoyancy=0.0, bg=0.0)  # no buoyancy or restoring moment in the way
    tw = Twin(scene=False, hull=hull, eta0=[0, 0, 0.5, 0, 0, math.radians(heading_deg)])
    w = np.zeros(6)
    w[axis] = load
    tw.set_external_wrench(w)
    for _ in range(ticks):
        tw.advance()
    return tw.true_state().nu / (ticks * tw.control_period)


@pytest.mark.parametrize("heading", [0.0, 45.0, 90.0])
@pytest.mark.parametrize("axis, load", [(0, 10.0), (1, 10.0), (2, 10.0), (5, 1.0)])
def test_step_force_accelerates_with_added_mass(heading, axis, load):
    """The acceleration a = F / (m + m_added) within 10% in surge, sway, heave and for a yaw torque, at
    headings 0, 45 and 90 degrees; a surge force stays a surge force when the robot has turned."""
    acc = step_response(axis, load, heading)
    if axis < 3:
        inertia = HULL.mass + HULL.added_mass[axis]
    else:
        inertia = HULL.inertia[axis - 3] + HULL.added_mass[axis]
    assert acc[axis] * inertia / load == pytest.approx(1.0, abs=0.10)
    assert acc[axis] * inertia / load == pytest.approx(1.0, abs=0.03)  # measured within 2.1%
    others = np.delete(acc, axis)
    assert np.abs(others).max() < 0.02 * abs(acc[axis])


def test_without_added_mass_the_response_is_the_rigid_body():
    """The same step with the added mass removed accelerates 1 + m_A/m times faster: the test above
    measures the added mass, not something else."""
    hull = replace(HULL, net_buoyancy=0.0, bg=0.0, added_mass=(0.0,) * 6)
    tw = Twin(scene=False, hull=hull, eta0=[0, 0, 0.5, 0, 0, 0])
    tw.set_external_wrench([0, 0, 10.0, 0, 0, 0])
    for _ in range(5):  # short: without the added mass the heave drag builds up fast
        tw.advance()
    assert tw.true_state().nu[2] / 0.05 == pytest.approx(10.0 / HULL.mass, rel=0.02)


@pytest.mark.parametrize("attitude_deg", [(30.0, 20.0, 45.0), (-25.0, 35.0, 120.0)])
def test_step_response_is_body_frame_at_any_attitude(attitude_deg):
    """The added mass is the body-frame armature of body-axis dofs: the step response is the same
    with the robot rolled, pitched and turned (where a world-frame added mass R M_A R^T would mix
    heave's 149 kg into surge and sway)."""
    phi, theta, psi = np.radians(attitude_deg)
    hull = replace(HULL, net_buoyancy=0.0, bg=0.0)
    for axis, load in ((0, 10.0), (1, 10.0), (2, 10.0)):
        tw = Twin(scene=False, hull=hull, eta0=[0, 0, 0.5, phi, theta, psi])
        w = np.zeros(6)
        w[axis] = load
        tw.set_external_wrench(w)
        for _ in range(20):
            tw.advance()
        acc = tw.true_state().nu / 0.2
        assert acc[axis] * (HULL.mass + HULL.added_mass[axis]) / load == pytest.approx(1.0, abs=0.03)
        assert np.abs(np.delete(acc, axis)).max() < 0.02 * abs(acc[axis])


def test_hull_armature_is_the_added_mass():
    """The hull's dofs (ball: body rotation; slides: body translation) carry M_A as armature, and
    the slides sit at zero between ticks (the anchor follows the hull)."""
    tw = Twin(scene=False, eta0=[0.3, -0.2, 0.5, 0.1, 0.2, 0.3])
    m = tw.model
    ball = m.jnt_dofadr[m.joint(mdl.ATTITUDE_JOINT).id]
    np.testing.assert_allclose(m.dof_armature[ball : ball + 3], HULL.added_mass[3:])
    for k, name in enumerate(mdl.SLIDE_JOINTS):
        assert m.dof_armature[m.jnt_dofadr[m.joint(name).id]] == HULL.added_mass[k]
    tw.set_external_wrench([10, 5, -5, 0.1, 0.2, 0.3])
    for _ in range(30):
        tw.advance()
    slides = [tw.data.qpos[m.jnt_qposadr[m.joint(n).id]] for n in mdl.SLIDE_JOINTS]
    assert slides == [0.0, 0.0, 0.0]
    # the anchor is where the hull is: MuJoCo's kinematics agree with the twin's state
    mujoco.mj_forward(m, tw.data)
    np.testing.assert_allclose(tw.data.xpos[tw.hull_body_id], pose_to_mj(tw.true_state().eta)[0], atol=1e-12)


def test_mujoco_facts_the_design_relies_on():
    """MuJoCo 4.0.1: dof_armature written after compilation enters the mass matrix at the next
    mj_forward, without mj_setConst; mj_setConst would move the state back to qpos0 and recompute
    geom_fluid (so the twin never calls it)."""
    m = mdl.build_model()
    d = mujoco.MjData(m)
    slide = m.jnt_dofadr[m.joint("surge").id]
    qs = m.jnt_qposadr[m.joint("surge").id]
    m.dof_armature[slide] = 77.0
    d.qpos[qs] = 0.25
    mujoco.mj_forward(m, d)
    full = np.zeros((m.nv, m.nv))
    mujoco.mj_fullM(m, d, full)
    assert full[slide, slide] == pytest.approx(HULL.mass + 77.0)
    g = m.geom(mdl.HULL_FLUID_GEOM).id
    assert m.geom_fluid[g, 6] * m.opt.density == pytest.approx(HULL.added_mass[0])
    mujoco.mj_setConst(m, d)
    assert d.qpos[qs] == 0.0  # the state is gone
    assert m.geom_fluid[g, 6] * m.opt.density != pytest.approx(HULL.added_mass[0])  # overrides too


def test_net_buoyancy_and_restoring_moment_on_the_rig():
    """Held at 20 deg of roll (then of pitch), the robot pushes up with its net buoyancy and twists
    back with B' BG sin(20 deg), as buoyancy acting BG above the CoG must; B' is the buoyancy of
    all but the fins, which are neutral by themselves (B' = W - 4 m_fin g + net buoyancy)."""
    lift = (HULL.mass - 4 * FinParams().mass) * GRAVITY + HULL.net_buoyancy
    for k in (3, 4):
        eta = np.array([0, 0, 0.5, 0, 0, 0.4])
        eta[k] = math.radians(20)
        tw = Twin(scene=False, clamped=True, eta0=eta)
        for _ in range(20):
            tw.advance()
        w = tw.rig_wrench_body()
        r = rotation(*eta[3:6])
        np.testing.assert_allclose(r @ w[:3], [0, 0, -HULL.net_buoyancy], atol=1e-6)  # earth frame: up
        assert w[k] == pytest.approx(-lift * HULL.bg * math.sin(math.radians(20)), rel=1e-3)
        assert abs(w[7 - k]) < 1e-6 and abs(w[5]) < 1e-6


def test_fluid_overrides_survive_stepping():
    """The reference added mass written into geom_fluid (virtual masses) stays there while stepping."""
    tw = Twin(scene=False)
    g = tw.model.geom(mdl.HULL_FLUID_GEOM).id
    for _ in range(5):
        tw.advance()
    np.testing.assert_allclose(tw.model.geom_fluid[g, 6:12] * tw.water.density, HULL.added_mass, rtol=1e-12)


def fossen_rigid_plus_added(tau: np.ndarray, eta0: np.ndarray, t_end: float, current=np.zeros(3)):
    """Fossen's 6-DOF equations without drag or restoring forces, in a uniform current v_c:
    M_RB nu' + C_RB(nu) nu + M_A nu_r' + C_A(nu_r) nu_r = tau, nu_r = nu - (R^T v_c, 0), so
    nu_r' = nu' + (omega x R^T v_c, 0) (CoG at the origin, diagonal inertia and added mass),
    integrated by SciPy."""
    from scipy.integrate import solve_ivp

    from ucat_twin.core.kinematics import jacobian

    m, inertia = HULL.mass, np.array(HULL.inertia)
    a1, a2 = np.array(HULL.added_mass[:3]), np.array(HULL.added_mass[3:])
    mass = np.concatenate([m + a1, inertia + a2])

    def rhs(_t, x):
        v, w = x[6:9], x[9:12]
        c_b = rotation(*x[3:6]).T @ current
        vr = v - c_b
        crb = np.concatenate([m * np.cross(w, v), np.cross(w, inertia * w)])
        ca = np.concatenate([np.cross(w, a1 * vr), np.cross(vr, a1 * vr) + np.cross(w, a2 * w)])
        frame = np.concatenate([a1 * np.cross(w, c_b), np.zeros(3)])
        return np.concatenate([jacobian(x[:6]) @ x[6:], (tau - crb - ca - frame) / mass])

    return solve_ivp(rhs, (0, t_end), np.concatenate([eta0, np.zeros(6)]), rtol=1e-9, atol=1e-11, dense_output=True)


@pytest.mark.parametrize("current, control_period", [((0.0, 0.0, 0.0), 0.01), ((0.2, -0.1, 0.05), 0.002)])
def test_matches_fossens_equations_in_a_manoeuvre(current, control_period):
    """End to end: with drag and buoyancy switched off (density 1e-6, so only the added-mass terms
    remain, which do not scale with it here), a constant body wrench that makes the robot surge,
    turn and tumble follows Fossen's rigid-body + added-mass equations (M_A armature, C_A from the
    ellipsoid terms, the frame term): within 4% of the largest speed (linear, angular) over 3 s.
    In a current the frame term changes faster (the current turns with the body): held for 10 ms
    ticks it leaves 10% on the roll rate of this violent manoeuvre (rates up to 1.6 rad/s), so the
    current case checks the model at 2 ms ticks (the error shrinks with the tick: it is the hold)."""
    from ucat_twin.core.params import WaterParams

    tau = np.array([6.0, 0.0, 1.0, 0.05, 0.1, 0.4])
    eta0 = np.array([0.0, 0.0, 0.5, 0.2, -0.1, 0.3])
    ref = fossen_rigid_plus_added(tau, eta0, 3.0, np.array(current))
    water = replace(WaterParams(), density=1e-6, viscosity=0.0)
    from ucat_twin.core.params import SimParams

    tw = Twin(scene=False, water=water, hull=replace(HULL, net_buoyancy=0.0, bg=0.0), eta0=eta0, current=current,
              sim=SimParams(timestep=0.002, control_period=control_period))
    tw.set_external_wrench(tau)
    got, want = [], []
    for _ in range(int(round(3.0 / control_period))):
        tw.advance()
        got.append(tw.true_state().nu)
        want.append(ref.sol(tw.t)[6:])
    got, want = np.array(got), np.array(want)
    span = np.abs(want).max(axis=0)
    assert span[3:].min() > 0.1  # it does rotate about every axis
    err = np.abs(got - want).max(axis=0)
    assert err[:3].max() < 0.04 * span[:3].max() and err[3:].max() < 0.04 * span[3:].max(), (err, span)


def test_stays_stable_under_violent_commands():
    """All fins at full amplitude with zero-directions jumping every 0.2 s: no divergence, bounded
    speeds (the fin drive and the frame term stay stable)."""
    tw = Twin(scene=False)
    rng = np.random.default_rng(1)
    z = np.zeros(4)
    peak = []
    for k in range(2000):
        if k % 20 == 0:
            z = rng.uniform(-math.pi, math.pi, 4)
        tw.command(FinCommand(np.full(4, 1.2), z))
        tw.advance()
        peak.append(np.abs(tw.true_state().nu))
    first, last = np.max(peak[:1000], axis=0), np.max(peak[1000:], axis=0)
    assert np.all(first[:3] < 1.0) and np.all(first[3:] < 10.0), first
    assert np.all(last < 1.5 * first), (first, last)  # stationary, not growing


def test_coriolis_added_mass_is_fossens():
    """MuJoCo's ellipsoid terms with the reference virtual masses = -C_A(nu) nu of Fossen's model
    (Munk moment included): compare the hull's fluid wrench with and without them."""
    tw = Twin(scene=False)
    m, d = tw.model, tw.data
    g = m.geom(mdl.HULL_FLUID_GEOM).id
    ball = m.jnt_dofadr[m.joint(mdl.ATTITUDE_JOINT).id]
    rng = np.random.default_rng(5)
    a1, a2 = np.array(HULL.added_mass[:3]), np.array(HULL.added_mass[3:])
    s = np.array([1.0, -1.0, -1.0])
    for _ in range(5):
        tw.reset(eta0=[0, 0, 0.5, *rng.uniform(-0.5, 0.5, 3)])
        nu = rng.normal(0, 0.3, 6)
        d.qvel[ball : ball + 3] = s * nu[3:]  # body angular velocity, MuJoCo frame
        d.qvel[ball + 3 : ball + 6] = s * nu[:3]  # body-axis slides

        def fluid_wrench(with_added_mass: bool) -> np.ndarray:
            m.geom_fluid[g, 6:9] = a1 / m.opt.density if with_added_mass else 0.0
            m.geom_fluid[g, 9:12] = a2 / m.opt.density if with_added_mass else 0.0
            mujoco.mj_forward(m, d)
            f = d.qfrc_fluid[ball : ball + 6]
            return np.concatenate([s * f[3:], s * f[:3]])

        w = fluid_wrench(True) - fluid_wrench(False)
        v, om = nu[:3], nu[3:]
        expected = -np.concatenate([np.cross(om, a1 * v), np.cross(v, a1 * v) + np.cross(om, a2 * om)])
        np.testing.assert_allclose(w, expected, atol=1e-9)


# ------------------------------------------------------------------------------- hydrostatics
def peaks(x: np.ndarray) -> list[tuple[int, float]]:
    return [(k, x[k]) for k in range(1, len(x) - 1) if abs(x[k]) >= abs(x[k - 1]) and abs(x[k]) > abs(x[k + 1])]


@pytest.mark.parametrize("k, inertia", [(3, HULL.inertia[0] + HULL.added_mass[3]), (4, HULL.inertia[1] + HULL.added_mass[4])])
def test_released_at_20_degrees_returns_to_level(k, inertia):
    """Released at 20 deg of roll (pitch), the robot swings back towards level with the
    period of the restoring moment W BG sin(angle) and the oscillation decays."""
    eta = np.array([0, 0, 0.5, 0, 0, 0.3])
    eta[k] = math.radians(20)
    tw = Twin(scene=False, hull=replace(HULL, net_buoyancy=0.0), eta0=eta)
    x = []
    for _ in range(1200):
        tw.advance()
        x.append(tw.true_state().eta[k])
    x = np.array(x)
    p = peaks(x)
    amps = [abs(v) for _, v in p]
    assert len(amps) >= 4
    assert all(a1 < a0 for a0, a1 in zip(amps, amps[1:]))  # decaying
    assert amps[0] < math.radians(15) and amps[-1] < math.radians(8)
    period = 2 * (p[2][0] - p[1][0]) * tw.control_period
    omega_n = math.sqrt(HULL.mass * GRAVITY * HULL.bg / inertia)
    assert period == pytest.approx(2 * math.pi / omega_n, rel=0.1)


def test_idle_robot_rises_at_the_rate_buoyancy_and_heave_damping_imply():
    """With fins idle it rises as w(t) = -w_T tanh(t / tau), w_T = sqrt(B / Z_|w|w),
    tau = (m + Z_wdot) / (Z_|w|w w_T): the net buoyancy against the heave damping and mass."""
    tw = Twin(scene=False, eta0=[0, 0, 0.8, 0, 0, 0])
    for _ in range(800):
        tw.advance()
    st = tw.true_state()
    w_t = math.sqrt(HULL.net_buoyancy / HULL.quadratic_damping[2])
    tau = (HULL.mass + HULL.added_mass[2]) / (HULL.quadratic_damping[2] * w_t)
    t = st.t
    assert st.nu[2] == pytest.approx(-w_t * math.tanh(t / tau), rel=0.05)
    assert 0.8 - st.eta[2] == pytest.approx(w_t * tau * math.log(math.cosh(t / tau)), rel=0.05)
    assert abs(st.nu[0]) < 1e-3 and abs(st.nu[1]) < 1e-3  # straight up


def test_drifts_with_the_current():
    """With fins idle the robot drifts toward the current's (earth-frame) velocity."""
    current = np.array([0.3, -0.15, 0.0])
    tw = Twin(scene=False, hull=replace(HULL, net_buoyancy=0.0), current=current)
    lag = []
    for k in range(3000):
        tw.advance()
        if k % 500 == 499:
            st = tw.true_state()
            v_earth = rotation(*st.eta[3:6]) @ st.nu[:3]
            lag.append(np.linalg.norm(v_earth - current))
    # quadratic drag closes the gap like 1 / (1 + t / tau): slowly, but always
    assert all(b < a for a, b in zip(lag, lag[1:]))
    assert lag[-1] < 0.12 * np.linalg.norm(current)
    cos = v_earth @ current / (np.linalg.norm(v_earth) * np.linalg.norm(current))
    assert cos > math.cos(math.radians(3))
    tw.set_current([0, 0, 0])
    assert np.all(tw.model.opt.wind == 0)


def test_runs_are_deterministic():
    def run():
        tw = Twin(scene=False)
        for k in range(200):
            tw.command(FinCommand([0.9, 0.4, 0.7, 0.2], [0.1 * k % 3, 0.5, -1.0, 2.0]))
            tw.advance()
        return tw.data.qpos.copy(), tw.data.qvel.copy()

    (q1, v1), (q2, v2) = run(), run()
    assert q1.tobytes() == q2.tobytes() and v1.tobytes() == v2.tobytes()
