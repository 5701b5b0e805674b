"""The robot's MuJoCo model: fin geometry of Eq. 5, loading ``models/ucat.xml``, and variants.

Geometry (Fossen body frame, x forward, y starboard, z down; fin order FR, RR, RL, FL):

* fin i has the sign pair (sx_i, sy_i) = FR (+1, -1), RR (-1, -1), RL (-1, +1), FL (+1, +1) of
  Eq. 5, so its thrust direction at zero-direction phi is
  ``d_i(phi) = (sx_i cos(psi_f) cos(phi), sy_i sin(psi_f) cos(phi), sin(phi))``  (Eq. 5);
* its hinge axis is ``a_i = h_i x z_hat`` with ``h_i = d_i(0)``: turning the fin by +phi about
  ``a_i`` takes ``h_i`` to ``d_i(phi)``, so the hinge angle *is* the fin angle of Eq. 4 (positive
  pushes down, z being down);
* its hinge point is ``(sx_i mount_x, -sy_i mount_y, mount_z)``: FR at (+0.226, +0.096, 0), i.e.
  front and starboard (Lab sim, the ``lab_sim`` set; the ``derived`` set puts it at (0.26, 0.15, 0),
  so that the effective roll and pitch arms are Eq. 5's M_Phi and M_theta);
* the blade (span along ``a_i``, chord along ``-h_i``) points away from the thrust, like a flapping
  tail, its centroid ``r_c`` from the axis (Table 1).

The thrust of each fin acts on the hull at its hinge point (see :mod:`ucat_twin.plant.twin`), so the
twin's true wrench map has the structure of Eq. 5 with moment arms that follow from this geometry
(:func:`effective_moment_arms`); the controller's Eq. 5 uses the paper's M_Phi, M_theta, M_psi.

The MJCF lives in ``models/ucat.xml`` (MuJoCo frames, z up). :func:`build_spec` loads it and
writes every number that derives from the parameters into the spec (so variants are made from
parameters, never by copying XML); :func:`build_model` compiles it, adds the pool when asked and
applies the fluid settings that MJCF cannot express (:func:`apply_model_overrides`). Frame
conversion uses :mod:`ucat_twin.core.frames` only.
"""

from __future__ import annotations

import copy
from collections import OrderedDict

import math
from dataclasses import dataclass
from pathlib import Path

import mujoco
import numpy as np

from ucat_twin.core.errors import ConfigError
from ucat_twin.core.frames import S, rotmat_to_quat, vec_to_mj
from ucat_twin.core.resources import data_dir
from ucat_twin.core.params import FIN_NAMES, FIN_SIGNS, GRAVITY, N_FINS, FinParams, HullParams, SimParams, WaterParams, fin_index

MODELS_DIR = data_dir("models")
"""Folder of the MJCF files (the repository's models/, shipped in the wheel as ucat_twin/models)."""
ROBOT_XML = MODELS_DIR / "ucat.xml"
"""The robot's MJCF."""

COB_MASS = 1e-3
"""kg, mass of the tiny body that carries the buoyancy at the centre of buoyancy (Twin: a carrier
of the ``gravcomp`` force, not a physical part; its weight is compensated like the rest)."""

ANCHOR_BODY = "anchor"
"""Mocap frame at the hull (moved there every control tick by the twin)."""
HULL_BODY = "hull"
ATTITUDE_JOINT = "attitude"
"""Ball joint of the hull (attitude; its dofs are body-frame angular velocity)."""
SLIDE_JOINTS = ("surge", "sway", "heave")
"""Slides of the hull along its own (MuJoCo body) x, y, z axes, after the ball joint."""
COB_BODY = "cob"
HULL_FLUID_GEOM = "hull_fluid"
COB_FLUID_GEOM = "cob_fluid"
RIG_WELD = "rig"
"""Weld of the hull to the anchor in a rig model (build_model(rig=True))."""


def fin_body_name(name: str) -> str:
    return f"fin_{name}"


def hinge_name(name: str) -> str:
    return f"hinge_{name}"


def blade_name(name: str) -> str:
    return f"blade_{name}"


def servo_name(name: str) -> str:
    """Position servo of a fin: activation = angle set-point, ctrl = its rate (integrator)."""
    return f"servo_{name}"


def damper_name(name: str) -> str:
    """Velocity servo of a fin: kv (ctrl - qdot), ctrl = the set-point's rate (velocity feed-forward)."""
    return f"damper_{name}"


# --------------------------------------------------------------------------------------------
# Eq. 5 geometry (Fossen body frame, pure NumPy)
# --------------------------------------------------------------------------------------------
def _index(fin: int | str) -> int:
    if isinstance(fin, str):
        return fin_index(fin)  # ConfigError naming the fins
    if fin not in range(N_FINS):
        raise ConfigError(f"fin index {fin!r} is out of range; allowed: "
                          f"{', '.join(map(str, range(N_FINS)))} ({', '.join(FIN_NAMES)})")
    return int(fin)


def thrust_direction(fin: int | str, zero_direction: float, params: FinParams = FinParams()) -> np.ndarray:
    """Unit thrust direction d_i(phi) of fin i in the body frame (Eq. 5's column for f_i = 1)."""
    sx, sy = FIN_SIGNS[_index(fin)]
    c = math.cos(zero_direction)
    return np.array(
        [sx * math.cos(params.psi_f) * c, sy * math.sin(params.psi_f) * c, math.sin(zero_direction)]
    )


def hinge_axis(fin: int | str, params: FinParams = FinParams()) -> np.ndarray:
    """Hinge axis a_i = h_i x z_hat of fin i (body frame); +phi about it turns h_i towards +z."""
    h = thrust_direction(fin, 0.0, params)
    return np.cross(h, [0.0, 0.0, 1.0])


def mount_point(fin: int | str, params: FinParams = FinParams()) -> np.ndarray:
    """Hinge point of fin i in the body frame, m (FR front-starboard: (+x, +y))."""
    sx, sy = FIN_SIGNS[_index(fin)]
    return np.array([sx * params.mount_x, -sy * params.mount_y, params.mount_z])


def fin_frame(fin: int | str, params: FinParams = FinParams()) -> np.ndarray:
    """Rotation (columns = fin axes in the body frame, Fossen) of fin i at hinge angle 0:
    x_f = -h_i (chord, from the axis out to the blade), y_f = a_i (hinge axis), z_f = z_hat."""
    h = thrust_direction(fin, 0.0, params)
    a = hinge_axis(fin, params)
    return np.column_stack([-h, a, np.cross(-h, a)])


def fin_wrench_matrix(params: FinParams = FinParams()) -> np.ndarray:
    """(6, 8) map from [H_1..H_4, V_1..V_4] (H_i = f_i cos phi_i, V_i = f_i sin phi_i, the
    variables of Eq. 6) to the body wrench [X, Y, Z, K, M, N] about the centre of gravity, with
    each thrust acting at its fin's hinge point: the twin's true version of Eq. 5."""
    b = np.zeros((6, 8))
    for i in range(N_FINS):
        r = mount_point(i, params)
        dh = thrust_direction(i, 0.0, params)  # unit H direction
        dv = np.array([0.0, 0.0, 1.0])  # unit V direction
        b[:3, i], b[3:, i] = dh, np.cross(r, dh)
        b[:3, 4 + i], b[3:, 4 + i] = dv, np.cross(r, dv)
    return b


@dataclass(frozen=True)
class MomentArms:
    """The twin's effective moment arms (m), in the form of Eq. 5, beside the paper's values."""

    m_phi: float
    m_theta: float
    m_psi: float
    paper_m_phi: float = 0.15
    paper_m_theta: float = 0.26
    paper_m_psi: float = 0.29


def effective_moment_arms(params: FinParams = FinParams()) -> MomentArms:
    """M_Phi, M_theta, M_psi of the twin's geometry, read off :func:`fin_wrench_matrix` (so they are
    what the twin applies): roll and pitch from a fin's vertical force, yaw from its horizontal one
    (tau_psi = M_psi * H in Eq. 5). With the default geometry they are mount_y, mount_x and
    mount_x sin(psi_f) + mount_y cos(psi_f)."""
    from ucat_twin.core.params import AllocationParams

    b = fin_wrench_matrix(params)
    a = AllocationParams()
    # Eq. 5: tau_Phi = M_Phi (V1 + V2 - V3 - V4), tau_theta = M_theta (-V1 + V2 + V3 - V4),
    # tau_psi = M_psi (-H1 + H2 - H3 + H4): average |entry| over the four fins.
    m_phi = float(np.mean(np.abs(b[3, 4:])))
    m_theta = float(np.mean(np.abs(b[4, 4:])))
    m_psi = float(np.mean(np.abs(b[5, :4])))
    return MomentArms(m_phi, m_theta, m_psi, a.m_phi, a.m_theta, a.m_psi)


# --------------------------------------------------------------------------------------------
# Mass properties
# --------------------------------------------------------------------------------------------
def blade_inertia(params: FinParams = FinParams()) -> np.ndarray:
    """Diagonal inertia (kg m^2) of a blade about its centroid in the fin frame (x chord, y span,
    z thickness): a uniform plate."""
    m, c, s, t = params.mass, params.blade_chord, params.blade_span, params.blade_thickness
    return m / 12.0 * np.array([s * s + t * t, c * c + t * t, c * c + s * s])


def hull_inertia(hull: HullParams = HullParams(), fin: FinParams = FinParams()) -> np.ndarray:
    """Diagonal inertia of the hull body alone, so that hull + fins (at hinge angle 0) + buoyancy
    carrier have the robot's inertia ``hull.inertia`` about the centre of gravity (parallel axes).
    The fins' products of inertia cancel by the fore-aft and port-starboard symmetry."""
    total = np.zeros((3, 3))
    ib = np.diag(blade_inertia(fin))
    for i in range(N_FINS):
        rf = fin_frame(i, fin)
        c = mount_point(i, fin) + rf @ np.array([fin.r_c, 0.0, 0.0])
        total += rf @ ib @ rf.T + fin.mass * (c @ c * np.eye(3) - np.outer(c, c))
    c = np.array([0.0, 0.0, -hull.bg])
    total += COB_MASS * (c @ c * np.eye(3) - np.outer(c, c))
    inertia = np.array(hull.inertia) - np.diag(total)
    if np.any(inertia <= 0) or inertia[0] + inertia[1] < inertia[2] or inertia[0] + inertia[2] < inertia[1] or inertia[1] + inertia[2] < inertia[0]:
        raise ConfigError(
            f"hull.inertia={hull.inertia} minus the fins' share leaves {tuple(np.round(inertia, 6))}, "
            "which is not a valid inertia; allowed: positive values obeying the triangle inequality"
        )
    return inertia


def hull_mass(hull: HullParams = HullParams(), fin: FinParams = FinParams()) -> float:
    """kg, mass of the hull body alone (robot mass minus fins and buoyancy carrier)."""
    m = hull.mass - N_FINS * fin.mass - COB_MASS
    if m <= 0:
        raise ConfigError(
            f"hull.mass={hull.mass} kg must exceed the four fins' mass 4 x fin.mass={4 * fin.mass} kg; "
            "allowed: hull.mass > 4 fin.mass"
        )
    return m


def cob_gravcomp(hull: HullParams = HullParams(), fin: FinParams = FinParams()) -> float:
    """gravcomp of the buoyancy carrier: it lifts the hull's and its own weight plus the net
    buoyancy (the fins carry gravcomp = 1 each, neutral), so the robot's net vertical force is
    ``hull.net_buoyancy`` up, acting ``hull.bg`` above the centre of gravity."""
    return ((hull_mass(hull, fin) + COB_MASS) * GRAVITY + hull.net_buoyancy) / (COB_MASS * GRAVITY)


# --------------------------------------------------------------------------------------------
# Spec and model
# --------------------------------------------------------------------------------------------
def _check_params(hull: HullParams, fin: FinParams, water: WaterParams, sim: SimParams) -> None:
    def positive(name, value):
        if not (isinstance(value, (int, float)) and math.isfinite(value) and value > 0):
            raise ConfigError(f"{name}={value!r} is invalid; allowed: a finite number > 0")

    positive("hull.mass", hull.mass)
    for k, v in enumerate(hull.inertia):
        positive(f"hull.inertia[{k}]", v)
    for k, v in enumerate(hull.fluid_semi_axes):
        positive(f"hull.fluid_semi_axes[{k}]", v)
    for k, v in enumerate(hull.added_mass):
        if not (math.isfinite(v) and v >= 0):
            raise ConfigError(f"hull.added_mass[{k}]={v!r} is invalid; allowed: a finite number >= 0")
    if not (math.isfinite(hull.bg) and hull.bg >= 0):
        raise ConfigError(f"hull.bg={hull.bg!r} m is invalid; allowed: a finite number >= 0")
    if not math.isfinite(hull.net_buoyancy):
        raise ConfigError(f"hull.net_buoyancy={hull.net_buoyancy!r} N is invalid; allowed: a finite number")
    for name in ("mass", "blade_span", "blade_chord", "blade_thickness", "r_c", "omega", "servo_kp", "servo_kv",
                 "servo_torque_max"):
        positive(f"fin.{name}", getattr(fin, name))
    if not (math.isfinite(fin.added_inertia) and fin.added_inertia >= 0):
        raise ConfigError(f"fin.added_inertia={fin.added_inertia!r} kg m^2 is invalid; allowed: >= 0")
    if fin.r_c < fin.blade_chord / 2:
        raise ConfigError(
            f"fin.r_c={fin.r_c} m puts the blade (chord {fin.blade_chord} m) across the hinge axis; "
            "allowed: r_c >= blade_chord / 2"
        )
    positive("water.density", water.density)
    if not (math.isfinite(water.viscosity) and water.viscosity >= 0):
        raise ConfigError(f"water.viscosity={water.viscosity!r} is invalid; allowed: a finite number >= 0")
    positive("sim.timestep", sim.timestep)


def build_spec(
    hull: HullParams = HullParams(),
    fin: FinParams = FinParams(),
    water: WaterParams = WaterParams(),
    sim: SimParams = SimParams(),
    model_path: str | Path | None = None,
) -> mujoco.MjSpec:
    """The robot's spec: ``models/ucat.xml`` (or ``model_path``) with every parameter-derived
    number written from the parameters (MuJoCo frames; converted through :mod:`ucat_twin.core.frames`)."""
    _check_params(hull, fin, water, sim)
    path = Path(model_path) if model_path is not None else ROBOT_XML
    if not path.is_file():
        raise ConfigError(f"model_path={str(path)!r} does not exist; allowed: an MJCF file of the robot")
    try:
        spec = mujoco.MjSpec.from_file(str(path))
    except Exception as e:  # MuJoCo's own parse errors
        raise ConfigError(f"model_path={str(path)!r} cannot be parsed as MJCF: {e}") from None

    def need(kind: str, name: str):
        el = getattr(spec, kind)(name)
        if el is None:
            raise ConfigError(f"model_path={str(path)!r} has no {kind} named {name!r}; the twin needs it")
        return el

    spec.option.timestep = sim.timestep
    spec.option.density = water.density
    spec.option.viscosity = water.viscosity
    spec.option.gravity = [0.0, 0.0, -GRAVITY]

    body = need("body", HULL_BODY)
    body.mass = hull_mass(hull, fin)
    body.ipos = [0.0, 0.0, 0.0]
    body.iquat = [1.0, 0.0, 0.0, 0.0]
    body.inertia = list(hull_inertia(hull, fin))
    body.explicitinertial = True
    g = need("geom", HULL_FLUID_GEOM)
    g.size = list(hull.fluid_semi_axes)
    g.fluid_coefs = list(hull.fluid_coef)
    g.fluid_ellipsoid = 1
    # The hull's 6 dofs: a ball joint (body-frame angular velocity) and three slides along the
    # body axes, under a mocap anchor that the twin keeps at the hull: body-frame translational
    # dofs, so the added mass X_udot, Y_vdot, Z_wdot is their armature, exactly (see ucat_twin.plant.twin).
    anchor = need("body", ANCHOR_BODY)
    if not anchor.mocap or body.parent is None or body.parent.name != ANCHOR_BODY:
        raise ConfigError(
            f"model_path={str(path)!r}: body {HULL_BODY!r} must be the child of a mocap body {ANCHOR_BODY!r}"
        )
    kinds = [j.type for j in body.joints]
    expected = [mujoco.mjtJoint.mjJNT_BALL] + [mujoco.mjtJoint.mjJNT_SLIDE] * 3
    if kinds != expected or [j.name for j in body.joints] != [ATTITUDE_JOINT, *SLIDE_JOINTS]:
        raise ConfigError(
            f"model_path={str(path)!r}: body {HULL_BODY!r} needs the joints ball {ATTITUDE_JOINT!r} then "
            f"slides {', '.join(SLIDE_JOINTS)} (got {[j.name for j in body.joints]})"
        )
    for j, axis, ma in zip(body.joints[1:], np.eye(3), hull.added_mass[:3]):
        j.axis = list(axis)
        j.armature = ma

    cob = need("body", COB_BODY)
    cob.pos = list(vec_to_mj(np.array([0.0, 0.0, -hull.bg])))  # Fossen z down: -bg is above the CoG
    cob.mass = COB_MASS
    cob.inertia = [1e-9, 1e-9, 1e-9]
    cob.explicitinertial = True
    cob.gravcomp = cob_gravcomp(hull, fin)

    ib = blade_inertia(fin)
    for i, name in enumerate(FIN_NAMES):
        fb = need("body", fin_body_name(name))
        rf_mj = S @ fin_frame(i, fin) @ S  # fin frame (MuJoCo convention) in the hull's MuJoCo frame
        fb.pos = list(vec_to_mj(mount_point(i, fin)))
        fb.quat = list(rotmat_to_quat(rf_mj))
        fb.mass = fin.mass
        fb.ipos = [fin.r_c, 0.0, 0.0]
        fb.iquat = [1.0, 0.0, 0.0, 0.0]
        fb.inertia = list(ib)
        fb.explicitinertial = True
        fb.gravcomp = 1.0  # fins neutrally buoyant at their own centroid
        j = need("joint", hinge_name(name))
        j.axis = list(vec_to_mj(np.array([0.0, 1.0, 0.0])))  # fin frame y (Fossen) = hinge axis a_i
        j.armature = fin.added_inertia
        j.actfrclimited = True
        j.actfrcrange = [-fin.servo_torque_max, fin.servo_torque_max]
        bl = need("geom", blade_name(name))
        bl.pos = [fin.r_c, 0.0, 0.0]
        bl.size = [fin.blade_chord / 2, fin.blade_span / 2, fin.blade_thickness / 2]
        bl.fluid_coefs = list(fin.fluid_coef)
        bl.fluid_ellipsoid = 1
        root = spec.geom(f"root_{name}")  # visual rod along the hinge axis (optional)
        if root is not None:
            root.size = [root.size[0], fin.blade_span / 2, 0.0]
        sv = need("actuator", servo_name(name))
        sv.gainprm[0] = fin.servo_kp
        sv.biasprm[1] = -fin.servo_kp
        sv.biasprm[2] = 0.0
        dm = need("actuator", damper_name(name))
        dm.gainprm[0] = fin.servo_kv
        dm.biasprm[2] = -fin.servo_kv
    return spec


def apply_model_overrides(model: mujoco.MjModel, hull: HullParams = HullParams(), water: WaterParams = WaterParams()) -> None:
    """Settings that MJCF cannot express, written into the compiled model.

    Added inertia K_pdot, M_qdot, N_rdot: armature of the ball joint's dofs, which are body-frame
    angular velocities, so it is exact and constant (MJCF has one armature value for all three
    dofs of a ball joint). X_udot, Y_vdot, Z_wdot are the slides' armature (set in the spec).

    Fluid: ``geom_fluid`` per geom = [interaction, C_blunt, C_slender, C_angular, C_Kutta, C_Magnus,
    virtual mass (3), virtual inertia (3)], the virtual ones per unit fluid density, which the
    compiler derives from the ellipsoid's shape. MuJoCo's ellipsoid model uses them only in the
    velocity-dependent added-mass terms (it leaves out the term in the acceleration):
    f = (m_A v) x w, g = (m_A v) x v + (I_A w) x w, i.e. exactly -C_A(nu_r) nu_r of Fossen's model
    for a diagonal added mass. So:

    * hull: the reference added mass (X_udot .. N_rdot, HullParams.added_mass) replaces the
      calibration ellipsoid's, so the twin's Coriolis and Munk terms are the reference model's
      (the acceleration part is carried by armature, see ucat_twin.plant.twin);
    * blades: zero. A flat blade turning about an axis off its centre gets from the stateless
      Kirchhoff terms a force m_A r phidot^2 along its chord that never changes sign (a few N at
      full amplitude, like a second thrust), which the drag model of the thrust already stands
      for; the blade's added inertia is exact as hinge armature (FinParams.added_inertia);
    * the buoyancy carrier: zero (it has no fluid forces at all).

    ``mj_setConst`` recomputes ``geom_fluid`` (and overwrites the data's qpos with qpos0: the twin
    never calls it); call this again after it.
    """
    va = model.jnt_dofadr[model.joint(ATTITUDE_JOINT).id]
    model.dof_armature[va : va + 3] = hull.added_mass[3:]
    for name, ma in zip(SLIDE_JOINTS, hull.added_mass[:3]):
        model.dof_armature[model.jnt_dofadr[model.joint(name).id]] = ma
    rho = water.density
    g = model.geom(HULL_FLUID_GEOM).id
    model.geom_fluid[g, 6:9] = np.array(hull.added_mass[:3]) / rho
    model.geom_fluid[g, 9:12] = np.array(hull.added_mass[3:]) / rho
    model.geom_fluid[model.geom(COB_FLUID_GEOM).id, 1:12] = 0.0
    for name in FIN_NAMES:
        model.geom_fluid[model.geom(blade_name(name)).id, 6:12] = 0.0


def build_model(
    *,
    hull: HullParams = HullParams(),
    fin: FinParams = FinParams(),
    water: WaterParams = WaterParams(),
    sim: SimParams = SimParams(),
    scene: bool | str = False,
    model_path: str | Path | None = None,
    rig: bool = False,
) -> mujoco.MjModel:
    """Compile the robot (and a scene: the pool when ``scene`` is True, or the kind it names, see
    ucat_twin.plant.scene.add_scene) from the parameters, fluid overrides applied.
    ``rig``: the hull welded to the anchor by a nearly hard weld (a load cell: the thrust and towing
    rigs of :mod:`ucat_twin.plant.rig`, ``Twin(clamped=True)``)."""
    spec = build_spec(hull, fin, water, sim, model_path)
    if rig:
        spec.add_equality(
            name=RIG_WELD,
            type=mujoco.mjtEq.mjEQ_WELD,
            objtype=mujoco.mjtObj.mjOBJ_BODY,
            name1=HULL_BODY,
            name2=ANCHOR_BODY,
            solref=[2.0 * sim.timestep, 1.0],
            solimp=[0.9999, 0.9999, 0.001, 0.5, 2.0],  # nearly hard: a stiff load cell
        )
    if scene:
        from ucat_twin.plant.scene import add_scene  # the scene (True = the pool); imported only when used

        add_scene(spec, water, scene)
        add_hull_camera(spec)
    try:
        model = spec.compile()
    except Exception as e:
        raise ConfigError(f"the robot model does not compile: {e}") from None
    apply_model_overrides(model, hull, water)
    return model


HULL_CAMERA = "hull_camera"
"""The robot's onboard camera (a fixed camera of the ``hull`` body, added with a scene), looking down."""


def hull_camera_pose_mj(position_body_ned=(0.0, 0.0, 0.11)) -> tuple[np.ndarray, np.ndarray]:
    """(pos, quat) of the onboard camera in the hull's MuJoCo body frame for an optical centre at
    ``position_body_ned`` (m, Fossen body frame: x forward, y starboard, z down). The camera's
    axes are the body's: it looks along body +z (down), its image right is body +x (forward) and
    its image down body +y (starboard). In OpenCV's camera convention (x right, y down, z along
    the view) that is the Fossen body frame itself; a MuJoCo camera looks along its own -z with
    its y up, i.e. its axes are the MuJoCo body frame's (x forward, y port, z up): the
    quaternion is the identity and only the position converts (S = diag(1, -1, -1))."""
    return np.asarray(vec_to_mj(np.asarray(position_body_ned, float)), float), np.array([1.0, 0.0, 0.0, 0.0])


def add_hull_camera(spec: mujoco.MjSpec, position_body_ned=(0.0, 0.0, 0.11), fovy: float = 60.0) -> None:
    """Add :data:`HULL_CAMERA` to the spec's ``hull`` body (pose of :func:`hull_camera_pose_mj`,
    vertical field of view ``fovy`` in degrees). The defaults are :class:`ucat_twin.plant.camera.CameraParams`'s;
    a camera sensor moves its own copy of the model's camera to its parameters. Visual only: a
    camera adds nothing to the dynamics."""
    hull = spec.body(HULL_BODY)
    if hull is None:
        raise ConfigError(f'spec has no body named "{HULL_BODY}"; the onboard camera needs the robot body')
    pos, quat = hull_camera_pose_mj(position_body_ned)
    hull.add_camera(name=HULL_CAMERA, pos=pos, quat=quat, fovy=float(fovy))


_MODEL_CACHE: "OrderedDict[str, mujoco.MjModel]" = OrderedDict()
MODEL_CACHE_SIZE = 8
"""Compiled models kept by :func:`compiled_model` (the pool's textures make one about 8 MB)."""


def model_key(*, hull: HullParams = HullParams(), fin: FinParams = FinParams(), water: WaterParams = WaterParams(),
              sim: SimParams = SimParams(), scene: bool | str = False, model_path: str | Path | None = None,
              rig: bool = False) -> str:
    """Everything :func:`build_model` compiles a model from, as a string: two twins with equal
    keys have bit-identical models (a model file is keyed by its path, size and modification time)."""
    stamp = None
    if model_path is not None:
        try:
            st = Path(model_path).stat()
            stamp = (str(Path(model_path).resolve()), st.st_size, st.st_mtime_ns)
        except OSError:
            stamp = (str(model_path), None, None)
    return repr((hull, fin, water, sim.timestep, scene, stamp, rig))


def compiled_model(**kwargs) -> mujoco.MjModel:
    """:func:`build_model` through a small cache of compiled models: a fresh copy of the cached
    model (``copy.copy`` of an MjModel is a deep copy in C, about 5 ms against 0.4 s to compile
    the pool), so that callers may change their copy (a dead fin's gains, the current)."""
    key = model_key(**kwargs)
    model = _MODEL_CACHE.get(key)
    if model is None:
        model = build_model(**kwargs)
        _MODEL_CACHE[key] = model
        while len(_MODEL_CACHE) > MODEL_CACHE_SIZE:
            _MODEL_CACHE.popitem(last=False)
    else:
        _MODEL_CACHE.move_to_end(key)
    return copy.copy(model)


__all__ = [
    "HULL_CAMERA",
    "hull_camera_pose_mj",
    "add_hull_camera",
    "model_key",
    "compiled_model",
    "MODEL_CACHE_SIZE",
    "MODELS_DIR",
    "ANCHOR_BODY",
    "HULL_BODY",
    "ATTITUDE_JOINT",
    "SLIDE_JOINTS",
    "ROBOT_XML",
    "FIN_SIGNS",
    "COB_MASS",
    "thrust_direction",
    "hinge_axis",
    "mount_point",
    "fin_frame",
    "fin_wrench_matrix",
    "MomentArms",
    "effective_moment_arms",
    "blade_inertia",
    "hull_inertia",
    "hull_mass",
    "cob_gravcomp",
    "build_spec",
    "build_model",
    "apply_model_overrides",
    "fin_body_name",
    "hinge_name",
    "blade_name",
    "servo_name",
    "damper_name",
]
