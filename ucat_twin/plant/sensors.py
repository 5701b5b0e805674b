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

Compiled (issue 10): :func:`sensors_kernel` is the whole measurement. It reads standard normals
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
from ucat_twin.core.types import M_ETA, M_FIN, M_FRESH, M_NU, M_SIZE, Measurement, measurement_from_row


def _param(default, unit: str, doc: str):
    """A sensor parameter defined once: default, unit and doc (the field's metadata, which the
    scenario's ``[sensors]`` section and its field list read)."""
    return field(default=default, metadata={"unit": unit, "doc": doc})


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

    def __post_init__(self) -> None:
        r = self.position_rate
        if r is not None and not (isinstance(r, (int, float)) and math.isfinite(r) and r > 0):
            raise ConfigError(f"sensors.position_rate={r!r} Hz is invalid; allowed: None or a finite number > 0")
        for name in ("position_noise", "depth_noise", "attitude_noise", "rate_noise", "fin_angle_noise"):
            v = getattr(self, name)
            if not (isinstance(v, (int, float)) and math.isfinite(v) and v >= 0):
                raise ConfigError(f"sensors.{name}={v!r} is invalid; allowed: a finite number >= 0")

    @property
    def ideal(self) -> bool:
        return (
            self.position_rate is None
            and self.position_noise == 0
            and self.depth_noise == 0
            and self.attitude_noise == 0
            and self.rate_noise == 0
            and self.fin_angle_noise == 0
        )


SENS_P = Layout(
    ("ideal", 1), ("has_rate", 1), ("period", 1), ("eps", 1), ("position_noise", 1), ("depth_noise", 1),
    ("attitude_noise", 1), ("rate_noise", 1), ("fin_angle_noise", 1),
)
SENS_S = Layout(("next_fix", 1), ("fix", 3), ("have_fix", 1), ("cursor", 1))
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

SENS_PER_TICK_MAX = 17
"""Most standard normals one measurement consumes (3 + 1 + 3 + 6 + 4)."""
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
        for j in range(4):
            meas_out[M_FIN + j] = fin_angle[j]
        meas_out[M_FRESH] = 1.0
        return int(ss[SS_CURSOR])
    c = int(ss[SS_CURSOR])
    eps = sp[SP_EPS]
    has_rate = sp[SP_HAS_RATE] != 0.0
    fresh = 0.0
    if (not has_rate) or t + eps >= ss[SS_NEXT_FIX] or ss[SS_HAVE_FIX] == 0.0:
        s = sp[SP_POS_NOISE]
        if s > 0:
            for j in range(3):
                ss[SS_FIX + j] = eta[j] + (0.0 + s * z_buf[c + j])
            c += 3
        else:
            for j in range(3):
                ss[SS_FIX + j] = eta[j] + 0.0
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
        for j in range(4):
            meas_out[M_FIN + j] = fin_angle[j] + (0.0 + s * z_buf[c + j])
        c += 4
    else:
        for j in range(4):
            meas_out[M_FIN + j] = fin_angle[j] + 0.0
    meas_out[M_FRESH] = fresh
    ss[SS_CURSOR] = c
    return c


def sensor_params_row(params: SensorParams) -> np.ndarray:
    """The SENS_P row of validated SensorParams."""
    r = params.position_rate
    return SENS_P.pack(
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

    def __init__(self, params: SensorParams = SensorParams(), seed: int = 0):
        if not isinstance(params, SensorParams):
            raise ConfigError(f"sensors={params!r} is invalid; allowed: a SensorParams")
        self.sensor_params = params
        self._ideal = params.ideal
        self.params = sensor_params_row(params)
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
    "SensorParams", "SensorModel", "sensors_kernel", "sensor_params_row", "SENS_P", "SENS_S",
    "SENS_P_SIZE", "SENS_S_SIZE", "SENS_ZBUF", "SENS_PER_TICK_MAX",
]
