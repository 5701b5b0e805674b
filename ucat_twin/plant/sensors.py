"""The robot's sensors: what a controller is given instead of the true state (no MuJoCo here).

Model (Paper, Sec. 4.1; Twin choices documented here):

* position (x, y) comes from camera fixes of the floor markers in the earth frame (NED), taken at
  ``position_rate`` Hz (the paper's camera: 10 Hz) and held between fixes, with Gaussian noise of
  std ``position_noise``; ``position_rate=None`` gives a fix at every control tick;
* depth z comes from the pressure sensor at every control tick, std ``depth_noise`` (a camera fix
  also carries a z, but the depth sensor supersedes it: ``position_noise`` acts on x and y);
* attitude (phi, theta, psi), std ``attitude_noise``, and body rates nu, std ``rate_noise``, every tick;
* fin angles (encoders), std ``fin_angle_noise``, every tick.

Noise comes from ``numpy.random.default_rng(seed)``; the default (all zero) is ideal
measurements at the control rate and draws no random numbers. Draws happen in a fixed order per
tick, so the seed alone decides the noise.

Compiled: :func:`sensors_kernel` is the whole measurement. It reads standard normals
from a per-sim buffer ``z_buf`` (SENS_ZBUF values) pre-drawn with ``rng.standard_normal`` from the
seeded generator and consumed in the order above (fix x, y, z when a fix is taken and
position_noise > 0; depth 1; attitude 3; rates 6; fin angles 4; each only when its noise > 0), so
the numbers are those of ``rng.normal(0, std, k)`` (= 0.0 + std x standard_normal(k)) drawn in
that order, bit for bit. The read position is the state's ``cursor``; before a tick, when fewer
than SENS_PER_TICK_MAX normals are left, :meth:`SensorModel.refill` keeps the unread tail, draws
the rest and sets the cursor to 0.

SENS_P (float64, SENS_P_SIZE): ideal (1: 1.0 = copy the true state), has_rate (1: 0.0 = a fix
every tick), period (1, s: 1 / position_rate), eps (1, s: fix-time tolerance), position_noise,
depth_noise, attitude_noise, rate_noise, fin_angle_noise (1 each).
SENS_S (float64, SENS_S_SIZE): next_fix (1, s), fix (3: the held x, y, z), have_fix (1),
cursor (1: next unread index of z_buf).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from ucat_twin.core.errors import ConfigError
from ucat_twin.core.jit import njit
from ucat_twin.core.kinematics import wrap_angle_float
from ucat_twin.core.layout import Layout, adopt_rows, check_row
from ucat_twin.core.robot import N_FINS
from ucat_twin.core.types import M_ETA, M_FIN, M_FRESH, M_NU, M_SIZE, Measurement, measurement_from_row
from ucat_twin.plant import estimator as _est
from ucat_twin.plant.estimator import EST_P_SIZE, EST_S_SIZE, estimator_kernel, estimator_params_row

POSITION_SOURCES = ("ideal", "camera")
"""Where position fixes come from: the true state (the synthetic fix model) or the hull camera."""
VELOCITY_SOURCES = ("ideal", "estimated")
"""Where the controllers' linear velocities come from: the true state (with rate_noise) or the filter."""
MAX_FIX_LATENCY = 0.5
"""s: the largest fix latency (the estimator's ring buffer holds ucat_twin.plant.estimator.RING ticks)."""


def _param(default, unit: str, doc: str, **extra):
    """A sensor parameter defined once: default, unit and doc (the field's metadata, which the
    scenario's ``[sensors]`` section and its field list read); ``extra``: choices (a string
    field's words), allowed (its allowed text), lo/hi (a number's bounds)."""
    return field(default=default, metadata={"unit": unit, "doc": doc, **extra})


@dataclass(frozen=True)
class SensorParams:
    """The sensor model's parameters (the scenario's ``[sensors]`` section): sampling and Gaussian
    noise (standard deviations) of the measurements."""

    position_rate: float | None = _param(None, "Hz", "camera position fixes; absent = a fix every control tick "
                                         "(ideal). Paper's camera: 10 Hz")
    position_noise: float = _param(0.0, "m", "std of Gaussian noise on the x, y of a position fix (depth comes "
                                   "from its own sensor)")
    depth_noise: float = _param(0.0, "m", "std of Gaussian noise on z (depth sensor, every tick)")
    attitude_noise: float = _param(0.0, "rad", "std of Gaussian noise on phi, theta, psi")
    rate_noise: float = _param(0.0, "m/s, rad/s", "std of Gaussian noise on nu")
    fin_angle_noise: float = _param(0.0, "rad", "encoder noise (std) on the fin angles")
    position_source: str = _param("ideal", "-", "ideal (fixes from the true state: position_rate, position_noise, "
                                  "fix_latency, fix_dropout) | camera (fixes from the hull camera's marker "
                                  "detections; needs [scene] kind = pool)", choices=POSITION_SOURCES,
                                  allowed="ideal | camera")
    velocity_source: str = _param("ideal", "-", "ideal (the true body velocity, with rate_noise) | estimated "
                                  "(the Kalman filter's)", choices=VELOCITY_SOURCES, allowed="ideal | estimated")
    fix_latency: float = _param(0.0, "s", "delay from a fix's image time to its use (fixes from the true state; "
                                "needs the filter: velocity_source = estimated or position_source = camera)",
                                lo=0.0, hi=MAX_FIX_LATENCY, allowed=f"a number in [0, {MAX_FIX_LATENCY:g}]")
    fix_dropout: float = _param(0.0, "-", "probability that a fix from the true state is lost", lo=0.0, hi=1.0,
                                allowed="a number in [0, 1)")
    fix_std: float | None = _param(None, "m", "the filter's std of a position fix; absent = position_noise "
                                   f"(floor {_est.FIX_STD_FLOOR:g} m) for fixes from the true state, "
                                   f"{_est.CAMERA_FIX_STD:g} m for the camera", allowed="absent or a number > 0")
    estimator_accel: float = _param(_est.DEFAULT_ACCEL, "m/s^2", "the filter's largest acceleration: process "
                                    "noise q = a^2 x the fix period (x, y), a^2 x the control period (z)",
                                    allowed="a number > 0")

    def __post_init__(self) -> None:
        r = self.position_rate
        if r is not None and not (isinstance(r, (int, float)) and math.isfinite(r) and r > 0):
            raise ConfigError(f"sensors.position_rate={r!r} Hz is invalid; allowed: None or a finite number > 0")
        for name in ("position_noise", "depth_noise", "attitude_noise", "rate_noise", "fin_angle_noise"):
            v = getattr(self, name)
            if not (isinstance(v, (int, float)) and math.isfinite(v) and v >= 0):
                raise ConfigError(f"sensors.{name}={v!r} is invalid; allowed: a finite number >= 0")
        self._check_estimator()

    def _check_estimator(self) -> None:
        """The sources, the fix latency/dropout, the filter's fix_std and accel (one line each)."""
        if self.position_source not in POSITION_SOURCES:
            raise ConfigError(f"sensors.position_source={self.position_source!r} is invalid; allowed: ideal | camera")
        if self.velocity_source not in VELOCITY_SOURCES:
            raise ConfigError(f"sensors.velocity_source={self.velocity_source!r} is invalid; allowed: ideal | "
                              "estimated")

        def num(v):
            return isinstance(v, (int, float)) and not isinstance(v, bool) and math.isfinite(v)

        lat, drop = self.fix_latency, self.fix_dropout
        if not (num(lat) and 0.0 <= lat <= MAX_FIX_LATENCY):
            raise ConfigError(f"sensors.fix_latency={lat!r} s is invalid; allowed: a number in [0, {MAX_FIX_LATENCY:g}]")
        if not (num(drop) and 0.0 <= drop < 1.0):
            raise ConfigError(f"sensors.fix_dropout={drop!r} is invalid; allowed: a number in [0, 1)")
        if self.fix_std is not None and not (num(self.fix_std) and self.fix_std > 0):
            raise ConfigError(f"sensors.fix_std={self.fix_std!r} m is invalid; allowed: absent or a number > 0")
        if not (num(self.estimator_accel) and self.estimator_accel > 0):
            raise ConfigError(f"sensors.estimator_accel={self.estimator_accel!r} m/s^2 is invalid; allowed: a "
                              "number > 0")
        if lat > 0 and not self.estimator:
            raise ConfigError(f"sensors.fix_latency={lat!r} s needs the filter; allowed: 0, or velocity_source = "
                              "'estimated' or position_source = 'camera'")

    @property
    def estimator(self) -> bool:
        """True when the Kalman filter (ucat_twin.plant.estimator) feeds the controllers."""
        return self.position_source == "camera" or self.velocity_source == "estimated"

    @property
    def fix_period(self) -> float | None:
        """s between fixes (camera frames): 1 / position_rate; the camera's default rate is
        CAMERA_RATE; None = a fix every control tick."""
        if self.position_rate is not None:
            return 1.0 / self.position_rate
        return 1.0 / CAMERA_RATE if self.position_source == "camera" else None

    @property
    def ideal(self) -> bool:
        return (
            self.position_rate is None
            and self.position_noise == 0
            and self.depth_noise == 0
            and self.attitude_noise == 0
            and self.rate_noise == 0
            and self.fin_angle_noise == 0
            and self.fix_dropout == 0
            and not self.estimator
        )


CAMERA_RATE = 10.0
"""Hz: the camera's frame rate when position_rate is absent (Paper, Sec. 4.1: 10 Hz)."""


SENS_P = Layout(
    ("ideal", 1), ("has_rate", 1), ("period", 1), ("eps", 1), ("position_noise", 1), ("depth_noise", 1),
    ("attitude_noise", 1), ("rate_noise", 1), ("fin_angle_noise", 1), ("dropout", 1), ("drop_z", 1),
    ("est", EST_P_SIZE),
)
SENS_S = Layout(("next_fix", 1), ("fix", 3), ("have_fix", 1), ("cursor", 1), ("est", EST_S_SIZE))
SENS_P_SIZE = SENS_P.size
SENS_S_SIZE = SENS_S.size
SP_IDEAL = SENS_P.offset("ideal")
SP_HAS_RATE = SENS_P.offset("has_rate")
SP_PERIOD = SENS_P.offset("period")
SP_EPS = SENS_P.offset("eps")
SP_POS_NOISE = SENS_P.offset("position_noise")
SP_DEPTH_NOISE = SENS_P.offset("depth_noise")
SP_ATT_NOISE = SENS_P.offset("attitude_noise")
SP_RATE_NOISE = SENS_P.offset("rate_noise")
SP_FIN_NOISE = SENS_P.offset("fin_angle_noise")
SS_NEXT_FIX = SENS_S.offset("next_fix")
SS_FIX = SENS_S.offset("fix")
SS_HAVE_FIX = SENS_S.offset("have_fix")
SS_CURSOR = SENS_S.offset("cursor")
SP_DROPOUT = SENS_P.offset("dropout")
SP_DROP_Z = SENS_P.offset("drop_z")
SP_EST = SENS_P.offset("est")
"""The estimator's EST_P row inside the sensors' row (ucat_twin.plant.estimator)."""
SS_EST = SENS_S.offset("est")
"""The estimator's EST_S row inside the sensors' state."""
SP_EST_ON = SP_EST + _est.EP_ON
SP_CAMERA = SP_EST + _est.EP_CAMERA
SS_NEXT_FRAME = SS_EST + _est.ES_NEXT_FRAME

SENS_PER_TICK_MAX = 18
"""Most standard normals one measurement consumes (1 + 3 + 1 + 3 + 6 + 4)."""
SENS_ZBUF = 1024
"""Length of a simulation's buffer of pre-drawn standard normals."""



@njit
def sensors_kernel(sp, ss, t, eta, nu, fin_angle, z_buf, meas_out) -> int:
    """One measurement at time t (s, non-decreasing between calls) of the true eta (6, NED),
    nu (6, body), fin_angle (4) into meas_out (MEAS row: eta, nu, fin_angle, fresh), noise from
    z_buf[cursor:] in the documented draw order; returns the new cursor (the state's too)."""
    if sp[SP_IDEAL] != 0.0:
        for j in range(6):
            meas_out[M_ETA + j] = eta[j]
            meas_out[M_NU + j] = nu[j]
        for j in range(N_FINS):
            meas_out[M_FIN + j] = fin_angle[j]
        meas_out[M_FRESH] = 1.0
        return int(ss[SS_CURSOR])
    c = int(ss[SS_CURSOR])
    eps = sp[SP_EPS]
    has_rate = sp[SP_HAS_RATE] != 0.0
    fresh = 0.0
    camera = sp[SP_CAMERA] != 0.0
    if (not camera) and ((not has_rate) or t + eps >= ss[SS_NEXT_FIX] or ss[SS_HAVE_FIX] == 0.0):
        dropped = False
        if sp[SP_DROPOUT] > 0.0:  # one normal: the fix is lost when it falls below drop_z
            dropped = z_buf[c] < sp[SP_DROP_Z] and ss[SS_HAVE_FIX] != 0.0
            c += 1
        s = sp[SP_POS_NOISE]
        if dropped:
            if s > 0:
                c += 3
            if sp[SP_EST_ON] != 0.0:
                ss[SS_EST + _est.ES_FRAMES] += 1.0
                ss[SS_EST + _est.ES_DROPPED] += 1.0
        elif s > 0:
            for j in range(3):
                ss[SS_FIX + j] = eta[j] + (0.0 + s * z_buf[c + j])
            c += 3
        else:
            for j in range(3):
                ss[SS_FIX + j] = eta[j] + 0.0
        if not dropped:
            ss[SS_HAVE_FIX] = 1.0
            fresh = 1.0
        if has_rate:
            period = sp[SP_PERIOD]
            while ss[SS_NEXT_FIX] <= t + eps:
                ss[SS_NEXT_FIX] += period
    meas_out[M_ETA] = ss[SS_FIX]
    meas_out[M_ETA + 1] = ss[SS_FIX + 1]
    s = sp[SP_DEPTH_NOISE]
    if s > 0:
        meas_out[M_ETA + 2] = eta[2] + (0.0 + s * z_buf[c])
        c += 1
    else:
        meas_out[M_ETA + 2] = eta[2] + 0.0
    s = sp[SP_ATT_NOISE]
    if s > 0:
        for j in range(3):
            a = eta[3 + j] + (0.0 + s * z_buf[c + j])
            meas_out[M_ETA + 3 + j] = wrap_angle_float(a)  # [-pi, pi)
        c += 3
    else:
        for j in range(3):
            meas_out[M_ETA + 3 + j] = eta[3 + j] + 0.0
    s = sp[SP_RATE_NOISE]
    if s > 0:
        for j in range(6):
            meas_out[M_NU + j] = nu[j] + (0.0 + s * z_buf[c + j])
        c += 6
    else:
        for j in range(6):
            meas_out[M_NU + j] = nu[j] + 0.0
    s = sp[SP_FIN_NOISE]
    if s > 0:
        for j in range(N_FINS):
            meas_out[M_FIN + j] = fin_angle[j] + (0.0 + s * z_buf[c + j])
        c += 4
    else:
        for j in range(N_FINS):
            meas_out[M_FIN + j] = fin_angle[j] + 0.0
    meas_out[M_FRESH] = fresh
    ss[SS_CURSOR] = c
    if sp[SP_EST_ON] != 0.0:  # the filter between the sensors and the controller
        estimator_kernel(sp[SP_EST:SP_EST + EST_P_SIZE], ss[SS_EST:SS_EST + EST_S_SIZE], t, eta, nu, fresh != 0.0,
                         ss[SS_FIX], ss[SS_FIX + 1], meas_out, M_ETA, M_NU, M_FRESH)
    return c


def sensor_params_row(params: SensorParams, control_period: float = 0.01) -> np.ndarray:
    """The SENS_P row of validated SensorParams (``control_period``: s, the filter's tick)."""
    from statistics import NormalDist

    r = params.position_rate
    p = params
    fp = p.fix_period if p.fix_period is not None else float(control_period)
    fix_std = p.fix_std
    if fix_std is None:
        fix_std = _est.CAMERA_FIX_STD if p.position_source == "camera" else max(p.position_noise, _est.FIX_STD_FLOOR)
    est = estimator_params_row(on=p.estimator, camera=p.position_source == "camera",
                               est_vel=p.velocity_source == "estimated", control_period=control_period,
                               latency=p.fix_latency, accel=p.estimator_accel, fix_period=fp, fix_std=fix_std,
                               depth_std=max(p.depth_noise, _est.DEPTH_STD_FLOOR))
    return SENS_P.pack(
        dropout=p.fix_dropout, drop_z=NormalDist().inv_cdf(p.fix_dropout) if p.fix_dropout > 0 else 0.0, est=est,
        ideal=1.0 if params.ideal else 0.0, has_rate=0.0 if r is None else 1.0,
        period=0.0 if r is None else 1.0 / r, eps=SensorModel._EPS,
        position_noise=params.position_noise, depth_noise=params.depth_noise,
        attitude_noise=params.attitude_noise, rate_noise=params.rate_noise,
        fin_angle_noise=params.fin_angle_noise,
    )


class SensorModel:
    """Turns the true state into a :class:`Measurement`, one call per control tick.

    ``measure(t, eta, nu, fin_angle)`` must be called with non-decreasing t; a camera fix is
    taken at the first call with ``t >= next fix time`` (fixes at 0, 1/rate, 2/rate, ...).

    Rows: ``params`` (SENS_P), ``state`` (SENS_S), ``z_buf`` (SENS_ZBUF standard normals from
    ``rng``); :meth:`adopt` moves params/state into given views; :meth:`refill` tops up z_buf."""

    _EPS = 1e-9  # s, tolerance on fix times (tick times are sums of floats)

    def __init__(self, params: SensorParams = SensorParams(), seed: int = 0, control_period: float = 0.01):
        if not isinstance(params, SensorParams):
            raise ConfigError(f"sensors={params!r} is invalid; allowed: a SensorParams")
        self.sensor_params = params
        self._ideal = params.ideal
        self.params = sensor_params_row(params, control_period)
        self.state = SENS_S.zeros()
        self.z_buf = np.zeros(SENS_ZBUF)
        self._out = np.zeros(M_SIZE)
        self.reset(seed)

    def adopt(self, params_view: np.ndarray, state_view: np.ndarray, z_buf_view: np.ndarray | None = None) -> None:
        """Copy params and state (and the normals buffer, when a view of the same length is given)
        into the given views (SENS_P_SIZE, SENS_S_SIZE, SENS_ZBUF) and use them from now on."""
        if z_buf_view is not None:
            check_row("z_buf_view", z_buf_view, self.z_buf.size)
        adopt_rows(self, params_view, state_view, SENS_P_SIZE, SENS_S_SIZE)
        if z_buf_view is not None:
            z_buf_view[:] = self.z_buf
            self.z_buf = z_buf_view

    def reset(self, seed: int | None = None) -> None:
        if seed is not None:
            if isinstance(seed, bool) or not isinstance(seed, (int, np.integer)) or seed < 0:
                raise ConfigError(f"seed={seed!r} is invalid; allowed: an integer >= 0")
            self.seed = int(seed)
        self.rng = np.random.default_rng(self.seed)
        self.state[:] = 0.0
        if not self._ideal:
            self.z_buf[:] = self.rng.standard_normal(self.z_buf.size)

    def refill(self) -> None:
        """Keep z_buf's unread tail, draw the rest from ``rng`` (stream order kept), cursor <- 0;
        only when fewer than SENS_PER_TICK_MAX normals are left."""
        c = int(self.state[SS_CURSOR])
        n = self.z_buf.size
        if c <= n - SENS_PER_TICK_MAX:
            return
        tail = self.z_buf[c:].copy()
        self.z_buf[:tail.size] = tail
        self.z_buf[tail.size:] = self.rng.standard_normal(n - tail.size)
        self.state[SS_CURSOR] = 0.0

    def measure_row(self, t: float, eta: np.ndarray, nu: np.ndarray, fin_angle: np.ndarray, out: np.ndarray) -> None:
        """:func:`sensors_kernel` into ``out`` (a MEAS row), refilling the buffer first if needed."""
        if not self._ideal:
            self.refill()
        sensors_kernel(self.params, self.state, float(t), eta, nu, fin_angle, self.z_buf, out)

    def measure(self, t: float, eta: np.ndarray, nu: np.ndarray, fin_angle: np.ndarray) -> Measurement:
        out = self._out
        self.measure_row(t, np.asarray(eta, dtype=float), np.asarray(nu, dtype=float),
                         np.asarray(fin_angle, dtype=float), out)
        return measurement_from_row(t, out)


__all__ = [
    "SensorParams", "SensorModel", "sensors_kernel", "sensor_params_row", "SENS_P", "SENS_S", "POSITION_SOURCES",
    "VELOCITY_SOURCES", "CAMERA_RATE", "SP_CAMERA", "SS_NEXT_FRAME", "SS_EST", "SP_EST",
    "SENS_P_SIZE", "SENS_S_SIZE", "SENS_ZBUF", "SENS_PER_TICK_MAX",
]
