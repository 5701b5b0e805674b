"""Control allocation (Paper Eqs. 5-39, Tables 1-2) and the thrust model (Eq. 32)."""

from __future__ import annotations

import itertools
import math
import warnings

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from ucat_twin.control.allocation import (
    DEFAULT_PRIORITIES,
    WRENCH_NAMES,
    allocate,
    allocation_matrix,
    amplitude_from_thrust,
    heaviside_terms,
    max_thrust,
    normalised_wrench,
    pseudo_inverse,
    reduced_inverse,
    thrust_from_amplitude,
    wrench_from_fins,
)
from ucat_twin.core.errors import ConfigError
from ucat_twin.core.params import FIN_NAMES, AllocationParams, FinParams, WaterParams

F_MAX = max_thrust()
FAULTS = [None, "FR", "RR", "RL", "FL"]
PAIRS = list(itertools.combinations(FIN_NAMES, 2))

# Eq. 7 as printed (times 4).
EQ7 = np.array(
    [
        [1, -1, 0, 0, 0, -1],
        [-1, -1, 0, 0, 0, 1],
        [-1, 1, 0, 0, 0, -1],
        [1, 1, 0, 0, 0, 1],
        [0, 0, 1, 1, -1, 0],
        [0, 0, 1, 1, 1, 0],
        [0, 0, 1, -1, 1, 0],
        [0, 0, 1, -1, -1, 0],
    ],
    dtype=float,
) / 4.0

# Table 2 as printed (times 2).
TABLE2 = {
    "FR": [[-1, 0, 0, 0, 0, 1], [-1, 1, 0, 0, 0, 0], [0, 1, 0, 0, 0, 1],
           [0, 0, 1, 1, 0, 0], [0, 0, 0, -1, 1, 0], [0, 0, 1, 0, -1, 0]],
    "RR": [[1, 0, 0, 0, 0, -1], [0, 1, 0, 0, 0, -1], [1, 1, 0, 0, 0, 0],
           [0, 0, 1, 1, 0, 0], [0, 0, 1, 0, 1, 0], [0, 0, 0, -1, -1, 0]],
    "RL": [[1, -1, 0, 0, 0, 0], [0, -1, 0, 0, 0, 1], [1, 0, 0, 0, 0, 1],
           [0, 0, 0, 1, -1, 0], [0, 0, 1, 0, 1, 0], [0, 0, 1, -1, 0, 0]],
    "FL": [[0, -1, 0, 0, 0, -1], [-1, -1, 0, 0, 0, 0], [-1, 0, 0, 0, 0, -1],
           [0, 0, 1, 0, -1, 0], [0, 0, 0, 1, 1, 0], [0, 0, 1, -1, 0, 0]],
}  # fmt: skip


def eq5_literal(f, phi, p=AllocationParams()):
    """Eq. 5 written out row by row, as printed."""
    c, s = np.cos(phi), np.sin(phi)
    f1, f2, f3, f4 = f
    c1, c2, c3, c4 = c
    s1, s2, s3, s4 = s
    return np.array(
        [
            math.cos(p.psi_f) * (c1 * f1 - c2 * f2 - c3 * f3 + c4 * f4),
            math.sin(p.psi_f) * (-c1 * f1 - c2 * f2 + c3 * f3 + c4 * f4),
            s1 * f1 + s2 * f2 + s3 * f3 + s4 * f4,
            p.m_phi * (s1 * f1 + s2 * f2 - s3 * f3 - s4 * f4),
            p.m_theta * (-s1 * f1 + s2 * f2 + s3 * f3 - s4 * f4),
            p.m_psi * (-c1 * f1 + c2 * f2 - c3 * f3 + c4 * f4),
        ]
    )


def demands_within_limits(n, seed, faulty=None, method="heaviside"):
    """Seeded random demands scaled so that the allocation does not saturate (uses the
    positive homogeneity of every method: alloc(c tau) = c alloc(tau) for c > 0)."""
    rng = np.random.default_rng(seed)
    tau = rng.normal(size=(n, 6)) * np.array([10.0, 10.0, 10.0, 1.0, 1.0, 1.5])
    tau[rng.random((n, 6)) < 0.2] = 0.0  # exact zero components, as a controller gives
    raw = allocate(tau, faulty, method=method)
    peak = np.max(raw.force / raw.scale[:, None], axis=1)
    factor = np.where(peak > 0, F_MAX / np.where(peak > 0, peak, 1.0), 1.0) * rng.uniform(0.05, 0.999, n)
    return tau * factor[:, None]


# ---------------------------------------------------------------------------- matrices


def test_allocation_matrix_is_eq5():
    rng = np.random.default_rng(0)
    p = AllocationParams()
    b = allocation_matrix(p)
    scale = np.array([math.cos(p.psi_f), math.sin(p.psi_f), 1, p.m_phi, p.m_theta, p.m_psi])
    for _ in range(50):
        f = rng.uniform(0, 9, 4)
        phi = rng.uniform(-np.pi, np.pi, 4)
        hv = np.concatenate([f * np.cos(phi), f * np.sin(phi)])
        np.testing.assert_allclose(scale * (b @ hv), eq5_literal(f, phi), atol=1e-13)
        np.testing.assert_allclose(wrench_from_fins(f, phi), eq5_literal(f, phi), atol=1e-13)
    tau = rng.normal(size=(7, 6))
    np.testing.assert_allclose(normalised_wrench(tau) * scale, tau, rtol=1e-15)


def test_pseudo_inverse_equals_eq7():
    b = allocation_matrix()
    np.testing.assert_array_equal(pseudo_inverse(), EQ7)
    np.testing.assert_allclose(np.linalg.pinv(b), EQ7, atol=1e-15)
    np.testing.assert_allclose(b @ EQ7, np.eye(6), atol=1e-15)


@pytest.mark.parametrize("fin", FIN_NAMES)
def test_reduced_inverses_equal_table2(fin):
    i = FIN_NAMES.index(fin)
    keep = [j for j in range(8) if j not in (i, i + 4)]
    table = np.array(TABLE2[fin], dtype=float) / 2.0
    np.testing.assert_allclose(reduced_inverse(fin), table, atol=1e-15)
    np.testing.assert_allclose(np.linalg.inv(allocation_matrix()[:, keep]), table, atol=1e-15)


def test_matrices_are_copies():
    pseudo_inverse()[0, 0] = 99.0
    reduced_inverse("FR")[0, 0] = 99.0
    allocation_matrix()[0, 0] = 99.0
    np.testing.assert_array_equal(pseudo_inverse(), EQ7)
    assert reduced_inverse("FR")[0, 0] == -0.5
    assert allocation_matrix()[0, 0] == 1.0


# ---------------------------------------------------------------------------- Eq. 5 residuals


@pytest.mark.parametrize("faulty", FAULTS)
@pytest.mark.parametrize("method", ["heaviside", "pseudoinverse"])
def test_1000_demands_reproduced_by_eq5(method, faulty):
    tau = demands_within_limits(1000, seed=3, faulty=faulty, method=method)
    r = allocate(tau, faulty, method=method)
    assert r.force.shape == (1000, 4) and r.zero_direction.shape == (1000, 4)
    assert not r.saturated.any()
    np.testing.assert_array_equal(r.scale, 1.0)
    # Eq. 5 applied to (force, zero_direction), written out in the test, returns the demand.
    recon = np.array([eq5_literal(f, p) for f, p in zip(r.force, r.zero_direction)])
    assert np.max(np.abs(recon - tau)) <= 1e-9
    np.testing.assert_allclose(r.achieved, recon, atol=1e-12)
    assert np.all(r.force >= 0.0) and np.all(r.force <= F_MAX)
    np.testing.assert_allclose(r.amplitude, amplitude_from_thrust(r.force), rtol=0, atol=0)
    if faulty is None:
        assert r.faulty == () and r.method == method
    else:
        i = FIN_NAMES.index(faulty)
        assert r.faulty == (faulty,) and r.method == "column_elimination"
        assert np.all(r.force[:, i] == 0.0) and np.all(r.amplitude[:, i] == 0.0)
        assert np.all(r.force[:, [j for j in range(4) if j != i]].max(axis=1) > 0)


def test_printed_factor_two_of_eqs_28_31_would_not_reproduce_the_demand():
    """The literal reading f = 1/4 sqrt(2 h^2 + v^2) (factor 2 outside the square) breaks Eq. 5;
    the self-consistent f = 1/4 sqrt((2 h)^2 + v^2) with phi = atan2(v, 2h) reproduces it."""
    tau = np.array([4.0, -1.0, 2.0, 0.1, -0.2, 0.3])
    h, v = heaviside_terms(normalised_wrench(tau))
    phi = np.arctan2(v, 2 * h)
    f_consistent = 0.25 * np.sqrt((2 * h) ** 2 + v**2)
    f_printed = 0.25 * np.sqrt(2 * h**2 + v**2)
    np.testing.assert_allclose(eq5_literal(f_consistent, phi), tau, atol=1e-12)
    assert np.max(np.abs(eq5_literal(f_printed, phi) - tau)) > 0.5
    r = allocate(tau)
    np.testing.assert_allclose(r.force, f_consistent, rtol=1e-14)
    np.testing.assert_allclose(r.zero_direction, phi, rtol=1e-14)


def test_heaviside_is_pseudoinverse_plus_null_space_and_fins_never_point_backwards():
    """Eqs. 24-31 = Eq. 7 + (|X_n| + |Y_n| + |N_n|) / 4 along B's horizontal null vector
    [1, 1, 1, 1]: every H_i >= 0, so zero-directions stay in [-pi/2, pi/2] (no 180 deg flips
    when the surge demand changes sign, the paper's motivation for Eqs. 24-31)."""
    rng = np.random.default_rng(5)
    tau = rng.normal(size=(500, 6))
    tn = normalised_wrench(tau)
    r = allocate(tau)
    x = np.concatenate([r.force * np.cos(r.zero_direction), r.force * np.sin(r.zero_direction)], axis=1)
    x = x / r.scale[:, None]
    shift = (np.abs(tn[:, 0]) + np.abs(tn[:, 1]) + np.abs(tn[:, 5])) / 4.0
    expected = tn @ EQ7.T
    expected[:, :4] += shift[:, None]
    np.testing.assert_allclose(x, expected, atol=1e-12)
    assert np.all(np.abs(r.zero_direction) <= np.pi / 2 + 1e-15)
    # the pseudo-inverse does flip: negative surge points some fins backwards
    rp = allocate([-3.0, 0, 0, 0, 0, 0], method="pseudoinverse")
    np.testing.assert_allclose(rp.zero_direction, [np.pi, 0, 0, np.pi], atol=1e-15)


def test_zero_demand_components_produce_no_force_and_directions_are_held():
    prev = np.array([0.3, -1.0, 2.5, -3.0])
    r = allocate(np.zeros(6), previous_zero_direction=prev)
    np.testing.assert_array_equal(r.force, 0.0)
    np.testing.assert_array_equal(r.amplitude, 0.0)
    np.testing.assert_array_equal(r.zero_direction, prev)
    assert not r.saturated and r.scale == 1.0
    # Pure forward surge: Eqs. 24-31 give the rear fins (RR, RL) exactly zero force.
    r = allocate([6.0, 0, 0, 0, 0, 0], previous_zero_direction=prev)
    np.testing.assert_array_equal(r.force[[1, 2]], 0.0)
    np.testing.assert_array_equal(r.zero_direction[[1, 2]], prev[[1, 2]])
    np.testing.assert_allclose(r.zero_direction[[0, 3]], 0.0, atol=0)
    np.testing.assert_allclose(r.force[[0, 3]], 3.0 / math.cos(math.radians(30)), rtol=1e-15)
    # Without previous directions the held value is 0.
    r = allocate([6.0, 0, 0, 0, 0, 0])
    np.testing.assert_array_equal(r.zero_direction, 0.0)
    # Previous directions are returned wrapped to (-pi, pi].
    r = allocate(np.zeros(6), previous_zero_direction=[-np.pi, 3 * np.pi, 7.0, -7.0])
    np.testing.assert_allclose(r.zero_direction, [np.pi, np.pi, 7.0 - 2 * np.pi, -7.0 + 2 * np.pi], atol=1e-15)


def test_atan2_quadrants_with_a_faulty_fin():
    """With FL faulty a forward surge turns both rear fins to pi (Sec. 4.3, Fig. 8: 'the rear
    right fin switches orientation to pi'); atan of the ratio would give 0 and push backwards."""
    r = allocate([5.0, 0, 0, 0, 0, 0], "FL")
    np.testing.assert_allclose(r.zero_direction[[1, 2]], np.pi, atol=1e-15)
    assert r.force[3] == 0.0 and r.force[0] == 0.0
    np.testing.assert_allclose(r.achieved, [5.0, 0, 0, 0, 0, 0], atol=1e-14)
    # Eqs. 36-39: f cos(phi) and f sin(phi) equal Gamma_h and Gamma_v of Table 2 in sign and
    # size, in all four quadrants (atan(Gamma_v / Gamma_h) is wrong whenever Gamma_h < 0).
    rng = np.random.default_rng(6)
    for fin in FIN_NAMES:
        tau = rng.normal(size=(200, 6))
        r = allocate(tau, fin)
        healthy = [j for j in range(4) if j != FIN_NAMES.index(fin)]
        gamma = normalised_wrench(tau) @ reduced_inverse(fin).T
        f, phi = r.force[:, healthy] / r.scale[:, None], r.zero_direction[:, healthy]
        np.testing.assert_allclose(f * np.cos(phi), gamma[:, :3], atol=1e-12)
        np.testing.assert_allclose(f * np.sin(phi), gamma[:, 3:], atol=1e-12)
        quadrants = {(a > 0, b > 0) for a, b in zip(gamma[:, :3].ravel(), gamma[:, 3:].ravel())}
        assert len(quadrants) == 4


# ---------------------------------------------------------------------------- thrust model


def test_amplitude_round_trip_and_eq32():
    a = np.linspace(0.0, 1.2, 241)
    f = thrust_from_amplitude(a)
    np.testing.assert_allclose(amplitude_from_thrust(f), a, atol=2e-15)
    k = 2 * 0.23 * 997 * 0.02 * (0.1 * 4 * np.pi) ** 2  # Table 1
    np.testing.assert_allclose(f, k * (1 - np.cos(a)), atol=1e-13)
    ff = np.linspace(0.0, F_MAX, 101)
    np.testing.assert_allclose(amplitude_from_thrust(ff), np.arccos(-ff / k + 1), atol=1e-7)  # Eq. 32
    np.testing.assert_allclose(thrust_from_amplitude(amplitude_from_thrust(ff)), ff, atol=1e-13)
    assert math.isclose(F_MAX, k * (1 - math.cos(1.2)), rel_tol=1e-14)
    assert 9.2 < F_MAX < 9.3
    # clipping into [0, a_max]
    np.testing.assert_array_equal(amplitude_from_thrust([-1.0, 0.0, 50.0, 1e300]), [0.0, 0.0, 1.2, 1.2])
    # a_max is a parameter
    fin = FinParams(a_max=0.8)
    assert math.isclose(max_thrust(fin), k * (1 - math.cos(0.8)), rel_tol=1e-14)
    assert amplitude_from_thrust(100.0, fin) == 0.8
    # Table 1 parameters enter the model
    assert math.isclose(thrust_from_amplitude(1.0, water=WaterParams(density=1025.0)) / thrust_from_amplitude(1.0), 1025 / 997)


# ---------------------------------------------------------------------------- saturation


@pytest.mark.parametrize("faulty", [None, "RR", ("FR", "RL")])
def test_saturation_common_scale_keeps_wrench_direction(faulty):
    rng = np.random.default_rng(11)
    tau = rng.normal(size=(300, 6)) * np.array([60.0, 20.0, 150.0, 3.0, 3.0, 10.0])
    r = allocate(tau, faulty)
    assert r.saturated.mean() > 0.9
    assert np.all(r.amplitude <= 1.2) and np.all(r.amplitude >= 0.0)
    assert np.all(r.force <= F_MAX)
    np.testing.assert_allclose(r.force.max(axis=1)[r.saturated], F_MAX, rtol=1e-14)
    assert np.all((r.scale > 0) & (r.scale <= 1))
    np.testing.assert_array_equal(r.scale[~r.saturated], 1.0)
    unscaled = allocate(tau / 1e3, faulty)  # same directions, forces / 1e3, unsaturated
    assert not unscaled.saturated.any()
    np.testing.assert_allclose(r.scale, F_MAX / (1e3 * unscaled.force.max(axis=1)).clip(F_MAX), rtol=1e-12)
    np.testing.assert_allclose(r.zero_direction, unscaled.zero_direction, atol=1e-12)
    # The produced wrench is the demand scaled by `scale`: same direction.
    if faulty is None or isinstance(faulty, str):
        np.testing.assert_allclose(r.achieved, r.scale[:, None] * tau, atol=1e-9 * np.abs(tau).max())


EXTREMES = [0.0, 5e-324, -5e-324, 1e-300, -1e-300, 1e-12, 1.0, -3.0, 1e300, -1e300, 1.7976931348623157e308, -1.7976931348623157e308]


@pytest.mark.parametrize("faulty", [None, "FR", "RR", "RL", "FL", *PAIRS])
@pytest.mark.parametrize("method", ["heaviside", "pseudoinverse"])
def test_no_nan_for_extreme_demands(method, faulty):
    rng = np.random.default_rng(2)
    tau = rng.choice(EXTREMES, size=(2000, 6))
    tau[:12] = np.diag(EXTREMES[:6]).tolist() + np.diag(EXTREMES[6:]).tolist()
    with warnings.catch_warnings():
        warnings.simplefilter("error")  # no overflow / invalid-value warnings either
        r = allocate(tau, faulty, method=method, previous_zero_direction=np.full(4, 0.7))
    check_result_invariants(r)


def check_result_invariants(r):
    for a in (r.force, r.zero_direction, r.amplitude, r.scale, r.achieved):
        assert np.all(np.isfinite(a))
    assert np.all(r.force >= 0.0) and np.all(r.force <= F_MAX)
    assert np.all(r.amplitude >= 0.0) and np.all(r.amplitude <= 1.2)
    assert np.all(r.zero_direction > -np.pi) and np.all(r.zero_direction <= np.pi)
    assert np.all(r.scale > 0.0) and np.all(r.scale <= 1.0)
    for name in r.faulty:
        assert np.all(r.force[..., FIN_NAMES.index(name)] == 0.0)


@settings(max_examples=200, deadline=None)
@given(
    st.lists(st.floats(min_value=-1e6, max_value=1e6, allow_nan=False), min_size=6, max_size=6),
    st.sampled_from(FAULTS),
)
def test_property_any_finite_demand(tau, faulty):
    r = allocate(tau, faulty)
    check_result_invariants(r)
    tau = np.array(tau)
    np.testing.assert_allclose(r.achieved, r.scale * tau, atol=1e-9 * max(1.0, np.abs(tau).max()))


# ---------------------------------------------------------------------------- batch and API


def test_batch_shapes_match_single_calls():
    rng = np.random.default_rng(4)
    tau = rng.normal(size=(2, 3, 6)) * 20
    prev = rng.uniform(-3, 3, size=(2, 3, 4))
    for faulty in (None, "RL", ("RR", "FL")):
        r = allocate(tau, faulty, previous_zero_direction=prev)
        assert r.force.shape == (2, 3, 4) and r.saturated.shape == (2, 3) and r.achieved.shape == (2, 3, 6)
        for i, j in itertools.product(range(2), range(3)):
            s = allocate(tau[i, j], faulty, previous_zero_direction=prev[i, j])
            np.testing.assert_allclose(r.force[i, j], s.force, rtol=1e-15)
            np.testing.assert_allclose(r.zero_direction[i, j], s.zero_direction, rtol=1e-15)
            assert r.saturated[i, j] == s.saturated and math.isclose(r.scale[i, j], s.scale, rel_tol=1e-15)
    s = allocate(tau[0, 0])
    assert s.force.shape == (4,) and s.saturated.shape == () and bool(s.saturated) in (True, False)
    # previous directions broadcast against the batch
    r = allocate(np.zeros((5, 6)), previous_zero_direction=[1.0, 2.0, 3.0, -1.0])
    np.testing.assert_array_equal(r.zero_direction, np.tile([1.0, 2.0, 3.0, -1.0], (5, 1)))


def test_parameters_change_the_allocation():
    p = AllocationParams(psi_f=math.radians(40), m_phi=0.2, m_theta=0.3, m_psi=0.35)
    tau = np.array([3.0, 1.0, -2.0, 0.1, 0.2, -0.3])
    r = allocate(tau, params=p)
    np.testing.assert_allclose(eq5_literal(r.force, r.zero_direction, p), tau, atol=1e-12)
    assert np.max(np.abs(eq5_literal(r.force, r.zero_direction) - tau)) > 0.05


@pytest.mark.parametrize(
    "kwargs, words",
    [
        (dict(tau=[1, 2, 3]), ["tau", "(3,)"]),
        (dict(tau=[1, 2, 3, 4, 5, float("nan")]), ["tau", "nan"]),
        (dict(tau=np.zeros(6), faulty="XX"), ["XX", "FR"]),
        (dict(tau=np.zeros(6), faulty=("FR", "FR")), ["FR", "twice"]),
        (dict(tau=np.zeros(6), faulty=("FR", "RR", "RL")), ["3 fins", "at most 2"]),
        (dict(tau=np.zeros(6), method="magic"), ["method", "magic", "heaviside"]),
        (dict(tau=np.zeros(6), previous_zero_direction=[1, 2]), ["previous_zero_direction", "(2,)"]),
        (dict(tau=np.zeros(6), method="constrained", priorities=("heave", "warp")), ["warp", "surge"]),
        (dict(tau=np.zeros(6), method="constrained", priorities=("heave", "heave")), ["heave", "twice"]),
        (dict(tau=np.zeros(6), params=AllocationParams(psi_f=2.0)), ["psi_f", "2.0"]),
        (dict(tau=np.zeros(6), params=AllocationParams(m_psi=-1.0)), ["m_psi", "-1.0"]),
        (dict(tau=np.zeros(6), fin=FinParams(a_max=4.0)), ["a_max", "4.0"]),
    ],
)
def test_bad_input_raises_config_error(kwargs, words):
    with pytest.raises(ConfigError) as e:
        allocate(**kwargs)
    assert isinstance(e.value, ValueError)
    for w in words:
        assert w in str(e.value)


def test_reduced_inverse_and_thrust_errors():
    with pytest.raises(ConfigError, match="reduced_inverse"):
        reduced_inverse(None)
    with pytest.raises(ConfigError, match="finite"):
        amplitude_from_thrust(float("inf"))
    with pytest.raises(ConfigError, match="force"):
        wrench_from_fins([1, 2, 3], [0, 0, 0, 0])


# ---------------------------------------------------------------------------- two faulty fins


@pytest.mark.parametrize("pair", PAIRS)
def test_two_fault_meets_surge_heave_yaw_and_zeroes_both_fins(pair):
    idx = [FIN_NAMES.index(n) for n in pair]
    healthy = [i for i in range(4) if i not in idx]
    same_side = set(healthy) in ({0, 1}, {2, 3})
    rng = np.random.default_rng(7)
    tau = demands_within_limits(400, 8, faulty=pair)
    r = allocate(tau, pair)
    assert r.method == "two_fault" and r.faulty == pair and not r.saturated.any()
    assert np.all(r.force[:, idx] == 0.0) and np.all(r.amplitude[:, idx] == 0.0)
    err = np.abs(r.achieved - tau)
    assert err[:, 0].max() < 1e-9 and err[:, 2].max() < 1e-9  # surge, heave: always
    if same_side:
        # What is given up: the pair's surge fixes its yaw moment, N_n = -+X_n (right/left pair).
        sign = -1.0 if healthy == [0, 1] else 1.0
        tn = normalised_wrench(r.achieved)
        np.testing.assert_allclose(tn[:, 5], sign * tn[:, 0], atol=1e-9)
        assert err[:, 5].max() > 0.1
    else:
        assert err[:, 5].max() < 1e-9  # yaw met as well
        assert err[:, [1, 3, 4]].max() > 0.1  # sway / roll / pitch are what is given up
    # Demands the two fins can produce (B's remaining columns times random [H; V]) are met in full.
    keep = healthy + [i + 4 for i in healthy]
    hv = rng.uniform(-2.5, 2.5, size=(200, 4))
    tau_feasible = (hv @ allocation_matrix()[:, keep].T) * (normalised_wrench(np.ones(6)) ** -1)
    rf = allocate(tau_feasible, pair)
    np.testing.assert_allclose(rf.achieved, tau_feasible, atol=1e-9)


def test_two_fault_priorities_keyword():
    tau = np.array([2.0, 0.0, 1.0, 0.0, 0.0, 0.5])
    # FL and RL faulty: right pair. Default: surge is met, yaw given up.
    r = allocate(tau, ("RL", "FL"))
    assert abs(r.achieved[0] - 2.0) < 1e-12 and abs(r.achieved[5] - 0.5) > 0.1
    # Yaw first: yaw met, surge given up.
    r = allocate(tau, ("RL", "FL"), priorities=("yaw", "heave", "surge"))
    assert abs(r.achieved[5] - 0.5) < 1e-12 and abs(r.achieved[0] - 2.0) > 0.1
    assert DEFAULT_PRIORITIES["two_fault"][0] == ("surge",)


# ---------------------------------------------------------------------------- constrained


def test_constrained_equals_heaviside_when_not_saturated():
    tau = demands_within_limits(200, 9)
    rc = allocate(tau, method="constrained")
    rh = allocate(tau)
    assert rc.method == "constrained" and not rc.saturated.any()
    np.testing.assert_array_equal(rc.force, rh.force)
    np.testing.assert_array_equal(rc.zero_direction, rh.zero_direction)


def test_constrained_keeps_heave_and_yaw_before_surge():
    tau = np.array([[60.0, 0.0, 15.0, 0.0, 0.0, 1.2], [-45.0, 3.0, -10.0, 0.2, -0.1, -1.0]])
    rc = allocate(tau, method="constrained")
    rh = allocate(tau)
    assert rc.saturated.all() and rh.saturated.all()
    assert np.all(rc.force <= F_MAX) and np.all(rc.amplitude <= 1.2)
    # heave and yaw met in full (they alone are feasible); the common scale cuts them
    np.testing.assert_allclose(rc.achieved[:, [2, 5]], tau[:, [2, 5]], rtol=1e-8)
    assert np.all(np.abs(rh.achieved[:, 2]) < 0.6 * np.abs(tau[:, 2]))
    # surge is reduced but kept in its direction, and more of it than the common scale gives
    ratio = rc.achieved[:, 0] / tau[:, 0]
    assert np.all((ratio > rh.scale) & (ratio < 1.0))
    # the lowest level (sway, roll, pitch) gets no force left: produced as 0, not as garbage
    np.testing.assert_allclose(rc.achieved[:, [1, 3, 4]], 0.0, atol=1e-8)
    assert np.all((rc.scale > 0) & (rc.scale < 1))
    # surge first: surge met in full (feasible alone), heave cut
    tau_s = np.array([25.0, 0.0, 40.0, 0.0, 0.0, 1.2])
    rs = allocate(tau_s, method="constrained", priorities=("surge", ("heave", "yaw")))
    np.testing.assert_allclose(rs.achieved[0], 25.0, rtol=1e-8)
    assert 0.0 < rs.achieved[2] < 40.0 - 1.0
    np.testing.assert_allclose(rs.achieved[2] / 40.0, rs.achieved[5] / 1.2, rtol=1e-7)  # one level, one scale
    rd = allocate(tau_s, method="constrained")  # default: heave and yaw first
    assert rd.achieved[2] > rs.achieved[2] and rd.achieved[0] < 25.0 - 1.0


def test_constrained_uses_the_null_space_when_the_common_scale_would_saturate():
    """A demand that Heaviside + common scale cuts although the fins could give it."""
    tau = np.array([0.0, 0.0, 30.0, 0.0, 0.0, 3.6])  # heave plus yaw
    rh = allocate(tau)
    rc = allocate(tau, method="constrained")
    assert rh.saturated and not rc.saturated and rc.scale == 1.0
    np.testing.assert_allclose(rc.achieved, tau, atol=1e-7)
    assert rc.force.max() <= F_MAX


def test_constrained_extreme_demands_are_finite():
    rng = np.random.default_rng(12)
    tau = rng.choice(EXTREMES, size=(40, 6))
    r = allocate(tau, method="constrained", previous_zero_direction=np.full(4, -0.4))
    check_result_invariants(r)


def test_wrench_names_order():
    assert WRENCH_NAMES == ("surge", "sway", "heave", "roll", "pitch", "yaw")


def test_constrained_is_continuous_along_a_demand_sweep():
    """The final least-distance stage makes the solution unique, so it moves in proportion to
    the demand (halving the step halves the largest change) through saturation onsets."""
    def sweep(n):
        s = np.linspace(0.805, 0.83, n)
        tau = np.stack([60 * np.cos(2 * np.pi * s), 5 * np.sin(6 * s), 20 + 10 * np.sin(2 * np.pi * s),
                        0 * s, 0 * s, 2 * np.cos(4 * np.pi * s)], axis=1)  # fmt: skip
        r = allocate(tau, method="constrained")
        return r, np.abs(np.diff(r.force, axis=0)).max(), np.abs(np.diff(tau, axis=0)).max()

    r1, d1, step1 = sweep(40)
    r2, d2, step2 = sweep(79)
    assert r2.saturated.any() and not r2.saturated.all()  # the sweep crosses the onset
    assert d2 < 0.6 * d1
    assert d2 < 10.0 * step2
