"""The twin's and the sensors' compiled kernels: sensors bit-identical to the NumPy
model they replaced (kept here as the oracle), the least-squares lock-in against
numpy.linalg.lstsq, adopted rows stepping bit for bit like the twin's own, divergence codes."""

from __future__ import annotations

import math

import mujoco
import numpy as np
import pytest

from ucat_twin.core.kinematics import wrap_angle
from ucat_twin.core.types import FinCommand, M_ETA, M_FIN, M_FRESH, M_NU, M_SIZE
from ucat_twin.core.params import SimParams
from ucat_twin.plant import kernels as K
from ucat_twin.plant.sensors import (SENS_P_SIZE, SENS_S_SIZE, SENS_ZBUF, SensorModel, SensorParams,
                                     sensors_kernel)
from ucat_twin.plant.twin import Twin


class _OldSensorModel:
    """The NumPy sensor model before the kernels (test oracle only)."""

    _EPS = 1e-9

    def __init__(self, params, seed):
        self.params = params
        self.rng = np.random.default_rng(seed)
        self._next_fix, self._fix, self._have_fix = 0.0, np.zeros(3), False

    def measure(self, t, eta, nu, fin_angle):
        p, rng = self.params, self.rng
        fresh = False
        if p.position_rate is None or t + self._EPS >= self._next_fix or not self._have_fix:
            self._fix = eta[:3] + (rng.normal(0.0, p.position_noise, 3) if p.position_noise > 0 else 0.0)
            self._have_fix, fresh = True, True
            if p.position_rate is not None:
                period = 1.0 / p.position_rate
                while self._next_fix <= t + self._EPS:
                    self._next_fix += period
        out = np.empty(6)
        out[:2] = self._fix[:2]
        out[2] = eta[2] + (rng.normal(0.0, p.depth_noise) if p.depth_noise > 0 else 0.0)
        att = eta[3:6] + (rng.normal(0.0, p.attitude_noise, 3) if p.attitude_noise > 0 else 0.0)
        out[3:6] = wrap_angle(att) if p.attitude_noise > 0 else att
        nu_m = nu + (rng.normal(0.0, p.rate_noise, 6) if p.rate_noise > 0 else 0.0)
        fa = fin_angle + (rng.normal(0.0, p.fin_angle_noise, 4) if p.fin_angle_noise > 0 else 0.0)
        return np.concatenate([out, nu_m, fa, [1.0 if fresh else 0.0]])


def test_generator_normal_is_loc_plus_scale_times_standard_normal():
    a = np.random.default_rng(7).normal(0.0, 0.013, 37)
    g = np.random.default_rng(7)
    b = np.concatenate([0.0 + 0.013 * g.standard_normal(20), 0.0 + 0.013 * g.standard_normal(17)])
    assert a.tobytes() == b.tobytes()
    g1, g2 = np.random.default_rng(3), np.random.default_rng(3)
    assert g1.normal(0.0, 0.2) == 0.0 + 0.2 * g2.standard_normal(1)[0]


@pytest.mark.parametrize("params", [
    SensorParams(position_rate=10.0, position_noise=0.02, depth_noise=0.01, attitude_noise=0.005,
                 rate_noise=0.003, fin_angle_noise=0.002),
    SensorParams(position_rate=7.0, position_noise=0.0, depth_noise=0.01, attitude_noise=0.3),
    SensorParams(position_noise=0.05, rate_noise=0.01),
    SensorParams(position_rate=3.0),
    SensorParams(),
])
def test_sensor_kernel_is_bit_identical_to_the_numpy_model(params):
    """Over 300 ticks (the buffer refills several times for the all-noise case: 17 a tick, 1024
    a buffer) with angles near +-pi so that the attitude wrap matters."""
    rng = np.random.default_rng(11)
    new, old = SensorModel(params, 5), _OldSensorModel(params, 5)
    for k in range(300):
        eta = np.concatenate([rng.normal(size=3), rng.uniform(-math.pi, math.pi, 3)])
        eta[5] = math.pi - 1e-4 * rng.uniform()
        nu, fa = rng.normal(size=6), rng.normal(size=4)
        m = new.measure(0.01 * k, eta, nu, fa)
        row = np.concatenate([m.eta, m.nu, m.fin_angle, [1.0 if m.position_fresh else 0.0]])
        assert row.tobytes() == old.measure(0.01 * k, eta, nu, fa).tobytes(), k


def test_sensor_kernel_adopted_rows_and_ideal_copy():
    p = SensorParams(position_rate=10.0, position_noise=0.02, rate_noise=0.01)
    a, b = SensorModel(p, 2), SensorModel(p, 2)
    P, S, Z = np.zeros((2, SENS_P_SIZE)), np.zeros((2, SENS_S_SIZE)), np.zeros((2, SENS_ZBUF))
    b.adopt(P[1], S[1], Z[1])
    eta, nu, fa = np.arange(6.0), np.arange(6.0) + 1, np.arange(4.0) - 1
    for k in range(200):  # 6 normals a tick + 3 a fix: the adopted buffer refills in place
        ma, mb = a.measure(0.01 * k, eta, nu, fa), b.measure(0.01 * k, eta, nu, fa)
        assert ma.eta.tobytes() == mb.eta.tobytes() and ma.nu.tobytes() == mb.nu.tobytes()
    assert S[1].tobytes() == b.state.tobytes() and np.shares_memory(S, b.state) and S[0].sum() == 0.0
    assert np.shares_memory(Z, b.z_buf) and Z[1].tobytes() == a.z_buf.tobytes() and not Z[0].any()
    # ideal: the kernel copies and consumes nothing
    ideal = SensorModel(SensorParams(), 0)
    out = np.full(M_SIZE, np.nan)
    assert sensors_kernel(ideal.params, ideal.state, 0.5, eta, nu, fa, np.zeros(SENS_ZBUF), out) == 0
    np.testing.assert_array_equal(out[M_ETA:M_ETA + 6], eta)
    np.testing.assert_array_equal(out[M_NU:M_NU + 6], nu)
    np.testing.assert_array_equal(out[M_FIN:M_FIN + 4], fa)
    assert out[M_FRESH] == 1.0


# ------------------------------------------------------------------------------- plant kernels
def test_lstsq_kernel_matches_numpy_full_rank_and_rank_deficient():
    rng = np.random.default_rng(4)
    for n, filled in ((37, 37), (50, 50), (37, 1), (37, 2), (5, 0)):
        ph = np.zeros(n)
        ph[:filled] = rng.uniform(0, 7, filled)  # unfilled ring slots keep time 0, as after reset
        y = rng.normal(size=(n, 4))
        x = np.column_stack([np.ones(n), np.sin(ph), np.cos(ph)])
        want = np.linalg.lstsq(x, y, rcond=None)[0]
        coef = np.full(12, np.nan)
        K.lstsq_sincos_kernel(ph, y.reshape(-1), n, coef)
        np.testing.assert_allclose(coef.reshape(3, 4), want, rtol=0, atol=1e-12 * (1 + np.abs(want).max()))


def test_periodic_lock_in_recovers_an_exact_sine_and_its_thrust():
    tw = Twin(scene=False)
    p, s = tw.params, tw.state
    n, om, tc = int(p[K.PP_NWIN]), p[K.PP_OMEGA], p[K.PP_TC]
    assert p[K.PP_PERIODIC] == 1.0 and n == 50
    amp, mean = np.array([0.9, 0.0, 0.4, 1.1]), np.array([0.3, -0.2, 0.0, 1.4])
    t = (np.arange(n) + 1) * tc
    ring = amp * np.sin(om * t + 0.7)[:, None] + mean  # any phase
    s[K.PS_RING:K.PS_RING + 4 * n] = ring.reshape(-1)
    s[K.PS_EFF:K.PS_EFF + 4] = [1.0, 1.0, 0.5, 0.0]
    K.plant_thrust_kernel(p, s)
    np.testing.assert_allclose(tw.realised_amplitude, amp, atol=1e-12)
    np.testing.assert_allclose(tw.realised_zero_direction, mean, atol=1e-12)
    f = p[K.PP_K] * np.array([1.0, 1.0, 0.5, 0.0]) * (1 - np.cos(amp))
    np.testing.assert_allclose(tw.thrust, f, rtol=1e-12, atol=1e-15)
    w = p[K.PP_WRENCH:K.PP_WRENCH + 48].reshape(8, 6).T  # (6, 8) Fossen body map
    hv = np.concatenate([f * np.cos(mean), f * np.sin(mean)])
    np.testing.assert_allclose(tw.thrust_wrench_body(), w @ hv, rtol=1e-12, atol=1e-12)


def test_periodic_lock_in_is_each_sum_in_slot_order_bit_for_bit():
    # the kernel takes the 12 projections in one pass over the ring; each must be the plain sum
    # over the slots in ascending order (the same bits as one sum at a time)
    tw = Twin(scene=False)
    p, s = tw.params, tw.state
    n = int(p[K.PP_NWIN])
    rng = np.random.default_rng(11)
    s[K.PS_RING:K.PS_RING + 4 * n] = rng.normal(size=4 * n) * 10.0 ** rng.integers(-8, 3, size=4 * n)
    s[K.PS_EFF:K.PS_EFF + 4] = 1.0
    K.plant_thrust_kernel(p, s)
    want = np.zeros(12)
    for r in range(3):
        for f in range(4):
            acc = 0.0
            for j in range(n):
                acc += float(p[K.PP_BASIS + r * K.PLANT_MAX_WINDOW + j]) * float(s[K.PS_RING + 4 * j + f])
            want[4 * r + f] = acc
    assert np.array_equal(s[K.PS_MEAN_REAL:K.PS_MEAN_REAL + 4], want[:4])
    np.testing.assert_array_equal(s[K.PS_AMP_REAL:K.PS_AMP_REAL + 4], np.hypot(want[4:8], want[8:]))


def test_non_periodic_window_is_the_least_squares_fit_of_the_ring():
    from ucat_twin.core.params import FinParams

    tw = Twin(scene=False, fin=FinParams(omega=11.0))  # 2 pi / (11 x 0.01) = 57.1 ticks: not a cycle
    assert tw.params[K.PP_PERIODIC] == 0.0
    n = int(tw.params[K.PP_NWIN])
    tw.command(FinCommand([0.8, 0.5, 0.0, 1.0], [0.1, 0.0, -0.3, 0.2]))
    for k in range(n + 13):
        tw.advance()
        if k in (3, n + 12):  # a part-filled ring (zero times left) and a full one
            s = tw.state
            ph = 11.0 * s[K.PS_RING_T:K.PS_RING_T + n]
            x = np.column_stack([np.ones(n), np.sin(ph), np.cos(ph)])
            c = np.linalg.lstsq(x, s[K.PS_RING:K.PS_RING + 4 * n].reshape(n, 4), rcond=None)[0]
            np.testing.assert_allclose(tw.realised_zero_direction, c[0], atol=1e-12)
            np.testing.assert_allclose(tw.realised_amplitude, np.hypot(c[1], c[2]), atol=1e-12)
    assert tw.realised_amplitude[3] == pytest.approx(1.0, abs=0.1)  # the fin follows its command


def test_pre_kernel_writes_the_chord_set_points_and_the_rotated_wrench():
    tw = Twin(scene=False, current=(0.2, -0.1, 0.05))
    tw.set_external_wrench([3.0, -2.0, 1.0, 0.1, 0.2, -0.3])
    tw.command(FinCommand([0.8, 0.5, 0.3, 1.0], [0.1, 0.0, -0.3, 0.2]))
    for _ in range(7):
        tw.advance()
    tw.inject_fault("RL", "stuck")
    p, s, d = tw.params, tw.state, tw.data
    prev = s[K.PS_FRAME_PREV:K.PS_FRAME_PREV + 3].copy()
    thrust_body = s[K.PS_THRUST_BODY:K.PS_THRUST_BODY + 6].copy()
    amp, zero = s[K.PS_AMP:K.PS_AMP + 4].copy(), s[K.PS_ZERO:K.PS_ZERO + 4].copy()
    tick, om, tc = 7, p[K.PP_OMEGA], p[K.PP_TC]
    act, ctrl, xfrc = d.act.copy(), d.ctrl.copy(), d.xfrc_applied.copy()
    K.plant_pre_kernel(p, s, tick, amp, zero, act, ctrl, xfrc)
    t0 = tick * tc
    want = amp * math.sin(om * t0) + zero
    rate = amp * (math.sin(om * (t0 + tc)) - math.sin(om * t0)) / tc
    want[2], rate[2] = s[K.PS_STUCK_ANGLE + 2], 0.0
    act_adr = p[K.PP_ACT:K.PP_ACT + 4].astype(int)
    np.testing.assert_allclose(act[act_adr], want, rtol=1e-15, atol=1e-15)
    np.testing.assert_allclose(ctrl[p[K.PP_SERVO:K.PP_SERVO + 4].astype(int)], rate, rtol=1e-14, atol=1e-14)
    np.testing.assert_allclose(ctrl[p[K.PP_DAMPER:K.PP_DAMPER + 4].astype(int)], rate, rtol=1e-14, atol=1e-14)
    # the frame term -M_A (omega x (nu + R^T c)), AB2 with the previous tick's
    r_mj = s[K.PS_R:K.PS_R + 9].reshape(3, 3)
    S = np.diag([1.0, -1.0, -1.0])
    r_ned = S @ r_mj @ S
    nu = s[K.PS_NU:K.PS_NU + 6]
    vr = nu[:3] + r_ned.T @ np.array([0.2, -0.1, 0.05])
    f = -np.asarray(tw.hull.added_mass[:3]) * np.cross(nu[3:], vr)
    np.testing.assert_allclose(s[K.PS_FRAME_PREV:K.PS_FRAME_PREV + 3], f, rtol=1e-12, atol=1e-14)
    body = thrust_body + np.array([3.0, -2.0, 1.0, 0.1, 0.2, -0.3])
    body[:3] += 1.5 * f - 0.5 * prev
    world = np.concatenate([r_mj @ (S @ body[:3]), r_mj @ (S @ body[3:])])
    np.testing.assert_allclose(xfrc[tw.hull_body_id], world, rtol=1e-12, atol=1e-12)


def _drive(tw, ticks, faults_at=()):
    rng = np.random.default_rng(9)
    out = []
    for k in range(ticks):
        if k in faults_at:
            tw.inject_fault(*faults_at[k])
        tw.command(FinCommand(rng.uniform(0, 1.0, 4), rng.uniform(-0.5, 0.5, 4)))
        tw.advance()
        m = tw.measure()
        out.append(np.concatenate([m.eta, m.nu, m.fin_angle, tw.thrust, tw.realised_amplitude]))
    return np.array(out)


def test_adopted_rows_step_bit_for_bit_like_the_twins_own():
    kw = dict(scene=False, current=(0.1, 0.05, 0.0), sensors=SensorParams(position_noise=0.01, rate_noise=0.01), seed=3)
    faults = {20: ("FR", "dead"), 40: ("RL", "stuck"), 60: ("FL", "partial", 0.5)}
    a = Twin(**kw)
    ref = _drive(a, 90, faults)
    b = Twin(**kw)
    P, S = np.zeros((3, K.PLANT_P_SIZE)), np.zeros((3, K.PLANT_S_SIZE))
    b.adopt(P[1], S[1])
    got = _drive(b, 90, faults)
    assert ref.tobytes() == got.tobytes()
    assert np.shares_memory(b.state, S) and S[1].tobytes() == b.state.tobytes()
    assert S[0].sum() == 0.0 and S[2].sum() == 0.0 and P[1, K.PP_CLAMPED] == 0.0
    assert S[1, K.PS_TICK] == 90 and a.state.tobytes() == b.state.tobytes()


def test_divergence_codes_for_a_batch():
    qvel = np.zeros((4, 5))
    qvel[1, 2] = np.nan
    qvel[3, 0] = 1e200  # its square overflows: not a usable state either
    warn0 = np.zeros((4, 8), dtype=np.int32)
    warn = warn0.copy()
    warn[2, 6] = 1
    out = np.full(4, -1.0)
    with np.errstate(over="ignore"):  # (when run as Python with NUMBA_DISABLE_JIT=1)
        n_bad = K.diverged_kernel(qvel, warn, warn0, out)
    assert n_bad == 3
    assert out.tolist() == [0, K.DIVERGED_NONFINITE, K.DIVERGED_WARNING + 6, K.DIVERGED_NONFINITE]
    assert K.diverged_one_kernel(qvel[0], warn[0], warn0[0]) == K.DIVERGED_OK


def test_window_longer_than_the_ring_is_a_config_error():
    from ucat_twin.core.errors import ConfigError
    from ucat_twin.core.params import FinParams

    with pytest.raises(ConfigError, match="fin.omega"):
        Twin(scene=False, fin=FinParams(omega=0.5))
