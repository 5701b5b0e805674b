"""Effective damping of the twin with the fins flapping, and the Routh test of Eq. 42's PID loops
(ucat_twin.app.identify; docs/model.md, "The PID's Routh condition on both plants")."""

from __future__ import annotations

import math

import numpy as np
import pytest

from ucat_twin.core.errors import ConfigError
from ucat_twin.app.identify import (
    DampingFit,
    effective_damping,
    effective_inertia,
    routh_margins,
    towed_damping,
)
from ucat_twin.core.params import FinParams, HullParams, WaterParams, replace

HULL = HullParams()
FIN = FinParams()
RHO = WaterParams().density


def blade_heave_damping(amplitude: float) -> float:
    """Linear heave damping of four blades from MuJoCo's blunt drag alone, F = -rho C A |V| V on a
    blade whose centre sweeps along its normal at U = phi' r_c: a heave inflow w adds w cos(phi)
    along the normal and w sin(phi) in the plane, so d(|V| V)_z / dw = |U| (1 + cos^2 phi), and
    d = 4 rho C_blunt A_blade <|U| (1 + cos^2 phi)> over a cycle (A_blade = pi chord span / 4, the
    blade ellipsoid's normal projection). Kutta lift (not in this estimate) lowers it at large A."""
    wt = np.linspace(0.0, 2.0 * math.pi, 2001)[:-1]
    phi = amplitude * np.sin(wt)
    u = np.abs(amplitude * FIN.omega * np.cos(wt)) * FIN.r_c
    area = math.pi * FIN.blade_chord * FIN.blade_span / 4.0
    return 4.0 * RHO * FIN.fluid_coef[0] * area * float(np.mean(u * (1.0 + np.cos(phi) ** 2)))


def test_idle_fins_give_the_reference_quadratic_surge_damping():
    """A = 0: the hull calibration's 56 |u| u within 15 % and no linear part: |d| v stays below 10 %
    of the quadratic force at the slowest point (measured: d2 = 55.96, d = 0.006)."""
    fit = effective_damping("surge", 0.0, forces=(0.5, 1.0, -0.5, -1.0))
    v_min = np.abs(fit.points[:, 1]).min()
    assert fit.quadratic == pytest.approx(HULL.quadratic_damping[0], rel=0.15)
    assert abs(fit.linear) < 0.1 * fit.quadratic * v_min
    assert fit.max_change < 1e-3  # settled
    assert fit.max_tilt < 1e-6  # level
    assert fit.residual < 0.01  # purely quadratic
    # steady state is a balance of the applied force: the points are odd in the force
    assert fit.points[0, 1] == pytest.approx(-fit.points[2, 1], rel=1e-6)


def test_flapping_gives_negative_linear_surge_damping_from_kutta_lift():
    """A = 0.8: in surge the inflow lies nearly in the blade planes; MuJoCo's Kutta lift on a plate
    flapping in a stream gives thrust along the motion (measured d = -3.7 N s/m towed near 0), and
    without the lift the blunt drag of the sweeping blades makes d clearly positive (+27). Both
    are bounded by the blades' own scale: 4 rho (C_blunt + C_Kutta) A_blade <|U_blade|>."""
    speeds = (0.0025, 0.005, 0.01)
    fit = towed_damping("surge", 0.8, speeds=speeds, settle_s=15.0, average_s=2.0)
    no_lift = towed_damping("surge", 0.8, speeds=speeds, settle_s=15.0, average_s=2.0,
                            fin=replace(FIN, fluid_coef=FIN.fluid_coef[:3] + (0.0,) + FIN.fluid_coef[4:]))
    area = math.pi * FIN.blade_chord * FIN.blade_span / 4.0
    bound = 4.0 * RHO * (FIN.fluid_coef[0] + FIN.fluid_coef[3]) * area * (2 / math.pi) * 0.8 * FIN.omega * FIN.r_c
    assert -bound < fit.linear < -1.0
    assert 10.0 < no_lift.linear < bound
    # Table 4's surge PID needs d > 8.0 N s/m (m = 59 kg): with the lift it is far from it
    assert not routh_margins([fit])[0]["stable"]


def test_flapping_self_propels_in_surge_under_a_vanishing_force():
    """The free-running side of the same fact: with d < 0 the rest state is unstable, so 2 mN takes
    the robot to the self-propelled branch, several times faster than the idle hull's
    sqrt(F / 56) = 6 mm/s (measured 19 mm/s at A = 0.8; 4 mm/s at A = 0, not settled yet)."""
    f = 0.002
    fit = effective_damping("surge", 0.8, forces=(f, 4 * f), settle_s=120.0, average_s=1.0)
    assert fit.points[0, 1] > 2.5 * math.sqrt(f / HULL.quadratic_damping[0])


def test_flapping_adds_the_blunt_drag_linear_heave_damping():
    """A = 0.4: the blades sweep up and down, so heave inflow adds to their normal velocity and the
    blunt drag, linearised about the sweep, gives d = 4 rho C A <|U| (1 + cos^2 phi)> (21.1 N s/m;
    measured 20.9). Well above Table 4's heave requirement of 17.6 N s/m (m = 168 kg)."""
    fit = towed_damping("heave", 0.4, speeds=(0.0025, 0.005, 0.01), settle_s=10.0, average_s=2.0)
    est = blade_heave_damping(0.4)
    assert fit.linear == pytest.approx(est, rel=0.15)
    assert routh_margins([fit])[0]["stable"]


def hand_fit(axis: str, d: float) -> DampingFit:
    return DampingFit(axis, 0.8, d, 0.0, np.zeros((0, 2)))


@pytest.mark.parametrize(
    "axis, d, lhs, rhs, stable",
    [
        # surge: m = 19 + 40 = 59, Kp 1.15, Kd 1.2, Ki 0.18 -> rhs 10.62, d_required 8.035
        ("surge", 10.0, 11.2 * 1.15, 10.62, True),
        ("surge", 7.0, 8.2 * 1.15, 10.62, False),
        ("surge", -2.0, -0.8 * 1.15, 10.62, False),
        # heave: m = 19 + 149 = 168, Kp 6.2, Kd 1.4, Ki 0.7 -> rhs 117.6, d_required 17.568
        ("heave", 20.0, 21.4 * 6.2, 117.6, True),
        ("heave", 17.0, 18.4 * 6.2, 117.6, False),
        # yaw: m = 0.5115 + 2.306 = 2.8175, Kp 0.35, Kd 1.5, Ki 0.8 -> rhs 2.254, d_required 4.94
        ("yaw", 5.0, 6.5 * 0.35, 2.254, True),
        ("yaw", 4.9, 6.4 * 0.35, 2.254, False),
        ("yaw", 0.0, 1.5 * 0.35, 2.254, False),
    ],
)
def test_routh_margins_on_hand_made_fits(axis, d, lhs, rhs, stable):
    (row,) = routh_margins([hand_fit(axis, d)])
    assert row["axis"] == axis and row["d"] == d
    assert row["lhs"] == pytest.approx(lhs, rel=1e-12)
    assert row["rhs"] == pytest.approx(rhs, rel=1e-12)
    assert row["stable"] is stable
    assert (d > row["d_required"]) is stable


def test_routh_without_added_mass_yaw_is_stable_with_zero_damping():
    """The notes' remark: with the rigid inertia alone (0.5115) the yaw PID is stable with d = 0:
    1.5 x 0.35 = 0.525 > 0.5115 x 0.8 = 0.4092."""
    hull = replace(HULL, added_mass=HULL.added_mass[:5] + (0.0,))
    (row,) = routh_margins([hand_fit("yaw", 0.0)], hull=hull)
    assert row["m"] == pytest.approx(0.5115)
    assert row["stable"] is True


def test_effective_inertia_includes_added_mass():
    assert effective_inertia("surge") == pytest.approx(59.0)
    assert effective_inertia("heave") == pytest.approx(168.0)
    assert effective_inertia("yaw") == pytest.approx(2.8175)


@pytest.mark.parametrize(
    "kwargs, words",
    [
        (dict(axis="sway", amplitude=0.4), "axis='sway'"),
        (dict(axis="surge", amplitude=1.5), "amplitude=1.5 rad"),
        (dict(axis="surge", amplitude=0.4, forces=(0.5, -0.5)), "fewer than two distinct magnitudes"),
        (dict(axis="surge", amplitude=0.4, forces=(0.5, 0.0)), "forces=(0.5, 0.0)"),
        (dict(axis="surge", amplitude=0.4, average_s=0.7), "average_s=0.7 s"),
        (dict(axis="surge", amplitude=0.4, settle_s=-1.0), "settle_s=-1.0 s"),
    ],
)
def test_bad_input_is_refused_with_its_name(kwargs, words):
    with pytest.raises(ConfigError, match=words.replace("(", r"\(").replace(")", r"\)").replace(".", r"\.")):
        effective_damping(**kwargs)


def test_routh_refuses_what_is_not_a_fit():
    with pytest.raises(ConfigError, match="allowed: DampingFit"):
        routh_margins([{"axis": "surge", "linear": 1.0}])
