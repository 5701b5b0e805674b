"""Hydrodynamic parameters derived from the robot's geometry (pure arithmetic, no MuJoCo).

Everything here is a formula with a cited coefficient; :mod:`ucat_twin.core.paramsets` turns the
results into the ``derived`` parameter set. Body frame: Fossen (x forward, y starboard, z down).

Potential-flow added mass of an ellipsoid (semi-axes a, b, c along x, y, z), Lamb, *Hydrodynamics*
(6th ed., 1932) sec. 114 and 373; Newman, *Marine Hydrodynamics* (1977) sec. 4.15 and Table 4.2
(the coefficients k1, k2, k' of a prolate spheroid). With Tuckerman's integrals

    alpha0 = a b c  int_0^inf dl / ((a^2 + l) D(l)),   D(l) = sqrt((a^2 + l)(b^2 + l)(c^2 + l)),

and beta0, gamma0 alike with b^2, c^2 in the first factor (alpha0 + beta0 + gamma0 = 2), written
as Carlson's symmetric elliptic integral R_D (``scipy.special.elliprd``, exact and fast):

    alpha0 = (2/3) a b c R_D(b^2, c^2, a^2),

the added masses and inertias are (V = 4/3 pi a b c the displaced volume):

    m_11 = alpha0 / (2 - alpha0) rho V                                               (translation x)
    I_44 = rho V / 5 (b^2 - c^2)^2 (gamma0 - beta0) / (2 (b^2 - c^2) + (b^2 + c^2)(beta0 - gamma0))

and cyclically for y, z and the other two rotations. A sphere gives m = rho V / 2, a flat circular
disc of radius r broadside 8/3 rho r^3 (the limit c -> 0), tests/test_hydro.py checks both and
Newman's table.

Flat blades (rectangular plates, span s, chord c): 3-D added mass normal to the plate
m_n = C_A rho pi/4 c^2 s with C_A from DNV-RP-C205 (2010) Table D-2 (rectangular plates, b/a =
span/chord, interpolated linearly), i.e. the 2-D strip value rho pi (c/2)^2 per unit span times
the 3-D reduction C_A. No added mass in the plate's plane (zero thickness). The blade's added
inertia about its hinge axis (distance d from the hinge to mid-chord) by strip theory with the same
3-D reduction: C_A rho pi c^2/4 s (d^2 + c^2/32).

Quadratic drag: F = 1/2 rho C_D A |v| v on a projected area A; rotational drag by strip theory,
N = 1/2 rho C_D  int h(x) |x|^3 dx  (h the local projected height), i.e. each strip of the hull
sees the local velocity x r of the rotation.
"""

from __future__ import annotations

import math

import numpy as np

_ELLIPRD_KNOWN: dict[tuple[float, float, float], float] = {
    (float.fromhex(x), float.fromhex(y), float.fromhex(z)): float.fromhex(v)
    for x, y, z, v in (
        ("0x1.be0ded288ce71p-6", "0x1.47ae147ae147cp-7", "0x1.41205bc01a36fp-4", "0x1.91a19f985d7c9p+6"),
        ("0x1.41205bc01a36fp-4", "0x1.47ae147ae147cp-7", "0x1.be0ded288ce71p-6", "0x1.90bcd8a6af500p+7"),
        ("0x1.41205bc01a36fp-4", "0x1.be0ded288ce71p-6", "0x1.47ae147ae147cp-7", "0x1.5c92efee765fdp+8"),
    )
}
"""``scipy.special.elliprd`` at the three argument triples of the ``derived`` plant's hull
(paramsets.HULL_SEMI_AXES, squared), exact (hexadecimal floats): every run builds that plant, and
importing scipy.special costs a run a tenth of a second or more. tests/test_hydro.py checks each
value against SciPy bit for bit; any other argument is SciPy's."""


def elliprd(x: float, y: float, z: float) -> float:
    """Carlson's symmetric elliptic integral R_D(x, y, z): ``scipy.special.elliprd`` (imported
    only for arguments outside :data:`_ELLIPRD_KNOWN`)."""
    known = _ELLIPRD_KNOWN.get((x, y, z))
    if known is not None:
        return known
    from scipy import special

    return float(special.elliprd(x, y, z))

from ucat_twin.core.errors import ConfigError

# DNV-RP-C205 (2010), Appendix D, Table D-2: added mass of rectangular plates normal to the plate,
# C_A for b/a (long side over short side), reference volume V_R = pi/4 a^2 b.
DNV_PLATE_RATIO: tuple[float, ...] = (1.00, 1.25, 1.50, 1.59, 2.00, 2.50, 3.00, 4.00, 5.00, 6.25, 8.00, 10.00)
DNV_PLATE_CA: tuple[float, ...] = (0.579, 0.642, 0.690, 0.704, 0.757, 0.801, 0.830, 0.872, 0.897, 0.917, 0.934, 0.947)


def tuckerman(a: float, b: float, c: float) -> tuple[float, float, float]:
    """Tuckerman's integrals (alpha0, beta0, gamma0) of the ellipsoid with semi-axes a, b, c (m).

    alpha0 = a b c int_0^inf dl / ((a^2 + l) sqrt((a^2 + l)(b^2 + l)(c^2 + l))) = (2/3) a b c
    R_D(b^2, c^2, a^2) (Carlson's R_D; Lamb sec. 114)."""
    for name, v in (("a", a), ("b", b), ("c", c)):
        if not (math.isfinite(v) and v > 0):
            raise ConfigError(f"semi-axis {name}={v!r} m is invalid; allowed: a finite number > 0")
    a2, b2, c2 = a * a, b * b, c * c
    k = 2.0 / 3.0 * a * b * c
    return (
        float(k * elliprd(b2, c2, a2)),
        float(k * elliprd(a2, c2, b2)),
        float(k * elliprd(a2, b2, c2)),
    )


def _rot(p2: float, q2: float, bp: float, bq: float) -> float:
    """Lamb's rotational factor (p^2 - q^2)^2 (bq - bp) / (2 (p^2 - q^2) + (p^2 + q^2)(bp - bq)), i.e. the
    added inertia about the third axis / (rho V / 5), for the two other semi-axes p, q and their
    Tuckerman integrals bp, bq; 0 when p = q (a body of revolution about that axis)."""
    d = p2 - q2
    if d == 0.0:
        return 0.0
    den = 2.0 * d + (p2 + q2) * (bp - bq)
    return d * d * (bq - bp) / den


def ellipsoid_added_mass(a: float, b: float, c: float, rho: float = 997.0) -> tuple[float, ...]:
    """Potential-flow added mass of an ellipsoid, body axes along its semi-axes a, b, c (m):
    (m11, m22, m33) kg and (I44, I55, I66) kg m^2 about x, y, z through its centre (Lamb sec. 373).
    The off-diagonal terms vanish by symmetry."""
    al, be, ga = tuckerman(a, b, c)
    v = 4.0 / 3.0 * math.pi * a * b * c
    rv = rho * v
    return (
        al / (2.0 - al) * rv,
        be / (2.0 - be) * rv,
        ga / (2.0 - ga) * rv,
        rv / 5.0 * _rot(b * b, c * c, be, ga),
        rv / 5.0 * _rot(c * c, a * a, ga, al),
        rv / 5.0 * _rot(a * a, b * b, al, be),
    )


def spheroid_coefficients(aspect: float) -> tuple[float, float, float]:
    """Newman's k1, k2, k' of a prolate spheroid with length/diameter ``aspect`` (>= 1): the axial and
    lateral added mass over rho V, and the added inertia about a transverse axis over the
    spheroid's own (solid, density rho) moment of inertia rho V (a^2 + b^2) / 5 (Newman Table 4.2)."""
    if not (math.isfinite(aspect) and aspect >= 1.0):
        raise ConfigError(f"aspect={aspect!r} is invalid; allowed: a finite number >= 1")
    a, b = float(aspect), 1.0
    m11, m22, _, _, i55, _ = ellipsoid_added_mass(a, b, b, rho=1.0)
    v = 4.0 / 3.0 * math.pi * a * b * b
    return m11 / v, m22 / v, i55 / (v * (a * a + b * b) / 5.0)


def plate_added_mass_coefficient(span: float, chord: float) -> float:
    """-, C_A of a rectangular plate moving normal to itself (DNV-RP-C205 Table D-2, linear in b/a
    between the table's rows; b/a beyond 10 takes the last row)."""
    if not (math.isfinite(span) and math.isfinite(chord) and span > 0 and chord > 0):
        raise ConfigError(f"plate span={span!r}, chord={chord!r} m are invalid; allowed: finite numbers > 0")
    ratio = max(span, chord) / min(span, chord)
    return float(np.interp(ratio, DNV_PLATE_RATIO, DNV_PLATE_CA))


def plate_added_mass(span: float, chord: float, rho: float = 997.0) -> float:
    """kg, added mass of a rectangular plate normal to itself: C_A rho pi/4 a^2 b (a the short side,
    b the long side; DNV-RP-C205 Table D-2)."""
    a, b = min(span, chord), max(span, chord)
    return plate_added_mass_coefficient(span, chord) * rho * math.pi / 4.0 * a * a * b


def blade_hinge_added_inertia(span: float, chord: float, r_c: float, rho: float = 997.0) -> float:
    """kg m^2, added inertia of a blade flapping about its hinge (the axis along the span at
    distance r_c from mid-chord): strip theory rho pi c^2/4 (r_c^2 + c^2/32) per unit span (Newman
    sec. 4.13, a 2-D plate about an axis off its centre), times span and the 3-D reduction C_A."""
    ca = plate_added_mass_coefficient(span, chord)
    return ca * rho * math.pi * chord**2 / 4.0 * (r_c**2 + chord**2 / 32.0) * span


def blade_rest_share(
    centroids: np.ndarray, normals: np.ndarray, m_n: float, span_axes: np.ndarray, span: float, chord: float,
    ca: float, rho: float = 997.0,
) -> np.ndarray:
    """(6,) the blades' share in the hull's diagonal added mass (kg, kg m^2, body frame about the centre
    of gravity) with the fins at rest: each blade is a plate with added mass m_n along its normal n
    only, at its centroid p, so a body motion (v, w) moves it normally at n . (v + w x p):
    M_A += m_n g g^T with g = (n, p x n). Plus each plate's own rotational added inertia about its
    centroid: rotation about its span axis, strips of the chord, C_A rho pi c^4/128 s; about its
    chord axis, strips of the span, C_A rho pi c^2/4 s^3/12. Only the diagonal is returned (the
    four blades' symmetric placement cancels the off-diagonal terms of the rest pose)."""
    out = np.zeros(6)
    i_span = ca * rho * math.pi * chord**4 / 128.0 * span
    i_chord = ca * rho * math.pi * chord**2 / 4.0 * span**3 / 12.0
    for p, n, s_ax in zip(np.asarray(centroids, float), np.asarray(normals, float), np.asarray(span_axes, float)):
        g = np.concatenate([n, np.cross(p, n)])
        out += m_n * g * g
        c_ax = np.cross(s_ax, n)  # chord direction
        out[3:] += i_span * s_ax**2 + i_chord * c_ax**2
    return out


def ellipsoid_areas(a: float, b: float, c: float) -> tuple[float, float, float]:
    """m^2, projected areas of an ellipsoid normal to x, y, z: pi b c, pi a c, pi a b."""
    return math.pi * b * c, math.pi * a * c, math.pi * a * b


def quadratic_drag(c_d: float, area: float, rho: float = 997.0) -> float:
    """N/(m/s)^2, the coefficient of F = d2 |v| v for drag coefficient C_D on projected area A:
    d2 = 1/2 rho C_D A (the drag equation, Hoerner, *Fluid-Dynamic Drag*, 1965, ch. 1)."""
    return 0.5 * rho * c_d * area


def ellipsoid_rotational_drag(a: float, b: float, c: float, c_d: tuple[float, float, float],
                              rho: float = 997.0) -> tuple[float, float, float]:
    """N m/(rad/s)^2, strip-theory quadratic rotational drag (K_pp, M_qq, N_rr) of an ellipsoid,
    each strip normal to the rotation with its local projected width, drag coefficient of that
    direction (c_d = C_D for flow along x, y, z):

    roll  (strips along y, flow along z):  1/2 rho C_Dz int 2a sqrt(1 - y^2/b^2) |y|^3 dy
    pitch (strips along x, flow along z):  1/2 rho C_Dz int 2b sqrt(1 - x^2/a^2) |x|^3 dx
    yaw   (strips along x, flow along y):  1/2 rho C_Dy int 2c sqrt(1 - x^2/a^2) |x|^3 dx

    (the roll flow along y over the height is left out: the body is flat, c < b)."""

    def strip(width: float, half: float, cd: float) -> float:
        # 2 int_0^h 2 w sqrt(1 - s^2/h^2) s^3 ds = 4 w h^4 int_0^1 sqrt(1 - t^2) t^3 dt = 4 w h^4 (2/15)
        return 0.5 * rho * cd * 4.0 * width * half**4 * 2.0 / 15.0

    return strip(a, b, c_d[2]), strip(b, a, c_d[2]), strip(c, a, c_d[1])


__all__ = [
    "DNV_PLATE_RATIO",
    "DNV_PLATE_CA",
    "tuckerman",
    "elliprd",
    "ellipsoid_added_mass",
    "spheroid_coefficients",
    "plate_added_mass_coefficient",
    "plate_added_mass",
    "blade_hinge_added_inertia",
    "blade_rest_share",
    "ellipsoid_areas",
    "quadratic_drag",
    "ellipsoid_rotational_drag",
]
