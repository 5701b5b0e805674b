"""The control laws' compiled kernels: the dispatcher is the classes' own arithmetic,
rows adopted into stacked arrays step exactly as the objects alone, and the shared kernels give
the analytic values of Eqs. 1, 3 and 40."""

from __future__ import annotations

import math

import numpy as np
import pytest

from ucat_twin.control.guidance import Reference
from ucat_twin.control.laws import LAW_P_SIZE, LAW_S_SIZE, ControlLaw, law_reset_kernel, law_step_kernel
from ucat_twin.control.laws import make_controller, register
from ucat_twin.control.laws.base import (
    LAW_OPEN_LOOP, LAW_PID, LAW_PYTHON, LAW_SMC, LP_CODE, R_ETA_D, R_ETA_D_DDOT, R_ETA_D_DOT, R_ETA_P, R_SIZE,
    SMC_NOMINAL, jacobian_inverse_kernel, pose_error_kernel, reference_row,
)
from ucat_twin.control.laws.registry import REGISTRY
from ucat_twin.control.nominal_model import NM_DIAG, NM_M, NOMINAL_P, NominalModel, nominal_n_kernel
from ucat_twin.core.errors import ConfigError
from ucat_twin.core.params import SMCGains
from ucat_twin.core.kinematics import jacobian_inverse_cs, wrap_angle
from ucat_twin.core.types import M_SIZE, Measurement, measurement_row

ALL = ("x", "y", "z", "phi", "theta", "psi")


def _inputs(n: int, seed: int = 1):
    """n random (t, Measurement, Reference) triples of a robot moving about, angles unwrapped."""
    rng = np.random.default_rng(seed)
    out = []
    for k in range(n):
        eta = np.concatenate([rng.normal(size=3), rng.uniform(-0.5, 0.5, 2), rng.uniform(-7, 7, 1)])
        ref = Reference(rng.normal(size=6), eta + 0.3 * rng.normal(size=6), 0.1 * rng.normal(size=6),
                        0.1 * rng.normal(size=6))
        out.append((0.01 * k, Measurement(0.01 * k, eta, 0.3 * rng.normal(size=6), np.zeros(4)), ref))
    return out


def _laws():
    return [make_controller("pid", dofs=ALL), make_controller("pid"), make_controller("smc"),
            make_controller("smc", dofs=ALL, jinv_dot="numerical"), make_controller("open_loop", tau=[1, 2, 3, 4, 5, 6])]


def test_layout_constants_of_the_contract():
    assert (R_ETA_P, R_ETA_D, R_ETA_D_DOT, R_ETA_D_DDOT, R_SIZE) == (0, 6, 12, 18, 24)
    assert (LAW_OPEN_LOOP, LAW_PID, LAW_SMC) == (0, 1, 2) and LP_CODE == 0
    for law in _laws():
        assert law.compiled and law.params.shape == (LAW_P_SIZE,) and law.state.shape == (LAW_S_SIZE,)
        assert law.params[LP_CODE] == law.law_code
    ref = _inputs(1)[0][2]
    row = reference_row(ref)
    np.testing.assert_array_equal(row, np.concatenate([ref.eta_p, ref.eta_d, ref.eta_d_dot, ref.eta_d_ddot]))


def test_dispatcher_is_the_classes_arithmetic_bit_for_bit():
    # the same law twice: one through compute(), its twin's rows through law_step_kernel
    for a, b in zip(_laws(), _laws()):
        tau = np.empty(6)
        for t, meas, ref in _inputs(30):
            expected = a.compute(t, meas, ref)
            assert law_step_kernel(b.params, b.state, t, measurement_row(meas), reference_row(ref), tau) == 0
            assert np.array_equal(tau, expected), a.name
        assert np.array_equal(a.state, b.state)
        a.reset()
        assert law_reset_kernel(b.params, b.state) == 0
        assert np.array_equal(a.state, b.state)


def test_adopted_rows_of_different_laws_step_as_each_law_alone():
    alone, stacked = _laws(), _laws()
    P = np.full((len(stacked), LAW_P_SIZE), np.nan)
    S = np.full((len(stacked), LAW_S_SIZE), np.nan)
    for i, law in enumerate(stacked):
        law.adopt(P[i], S[i])
    assert np.all(np.isfinite(P)) and np.all(np.isfinite(S))
    taus = np.empty((len(stacked), 6))
    for t, meas, ref in _inputs(40, seed=2):
        m, r = measurement_row(meas), reference_row(ref)
        for i in range(len(stacked)):  # what the engine does over its batch axis
            law_step_kernel(P[i], S[i], t, m, r, taus[i])
        for i, law in enumerate(alone):
            assert np.array_equal(taus[i], law.compute(t, meas, ref)), law.name
    for i, law in enumerate(alone):
        assert np.array_equal(S[i], law.state)
    # the adopted objects read their views; compute() on them writes the stacked arrays
    assert np.array_equal(stacked[2].s, alone[2].s) and np.any(stacked[2].s != 0.0)
    assert np.array_equal(stacked[0].integral, alone[0].integral) and np.any(stacked[0].integral != 0.0)
    t, meas, ref = _inputs(1, seed=9)[0]
    np.testing.assert_array_equal(stacked[3].compute(t, meas, ref), alone[3].compute(t, meas, ref))
    assert np.array_equal(S[3], alone[3].state)
    stacked[0].reset()
    assert np.all(S[0, :12] == 0.0)


def test_adopt_rejects_views_of_the_wrong_size():
    law = make_controller("smc")
    with pytest.raises(ConfigError, match=rf"params_view must be a float64 array of shape \({LAW_P_SIZE},\)"):
        law.adopt(np.zeros(LAW_P_SIZE - 1), np.zeros(LAW_S_SIZE))
    with pytest.raises(ConfigError, match="state_view must be a float64 array"):
        law.adopt(np.zeros(LAW_P_SIZE), np.zeros(LAW_S_SIZE, dtype=np.float32))


def test_numerical_jinv_dot_is_the_backward_difference():
    # with eta_d_dot = e_k, d/dt(J^-1) eta_d' is column k of (J^-1(eta_1) - J^-1(eta_0)) / dt; with
    # the bracket's other terms zeroed (K = alpha = 0, eta_d'' = 0, M = I via the params, nu = 0 so
    # that n = g(eta) whatever M) tau - g shows it
    law = make_controller("smc", dofs=ALL, jinv_dot="numerical",
                          gains=SMCGains(k=(0.0,) * 6, alpha=(0.0,) * 6, a=(1.0,) * 6))
    p = law.params.copy()
    p[SMC_NOMINAL + NM_M:SMC_NOMINAL + NM_M + 36] = np.eye(6).ravel()
    s = law.state.copy()
    eta0 = np.array([0.1, 0.2, 0.3, 0.2, -0.1, 1.0])
    eta1 = eta0 + np.array([0.0, 0.0, 0.0, 0.01, 0.02, -0.03])
    nu = np.zeros(6)
    tau = np.empty(6)
    j0 = jacobian_inverse_cs(*(f(a) for a in eta0[3:] for f in (math.cos, math.sin)))
    j1 = jacobian_inverse_cs(*(f(a) for a in eta1[3:] for f in (math.cos, math.sin)))
    nm = NominalModel()
    for k in (0, 3, 5):
        ref = Reference(np.zeros(6), eta1.copy(), np.eye(6)[k], np.zeros(6))
        law_reset_kernel(p, s)
        m0 = measurement_row(Measurement(0.0, eta0, nu, np.zeros(4)))
        law_step_kernel(p, s, 0.0, m0, reference_row(ref), tau)
        # first call: d/dt J^-1 = 0, so tau = n + (J^-1 eta_d' - nu) * 0 + 0 = n (alpha = 0)
        np.testing.assert_allclose(tau, nm.n(eta0, nu), atol=1e-12)
        m1 = measurement_row(Measurement(0.01, eta1, nu, np.zeros(4)))
        law_step_kernel(p, s, 0.01, m1, reference_row(ref), tau)
        np.testing.assert_allclose(tau - nm.n(eta1, nu), (j1 - j0)[:, k] / 0.01, rtol=1e-12, atol=1e-12)


def test_shared_kernels_against_their_definitions():
    rng = np.random.default_rng(5)
    out = np.empty(36 + 3)
    for _ in range(50):
        ang = rng.uniform(-3, 3, 3)
        cs = [f(a) for a in ang for f in (math.cos, math.sin)]
        jacobian_inverse_kernel(*cs, out, 3)  # at an offset
        from ucat_twin.core.kinematics import rotation, t_inverse

        want = np.zeros((6, 6))
        want[:3, :3] = rotation(*ang).T  # Eq. 3 (corrected): blockdiag(R^T, T^-1)
        want[3:, 3:] = t_inverse(ang[0], ang[1])
        np.testing.assert_allclose(out[3:].reshape(6, 6), want, rtol=0, atol=1e-15)
        assert np.array_equal(out[3:].reshape(6, 6), jacobian_inverse_cs(*cs))
        eta_d, eta = rng.normal(size=6) * 5, rng.normal(size=6) * 5
        e = np.empty(6)
        pose_error_kernel(eta_d, eta, e)
        np.testing.assert_array_equal(e[:3], eta_d[:3] - eta[:3])
        np.testing.assert_array_equal(e[3:], wrap_angle(eta_d[3:] - eta[3:]))
        assert np.all((e[3:] >= -math.pi) & (e[3:] < math.pi))


def test_nominal_n_kernel_with_a_full_mass_matrix_is_eq_6_43():
    # a symmetric positive definite M with coupled blocks: n = C(nu) nu + D nu + g with
    # C = [[0, -S(M11 nu1)], [-S(M11 nu1), -S(M22 nu2)]] (the model keeps the diagonal blocks)
    rng = np.random.default_rng(4)
    a = rng.normal(size=(6, 6))
    mass = a @ a.T + 6 * np.eye(6)
    nm = NominalModel()
    p = nm.params.copy()
    p[NM_DIAG] = 0.0
    p[NM_M:NM_M + 36] = mass.ravel()
    nu = rng.normal(size=6)

    def S(x):
        return np.array([[0, -x[2], x[1]], [x[2], 0, -x[0]], [-x[1], x[0], 0]])

    c = np.zeros((6, 6))
    c[:3, 3:] = -S(mass[:3, :3] @ nu[:3])
    c[3:, :3] = -S(mass[:3, :3] @ nu[:3])
    c[3:, 3:] = -S(mass[3:, 3:] @ nu[3:])
    phi, theta = 0.2, -0.3
    cs = (math.cos(phi), math.sin(phi), math.cos(theta), math.sin(theta))
    out = np.empty(6)
    nominal_n_kernel(p, nu, *cs, out)
    expected = c @ nu + nm.damping(nu) @ nu + nm.restoring([0, 0, 0, phi, theta, 0])
    np.testing.assert_allclose(out, expected, rtol=1e-12, atol=1e-12)
    # and the general path with the diagonal M gives the diagonal path's numbers
    q = nm.params.copy()
    q[NM_DIAG] = 0.0
    nominal_n_kernel(q, nu, *cs, out)
    np.testing.assert_allclose(out, nm.n([0, 0, 0, phi, theta, 0], nu), rtol=1e-15, atol=1e-15)
    assert NOMINAL_P.size == nm.params.size


def test_smc_general_mass_path_equals_the_diagonal_one():
    law = make_controller("smc", dofs=ALL)
    p = law.params.copy()
    p[SMC_NOMINAL + NM_DIAG] = 0.0  # M still diagonal in value: M accel summed in full
    s = law.state.copy()
    tau = np.empty(6)
    for t, meas, ref in _inputs(10, seed=3):
        law_step_kernel(p, s, t, measurement_row(meas), reference_row(ref), tau)
        np.testing.assert_allclose(tau, law.compute(t, meas, ref), rtol=1e-15, atol=1e-13)


def test_a_python_law_stays_possible():
    @register("test_python_law")
    class Constant(ControlLaw):
        def compute(self, t, meas, ref):
            return self._masked(np.ones(6))

    try:
        law = make_controller("test_python_law", dofs=("z",))
        assert not law.compiled and law.params[LP_CODE] == LAW_PYTHON
        t, meas, ref = _inputs(1)[0]
        np.testing.assert_array_equal(law.compute(t, meas, ref), [0, 0, 1, 0, 0, 0])
        tau = np.full(6, 7.0)
        assert law_step_kernel(law.params, law.state, t, np.zeros(M_SIZE), np.zeros(R_SIZE), tau) == 1
        assert np.all(tau == 7.0)  # untouched: the engine calls compute() in Python for this law
        from ucat_twin.control.controller import FaultTolerantController
        ctl = FaultTolerantController(law)
        assert ctl.controller is law
    finally:
        REGISTRY.pop("test_python_law", None)
