"""The twin's and the sensors' compiled kernels (issue 10): sensors bit-identical to the NumPy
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
    """The NumPy sensor model before issue 10 (test oracle only)."""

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
    P, S = np.zeros((2, SENS_P_SIZE)), np.zeros((2, SENS_S_SIZE))
    b.adopt(P[1], S[1])
    eta, nu, fa = np.arange(6.0), np.arange(6.0) + 1, np.arange(4.0) - 1
    for k in range(80):
        ma, mb = a.measure(0.01 * k, eta, nu, fa), b.measure(0.01 * k, eta, nu, fa)
        assert ma.eta.tobytes() == mb.eta.tobytes() and ma.nu.tobytes() == mb.nu.tobytes()
    assert S[1].tobytes() == b.state.tobytes() and np.shares_memory(S, b.state) and S[0].sum() == 0.0
    # ideal: the kernel copies and consumes nothing
    ideal = SensorModel(SensorParams(), 0)
    out = np.full(M_SIZE, np.nan)
    assert sensors_kernel(ideal.params, ideal.state, 0.5, eta, nu, fa, np.zeros(SENS_ZBUF), out) == 0
    np.testing.assert_array_equal(out[M_ETA:M_ETA + 6], eta)
    np.testing.assert_array_equal(out[M_NU:M_NU + 6], nu)
    np.testing.assert_array_equal(out[M_FIN:M_FIN + 4], fa)
    assert out[M_FRESH] == 1.0
