"""Control laws (Eqs. 40-44), the registry and the SMC's nominal Fossen model."""

from __future__ import annotations

import math
from dataclasses import replace

import numpy as np
import pytest

from ucat_twin.control.laws import REGISTRY, make_controller
from ucat_twin.control.laws.base import parse_dofs, pose_error
from ucat_twin.control.laws.open_loop import OpenLoop
from ucat_twin.control.laws.pid import PID
from ucat_twin.control.laws.smc import SMC, jacobian_inverse_dot
from ucat_twin.core.errors import ConfigError
from ucat_twin.control.guidance import Guidance, Reference
from ucat_twin.core.types import Measurement
from ucat_twin.core.kinematics import jacobian, jacobian_inverse
from ucat_twin.control.nominal_model import NominalModel
from ucat_twin.core.params import GuidanceParams, HullParams, PIDGains

# A known state: heading east (psi = pi/2) so that J^-1 visibly rotates the errors.
ETA = np.array([1.0, 2.0, 0.25, 0.0, 0.0, math.pi / 2])
NU = np.array([0.05, 0.01, -0.02, 0.0, 0.0, 0.1])
REF = Reference(
    eta_p=np.zeros(6),
    eta_d=np.array([1.1, 2.3, 0.3, 0.0, 0.0, math.pi / 2 + 0.2]),
    eta_d_dot=np.array([0.04, 0.02, 0.01, 0.0, 0.0, 0.05]),
    eta_d_ddot=np.array([0.01, -0.02, 0.0, 0.0, 0.0, 0.03]),
)
MEAS = Measurement(t=0.0, eta=ETA, nu=NU, fin_angle=np.zeros(4))


# -- PID, Eq. 42 ----------------------------------------------------------------------------
def test_pid_against_hand_computed_output():
    # eta_tilde = [0.1, 0.3, 0.05, 0, 0, 0.2]; at psi = pi/2, R^T [a, b, c] = [b, -a, c]:
    # e = [0.3, -0.1, 0.05, 0, 0, 0.2]
    # J^-1 eta_d' = [0.02, -0.04, 0.01, 0, 0, 0.05]; v_tilde = that - nu = [-0.03, -0.05, 0.03, 0, 0, -0.05]
    # integral after one tick (dt 0.01, controlled DOFs): [0.003, 0, 0.0005, 0, 0, 0.002]
    # X = 1.15*0.3 + 1.2*(-0.03) + 0.18*0.003   = 0.345 - 0.036 + 0.00054 = 0.30954
    # Z = 6.2*0.05 + 1.4*0.03 + 0.7*0.0005      = 0.31 + 0.042 + 0.00035  = 0.35235
    # N = 0.35*0.2 + 1.5*(-0.05) + 0.8*0.002    = 0.07 - 0.075 + 0.0016   = -0.0034
    pid = make_controller("pid", dt=0.01)
    tau = pid.compute(0.0, MEAS, REF)
    np.testing.assert_allclose(tau, [0.30954, 0.0, 0.35235, 0.0, 0.0, -0.0034], atol=1e-12)
    # second tick, same state: the integral doubles
    # X = 0.309 + 0.18*0.006 = 0.31008; Z = 0.352 + 0.7*0.001 = 0.3527; N = -0.005 + 0.8*0.004 = -0.0018
    tau2 = pid.compute(0.01, MEAS, REF)
    np.testing.assert_allclose(tau2, [0.31008, 0.0, 0.3527, 0.0, 0.0, -0.0018], atol=1e-12)
    pid.reset()
    np.testing.assert_allclose(pid.compute(0.02, MEAS, REF), tau, atol=1e-12)


def test_pid_all_six_dofs_when_switched_on():
    gains = PIDGains(kp=(1.0,) * 6, kd=(0.0,) * 6, ki=(0.0,) * 6)
    pid = PID(gains=gains, dofs=("x", "y", "z", "phi", "theta", "psi"))
    tau = pid.compute(0.0, MEAS, REF)
    np.testing.assert_allclose(tau, [0.3, -0.1, 0.05, 0.0, 0.0, 0.2], atol=1e-12)  # e = J^-1 eta_tilde


def test_heading_error_never_jumps_by_two_pi():
    eta = np.array([0.0, 0.0, 0.3, 0.0, 0.0, -3.1])  # a wrapped measurement
    eta_d = np.array([0.0, 0.0, 0.3, 0.0, 0.0, 3.1 + 2 * math.pi])  # an unwrapped reference
    e = pose_error(eta_d, eta)
    assert e[5] == pytest.approx(6.2 - 2 * math.pi)  # -0.0832 rad, not 12.48 rad


# -- SMC, Eq. 44 ----------------------------------------------------------------------------
def test_smc_against_hand_computed_output():
    # M = diag(19+40, 19+21, 19+149, ., ., 0.5115+2.306) = diag(59, 40, 168, ., ., 2.8175)
    # n = C nu + D nu + g:
    #   M11 nu1 = [2.95, 0.4, -3.36]; C nu = [-(M11 nu1 x nu2), -(M11 nu1 x nu1) - (M22 nu2 x nu2)]
    #   with nu2 = [0, 0, 0.1]: -(M11 nu1 x nu2) = [-0.04, 0.295, 0]
    #   -(M11 nu1 x nu1) = -[0.0256, -0.109, 0.0095]; M22 nu2 parallel to nu2 -> 0
    #   D nu = [56*0.05^2, 551*0.01^2, -361*0.02^2, 0, 0, 0.7226*0.1^2] = [0.14, 0.0551, -0.1444, 0, 0, 0.007226]
    #   g (level) = [0, 0, 0.5, 0, 0, 0]  (net buoyancy 0.5 N up)
    #   n = [0.10, 0.3501, 0.3556, -0.0256, 0.109, -0.002274]
    # J^-1 eta_d'' = [-0.02, -0.01, 0, 0, 0, 0.03]
    # d/dt(J^-1) eta_d' = -omega x (R^T eta_d') = -[0,0,0.1] x [0.02, -0.04, 0.01] = [-0.004, -0.002, 0]
    # alpha v_tilde = [0.8*(-0.03), 0, 2.95*0.03, 0, 0, 1.7*(-0.05)] = [-0.024, 0, 0.0885, 0, 0, -0.085]
    # s = v_tilde + alpha e: s_x = -0.03 + 0.8*0.3 = 0.21; s_z = 0.03 + 2.95*0.05 = 0.1775;
    #     s_psi = -0.05 + 1.7*0.2 = 0.29
    x = 0.10 + 59.0 * (-0.02 - 0.004 - 0.024 + 1.4 * math.tanh(0.21))
    z = 0.3556 + 168.0 * (0.0 + 0.0 + 0.0885 + 1.3 * math.tanh(0.1775))
    n = -0.002274 + 2.8175 * (0.03 + 0.0 - 0.085 + 0.9 * math.tanh(0.29))
    # the model is given: these are the lab_sim set's numbers (NominalModel(), 59 / 168 kg), the SMC's
    # default model before it became the default plant's own (derived) set
    smc = make_controller("smc", model=NominalModel())
    tau = smc.compute(0.0, MEAS, REF)
    np.testing.assert_allclose(tau, [x, 0.0, z, 0.0, 0.0, n], rtol=1e-9, atol=1e-12)
    assert (x, z, n) == pytest.approx((14.3634329, 53.5875424, 0.5581869), abs=1e-6)
    np.testing.assert_allclose(smc.s, [0.21, 0.0, 0.1775, 0.0, 0.0, 0.29], atol=1e-12)


def test_jacobian_inverse_dot_matches_finite_difference():
    rng = np.random.default_rng(3)
    for _ in range(5):
        eta = np.concatenate([rng.normal(size=3), rng.uniform(-0.6, 0.6, 2), rng.uniform(-3, 3, 1)])
        nu = rng.normal(size=6)
        h = 1e-6
        eta_dot = jacobian(eta) @ nu
        fd = (jacobian_inverse(eta + h * eta_dot) - jacobian_inverse(eta - h * eta_dot)) / (2 * h)
        np.testing.assert_allclose(jacobian_inverse_dot(eta, nu), fd, atol=1e-7)


def test_smc_numerical_jinv_dot_agrees_with_analytic_on_a_turn():
    eta0 = np.array([0.0, 0.0, 0.3, 0.0, 0.0, 0.3])
    nu = np.array([0.1, 0.0, 0.0, 0.0, 0.0, 0.2])
    a = SMC(jinv_dot="analytic")
    b = SMC(jinv_dot="numerical")
    eta = eta0.copy()
    for k in range(3):
        m = Measurement(k * 0.01, eta.copy(), nu, np.zeros(4))
        ta, tb = a.compute(m.t, m, REF), b.compute(m.t, m, REF)
        eta = eta + 0.01 * jacobian(eta) @ nu
    np.testing.assert_allclose(ta, tb, rtol=2e-3)


def simulate(law, plant: NominalModel, guidance: Guidance, n: int, dt: float = 0.01, sub: int = 2):
    """A simple 6-DOF Fossen simulation of the loop, the law's tau applied directly (no fins)."""
    eta = np.array([0.5, 0.5, 0.3, 0.0, 0.0, 0.0])
    nu = np.zeros(6)
    guidance.reset(eta)
    errors = []
    for k in range(n):
        t = k * dt
        ref = guidance.step(t, eta)
        tau = law.compute(t, Measurement(t, eta.copy(), nu.copy(), np.zeros(4)), ref)
        errors.append(np.concatenate([ref.eta_d - eta]))
        h = dt / sub
        for _ in range(sub):
            nu = nu + h * plant.acceleration(eta, nu, tau)
            eta = eta + h * jacobian(eta) @ nu
    return np.array(errors), eta


def test_smc_loop_converges_on_a_mismatched_fossen_model():
    # The plant differs from the controller's belief: added mass x1.2, damping x1.5, net
    # buoyancy 1.0 N instead of 0.5 N. Measured: 0.046 m of position RMS after the first 10 s
    # (0.041 m with the exact model), mostly the cross-track error on the long side of the
    # ellipse that the LOS heading (0.07 rad RMS yaw error under the mismatch) leaves. Bound
    # 0.06 m (5% of L_x, 30% margin); the tangent reading of Eq. 49 gives 0.6-1.0 m, a wrong
    # sign or frame in Eq. 44 diverges.
    hull = HullParams()
    plant = NominalModel(replace(hull, added_mass=tuple(1.2 * np.array(hull.added_mass)),
                                 quadratic_damping=tuple(1.5 * np.array(hull.quadratic_damping)),
                                 net_buoyancy=1.0))
    # These numbers are for LOS aimed at the look-ahead point itself (lookahead_distance 0): in this
    # 4-DOF plant the heading loop is fast and the sway damping the reference's, so the sharpest
    # aim corrects the cross-track error best.
    sharp = Guidance(replace(GuidanceParams(), lookahead_distance=0.0), heading="los")
    # the controller's model is the lab_sim set (NominalModel()), the plant the mismatch above of it
    errors, eta = simulate(make_controller("smc", model=NominalModel()), plant, sharp, n=4000)
    tail = errors[1000:]
    rms_position = math.sqrt(np.mean(np.sum(tail[:, :3] ** 2, axis=1)))
    assert rms_position < 0.06
    assert np.max(np.abs(tail[:, 2])) < 0.02  # depth held despite the doubled buoyancy
    assert np.max(np.abs(tail[:, 5])) < 0.3
    # The default look-ahead distance (0.56 m, one hull length) corrects more slowly: measured
    # 0.107 m here; bound 0.15 m (40% margin). In the twin it is the default because the sharp aim
    # makes the robot circle its aim point (guidance.py).
    errors, _ = simulate(make_controller("smc", model=NominalModel()), plant, Guidance(heading="los"), n=4000)
    tail = errors[1000:]
    assert math.sqrt(np.mean(np.sum(tail[:, :3] ** 2, axis=1))) < 0.15


def test_pid_yaw_needs_damping_finding():
    # Routh for m s^3 + (Kd + d) s^2 + Kp s + Ki: stable iff (Kd + d) Kp > m Ki. Yaw with added
    # inertia, m = 2.8175: d > 4.94 N m s/rad. Quadratic damping only (d = 0): the yaw spins;
    # d = 10: the 0.1 rad initial error stays bounded.
    ref = Reference(np.zeros(6), np.array([0.0, 0.0, 0.3, 0.0, 0.0, 0.0]), np.zeros(6), np.zeros(6))
    result = {}
    for d in (0.0, 10.0):
        plant = NominalModel(linear_damping=[0, 0, 0, 0, 0, d])
        law = make_controller("pid", dofs=("psi",))
        eta = np.array([0.0, 0.0, 0.3, 0.0, 0.0, 0.1])
        nu = np.zeros(6)
        psi = []
        for k in range(6000):
            tau = law.compute(k * 0.01, Measurement(k * 0.01, eta, nu, np.zeros(4)), ref)
            nu = nu + 0.01 * plant.acceleration(eta, nu, tau)
            eta = eta + 0.01 * jacobian(eta) @ nu
            psi.append(eta[5])
        result[d] = np.max(np.abs(psi[3000:]))
    assert result[0.0] > 3.0  # measured 44 rad: it spins
    assert result[10.0] < 0.1  # measured 0.078 rad


# -- nominal model --------------------------------------------------------------------------
def test_nominal_mass_matrix_from_params():
    m = NominalModel()
    np.testing.assert_allclose(np.diag(m.M), [59.0, 40.0, 168.0, 0.2844, 1.6696, 2.8175], atol=1e-12)
    np.testing.assert_allclose(m.M, m.M.T)
    assert np.all(np.linalg.eigvalsh(m.M) > 0)
    np.testing.assert_allclose(m.M - m.M_a, m.M_rb)


def test_nominal_coriolis_is_skew_and_does_no_work():
    m = NominalModel()
    rng = np.random.default_rng(0)
    for _ in range(5):
        nu = rng.normal(size=6)
        c = m.coriolis(nu)
        np.testing.assert_allclose(c + c.T, 0.0, atol=1e-12)
        assert nu @ c @ nu == pytest.approx(0.0, abs=1e-10)
    # surge term of a turning robot: -(m - Y_vdot) v r = -40 * 0.2 * 0.5 = -4.0 N
    assert (m.coriolis([0, 0.2, 0, 0, 0, 0.5]) @ [0, 0.2, 0, 0, 0, 0.5])[0] == pytest.approx(-4.0)


def test_nominal_damping_is_quadratic():
    m = NominalModel()
    nu = np.array([0.1, -0.2, 0.3, -0.4, 0.5, -0.6])
    # D(nu) nu = d |nu| nu: [56*0.01, -551*0.04, 361*0.09, -0.424*0.16, 2.101*0.25, -0.7226*0.36]
    np.testing.assert_allclose(m.damping(nu) @ nu, [0.56, -22.04, 32.49, -0.06784, 0.52525, -0.260136], atol=1e-12)
    np.testing.assert_allclose(m.damping(-nu) @ -nu, -(m.damping(nu) @ nu))


def test_nominal_restoring_net_buoyancy_and_bg():
    m = NominalModel()
    # W = 19 * 9.81 = 186.39 N, B = 186.89 N
    np.testing.assert_allclose(m.restoring(np.zeros(6)), [0, 0, 0.5, 0, 0, 0], atol=1e-12)
    phi, theta = 0.1, -0.2
    g = m.restoring([0, 0, 0, phi, theta, 1.0])
    b = 186.89
    expected = [-0.5 * math.sin(theta), 0.5 * math.cos(theta) * math.sin(phi), 0.5 * math.cos(theta) * math.cos(phi),
                0.02 * b * math.cos(theta) * math.sin(phi), 0.02 * b * math.sin(theta), 0.0]
    np.testing.assert_allclose(g, expected, atol=1e-12)
    # restoring: a positive roll gives a negative roll acceleration, a positive pitch a negative one
    acc = m.acceleration([0, 0, 0, phi, theta, 0], np.zeros(6), np.zeros(6))
    assert acc[3] < 0 < acc[4] and acc[2] < 0  # theta < 0 -> pitch back up; floats up


# -- registry and input checks --------------------------------------------------------------
def test_registry_names_and_types():
    assert set(REGISTRY) == {"pid", "smc", "open_loop"}
    assert isinstance(make_controller("pid"), PID)
    assert isinstance(make_controller("smc"), SMC)
    law = make_controller("open_loop", tau=[5.0, 0, 1.0, 0, 0, -0.5])
    assert isinstance(law, OpenLoop) and law.name == "open_loop"
    np.testing.assert_allclose(law.compute(0.0, MEAS, REF), [5.0, 0, 1.0, 0, 0, -0.5])


def test_default_dofs_are_surge_heave_yaw():
    np.testing.assert_array_equal(parse_dofs(("x", "z", "psi")), [1, 0, 1, 0, 0, 1])
    np.testing.assert_array_equal(parse_dofs(("u", "w", "r")), [1, 0, 1, 0, 0, 1])
    assert make_controller("smc").dofs == ("x", "z", "psi")


def test_config_errors_name_what_is_allowed():
    with pytest.raises(ConfigError, match="unknown controller 'lqr'; allowed: open_loop, pid, smc"):
        make_controller("lqr")
    with pytest.raises(ConfigError, match="controller 'pid' has no option 'tau'; allowed: gains, dofs, dt"):
        make_controller("pid", tau=[0] * 6)
    with pytest.raises(ConfigError, match="unknown degree of freedom 'yaw' in dofs; allowed: x, y, z"):
        make_controller("smc", dofs=("x", "yaw"))
    with pytest.raises(ConfigError, match=r"tau must be 6 finite numbers \[X, Y, Z, K, M, N\]"):
        make_controller("open_loop", tau=[1.0, 2.0])
    with pytest.raises(ConfigError, match="dt must be a finite control period > 0 s, got -0.01"):
        make_controller("pid", dt=-0.01)
    with pytest.raises(ConfigError, match="PIDGains.kp must be 6 finite numbers >= 0"):
        make_controller("pid", gains=PIDGains(kp=(1.0, -1.0, 0, 0, 0, 0)))
    with pytest.raises(ConfigError, match="jinv_dot must be one of analytic, numerical; got 'exact'"):
        make_controller("smc", jinv_dot="exact")
