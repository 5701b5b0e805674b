"""Named plant parameter sets: ``derived`` (the default plant) and ``lab_sim`` (the first landing's).

A :class:`ParameterSet` is data: the twin's :class:`HullParams` and :class:`FinParams`, a source per
value, and an uncertainty range per uncertain value (:class:`Uncertain`, with its reason), which
sensitivity studies and campaigns sample through :func:`vary` (set physical values) or
:func:`scaled` (multiply nominal values); both validate against the range.

``derived`` computes every hydrodynamic number from the robot's geometry through
:mod:`ucat_twin.core.hydro` (cited coefficients below); nothing in it was chosen by looking at a
closed-loop result. ``lab_sim`` is the Lab sim's added mass and the first landing's calibrated
fluid ellipsoid, blade coefficients and hinge placement: the field defaults of HullParams and
FinParams. The controller's model (:func:`ucat_twin.control.nominal_model.controller_model`) is a
set's nominal hull values: by default the plant's own set, never a varied instance.

MuJoCo's ellipsoid fluid model has one blunt-drag coefficient per geom and sets the projected area
from the ellipsoid's semi-axes, F = C_blunt rho A(v) |v| v (no 1/2). The hull's quadratic drag
targets d2 = (X_uu, Y_vv, Z_ww) are therefore realised by a *fluid ellipsoid* (not the visual
hull) whose semi-axes solve rho C_blunt pi (b c, a c, a b) = d2 (:func:`fluid_ellipsoid`), and the
yaw target N_rr by its angular-drag coefficient, C_ang rho I_D,zz = N_rr with MuJoCo's
I_D,zz = 8 pi / 15 r_z max(r_x, r_y)^4 (roll and pitch then follow from the same coefficient).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field, replace
from typing import Callable, Mapping

import numpy as np

from ucat_twin.core import hydro
from ucat_twin.core.params import FinParams, HullParams, WaterParams

PARAMETER_SETS: tuple[str, ...] = ("derived", "lab_sim")
"""Names of the plant parameter sets; the first is the default (scenario ``[model] parameters``)."""
DEFAULT_SET = "derived"

HULL_SEMI_AXES: tuple[float, float, float] = (0.28, 0.165, 0.10)
"""m, semi-axes of the hull ellipsoid (body x, y, z): the visual hull of models/ucat.xml, the Lab
sim's 0.56 x 0.33 x 0.20 m envelope (displaces 19.3 kg of water: the robot is about neutral)."""

HULL_FLUID_C_BLUNT = 0.5
"""-, MuJoCo blunt-drag coefficient of the derived hull fluid ellipsoid (a scale only: the
semi-axes are solved for the drag targets with it, :func:`fluid_ellipsoid`)."""

# --- cited coefficients of the derived set (each varied in its uncertainty range) -------------
CD_SURGE = 0.5
"""-, hull drag coefficient, flow along x, on the frontal area pi b c (Hoerner, Fluid-Dynamic Drag
1965, ch. 3: a sphere 0.47 and a blunt 2:1 ellipsoid 0.2-0.5 at the subcritical Re ~ 6e4 of the
paper's speeds; the appendages (camera dome, fin motor housings) put U-CAT at the blunt end)."""
CD_SWAY = 0.8
"""-, hull drag coefficient, flow along y, on the side area pi a c (Hoerner ch. 3: an elongated
body in cross flow 0.6-1.0, between a 3-D ellipsoid and the 2-D cylinder's 1.2)."""
CD_HEAVE = 1.0
"""-, hull drag coefficient, flow along z, on the top area pi a b (Hoerner ch. 3: the flat hull,
c/b = 0.6, broadside; a circular disc 1.17, an oblate 2:1 ellipsoid about 0.8)."""
BLADE_CN = 1.18
"""-, normal-force coefficient of a blade, 1/2 rho C_N A v_n^2 on its 0.18 x 0.10 m rectangle
(Hoerner ch. 3, Fig. 3-17: rectangular plates of aspect ratio 1-2 normal to the flow, 1.16-1.2;
at the flapping blade's angle of attack near 90 degrees the flow is separated)."""
BLADE_CF = 0.0042
"""-, skin-friction coefficient of a blade face (Blasius, 1.328 / sqrt(Re) at Re = U c / nu =
1e5: U ~ r_c omega A = 1 m/s, c = 0.1 m): MuJoCo's slender drag of flow in the blade's plane."""
KINEMATIC_VISCOSITY = 0.89e-6
"""m^2/s, water at 25 C (the Reynolds numbers above)."""


@dataclass(frozen=True)
class Uncertain:
    """One uncertain value of a set: nominal and range in its unit, and why it is uncertain."""

    name: str
    nominal: float
    low: float
    high: float
    unit: str
    reason: str


@dataclass(frozen=True)
class ParameterSet:
    """A named plant: the twin's parameters, a source per value, and the uncertain values."""

    name: str
    description: str
    hull: HullParams
    fin: FinParams
    sources: Mapping[str, str]
    uncertain: Mapping[str, Uncertain]
    values: Mapping[str, float] = field(default_factory=dict)
    """The uncertain values this instance was built with (nominal unless varied)."""


# ------------------------------------------------------------------------------ fluid mapping
def fluid_ellipsoid(d2: tuple[float, float, float], n_rr: float, c_blunt: float = HULL_FLUID_C_BLUNT,
                    rho: float = 997.0) -> tuple[tuple[float, float, float], float]:
    """Semi-axes (a, b, c) m of the MuJoCo fluid ellipsoid and its angular-drag coefficient that give
    the quadratic drag d2 = (X_uu, Y_vv, Z_ww) N/(m/s)^2 and N_rr N m/(rad/s)^2 (module docstring):
    b c = d2_x / (pi rho C), a c = d2_y / (pi rho C), a b = d2_z / (pi rho C)."""
    px, py, pz = (d / (math.pi * rho * c_blunt) for d in d2)
    abc = math.sqrt(px * py * pz)
    a, b, c = abc / px, abc / py, abc / pz
    i_zz = 8.0 * math.pi / 15.0 * c * max(a, b) ** 4
    return (a, b, c), n_rr / (rho * i_zz)


def fluid_drag_of(hull: HullParams, rho: float = 997.0) -> tuple[float, float, float, float]:
    """(X_uu, Y_vv, Z_ww, N_rr) that the hull's fluid ellipsoid gives on its own (blades excluded)."""
    a, b, c = hull.fluid_semi_axes
    cb, c_ang = hull.fluid_coef[0], hull.fluid_coef[2]
    i_zz = 8.0 * math.pi / 15.0 * c * max(a, b) ** 4
    return (rho * cb * math.pi * b * c, rho * cb * math.pi * a * c, rho * cb * math.pi * a * b,
            c_ang * rho * i_zz)


def _blade_ellipse_area(fin: FinParams) -> float:
    return math.pi * fin.blade_chord / 2.0 * fin.blade_span / 2.0


def blade_fluid_coef(fin: FinParams, c_n: float, rho: float = 997.0) -> tuple[float, float, float, float, float]:
    """MuJoCo fluidcoef of a blade as a separated-flow normal-force plate:

    * C_blunt = C_N A_rect / (2 A_ell): MuJoCo's F = C_blunt rho A_ell |v| v on the blade's ellipse
      (pi c s / 4) equals 1/2 rho C_N A_rect v^2 on its rectangle;
    * C_Kutta = C_blunt: then blunt drag (along v, rho C A_ell |v_n| |v|) and Kutta lift (across v)
      add up to a force along the blade normal, rho C A_ell |v| v_n to first order in the in-plane
      velocity: a flat plate at the flapping blade's angle of attack (about 85 degrees) carries
      only a normal force. With C_Kutta > C_blunt (the first landing's 1.0 > 0.6) the in-plane
      component of the body's motion is damped negatively and the blades push the robot along
      (shared/fidelity_notes.md); with C_Kutta < C_blunt there would be an in-plane drag that a
      plate does not have;
    * C_slender = C_f A_rect / A_ell: skin friction on both faces, rho C_f A_rect v^2;
    * C_angular = 0: MuJoCo's angular drag -rho omega (C_ang I_D . omega) mixes the blade's hinge rate
      into every body rotation (with the blade-element hinge torque's 2.8 it gives a yaw damping of
      0.017 N m s/rad at A = 0.2 rad that a plate carrying only a normal force does not have, as
      much as the normal force itself there). The normal force at the centroid alone gives 80 % of
      the blade-element hinge torque 1/2 rho C_N s int r^3 dr, which only loads the stiff servo;
    * Magnus 0 (a plate is no rotor)."""
    a_ell = _blade_ellipse_area(fin)
    a_rect = fin.blade_chord * fin.blade_span
    cb = c_n * a_rect / (2.0 * a_ell)
    cs = BLADE_CF * a_rect / a_ell
    c_ang = 0.0
    return (cb, cs, c_ang, cb, 0.0)


# ------------------------------------------------------------------------------ derived
def blade_centroids(fin: FinParams) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(4, 3) centroids, normals and span axes of the blades at rest (hinge angle 0), Fossen body
    frame: centroid = hinge + r_c (-h_i), normal = z, span = the hinge axis (ucat_twin.plant.mjcf's
    geometry of Eq. 5, written here without MuJoCo)."""
    signs = ((1, -1), (-1, -1), (-1, 1), (1, 1))
    cs, ns, ss = [], [], []
    for sx, sy in signs:
        h = np.array([sx * math.cos(fin.psi_f), sy * math.sin(fin.psi_f), 0.0])
        hinge = np.array([sx * fin.mount_x, -sy * fin.mount_y, fin.mount_z])
        cs.append(hinge - fin.r_c * h)
        ns.append(np.array([0.0, 0.0, 1.0]))
        ss.append(np.cross(h, [0.0, 0.0, 1.0]))
    return np.array(cs), np.array(ns), np.array(ss)


def derived_added_mass(fin: FinParams, rho: float = 997.0, blade_ca: float | None = None) -> dict[str, np.ndarray]:
    """The derived added mass: hull ellipsoid (Lamb), blades' share at rest, and their sum (6,)."""
    hull = np.array(hydro.ellipsoid_added_mass(*HULL_SEMI_AXES, rho=rho))
    ca = hydro.plate_added_mass_coefficient(fin.blade_span, fin.blade_chord) if blade_ca is None else blade_ca
    a, b = min(fin.blade_span, fin.blade_chord), max(fin.blade_span, fin.blade_chord)
    m_n = ca * rho * math.pi / 4.0 * a * a * b
    c, n, s = blade_centroids(fin)
    blades = hydro.blade_rest_share(c, n, m_n, s, fin.blade_span, fin.blade_chord, ca, rho)
    return {"hull": hull, "blades": blades, "total": hull + blades, "blade_normal": np.array(m_n), "ca": np.array(ca)}


def derived_drag(rho: float = 997.0, cd=(CD_SURGE, CD_SWAY, CD_HEAVE)) -> tuple[float, float, float, float]:
    """(X_uu, Y_vv, Z_ww, N_rr) of the hull ellipsoid: 1/2 rho C_D A on its projected areas, and the
    strip-theory yaw drag with the sway coefficient (blades excluded: MuJoCo computes their drag)."""
    areas = hydro.ellipsoid_areas(*HULL_SEMI_AXES)
    d2 = tuple(hydro.quadratic_drag(c, a, rho) for c, a in zip(cd, areas))
    _, _, n_rr = hydro.ellipsoid_rotational_drag(*HULL_SEMI_AXES, tuple(cd), rho)
    return (*d2, n_rr)


DERIVED_MOUNT = (0.26, 0.15)
"""m, |x|, |y| of the derived set's hinge points: the paper's M_theta = 0.26 and M_Phi = 0.15 m
(Eq. 5) as the effective pitch and roll arms of the thrust at the hinge; the 30 degree fin
geometry then gives the yaw arm x sin(psi_f) + y cos(psi_f) = 0.2599 m against Eq. 5's 0.29."""


def _derived_base(water: WaterParams) -> tuple[HullParams, FinParams, dict[str, float]]:
    rho = water.density
    fin = replace(FinParams(), mount_x=DERIVED_MOUNT[0], mount_y=DERIVED_MOUNT[1])
    am = derived_added_mass(fin, rho)
    drag = derived_drag(rho)
    nominal = {
        "added_mass_surge": float(am["total"][0]),
        "added_mass_sway": float(am["total"][1]),
        "added_mass_heave": float(am["total"][2]),
        "added_inertia_roll": float(am["total"][3]),
        "added_inertia_pitch": float(am["total"][4]),
        "added_inertia_yaw": float(am["total"][5]),
        "drag_surge": drag[0],
        "drag_sway": drag[1],
        "drag_heave": drag[2],
        "drag_yaw": drag[3],
        "blade_cn": BLADE_CN,
        "blade_ca": float(am["ca"]),
        "cob_height": HullParams().bg,
        "net_buoyancy": HullParams().net_buoyancy,
    }
    hull = HullParams()
    return hull, fin, nominal


def _apply(hull: HullParams, fin: FinParams, v: Mapping[str, float], water: WaterParams,
           blade_model: str) -> tuple[HullParams, FinParams]:
    """The twin's parameters for the uncertain values ``v``."""
    rho = water.density
    added = (v["added_mass_surge"], v["added_mass_sway"], v["added_mass_heave"],
             v["added_inertia_roll"], v["added_inertia_pitch"], v["added_inertia_yaw"])
    axes, c_ang = fluid_ellipsoid((v["drag_surge"], v["drag_sway"], v["drag_heave"]), v["drag_yaw"],
                                  hull.fluid_coef[0], rho)
    if blade_model == "normal_force":  # the plant's own quadratic drag, for reference (hull only)
        k_pp, m_qq, _ = hydro.ellipsoid_rotational_drag(*HULL_SEMI_AXES, (CD_SURGE, CD_SWAY, CD_HEAVE), rho)
        hull = replace(hull, quadratic_damping=(float(v["drag_surge"]), float(v["drag_sway"]), float(v["drag_heave"]),
                                                float(k_pp), float(m_qq), float(v["drag_yaw"])))
    hull = replace(hull, added_mass=tuple(float(x) for x in added), fluid_semi_axes=tuple(float(x) for x in axes),
                   fluid_coef=(hull.fluid_coef[0], hull.fluid_coef[1], float(c_ang), hull.fluid_coef[3],
                               hull.fluid_coef[4]),
                   bg=float(v["cob_height"]), net_buoyancy=float(v["net_buoyancy"]))
    if blade_model == "normal_force":
        coef = blade_fluid_coef(fin, v["blade_cn"], rho)
        inertia = hydro.blade_hinge_added_inertia(fin.blade_span, fin.blade_chord, fin.r_c, rho) * (
            v["blade_ca"] / hydro.plate_added_mass_coefficient(fin.blade_span, fin.blade_chord))
    else:  # lab_sim: the first landing's coefficients, C_blunt and C_Kutta scaled by C_N / nominal
        base = FinParams()
        k = v["blade_cn"] / BLADE_CN_LAB_SIM
        coef = (base.fluid_coef[0] * k, base.fluid_coef[1], base.fluid_coef[2], base.fluid_coef[3] * k,
                base.fluid_coef[4])
        inertia = base.added_inertia * v["blade_ca"] / BLADE_CA_LAB_SIM
    fin = replace(fin, fluid_coef=tuple(float(x) for x in coef), added_inertia=float(inertia))
    return hull, fin


BLADE_CN_LAB_SIM = 1.2
"""-, the C_N that the first landing's blade C_blunt = 0.6 stood for (its comment: 'flat plate
normal C_d ~ 1.2 in MuJoCo's rho C A v^2 form without 1/2')."""
BLADE_CA_LAB_SIM = 1.0
"""-, the 2-D strip value (no 3-D reduction) behind the first landing's hinge armature 0.0145."""


def _derived_uncertain(nominal: Mapping[str, float]) -> dict[str, Uncertain]:
    n = nominal

    def u(name, lo, hi, unit, reason):
        return Uncertain(name, n[name], lo, hi, unit, reason)

    return {x.name: x for x in (
        u("added_mass_surge", 0.8 * n["added_mass_surge"], 1.7 * n["added_mass_surge"], "kg",
          "the hull is an ellipsoid only roughly: a boxier hull of the same envelope (the 0.56 x 0.33 x 0.20 m "
          "planform with flat sides) has up to 1.7x the ellipsoid's axial added mass (shared/fidelity_notes.md: "
          "upper bracket 6 kg)"),
        u("added_mass_sway", 0.8 * n["added_mass_sway"], 1.4 * n["added_mass_sway"], "kg",
          "as surge: a boxier hull up to 12 kg; the low end allows for the ellipsoid overstating a tapered hull"),
        u("added_mass_heave", 0.8 * n["added_mass_heave"], 1.45 * n["added_mass_heave"], "kg",
          "the flat planform: a thicker or boxier section and the blades' share changing with the fins' pose "
          "(+2.5 to +4 kg) give up to about 38 kg (fidelity notes); a flat plate of the planform at most 35 kg"),
        u("added_inertia_roll", 0.8 * n["added_inertia_roll"], 1.5 * n["added_inertia_roll"], "kg m^2",
          "dominated by the blades' share at their arm (0.2 m), which changes with the fins' pose and C_A"),
        u("added_inertia_pitch", 0.8 * n["added_inertia_pitch"], 1.5 * n["added_inertia_pitch"], "kg m^2",
          "hull ellipsoid plus blades; a boxier hull and the fins' pose"),
        u("added_inertia_yaw", 0.8 * n["added_inertia_yaw"], 3.0 * n["added_inertia_yaw"], "kg m^2",
          "an ellipsoid's yaw added inertia is small and shape-sensitive: a boxy hull of the same envelope and "
          "blades turned out of the horizontal (up to +0.11 kg m^2) give up to about 0.15 kg m^2"),
        u("drag_surge", 0.4 * n["drag_surge"], 2.4 * n["drag_surge"], "N s^2/m^2",
          "C_D 0.5 in 0.2-1.2: a clean ellipsoid at the low end, appendages (camera dome, motor housings, "
          "fin shafts) at the high end; no drag measurement of U-CAT is published"),
        u("drag_sway", 0.6 * n["drag_sway"], 1.5 * n["drag_sway"], "N s^2/m^2",
          "C_D 0.8 in 0.5-1.2: a 3-D body in cross flow up to the 2-D cylinder's 1.2"),
        u("drag_heave", 0.6 * n["drag_heave"], 1.2 * n["drag_heave"], "N s^2/m^2",
          "C_D 1.0 in 0.6-1.2: an oblate ellipsoid broadside up to a flat plate"),
        u("drag_yaw", 0.6 * n["drag_yaw"], 1.5 * n["drag_yaw"], "N m s^2/rad^2",
          "strip theory with the sway C_D: its range"),
        u("blade_cn", 0.6, 2.4, "-",
          "steady-flow plate 1.18; a rigid plate oscillating at the blade's Keulegan-Carpenter number (2-8) "
          "has up to twice that (Keulegan & Carpenter 1958), U-CAT's flexible fins bend away and have less"),
        u("blade_ca", 0.5, 1.0, "-",
          "DNV-RP-C205's 0.73 is for a rigid plate in still water; flexible blades and oscillatory flow at "
          "moderate KC change it; 1.0 = the 2-D strip value with no 3-D reduction"),
        u("cob_height", 0.01, 0.04, "m",
          "the Lab sim's 'about 0.02 m'; the paper only says roll and pitch are passively stable"),
        u("net_buoyancy", 0.1, 1.5, "N",
          "the paper: 'slightly positive'; the twin's 0.5 N is a documented default, not a measurement"),
    )}


def _lab_sim_uncertain(nominal: Mapping[str, float]) -> dict[str, Uncertain]:
    n = nominal

    def u(name, lo, hi, unit, reason):
        return Uncertain(name, n[name], lo * n[name], hi * n[name], unit, reason)

    out = {x.name: x for x in (
        *(u(k, 0.1, 1.0, "kg" if "mass" in k else "kg m^2",
            "the Lab sim's strip-theory values are 6-45x potential flow (shared/fidelity_notes.md): the range "
            "reaches down to the derived values") for k in
          ("added_mass_surge", "added_mass_sway", "added_mass_heave", "added_inertia_roll",
           "added_inertia_pitch", "added_inertia_yaw")),
        *(u(k, 0.5, 1.5, "N s^2/m^2" if k != "drag_yaw" else "N m s^2/rad^2",
            "calibrated to the Lab sim's quadratic damping, whose provenance is unknown") for k in
          ("drag_surge", "drag_sway", "drag_heave", "drag_yaw")),
    )}
    derived = _derived_uncertain(_derived_base(WaterParams())[2])
    for k in ("blade_cn", "blade_ca", "cob_height", "net_buoyancy"):
        d = derived[k]
        out[k] = Uncertain(k, n[k], d.low, d.high, d.unit, d.reason)
    return out


def _lab_sim_nominal(water: WaterParams) -> dict[str, float]:
    hull = HullParams()
    d = fluid_drag_of(hull, water.density)
    am = hull.added_mass
    return {
        "added_mass_surge": am[0], "added_mass_sway": am[1], "added_mass_heave": am[2],
        "added_inertia_roll": am[3], "added_inertia_pitch": am[4], "added_inertia_yaw": am[5],
        "drag_surge": d[0], "drag_sway": d[1], "drag_heave": d[2], "drag_yaw": d[3],
        "blade_cn": BLADE_CN_LAB_SIM, "blade_ca": BLADE_CA_LAB_SIM,
        "cob_height": hull.bg, "net_buoyancy": hull.net_buoyancy,
    }


_DERIVED_SOURCES = {
    "hull.mass, hull.inertia": "Lab sim (rigid body; no other public source)",
    "hull.added_mass": "core.hydro: Lamb's ellipsoid (0.28 x 0.165 x 0.10 m) + the blades' share at rest "
                       "(DNV-RP-C205 plate C_A)",
    "hull.fluid_semi_axes, fluid_coef": "core.paramsets.fluid_ellipsoid of 1/2 rho C_D A (Hoerner C_D 0.5 / 0.8 / "
                                        "1.0) and the strip-theory yaw drag",
    "hull.bg": "Lab sim ('about 0.02 m')",
    "hull.net_buoyancy": "Twin default 0.5 N (paper: 'slightly positive'); scenario [water] net_buoyancy",
    "fin.mount_x, fin.mount_y": "Paper Eq. 5: M_theta = 0.26, M_Phi = 0.15 m as the hinge's effective arms",
    "fin.fluid_coef": "core.paramsets.blade_fluid_coef: normal-force plate, C_N 1.18 (Hoerner), C_Kutta = C_blunt",
    "fin.added_inertia": "core.hydro.blade_hinge_added_inertia (strip theory x DNV C_A)",
    "fin.* (thrust law, servo, blade size)": "as FinParams (Paper Table 1, Lab sim, Twin)",
}

_LAB_SIM_SOURCES = {
    "hull.mass, hull.inertia, hull.added_mass, hull.bg": "Lab sim (UcatDynamics.cpp)",
    "hull.fluid_semi_axes, fluid_coef": "Twin calibration of hull + idle fins to the Lab sim's quadratic damping "
                                        "(surge, heave, yaw)",
    "hull.net_buoyancy": "Twin default 0.5 N",
    "fin.mount_x, fin.mount_y": "Lab sim (U-CAT.urdf hinge points)",
    "fin.fluid_coef": "Twin: (0.6, 0.02, 1.5, 1.0, 0): MuJoCo defaults with C_blunt for a plate's C_d 1.2",
    "fin.added_inertia": "Twin: 2-D strip theory, no 3-D reduction",
}


def _build(name: str, values: Mapping[str, float] | None, water: WaterParams) -> ParameterSet:
    if name == "derived":
        hull0, fin0, nominal = _derived_base(water)
        hull0 = replace(hull0, fluid_coef=(HULL_FLUID_C_BLUNT, 0.0, 1.0, 0.0, 0.0))
        uncertain = _derived_uncertain(nominal)
        model = "normal_force"
        desc = "added mass, drag and blade coefficients derived from the geometry (core.hydro); the paper's arms"
        sources = _DERIVED_SOURCES
    elif name == "lab_sim":
        hull0, fin0 = HullParams(), FinParams()
        nominal = _lab_sim_nominal(water)
        uncertain = _lab_sim_uncertain(nominal)
        model = "lab_sim"
        desc = "the Lab sim's added mass, the first landing's calibrated drag, blades and hinge points"
        sources = _LAB_SIM_SOURCES
    else:
        raise ValueError(f"parameter set {name!r} is unknown; allowed: {', '.join(PARAMETER_SETS)}")
    v = dict(nominal)
    if values:
        v.update(values)
    if name == "lab_sim" and not values:
        hull, fin = hull0, fin0  # exactly today's values
    else:
        hull, fin = _apply(hull0, fin0, v, water, model)
    return ParameterSet(name, desc, hull, fin, dict(sources), uncertain, v)


def parameter_set(name: str = DEFAULT_SET, water: WaterParams = WaterParams()) -> ParameterSet:
    """The named plant parameter set at its nominal values (ValueError naming the allowed names)."""
    if name not in PARAMETER_SETS:
        raise ValueError(f"parameter set {name!r} is unknown; allowed: {', '.join(PARAMETER_SETS)}")
    return _build(name, None, water)


def vary(pset: ParameterSet | str, water: WaterParams = WaterParams(), **values: float) -> ParameterSet:
    """The set with uncertain values overridden (physical units, each checked against its range);
    the others stay at their nominal values. ValueError names a bad name or value and the range."""
    base = parameter_set(pset, water) if isinstance(pset, str) else pset
    for k, x in values.items():
        if k not in base.uncertain:
            raise ValueError(f"uncertain value {k!r} is unknown in set {base.name!r}; allowed: "
                             f"{', '.join(base.uncertain)}")
        u = base.uncertain[k]
        ok = isinstance(x, (int, float)) and not isinstance(x, bool) and math.isfinite(x)
        tol = 1e-9 * max(1.0, abs(u.high))
        if not (ok and u.low - tol <= x <= u.high + tol):
            raise ValueError(f"{k}={x!r} {u.unit} is outside the range of set {base.name!r}; allowed: "
                             f"{u.low:.6g} to {u.high:.6g} {u.unit}")
    merged = dict(base.values)
    merged.update({k: float(x) for k, x in values.items()})
    return _build(base.name, merged, water)


def scaled(pset: ParameterSet | str, water: WaterParams = WaterParams(), **factors: float) -> ParameterSet:
    """The set with uncertain values multiplied by factors of their nominal (checked like :func:`vary`)."""
    base = parameter_set(pset, water) if isinstance(pset, str) else pset
    vals = {}
    for k, f in factors.items():
        if k not in base.uncertain:
            raise ValueError(f"uncertain value {k!r} is unknown in set {base.name!r}; allowed: "
                             f"{', '.join(base.uncertain)}")
        if not (isinstance(f, (int, float)) and not isinstance(f, bool) and math.isfinite(f)):
            raise ValueError(f"factor {k}={f!r} is invalid; allowed: a finite number")
        vals[k] = base.uncertain[k].nominal * f
    return vary(base, water, **vals)


__all__ = [
    "PARAMETER_SETS",
    "DEFAULT_SET",
    "HULL_SEMI_AXES",
    "DERIVED_MOUNT",
    "Uncertain",
    "ParameterSet",
    "parameter_set",
    "vary",
    "scaled",
    "fluid_ellipsoid",
    "fluid_drag_of",
    "blade_fluid_coef",
    "blade_centroids",
    "derived_added_mass",
    "derived_drag",
]
