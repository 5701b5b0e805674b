"""Guidance of Sec. 4.1: Eq. 45 filter (corrected sign), Eqs. 46-48 set-points, Eq. 49 headings."""

from __future__ import annotations

import math

import numpy as np
import pytest

from ucat_twin.core.errors import ConfigError
from ucat_twin.control.guidance import Guidance, Reference, ReferenceFilter
from ucat_twin.core.kinematics import wrap_angle
from ucat_twin.core.params import GuidanceParams

DT = 0.01


def run_lap(heading: str, eta0=np.zeros(6), n: int = 10472, offset=None, params=None):
    """Guidance over n ticks with a robot that sits exactly on eta_d (plus ``offset`` (6,))."""
    g = Guidance(heading=heading) if params is None else Guidance(params, heading=heading)
    g.reset(eta0)
    eta = np.array(eta0, dtype=float)
    refs = []
    for k in range(n):
        r = g.step(k * DT, eta)
        refs.append(r)
        eta = r.eta_d.copy() if offset is None else r.eta_d + offset
    return g, refs


# -- Eq. 45 ---------------------------------------------------------------------------------
def test_filter_first_steps_by_hand():
    # gamma = 5, dt = 0.01, unit step from rest at 0:
    # k=0: acc = 25 * (1 - 0) = 25 -> pos 0, vel 0.25
    # k=1: acc = -2*5*0.25 - 25*(0 - 1) = 22.5 -> pos 0.0025, vel 0.475
    # k=2: pos = 0.0025 + 0.01*0.475 = 0.00725
    f = ReferenceFilter(gamma=5.0, dt=0.01, n=1)
    f.reset([0.0])
    assert f.acceleration([1.0])[0] == pytest.approx(25.0)
    f.step([1.0])
    assert (f.position[0], f.velocity[0]) == pytest.approx((0.0, 0.25))
    assert f.acceleration([1.0])[0] == pytest.approx(22.5)
    f.step([1.0])
    assert (f.position[0], f.velocity[0]) == pytest.approx((0.0025, 0.475))
    f.step([1.0])
    assert f.position[0] == pytest.approx(0.00725)


def test_filter_step_response_matches_critically_damped_analytic():
    # continuous solution of eta'' + 2 g eta' + g^2 (eta - 1) = 0 from rest: 1 - (1 + g t) e^(-g t)
    g = 5.0
    f = ReferenceFilter(gamma=g, dt=DT, n=1)
    f.reset([0.0])
    positions = []
    for _ in range(400):
        positions.append(f.position[0])
        f.step([1.0])
    t = np.arange(400) * DT
    analytic = 1.0 - (1.0 + g * t) * np.exp(-g * t)
    # explicit Euler error is O(g dt) = 5% of the transition's slope, measured 0.0079
    assert np.max(np.abs(np.array(positions) - analytic)) < 0.01
    assert np.all(np.diff(positions) >= 0.0)  # critically damped: no overshoot
    assert positions[-1] == pytest.approx(1.0, abs=1e-4)  # the printed sign of Eq. 45 diverges


def test_filter_lags_a_ramp_by_two_over_gamma():
    f = ReferenceFilter(gamma=5.0, dt=DT, n=1)
    f.reset([0.0])
    for k in range(2000):
        f.step([0.1 * k * DT])
    t_end = 2000 * DT
    assert (0.1 * t_end - f.position[0]) / 0.1 == pytest.approx(2.0 / 5.0, abs=0.02)


# -- Eqs. 46-48 -----------------------------------------------------------------------------
def test_setpoints_of_eqs_46_to_48_and_initial_offsets():
    eta0 = np.array([0.5, -0.3, 0.8, 0.0, 0.0, 0.2])
    g = Guidance(heading="tangent")
    g.reset(eta0)
    assert (g.x_i, g.y_i) == (0.5, -0.3)
    r0 = g.step(0.0, eta0)
    np.testing.assert_allclose(r0.eta_d, eta0)  # eta_d starts at the robot's pose, at rest
    np.testing.assert_allclose(r0.eta_d_dot, 0.0)
    np.testing.assert_allclose(r0.eta_p[:5], [0.5, -0.3, 0.3, 0.0, 0.0], atol=1e-12)
    ref = None
    for k in range(1, 1001):
        ref = g.step(k * DT, eta0)
    # t = 10 s: cos(0.6) = 0.8253356149, sin(0.6) = 0.5646424734
    # x_p = 0.5 + 1.2 * (1 - 0.8253356149) = 0.7095972621; y_p = -0.3 + 0.75 * 0.5646424734 = 0.1234818551
    np.testing.assert_allclose(ref.eta_p[:3], [0.7095972621, 0.1234818551, 0.3], atol=1e-9)


def test_time_origin_is_the_first_step():
    g = Guidance(heading="tangent")
    g.reset(np.zeros(6))
    r = None
    for k in range(101):
        r = g.step(5.0 + k * DT, np.zeros(6))
    # 1 s after the start: x_p = 1.2 (1 - cos 0.06) = 0.0021593520, y_p = 0.75 sin 0.06 = 0.0449730040
    np.testing.assert_allclose(r.eta_p[:2], [0.0021593520, 0.0449730040], atol=1e-9)


def test_depth_tracks_z_p_and_second_derivative_is_eq_45():
    g, refs = run_lap("los", n=500)
    r = refs[-1]
    assert r.eta_d[2] == pytest.approx(0.3, abs=1e-3)
    acc = -2 * 5.0 * r.eta_d_dot - 25.0 * (r.eta_d - r.eta_p)
    np.testing.assert_allclose(r.eta_d_ddot, acc, atol=1e-12)


def test_lookahead_is_the_filter_run_ahead_exactly():
    g = Guidance(heading="los")
    g.reset(np.zeros(6))
    ahead = {}
    actual = {}
    for k in range(400):
        r = g.step(k * DT, np.zeros(6))
        actual[k] = r.eta_d[:2].copy()
        ahead[k + 20] = np.array(g.lookahead_xy(k * DT))  # zeta = 0.2 s = 20 ticks
    for k in range(20, 400):
        np.testing.assert_allclose(ahead[k], actual[k], atol=1e-12)


# -- Eq. 49 ---------------------------------------------------------------------------------
def test_los_heading_is_continuous_through_pi_over_a_lap():
    # the path tangent turns from +pi/2 (east) through 0, -pi/2, -pi (crossing +-pi at
    # omega t = 3 pi / 2) to -3 pi / 2 after one lap; psi_p must follow without a 2 pi jump
    g, refs = run_lap("los")
    psi_p = np.array([r.eta_p[5] for r in refs])
    psi_d = np.array([r.eta_d[5] for r in refs])
    assert np.max(np.abs(np.diff(psi_p[1:]))) < 0.01
    assert np.max(np.abs(np.diff(psi_d))) < 0.05  # the start (heading 0 -> pi/2) is the fastest
    assert np.max(np.abs(np.diff(psi_d[200:]))) < 0.01
    assert psi_p.min() < -math.pi - 0.5  # it went past -pi, unwrapped
    assert psi_p[-1] == pytest.approx(math.pi / 2 - 2 * math.pi, abs=0.05)
    t = np.arange(len(refs)) * DT
    tangent = np.arctan2(0.75 * 0.06 * np.cos(0.06 * t), 1.2 * 0.06 * np.sin(0.06 * t))
    # on the reference, LOS aims along the path (measured max 0.029 rad after 5 s)
    assert np.max(np.abs(wrap_angle(psi_p - tangent)[500:])) < 0.05


def test_los_heading_unwraps_from_the_initial_heading():
    eta0 = np.array([0.0, 0.0, 0.3, 0.0, 0.0, 4 * math.pi])  # a heading counted two turns up
    g, refs = run_lap("los", eta0=eta0, n=301)
    tangent = math.atan2(0.75 * 0.06 * math.cos(0.18), 1.2 * 0.06 * math.sin(0.18))  # t = 3 s: 1.287 rad
    assert refs[-1].eta_p[5] == pytest.approx(4 * math.pi + tangent, abs=0.05)


def test_los_corrects_a_cross_track_error():
    # robot 0.1 m west (y - 0.1) of the reference while the path heads north (omega t = pi / 2):
    # LOS turns it east (psi_p > 0); the tangent reading does not
    n = int(round((math.pi / 2 / 0.06) / DT))
    offset = np.array([0.0, -0.1, 0.0, 0.0, 0.0, 0.0])
    _, refs = run_lap("los", n=n, offset=offset)
    _, refs_t = run_lap("tangent", n=n, offset=offset)
    psi_los, psi_tan = refs[-1].eta_p[5], refs_t[-1].eta_p[5]
    assert abs(wrap_angle(psi_tan)) < 0.05
    # with the look-ahead distance Delta = 0.56 m: atan2(0.1, Delta + ~0.01) = 0.175 rad
    delta = GuidanceParams().lookahead_distance
    assert delta == 0.56
    assert wrap_angle(psi_los) == pytest.approx(math.atan2(0.1, delta + 0.009), abs=0.02)
    # without it (the aim point is the look-ahead point alone): ~ atan2(0.1, 0.009)
    _, refs_0 = run_lap("los", n=n, offset=offset, params=GuidanceParams(lookahead_distance=0.0))
    assert wrap_angle(refs_0[-1].eta_p[5]) > 1.0


def test_printed_eq_49_points_backwards():
    # Finding: x_d lags x_p by 2 / gamma = 0.4 s > zeta = 0.2 s, so x_d(t + zeta) - x_p(t)
    # points back along the path: the printed Eq. 49 gives the tangent + pi.
    g, refs = run_lap("paper", n=3001)
    t = 30.0
    tangent = math.atan2(0.75 * 0.06 * math.cos(0.06 * t), 1.2 * 0.06 * math.sin(0.06 * t))
    assert abs(wrap_angle(refs[-1].eta_p[5] - tangent)) > math.pi - 0.1


# -- input checks ---------------------------------------------------------------------------
def test_bad_inputs_raise_config_errors():
    with pytest.raises(ConfigError, match="heading must be one of los, paper, tangent; got 'north'"):
        Guidance(heading="north")
    with pytest.raises(ConfigError, match="dt must be a finite number > 0, got 0"):
        Guidance(dt=0)
    with pytest.raises(ConfigError, match="GuidanceParams.gamma must be a finite number > 0, got -1"):
        Guidance(GuidanceParams(gamma=-1.0))
    g = Guidance()
    with pytest.raises(ConfigError, match=r"called before reset\(eta0\)"):
        g.step(0.0, np.zeros(6))
    with pytest.raises(ConfigError, match="eta0 must be 6 finite numbers"):
        g.reset(np.zeros(5))
    g.reset(np.zeros(6))
    g.step(1.0, np.zeros(6))
    with pytest.raises(ConfigError, match="t = 0.5 s is before the last step's time 1.0 s"):
        g.step(0.5, np.zeros(6))


def test_reference_fields_are_six_vectors():
    _, refs = run_lap("los", n=3)
    r = refs[-1]
    assert isinstance(r, Reference)
    for a in (r.eta_p, r.eta_d, r.eta_d_dot, r.eta_d_ddot):
        assert a.shape == (6,)


# -- the compiled kernels -------------------------------------------------------------------
from ucat_twin.control import guidance as gm  # noqa: E402
from ucat_twin.core.kinematics import wrap_angle_float  # noqa: E402


def _robot_path(n: int, seed: int = 4) -> list[np.ndarray]:
    """Poses near the ellipse's start with some noise (a robot that does not sit on eta_d)."""
    rng = np.random.default_rng(seed)
    return [np.array([0.0, 0.0, 0.3, 0.0, 0.0, 0.0]) + 0.05 * rng.standard_normal(6) for _ in range(n)]


@pytest.mark.parametrize("heading", ["los", "paper", "tangent"])
def test_adopted_guidance_steps_bit_for_bit_like_an_unadopted_one(heading):
    eta0 = np.array([0.2, -0.1, 0.25, 0.0, 0.0, 2.0])
    alone, adopted = Guidance(heading=heading), Guidance(heading=heading)
    P = np.full((3, gm.GUIDANCE_P_SIZE), 7.0)  # the engine's (N, size) arrays; rows 0 and 2 are others'
    S = np.full((3, gm.GUIDANCE_S_SIZE), -3.0)
    adopted.adopt(P[1], S[1])
    np.testing.assert_array_equal(P[1], alone.params)
    for g in (alone, adopted):
        g.reset(eta0, t0=1.0)
    assert np.shares_memory(adopted.state, S) and np.shares_memory(adopted.params, P)
    for k, eta in enumerate(_robot_path(300)):
        t = 1.0 + 0.01 * k + (0.02 if k > 150 else 0.0)  # a jump of two ticks on the way
        r1, r2 = alone.step(t, eta), adopted.step(t, eta)
        for f in ("eta_p", "eta_d", "eta_d_dot", "eta_d_ddot"):
            np.testing.assert_array_equal(getattr(r1, f), getattr(r2, f))
    np.testing.assert_array_equal(S[1], alone.state)  # the engine's row holds the state
    assert np.all(P[[0, 2]] == 7.0) and np.all(S[[0, 2]] == -3.0)  # the neighbours untouched
    assert adopted.x_i == 0.2 and adopted.heading == heading and adopted.dt == 0.01
    np.testing.assert_array_equal(adopted.filter.position, S[1, gm.G_POS:gm.G_POS + 6])
    with pytest.raises(ConfigError, match=r"state_view must be a float64 array of shape \(30,\)"):
        Guidance().adopt(np.zeros(gm.GUIDANCE_P_SIZE), np.zeros(29))


def test_step_kernel_on_raw_rows_equals_the_class_and_reports_bad_calls():
    g = Guidance()
    p, s = g.params.copy(), g.state.copy()
    ref = np.empty(gm.R_SIZE)
    assert gm.guidance_step_kernel(p, s, 0.0, np.zeros(6), ref) == gm.GUIDANCE_NOT_RESET
    eta0 = np.array([0.0, 0.0, 0.3, 0.0, 0.0, 1.0])
    g.reset(eta0)
    gm.guidance_reset_kernel(p, s, eta0, math.nan)  # NaN: the time origin is the first step's
    np.testing.assert_array_equal(s, g.state)
    for k, eta in enumerate(_robot_path(50)):
        assert gm.guidance_step_kernel(p, s, 3.0 + 0.01 * k, eta, ref) == gm.GUIDANCE_OK
        np.testing.assert_array_equal(ref, g.step(3.0 + 0.01 * k, eta).row())
    np.testing.assert_array_equal(s, g.state)
    assert s[gm.G_T0] == 3.0 and s[gm.G_HAVE_TIME] == 1.0
    before = s.copy()
    assert gm.guidance_step_kernel(p, s, 1.0, np.zeros(6), ref) == gm.GUIDANCE_TIME_BACKWARDS
    np.testing.assert_array_equal(s, before)  # a refused step changes nothing


def test_reference_row_round_trip_and_layout():
    assert (gm.R_ETA_P, gm.R_ETA_D, gm.R_ETA_D_DOT, gm.R_ETA_D_DDOT, gm.R_SIZE) == (0, 6, 12, 18, 24)
    row = np.arange(24.0)
    r = Reference.from_row(row)
    np.testing.assert_array_equal(r.eta_d_dot, np.arange(12.0, 18.0))
    np.testing.assert_array_equal(r.row(), row)
    row[0] = 99.0
    assert r.eta_p[0] == 0.0  # from_row copies
    with pytest.raises(ConfigError, match=r"REF row must have shape \(24,\)"):
        Reference.from_row(np.zeros(23))


def test_steps_between_calls_round_half_to_even_like_python():
    # (t - t_state) / dt = 2.5 exactly: Python's round gives 2 (half to even), so does the kernel
    g = Guidance(GuidanceParams(zeta=0.0, gamma=0.5), dt=0.5)
    g.reset(np.zeros(6), t0=0.0)
    g.step(0.0, np.zeros(6))
    g.step(1.25, np.zeros(6))
    assert g.state[gm.G_T_STATE] == 1.0
    g.step(3.0, np.zeros(6))  # 1.75 / 0.5 = 3.5 -> 4 steps
    assert g.state[gm.G_T_STATE] == 3.0


def test_lookahead_weights_and_one_step_lookahead_by_hand():
    # zeta = dt: x_d(t + dt) = x_d + dt x_d' exactly (the weight of x_p(t) is b[0] = 0)
    g = Guidance(GuidanceParams(zeta=0.01), dt=0.01)
    assert g.lookahead_steps == 1
    np.testing.assert_array_equal(g.params[gm.G_AHEAD_STATE:gm.G_AHEAD_STATE + 2], [1.0, 0.01])
    assert g.params[gm.G_AHEAD_INPUT] == 0.0
    # N = 20: a constant set-point on the filter at rest stays there: a0 + sum(w) = 1; the rest of
    # the row beyond N is zero
    g = Guidance()
    a0 = g.params[gm.G_AHEAD_STATE]
    w = g.params[gm.G_AHEAD_INPUT:gm.G_AHEAD_INPUT + 20]
    assert a0 + w.sum() == pytest.approx(1.0, abs=1e-14)
    assert np.all(g.params[gm.G_AHEAD_INPUT + 20:gm.G_AHEAD_SUMS] == 0.0) and np.all(w[:-1] > 0.0)
    assert g.params[gm.G_AHEAD_SUMS] == math.fsum(w) and gm.G_AHEAD_SUMS + 5 == gm.GUIDANCE_P_SIZE
    # the last set-point does not reach the position yet (b[0] = 0); the one before by
    # (A b)[0] = dt * gamma^2 dt = 0.0025
    assert w[-1] == 0.0 and w[-2] == pytest.approx(0.0025, abs=1e-17)
    with pytest.raises(ConfigError, match="GuidanceParams.zeta = 0.2 s is 2000 control steps .* at most 512 steps"):
        Guidance(dt=1e-4)


def test_los_heading_is_atan2_to_the_aim_point_of_an_independent_filter_run_ahead():
    g = Guidance(heading="los")
    g.reset(np.zeros(6))
    path = _robot_path(400, seed=9)
    for k, eta in enumerate(path[:-1]):
        r = g.step(k * DT, eta)
    t = (len(path) - 1) * DT
    eta = path[-1]
    pos, vel = g.filter.position[:2], g.filter.velocity[:2]
    held_psi = r.eta_p[5]
    # the filter's next step uses the held set-point (x_p, y_p at the previous tick) ...
    acc = -10.0 * vel - 25.0 * (pos - r.eta_p[:2])
    x, v = pos + DT * vel, vel + DT * acc
    # ... then 20 steps ahead with the set-points of Eqs. 46-47 at t, t + dt, ..., t + 19 dt
    for k in range(20):
        tk = t + k * DT
        xp = np.array([1.2 * (1.0 - math.cos(0.06 * tk)), 0.75 * math.sin(0.06 * tk)])
        x, v = x + DT * v, v + DT * (-10.0 * v - 25.0 * (x - xp))
    ta = t + 0.2
    tangent = np.array([1.2 * 0.06 * math.sin(0.06 * ta), 0.75 * 0.06 * math.cos(0.06 * ta)])
    aim = x + 0.56 * tangent / np.linalg.norm(tangent)
    raw = math.atan2(aim[1] - eta[1], aim[0] - eta[0])
    expected = held_psi + wrap_angle_float(raw - held_psi)
    assert g.step(t, eta).eta_p[5] == pytest.approx(expected, abs=1e-12)


def test_setpoint_xy_accepts_any_shape():
    g = Guidance()
    g.reset(np.array([1.0, 2.0, 0.3, 0.0, 0.0, 0.0]))
    tau = np.array([[0.0, 10.0], [20.0, 30.0]])
    x, y = g.setpoint_xy(tau)
    assert x.shape == (2, 2)
    np.testing.assert_allclose(x, 1.0 + 1.2 * (1.0 - np.cos(0.06 * tau)), rtol=0, atol=1e-15)
    np.testing.assert_allclose(y, 2.0 + 0.75 * np.sin(0.06 * tau), rtol=0, atol=1e-15)
    assert isinstance(g.setpoint_xy(5.0)[0], np.ndarray)


def test_reference_filter_rows_adopt_and_limits():
    f, h = ReferenceFilter(gamma=5.0, dt=0.01, n=2), ReferenceFilter(gamma=5.0, dt=0.01, n=2)
    P, S = np.zeros((2, gm.RF_P_SIZE)), np.zeros((2, gm.RF_S_SIZE))
    h.adopt(P[0], S[0])
    for x in (f, h):
        x.reset([1.0, -1.0], velocity=[0.5, 0.0])
        for k in range(30):
            x.step([0.1 * k, 2.0])
    np.testing.assert_array_equal(S[0], f.state)
    np.testing.assert_array_equal(h.acceleration([0.0, 0.0]), f.acceleration([0.0, 0.0]))
    assert np.all(S[0, [2, 3, 4, 5, 8, 9, 10, 11]] == 0.0)  # channels beyond n stay 0
    with pytest.raises(ConfigError, match=r"n must be an integer in \[1, 6\], got 7"):
        ReferenceFilter(n=7)
    with pytest.raises(ConfigError, match="eta_p must have 2 elements"):
        f.step([1.0])


def test_kernel_wrap_is_core_wrap_angle_bit_for_bit():
    from ucat_twin.core.kinematics import wrap_angle

    rng = np.random.default_rng(3)
    vals = np.concatenate([rng.uniform(-40, 40, 300), [math.pi, -math.pi, 5 * math.pi, 0.0]])
    assert [wrap_angle_float(float(a)) for a in vals] == wrap_angle(vals).tolist()  # compiled = NumPy


@pytest.mark.parametrize("zeta, dt, omega_x, omega_y", [(0.2, 0.01, 0.1, 0.2), (0.5, 0.01, 0.3, 0.05),
                                                        (0.2, 0.0004, 0.7, 0.7), (0.01, 0.01, 2.0, 1.0)])
def test_lookahead_closed_form_is_the_term_by_term_sum(zeta, dt, omega_x, omega_y):
    # the look-ahead sums the N future set-points of Eqs. 46-47 in closed form (angle-sum
    # identities over the weights' fixed sums): the term-by-term sum within round-off, at times
    # far into a run as well
    import math

    params = GuidanceParams(zeta=zeta, omega_x=omega_x, omega_y=omega_y, l_x=1.3, l_y=0.9)
    g = Guidance(params, dt=dt, heading="los")
    eta0 = np.array([0.4, -0.7, 0.3, 0.0, 0.0, 0.2])
    g.reset(eta0)
    g.step(0.0, eta0)
    n = g.lookahead_steps
    assert n == round(zeta / dt) and n > 0
    w = g.params[gm.G_AHEAD_INPUT:gm.G_AHEAD_INPUT + n]
    a0, a1 = g.params[gm.G_AHEAD_STATE:gm.G_AHEAD_STATE + 2]
    pos, vel = g.state[gm.G_POS:gm.G_POS + 2], g.state[gm.G_VEL:gm.G_VEL + 2]
    for tau in (0.0, 0.37, 12.5, 104.0, 3000.0):
        xs = [eta0[0] + 1.3 * (1.0 - math.cos(omega_x * (tau + k * dt))) for k in range(n)]
        ys = [eta0[1] + 0.9 * math.sin(omega_y * (tau + k * dt)) for k in range(n)]
        want = (a0 * pos[0] + a1 * vel[0] + math.fsum(w * xs), a0 * pos[1] + a1 * vel[1] + math.fsum(w * ys))
        got = g.lookahead_xy(tau)
        # cos(omega (tau + k dt)) itself carries round-off of omega * tau's size
        tol = 1e-14 * (1.0 + omega_x * tau + omega_y * tau)
        assert abs(got[0] - want[0]) <= tol and abs(got[1] - want[1]) <= tol, (tau, got, want)
