"""Command filters of the fin amplitudes and zero-directions (Paper, Sec. 3, Eqs. 33-34).

    A_f'' + 2 gamma_A A_f' + gamma_A^2 (A_f - A) = 0            (Eq. 33)
    phi_f'' + 2 gamma_phi phi_f' + gamma_phi^2 (phi_f - phi) = 0  (Eq. 34)

critically damped second-order filters, integrated with the explicit (forward) Euler method with
the step dt = 0.01 s (Paper: "Euler's integration method, with a step-size of 0.01 s"):

    x_{k+1} = x_k + dt x'_k,   x'_{k+1} = x'_k + dt (-2 gamma x'_k - gamma^2 (x_k - u_k)).

The discrete filter has the double eigenvalue 1 - gamma dt (0.9 for gamma_A, 0.97 for gamma_phi):
like the continuous one it never overshoots, and from rest inside [lo, hi] it stays inside
[lo, hi] for any command sequence inside [lo, hi] when gamma dt <= 1 (both q = x' + gamma (x - lo)
and x - lo stay >= 0: x_{k+1} - lo = (1 - gamma dt)(x_k - lo) + dt q_k and q_{k+1} =
(1 - gamma dt) q_k + gamma^2 dt (u_k - lo)). So filtered amplitudes never leave [0, A_max].
gamma dt = 1 (a 0.1 s control period with gamma_A = 10) is the dead-beat limit; beyond it the
filter overshoots, and gamma dt > 1 is refused.

Wrap-around: the zero-direction command may be wrapped to (-pi, pi] (as the allocation returns
it). The filter keeps an unwrapped target, moved from the previous target by the wrapped
difference (the short way, |step| <= pi), and filters that: its output is continuous (unwrapped),
so a hinge never spins a whole turn because an angle wrapped.

A reversal by (almost) exactly pi has no short way: it happens whenever a fin's horizontal force
is 0 and its vertical force changes sign (+pi/2 -> -pi/2, common with the Heaviside allocation,
whose fins are never asked beyond +-pi/2). A fixed rule ("exactly pi goes +pi") would then turn
the fin a further half turn each time and wind it up by whole turns over a run (measured: 7 turns
in a nominal SMC lap). Ties (|step| >= pi - TIE_TOLERANCE) therefore go the way that ends nearer
the fin's zero-direction 0 of its current turn (2 pi round(target / 2 pi)), i.e. through the
fin's forward direction rather than through its backward one: the fin swings back and forth
instead of winding.
"""


from __future__ import annotations

import math

import numpy as np

from ucat_twin.core.errors import ConfigError
from ucat_twin.core.kinematics import wrap_pi as _wrap_pi, wrap_pi_float as _wrap_pi_float
from ucat_twin.core.params import FilterParams

TIE_TOLERANCE = 1e-6
"""rad: a wrapped step within this of +-pi is a tie between the two ways round (see above)."""




def _short_way_float(target: float, cmd: float) -> float:
    """The unwrapped new target: ``target`` moved the short way to the command angle ``cmd``;
    ties (a reversal by pi) go towards the zero-direction of the current turn."""
    d = _wrap_pi_float(cmd - target)
    if abs(d) >= math.pi - TIE_TOLERANCE:
        home = 2.0 * math.pi * round(target / (2.0 * math.pi))
        other = d - math.copysign(2.0 * math.pi, d)
        if abs(target + other - home) < abs(target + d - home):
            d = other
    return target + d


def _short_way(target: np.ndarray, cmd: np.ndarray) -> np.ndarray:
    """:func:`_short_way_float` on arrays (the batch path)."""
    d = _wrap_pi(cmd - target)
    tie = np.abs(d) >= np.pi - TIE_TOLERANCE
    if np.any(tie):
        home = 2.0 * np.pi * np.round(target / (2.0 * np.pi))
        other = d - np.copysign(2.0 * np.pi, d)
        d = np.where(tie & (np.abs(target + other - home) < np.abs(target + d - home)), other, d)
    return target + d


def _check_filter_params(params: FilterParams) -> None:
    if not isinstance(params, FilterParams):
        raise ConfigError(f"params must be a FilterParams, got {type(params).__name__}")
    if not (math.isfinite(params.dt) and params.dt > 0.0):
        raise ConfigError(f"FilterParams.dt = {params.dt!r} s; allowed: a finite value > 0")
    for name in ("gamma_a", "gamma_phi"):
        g = getattr(params, name)
        if not (math.isfinite(g) and g > 0.0):
            raise ConfigError(f"FilterParams.{name} = {g!r} 1/s; allowed: a finite value > 0")
        if g * params.dt > 1.0 + 1e-12:
            raise ConfigError(
                f"FilterParams.{name} * dt = {g} * {params.dt} = {g * params.dt!r}; allowed: <= 1 "
                "(forward Euler of Eqs. 33-34 overshoots or diverges beyond)"
            )


class CommandFilter:
    """Eqs. 33-34 for ``n`` fins (or a batch: ``n`` may be a shape tuple, e.g. (n_sims, 4)).

    State (arrays of shape (n,)): ``amplitude``, ``amplitude_rate``, ``zero_direction``
    (unwrapped), ``zero_direction_rate``, ``target_zero_direction`` (the unwrapped command being
    followed). ``reset`` puts the filter at rest; ``step`` advances it by one Euler step of
    ``params.dt`` towards the commands and returns the filtered (amplitude, zero_direction).
    """

    def __init__(self, params: FilterParams = FilterParams(), n: int | tuple[int, ...] = 4):
        _check_filter_params(params)
        if isinstance(n, (int, np.integer)) and not isinstance(n, bool):
            shape = (int(n),)
        elif isinstance(n, tuple) and all(isinstance(k, (int, np.integer)) for k in n):
            shape = tuple(int(k) for k in n)
        else:
            raise ConfigError(f"n = {n!r}; allowed: a positive integer or a tuple of them")
        if not shape or min(shape) < 1:
            raise ConfigError(f"n = {n!r}; allowed: a positive integer or a tuple of them")
        self.params = params
        self.shape = shape
        self.n = shape[-1]
        self.reset()

    def _vector(self, x, name: str) -> np.ndarray:
        try:
            a = np.asarray(x, dtype=float)
            a = np.broadcast_to(a, self.shape)
        except (TypeError, ValueError):
            raise ConfigError(f"{name} must be numeric with shape {self.shape}, got {x!r}") from None
        if not np.all(np.isfinite(a)):
            raise ConfigError(f"{name} must be finite, got {a!r}")
        return np.array(a, dtype=float)

    def reset(self, amplitude=None, zero_direction=None) -> None:
        """At rest at these values (default 0); zero_direction is taken as given (unwrapped)."""
        self.amplitude = self._vector(0.0 if amplitude is None else amplitude, "amplitude")
        self.zero_direction = self._vector(0.0 if zero_direction is None else zero_direction, "zero_direction")
        self.amplitude_rate = np.zeros(self.shape)
        self.zero_direction_rate = np.zeros(self.shape)
        self.target_amplitude = self.amplitude.copy()
        self.target_zero_direction = self.zero_direction.copy()

    def step(self, amplitude_cmd, zero_direction_cmd) -> tuple[np.ndarray, np.ndarray]:
        """One forward-Euler step of Eqs. 33-34; returns copies of (amplitude, zero_direction)."""
        a_cmd = self._vector(amplitude_cmd, "amplitude_cmd")
        p_cmd = self._vector(zero_direction_cmd, "zero_direction_cmd")
        return self.step_unchecked(a_cmd, p_cmd)

    def step_unchecked(self, a_cmd: np.ndarray, p_cmd: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """:meth:`step` without input validation, for a caller whose commands are known to be
        finite float arrays of the filter's shape (the controller plugin, once per tick)."""
        if len(self.shape) == 1:
            return self._step_floats(a_cmd, p_cmd)
        self.target_amplitude = np.array(a_cmd, dtype=float)
        # Short way: move the unwrapped target by the wrapped difference (ties: see module doc).
        self.target_zero_direction = _short_way(self.target_zero_direction, p_cmd)
        dt = self.params.dt
        g = self.params.gamma_a
        acc = -2.0 * g * self.amplitude_rate - g * g * (self.amplitude - a_cmd)  # Eq. 33
        self.amplitude = self.amplitude + dt * self.amplitude_rate
        self.amplitude_rate = self.amplitude_rate + dt * acc
        g = self.params.gamma_phi
        acc = -2.0 * g * self.zero_direction_rate - g * g * (self.zero_direction - self.target_zero_direction)  # Eq. 34
        self.zero_direction = self.zero_direction + dt * self.zero_direction_rate
        self.zero_direction_rate = self.zero_direction_rate + dt * acc
        return self.amplitude.copy(), self.zero_direction.copy()

    def _step_floats(self, a_cmd: np.ndarray, p_cmd: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """The step above for one set of n fins, on Python floats: the same operations in the
        same order (same results, bit for bit) without NumPy's per-call cost on 4-vectors."""
        dt = self.params.dt
        a_c = a_cmd.tolist()
        # Short way: move the unwrapped target by the wrapped difference (ties: see module doc).
        target = [_short_way_float(tz, p) for p, tz in zip(p_cmd.tolist(), self.target_zero_direction.tolist())]
        g = self.params.gamma_a
        amp, amp_rate = [], []
        for x, v, u in zip(self.amplitude.tolist(), self.amplitude_rate.tolist(), a_c):
            acc = -2.0 * g * v - g * g * (x - u)  # Eq. 33
            amp.append(x + dt * v)
            amp_rate.append(v + dt * acc)
        g = self.params.gamma_phi
        phi, phi_rate = [], []
        for x, v, u in zip(self.zero_direction.tolist(), self.zero_direction_rate.tolist(), target):
            acc = -2.0 * g * v - g * g * (x - u)  # Eq. 34
            phi.append(x + dt * v)
            phi_rate.append(v + dt * acc)
        self.target_amplitude = np.array(a_c)
        self.target_zero_direction = np.array(target)
        self.amplitude, self.amplitude_rate = np.array(amp), np.array(amp_rate)
        self.zero_direction, self.zero_direction_rate = np.array(phi), np.array(phi_rate)
        return self.amplitude.copy(), self.zero_direction.copy()


__all__ = ["CommandFilter"]
