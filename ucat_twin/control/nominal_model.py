"""The controller's belief about the robot: Fossen's model of Eq. 1, M nu' + n(eta, nu) = tau,
n(eta, nu) = C(nu) nu + D(nu) nu + g(eta), built from :class:`ucat_twin.core.params.HullParams`.

This model is used by the sliding-mode law (Eq. 44) and by simple test simulations only. It is
kept apart from the twin's MuJoCo physics on purpose: their difference is the model uncertainty
that the paper's robustness claim is about.

The controller's model is the designer's belief. Eq. 1 calls M "the mass matrix of the robot":
the designer's best model of *this* robot, so by default (:func:`controller_model`, scenario
``[controller] nominal_model = "plant"``) it is the nominal values of the plant's own parameter set
(``[model] parameters``). What draws the true plant from its uncertainty box (campaign axes
``plant.*``, :func:`ucat_twin.core.paramsets.vary`, the scenario's ``[water] net_buoyancy``) moves
the plant only, never this model, or no mismatch would be tested; the model moves only through
``nominal_model`` (:data:`NOMINAL_MODELS`) and ``nominal_scale`` (:class:`NominalScale`).

Frames (see :mod:`ucat_twin.core.params`): body x forward, y starboard, z down; the body origin is the
centre of gravity (r_g = 0), the centre of buoyancy is BG above it, r_b = [0, 0, -BG].

- M = M_RB + M_A (Fossen 2011, Eqs. 3.44 and 6.50): M_RB = diag(m, m, m, Ixx, Iyy, Izz) at the
  CG (products of inertia below 6e-4 kg m^2 are neglected, ../shared/ucat_parameters.md),
  M_A = diag(-X_udot, -Y_vdot, -Z_wdot, -K_pdot, -M_qdot, -N_rdot).
- C(nu) = C_RB(nu) + C_A(nu), the skew-symmetric form (Fossen 2011, Eq. 6.43), which for a
  diagonal M = blockdiag(M11, M22) is
  C(nu) = [[0, -S(M11 nu1)], [-S(M11 nu1), -S(M22 nu2)]]  (linear in M, so C_RB + C_A = C(M)).
  It contains the rigid-body Coriolis terms and the Munk moment of the added mass.
- D(nu) = D_l + diag(d_q) |nu| (Lab sim: purely quadratic, D_l = 0 by default).
- g(eta) (Fossen 2011, Eq. 4.6) with W = m g, B = W + net_buoyancy and r_b = [0, 0, -BG]:
  g = [-(B - W) s theta, (B - W) c theta s phi, (B - W) c theta c phi,
       BG B c theta s phi, BG B s theta, 0].
  With B > W, g_z > 0: the robot floats up unless tau_z = g_z; roll and pitch are restoring.

Kernels (compiled, :mod:`ucat_twin.core.jit`): the per-tick arithmetic is written once, as
``@njit`` kernels over the packed parameter row ``NOMINAL_P`` of the model; the class packs the row
and its methods call the kernels. ``NOMINAL_P`` (float64, ``NOMINAL_P_SIZE`` = 52 slots)::

    offset  slots  name      meaning
    0       1      diag      1.0 when M is diagonal (always, from HullParams), else 0.0
    1       36     m         M = M_RB + M_A, row-major (kg, kg m, kg m^2)
    37      6      lin       linear damping D_l diagonal (N s/m, N m s/rad)
    43      6      quad      quadratic damping d_q (N s^2/m^2, N m s^2/rad^2)
    49      1      weight    W = m g (N)
    50      1      buoyancy  B = W + net buoyancy (N)
    51      1      zb        z_b of r_b = [0, 0, z_b] = [0, 0, -BG] (m, body frame)

``nominal_n_kernel(p, nu, cf, sf, ct, st, n_out)`` is n(eta, nu) of Eq. 1 (what the sliding-mode
law calls each tick); ``nominal_coriolis_kernel``, ``nominal_damping_kernel``,
``nominal_restoring_kernel`` give C(nu), D(nu), g(eta) as the methods below do.
"""

from __future__ import annotations

import functools
import math
from dataclasses import dataclass, fields, replace

import numpy as np

from ucat_twin.core.errors import ConfigError
from ucat_twin.core.jit import njit
from ucat_twin.core.layout import Layout
from ucat_twin.core.params import DOF_NAMES, GRAVITY, HullParams

NOMINAL_P = Layout(("diag", 1), ("m", 36), ("lin", 6), ("quad", 6), ("weight", 1), ("buoyancy", 1), ("zb", 1))
"""Packed parameters of a :class:`NominalModel` (see the module docstring)."""
NM_DIAG = NOMINAL_P.offset("diag")
NM_M = NOMINAL_P.offset("m")
NM_LIN = NOMINAL_P.offset("lin")
NM_QUAD = NOMINAL_P.offset("quad")
NM_W = NOMINAL_P.offset("weight")
NM_B = NOMINAL_P.offset("buoyancy")
NM_ZB = NOMINAL_P.offset("zb")
NOMINAL_P_SIZE = NOMINAL_P.size


def skew(a) -> np.ndarray:
    """S(a) with S(a) b = a x b (Fossen 2011, Eq. 2.10)."""
    a1, a2, a3 = np.asarray(a, dtype=float)
    return np.array([[0.0, -a3, a2], [a3, 0.0, -a1], [-a2, a1, 0.0]])


# --- kernels ------------------------------------------------------------------------------------
@njit
def _momenta(p, nu):
    """(a1, a2, a3, b1, b2, b3) = (M11 nu1, M22 nu2): element-wise products when M is diagonal
    (exact: the off-diagonal zeros add nothing), else the 3x3 products summed left to right."""
    if p[NM_DIAG] != 0.0:
        return (p[NM_M] * nu[0], p[NM_M + 7] * nu[1], p[NM_M + 14] * nu[2],
                p[NM_M + 21] * nu[3], p[NM_M + 28] * nu[4], p[NM_M + 35] * nu[5])
    m = NM_M
    a1 = (p[m] * nu[0] + p[m + 1] * nu[1]) + p[m + 2] * nu[2]
    a2 = (p[m + 6] * nu[0] + p[m + 7] * nu[1]) + p[m + 8] * nu[2]
    a3 = (p[m + 12] * nu[0] + p[m + 13] * nu[1]) + p[m + 14] * nu[2]
    b1 = (p[m + 21] * nu[3] + p[m + 22] * nu[4]) + p[m + 23] * nu[5]
    b2 = (p[m + 27] * nu[3] + p[m + 28] * nu[4]) + p[m + 29] * nu[5]
    b3 = (p[m + 33] * nu[3] + p[m + 34] * nu[4]) + p[m + 35] * nu[5]
    return a1, a2, a3, b1, b2, b3


@njit
def nominal_coriolis_kernel(p, nu, c_out):
    """C(nu) = C_RB(nu) + C_A(nu) into ``c_out`` (6, 6), Fossen 2011 Eq. 6.43 (skew-symmetric):
    C = [[0, -S(M11 nu1)], [-S(M11 nu1), -S(M22 nu2)]], entries as -S() gives them (-0.0 on
    the diagonals of the blocks)."""
    a1, a2, a3, b1, b2, b3 = _momenta(p, nu)
    for i in range(3):
        for j in range(3):
            c_out[i, j] = 0.0
    c_out[0, 3] = -0.0
    c_out[0, 4] = a3
    c_out[0, 5] = -a2
    c_out[1, 3] = -a3
    c_out[1, 4] = -0.0
    c_out[1, 5] = a1
    c_out[2, 3] = a2
    c_out[2, 4] = -a1
    c_out[2, 5] = -0.0
    for i in range(3):
        for j in range(3):
            c_out[3 + i, j] = c_out[i, 3 + j]
    c_out[3, 3] = -0.0
    c_out[3, 4] = b3
    c_out[3, 5] = -b2
    c_out[4, 3] = -b3
    c_out[4, 4] = -0.0
    c_out[4, 5] = b1
    c_out[5, 3] = b2
    c_out[5, 4] = -b1
    c_out[5, 5] = -0.0


@njit
def nominal_damping_kernel(p, nu, d_out):
    """D(nu) = D_l + diag(d_q |nu|) into ``d_out`` (6, 6)."""
    for i in range(6):
        for j in range(6):
            d_out[i, j] = 0.0
        d_out[i, i] = p[NM_LIN + i] + p[NM_QUAD + i] * abs(nu[i])


@njit
def nominal_restoring_kernel(p, cf, sf, ct, st, g_out):
    """g(eta) into ``g_out`` (6,), Fossen 2011 Eq. 4.6 with r_g = 0, r_b = [0, 0, -BG];
    cf..st = cos/sin of phi and theta."""
    w = p[NM_W]
    b = p[NM_B]
    zb = p[NM_ZB]
    g_out[0] = (w - b) * st
    g_out[1] = -(w - b) * ct * sf
    g_out[2] = -(w - b) * ct * cf
    g_out[3] = (-zb * b) * ct * sf  # (z_g W - z_b B) c theta s phi, z_g = 0, y_g = y_b = 0
    g_out[4] = (-zb * b) * st  # (z_g W - z_b B) s theta, x_g = x_b = 0
    g_out[5] = 0.0


@njit
def nominal_n_kernel(p, nu, cf, sf, ct, st, n_out):
    """n(eta, nu) = C(nu) nu + D(nu) nu + g(eta) of Eq. 1 into ``n_out`` (6,); ``nu`` (6,),
    cf..st = cos/sin of phi and theta. C nu is written out from Eq. 6.43's entries
    (C nu = [-(M11 nu1) x nu2, -(M11 nu1) x nu1 - (M22 nu2) x nu2], the structural zeros of C
    dropped: exact, up to the sign of a zero result); D nu = (D_l + d_q |nu|) nu (Eq. 1)."""
    a1, a2, a3, b1, b2, b3 = _momenta(p, nu)
    u, v, w_, q1, q2, q3 = nu[0], nu[1], nu[2], nu[3], nu[4], nu[5]
    # rows of C(nu) nu, left to right over the nonzero entries of each row
    cn0 = a3 * q2 + (-a2) * q3
    cn1 = (-a3) * q1 + a1 * q3
    cn2 = a2 * q1 + (-a1) * q2
    cn3 = ((a3 * v + (-a2) * w_) + b3 * q2) + (-b2) * q3
    cn4 = (((-a3) * u + a1 * w_) + (-b3) * q1) + b1 * q3
    cn5 = ((a2 * u + (-a1) * v) + b2 * q1) + (-b1) * q2
    wt = p[NM_W]
    b = p[NM_B]
    zb = p[NM_ZB]
    n_out[0] = (cn0 + (p[NM_LIN] + p[NM_QUAD] * abs(u)) * u) + (wt - b) * st
    n_out[1] = (cn1 + (p[NM_LIN + 1] + p[NM_QUAD + 1] * abs(v)) * v) + -(wt - b) * ct * sf
    n_out[2] = (cn2 + (p[NM_LIN + 2] + p[NM_QUAD + 2] * abs(w_)) * w_) + -(wt - b) * ct * cf
    n_out[3] = (cn3 + (p[NM_LIN + 3] + p[NM_QUAD + 3] * abs(q1)) * q1) + (-zb * b) * ct * sf
    n_out[4] = (cn4 + (p[NM_LIN + 4] + p[NM_QUAD + 4] * abs(q2)) * q2) + (-zb * b) * st
    n_out[5] = (cn5 + (p[NM_LIN + 5] + p[NM_QUAD + 5] * abs(q3)) * q3) + 0.0


NOMINAL_MODELS: tuple[str, ...] = ("plant", "derived", "lab_sim", "rigid")
"""What the controller's model M, C, D, g of Eq. 1 is (scenario ``[controller] nominal_model``):

* ``plant`` (default): the nominal values of the plant's own parameter set (``[model] parameters``);
* ``derived`` / ``lab_sim``: the nominal values of that named set (:mod:`ucat_twin.core.paramsets`),
  whatever the plant is (``lab_sim`` is the model every SMC run used before this choice existed);
* ``rigid``: the rigid body only: the plant set's mass and inertia, no added mass, no damping.
  g(eta) is kept (a documented choice): weight, buoyancy and the centre of buoyancy are hydrostatics
  that a designer who knows the rigid body and its trim knows too; only the hydrodynamic terms
  (added mass M_A, its Coriolis part C_A, and D) are dropped. C(nu) is then C_RB(nu)."""

SCALE_MAX = 10.0
"""-, the largest factor of :class:`NominalScale` (Twin: a guard against typos; mismatch studies
go to a few times the nominal)."""


@dataclass(frozen=True)
class NominalScale:
    """Factors on the controller's model, per degree of freedom, for model-mismatch studies
    (scenario ``[controller] nominal_scale = { mass_x = 1.2, damping_psi = 0.5 }``): the model's
    M = (M_RB + M_A) diag(mass_x, mass_y, mass_z, inertia_phi, inertia_theta, inertia_psi) (the
    Coriolis matrix C(nu), linear in M, follows; the weight W = m g of g(eta) does not: it is the
    gravity on the mass, not its inertia) and D = (D_l + d_q |nu|) diag(damping_x, ..., damping_psi).
    Inertia factors in (0, SCALE_MAX] (M must stay invertible), damping factors in [0, SCALE_MAX]
    (0: a model without that damping). All 1.0: the model unchanged (bit for bit)."""

    mass_x: float = 1.0
    """-, factor on M's surge entry m - X_udot."""
    mass_y: float = 1.0
    """-, factor on M's sway entry m - Y_vdot."""
    mass_z: float = 1.0
    """-, factor on M's heave entry m - Z_wdot."""
    inertia_phi: float = 1.0
    """-, factor on M's roll entry I_xx - K_pdot."""
    inertia_theta: float = 1.0
    """-, factor on M's pitch entry I_yy - M_qdot."""
    inertia_psi: float = 1.0
    """-, factor on M's yaw entry I_zz - N_rdot."""
    damping_x: float = 1.0
    """-, factor on the surge damping (linear and quadratic)."""
    damping_y: float = 1.0
    """-, factor on the sway damping."""
    damping_z: float = 1.0
    """-, factor on the heave damping."""
    damping_phi: float = 1.0
    """-, factor on the roll damping."""
    damping_theta: float = 1.0
    """-, factor on the pitch damping."""
    damping_psi: float = 1.0
    """-, factor on the yaw damping."""

    def __post_init__(self):
        for f in fields(self):
            v = getattr(self, f.name)
            lo_open = not f.name.startswith("damping_")
            ok = (isinstance(v, (int, float)) and not isinstance(v, bool) and math.isfinite(v)
                  and (v > 0.0 if lo_open else v >= 0.0) and v <= SCALE_MAX)
            if not ok:
                raise ConfigError(f"NominalScale.{f.name} = {v!r} is invalid; allowed: a number in "
                                  f"{'(' if lo_open else '['}0, {SCALE_MAX:g}]")

    @property
    def inertia(self) -> tuple[float, ...]:
        """The six factors on M's diagonal (x, y, z, phi, theta, psi)."""
        return tuple(float(getattr(self, n)) for n in SCALE_AXES[:6])

    @property
    def damping(self) -> tuple[float, ...]:
        """The six factors on D's diagonal (x, y, z, phi, theta, psi)."""
        return tuple(float(getattr(self, n)) for n in SCALE_AXES[6:])

    def changed(self) -> dict[str, float]:
        """The factors that are not 1.0, by name (what a scenario writes)."""
        return {n: float(getattr(self, n)) for n in SCALE_AXES if getattr(self, n) != 1.0}


SCALE_AXES: tuple[str, ...] = tuple(f.name for f in fields(NominalScale))
"""The axes of :class:`NominalScale`: mass_x, mass_y, mass_z, inertia_phi, inertia_theta,
inertia_psi (M's diagonal), damping_x ... damping_psi (D's diagonal), DOFs in DOF_NAMES order."""
assert [n.split("_")[1] for n in SCALE_AXES] == list(DOF_NAMES) * 2


def scale_allowed(axis: str) -> tuple[float, float, bool]:
    """(lo, hi, lo_open) of a NominalScale axis."""
    return 0.0, SCALE_MAX, not axis.startswith("damping_")


@functools.lru_cache(maxsize=None)
def _set_hull(name: str) -> HullParams:
    """The HullParams of a named parameter set at its nominal values (immutable, so cached)."""
    from ucat_twin.core.paramsets import parameter_set

    return parameter_set(name).hull


def model_hull(nominal_model: str = "plant", plant_parameters: str | None = None) -> HullParams:
    """The HullParams the controller's model is built from (:data:`NOMINAL_MODELS`);
    ``plant_parameters``: the plant's parameter set name (default the default set)."""
    from ucat_twin.core.paramsets import DEFAULT_SET, PARAMETER_SETS

    plant = DEFAULT_SET if plant_parameters is None else plant_parameters
    if plant not in PARAMETER_SETS:
        raise ConfigError(f"plant parameter set {plant!r} is unknown; allowed: {', '.join(PARAMETER_SETS)}")
    if nominal_model == "plant":
        return _set_hull(plant)
    if nominal_model in PARAMETER_SETS:
        return _set_hull(nominal_model)
    if nominal_model == "rigid":
        return replace(_set_hull(plant), added_mass=(0.0,) * 6, quadratic_damping=(0.0,) * 6)
    raise ConfigError(f"nominal_model {nominal_model!r} is unknown; allowed: {', '.join(NOMINAL_MODELS)}")


def controller_model(nominal_model: str = "plant", plant_parameters: str | None = None,
                     scale: "NominalScale | None" = None) -> "NominalModel":
    """The controller's model (module docstring): :data:`NOMINAL_MODELS` ``nominal_model`` of a
    plant whose parameter set is ``plant_parameters`` (default the default set, ``derived``),
    scaled per axis by ``scale`` (:class:`NominalScale`)."""
    return NominalModel(model_hull(nominal_model, plant_parameters), scale=scale)


def _vec6(name: str, value) -> np.ndarray:
    v = np.asarray(value, dtype=float).reshape(-1)
    if v.shape != (6,) or not np.all(np.isfinite(v)):
        raise ConfigError(f"{name} must be 6 finite numbers, got {value!r}")
    return v


def _vec(value) -> np.ndarray:
    return np.ascontiguousarray(np.asarray(value, dtype=float).reshape(6))


def _trig(eta) -> tuple[float, float, float, float]:
    _, _, _, phi, theta, _ = np.asarray(eta, dtype=float).reshape(6).tolist()
    return math.cos(phi), math.sin(phi), math.cos(theta), math.sin(theta)


class NominalModel:
    """Fossen model of Eq. 1 from HullParams (the controller's belief, not the twin's physics).

    Attributes: ``M`` (6, 6) = M_RB + M_A (times ``scale``'s inertia factors), ``M_rb``, ``M_a``,
    ``weight`` W (N), ``buoyancy`` B (N), ``r_b`` (3,) m, ``quadratic_damping`` (6,),
    ``linear_damping`` (6,) (times ``scale``'s damping factors); ``params`` the packed ``NOMINAL_P``
    row the kernels read (built once, at construction, never mutated). ``NominalModel()`` is the
    HullParams defaults, the ``lab_sim`` set; the controller's model of a scenario comes from
    :func:`controller_model`.
    """

    def __init__(self, hull: HullParams = HullParams(), *, gravity: float = GRAVITY, linear_damping=None,
                 scale: NominalScale | None = None):
        if not isinstance(hull, HullParams):
            raise ConfigError(f"hull must be a HullParams, got {type(hull).__name__}")
        if not (np.isfinite(hull.mass) and hull.mass > 0):
            raise ConfigError(f"HullParams.mass must be a finite number > 0 kg, got {hull.mass!r}")
        inertia = np.asarray(hull.inertia, dtype=float)
        if inertia.shape != (3,) or not np.all(np.isfinite(inertia)) or np.any(inertia <= 0):
            raise ConfigError(f"HullParams.inertia must be 3 finite numbers > 0 kg m^2, got {hull.inertia!r}")
        added = _vec6("HullParams.added_mass", hull.added_mass)
        if np.any(added < 0):
            raise ConfigError(f"HullParams.added_mass must be >= 0 (magnitudes), got {hull.added_mass!r}")
        dq = _vec6("HullParams.quadratic_damping", hull.quadratic_damping)
        if np.any(dq < 0):
            raise ConfigError(f"HullParams.quadratic_damping must be >= 0, got {hull.quadratic_damping!r}")
        dl = np.zeros(6) if linear_damping is None else _vec6("linear_damping", linear_damping)
        if np.any(dl < 0):
            raise ConfigError(f"linear_damping must be >= 0, got {linear_damping!r}")
        if scale is not None and not isinstance(scale, NominalScale):
            raise ConfigError(f"scale must be a NominalScale, got {type(scale).__name__}")
        self.hull = hull
        self.scale = scale if scale is not None else NominalScale()
        m = float(hull.mass)
        self.M_rb = np.diag([m, m, m, *inertia])  # Fossen Eq. 3.44 at the CG
        self.M_a = np.diag(added)  # Fossen Eq. 6.50, diagonal
        self.M = self.M_rb + self.M_a  # Eq. 1's M
        if self.scale.inertia != (1.0,) * 6:  # mismatch studies: M's diagonal scaled per DOF
            self.M = self.M * np.asarray(self.scale.inertia)[:, None]
        if self.scale.damping != (1.0,) * 6:
            dq = dq * np.asarray(self.scale.damping)
            dl = dl * np.asarray(self.scale.damping)
        self.M.setflags(write=False)  # constant: M_inv and params are derived from it
        self.M_inv = np.linalg.inv(self.M)
        self.quadratic_damping = dq
        self.linear_damping = dl
        self.weight = m * float(gravity)  # W, N
        self.buoyancy = self.weight + float(hull.net_buoyancy)  # B, N
        self.r_b = np.array([0.0, 0.0, -float(hull.bg)])  # m, CB above CG (z down)
        diagonal = bool(np.array_equal(self.M, np.diag(np.diagonal(self.M))))
        self.params = NOMINAL_P.pack(diag=1.0 if diagonal else 0.0, m=self.M, lin=dl, quad=dq,
                                     weight=self.weight, buoyancy=self.buoyancy, zb=self.r_b[2])
        self.params.setflags(write=False)

    def coriolis(self, nu) -> np.ndarray:
        """C(nu) = C_RB(nu) + C_A(nu), (6, 6), Fossen 2011 Eq. 6.43 (skew-symmetric)."""
        c = np.empty((6, 6))
        nominal_coriolis_kernel(self.params, _vec(nu), c)
        return c

    def damping(self, nu) -> np.ndarray:
        """D(nu) = D_l + diag(d_q |nu|), (6, 6)."""
        d = np.empty((6, 6))
        nominal_damping_kernel(self.params, _vec(nu), d)
        return d

    def restoring(self, eta) -> np.ndarray:
        """g(eta), (6,), Fossen 2011 Eq. 4.6 with r_g = 0, r_b = [0, 0, -BG]."""
        g = np.empty(6)
        nominal_restoring_kernel(self.params, *_trig(eta), g)
        return g

    def n(self, eta, nu) -> np.ndarray:
        """n(eta, nu) = C(nu) nu + D(nu) nu + g(eta), (6,) (Eq. 1), through :func:`nominal_n_kernel`."""
        out = np.empty(6)
        nominal_n_kernel(self.params, _vec(nu), *_trig(eta), out)
        return out

    def m_diagonal(self) -> list[float] | None:
        """M's diagonal as 6 floats when M is diagonal (else None)."""
        return np.diagonal(self.M).tolist() if self.params[NM_DIAG] != 0.0 else None

    def n_list(self, nu, cf: float, sf: float, ct: float, st: float) -> list[float]:
        """n(eta, nu) of Eq. 1 as 6 floats from the cos/sin of phi and theta (the kernel's inputs)."""
        out = np.empty(6)
        nominal_n_kernel(self.params, _vec(nu), cf, sf, ct, st, out)
        return out.tolist()

    def acceleration(self, eta, nu, tau) -> np.ndarray:
        """nu' = M^-1 (tau - n(eta, nu)), (6,) (Eq. 1): for test simulations of the loop."""
        return self.M_inv @ (np.asarray(tau, dtype=float) - self.n(eta, nu))

    def summary(self) -> dict:
        """The model's numbers as plain data (metrics.json): M's diagonal (kg, kg m^2), the
        quadratic and linear damping (per DOF), the net buoyancy B - W (N) and BG (m)."""
        return {"mass_diagonal": np.diagonal(self.M).tolist(),
                "quadratic_damping": self.quadratic_damping.tolist(),
                "linear_damping": self.linear_damping.tolist(),
                "net_buoyancy": float(self.buoyancy - self.weight), "bg": float(-self.r_b[2])}


__all__ = ["NominalModel", "NominalScale", "NOMINAL_MODELS", "SCALE_AXES", "SCALE_MAX", "scale_allowed",
           "controller_model", "model_hull", "skew", "NOMINAL_P", "NOMINAL_P_SIZE", "NM_DIAG", "NM_M", "NM_LIN", "NM_QUAD",
           "NM_W", "NM_B", "NM_ZB", "nominal_n_kernel", "nominal_coriolis_kernel", "nominal_damping_kernel",
           "nominal_restoring_kernel"]
