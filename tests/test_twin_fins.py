"""Fins: geometry of Eq. 5 in the compiled model, the MJCF's defaults, mass properties, fin tracking,
and the drag-model thrust measured on a rig (the clamped twin), with the full wrench-map sign
pattern of Eq. 5 and the twin's effective moment arms."""

from __future__ import annotations

import math

import mujoco
import numpy as np
import pytest

from ucat_twin.plant import mjcf as mdl
from ucat_twin.core.frames import vec_to_ned
from ucat_twin.core.types import FinCommand
from ucat_twin.core.params import FIN_NAMES, AllocationParams, FinParams, HullParams, SimParams, thrust_constant
from ucat_twin.plant.rig import measure_fin_tracking
from ucat_twin.plant.twin import Twin

PSI_F = math.radians(30.0)
# Eq. 5 written out (the paper's rows, M arms = 1): columns d/df_i for zero-direction phi
SX = {"FR": 1, "RR": -1, "RL": -1, "FL": 1}  # signs of c(psi_f) c(phi_i) f_i in tau_x
SY = {"FR": -1, "RR": -1, "RL": 1, "FL": 1}  # signs of s(psi_f) c(phi_i) f_i in tau_y
SK = {"FR": 1, "RR": 1, "RL": -1, "FL": -1}  # tau_Phi / M_Phi, on s(phi_i) f_i
SM = {"FR": -1, "RR": 1, "RL": 1, "FL": -1}  # tau_theta / M_theta, on s(phi_i) f_i
SN = {"FR": -1, "RR": 1, "RL": -1, "FL": 1}  # tau_psi / M_psi, on c(phi_i) f_i


def eq5_column(name: str, phi: float, arms=(0.15, 0.26, 0.29)) -> np.ndarray:
    c, s = math.cos(phi), math.sin(phi)
    return np.array(
        [SX[name] * math.cos(PSI_F) * c, SY[name] * math.sin(PSI_F) * c, s,
         arms[0] * SK[name] * s, arms[1] * SM[name] * s, arms[2] * SN[name] * c]
    )


@pytest.fixture(scope="module")
def model():
    return mdl.build_model()


# ------------------------------------------------------------------------------- geometry
@pytest.mark.parametrize("name", FIN_NAMES)
def test_thrust_direction_is_eq5(name):
    for phi in (0.0, 0.4, -1.1, math.pi / 2, 2.5, math.pi):
        np.testing.assert_allclose(mdl.thrust_direction(name, phi), eq5_column(name, phi)[:3], atol=1e-12)


def test_zero_direction_0_front_fins_push_forward():
    for name in FIN_NAMES:
        dx = mdl.thrust_direction(name, 0.0)[0]
        assert (dx > 0) == name.startswith("F")
        assert mdl.thrust_direction(name, math.pi / 2)[2] == pytest.approx(1.0)  # z down: pushes down


@pytest.mark.parametrize("i, name", list(enumerate(FIN_NAMES)))
def test_compiled_fin_hinge_and_blade(model, i, name):
    """In the compiled model, turning hinge i by phi puts the blade along -d_i(phi): the hinge
    angle is Eq. 4's fin angle, the blade points away from the thrust, r_c from the axis."""
    d = mujoco.MjData(model)
    fin = FinParams()
    qadr = model.jnt_qposadr[model.joint(mdl.hinge_name(name)).id]
    for phi in (0.0, 0.5, -0.9, math.pi / 2, 3.0):
        d.qpos[qadr] = phi
        mujoco.mj_forward(model, d)
        hull = model.body("hull").id
        r_hull = d.xmat[hull].reshape(3, 3)
        hinge_mj = d.xanchor[model.joint(mdl.hinge_name(name)).id] - d.xpos[hull]
        blade_mj = d.geom_xpos[model.geom(mdl.blade_name(name)).id] - d.xpos[hull]
        hinge = vec_to_ned(r_hull.T @ hinge_mj)
        blade = vec_to_ned(r_hull.T @ blade_mj)
        np.testing.assert_allclose(hinge, mdl.mount_point(name, fin), atol=1e-12)
        np.testing.assert_allclose(blade - hinge, -fin.r_c * mdl.thrust_direction(name, phi), atol=1e-12)
        axis = vec_to_ned(r_hull.T @ d.xaxis[model.joint(mdl.hinge_name(name)).id])
        np.testing.assert_allclose(axis, mdl.hinge_axis(name), atol=1e-12)


def test_mount_points_front_right_is_front_starboard():
    np.testing.assert_allclose(mdl.mount_point("FR"), [0.226, 0.096, 0.0])
    np.testing.assert_allclose(mdl.mount_point("RL"), [-0.226, -0.096, 0.0])


def test_xml_defaults_match_parameters():
    """models/ucat.xml on its own (no parameter writing) compiles to the same robot as the
    default parameters: the file is not stale."""
    raw = mujoco.MjModel.from_xml_path(str(mdl.ROBOT_XML))
    built = mdl.build_model()
    for field in ("body_pos", "body_quat", "body_mass", "body_inertia", "body_ipos", "body_gravcomp",
                  "jnt_axis", "dof_armature", "geom_size", "geom_pos", "actuator_gainprm", "actuator_biasprm"):
        a, b = getattr(raw, field), getattr(built, field)
        if field == "dof_armature":
            a, b = a[6:], b[6:]  # hull armature is written after compilation (apply_model_overrides)
        np.testing.assert_allclose(a, b, rtol=1e-6, atol=1e-7, err_msg=field)
    np.testing.assert_allclose(raw.geom_fluid[:, :6], built.geom_fluid[:, :6], atol=1e-9)
    assert raw.opt.timestep == built.opt.timestep and raw.opt.density == built.opt.density


def test_mass_properties(model):
    """Total mass 19 kg, rigid-body inertia of the parameter sheet about the CoG (fins at 0),
    all weight compensated except the net buoyancy, lifted 0.02 m above the CoG."""
    hull = HullParams()
    d = mujoco.MjData(model)
    mujoco.mj_forward(model, d)
    hid = model.body("hull").id
    assert model.body_subtreemass[hid] == pytest.approx(hull.mass, abs=1e-9)
    full = np.zeros((model.nv, model.nv))
    mujoco.mj_fullM(model, d, full)
    rb = full[:6, :6] - np.diag(model.dof_armature[:6])  # dofs: ball (body rotation), body slides
    np.testing.assert_allclose(np.diag(rb)[3:], hull.mass, atol=1e-9)
    np.testing.assert_allclose(np.diag(rb)[:3], hull.inertia, rtol=1e-5)
    assert np.abs(rb[:3, :3] - np.diag(np.diag(rb[:3, :3]))).max() < 1e-9  # fins' products cancel
    np.testing.assert_allclose(model.dof_armature[:6], [*hull.added_mass[3:], *hull.added_mass[:3]])
    # net vertical force and its point of action
    up = np.array([0, 0, 1.0])
    lift = sum(model.body_gravcomp[b] * model.body_mass[b] * 9.81 for b in range(model.nbody))
    assert lift - hull.mass * 9.81 == pytest.approx(hull.net_buoyancy, abs=1e-9)
    cob = model.body("cob").id
    assert d.xipos[cob] @ up - d.xipos[hid] @ up == pytest.approx(hull.bg, abs=1e-12)
    for name in FIN_NAMES:
        assert model.body_gravcomp[model.body(mdl.fin_body_name(name)).id] == 1.0


# ------------------------------------------------------------------------------- tracking
def test_fin_tracks_1p2_rad_at_2hz():
    """A fin tracks 1.2 rad at 2 Hz with small lag (measured: ratio 1.001, lag 0.34 ms)."""
    r = measure_fin_tracking(1.2, cycles=2)
    assert np.all(np.abs(r["amplitude_ratio"] - 1.0) < 0.02), r
    assert np.all(np.abs(r["lag_ms"]) < 3.0), r
    assert np.all(r["max_error"] < 0.03), r


def test_thrust_comes_from_the_realised_motion():
    """During the first cycle the lock-in sees a fin that has only started: the realised amplitude
    (and thrust) lags the command; after a full cycle it equals it."""
    tw = Twin(scene=False)
    cmd = FinCommand([0.8, 0, 0, 0], [0, 0, 0, 0])
    for _ in range(12):
        tw.command(cmd)
        tw.advance()
    assert tw.realised_amplitude[0] < 0.5
    assert tw.thrust[0] < 0.5 * thrust_constant() * (1 - math.cos(0.8))
    for _ in range(50):
        tw.command(cmd)
        tw.advance()
    assert tw.realised_amplitude[0] == pytest.approx(0.8, rel=0.02)
    assert tw.thrust[0] == pytest.approx(thrust_constant() * (1 - math.cos(0.8)), rel=0.04)
    assert np.all(tw.thrust[1:] < 1e-6)


def test_zero_direction_is_not_wrapped():
    """A zero-direction of 2 pi + 0.3 turns the fin to 2 pi + 0.3 (hinges are unlimited) and
    thrusts along d(0.3)."""
    tw = Twin(scene=False)
    z = 2 * math.pi + 0.3
    cmd = FinCommand([0.6, 0, 0, 0], [z, 0, 0, 0])
    for _ in range(100):
        tw.command(cmd)
        tw.advance()
    assert tw.realised_zero_direction[0] == pytest.approx(z, abs=0.02)
    f = tw.thrust[0]
    np.testing.assert_allclose(tw.thrust_wrench_body()[:3], f * mdl.thrust_direction("FR", 0.3), atol=0.02 * f)


# ------------------------------------------------------------------------------- rig
SIM = SimParams()
K = thrust_constant()


def rig_run(fin: int, amplitude: float, zero_direction: float, cycles: float = 3.0):
    """Clamped twin, one fin driven: per-tick rig wrenches over the last cycle and the applied thrust."""
    tw = Twin(scene=False, clamped=True)
    a = np.zeros(4)
    z = np.zeros(4)
    a[fin], z[fin] = amplitude, zero_direction
    cmd = FinCommand(a, z)
    n = int(round(cycles * 50))
    ws, applied = [], []
    for k in range(n):
        tw.command(cmd)
        tw.advance()
        if k >= n - 50:
            ws.append(tw.rig_wrench_body())
            applied.append(tw.thrust_wrench_body())
    return np.array(ws), np.mean(applied, axis=0), tw


@pytest.fixture(scope="module")
def rig_static():
    tw = Twin(scene=False, clamped=True)
    ws = []
    for k in range(60):
        tw.advance()
        if k >= 10:
            ws.append(tw.rig_wrench_body())
    return np.mean(ws, axis=0)


def test_rig_reads_the_net_buoyancy(rig_static):
    """Fins idle: the robot pushes the rig up (Fossen -Z) with its net buoyancy, nothing else."""
    np.testing.assert_allclose(rig_static, [0, 0, -HullParams().net_buoyancy, 0, 0, 0], atol=1e-6)


@pytest.fixture(scope="module")
def wrench_map(rig_static):
    """Cycle-mean rig wrench (net buoyancy removed) for each fin and zero-direction."""
    out = {}
    for i, name in enumerate(FIN_NAMES):
        for phi in (0.0, math.pi / 2, math.pi, -math.pi / 2):
            ws, applied, tw = rig_run(i, 0.8, phi)
            out[name, phi] = (ws.mean(axis=0) - rig_static, ws.std(axis=0), applied, tw)
    return out


@pytest.mark.parametrize("name", FIN_NAMES)
@pytest.mark.parametrize("phi", [0.0, math.pi / 2])
def test_rig_force_is_drag_model_times_eq5_column(wrench_map, name, phi):
    """A = 0.8 rad gives a cycle-mean force f(0.8) x Eq. 5's (X, Y, Z) column within 5%,
    and a moment equal to that force about the fin's own hinge point."""
    w = wrench_map[name, phi][0]
    f = K * (1.0 - math.cos(0.8))
    expected_force = f * eq5_column(name, phi)[:3]
    assert np.linalg.norm(w[:3] - expected_force) < 0.05 * f, (w, expected_force)
    moment = np.cross(mdl.mount_point(name), w[:3])
    np.testing.assert_allclose(w[3:], moment, atol=0.01 * f * 0.25)


@pytest.mark.parametrize("name", FIN_NAMES)
@pytest.mark.parametrize("phi", [0.0, math.pi / 2, math.pi, -math.pi / 2])
def test_rig_wrench_has_eq5_sign_pattern(wrench_map, name, phi):
    """For every fin and zero-direction in {0, pi/2, pi, -pi/2}, the realised 6-component wrench has
    the signs of Eq. 5 (components that Eq. 5 makes zero stay below 3% of the thrust)."""
    w = wrench_map[name, phi][0]
    col = eq5_column(name, phi)
    f = K * (1.0 - math.cos(0.8))
    for k in range(6):
        if abs(col[k]) > 1e-9:
            assert np.sign(w[k]) == np.sign(col[k]), (k, w, col)
            assert abs(w[k]) > 0.05 * f * abs(col[k])
        else:
            assert abs(w[k]) < 0.03 * f, (k, w)


def test_side_forces_oscillate_but_average_out(wrench_map):
    """MuJoCo's fluid model on the flapping blade: large oscillating side forces (the paper's
    non-modelled ones), whose cycle mean is small beside the thrust."""
    f = K * (1.0 - math.cos(0.8))
    for key, (mean, std, applied, _tw) in wrench_map.items():
        assert np.linalg.norm(mean[:3] - applied[:3]) < 0.03 * f, key  # rig - applied thrust
        assert std[:3].max() > 0.3 * f, key  # the oscillation is there and it is large


def test_effective_moment_arms_from_geometry_and_rig(wrench_map):
    arms = mdl.effective_moment_arms()
    fin = FinParams()
    assert arms.m_phi == pytest.approx(fin.mount_y)
    assert arms.m_theta == pytest.approx(fin.mount_x)
    assert arms.m_psi == pytest.approx(fin.mount_x * math.sin(fin.psi_f) + fin.mount_y * math.cos(fin.psi_f))
    a = AllocationParams()
    assert (arms.paper_m_phi, arms.paper_m_theta, arms.paper_m_psi) == (a.m_phi, a.m_theta, a.m_psi)
    # the rig sees the same arms: roll and pitch per unit of vertical force, yaw per unit of H force
    w_v = wrench_map["FR", math.pi / 2][0]
    w_h = wrench_map["FR", 0.0][0]
    h = math.hypot(w_h[0], w_h[1])  # the horizontal force H = f cos(phi)
    assert abs(w_v[3] / w_v[2]) == pytest.approx(arms.m_phi, rel=0.03)
    assert abs(w_v[4] / w_v[2]) == pytest.approx(arms.m_theta, rel=0.03)
    assert abs(w_h[5] / h) == pytest.approx(arms.m_psi, rel=0.05)


def test_wrench_matrix_matches_eq5_with_twin_arms():
    """fin_wrench_matrix = Eq. 6's B with the twin's arms: same zero pattern and signs."""
    b = mdl.fin_wrench_matrix()
    arms = mdl.effective_moment_arms()
    for i, name in enumerate(FIN_NAMES):
        np.testing.assert_allclose(b[:, i], eq5_column(name, 0.0, (arms.m_phi, arms.m_theta, arms.m_psi)), atol=1e-12)
        np.testing.assert_allclose(
            b[:, 4 + i], eq5_column(name, math.pi / 2, (arms.m_phi, arms.m_theta, arms.m_psi)), atol=1e-12
        )
