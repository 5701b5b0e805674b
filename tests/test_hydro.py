"""core.hydro and core.paramsets: the derivations against published tables and their own invariants."""

import math

import numpy as np
import pytest

from ucat_twin.core import hydro
from ucat_twin.core import paramsets as ps

# Newman, Marine Hydrodynamics (1977), Table 4.2 (after Lamb sec. 373): prolate spheroid,
# length/diameter, k1 (axial), k2 (lateral), k' (rotation about a transverse axis).
NEWMAN_SPHEROID = [
    (2.00, 0.209, 0.702, 0.240),
    (2.99, 0.122, 0.803, 0.465),
    (3.99, 0.082, 0.860, 0.608),
    (4.99, 0.059, 0.895, 0.701),
    (6.01, 0.045, 0.918, 0.764),
    (6.97, 0.036, 0.933, 0.805),
    (8.01, 0.029, 0.945, 0.840),
    (9.97, 0.021, 0.960, 0.883),
]


@pytest.mark.parametrize("aspect, k1, k2, kr", NEWMAN_SPHEROID)
def test_prolate_spheroid_matches_newmans_table_within_1_percent(aspect, k1, k2, kr):
    c1, c2, cr = hydro.spheroid_coefficients(aspect)
    assert c1 == pytest.approx(k1, rel=0.01)
    assert c2 == pytest.approx(k2, rel=0.01)
    assert cr == pytest.approx(kr, rel=0.01)


def test_spheroid_1p5_lateral_and_axial():
    """At 1.5 the table prints k1 0.305, k2 0.621 (its k' 0.094 is a 3-digit rounding of 0.0951, checked
    against the closed-form prolate formula below)."""
    c1, c2, cr = hydro.spheroid_coefficients(1.5)
    assert c1 == pytest.approx(0.305, rel=0.01) and c2 == pytest.approx(0.621, rel=0.01)
    e = math.sqrt(1 - 1 / 1.5**2)
    l = math.log((1 + e) / (1 - e))
    a0 = 2 * (1 - e * e) / e**3 * (0.5 * l - e)
    b0 = 1 / (e * e) - (1 - e * e) / (2 * e**3) * l
    k = e**4 * (b0 - a0) / ((2 - e * e) * (2 * e * e - (2 - e * e) * (b0 - a0)))
    assert cr == pytest.approx(k, rel=1e-9)


def test_sphere_is_half_the_displaced_mass_and_has_no_added_inertia():
    r, rho = 0.2, 997.0
    m = hydro.ellipsoid_added_mass(r, r, r, rho)
    v = 4 / 3 * math.pi * r**3
    np.testing.assert_allclose(m[:3], 0.5 * rho * v, rtol=1e-12)
    np.testing.assert_allclose(m[3:], 0.0, atol=1e-15)


def test_disc_broadside_is_8_thirds_rho_r_cubed():
    r, rho = 0.1, 997.0
    m = hydro.ellipsoid_added_mass(r, r, r * 1e-7, rho)
    assert m[2] == pytest.approx(8 / 3 * rho * r**3, rel=1e-5)
    assert m[0] < 1e-6 and m[1] < 1e-6  # edgewise: none
    # rotation about a diameter: 16/45 rho r^5 (Lamb sec. 107)
    assert m[3] == pytest.approx(16 / 45 * rho * r**5, rel=1e-5)
    assert m[5] == pytest.approx(0.0, abs=1e-12)


@pytest.mark.parametrize("abc", [(0.28, 0.165, 0.10), (1.0, 0.5, 0.2), (0.3, 0.3, 0.1)])
def test_tuckerman_integrals_sum_to_2_and_order_with_the_axes(abc):
    al, be, ga = hydro.tuckerman(*abc)
    assert al + be + ga == pytest.approx(2.0, rel=1e-12)
    # the shortest axis has the largest integral
    assert (al <= be + 1e-15) == (abc[0] >= abc[1])


def test_tuckerman_integral_is_the_quadrature():
    from scipy import integrate

    a, b, c = 0.28, 0.165, 0.10

    def f(l, p):
        return a * b * c / ((p * p + l) * math.sqrt((a * a + l) * (b * b + l) * (c * c + l)))

    for p, val in zip((a, b, c), hydro.tuckerman(a, b, c)):
        q, _ = integrate.quad(f, 0, np.inf, args=(p,), limit=200)
        assert val == pytest.approx(q, rel=1e-8)


def test_triaxial_is_symmetric_under_relabelling():
    m = hydro.ellipsoid_added_mass(0.28, 0.165, 0.10)
    p = hydro.ellipsoid_added_mass(0.165, 0.10, 0.28)  # x<-y, y<-z, z<-x
    np.testing.assert_allclose([m[1], m[2], m[0], m[4], m[5], m[3]], p, rtol=1e-12)


def test_dnv_plate_coefficient_and_the_blade():
    assert hydro.plate_added_mass_coefficient(1.0, 1.0) == pytest.approx(0.579)
    assert hydro.plate_added_mass_coefficient(0.2, 0.1) == pytest.approx(0.757)
    ca = hydro.plate_added_mass_coefficient(0.18, 0.10)  # b/a = 1.8
    assert 0.704 < ca < 0.757
    m = hydro.plate_added_mass(0.18, 0.10)
    assert m == pytest.approx(ca * 997 * math.pi / 4 * 0.1**2 * 0.18)
    # below the 2-D strip value rho pi (c/2)^2 s by exactly C_A
    assert m / (997 * math.pi * 0.05**2 * 0.18) == pytest.approx(ca)


def test_rotational_drag_strip_theory_of_a_flat_plate_limit():
    """A long thin ellipsoid's yaw drag against the closed form 1/2 rho C_D int 2c sqrt(1-x^2/a^2) |x|^3 dx
    = 1/2 rho C_D 2c * 2 * a^4 * 2/15."""
    a, b, c, cd, rho = 0.5, 0.1, 0.05, 1.0, 1000.0
    _, _, n = hydro.ellipsoid_rotational_drag(a, b, c, (1.0, cd, 1.0), rho)
    assert n == pytest.approx(0.5 * rho * cd * 2 * c * 2 * a**4 * 2 / 15, rel=1e-8)


# ------------------------------------------------------------------------------ parameter sets
def test_derived_added_mass_is_hull_plus_blades():
    p = ps.parameter_set("derived")
    am = ps.derived_added_mass(p.fin)
    np.testing.assert_allclose(p.hull.added_mass, am["total"])
    np.testing.assert_allclose(am["hull"], hydro.ellipsoid_added_mass(*ps.HULL_SEMI_AXES), rtol=1e-12)
    # four horizontal blades: heave += 4 m_n, no surge/sway/yaw share at rest
    assert am["blades"][2] == pytest.approx(4 * float(am["blade_normal"]))
    np.testing.assert_allclose(am["blades"][[0, 1, 5]], 0.0, atol=1e-12)
    assert 3.0 < p.hull.added_mass[0] < 4.0 and 25 < p.hull.added_mass[2] < 28  # first-principles estimate (4, 9, 26)


def test_fluid_ellipsoid_realises_the_drag_targets():
    p = ps.parameter_set("derived")
    d = ps.fluid_drag_of(p.hull)
    np.testing.assert_allclose(d, ps.derived_drag(), rtol=1e-12)
    assert d[0] == pytest.approx(0.5 * 997 * ps.CD_SURGE * math.pi * 0.165 * 0.10)


def test_lab_sim_set_is_todays_values():
    from ucat_twin.core.params import FinParams, HullParams

    p = ps.parameter_set("lab_sim")
    assert p.hull == HullParams() and p.fin == FinParams()
    # varying within range and back to nominal is identical up to round-off
    q = ps.vary("lab_sim", drag_surge=p.uncertain["drag_surge"].nominal)
    np.testing.assert_allclose(q.hull.fluid_semi_axes, HullParams().fluid_semi_axes, rtol=1e-12)
    np.testing.assert_allclose(q.hull.fluid_coef, HullParams().fluid_coef, rtol=1e-12)


def test_blade_coefficients_are_a_normal_force_plate():
    p = ps.parameter_set("derived")
    cb, cs, ca, ck, cm = p.fin.fluid_coef
    assert ck <= cb and ck == cb and cm == 0.0
    # C_blunt rho A_ell = 1/2 rho C_N A_rect
    assert cb * math.pi * 0.05 * 0.09 == pytest.approx(0.5 * ps.BLADE_CN * 0.18 * 0.10)


def test_every_uncertain_value_has_a_range_and_a_reason():
    for name in ps.PARAMETER_SETS:
        p = ps.parameter_set(name)
        assert len(p.uncertain) == 14
        for u in p.uncertain.values():
            assert u.low <= u.nominal <= u.high and u.low < u.high, u
            assert len(u.reason) > 20 and u.unit


def test_vary_and_scaled_change_the_plant_and_check_the_range():
    p = ps.scaled("derived", added_mass_heave=1.2, drag_surge=2.0, cob_height=1.5)
    n = ps.parameter_set("derived")
    assert p.hull.added_mass[2] == pytest.approx(1.2 * n.hull.added_mass[2])
    assert ps.fluid_drag_of(p.hull)[0] == pytest.approx(2 * ps.fluid_drag_of(n.hull)[0])
    assert ps.fluid_drag_of(p.hull)[1] == pytest.approx(ps.fluid_drag_of(n.hull)[1])
    assert p.hull.bg == pytest.approx(0.03)
    q = ps.vary("derived", blade_cn=2.0)
    assert q.fin.fluid_coef[0] == pytest.approx(n.fin.fluid_coef[0] * 2.0 / 1.18)
    with pytest.raises(ValueError, match="blade_cn=5.*allowed: 0.6 to 2.4"):
        ps.vary("derived", blade_cn=5.0)
    with pytest.raises(ValueError, match="'thrust'.*allowed"):
        ps.vary("derived", thrust=1.0)
    with pytest.raises(ValueError, match="'nope'.*allowed: derived, lab_sim"):
        ps.parameter_set("nope")


def test_known_elliprd_values_are_scipys_bit_for_bit():
    from scipy import special

    a, b, c = ps.HULL_SEMI_AXES
    triples = {(b * b, c * c, a * a), (a * a, c * c, b * b), (a * a, b * b, c * c)}
    assert set(hydro._ELLIPRD_KNOWN) == triples  # the derived hull's, squared as tuckerman squares them
    for args, value in hydro._ELLIPRD_KNOWN.items():
        assert value == float(special.elliprd(*args)) and hydro.elliprd(*args) == value
    assert hydro.elliprd(1.0, 2.0, 3.0) == float(special.elliprd(1.0, 2.0, 3.0))  # any other: SciPy's
