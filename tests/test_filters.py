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
