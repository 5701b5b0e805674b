"""Guidance of Section 4.1: the ellipse set-points of Eqs. 46-49 and the reference filter of Eq. 45.

Conventions: earth frame NED, eta = [x, y, z, phi, theta, psi] (m, rad), see :mod:`ucat_twin.core.params`.

Eq. 45 is printed ``eta_d'' + 2 gamma eta_d' = gamma^2 (eta_d - eta_p)``, which is unstable
(positive feedback on eta_d: s^2 + 2 gamma s - gamma^2 has the root (sqrt 2 - 1) gamma > 0). This module uses the critically damped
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


Compiled kernels: the arithmetic of every tick is written once, as numba kernels over
packed float64 rows (:mod:`ucat_twin.core.jit`, :mod:`ucat_twin.core.layout`); the classes below
validate and pack their configuration into ``params``, keep their mutable values in ``state``,
and call the kernels. The lockstep engine stacks N objects' rows into (N, size) arrays and calls
the same kernels on row views (``adopt``).

Rows (offsets are module constants; sizes are fixed, whatever the configuration):

``REF`` (the guidance output, :class:`Reference`), R_SIZE = 24:
    eta_p (6) R_ETA_P = 0, eta_d (6) R_ETA_D = 6, eta_d_dot (6) R_ETA_D_DOT = 12,
    eta_d_ddot (6) R_ETA_D_DDOT = 18.
``RFILTER_P`` (:class:`ReferenceFilter` parameters), RF_P_SIZE = 3:
    gamma (1/s) RF_GAMMA = 0, dt (s) RF_DT = 1, n (channels, 1..RF_N_MAX = 6) RF_N = 2.
``RFILTER_S`` (its state), RF_S_SIZE = 12:
    position (6) RF_POS = 0, velocity (6) RF_VEL = 6 (channels >= n unused, kept 0).
``GUIDANCE_P`` (:class:`Guidance` parameters), GUIDANCE_P_SIZE = 15 + GUIDANCE_LOOKAHEAD_MAX + 5 = 532:
    the RFILTER_P block first (G_GAMMA = RF_GAMMA, G_DT = RF_DT, G_N = RF_N, n = 6), then
    l_x G_LX = 3, omega_x G_OMEGA_X = 4, l_y G_LY = 5, omega_y G_OMEGA_Y = 6, zeta G_ZETA = 7,
    z_p G_ZP = 8, lookahead_distance G_DELTA = 9, min_aim_distance G_MIN_AIM = 10, heading code
    G_HEADING = 11 (HEADING_LOS = 0, HEADING_PAPER = 1, HEADING_TANGENT = 2), look-ahead steps
    N = round(zeta / dt) G_AHEAD_N = 12 (0..GUIDANCE_LOOKAHEAD_MAX = 512), the row of A^N giving the position
    G_AHEAD_STATE = 13 (2), the weights of x_p[k], k < N, G_AHEAD_INPUT = 15 (GUIDANCE_LOOKAHEAD_MAX;
    zeros beyond N), then the weights' sums G_AHEAD_SUMS = 527 (5): W = sum w_k, and
    sum w_k cos(omega_x k dt), sum w_k sin(omega_x k dt), sum w_k cos(omega_y k dt),
    sum w_k sin(omega_y k dt) (the look-ahead's sum over the set-points in closed form).
``GUIDANCE_S`` (its state), GUIDANCE_S_SIZE = 30:
    the RFILTER_S block first (G_POS = RF_POS = 0, G_VEL = RF_VEL = 6: eta_d, eta_d'), then
    origin (6) G_ORIGIN = 12 (the pose given to reset: x_i = origin[0], y_i = origin[1]), the
    set-point eta_p (6) of the last step G_ETA_P = 18 (held over the filter's next steps), psi_p
    G_PSI_P = 24 (unwrapped), the ellipse's time origin t0 G_T0 = 25, the filter's time
    G_T_STATE = 26, and flags (1.0 / 0.0): G_HAVE_ORIGIN = 27 (reset done), G_HAVE_TIME = 28
    (t0 and t_state known), G_HAVE_ETA_P = 29 (a step done).

Kernels: :func:`reference_filter_acceleration_kernel`, :func:`reference_filter_step_kernel`,
:func:`reference_filter_reset_kernel` (one filter's rows; the guidance passes its own rows, whose
leading blocks are a filter's), :func:`guidance_reset_kernel`, :func:`guidance_step_kernel`
(returns GUIDANCE_OK = 0, GUIDANCE_NOT_RESET or GUIDANCE_TIME_BACKWARDS),
:func:`guidance_lookahead_xy_kernel`, :func:`guidance_setpoint_xy_kernel`.

Summation order: the look-ahead's sum over the N future set-points is taken in closed form (the
angle-sum identities, with the weights' sums fixed by the parameters; see :func:`_lookahead_xy`),
not term by term: psi_p can differ from a term-by-term sum (or the old NumPy code's
``numpy.dot``) by round-off.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from ucat_twin.core.errors import ConfigError
from ucat_twin.core.jit import njit
from ucat_twin.core.kinematics import wrap_angle_float
from ucat_twin.core.layout import Layout, adopt_rows
from ucat_twin.core.params import GuidanceParams

HEADINGS: tuple[str, ...] = ("los", "paper", "tangent")
"""Readings of Eq. 49 offered by :class:`Guidance` (see the module docstring)."""

HEADING_LOS, HEADING_PAPER, HEADING_TANGENT = 0, 1, 2
"""Codes of the readings of Eq. 49 in the GUIDANCE_P row (HEADINGS order)."""

# -- rows ------------------------------------------------------------------------------------
REF = Layout(("eta_p", 6), ("eta_d", 6), ("eta_d_dot", 6), ("eta_d_ddot", 6))
R_ETA_P = REF.offset("eta_p")
R_ETA_D = REF.offset("eta_d")
R_ETA_D_DOT = REF.offset("eta_d_dot")
R_ETA_D_DDOT = REF.offset("eta_d_ddot")
R_SIZE = REF.size

RF_N_MAX = 6
"""Most channels of one :class:`ReferenceFilter` (a pose)."""
RFILTER_P = Layout(("gamma", 1), ("dt", 1), ("n", 1))
RF_GAMMA = RFILTER_P.offset("gamma")
RF_DT = RFILTER_P.offset("dt")
RF_N = RFILTER_P.offset("n")
RF_P_SIZE = RFILTER_P.size
RFILTER_S = Layout(("position", RF_N_MAX), ("velocity", RF_N_MAX))
RF_POS = RFILTER_S.offset("position")
RF_VEL = RFILTER_S.offset("velocity")
RF_S_SIZE = RFILTER_S.size

GUIDANCE_LOOKAHEAD_MAX = 512
"""Most control steps in the look-ahead zeta of Eq. 49 (round(zeta / dt); 20 with Table 3's
zeta = 0.2 s at dt = 0.01 s; 512 allows zeta = 0.2 s down to a 0.4 ms control period)."""
GUIDANCE_P = Layout(
    ("gamma", 1), ("dt", 1), ("n", 1),  # the ReferenceFilter's row, first
    ("l_x", 1), ("omega_x", 1), ("l_y", 1), ("omega_y", 1), ("zeta", 1), ("z_p", 1),
    ("lookahead_distance", 1), ("min_aim_distance", 1), ("heading", 1), ("ahead_n", 1),
    ("ahead_state", 2), ("ahead_input", GUIDANCE_LOOKAHEAD_MAX), ("ahead_sums", 5),
)
G_GAMMA = GUIDANCE_P.offset("gamma")
G_DT = GUIDANCE_P.offset("dt")
G_N = GUIDANCE_P.offset("n")
G_LX = GUIDANCE_P.offset("l_x")
G_OMEGA_X = GUIDANCE_P.offset("omega_x")
G_LY = GUIDANCE_P.offset("l_y")
G_OMEGA_Y = GUIDANCE_P.offset("omega_y")
G_ZETA = GUIDANCE_P.offset("zeta")
G_ZP = GUIDANCE_P.offset("z_p")
G_DELTA = GUIDANCE_P.offset("lookahead_distance")
G_MIN_AIM = GUIDANCE_P.offset("min_aim_distance")
G_HEADING = GUIDANCE_P.offset("heading")
G_AHEAD_N = GUIDANCE_P.offset("ahead_n")
G_AHEAD_STATE = GUIDANCE_P.offset("ahead_state")
G_AHEAD_INPUT = GUIDANCE_P.offset("ahead_input")
G_AHEAD_SUMS = GUIDANCE_P.offset("ahead_sums")
GUIDANCE_P_SIZE = GUIDANCE_P.size

GUIDANCE_S = Layout(
    ("position", RF_N_MAX), ("velocity", RF_N_MAX),  # the ReferenceFilter's row, first
    ("origin", 6), ("eta_p", 6), ("psi_p", 1), ("t0", 1), ("t_state", 1),
    ("have_origin", 1), ("have_time", 1), ("have_eta_p", 1),
)
G_POS = GUIDANCE_S.offset("position")
G_VEL = GUIDANCE_S.offset("velocity")
G_ORIGIN = GUIDANCE_S.offset("origin")
G_ETA_P = GUIDANCE_S.offset("eta_p")
G_PSI_P = GUIDANCE_S.offset("psi_p")
G_T0 = GUIDANCE_S.offset("t0")
G_T_STATE = GUIDANCE_S.offset("t_state")
G_HAVE_ORIGIN = GUIDANCE_S.offset("have_origin")
G_HAVE_TIME = GUIDANCE_S.offset("have_time")
G_HAVE_ETA_P = GUIDANCE_S.offset("have_eta_p")
GUIDANCE_S_SIZE = GUIDANCE_S.size

# the guidance's rows begin with a ReferenceFilter's: the filter kernels run on them directly
assert (G_GAMMA, G_DT, G_N) == (RF_GAMMA, RF_DT, RF_N) and (G_POS, G_VEL) == (RF_POS, RF_VEL)

GUIDANCE_OK = 0
GUIDANCE_NOT_RESET = 1
"""guidance_step_kernel's status: step called before reset."""
GUIDANCE_TIME_BACKWARDS = 2
"""guidance_step_kernel's status: t before the last step's time (the state is left unchanged)."""


@dataclass
class Reference:
    """The guidance output at one control tick, all (6,) arrays in the earth frame NED.

    eta_p:      pre-filtered set-point [x_p, y_p, z_p, 0, 0, psi_p] of Eqs. 46-49 (m, rad).
    eta_d:      filtered desired pose (m, rad); psi continuous (unwrapped).
    eta_d_dot:  its time derivative (m/s, rad/s).
    eta_d_ddot: its second derivative from Eq. 45 (m/s^2, rad/s^2).

    A user's controller receives one each control tick (``compute(t, meas, ref)``).

    Example::

        >>> import numpy as np, ucat_twin
        >>> r = ucat_twin.Reference(np.zeros(6), np.ones(6), np.zeros(6), np.zeros(6))
        >>> float(r.eta_d[2])
        1.0
    """

    eta_p: np.ndarray
    eta_d: np.ndarray
    eta_d_dot: np.ndarray
    eta_d_ddot: np.ndarray

    @classmethod
    def from_row(cls, row) -> "Reference":
        """The Reference of a packed REF row (R_SIZE,) (copies)."""
        row = np.asarray(row, dtype=float)
        if row.shape != (R_SIZE,):
            raise ConfigError(f"a REF row must have shape ({R_SIZE},), got {row.shape}")
        return cls(eta_p=row[R_ETA_P:R_ETA_P + 6].copy(), eta_d=row[R_ETA_D:R_ETA_D + 6].copy(),
                   eta_d_dot=row[R_ETA_D_DOT:R_ETA_D_DOT + 6].copy(),
                   eta_d_ddot=row[R_ETA_D_DDOT:R_ETA_D_DDOT + 6].copy())

    def row(self) -> np.ndarray:
        """The packed REF row (R_SIZE,) of this Reference."""
        return REF.pack(eta_p=self.eta_p, eta_d=self.eta_d, eta_d_dot=self.eta_d_dot, eta_d_ddot=self.eta_d_ddot)


# -- kernels ---------------------------------------------------------------------------------


@njit
def reference_filter_acceleration_kernel(p, s, eta_p, acc_out):
    """Eq. 45 (corrected): acc_out[i] = -2 gamma eta_d'[i] - gamma^2 (eta_d[i] - eta_p[i]), i < n.
    p: RFILTER_P row (or a row beginning with one), s: RFILTER_S row (idem)."""
    g = p[RF_GAMMA]
    c = -2.0 * g
    gg = g * g
    for i in range(int(p[RF_N])):
        acc_out[i] = c * s[RF_VEL + i] - gg * (s[RF_POS + i] - eta_p[i])


@njit
def reference_filter_step_kernel(p, s, eta_p):
    """One explicit double Euler step of dt of Eq. 45 with the set-point eta_p (n,) held:
    eta_d += dt eta_d', eta_d' += dt eta_d'' (eta_d'' from the state before the step).
    eta_p may be a view of the state's own position (a set-point on the filter: no force)."""
    g = p[RF_GAMMA]
    dt = p[RF_DT]
    c = -2.0 * g
    gg = g * g
    for i in range(int(p[RF_N])):
        x = s[RF_POS + i]
        v = s[RF_VEL + i]
        acc = c * v - gg * (x - eta_p[i])  # Eq. 45
        s[RF_POS + i] = x + dt * v
        s[RF_VEL + i] = v + dt * acc


@njit
def reference_filter_reset_kernel(p, s, position, velocity):
    """The filter at ``position`` (n,) with ``velocity`` (n,); unused channels 0."""
    n = int(p[RF_N])
    for i in range(RF_N_MAX):
        s[RF_POS + i] = position[i] if i < n else 0.0
        s[RF_VEL + i] = velocity[i] if i < n else 0.0


@njit
def guidance_reset_kernel(p, s, eta0, t0):
    """Guidance.reset: origin = eta0 (x_i, y_i of Eqs. 46-47), eta_d = eta0 at rest,
    psi_p = eta0's heading, no set-point yet; t0 = the ellipse's time origin, or NaN for "the time
    of the first step"."""
    for i in range(6):
        s[G_ORIGIN + i] = eta0[i]
        s[G_POS + i] = eta0[i]
        s[G_VEL + i] = 0.0
        s[G_ETA_P + i] = 0.0
    s[G_PSI_P] = eta0[5]
    s[G_HAVE_ORIGIN] = 1.0
    s[G_HAVE_ETA_P] = 0.0
    if math.isnan(t0):
        s[G_T0] = 0.0
        s[G_T_STATE] = 0.0
        s[G_HAVE_TIME] = 0.0
    else:
        s[G_T0] = t0
        s[G_T_STATE] = t0
        s[G_HAVE_TIME] = 1.0


@njit
def _setpoint_xy(p, s, tau):
    """Eqs. 46-47 at tau (s since the ellipse's start): x_p, y_p (m)."""
    x_p = s[G_ORIGIN] + p[G_LX] * (1.0 - math.cos(p[G_OMEGA_X] * tau))  # Eq. 46
    y_p = s[G_ORIGIN + 1] + p[G_LY] * math.sin(p[G_OMEGA_Y] * tau)  # Eq. 47
    return x_p, y_p


@njit
def _lookahead_xy(p, s, tau):
    """x_d(t + zeta), y_d(t + zeta): the filter's x and y channels run ahead N = round(zeta / dt)
    steps exactly, x_d(t + N dt) = a . [x_d, x_d'](t) + sum_k w_k x_p(t + k dt).

    The sum over the N set-points of Eqs. 46-47 is taken in closed form: with c = cos(omega_x tau),
    s = sin(omega_x tau), cos(omega_x (tau + k dt)) = c cos(omega_x k dt) - s sin(omega_x k dt),
    so sum_k w_k x_p(tau + k dt) = W x_i + l_x (W - (c C_x - s S_x)) and likewise
    sum_k w_k y_p = W y_i + l_y (sin(omega_y tau) C_y + cos(omega_y tau) S_y), with the weights'
    sums W, C_x, S_x, C_y, S_y fixed by the parameters (G_AHEAD_SUMS): four trigonometric calls
    instead of 2 N. The same numbers as the N-term sum up to round-off (tested)."""
    a0 = p[G_AHEAD_STATE]
    a1 = p[G_AHEAD_STATE + 1]
    x_ahead = a0 * s[G_POS] + a1 * s[G_VEL]
    y_ahead = a0 * s[G_POS + 1] + a1 * s[G_VEL + 1]
    if p[G_AHEAD_N] > 0.0:
        w = p[G_AHEAD_SUMS]
        ax = p[G_OMEGA_X] * tau
        ay = p[G_OMEGA_Y] * tau
        cx = math.cos(ax) * p[G_AHEAD_SUMS + 1] - math.sin(ax) * p[G_AHEAD_SUMS + 2]
        sy = math.sin(ay) * p[G_AHEAD_SUMS + 3] + math.cos(ay) * p[G_AHEAD_SUMS + 4]
        x_ahead += w * s[G_ORIGIN] + p[G_LX] * (w - cx)
        y_ahead += w * s[G_ORIGIN + 1] + p[G_LY] * sy
    return x_ahead, y_ahead


@njit
def guidance_lookahead_xy_kernel(p, s, tau, out):
    """out[0], out[1] = x_d(t + zeta), y_d(t + zeta) at tau = t - t0 (Guidance.lookahead_xy)."""
    x, y = _lookahead_xy(p, s, tau)
    out[0] = x
    out[1] = y


@njit
def guidance_setpoint_xy_kernel(p, s, tau, x_out, y_out):
    """Eqs. 46-47 at each tau[k] (s since the ellipse's start) (Guidance.setpoint_xy)."""
    for k in range(tau.shape[0]):
        x, y = _setpoint_xy(p, s, tau[k])
        x_out[k] = x
        y_out[k] = y


@njit
def _heading(p, s, tau, eta, x_p, y_p):
    """psi_p of Eq. 49 in the reading p[G_HEADING], unwrapped near the previous psi_p."""
    x_a, y_a = _lookahead_xy(p, s, tau)
    mode = int(p[G_HEADING])
    if mode == HEADING_LOS:
        x_from = eta[0]
        y_from = eta[1]
        delta = p[G_DELTA]
        if delta > 0.0:
            # LOS look-ahead distance: move the aim point Delta further along the path's
            # tangent at t + zeta (derivative of Eqs. 46-47), so the robot never circles it.
            ta = tau + p[G_ZETA]
            tx = p[G_LX] * p[G_OMEGA_X] * math.sin(p[G_OMEGA_X] * ta)
            ty = p[G_LY] * p[G_OMEGA_Y] * math.cos(p[G_OMEGA_Y] * ta)
            norm = math.hypot(tx, ty)
            if norm > 0.0:
                x_a += delta * tx / norm
                y_a += delta * ty / norm
    elif mode == HEADING_PAPER:
        x_from = x_p
        y_from = y_p
    else:  # tangent
        x_from = s[G_POS]
        y_from = s[G_POS + 1]
    dx = x_a - x_from
    dy = y_a - y_from
    psi_prev = s[G_PSI_P]
    if math.hypot(dx, dy) <= p[G_MIN_AIM]:
        return psi_prev
    raw = math.atan2(dy, dx)  # Eq. 49 (reading chosen by the heading code)
    return psi_prev + wrap_angle_float(raw - psi_prev)


@njit
def guidance_step_kernel(p, s, t, eta, ref_out):
    """Guidance.step at time t (s) with the measured pose eta (6,) NED; writes the REF row
    ref_out (R_SIZE,). Advances the Eq. 45 filter to t (one double Euler step per control period
    since the last call, the last set-point held), then Eqs. 46-49 at t, and eta_d'' of Eq. 45.
    Returns GUIDANCE_OK, or GUIDANCE_NOT_RESET / GUIDANCE_TIME_BACKWARDS (state unchanged)."""
    if s[G_HAVE_ORIGIN] == 0.0:
        return GUIDANCE_NOT_RESET
    dt = p[G_DT]
    if s[G_HAVE_TIME] == 0.0:  # the time origin is the first step's
        s[G_T_STATE] = t
        s[G_T0] = t
        s[G_HAVE_TIME] = 1.0
    steps = (t - s[G_T_STATE]) / dt
    n = int(round(steps))
    if n < 0 or steps < -1e-6:
        return GUIDANCE_TIME_BACKWARDS
    if s[G_HAVE_ETA_P] != 0.0:
        held = s[G_ETA_P:G_ETA_P + 6]
    else:
        held = s[G_POS:G_POS + 6]  # no set-point yet: none acts on the filter
    for _ in range(n):
        # the set-point of the previous tick is held over the step (explicit Euler)
        reference_filter_step_kernel(p, s, held)
    s[G_T_STATE] += n * dt
    tau = t - s[G_T0]
    x_p, y_p = _setpoint_xy(p, s, tau)  # Eqs. 46-47
    psi_p = _heading(p, s, tau, eta, x_p, y_p)  # Eq. 49
    s[G_PSI_P] = psi_p
    s[G_ETA_P] = x_p
    s[G_ETA_P + 1] = y_p
    s[G_ETA_P + 2] = p[G_ZP]  # Eq. 48
    s[G_ETA_P + 3] = 0.0
    s[G_ETA_P + 4] = 0.0
    s[G_ETA_P + 5] = psi_p
    s[G_HAVE_ETA_P] = 1.0
    for i in range(6):
        ref_out[R_ETA_P + i] = s[G_ETA_P + i]
        ref_out[R_ETA_D + i] = s[G_POS + i]
        ref_out[R_ETA_D_DOT + i] = s[G_VEL + i]
    reference_filter_acceleration_kernel(p, s, s[G_ETA_P:G_ETA_P + 6], ref_out[R_ETA_D_DDOT:R_ETA_D_DDOT + 6])  # Eq. 45
    return GUIDANCE_OK


# -- classes ---------------------------------------------------------------------------------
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
    Euler step of ``dt`` per :meth:`step`, on ``n`` independent channels (1..RF_N_MAX).

    State: ``position`` (n,) and ``velocity`` (n,) (copies of the state row's slots).
    ``acceleration(eta_p)`` is Eq. 45's eta_d'' = -2 gamma eta_d' - gamma^2 (eta_d - eta_p) at the
    current state. Rows: ``params`` (RFILTER_P), ``state`` (RFILTER_S); :meth:`adopt`.
    """

    def __init__(self, gamma: float = GuidanceParams().gamma, dt: float = 0.01, n: int = 6):
        gamma = _check_positive("gamma", gamma)
        dt = _check_positive("dt", dt)
        if not isinstance(n, (int, np.integer)) or isinstance(n, bool) or not 1 <= n <= RF_N_MAX:
            raise ConfigError(f"n must be an integer in [1, {RF_N_MAX}], got {n!r}")
        self.params = RFILTER_P.pack(gamma=gamma, dt=dt, n=int(n))
        self.state = RFILTER_S.zeros()

    @classmethod
    def over(cls, params: np.ndarray, state: np.ndarray) -> "ReferenceFilter":
        """A filter working on these rows in place (e.g. the leading blocks of a Guidance's)."""
        f = cls.__new__(cls)
        f.params = params
        f.state = state
        return f

    @property
    def gamma(self) -> float:
        """1/s, Eq. 45's gain."""
        return float(self.params[RF_GAMMA])

    @property
    def dt(self) -> float:
        """s, the Euler step."""
        return float(self.params[RF_DT])

    @property
    def n(self) -> int:
        """Channels."""
        return int(self.params[RF_N])

    @property
    def position(self) -> np.ndarray:
        """eta_d (n,) (a copy)."""
        return self.state[RF_POS:RF_POS + self.n].copy()

    @property
    def velocity(self) -> np.ndarray:
        """eta_d' (n,) (a copy)."""
        return self.state[RF_VEL:RF_VEL + self.n].copy()

    def adopt(self, params_view: np.ndarray, state_view: np.ndarray) -> None:
        """Copy the rows into these views (RF_P_SIZE,), (RF_S_SIZE,) and use them from now on."""
        adopt_rows(self, params_view, state_view, RF_P_SIZE, RF_S_SIZE)

    def _channels(self, x, name: str) -> np.ndarray:
        a = np.asarray(x, dtype=float).reshape(-1)
        if a.shape != (self.n,):
            raise ConfigError(f"{name} must have {self.n} elements, got shape {a.shape}")
        return a

    def reset(self, position, velocity=None) -> None:
        """Put the filter at ``position`` (n,) with ``velocity`` (n,) (default at rest)."""
        pos = self._channels(position, "position")
        vel = np.zeros(self.n) if velocity is None else self._channels(velocity, "velocity")
        reference_filter_reset_kernel(self.params, self.state, pos, vel)

    def acceleration(self, eta_p) -> np.ndarray:
        """Eq. 45 (corrected): -2 gamma eta_d' - gamma^2 (eta_d - eta_p), (n,)."""
        acc = np.empty(self.n)
        reference_filter_acceleration_kernel(self.params, self.state, self._channels(eta_p, "eta_p"), acc)
        return acc

    def step(self, eta_p) -> None:
        """Advance one explicit double Euler step of dt with the set-point ``eta_p`` held."""
        reference_filter_step_kernel(self.params, self.state, self._channels(eta_p, "eta_p"))


def _lookahead_weights(gamma: float, dt: float, n: int) -> tuple[np.ndarray, np.ndarray]:
    """x_d(t + N dt) = a . [x_d, x_d'](t) + w . [x_p(t), ..., x_p(t + (N-1) dt)]: the double
    Euler step is linear, s[k+1] = A s[k] + b x_p[k], so the prediction is exact. Returns a (2,)
    (the row of A^N giving the position) and w (N,) (w_k = (A^(N-1-k) b)[0])."""
    a = np.array([[1.0, dt], [-gamma * gamma * dt, 1.0 - 2.0 * gamma * dt]])
    b = np.array([0.0, gamma * gamma * dt])
    powers = [np.eye(2)]
    for _ in range(n):
        powers.append(a @ powers[-1])
    return powers[n][0].copy(), np.array([(powers[n - 1 - k] @ b)[0] for k in range(n)])


def _lookahead_sums(w: np.ndarray, omega_x: float, omega_y: float, dt: float) -> np.ndarray:
    """(5,) the look-ahead weights' sums of :func:`_lookahead_xy`'s closed form: W = sum w_k,
    C_x, S_x = sum w_k cos, sin(omega_x k dt), C_y, S_y = sum w_k cos, sin(omega_y k dt) (each
    sum exactly rounded, math.fsum)."""
    k = np.arange(len(w), dtype=float)
    return np.array([math.fsum(w), math.fsum(w * np.cos(omega_x * k * dt)), math.fsum(w * np.sin(omega_x * k * dt)),
                     math.fsum(w * np.cos(omega_y * k * dt)), math.fsum(w * np.sin(omega_y * k * dt))])


class Guidance:
    """Reference generator of Section 4.1: Eqs. 46-49 set-points through the Eq. 45 filter.

    Call :meth:`reset` with the robot's initial pose, then :meth:`step` once per control period
    with the simulated time and the measured pose. ``x_i, y_i`` (Eqs. 46-47) are the initial
    position; the ellipse's time origin is ``t0`` (default: the time of the first step).

    ``config``: the GuidanceParams given; ``params`` (GUIDANCE_P) and ``state`` (GUIDANCE_S): the
    kernels' rows; :meth:`adopt` moves them into views of the engine's arrays.
    """

    def __init__(self, params: GuidanceParams = GuidanceParams(), dt: float = 0.01, heading: str = "los",
                 *, min_aim_distance: float = 1e-9):
        if not isinstance(params, GuidanceParams):
            raise ConfigError(f"params must be a GuidanceParams, got {type(params).__name__}")
        for name in ("l_x", "omega_x", "l_y", "omega_y", "z_p", "lookahead_distance"):
            v = getattr(params, name)
            if not (isinstance(v, (int, float)) and math.isfinite(v)):
                raise ConfigError(f"GuidanceParams.{name} must be a finite number, got {v!r}")
        _check_positive("GuidanceParams.gamma", params.gamma)
        _check_positive("GuidanceParams.zeta", params.zeta, allow_zero=True)
        if heading not in HEADINGS:
            raise ConfigError(f"heading must be one of {', '.join(HEADINGS)}; got {heading!r}")
        dt = _check_positive("dt", dt)
        min_aim = _check_positive("min_aim_distance", min_aim_distance, allow_zero=True)
        n_ahead = int(round(params.zeta / dt))
        if n_ahead > GUIDANCE_LOOKAHEAD_MAX:
            raise ConfigError(
                f"GuidanceParams.zeta = {params.zeta!r} s is {n_ahead} control steps of dt = {dt!r} s; "
                f"allowed: at most {GUIDANCE_LOOKAHEAD_MAX} steps (zeta <= {GUIDANCE_LOOKAHEAD_MAX} dt)"
            )
        ahead_state, ahead_input = _lookahead_weights(params.gamma, dt, n_ahead)
        ahead_sums = _lookahead_sums(ahead_input, params.omega_x, params.omega_y, dt)
        self.config = params
        self.params = GUIDANCE_P.pack(
            gamma=params.gamma, dt=dt, n=6, l_x=params.l_x, omega_x=params.omega_x, l_y=params.l_y,
            omega_y=params.omega_y, zeta=params.zeta, z_p=params.z_p,
            lookahead_distance=params.lookahead_distance, min_aim_distance=min_aim,
            heading=HEADINGS.index(heading), ahead_n=n_ahead, ahead_state=ahead_state,
            ahead_input=ahead_input, ahead_sums=ahead_sums,
        )
        self.state = GUIDANCE_S.zeros()

    # -- configuration, read from the rows -------------------------------------------------------
    @property
    def dt(self) -> float:
        """s, the control period (one filter step)."""
        return float(self.params[G_DT])

    @property
    def heading(self) -> str:
        """The reading of Eq. 49 (HEADINGS)."""
        return HEADINGS[int(self.params[G_HEADING])]

    @property
    def min_aim_distance(self) -> float:
        """m, psi_p is held when the aiming vector is shorter."""
        return float(self.params[G_MIN_AIM])

    @property
    def lookahead_steps(self) -> int:
        """round(zeta / dt), the control steps of the look-ahead."""
        return int(self.params[G_AHEAD_N])

    @property
    def filter(self) -> ReferenceFilter:
        """The Eq. 45 filter, working on the leading blocks of this guidance's rows."""
        return ReferenceFilter.over(self.params[:RF_P_SIZE], self.state[:RF_S_SIZE])

    @property
    def origin(self) -> np.ndarray | None:
        """The pose given to :meth:`reset` (6,) (a copy), None before it."""
        return self.state[G_ORIGIN:G_ORIGIN + 6].copy() if self.state[G_HAVE_ORIGIN] != 0.0 else None

    @property
    def x_i(self) -> float:
        """m, Eq. 46's offset: the initial north position."""
        return float(self.state[G_ORIGIN])

    @property
    def y_i(self) -> float:
        """m, Eq. 47's offset: the initial east position."""
        return float(self.state[G_ORIGIN + 1])

    def adopt(self, params_view: np.ndarray, state_view: np.ndarray) -> None:
        """Copy the rows into these views (GUIDANCE_P_SIZE,), (GUIDANCE_S_SIZE,) and use them from
        now on (the engine's (N, size) arrays)."""
        adopt_rows(self, params_view, state_view, GUIDANCE_P_SIZE, GUIDANCE_S_SIZE)

    # -- Eqs. 46-47 and the look-ahead -------------------------------------------------------------
    def setpoint_xy(self, tau) -> tuple[np.ndarray, np.ndarray]:
        """Eqs. 46-47 at time(s) ``tau`` since the ellipse's start: x_p, y_p (m), of tau's shape."""
        tau = np.asarray(tau, dtype=float)
        flat = np.ascontiguousarray(tau.reshape(-1))
        x, y = np.empty(flat.size), np.empty(flat.size)
        guidance_setpoint_xy_kernel(self.params, self.state, flat, x, y)
        return x.reshape(tau.shape), y.reshape(tau.shape)

    def lookahead_xy(self, tau: float) -> tuple[float, float]:
        """x_d(t + zeta), y_d(t + zeta): the filter's x and y channels run ahead exactly."""
        out = np.empty(2)
        guidance_lookahead_xy_kernel(self.params, self.state, float(tau), out)
        return float(out[0]), float(out[1])

    # -- public API -----------------------------------------------------------------------
    def reset(self, eta0, t0: float | None = None) -> None:
        """Start a new ellipse at the robot's pose ``eta0`` (6,) NED: x_i, y_i = eta0[:2];
        eta_d starts at eta0 at rest; psi_p starts at eta0's heading. ``t0``: the ellipse's time
        origin (default: the time given to the first :meth:`step`)."""
        eta0 = np.array(eta0, dtype=float).reshape(-1)
        if eta0.shape != (6,) or not np.all(np.isfinite(eta0)):
            raise ConfigError(f"eta0 must be 6 finite numbers [x, y, z, phi, theta, psi], got {eta0!r}")
        if t0 is not None:
            t0 = float(t0)
            if not math.isfinite(t0):
                raise ConfigError(f"t0 must be a finite time in s or None, got {t0!r}")
        guidance_reset_kernel(self.params, self.state, eta0, math.nan if t0 is None else t0)

    def step(self, t: float, eta) -> Reference:
        """The reference at simulated time ``t`` (s) given the measured pose ``eta`` (6,) NED.

        Advances the Eq. 45 filter to t (one Euler step per control period since the previous
        call), then computes the set-points of Eqs. 46-49 at t and eta_d'' from Eq. 45."""
        if self.state[G_HAVE_ORIGIN] == 0.0:
            raise ConfigError("Guidance.step called before reset(eta0)")
        t = float(t)
        if not math.isfinite(t):
            raise ConfigError(f"t must be a finite time in s, got {t!r}")
        eta = np.asarray(eta, dtype=float).reshape(-1)
        if eta.shape != (6,):
            raise ConfigError(f"eta must have 6 elements [x, y, z, phi, theta, psi], got shape {eta.shape}")
        row = np.empty(R_SIZE)
        status = guidance_step_kernel(self.params, self.state, t, np.ascontiguousarray(eta), row)
        if status == GUIDANCE_TIME_BACKWARDS:
            raise ConfigError(
                f"Guidance.step: t = {t!r} s is before the last step's time {float(self.state[G_T_STATE])!r} s"
            )
        return Reference.from_row(row)


__all__ = [
    "Reference", "ReferenceFilter", "Guidance", "HEADINGS", "HEADING_LOS", "HEADING_PAPER", "HEADING_TANGENT",
    "REF", "R_ETA_P", "R_ETA_D", "R_ETA_D_DOT", "R_ETA_D_DDOT", "R_SIZE",
    "RFILTER_P", "RFILTER_S", "RF_GAMMA", "RF_DT", "RF_N", "RF_P_SIZE", "RF_POS", "RF_VEL", "RF_S_SIZE", "RF_N_MAX",
    "GUIDANCE_P", "GUIDANCE_S", "GUIDANCE_P_SIZE", "GUIDANCE_S_SIZE", "GUIDANCE_LOOKAHEAD_MAX",
    "GUIDANCE_OK", "GUIDANCE_NOT_RESET", "GUIDANCE_TIME_BACKWARDS",
    "reference_filter_acceleration_kernel", "reference_filter_step_kernel", "reference_filter_reset_kernel",
    "guidance_reset_kernel", "guidance_step_kernel", "guidance_lookahead_xy_kernel", "guidance_setpoint_xy_kernel",
]
