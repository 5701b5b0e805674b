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
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from ucat_twin.core.errors import ConfigError
from ucat_twin.core.types import Measurement
from ucat_twin.core.kinematics import wrap_angle


@dataclass(frozen=True)
class SensorParams:
    position_rate: float | None = None
    """Hz, camera position fixes; None = a fix every control tick (ideal). Paper's camera: 10 Hz."""
    position_noise: float = 0.0
    """m, std of Gaussian noise on the x, y of a position fix (depth comes from its own sensor)."""
    depth_noise: float = 0.0
    """m, std of Gaussian noise on z (depth sensor, every tick)."""
    attitude_noise: float = 0.0
    """rad, std on phi, theta, psi."""
    rate_noise: float = 0.0
    """m/s and rad/s, std on nu."""
    fin_angle_noise: float = 0.0
    """rad, encoder noise on the fin angles."""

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


class SensorModel:
    """Turns the true state into a :class:`Measurement`, one call per control tick.

    ``measure(t, eta, nu, fin_angle)`` must be called with non-decreasing t; a camera fix is
    taken at the first call with ``t >= next fix time`` (fixes at 0, 1/rate, 2/rate, ...)."""

    _EPS = 1e-9  # s, tolerance on fix times (tick times are sums of floats)

    def __init__(self, params: SensorParams = SensorParams(), seed: int = 0):
        if not isinstance(params, SensorParams):
            raise ConfigError(f"sensors={params!r} is invalid; allowed: a SensorParams")
        self.params = params
        self._ideal = params.ideal
        self.reset(seed)

    def reset(self, seed: int | None = None) -> None:
        if seed is not None:
            if isinstance(seed, bool) or not isinstance(seed, (int, np.integer)) or seed < 0:
                raise ConfigError(f"seed={seed!r} is invalid; allowed: an integer >= 0")
            self.seed = int(seed)
        self.rng = np.random.default_rng(self.seed)
        self._next_fix = 0.0
        self._fix = np.zeros(3)
        self._have_fix = False

    def measure(self, t: float, eta: np.ndarray, nu: np.ndarray, fin_angle: np.ndarray) -> Measurement:
        if self._ideal:
            return Measurement(t=t, eta=eta.copy(), nu=nu.copy(), fin_angle=fin_angle.copy(), position_fresh=True)
        p = self.params
        rng = self.rng
        fresh = False
        if p.position_rate is None or t + self._EPS >= self._next_fix or not self._have_fix:
            self._fix = eta[:3] + (rng.normal(0.0, p.position_noise, 3) if p.position_noise > 0 else 0.0)
            self._have_fix = True
            fresh = True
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
        return Measurement(t=t, eta=out, nu=np.array(nu_m, dtype=float), fin_angle=np.array(fa, dtype=float), position_fresh=fresh)


__all__ = ["SensorParams", "SensorModel"]
