"""Every physical and control parameter of ucat-twin, defined once, with unit, frame and source.

Frame convention (stated once for the whole package): Fossen's notation. The earth frame is NED
(x north, y east, z down; depth is positive z); the body frame has x forward, y starboard, z down.
eta = [x, y, z, phi, theta, psi] (m, rad) in the earth frame, nu = [u, v, w, p, q, r] (m/s, rad/s)
in the body frame. Fin order everywhere: FR, RR, RL, FL (the paper's fins 1..4).
Conversion to MuJoCo's z-up world happens only in :mod:`ucat_twin.core.frames`.

Sources:
  "Paper"   Remmas, Chemori, Kruusmaa, Ocean Engineering 285 (2023) 115327; equation/table cited.
  "Lab sim" the public U-CAT course simulator (UcatDynamics.cpp, WrenchDriver.cpp, U-CAT.urdf),
            a teaching model: the best public estimate of the hull, not the paper's identified model.
  "Twin"    a modelling choice of this project, documented where it is made.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field, fields, replace

from ucat_twin.core.errors import ConfigError
from ucat_twin.core.robot import FIN_NAMES, FIN_SIGNS, N_FINS, ROBOT  # the robot's fins and geometry

DOF_NAMES: tuple[str, ...] = ("x", "y", "z", "phi", "theta", "psi")
NU_NAMES: tuple[str, ...] = ("u", "v", "w", "p", "q", "r")

GRAVITY = 9.81
"""m/s^2, standard gravity (Twin)."""


def fin_index(name: str) -> int:
    """Index 0..N_FINS-1 of a fin name in FR, RR, RL, FL; ConfigError naming the allowed values."""
    try:
        return FIN_NAMES.index(name)
    except ValueError:
        raise ConfigError(f"unknown fin {name!r}; allowed: {', '.join(FIN_NAMES)}") from None


@dataclass(frozen=True)
class WaterParams:
    density: float = 997.0
    """kg/m^3, rho (Paper, Table 1)."""
    viscosity: float = 0.00089
    """Pa s, dynamic viscosity of water at 25 C (Twin; MuJoCo's viscous term, negligible here)."""
    depth: float = 1.30
    """m, water depth of the pool (Paper, Sec. 4.1)."""
    pool_x: float = 4.0
    """m, pool floor grid extent along earth x (Paper, Sec. 4.1: 3 m x 4 m grid)."""
    pool_y: float = 3.0
    """m, pool floor grid extent along earth y (Paper, Sec. 4.1)."""


@dataclass(frozen=True)
class PoolParams:
    """The pool scene around the water of :class:`WaterParams` (used by :mod:`ucat_twin.plant.scene`).
    The grid is centred on the earth origin: x in [-pool_x/2, pool_x/2], y in [-pool_y/2, pool_y/2]."""

    big_marker: float = 0.25
    """m, side of a large floor marker, black border included (Paper, Sec. 4.1: 72 of 0.25 m)."""
    small_marker: float = 0.10
    """m, side of a small floor marker, black border included (Paper, Sec. 4.1: 216 of 0.1 m)."""
    tiles: tuple[int, int] = (9, 8)
    """-, marker tiles along earth x and y; each tile holds one large marker and a column of three
    small ones, so 9 x 8 tiles give the paper's 72 + 216 markers (Twin layout; the paper's Fig. 5b
    layout is not specified, and it counts 328 markers in all, which 72 + 216 do not add up to)."""
    marker_dictionary: str = "DICT_ARUCO_ORIGINAL"
    """-, the OpenCV predefined ArUco dictionary whose markers the floor carries: the original
    ArUco dictionary of the paper's cited marker work (Garrido-Jurado et al. 2014), 1024 markers
    of 5 x 5 inner bits inside a one-cell black border (Twin choice of the paper's reference)."""
    wall_margin: float = 0.25
    """m, horizontal distance from the grid's edge to the inner face of each wall (Twin)."""
    wall_thickness: float = 0.05
    """m, thickness of the four pool walls (Twin)."""
    rim_height: float = 0.20
    """m, height of the pool rim (wall tops) above the water surface (Twin)."""


@dataclass(frozen=True)
class HullParams:
    """The hull. The field defaults are the ``lab_sim`` plant (the first landing's values; the
    controller's model reads them with ``[controller] nominal_model = "lab_sim"``); the default plant of a scenario is the ``derived`` set
    of :mod:`ucat_twin.core.paramsets`, which replaces added_mass, fluid_semi_axes, fluid_coef and
    quadratic_damping with values derived from the geometry (core.hydro)."""

    mass: float = 19.0
    """kg, total dry mass of the robot, fins included (Lab sim)."""
    inertia: tuple[float, float, float] = (0.1574, 0.4646, 0.5115)
    """kg m^2, rigid-body Ixx, Iyy, Izz about the centre of gravity, body frame (Lab sim)."""
    size: tuple[float, float, float] = (0.56, 0.33, 0.20)
    """m, overall length, width, height of the hull (Lab sim, estimate from sensor mounts)."""
    added_mass: tuple[float, float, float, float, float, float] = (40.0, 21.0, 149.0, 0.127, 1.205, 2.306)
    """kg (first three) and kg m^2 (last three): -X_udot, -Y_vdot, -Z_wdot, -K_pdot, -M_qdot,
    -N_rdot as magnitudes, body frame (Lab sim; K_pdot printed negative there, read as magnitude)."""
    quadratic_damping: tuple[float, float, float, float, float, float] = (56.0, 551.0, 361.0, 0.424, 2.101, 0.7226)
    """N/(m/s)^2 and N m/(rad/s)^2: D = diag(.) |nu| of the reference model, body frame (Lab sim).
    The twin's MuJoCo fluid coefficients are calibrated against surge, heave and yaw (tests)."""
    bg: float = 0.02
    """m, centre of buoyancy above the centre of gravity (Lab sim, 'about 0.02 m')."""
    net_buoyancy: float = 0.5
    """N, buoyancy minus weight, positive = floats up (Twin: the paper says 'slightly positive',
    Sec. 4.1-4.2, and its depth offsets come from it; 0.5 N is our documented default)."""
    fluid_semi_axes: tuple[float, float, float] = (0.28, 0.14, 0.0453)
    """m, semi-axes (body x, y, z) of the hull's MuJoCo fluid ellipsoid (Twin calibration: not the
    visual hull; chosen with fluid_coef so that hull + idle fins reproduce the reference surge,
    heave and yaw damping, see tests/test_twin_hydro.py and docs/model.md)."""
    fluid_coef: tuple[float, float, float, float, float] = (2.665, 0.0, 1.494, 0.0, 0.0)
    """-, MuJoCo fluidcoef of the hull ellipsoid: blunt drag, slender drag, angular drag, Kutta
    lift, Magnus lift (Twin calibration; lift terms 0: the reference model has none)."""


@dataclass(frozen=True)
class FinParams:
    """A fin. The field defaults are the ``lab_sim`` plant; the ``derived`` set of
    :mod:`ucat_twin.core.paramsets` moves the hinges to (0.26, 0.15) m (Eq. 5's arms) and makes the
    blades normal-force plates (fluid_coef, added_inertia)."""

    psi_f: float = ROBOT.psi_f
    """rad, fin orientation angle in the body's horizontal plane (Paper, Eq. 5, Fig. 3; the robot
    description, ucat_twin.core.robot)."""
    mount_x: float = ROBOT.mount_x
    """m, |x| of the fin hinge points in the body frame (Lab sim; the robot description)."""
    mount_y: float = ROBOT.mount_y
    """m, |y| of the fin hinge points in the body frame (Lab sim; the robot description)."""
    mount_z: float = ROBOT.mount_z
    """m, z of the fin hinge points in the body frame (Lab sim; the robot description)."""
    blade_span: float = ROBOT.blade_span
    """m, blade length along the hinge axis (Lab sim, 0.18 x 0.10 m; the robot description)."""
    blade_chord: float = ROBOT.blade_chord
    """m, blade width from the hinge outwards (Lab sim; the robot description)."""
    blade_thickness: float = ROBOT.blade_thickness
    """m, blade thickness (Twin; the robot description)."""
    mass: float = 0.1
    """kg, one fin (Twin estimate; part of HullParams.mass)."""
    omega: float = 4.0 * math.pi
    """rad/s, oscillation frequency of Eq. 4 (Paper, Table 1)."""
    r_c: float = 0.1
    """m, distance from the rotation axis to the fin centroid (Paper, Table 1)."""
    s_f: float = 0.02
    """m^2, fin projection area (Paper, Table 1)."""
    c_d: float = 0.23
    """-, fin drag coefficient of the thrust model (Paper, Table 1)."""
    a_max: float = 1.2
    """rad, largest oscillation amplitude (Lab sim: above 1.2 rad all fins are scaled down)."""
    a_min: float = 0.1
    """rad, below this amplitude the real fin stops (Lab sim)."""
    added_inertia: float = 0.0145
    """kg m^2, inertia of the water the blade moves, about the hinge axis (Twin: 2-D strip theory
    of a flat plate, rho pi c^2/4 (d^2 + c^2/32) x span with c = chord, d = r_c); hinge armature."""
    fluid_coef: tuple[float, float, float, float, float] = (0.6, 0.02, 1.5, 1.0, 0.0)
    """-, MuJoCo fluidcoef of a blade: blunt drag (flat plate normal C_d ~ 1.2 in MuJoCo's
    rho C A v^2 form without 1/2), slender drag (skin friction ~ 0.02), angular drag (default),
    Kutta lift (default), Magnus lift 0 (a flat plate is no rotor) (Twin)."""
    servo_kp: float = 400.0
    """N m/rad, fin servo stiffness (Twin: tuned so a fin tracks 1.2 rad at 2 Hz, see tests/test_twin_fins.py)."""
    servo_kv: float = 5.0
    """N m s/rad, fin servo damping on the velocity error, with the set-point's rate fed forward
    (Twin: about critical damping with the blade's inertia plus added inertia)."""
    servo_torque_max: float = 10.0
    """N m, limit of the total servo torque on a hinge (Twin: about twice the peak torque of the
    1.2 rad, 2 Hz oscillation, about 4.5 N m; a set-point jump is then followed at a motor's pace)."""


@dataclass(frozen=True)
class AllocationParams:
    psi_f: float = ROBOT.psi_f
    """rad, fin orientation angle (Paper, Eq. 5; the robot description, ucat_twin.core.robot)."""
    m_phi: float = ROBOT.m_phi
    """m, roll moment arm M_Phi (Paper, Eq. 5; the robot description)."""
    m_theta: float = ROBOT.m_theta
    """m, pitch moment arm M_theta (Paper, Eq. 5; the robot description)."""
    m_psi: float = ROBOT.m_psi
    """m, yaw moment arm M_psi (Paper, Eq. 5; the robot description)."""
    zero_force_tol: float = 1e-12
    """-, a fin force at or below zero_force_tol times the largest fin force of the same demand
    is treated as exactly zero (its zero-direction is held; Twin: removes round-off forces)."""
    polygon_sides: int = 64
    """-, sides of the regular polygon inscribed in each fin's force disc |(H, V)| <= f_max used
    by the constrained allocation's linear programmes (Twin: 64 sides lose at most 0.12 % of
    f_max in the worst direction)."""


@dataclass(frozen=True)
class FilterParams:
    gamma_a: float = 10.0
    """1/s, amplitude filter gain (Paper, Eq. 33)."""
    gamma_phi: float = 3.0
    """1/s, zero-direction filter gain (Paper, Eq. 34)."""
    dt: float = 0.01
    """s, Euler step of the filters (Paper, Sec. 3)."""


@dataclass(frozen=True)
class GuidanceParams:
    l_x: float = 1.2
    """m, ellipse half-axis along x (Paper, Table 3, Eq. 46)."""
    omega_x: float = 0.06
    """rad/s (Paper, Table 3, Eq. 46)."""
    l_y: float = 0.75
    """m, ellipse half-axis along y (Paper, Table 3, Eq. 47)."""
    omega_y: float = 0.06
    """rad/s (Paper, Table 3, Eq. 47)."""
    zeta: float = 0.2
    """s, line-of-sight look-ahead (Paper, Table 3, Eq. 49)."""
    gamma: float = 5.0
    """1/s, reference filter gain (Paper, Table 3, Eq. 45)."""
    z_p: float = 0.3
    """m, depth set-point (Paper, Eq. 48)."""
    lookahead_distance: float = 0.56
    """m, line-of-sight look-ahead distance Delta added along the path's tangent to the look-ahead
    point of Eq. 49 (Twin, beyond the paper: zeta = 0.2 s is only 1.4 cm of path at the ellipse's
    speed, and aiming at a point that close makes the robot circle it; Delta = one hull length,
    within the usual 1-2 lengths of line-of-sight guidance, Fossen, Breivik, Skjetne 2003).
    Used by heading = "los"; 0 gives the aim at the look-ahead point itself)."""


@dataclass(frozen=True)
class PIDGains:
    """Eq. 42 gains per degree of freedom (Paper, Table 4); zero for uncontrolled DOFs."""

    kp: tuple[float, ...] = (1.15, 0.0, 6.2, 0.0, 0.0, 0.35)
    kd: tuple[float, ...] = (1.2, 0.0, 1.4, 0.0, 0.0, 1.5)
    ki: tuple[float, ...] = (0.18, 0.0, 0.7, 0.0, 0.0, 0.8)


@dataclass(frozen=True)
class SMCGains:
    """Eq. 44 gains per degree of freedom (Paper, Table 5); zero for uncontrolled DOFs."""

    k: tuple[float, ...] = (1.4, 0.0, 1.3, 0.0, 0.0, 0.9)
    alpha: tuple[float, ...] = (0.8, 0.0, 2.95, 0.0, 0.0, 1.7)
    a: tuple[float, ...] = (1.0, 0.0, 1.0, 0.0, 0.0, 1.0)


@dataclass(frozen=True)
class SimParams:
    timestep: float = 0.002
    """s, physics timestep (Twin; the issue requires at most 2 ms)."""
    control_period: float = 0.01
    """s, control period (Paper: 0.01 s Euler step of Eqs. 33-34 and 45)."""


def thrust_constant(fin: FinParams = FinParams(), water: WaterParams = WaterParams()) -> float:
    """N, the factor 2 C_d rho S_f (r_c omega)^2 of the drag model that Eq. 32 inverts
    (about 14.48 N with Table 1's values): f = thrust_constant * (1 - cos A)."""
    return 2.0 * fin.c_d * water.density * fin.s_f * (fin.r_c * fin.omega) ** 2


__all__ = [
    "FIN_NAMES",
    "FIN_SIGNS",
    "N_FINS",
    "DOF_NAMES",
    "NU_NAMES",
    "GRAVITY",
    "fin_index",
    "WaterParams",
    "PoolParams",
    "HullParams",
    "FinParams",
    "AllocationParams",
    "FilterParams",
    "GuidanceParams",
    "PIDGains",
    "SMCGains",
    "SimParams",
    "thrust_constant",
    "replace",
    "fields",
    "field",
]
