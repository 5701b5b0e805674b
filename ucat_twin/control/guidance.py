"""Guidance of Section 4.1: the ellipse set-points of Eqs. 46-49 and the reference filter of Eq. 45.

Conventions: earth frame NED, eta = [x, y, z, phi, theta, psi] (m, rad), see :mod:`ucat_twin.core.params`.

Eq. 45 is printed ``eta_d'' + 2 gamma eta_d' = gamma^2 (eta_d - eta_p)``, which is unstable
(positive feedback on eta_d, ../shared/paper_notes.md). This module uses the critically damped
filter

    eta_d'' = -2 gamma eta_d' - gamma^2 (eta_d - eta_p)                     (Eq. 45, corrected)

integrated by a double explicit Euler step at the control period dt ("a double Euler integration
is then performed", Sec. 4.1):

    eta_d[k+1]  = eta_d[k]  + dt eta_d'[k]
    eta_d'[k+1] = eta_d'[k] + dt eta_d''[k],   eta_d''[k] from eta_d[k], eta_d'[k], eta_p[k].

Its steady-state lag behind a ramp is 2 / gamma = 0.4 s with Table 3's gamma = 5.

Heading set-point psi_p (Eq. 49), three readings, chosen by ``heading``:

``"los"`` (default)
    Line of sight after Fossen, Breivik and Skjetne (2003), the paper's own citation: psi_p aims
    from the robot's *measured* position (x, y) at the look-ahead point (x_d(t+zeta), y_d(t+zeta))
    of the filtered reference moved a further look-ahead distance Delta
    (GuidanceParams.lookahead_distance, 0.56 m) along the path's tangent t_hat(t+zeta):
    psi_p = atan2(y_a - y, x_a - x), (x_a, y_a) = (x_d, y_d)(t+zeta) + Delta t_hat. This is the
    only reading in which the heading corrects a cross-track error (the text says y is controlled
    "indirectly" through this line of sight). Without Delta (zeta alone is 1.4 cm of path at the
    ellipse's speed) the aim point sits on top of the robot: measured in the twin, the nominal SMC
    robot then circles it, its heading set-point turning 11 times in one lap (psi RMS 0.24 rad);
    with Delta = 0.56 m the heading follows the path (psi RMS 0.03 rad).
``"paper"``
    Eq. 49 exactly as printed: psi_p = atan2(y_d(t+zeta) - y_p(t), x_d(t+zeta) - x_p(t)). Beware:
    the filter lags the set-point by 2/gamma = 0.4 s > zeta = 0.2 s, so x_d(t+zeta) lies *behind*
    x_p(t) along the path, and on the ellipse this vector points backwards (about psi_tangent + pi,
    a few millimetres long; measured in tests/test_guidance.py). Offered for completeness.
``"tangent"``
    The path's tangent read of Eq. 49: psi_p = atan2(y_d(t+zeta) - y_d(t), x_d(t+zeta) - x_d(t)),
    from the filtered reference only; it never corrects a cross-track error.

x_d(t+zeta) and y_d(t+zeta) are exact, not extrapolated: the x and y channels of the filter do not
depend on psi, and x_p, y_p are known functions of time (Eqs. 46-47), so the filter is run ahead
zeta / dt steps (20 with Table 3's zeta = 0.2 s at dt = 0.01 s) in closed form. A look-ahead that
is not a whole number of control steps is rounded to the nearest one.

psi_p is unwrapped (continuous): each new atan2 value is placed within pi of the previous psi_p,
starting from the robot's initial heading, so a yaw error never jumps by 2 pi. When the aiming
vector is shorter than ``min_aim_distance`` (e.g. at t = 0, when the robot sits on the reference)
the previous psi_p is held. Roll and pitch set-points are 0 (passively stable, Sec. 4.1).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from ucat_twin.core.errors import ConfigError
from ucat_twin.core.kinematics import wrap_angle_float
from ucat_twin.core.params import GuidanceParams

HEADINGS: tuple[str, ...] = ("los", "paper", "tangent")
"""Readings of Eq. 49 offered by :class:`Guidance` (see the module docstring)."""


@dataclass
class Reference:
    """The guidance output at one control tick, all (6,) arrays in the earth frame NED.

    eta_p:      pre-filtered set-point [x_p, y_p, z_p, 0, 0, psi_p] of Eqs. 46-49 (m, rad).
    eta_d:      filtered desired pose (m, rad); psi continuous (unwrapped).
    eta_d_dot:  its time derivative (m/s, rad/s).
    eta_d_ddot: its second derivative from Eq. 45 (m/s^2, rad/s^2).
    """

    eta_p: np.ndarray
    eta_d: np.ndarray
    eta_d_dot: np.ndarray
    eta_d_ddot: np.ndarray


def _check_positive(name: str, value, *, allow_zero: bool = False) -> float:
    try:
        v = float(value)
    except (TypeError, ValueError):
        raise ConfigError(f"{name} must be a number, got {value!r}") from None
    ok = math.isfinite(v) and (v >= 0.0 if allow_zero else v > 0.0)
    if not ok:
        allowed = "a finite number >= 0" if allow_zero else "a finite number > 0"
        raise ConfigError(f"{name} must be {allowed}, got {value!r}")
    return v


class ReferenceFilter:
    """The critically damped second-order filter of Eq. 45 (corrected sign), one explicit double
    Euler step of ``dt`` per :meth:`step`, on ``n`` independent channels.

    State: ``position`` (n,) and ``velocity`` (n,). ``acceleration(eta_p)`` is Eq. 45's
    eta_d'' = -2 gamma eta_d' - gamma^2 (eta_d - eta_p) at the current state.
    """

    def __init__(self, gamma: float = GuidanceParams().gamma, dt: float = 0.01, n: int = 6):
        self.gamma = _check_positive("gamma", gamma)
        self.dt = _check_positive("dt", dt)
        if not isinstance(n, (int, np.integer)) or n < 1:
            raise ConfigError(f"n must be a positive integer, got {n!r}")
        self.n = int(n)
        self.position = np.zeros(self.n)
        self.velocity = np.zeros(self.n)

    def reset(self, position, velocity=None) -> None:
        """Put the filter at ``position`` (n,) with ``velocity`` (n,) (default at rest)."""
        self.position = np.array(position, dtype=float).reshape(self.n)
        self.velocity = np.zeros(self.n) if velocity is None else np.array(velocity, dtype=float).reshape(self.n)

    def acceleration(self, eta_p) -> np.ndarray:
        """Eq. 45 (corrected): -2 gamma eta_d' - gamma^2 (eta_d - eta_p), (n,)."""
        g = self.gamma
        return -2.0 * g * self.velocity - g * g * (self.position - np.asarray(eta_p, dtype=float))

    def step(self, eta_p) -> None:
        """Advance one explicit double Euler step of dt with the set-point ``eta_p`` held."""
        acc = self.acceleration(eta_p)
        self.position = self.position + self.dt * self.velocity
        self.velocity = self.velocity + self.dt * acc


class Guidance:
    """Reference generator of Section 4.1: Eqs. 46-49 set-points through the Eq. 45 filter.

    Call :meth:`reset` with the robot's initial pose, then :meth:`step` once per control period
    with the simulated time and the measured pose. ``x_i, y_i`` (Eqs. 46-47) are the initial
    position; the ellipse's time origin is ``t0`` (default: the time of the first step).
    """

    def __init__(self, params: GuidanceParams = GuidanceParams(), dt: float = 0.01, heading: str = "los",
                 *, min_aim_distance: float = 1e-9):
        if not isinstance(params, GuidanceParams):
            raise ConfigError(f"params must be a GuidanceParams, got {type(params).__name__}")
        for name in ("l_x", "omega_x", "l_y", "omega_y", "z_p"):
            v = getattr(params, name)
            if not (isinstance(v, (int, float)) and math.isfinite(v)):
                raise ConfigError(f"GuidanceParams.{name} must be a finite number, got {v!r}")
        _check_positive("GuidanceParams.gamma", params.gamma)
        _check_positive("GuidanceParams.zeta", params.zeta, allow_zero=True)
        if heading not in HEADINGS:
            raise ConfigError(f"heading must be one of {', '.join(HEADINGS)}; got {heading!r}")
        self.params = params
        self.dt = _check_positive("dt", dt)
        self.heading = heading
        self.min_aim_distance = _check_positive("min_aim_distance", min_aim_distance, allow_zero=True)
        self.filter = ReferenceFilter(params.gamma, self.dt, 6)
        self.lookahead_steps = int(round(params.zeta / self.dt))
        self._lookahead_matrices()
        self._origin: np.ndarray | None = None
        self._t0: float | None = None
        self._t_state: float | None = None
        self._eta_p: np.ndarray | None = None
        self._psi_p = 0.0

    # -- closed form of the filter run ahead ------------------------------------------------
    def _lookahead_matrices(self) -> None:
        """x_d(t + N dt) = a . [x_d, x_d'](t) + w . [x_p(t), ..., x_p(t + (N-1) dt)]: the double
        Euler step is linear, s[k+1] = A s[k] + b x_p[k], so the prediction is exact."""
        g, dt, n = self.params.gamma, self.dt, self.lookahead_steps
        a = np.array([[1.0, dt], [-g * g * dt, 1.0 - 2.0 * g * dt]])
        b = np.array([0.0, g * g * dt])
        powers = [np.eye(2)]
        for _ in range(n):
            powers.append(a @ powers[-1])
        self._ahead_state = powers[n][0]  # row of A^N giving the position
        # weight of x_p[k] in the position after N steps: (A^(N-1-k) b)[0]
        self._ahead_input = np.array([(powers[n - 1 - k] @ b)[0] for k in range(n)])
        self._ahead_times = self.dt * np.arange(n)  # s, the look-ahead steps' offsets from tau

    def setpoint_xy(self, tau) -> tuple[np.ndarray, np.ndarray]:
        """Eqs. 46-47 at time(s) ``tau`` since the ellipse's start: x_p, y_p (m)."""
        p = self.params
        tau = np.asarray(tau, dtype=float)
        x0, y0 = (0.0, 0.0) if self._origin is None else (self._origin[0], self._origin[1])
        x_p = x0 + p.l_x * (1.0 - np.cos(p.omega_x * tau))  # Eq. 46
        y_p = y0 + p.l_y * np.sin(p.omega_y * tau)  # Eq. 47
        return x_p, y_p

    def _setpoint_xy_float(self, tau: float) -> tuple[float, float]:
        """:meth:`setpoint_xy` at one time tau (s), on floats (same values: math.cos/sin round
        like np.cos/sin on a scalar)."""
        p = self.params
        x0, y0 = (0.0, 0.0) if self._origin is None else (float(self._origin[0]), float(self._origin[1]))
        return x0 + p.l_x * (1.0 - math.cos(p.omega_x * tau)), y0 + p.l_y * math.sin(p.omega_y * tau)  # Eqs. 46-47

    def lookahead_xy(self, tau: float) -> tuple[float, float]:
        """x_d(t + zeta), y_d(t + zeta): the filter's x and y channels run ahead exactly."""
        n = self.lookahead_steps
        a0, a1 = self._ahead_state.tolist()
        x, y = self.filter.position[:2].tolist()
        u, v = self.filter.velocity[:2].tolist()
        x_ahead = a0 * x + a1 * u
        y_ahead = a0 * y + a1 * v
        if n:
            x_p, y_p = self.setpoint_xy(tau + self._ahead_times)
            x_ahead += float(self._ahead_input.dot(x_p))
            y_ahead += float(self._ahead_input.dot(y_p))
        return x_ahead, y_ahead

    # -- public API -----------------------------------------------------------------------
    def reset(self, eta0, t0: float | None = None) -> None:
        """Start a new ellipse at the robot's pose ``eta0`` (6,) NED: x_i, y_i = eta0[:2];
        eta_d starts at eta0 at rest; psi_p starts at eta0's heading. ``t0``: the ellipse's time
        origin (default: the time given to the first :meth:`step`)."""
        eta0 = np.array(eta0, dtype=float).reshape(-1)
        if eta0.shape != (6,) or not np.all(np.isfinite(eta0)):
            raise ConfigError(f"eta0 must be 6 finite numbers [x, y, z, phi, theta, psi], got {eta0!r}")
        self._origin = eta0.copy()
        self.filter.reset(eta0)
        self._psi_p = float(eta0[5])
        self._eta_p = None
        self._t0 = None if t0 is None else float(t0)
        self._t_state = self._t0

    @property
    def x_i(self) -> float:
        """m, Eq. 46's offset: the initial north position."""
        return float(self._origin[0]) if self._origin is not None else 0.0

    @property
    def y_i(self) -> float:
        """m, Eq. 47's offset: the initial east position."""
        return float(self._origin[1]) if self._origin is not None else 0.0

    def _advance_to(self, t: float) -> None:
        if self._t_state is None:
            self._t_state = t
            if self._t0 is None:
                self._t0 = t
        steps = (t - self._t_state) / self.dt
        n = int(round(steps))
        if n < 0 or steps < -1e-6:
            raise ConfigError(f"Guidance.step: t = {t!r} s is before the last step's time {self._t_state!r} s")
        for _ in range(n):
            # the set-point of the previous tick is held over the step (explicit Euler)
            self.filter.step(self._eta_p if self._eta_p is not None else self.filter.position)
        self._t_state += n * self.dt

    def _heading(self, tau: float, eta: np.ndarray, x_p: float, y_p: float) -> float:
        x_a, y_a = self.lookahead_xy(tau)
        if self.heading == "los":
            x_from, y_from = float(eta[0]), float(eta[1])
            delta = self.params.lookahead_distance
            if delta > 0.0:
                # LOS look-ahead distance: move the aim point Delta further along the path's
                # tangent at t + zeta (derivative of Eqs. 46-47), so the robot never circles it.
                p, ta = self.params, tau + self.params.zeta
                tx = p.l_x * p.omega_x * math.sin(p.omega_x * ta)
                ty = p.l_y * p.omega_y * math.cos(p.omega_y * ta)
                norm = math.hypot(tx, ty)
                if norm > 0.0:
                    x_a += delta * tx / norm
                    y_a += delta * ty / norm
        elif self.heading == "paper":
            x_from, y_from = x_p, y_p
        else:  # tangent
            x_from, y_from = float(self.filter.position[0]), float(self.filter.position[1])
        dx, dy = x_a - x_from, y_a - y_from
        if math.hypot(dx, dy) <= self.min_aim_distance:
            return self._psi_p
        raw = math.atan2(dy, dx)  # Eq. 49 (reading chosen by self.heading)
        return self._psi_p + wrap_angle_float(raw - self._psi_p)

    def step(self, t: float, eta) -> Reference:
        """The reference at simulated time ``t`` (s) given the measured pose ``eta`` (6,) NED.

        Advances the Eq. 45 filter to t (one Euler step per control period since the previous
        call), then computes the set-points of Eqs. 46-49 at t and eta_d'' from Eq. 45."""
        if self._origin is None:
            raise ConfigError("Guidance.step called before reset(eta0)")
        t = float(t)
        if not math.isfinite(t):
            raise ConfigError(f"t must be a finite time in s, got {t!r}")
        eta = np.asarray(eta, dtype=float).reshape(-1)
        if eta.shape != (6,):
            raise ConfigError(f"eta must have 6 elements [x, y, z, phi, theta, psi], got shape {eta.shape}")
        self._advance_to(t)
        tau = t - self._t0
        x_p, y_p = self._setpoint_xy_float(tau)
        self._psi_p = self._heading(tau, eta, x_p, y_p)
        eta_p = np.array([x_p, y_p, self.params.z_p, 0.0, 0.0, self._psi_p])  # Eqs. 46-49
        self._eta_p = eta_p
        acc = self.filter.acceleration(eta_p)  # Eq. 45
        return Reference(
            eta_p=eta_p.copy(),
            eta_d=self.filter.position.copy(),
            eta_d_dot=self.filter.velocity.copy(),
            eta_d_ddot=acc,
        )


__all__ = ["Reference", "ReferenceFilter", "Guidance", "HEADINGS"]
