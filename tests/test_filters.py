"""Command filters of Eqs. 33-34 (forward Euler, dt = 0.01 s) and their wrap-around handling."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from ucat_twin.control.allocation import allocate
from ucat_twin.core.errors import ConfigError
from ucat_twin.control.filters import CommandFilter
from ucat_twin.core.params import FilterParams

DT = 0.01


def run_step(x0, x1, n_steps, params=FilterParams()):
    f = CommandFilter(params)
    f.reset(amplitude=np.full(4, x0), zero_direction=np.full(4, x0))
    amp, phi = [], []
    for _ in range(n_steps):
        a, p = f.step(np.full(4, x1), np.full(4, x1))
        amp.append(a)
        phi.append(p)
    return np.array(amp), np.array(phi), f


@pytest.mark.parametrize("x0, x1", [(0.0, 1.2), (1.1, 0.2), (-0.5, 1.0)])
def test_step_response_matches_critically_damped_solution_within_euler_error(x0, x1):
    n = 600
    amp, phi, _ = run_step(x0, x1, n)
    t = DT * np.arange(1, n + 1)
    for gamma, out in ((10.0, amp), (3.0, phi)):
        analytic = x0 + (x1 - x0) * (1.0 - (1.0 + gamma * t) * np.exp(-gamma * t))
        err = np.max(np.abs(out - analytic[:, None]))
        # Forward Euler's global error, to first order in g = gamma dt:
        # (x1 - x0) (g / 2) tau (1 - tau) e^-tau with tau = gamma t, whose largest size is
        # 0.155 g |x1 - x0| (at tau = (3 + sqrt 5) / 2). Bound it by 0.2 g |x1 - x0|; an
        # exact integrator (or a filter of another order) would not sit above 0.1 g |x1 - x0|.
        g = gamma * DT
        assert err <= 0.2 * g * abs(x1 - x0)
        assert err >= 0.1 * g * abs(x1 - x0)
        # The discrete solution of the Euler recursion itself (double eigenvalue 1 - g):
        # x_k = x1 + (x0 - x1) (1 + k g / (1 - g)) (1 - g)^k.
        k = np.arange(1, n + 1)
        euler = x1 + (x0 - x1) * (1.0 + k * g / (1.0 - g)) * (1.0 - g) ** k
        np.testing.assert_allclose(out, np.repeat(euler[:, None], 4, axis=1), atol=1e-12)
        # no overshoot, and settled after 6 s
        lo, hi = min(x0, x1), max(x0, x1)
        assert np.all((out >= lo - 1e-15) & (out <= hi + 1e-15))
    assert abs(amp[-1, 0] - x1) < 1e-12 and abs(phi[-1, 0] - x1) < 1e-4


def test_wrap_around_is_followed_the_short_way_and_output_is_continuous():
    f = CommandFilter()
    f.reset(amplitude=np.zeros(4), zero_direction=np.full(4, 3.0))
    out = []
    for _ in range(500):
        _, p = f.step(np.zeros(4), np.full(4, -3.0))  # -3.0 rad is 2 pi - 3 = 3.283 rad, 0.283 away
        out.append(p[0])
    out = np.array(out)
    np.testing.assert_allclose(f.target_zero_direction, 2 * np.pi - 3.0, atol=1e-15)
    assert out.min() >= 3.0 - 1e-15  # never the long way round (6 rad towards -3.0)
    assert np.all(np.diff(out) >= -1e-15)
    assert abs(out[-1] - (2 * np.pi - 3.0)) < 1e-5 and out[-1] > np.pi  # unwrapped, beyond +pi

    # A command turning steadily through three whole turns, fed wrapped to (-pi, pi].
    f.reset()
    w = 2.0  # rad/s
    steps = int(3 * 2 * np.pi / w / DT) + 300
    prev = f.zero_direction.copy()
    max_jump = 0.0
    for k in range(1, steps + 1):
        cmd = math.remainder(w * k * DT, 2 * np.pi)  # in [-pi, pi]
        _, p = f.step(0.0, np.full(4, cmd))
        max_jump = max(max_jump, float(np.max(np.abs(p - prev))))
        prev = p
    np.testing.assert_allclose(f.target_zero_direction, w * steps * DT, atol=1e-9)
    assert f.zero_direction[0] > 5 * np.pi  # kept turning, no wrap back
    assert max_jump <= w * DT * 1.01  # continuous: never faster than the command turns


def test_held_direction_at_zero_force_through_allocate():
    """A fin whose allocated force is zero keeps its direction (allocate's
    previous_zero_direction); the filter then holds it instead of swinging the fin to 0."""
    filt = CommandFilter()
    moving = np.array([2.0, 0.0, 6.0, 0.1, 0.2, 0.05])  # all four fins active, pointing up/down
    pure_surge = np.array([4.0, 0.0, 0.0, 0.0, 0.0, 0.0])  # RR and RL get exactly zero force
    prev = None
    for _ in range(300):
        r = allocate(moving, previous_zero_direction=prev)
        filt.step(r.amplitude, r.zero_direction)
        prev = r.zero_direction
    held = filt.target_zero_direction[[1, 2]].copy()
    assert np.all(np.abs(held) > 0.5)  # far from 0
    start = filt.zero_direction[[1, 2]].copy()
    trace = []
    for _ in range(300):
        r = allocate(pure_surge, previous_zero_direction=prev)
        assert np.all(r.force[[1, 2]] == 0.0)
        a, p = filt.step(r.amplitude, r.zero_direction)
        prev = r.zero_direction
        trace.append(p[[1, 2]])
    np.testing.assert_array_equal(filt.target_zero_direction[[1, 2]], held)
    assert np.max(np.abs(np.array(trace) - start)) < 5e-3  # only the last bit of settling
    np.testing.assert_allclose(filt.zero_direction[[0, 3]], 0.0, atol=5e-3)  # active fins turned to 0
    # Without the held direction (None -> 0) the idle fins would have swung to 0.
    r = allocate(pure_surge)
    np.testing.assert_array_equal(r.zero_direction[[1, 2]], 0.0)


@settings(max_examples=100, deadline=None)
@given(st.lists(st.floats(min_value=0.0, max_value=1.2), min_size=1, max_size=60), st.integers(1, 40))
def test_filtered_amplitude_stays_within_command_range(commands, hold):
    """From rest inside [0, A_max], any command sequence inside [0, A_max] keeps A_f inside."""
    f = CommandFilter()
    f.reset(amplitude=np.full(4, commands[0]))
    for c in commands:
        for _ in range(hold):
            a, _ = f.step(np.full(4, c), np.zeros(4))
            assert np.all(a >= -1e-12) and np.all(a <= 1.2 + 1e-12)


def test_reset_and_state():
    f = CommandFilter(n=4)
    f.reset(amplitude=[0.1, 0.2, 0.3, 0.4], zero_direction=[7.0, 0.0, -1.0, 3.0])
    np.testing.assert_array_equal(f.amplitude, [0.1, 0.2, 0.3, 0.4])
    np.testing.assert_array_equal(f.zero_direction, [7.0, 0.0, -1.0, 3.0])  # unwrapped, as given
    np.testing.assert_array_equal(f.target_zero_direction, f.zero_direction)
    a, p = f.step(f.amplitude, f.zero_direction)  # at rest on target: stays (7.0 ~ 0.717 wrapped)
    np.testing.assert_allclose(a, [0.1, 0.2, 0.3, 0.4], atol=0)
    np.testing.assert_allclose(p, [7.0, 0.0, -1.0, 3.0], atol=1e-15)
    a[0] = 99.0  # returned arrays are copies
    assert f.amplitude[0] == 0.1
    f.reset()
    np.testing.assert_array_equal(f.amplitude, 0.0)
    np.testing.assert_array_equal(f.zero_direction_rate, 0.0)
    # a batch of filters, e.g. (n_sims, 4)
    fb = CommandFilter(n=(3, 4))
    a, p = fb.step(np.ones((3, 4)), np.zeros((3, 4)))
    assert a.shape == (3, 4) and p.shape == (3, 4)


@pytest.mark.parametrize(
    "make, words",
    [
        (lambda: CommandFilter(FilterParams(dt=0.0)), ["dt", "0.0"]),
        (lambda: CommandFilter(FilterParams(gamma_a=-1.0)), ["gamma_a", "-1.0"]),
        (lambda: CommandFilter(FilterParams(gamma_a=150.0)), ["gamma_a", "<= 1"]),
        (lambda: CommandFilter(n=0), ["n", "0"]),
        (lambda: CommandFilter().step(np.zeros(3), np.zeros(4)), ["amplitude_cmd", "(4,)"]),
        (lambda: CommandFilter().step(np.zeros(4), [0, 0, float("nan"), 0]), ["zero_direction_cmd", "finite"]),
    ],
)
def test_bad_input_raises_config_error(make, words):
    with pytest.raises(ConfigError) as e:
        make()
    for w in words:
        assert w in str(e.value)


def test_reversals_by_exactly_pi_swing_through_zero_and_never_wind_up():
    # A fin whose horizontal force is 0 and whose vertical force changes sign is asked
    # +pi/2, -pi/2, +pi/2, ... (Heaviside allocation). Each reversal is a tie between the two
    # ways round; the filter must swing through 0 and back, never accumulate turns.
    import math

    from ucat_twin.control.filters import CommandFilter

    f = CommandFilter(n=1)
    seen = []
    for k in range(40):
        cmd = math.pi / 2 if (k // 10) % 2 == 0 else -math.pi / 2
        for _ in range(50):
            f.step([0.5], [cmd])
            seen.append(float(f.zero_direction[0]))
        assert abs(float(f.target_zero_direction[0]) - cmd) < 1e-12
    seen = np.array(seen)
    assert seen.max() <= math.pi / 2 + 1e-9 and seen.min() >= -math.pi / 2 - 1e-9
    # and a genuine short way across +-pi is still taken across pi (not through 0)
    g = CommandFilter(n=1)
    g.reset(zero_direction=[3.0])
    g.step([0.5], [-3.0])
    assert float(g.target_zero_direction[0]) == pytest.approx(2 * math.pi - 3.0)


# -- the compiled kernels -------------------------------------------------------------------
from ucat_twin.control import filters as fm  # noqa: E402
from ucat_twin.core.kinematics import wrap_pi_float  # noqa: E402


def _commands(n: int, seed: int = 5):
    """Amplitude and zero-direction commands with plain values, exact reversals by pi and
    near-ties (within TIE_TOLERANCE of pi) mixed in."""
    rng = np.random.default_rng(seed)
    out = []
    for k in range(n):
        a = rng.uniform(0.0, 1.2, 4)
        p = rng.uniform(-math.pi, math.pi, 4) if k % 3 else np.where(rng.random(4) < 0.5, math.pi / 2, -math.pi / 2)
        out.append((a, p))
    return out


def test_adopted_filter_steps_bit_for_bit_like_an_unadopted_one():
    alone, adopted = CommandFilter(), CommandFilter()
    P = np.full((3, fm.FILTER_P_SIZE), 5.0)
    S = np.full((3, fm.FILTER_S_SIZE), -2.0)
    adopted.adopt(P[2], S[2])
    for f in (alone, adopted):
        f.reset(amplitude=[0.1, 0.2, 0.3, 0.4], zero_direction=[3.0, -3.0, 7.0, 0.0])
    np.testing.assert_array_equal(S[2], alone.state)
    for a, p in _commands(400):
        a1, p1 = alone.step(a, p)
        a2, p2 = adopted.step_unchecked(a, p)
        np.testing.assert_array_equal(a1, a2)
        np.testing.assert_array_equal(p1, p2)
    np.testing.assert_array_equal(S[2], alone.state)
    np.testing.assert_array_equal(P[2], alone.params)
    assert np.all(S[:2] == -2.0) and np.all(P[:2] == 5.0)
    np.testing.assert_array_equal(adopted.target_zero_direction, S[2, fm.F_TARGET_ZERO:fm.F_TARGET_ZERO + 4])
    with pytest.raises(ConfigError, match=r"shape \(3, 4\) has 3 rows; allowed: shape \(n,\) with n <= 4"):
        CommandFilter(n=(3, 4)).adopt(np.zeros(3), np.zeros(24))


def test_filter_step_kernel_first_steps_by_hand():
    # gamma_A = 10, gamma_phi = 3, dt = 0.01, from rest at 0 towards amplitude 1 and direction 0.5:
    # step 1: A = 0, A' = dt gamma_A^2 = 1;  phi = 0, phi' = dt gamma_phi^2 0.5 = 0.045
    # step 2: A = 0.01, A' = 1 + dt (-2 * 10 * 1 - 100 * (0 - 1)) = 1.8
    #         phi = 0.00045, phi' = 0.045 + dt (-6 * 0.045 - 9 * (0 - 0.5)) = 0.0873
    p = fm.FILTER_P.pack(gamma_a=10.0, gamma_phi=3.0, dt=0.01)
    s = fm.FILTER_S.zeros()
    fm.filter_reset_kernel(p, s, np.zeros(4), np.zeros(4))
    a_out, phi_out = np.empty(4), np.empty(4)
    cmd_a, cmd_p = np.full(4, 1.0), np.full(4, 0.5)
    fm.filter_step_kernel(p, s, cmd_a, cmd_p, a_out, phi_out)
    assert (a_out[0], s[fm.F_AMP_RATE]) == pytest.approx((0.0, 1.0), abs=1e-15)
    assert (phi_out[0], s[fm.F_ZERO_RATE]) == pytest.approx((0.0, 0.045), abs=1e-15)
    fm.filter_step_kernel(p, s, cmd_a, cmd_p, a_out, phi_out)
    assert (a_out[3], s[fm.F_AMP_RATE + 3]) == pytest.approx((0.01, 1.8), abs=1e-15)
    assert (phi_out[3], s[fm.F_ZERO_RATE + 3]) == pytest.approx((0.00045, 0.0873), abs=1e-15)
    np.testing.assert_array_equal(s[fm.F_TARGET_AMP:fm.F_TARGET_AMP + 4], 1.0)
    np.testing.assert_array_equal(s[fm.F_AMP:fm.F_AMP + 4], a_out)  # the state holds the output


def test_rows_kernel_is_the_row_kernel_over_rows():
    f = CommandFilter(n=(2, 4))
    rows = [CommandFilter(), CommandFilter()]
    z0 = np.array([[0.0, 1.0, -2.0, 3.0], [6.0, -6.0, 0.5, -0.5]])
    f.reset(zero_direction=z0)
    for i, r in enumerate(rows):
        r.reset(zero_direction=z0[i])
    cmds = _commands(200, seed=8)
    for (a, p), (b, q) in zip(cmds[:100], cmds[100:]):
        out_a, out_p = f.step(np.stack([a, b]), np.stack([p, q]))
        np.testing.assert_array_equal(out_a, np.stack([rows[0].step(a, p)[0], rows[1].step(b, q)[0]]))
        np.testing.assert_array_equal(out_p, np.stack([rows[0].zero_direction, rows[1].zero_direction]))
    # a filter of one fin is a row with three channels at rest on 0
    one = CommandFilter(n=1)
    one.step([0.7], [2.0])
    assert one.amplitude.shape == (1,) and np.all(one.state[[1, 2, 3, 5, 6, 7]] == 0.0)


def test_short_way_kernel_and_wrap_by_hand():
    sw = fm.short_way_kernel
    assert sw(3.0, -3.0) == pytest.approx(2 * math.pi - 3.0, abs=1e-15)  # across pi, 0.283 rad
    assert sw(math.pi / 2, -math.pi / 2) == -math.pi / 2  # a tie in turn 0: through 0
    assert sw(-math.pi / 2, math.pi / 2) == math.pi / 2
    # a tie in the turn around 2 pi (target 2 pi + pi/2): back through 2 pi, not on to 3 pi
    assert sw(2 * math.pi + math.pi / 2, -math.pi / 2) == pytest.approx(2 * math.pi - math.pi / 2, abs=1e-14)
    assert sw(7.0, 7.0 - 2 * math.pi) == 7.0  # the same angle: stays
    # the kernels' wrap (core.kinematics.wrap_pi_float, compiled) is NumPy's wrap_pi bit for bit
    from ucat_twin.core.kinematics import wrap_pi

    rng = np.random.default_rng(2)
    vals = np.concatenate([rng.uniform(-40, 40, 300), [math.pi, -math.pi, 3 * math.pi, -3 * math.pi, 0.0]])
    assert [wrap_pi_float(float(a)) for a in vals] == wrap_pi(vals).tolist()


def test_the_tie_rule_does_not_hinge_on_one_ulp():
    """The documented tie rule (control.filters: a band around pi; the end nearer the current
    turn's zero; half a turn: the end nearer the unwound zero; equally near: +pi): a target or a
    command one ulp either side of a tie gives the same end. fr_detector_smc meets such a tie at
    33.06 s (a target of -pi, a command of 0), which the earlier rule, 2 pi round(target / 2 pi),
    decided by the last bit of an atan2."""
    sw = fm.short_way_kernel
    up, down = math.inf, -math.inf
    for target in (-math.pi, math.nextafter(-math.pi, up), math.nextafter(-math.pi, down), -math.pi + 5e-7):
        for cmd in (0.0, math.nextafter(0.0, up), math.nextafter(0.0, down)):
            assert sw(target, cmd) == pytest.approx(0.0, abs=1e-6), (target, cmd)  # never -2 pi
            assert sw(-target, cmd) == pytest.approx(0.0, abs=1e-6)  # the mirror: never +2 pi
    for target in (3 * math.pi, math.nextafter(3 * math.pi, up), math.nextafter(3 * math.pi, down)):
        assert sw(target, 0.0) == pytest.approx(2 * math.pi, abs=1e-6)  # half a turn: unwinds, not on to 4 pi
    # ends equally near home (target 0, command a half turn away): +pi, however the wrap came out
    for cmd in (math.pi, math.nextafter(math.pi, down), math.nextafter(-math.pi, up), -math.pi + 2e-7):
        assert sw(0.0, cmd) == pytest.approx(math.pi, abs=1e-6), cmd
        assert sw(2 * math.pi, cmd) == pytest.approx(3 * math.pi, abs=1e-6), cmd
    # a tie elsewhere keeps the current turn's rule: through the turn's zero-direction
    assert sw(math.pi / 2, math.nextafter(-math.pi / 2, up)) == pytest.approx(-math.pi / 2, abs=1e-12)
    assert sw(math.pi / 2, math.nextafter(-math.pi / 2, down)) == pytest.approx(-math.pi / 2, abs=1e-12)
    assert sw(2 * math.pi - math.pi / 2, math.pi / 2) == pytest.approx(2 * math.pi + math.pi / 2, abs=1e-12)
    # outside the band it is the plain short way
    assert sw(0.0, math.pi - 2 * fm.TIE_TOLERANCE) == math.pi - 2 * fm.TIE_TOLERANCE
