"""The flapping blades on the towing rig (ucat_twin.plant.rig) against a blade-element model that
this test computes on its own: separated-flow normal force 1/2 rho C_N |v_n| v_n on strips of the
0.18 x 0.10 m rectangle, integrated over a fin cycle. Short tows (1 s settle + 0.5 s average)."""

import math

import numpy as np
import pytest

from ucat_twin.core import paramsets as ps
from ucat_twin.core.params import WaterParams, thrust_constant
from ucat_twin.plant import rig

AMPLITUDES = (0.2, 0.4, 0.8, 1.2)
SIGNS = ((1, -1), (-1, -1), (-1, 1), (1, 1))  # FR, RR, RL, FL (Eq. 5)


def blade_element_wrench(fin, amplitude, velocity, yaw_rate, c_n, rho=997.0, n_t=200, n_r=12, n_s=6, fins=(0, 1, 2, 3)):
    """Cycle-mean (6,) wrench of the four blades' normal forces, the robot at `velocity` (body) and
    `yaw_rate`, fins flapping phi = A sin(omega t) about their hinges (zero-direction 0)."""
    v_body = np.asarray(velocity, float)
    w_body = np.array([0.0, 0.0, yaw_rate])
    t = np.arange(n_t) / n_t * 2 * math.pi / fin.omega
    phi = amplitude * np.sin(fin.omega * t)[:, None, None]  # (t, r, s)
    phidot = amplitude * fin.omega * np.cos(fin.omega * t)[:, None, None]
    r = (fin.r_c + (np.arange(n_r) + 0.5) / n_r * fin.blade_chord - fin.blade_chord / 2)[None, :, None]
    s = ((np.arange(n_s) + 0.5) / n_s * fin.blade_span - fin.blade_span / 2)[None, None, :]
    da = fin.blade_chord / n_r * fin.blade_span / n_s
    z = np.array([0.0, 0.0, 1.0])
    total = np.zeros(6)
    for sx, sy in (SIGNS[i] for i in fins):
        h = np.array([sx * math.cos(fin.psi_f), sy * math.sin(fin.psi_f), 0.0])
        a = np.cross(h, z)
        hinge = np.array([sx * fin.mount_x, -sy * fin.mount_y, fin.mount_z])
        c, sn = np.cos(phi)[..., None], np.sin(phi)[..., None]
        # Rodrigues about a (a is perpendicular to both -h and z)
        chord = -h * c + np.cross(a, -h) * sn
        normal = z * c + np.cross(a, z) * sn
        p = hinge + r[..., None] * chord + s[..., None] * a
        v = v_body + np.cross(w_body, p) + phidot[..., None] * r[..., None] * np.cross(a, chord)
        vn = np.sum(normal * v, axis=-1, keepdims=True)
        f = -0.5 * rho * c_n * np.abs(vn) * vn * da * normal
        total[:3] += f.sum(axis=(0, 1, 2))
        total[3:] += np.cross(p, f).sum(axis=(0, 1, 2))
    return total / n_t


def blade_element_damping(fin, axis, amplitude, c_n, speed):
    i = rig.RIG_AXES[axis]

    def f(sign):
        v = np.zeros(3)
        if axis == "yaw":
            return blade_element_wrench(fin, amplitude, v, sign * speed, c_n)[i]
        v[i] = sign * speed
        return blade_element_wrench(fin, amplitude, v, 0.0, c_n)[i]

    return -(f(1.0) - f(-1.0)) / (2 * speed)


@pytest.fixture(scope="module")
def derived():
    return ps.parameter_set("derived")


@pytest.mark.parametrize("axis", ["surge", "sway", "heave", "yaw"])
def test_flapping_fins_damp_positively_like_normal_force_paddles(derived, axis):
    """The linear damping of the four flapping fins (zero net thrust) is positive on every
    axis at every amplitude, and within a factor 2 of the blade-element normal-force model."""
    speed = 0.02 if axis == "yaw" else 0.005
    for a in AMPLITUDES:
        d_twin = rig.linear_damping(axis, a, speed=speed, hull=derived.hull, fin=derived.fin)
        d_be = blade_element_damping(derived.fin, axis, a, ps.BLADE_CN, speed)
        assert d_be > 0
        assert d_twin > 0, (axis, a, d_twin)
        assert 0.5 < d_twin / d_be < 2.0, (axis, a, d_twin, d_be)


def test_the_lab_sim_blades_push_the_robot_along():
    """The first landing's blades (C_Kutta 1.0 > C_blunt 0.6) damp surge negatively at 0.4 rad: the
    artefact the derived set removes (docs/model.md, the towing rig)."""
    p = ps.parameter_set("lab_sim")
    assert rig.linear_damping("surge", 0.4, hull=p.hull, fin=p.fin) < -2.0


def test_idle_fins_add_no_linear_damping(derived):
    for axis in ("surge", "heave", "yaw"):
        assert abs(rig.linear_damping(axis, 0.0, hull=derived.hull, fin=derived.fin)) < 1e-9


def test_thrust_at_zero_inflow_is_the_thrust_law_and_falls_with_inflow(derived):
    """One fin on the rig: at U = 0 the cycle-mean force along its zero-direction is Eq. 32's
    still-water thrust (the blade's own mean fluid force is small); it falls with inflow, by the
    blades' normal-force damping alone (the thrust law has no inflow term: not counted twice)."""
    a = 0.8
    f = rig.fin_thrust_inflow("FR", a, [0.0, 0.2, 0.4], hull=derived.hull, fin=derived.fin)
    f32 = thrust_constant(derived.fin, WaterParams()) * (1 - math.cos(a))
    assert f[0] == pytest.approx(f32, rel=0.03)
    assert f[0] > f[1] > f[2]
    # the loss at small inflow against the blade-element damping of that one fin along d(0)
    d = np.array([math.cos(derived.fin.psi_f), -math.sin(derived.fin.psi_f), 0.0])
    u = 0.005
    be = [blade_element_wrench(derived.fin, a, sg * u * d, 0.0, ps.BLADE_CN, fins=(0,))[:3] @ d for sg in (1, -1)]
    slope_be = -(be[0] - be[1]) / (2 * u)
    fu = rig.fin_thrust_inflow("FR", a, [u, -u], hull=derived.hull, fin=derived.fin)
    slope_twin = -(fu[0] - fu[1]) / (2 * u)
    assert slope_be > 0 and 0.5 < slope_twin / slope_be < 2.0, (slope_twin, slope_be)


def test_derived_hinges_give_the_papers_roll_and_pitch_arms(derived):
    """The derived hinge points make the twin's effective roll and pitch arms Eq. 5's M_Phi =
    0.15 and M_theta = 0.26 m (within 1 %); the 30 degree fins then give a yaw arm of 0.26 m (0.29 in
    Eq. 5). The Lab sim placement stays in lab_sim."""
    from ucat_twin.plant import mjcf

    arms = mjcf.effective_moment_arms(derived.fin)
    assert arms.m_phi == pytest.approx(0.15, rel=0.01)
    assert arms.m_theta == pytest.approx(0.26, rel=0.01)
    assert arms.m_psi == pytest.approx(0.26 * 0.5 + 0.15 * math.cos(math.radians(30)), rel=1e-9)
    lab = mjcf.effective_moment_arms(ps.parameter_set("lab_sim").fin)
    assert lab.m_phi == pytest.approx(0.096) and lab.m_theta == pytest.approx(0.226)


def test_scenario_selects_the_parameter_set(tmp_path):
    from ucat_twin.core.errors import ConfigError
    from ucat_twin.sim.loop import build_twin
    from ucat_twin.sim.scenario import load_scenario

    f = tmp_path / "s.toml"
    f.write_text('name = "s"\nduration = 1.0\n[controller]\ntype = "smc"\n[model]\nparameters = "lab_sim"\n')
    sc = load_scenario(f)
    assert sc.model.parameters == "lab_sim"
    tw = build_twin(sc, scene=False)
    assert tw.hull.added_mass == ps.parameter_set("lab_sim").hull.added_mass
    f.write_text('name = "s"\nduration = 1.0\n[controller]\ntype = "smc"\n')
    sc = load_scenario(f)
    assert sc.model.parameters == "derived"
    assert build_twin(sc, scene=False).fin.mount_x == pytest.approx(0.26)
    f.write_text('name = "s"\nduration = 1.0\n[controller]\ntype = "smc"\n[model]\nparameters = "lab"\n')
    with pytest.raises(ConfigError, match="model.parameters.*derived, lab_sim|model.parameters.*lab_sim"):
        load_scenario(f)
