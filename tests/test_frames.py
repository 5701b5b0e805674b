"""NED/Fossen <-> MuJoCo conversion (ucat_twin/frames.py): one test per degree of freedom, checked
against MuJoCo's own kinematics of a free body, plus round trips and the twin's fast path."""

from __future__ import annotations

import math

import mujoco
import numpy as np
import pytest

from ucat_twin.core import frames
from ucat_twin.core.kinematics import rotation

# Free-joint oracles for these tests only (the twin has no free joint; it hangs under an anchor
# with body-axis slides). Each is composed from the package's one conversion (vec_to_mj/vec_to_ned
# and quat_to_rotmat), so the tests check that conversion against MuJoCo's own free-joint motion.
def nu_to_freejoint(nu, quat_mj):
    """nu = [u, v, w, p, q, r] (Fossen body) -> free-joint qvel (world linear, body angular; MuJoCo)."""
    nu = np.asarray(nu, dtype=float)
    r_mj = frames.quat_to_rotmat(quat_mj)
    return np.concatenate([r_mj @ frames.vec_to_mj(nu[:3]), frames.vec_to_mj(nu[3:6])])


def freejoint_to_nu(qvel6_mj, quat_mj):
    qv = np.asarray(qvel6_mj, dtype=float)
    r_mj = frames.quat_to_rotmat(quat_mj)
    return np.concatenate([frames.vec_to_ned(r_mj.T @ qv[:3]), frames.vec_to_ned(qv[3:6])])


def mj_world_wrench_to_body(wrench_world_mj, quat_mj):
    w = np.asarray(wrench_world_mj, dtype=float)
    r_mj = frames.quat_to_rotmat(quat_mj)
    return np.concatenate([frames.vec_to_ned(r_mj.T @ w[:3]), frames.vec_to_ned(r_mj.T @ w[3:6])])


FREE_BODY = """
<mujoco>
  <option gravity="0 0 0"/>
  <worldbody>
    <body name="b"><freejoint/><geom type="box" size="0.3 0.2 0.1" mass="1"/>
      <site name="nose" pos="1 0 0"/><site name="port" pos="0 1 0"/><site name="up" pos="0 0 1"/>
    </body>
  </worldbody>
</mujoco>
"""


@pytest.fixture(scope="module")
def free_body():
    m = mujoco.MjModel.from_xml_string(FREE_BODY)
    return m, mujoco.MjData(m)


def place(m, d, eta):
    pos, quat = frames.pose_to_mj(eta)
    d.qpos[:3], d.qpos[3:7] = pos, quat
    mujoco.mj_forward(m, d)


def site(m, d, name):
    return d.site_xpos[m.site(name).id].copy()


@pytest.mark.parametrize("k, value", [(0, 1.5), (1, 1.5), (2, 0.7)])
def test_position_per_axis(free_body, k, value):
    """x north = MuJoCo x; y east = MuJoCo -y (MuJoCo y is west); depth z = MuJoCo -z."""
    m, d = free_body
    eta = np.zeros(6)
    eta[k] = value
    place(m, d, eta)
    expected_mj = [np.array([value, 0, 0]), np.array([0, -value, 0]), np.array([0, 0, -value])][k]
    np.testing.assert_allclose(d.xpos[1], expected_mj, atol=1e-12)
    np.testing.assert_allclose(frames.pose_to_ned(d.qpos[:3], d.qpos[3:7]), eta, atol=1e-12)


def test_yaw_turns_nose_east(free_body):
    """psi = +90 deg (NED, z down): the nose points east, i.e. MuJoCo -y."""
    m, d = free_body
    place(m, d, [0, 0, 0, 0, 0, math.pi / 2])
    np.testing.assert_allclose(site(m, d, "nose"), [0, -1, 0], atol=1e-12)


def test_pitch_raises_nose(free_body):
    """theta = +30 deg (nose up in Fossen): the nose goes up, MuJoCo +z."""
    m, d = free_body
    place(m, d, [0, 0, 0, 0, math.radians(30), 0])
    nose = site(m, d, "nose")
    assert nose[2] == pytest.approx(math.sin(math.radians(30)), abs=1e-12)
    assert nose[0] == pytest.approx(math.cos(math.radians(30)), abs=1e-12)


def test_roll_lowers_starboard(free_body):
    """phi = +30 deg (starboard down in Fossen): the port side (MuJoCo body +y) goes up."""
    m, d = free_body
    place(m, d, [0, 0, 0, math.radians(30), 0, 0])
    port = site(m, d, "port")
    assert port[2] == pytest.approx(math.sin(math.radians(30)), abs=1e-12)
    up = site(m, d, "up")  # MuJoCo body up = Fossen -z_b
    np.testing.assert_allclose(frames.vec_to_ned(up), rotation(math.radians(30), 0, 0) @ [0, 0, -1], atol=1e-12)


@pytest.mark.parametrize("k", range(6))
def test_velocity_per_dof(free_body, k):
    """nu component k alone -> MuJoCo free-joint velocity -> the motion MuJoCo integrates."""
    m, d = free_body
    eta = np.array([0.2, -0.3, 0.4, 0.1, -0.2, 0.7])
    place(m, d, eta)
    nu = np.zeros(6)
    nu[k] = 0.5
    d.qvel[:] = nu_to_freejoint(nu, d.qpos[3:7])
    mujoco.mj_forward(m, d)
    # MuJoCo's own reading of the body velocity (object velocity, local frame: [ang, lin])
    v6 = np.zeros(6)
    mujoco.mj_objectVelocity(m, d, mujoco.mjtObj.mjOBJ_BODY, 1, v6, 1)
    nu_mj = np.concatenate([frames.vec_to_ned(v6[3:]), frames.vec_to_ned(v6[:3])])
    np.testing.assert_allclose(nu_mj, nu, atol=1e-12)
    np.testing.assert_allclose(freejoint_to_nu(d.qvel, d.qpos[3:7]), nu, atol=1e-12)


def test_euler_rates_match_mujoco_integration(free_body):
    """eta_dot = J(eta) nu (Eq. 1) agrees with MuJoCo's integration of the free joint."""
    from ucat_twin.core.kinematics import jacobian

    m, d = free_body
    eta = np.array([0.0, 0.0, 0.5, 0.2, -0.1, 0.4])
    nu = np.array([0.3, -0.1, 0.2, 0.05, -0.08, 0.1])
    place(m, d, eta)
    d.qvel[:] = nu_to_freejoint(nu, d.qpos[3:7])
    dt = 1e-6
    m.opt.timestep = dt
    mujoco.mj_step(m, d)
    eta1 = frames.pose_to_ned(d.qpos[:3], d.qpos[3:7])
    np.testing.assert_allclose((eta1 - eta) / dt, jacobian(eta) @ nu, rtol=1e-4, atol=1e-6)
    m.opt.timestep = 0.002


@pytest.mark.parametrize("k", range(6))
def test_body_wrench_per_component(free_body, k):
    """A Fossen body wrench through xfrc_applied produces the body acceleration it should."""
    m, d = free_body
    place(m, d, [0, 0, 0, 0.3, -0.2, 1.0])
    d.qvel[:] = 0
    w = np.zeros(6)
    w[k] = 1.0
    d.xfrc_applied[1] = frames.body_wrench_to_mj_world(w, d.qpos[3:7])
    mujoco.mj_forward(m, d)
    acc_world_lin = d.qacc[:3]
    acc = np.concatenate([frames.vec_to_ned(frames.quat_to_rotmat(d.qpos[3:7]).T @ acc_world_lin),
                          frames.vec_to_ned(d.qacc[3:6])])
    mass = m.body_mass[1]
    inertia = m.body_inertia[1]  # MuJoCo body axes = Fossen body axes up to sign: same diagonal
    expected = w / np.concatenate([[mass] * 3, inertia])
    np.testing.assert_allclose(acc, expected, atol=1e-9)
    np.testing.assert_allclose(mj_world_wrench_to_body(d.xfrc_applied[1], d.qpos[3:7]), w, atol=1e-12)
    d.xfrc_applied[1] = 0


def test_current_is_an_earth_vector():
    np.testing.assert_array_equal(frames.world_ned_to_mj([0.1, 0.2, 0.3]), [0.1, -0.2, -0.3])


def test_round_trips_random():
    rng = np.random.default_rng(7)
    for _ in range(200):
        eta = np.concatenate([rng.uniform(-3, 3, 3), rng.uniform(-3, 3, 1), rng.uniform(-1.4, 1.4, 1), rng.uniform(-3, 3, 1)])
        pos, quat = frames.pose_to_mj(eta)
        back = frames.pose_to_ned(pos, quat)
        np.testing.assert_allclose(back[:3], eta[:3], atol=1e-12)
        np.testing.assert_allclose(np.cos(back[3:] - eta[3:]), 1.0, atol=1e-12)
        nu = rng.normal(size=6)
        np.testing.assert_allclose(freejoint_to_nu(nu_to_freejoint(nu, quat), quat), nu, atol=1e-12)


def test_fast_path_matches_reference_functions():
    """body_state_to_ned (the twin's per-tick path) = pose_to_ned, and nu = S (body velocities)."""
    rng = np.random.default_rng(3)
    for _ in range(100):
        eta = np.concatenate([rng.uniform(-2, 2, 3), rng.uniform(-3, 3, 1), rng.uniform(-1.4, 1.4, 1), rng.uniform(-3, 3, 1)])
        pos, quat = frames.pose_to_mj(eta)
        v_body, w_body = rng.normal(size=3), rng.normal(size=3)
        e, n, r = frames.body_state_to_ned(pos, quat, v_body, w_body)
        np.testing.assert_allclose(e, frames.pose_to_ned(pos, quat), atol=1e-12)
        np.testing.assert_allclose(n, np.concatenate([frames.vec_to_ned(v_body), frames.vec_to_ned(w_body)]), atol=1e-15)
        np.testing.assert_allclose(np.reshape(r, (3, 3)), frames.quat_to_rotmat(quat), atol=1e-12)
