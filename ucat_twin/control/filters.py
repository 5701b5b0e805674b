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
in a nominal SMC lap). Ties (``|step| >= pi - TIE_TOLERANCE``, a band, not an exact pi)
therefore go the way that ends nearer the fin's zero-direction of its current turn,
``home = 2 pi round(target / 2 pi)``, i.e. through the fin's forward direction rather than through
its backward one: the fin swings back and forth instead of winding.

Two cases make that rule hinge on one ulp, and each has a band and a stated choice (a modelling
choice: the paper's filters, Eqs. 33-34, filter an angle and never meet a winding):

* The target within TIE_TOLERANCE of a half turn (an odd multiple of pi): its current turn is
  undecided (``round(-0.5)`` against ``round(-0.5 - 1 ulp)``) and both ends are zero-directions.
  The fin takes the end nearer the unwound zero (``|end|`` smaller): its winding is undone, never
  extended. (For a target of +-pi this is the end 0, which the earlier rule also gave when the
  target was exactly +-pi, by round-half-to-even.)
* The two ends equally near ``home`` within TIE_TOLERANCE (the target at home, the command a
  half turn away): the fin goes ``+pi`` (the way the wrap to (-pi, pi] gives an exact reversal),
  whether the command's wrap came out at +pi or one ulp above -pi.

fr_detector_smc meets the first case at 33.06 s (fin RL, a target one ulp beyond -pi in the loop
that recorded the test reference, exactly -pi in the engine): the earlier rule sent the one to
-2 pi and the other to 0 (0.012 m of position RMS between two correct runs); the band sends both
to 0, whatever that bit.

Compiled kernels: the arithmetic is written once, as numba kernels over packed
float64 rows (:mod:`ucat_twin.core.jit`); :class:`CommandFilter` validates and packs its
configuration into ``params``, keeps its values in ``state`` and calls the kernels. One row
holds FILTER_N = 4 channels (the fins FR, RR, RL, FL); the lockstep engine stacks N filters'
rows into (N, size) arrays and calls the same kernels on row views (``adopt``).

``FILTER_P`` (parameters), FILTER_P_SIZE = 3:
    gamma_A (1/s) F_GAMMA_A = 0, gamma_phi (1/s) F_GAMMA_PHI = 1, dt (s) F_DT = 2.
``FILTER_S`` (state, 4 channels each), FILTER_S_SIZE = 24:
    amplitude F_AMP = 0, amplitude_rate F_AMP_RATE = 4, zero_direction (unwrapped) F_ZERO = 8,
    zero_direction_rate F_ZERO_RATE = 12, target_amplitude F_TARGET_AMP = 16,
    target_zero_direction (unwrapped) F_TARGET_ZERO = 20.

Kernels: :func:`filter_reset_kernel`, :func:`filter_step_kernel` (one row of 4 channels),
:func:`filter_step_rows_kernel` (m rows), :func:`short_way_kernel` (the wrap-around rule).
A filter of another shape (n fins, or a batch (n_sims, 4)) keeps its channels in rows of 4,
in C order, the last row padded with channels at rest on 0 (commands 0: they stay 0).
"""

from __future__ import annotations

import math

import numpy as np

from ucat_twin.core.errors import ConfigError
from ucat_twin.core.jit import njit
from ucat_twin.core.kinematics import wrap_pi_float
from ucat_twin.core.layout import Layout, adopt_rows
from ucat_twin.core.params import FilterParams

TIE_TOLERANCE = 1e-6
"""rad: a wrapped step within this of +-pi is a tie between the two ways round, a target within
this of an odd multiple of pi is half a turn, and two ends whose distances from home differ by
less than this are equally near (see above)."""


FILTER_N = 4
"""Channels in one filter row (the four fins)."""
FILTER_P = Layout(("gamma_a", 1), ("gamma_phi", 1), ("dt", 1))
F_GAMMA_A = FILTER_P.offset("gamma_a")
F_GAMMA_PHI = FILTER_P.offset("gamma_phi")
F_DT = FILTER_P.offset("dt")
FILTER_P_SIZE = FILTER_P.size
FILTER_S = Layout(("amplitude", FILTER_N), ("amplitude_rate", FILTER_N), ("zero_direction", FILTER_N),
                  ("zero_direction_rate", FILTER_N), ("target_amplitude", FILTER_N),
                  ("target_zero_direction", FILTER_N))
F_AMP = FILTER_S.offset("amplitude")
F_AMP_RATE = FILTER_S.offset("amplitude_rate")
F_ZERO = FILTER_S.offset("zero_direction")
F_ZERO_RATE = FILTER_S.offset("zero_direction_rate")
F_TARGET_AMP = FILTER_S.offset("target_amplitude")
F_TARGET_ZERO = FILTER_S.offset("target_zero_direction")
FILTER_S_SIZE = FILTER_S.size

_STATE_FIELDS = ("amplitude", "amplitude_rate", "zero_direction", "zero_direction_rate", "target_amplitude",
                 "target_zero_direction")


# -- kernels ---------------------------------------------------------------------------------
@njit
def short_way_kernel(target, cmd):
    """The unwrapped new target: ``target`` moved the short way to the command angle ``cmd``;
    a tie (a reversal by pi, within TIE_TOLERANCE) goes to the end nearer the zero-direction of
    the current turn; a target within the band of a half turn to the end nearer the unwound
    zero; two ends equally near home to +pi (module doc)."""
    d = wrap_pi_float(cmd - target)
    if abs(d) >= math.pi - TIE_TOLERANCE:
        up = d if d > 0.0 else d + 2.0 * math.pi  # the two ways round: + and -
        down = up - 2.0 * math.pi
        turns = target / (2.0 * math.pi)
        if abs(turns - math.floor(turns) - 0.5) * 2.0 * math.pi <= TIE_TOLERANCE:
            d = down if abs(target + down) < abs(target + up) else up  # half a turn: unwind
        else:
            home = 2.0 * math.pi * round(turns)
            a, b = abs(target + up - home), abs(target + down - home)
            d = down if b < a - TIE_TOLERANCE else up
    return target + d


@njit
def filter_reset_kernel(p, s, amplitude, zero_direction):
    """At rest at amplitude (4,) and zero_direction (4,) (taken as given, unwrapped); the targets
    are these values."""
    for i in range(FILTER_N):
        s[F_AMP + i] = amplitude[i]
        s[F_AMP_RATE + i] = 0.0
        s[F_ZERO + i] = zero_direction[i]
        s[F_ZERO_RATE + i] = 0.0
        s[F_TARGET_AMP + i] = amplitude[i]
        s[F_TARGET_ZERO + i] = zero_direction[i]


@njit
def filter_step_kernel(p, s, a_cmd, phi_cmd, a_out, phi_out):
    """One forward-Euler step of Eqs. 33-34 towards the commands a_cmd (4,), phi_cmd (4,) (rad,
    wrapped or not); writes the filtered amplitude and (unwrapped) zero-direction into a_out (4,),
    phi_out (4,). a_out / phi_out may be views of the state."""
    dt = p[F_DT]
    ga = p[F_GAMMA_A]
    gp = p[F_GAMMA_PHI]
    ca, gga = -2.0 * ga, ga * ga
    cp, ggp = -2.0 * gp, gp * gp
    for i in range(FILTER_N):
        u = a_cmd[i]
        # Short way: move the unwrapped target by the wrapped difference (ties: see module doc).
        target = short_way_kernel(s[F_TARGET_ZERO + i], phi_cmd[i])
        x = s[F_AMP + i]
        v = s[F_AMP_RATE + i]
        acc = ca * v - gga * (x - u)  # Eq. 33
        amp = x + dt * v
        s[F_AMP_RATE + i] = v + dt * acc
        x = s[F_ZERO + i]
        v = s[F_ZERO_RATE + i]
        acc = cp * v - ggp * (x - target)  # Eq. 34
        phi = x + dt * v
        s[F_ZERO_RATE + i] = v + dt * acc
        s[F_AMP + i] = amp
        s[F_ZERO + i] = phi
        s[F_TARGET_AMP + i] = u
        s[F_TARGET_ZERO + i] = target
        a_out[i] = amp
        phi_out[i] = phi


@njit
def filter_step_rows_kernel(p, states, a_cmd, phi_cmd, a_out, phi_out):
    """filter_step_kernel over m rows: states (m, FILTER_S_SIZE), the others (m, 4)."""
    for r in range(states.shape[0]):
        filter_step_kernel(p, states[r], a_cmd[r], phi_cmd[r], a_out[r], phi_out[r])


# -- the class -------------------------------------------------------------------------------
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

    State (arrays of the filter's shape, copies of the state rows' slots): ``amplitude``,
    ``amplitude_rate``, ``zero_direction`` (unwrapped), ``zero_direction_rate``,
    ``target_amplitude``, ``target_zero_direction`` (the unwrapped command being followed).
    ``reset`` puts the filter at rest; ``step`` advances it by one Euler step of ``config.dt``
    towards the commands and returns the filtered (amplitude, zero_direction).

    ``config``: the FilterParams given; ``params`` (FILTER_P) and ``state``: the kernels' rows,
    ``state`` (FILTER_S_SIZE,) for up to 4 channels, (m, FILTER_S_SIZE) rows of 4 channels for a
    larger shape; :meth:`adopt` (one row only) moves them into views of the engine's arrays.
    """

    def __init__(self, params: FilterParams = FilterParams(), n: int | tuple[int, ...] = 4):
        _check_filter_params(params)
        if isinstance(n, (int, np.integer)) and not isinstance(n, bool):
            shape = (int(n),)
        elif isinstance(n, tuple) and all(isinstance(k, (int, np.integer)) and not isinstance(k, bool) for k in n):
            shape = tuple(int(k) for k in n)
        else:
            raise ConfigError(f"n = {n!r}; allowed: a positive integer or a tuple of them")
        if not shape or min(shape) < 1:
            raise ConfigError(f"n = {n!r}; allowed: a positive integer or a tuple of them")
        self.config = params
        self.shape = shape
        self.n = shape[-1]
        self._size = int(np.prod(shape))
        self._rows = -(-self._size // FILTER_N)  # rows of 4 channels
        self.params = FILTER_P.pack(gamma_a=params.gamma_a, gamma_phi=params.gamma_phi, dt=params.dt)
        self.state = FILTER_S.zeros() if self._one_row else np.zeros((self._rows, FILTER_S_SIZE))
        self.reset()

    @property
    def _one_row(self) -> bool:
        return len(self.shape) == 1 and self._size <= FILTER_N

    def adopt(self, params_view: np.ndarray, state_view: np.ndarray) -> None:
        """Copy the rows into these views (FILTER_P_SIZE,), (FILTER_S_SIZE,) and use them from now
        on (the engine's (N, size) arrays). Only for a filter of at most 4 channels (one row)."""
        if not self._one_row:
            raise ConfigError(f"CommandFilter.adopt: a filter of shape {self.shape} has {self._rows} rows; "
                              f"allowed: shape (n,) with n <= {FILTER_N} (one row)")
        adopt_rows(self, params_view, state_view, FILTER_P_SIZE, FILTER_S_SIZE)

    # -- channels <-> rows of 4 ------------------------------------------------------------------
    def _to_rows(self, a: np.ndarray) -> np.ndarray:
        """(shape) -> (m, 4), padded with 0."""
        out = np.zeros(self._rows * FILTER_N)
        out[:self._size] = a.reshape(-1)
        return out.reshape(self._rows, FILTER_N)

    def _field(self, name: str) -> np.ndarray:
        o = FILTER_S.offset(name)
        if self._one_row:
            return self.state[o:o + self._size].copy()
        return self.state[:, o:o + FILTER_N].reshape(-1)[:self._size].reshape(self.shape)

    amplitude = property(lambda self: self._field("amplitude"), doc="Filtered amplitude A_f (rad).")
    amplitude_rate = property(lambda self: self._field("amplitude_rate"), doc="A_f' (rad/s).")
    zero_direction = property(lambda self: self._field("zero_direction"), doc="Filtered zero-direction phi_f (rad, unwrapped).")
    zero_direction_rate = property(lambda self: self._field("zero_direction_rate"), doc="phi_f' (rad/s).")
    target_amplitude = property(lambda self: self._field("target_amplitude"), doc="The last amplitude command (rad).")
    target_zero_direction = property(lambda self: self._field("target_zero_direction"),
                                     doc="The unwrapped zero-direction command followed (rad).")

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
        amp = self._to_rows(self._vector(0.0 if amplitude is None else amplitude, "amplitude"))
        zero = self._to_rows(self._vector(0.0 if zero_direction is None else zero_direction, "zero_direction"))
        if self._one_row:
            filter_reset_kernel(self.params, self.state, amp[0], zero[0])
        else:
            for r in range(self._rows):
                filter_reset_kernel(self.params, self.state[r], amp[r], zero[r])

    def step(self, amplitude_cmd, zero_direction_cmd) -> tuple[np.ndarray, np.ndarray]:
        """One forward-Euler step of Eqs. 33-34; returns copies of (amplitude, zero_direction)."""
        a_cmd = self._vector(amplitude_cmd, "amplitude_cmd")
        p_cmd = self._vector(zero_direction_cmd, "zero_direction_cmd")
        return self.step_unchecked(a_cmd, p_cmd)

    def step_unchecked(self, a_cmd: np.ndarray, p_cmd: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """:meth:`step` without input validation, for a caller whose commands are known to be
        finite float arrays of the filter's shape (the controller, once per tick)."""
        if self.shape == (FILTER_N,):
            a_out, phi_out = np.empty(FILTER_N), np.empty(FILTER_N)
            filter_step_kernel(self.params, self.state, np.ascontiguousarray(a_cmd, dtype=float),
                               np.ascontiguousarray(p_cmd, dtype=float), a_out, phi_out)
            return a_out, phi_out
        a_rows, p_rows = self._to_rows(np.asarray(a_cmd, dtype=float)), self._to_rows(np.asarray(p_cmd, dtype=float))
        a_out, phi_out = np.empty_like(a_rows), np.empty_like(p_rows)
        if self._one_row:
            filter_step_kernel(self.params, self.state, a_rows[0], p_rows[0], a_out[0], phi_out[0])
        else:
            filter_step_rows_kernel(self.params, self.state, a_rows, p_rows, a_out, phi_out)
        return (a_out.reshape(-1)[:self._size].reshape(self.shape).copy(),
                phi_out.reshape(-1)[:self._size].reshape(self.shape).copy())


__all__ = [
    "CommandFilter", "TIE_TOLERANCE", "FILTER_N", "FILTER_P", "FILTER_S", "FILTER_P_SIZE", "FILTER_S_SIZE",
    "F_GAMMA_A", "F_GAMMA_PHI", "F_DT", "F_AMP", "F_AMP_RATE", "F_ZERO", "F_ZERO_RATE", "F_TARGET_AMP",
    "F_TARGET_ZERO", "filter_reset_kernel", "filter_step_kernel", "filter_step_rows_kernel", "short_way_kernel",
]
