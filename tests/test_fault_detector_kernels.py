"""The fault detector's kernels against the NumPy detector they replace (kept here only,
as the oracle), bit for bit; adopted rows; the kernels called directly as the engine will."""

import math

import numpy as np
import pytest

from ucat_twin.control.fault_detector import (DET_MAX_WINDOW, DET_P_SIZE, DET_S_SIZE, DP_N_PERSIST, DP_N_WINDOW,
                                              DS_COUNT, DS_DET_T, DS_DETECTED, DS_LIMIT, DS_RMS, FaultDetector,
                                              detector_clear_kernel, detector_reset_kernel, detector_update_kernel)
from ucat_twin.core.errors import ConfigError
from ucat_twin.core.kinematics import wrap_angle_float
from ucat_twin.core.params import FIN_NAMES, FinParams, fin_index


# -- the oracle: the detector before the kernels (commit b0a5f65), its arithmetic verbatim ---------
class OracleDetector:
    def __init__(self, *, dt=0.01, window=None, threshold=0.1, relative_threshold=0.5, persistence=0.3,
                 max_faults=2, fin=FinParams()):
        self.dt = dt
        self.window = 2.0 * math.pi / fin.omega if window is None else window
        self.threshold, self.relative_threshold, self.max_faults = threshold, relative_threshold, max_faults
        self.n_window = max(1, int(round(self.window / self.dt)))
        self.n_persist = max(1, int(round(persistence / self.dt)))
        self.reset()

    def reset(self):
        self._r2 = np.zeros((self.n_window, 4))
        self._a2 = np.zeros((self.n_window, 4))
        self._count = np.zeros(4, dtype=int)
        self._above = np.zeros(4, dtype=int)
        self._k = 0
        self.detected = {}
        self.rms = np.zeros(4)
        self.limit = np.full(4, self.threshold)

    def clear(self, fin=None):
        idx = range(4) if fin is None else [fin_index(fin)]
        for i in idx:
            self._r2[:, i] = 0.0
            self._a2[:, i] = 0.0
            self._count[i] = 0
            self._above[i] = 0
            self.detected.pop(FIN_NAMES[i], None)

    def update(self, t, residual, amplitude):
        r = [wrap_angle_float(v) for v in np.asarray(residual, dtype=float).reshape(4).tolist()]
        a = np.asarray(amplitude, dtype=float).reshape(4).tolist()
        n_w = self.n_window
        k = self._k % n_w
        self._r2[k] = [v * v for v in r]
        self._a2[k] = [v * v for v in a]
        self._k += 1
        count = [min(c + 1, n_w) for c in self._count.tolist()]
        self._count = np.array(count)
        rms = [math.sqrt(v) for v in (np.add.reduce(self._r2, axis=0) / n_w).tolist()]
        th, rel = self.threshold, self.relative_threshold
        limit = [th + rel * math.sqrt(v / 2.0) for v in (np.add.reduce(self._a2, axis=0) / n_w).tolist()]
        self.rms, self.limit = np.array(rms), np.array(limit)
        above = [c >= n_w and r_i > l_i for c, r_i, l_i in zip(count, rms, limit)]
        n_above = [n + 1 if ab else 0 for n, ab in zip(self._above.tolist(), above)]
        self._above = np.array(n_above)
        new = []
        for i in [i for i, n in enumerate(n_above) if n >= self.n_persist]:
            name = FIN_NAMES[i]
            if name in self.detected or len(self.detected) >= self.max_faults:
                continue
            self.detected[name] = float(t)
            new.append(name)
        return tuple(new)


def _stream(n, seed, dt=0.01):
    """Residuals of healthy lagging fins with noise; FR dies at 1 s, RL sticks at 2 s, RR dies
    at 3 s (a third fault: refused by max_faults = 2), big wrapped values now and then."""
    rng = np.random.default_rng(seed)
    omega = FinParams().omega
    amp = rng.uniform(0.2, 1.2, 4)
    for k in range(n):
        t = k * dt
        if k % 97 == 0:
            amp = rng.uniform(0.0, 1.2, 4)
        res = amp * (np.sin(omega * t - 0.15) - np.sin(omega * t)) + rng.normal(0, 0.02, 4)
        if t >= 1.0:
            res[0] = -amp[0] * math.sin(omega * t)
        if t >= 2.0:
            res[2] = 0.7 - amp[2] * math.sin(omega * t)
        if t >= 3.0:
            res[1] = -amp[1] * math.sin(omega * t)
        if k % 53 == 0:
            res[k % 4] += rng.choice([-1.0, 1.0]) * rng.uniform(3.0, 40.0)  # wraps
        yield t, res, amp.copy()


def _same(det, ora):
    assert np.array_equal(det.rms, ora.rms) and np.array_equal(det.limit, ora.limit)
    assert dict(det.detected) == ora.detected and list(det.detected) == list(ora.detected)


@pytest.mark.parametrize("kw", [{}, {"dt": 0.002}, {"window": 0.23, "persistence": 0.0, "max_faults": 3},
                                {"threshold": 0.05, "relative_threshold": 0.0, "max_faults": 1}])
def test_detector_equals_the_old_numpy_detector_bit_for_bit(kw):
    det, ora = FaultDetector(**kw), OracleDetector(**kw)
    fired_any = []
    for k, (t, res, amp) in enumerate(_stream(int(round(4.5 / det.dt)), 11, det.dt)):
        a, b = det.update(t, res, amp), ora.update(t, res, amp)
        assert a == b, (t, a, b)
        fired_any += a
        _same(det, ora)
        if k == int(round(2.5 / det.dt)):  # a heal of FR in the middle of the run
            det.clear("FR")
            ora.clear("FR")
    assert fired_any and len(det.detected) == min(kw.get("max_faults", 2), len(set(fired_any)))
    det.clear()
    ora.clear()
    _same(det, ora)


def test_adopted_rows_step_as_the_unadopted_detector_bit_for_bit():
    free, adopted = FaultDetector(), FaultDetector()
    P, S = np.zeros((3, DET_P_SIZE)), np.full((3, DET_S_SIZE), np.nan)
    for k, (t, res, amp) in enumerate(_stream(300, 5)):
        if k == 100:  # adopt mid-run: the state comes along
            adopted.adopt(P[1], S[1])
        assert free.update(t, res, amp) == adopted.update(t, res, amp)
    assert np.array_equal(free.state, S[1]) and np.array_equal(free.params, P[1])
    assert np.shares_memory(adopted.state, S) and np.isnan(S[0]).all() and np.isnan(S[2]).all()
    assert dict(adopted.detected) == dict(free.detected) and "FR" in adopted.detected
    assert adopted.n_window == int(P[1, DP_N_WINDOW]) == 50
    with pytest.raises(ValueError, match=r"state_view must be a float64 \(4126,\) array"):
        FaultDetector().adopt(np.zeros(DET_P_SIZE), np.zeros(10))


def test_update_kernel_called_directly_as_the_engine_will():
    det = FaultDetector()  # window 50 ticks, persistence 30 ticks
    p, s = det.params.copy(), np.zeros(DET_S_SIZE)
    detector_reset_kernel(p, s)
    assert np.all(s[DS_LIMIT:DS_LIMIT + 4] == 0.1) and not s[DS_RMS:DS_RMS + 4].any()
    fired = np.full(4, -1.0)
    res = np.array([-0.5, 0.0, 0.0, 0.3])  # FR and FL stuck off their zero direction
    amp = np.array([0.0, 0.6, 0.6, 0.0])
    times = {}
    for k in range(120):
        n = detector_update_kernel(p, s, k * 0.01, res, amp, fired)
        assert n == int(fired.sum()) and set(fired) <= {0.0, 1.0}
        for i in np.flatnonzero(fired):
            times[FIN_NAMES[i]] = k * 0.01
    # first full window at tick 49, above from then on, 30 in a row at tick 78: both fire together
    assert times == {"FR": 0.78, "FL": 0.78}
    assert s[DS_RMS] == 0.5 and s[DS_RMS + 3] == pytest.approx(0.3, rel=1e-15)
    assert s[DS_LIMIT + 1] == pytest.approx(0.1 + 0.5 * 0.6 / math.sqrt(2.0), rel=1e-15)
    assert s[DS_DET_T] == 0.78 and s[DS_DETECTED + 1] == 0.0
    detector_clear_kernel(p, s, 0)
    assert s[DS_DETECTED] == 0.0 and s[DS_COUNT] == 0.0 and s[DS_DETECTED + 3] == 1.0
    detector_clear_kernel(p, s, -1)
    assert not s[DS_DETECTED:DS_DETECTED + 4].any() and not s[DS_COUNT:DS_COUNT + 4].any()
    assert p[DP_N_PERSIST] == 30


def test_max_faults_keeps_the_lowest_fins_and_counts_detections_set_from_outside():
    det = FaultDetector(max_faults=2, persistence=0.0)
    det.detected["RL"] = 0.5  # as the controller keeps a detection over a reset
    fired = ()
    for k in range(60):
        fired += det.update(k * 0.01, [1.0, 1.0, 1.0, 1.0], [0.0] * 4)
    assert fired == ("FR",) and list(det.detected) == ["RL", "FR"] and det.detected["RL"] == 0.5
    del det.detected["RL"]
    assert det.update(0.6, [1.0] * 4, [0.0] * 4) == ("RR",)
    assert det.detected == {"FR": 0.49, "RR": 0.6}


def test_the_kernel_wrap_is_the_float_wrap():
    det = FaultDetector(window=0.01, threshold=1e-12, relative_threshold=0.0)  # a one-sample window
    rng = np.random.default_rng(2)
    values = np.concatenate([rng.uniform(-50, 50, 400), [math.pi, -math.pi, 3 * math.pi, -1e-300, 0.0, -0.0,
                                                          1e6 + 0.5, -7 * math.pi / 2, np.nextafter(math.pi, 0)]])
    for v in values:
        det.update(0.0, [v, -v, 0.5 * v, 2 * v], [0.0] * 4)
        want = [abs(wrap_angle_float(x)) for x in (v, -v, 0.5 * v, 2 * v)]
        assert det.rms.tolist() == want, v


def test_window_longer_than_the_rows_hold_is_a_config_error():
    FaultDetector(dt=0.001)  # 500 samples: fits
    with pytest.raises(ConfigError, match=rf"window must span at most {DET_MAX_WINDOW} control periods "
                                          r"\(window <= 0.256 s at dt = 0.0005 s\), got 0.5 s = 1000 periods"):
        FaultDetector(dt=0.0005, window=0.5)
