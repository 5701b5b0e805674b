"""The robot's onboard camera and its marker fixes (Paper, Sec. 4.1): a camera under the hull looks
down at the pool floor's ArUco markers (:mod:`ucat_twin.plant.scene`), OpenCV detects them and
solves the camera's pose from all detected corners, and the pose of the camera gives the robot's
position (x, y, z) and heading psi in the earth frame (NED).

The paper gives neither the camera's pose nor its optics; the twin's assumptions
(:class:`CameraParams`, the scenario's ``[sensors.camera]``):

* mount: optical centre ``position`` in the body frame (default 0.11 m below the hull's centre,
  1 cm under the hull's lowest point, on its axis), axes the body's: it looks straight down
  along body z, image right = body x (forward), image down = body y (starboard);
* pinhole optics without distortion (the renderer's), ``width`` x ``height`` pixels, vertical
  field of view ``fovy``: fy = fx = (height / 2) / tan(fovy / 2), principal point at the image
  centre (cx = width / 2 - 0.5, cy = height / 2 - 0.5 in OpenCV's pixel-centre coordinates);
* the image: MuJoCo's offscreen ``Renderer`` (EGL headless: set ``MUJOCO_GL=egl`` before MuJoCo
  is imported) from the ``hull_camera`` of the model, in the pool's underwater fog, without
  shadows, reflections or multisampling, then grey; optionally a Gaussian blur of ``blur`` px
  (std) and Gaussian pixel noise of ``noise`` grey levels (std, from ``numpy.random.default_rng(seed)``),
  both off by default;
* detection: ``cv2.aruco.ArucoDetector`` with the floor's dictionary and OpenCV's default
  ``DetectorParameters`` except ``cornerRefinementMethod = CORNER_REFINE_SUBPIX`` (sub-pixel
  corners, window 5 px, the default) and ``adaptiveThreshWinSizeMin = 13`` (thresholding windows
  13 and 23 px instead of 3, 13 and 23: :data:`ADAPTIVE_WINDOW_MIN`) and ``minMarkerPerimeterRate``
  for at least one pixel per cell (:data:`MIN_CELL_PX`: smaller candidates cannot carry their bits
  and decoded as wrong ids of the board); then ``Board.matchImagePoints`` on the floor's board
  (:func:`floor_board`, object points of every marker id from :func:`ucat_twin.plant.scene.marker_layout`)
  and ``cv2.solvePnP(..., flags=SOLVEPNP_SQPNP)`` (the globally optimal least-squares solver; IPPE,
  OpenCV's planar solver, left errors of 10-30 mm on 20-30 markers: it does not minimise the
  reprojection error over more than one marker) on all matched corners;
* a frame with fewer than ``min_markers`` markers gives no fix; a fix whose RMS reprojection error
  exceeds twice the measured corner bound (:data:`REPROJ_REJECT_PX`) is rejected and counted;
* latency: a fix carries the image's time ``t_image`` and ``t_ready = t_image + latency``, the
  stated ``latency`` (default 0.05 s, half the 10 Hz frame period: a Twin choice for exposure,
  transfer and detection on the robot's computer; the twin's own detection time is measured by
  ``bench`` but never used, so that a run stays deterministic).

OpenCV (``opencv-python-headless``, the ``camera`` extra) is imported only when a camera is made;
without it :func:`require_cv2` raises a one-line ConfigError. Public: :class:`CameraParams`,
:class:`Fix`, :class:`CameraSensor` (``CameraSensor(model, params).fix(data, t) -> Fix | None``),
:func:`floor_board`, :func:`camera_matrix`, :func:`place_robot`.
"""

from __future__ import annotations

import copy
import math
from dataclasses import dataclass, field, fields

import numpy as np

from ucat_twin.core.errors import ConfigError
from ucat_twin.core.params import HullParams, PoolParams, WaterParams
from ucat_twin.plant.opencv import require_cv2

__all__ = ["CameraParams", "Fix", "CameraSensor", "require_cv2", "floor_board", "camera_matrix", "place_robot",
           "camera_fields", "min_perimeter_rate", "MIN_CELL_PX", "CORNER_BOUND_PX", "REPROJ_REJECT_PX"]

ADAPTIVE_WINDOW_MIN = 13
"""px, smallest adaptive-threshold window of the detector (OpenCV's default 3): on 66 frames rendered
at depths 0 to 1 m the 3 px window found no marker the 13 and 23 px ones missed (1113 markers
either way) and took a third of the detection time."""

MIN_CELL_PX = 1.0
"""px, narrowest cell (one bit of the marker's grid, border included) of a candidate the detector
may decode: a candidate whose perimeter is under 4 (bits + 2) MIN_CELL_PX pixels has less than one
pixel per cell, so its bits are not in the image (a pattern of cells is sampled below its Nyquist
rate) and any id it decodes to is aliasing. Without this bound OpenCV's default smallest perimeter
(3 % of the image's larger side, 9.6 px at 320 x 240) let a 6 x 3 px dark cell inside one marker's
bit pattern decode as another id of the board, metres away, and pull the pose off by a metre. Set
through ``minMarkerPerimeterRate`` (:func:`min_perimeter_rate`)."""

CORNER_BOUND_PX = 1.5
"""px, the camera's measured corner accuracy: every detected corner lies within this distance of the
true corner projected by the true camera (the round-trip test's bound, tests/test_camera.py), so a
correct fix's RMS reprojection error is at most this (the least-squares pose reprojects no worse than
the true one)."""

REPROJ_REJECT_PX = 2.0 * CORNER_BOUND_PX
"""px, a fix whose RMS reprojection error exceeds twice the corner bound is rejected (no fix) and
counted (``CameraSensor.rejected``): its matched corners cannot all be correct detections. The rule
and its factor were stated from the corner bound before any run was checked against it; the factor
two leaves room for the optional blur and noise of the image model."""

RESOLUTION_RANGE = (32, 4096)
"""px, allowed width and height of the camera image (inclusive)."""
FOVY_RANGE = (0.0, 170.0)
"""deg, allowed vertical field of view: (0, 170]."""


def _param(default, unit: str, doc: str, allowed: str):
    """A camera parameter defined once: default, unit, doc and what is allowed (the field's
    metadata, which the scenario's ``[sensors.camera]`` table and its field list read)."""
    return field(default=default, metadata={"unit": unit, "doc": doc, "allowed": allowed})


_RES_ALLOWED = f"an integer in [{RESOLUTION_RANGE[0]}, {RESOLUTION_RANGE[1]}] px"


@dataclass(frozen=True)
class CameraParams:
    """The onboard camera (the scenario's ``[sensors.camera]`` table): image size, optics, mount,
    image model and the fix rule. Checked on construction (one-line ConfigError naming the field)."""

    width: int = _param(320, "px", "image width", _RES_ALLOWED)
    height: int = _param(240, "px", "image height", _RES_ALLOWED)
    fovy: float = _param(60.0, "deg", "vertical field of view (pinhole, no distortion)", "a number in (0, 170] deg")
    position: tuple[float, float, float] = _param(
        (0.0, 0.0, 0.11), "m", "optical centre in the body frame [forward, starboard, down]; the camera looks "
        "down along body z, image right = forward", "3 finite numbers, outside the hull's ellipsoid "
        "(semi-axes 0.28, 0.165, 0.10 m)")
    latency: float = _param(0.05, "s", "time from the image to the fix being ready (t_ready = t_image + latency)",
                            "a number in [0, 1] s")
    min_markers: int = _param(2, "-", "fewest detected markers that give a fix", "an integer in [1, 288]")
    blur: float = _param(0.0, "px", "std of a Gaussian blur of the image (0 = none)", "a number in [0, 10] px")
    noise: float = _param(0.0, "grey levels", "std of Gaussian pixel noise (0 = none)", "a number in [0, 100] grey levels")

    def __post_init__(self) -> None:
        for name in ("width", "height"):
            v = getattr(self, name)
            if isinstance(v, bool) or not isinstance(v, (int, np.integer)) or not (
                    RESOLUTION_RANGE[0] <= v <= RESOLUTION_RANGE[1]):
                _bad(name, v)
        if isinstance(self.min_markers, bool) or not isinstance(self.min_markers, (int, np.integer)) or not (
                1 <= self.min_markers <= 288):
            _bad("min_markers", self.min_markers)
        for name, lo, hi, lo_open in (("fovy", 0.0, 170.0, True), ("latency", 0.0, 1.0, False),
                                      ("blur", 0.0, 10.0, False), ("noise", 0.0, 100.0, False)):
            v = getattr(self, name)
            ok = isinstance(v, (int, float)) and not isinstance(v, bool) and math.isfinite(v)
            if not ok or v > hi or v < lo or (lo_open and v == lo):
                _bad(name, v)
        p = self.position
        if not (isinstance(p, (tuple, list)) and len(p) == 3 and all(
                isinstance(c, (int, float)) and not isinstance(c, bool) and math.isfinite(c) for c in p)):
            _bad("position", p)
        if inside_hull(p):
            raise ConfigError(f"sensors.camera.position = {list(p)!r} m is inside the hull; allowed: "
                              f"{_meta('position')['allowed']}")


def _meta(name: str) -> dict:
    return next(f for f in fields(CameraParams) if f.name == name).metadata


def _bad(name: str, value) -> None:
    md = _meta(name)
    unit = f" {md['unit']}" if md["unit"] not in ("-", "") else ""
    raise ConfigError(f"sensors.camera.{name} = {value!r}{unit} is not allowed; allowed: {md['allowed']}")


def camera_fields() -> tuple:
    """The dataclass fields of :class:`CameraParams` (name, default, metadata unit/doc/allowed)."""
    return fields(CameraParams)


def inside_hull(position_body_ned, hull: HullParams = HullParams()) -> bool:
    """Whether a body-frame point (m) lies strictly inside the hull's ellipsoid (semi-axes half of
    ``HullParams.size``, the ``hull_shell`` geom)."""
    a = np.asarray(hull.size, float) / 2.0
    return float(np.sum((np.asarray(position_body_ned, float) / a) ** 2)) < 1.0


@dataclass(frozen=True)
class Fix:
    """One camera fix: the robot's pose in the earth frame (NED) from one image."""

    t_image: float
    """s, simulated time of the image."""
    t_ready: float
    """s, when the fix is available to the robot: t_image + CameraParams.latency."""
    x: float
    """m, north."""
    y: float
    """m, east."""
    z: float
    """m, depth (down)."""
    psi: float
    """rad, heading (yaw, ZYX Euler angle of the body in NED), in (-pi, pi]."""
    n_markers: int
    """markers detected and matched to the board."""
    reproj_px: float
    """px, RMS reprojection error of the matched corners under the solved pose."""


def floor_board(water: WaterParams = WaterParams(), pool: PoolParams = PoolParams()):
    """The pool floor as an OpenCV board: ``cv2.aruco.Board`` with, for every marker of
    :func:`ucat_twin.plant.scene.marker_layout`, its id and its four corners (earth NED, m, on
    the floor z = ``water.depth``, ArUco corner order; :meth:`ucat_twin.plant.scene.Marker.corners`)."""
    from ucat_twin.plant.scene import marker_layout

    cv2 = require_cv2()
    markers = marker_layout(water, pool)
    obj = [m.corners(water.depth).astype(np.float32) for m in markers]
    ids = np.array([m.id for m in markers], dtype=np.int32)
    dictionary = cv2.aruco.getPredefinedDictionary(getattr(cv2.aruco, pool.marker_dictionary))
    return cv2.aruco.Board(obj, dictionary, ids)


def camera_matrix(params: CameraParams = CameraParams()) -> np.ndarray:
    """(3, 3) pinhole intrinsics K of the rendered image (OpenCV's pixel-centre coordinates)."""
    f = (params.height / 2.0) / math.tan(math.radians(params.fovy) / 2.0)
    return np.array([[f, 0.0, params.width / 2.0 - 0.5], [0.0, f, params.height / 2.0 - 0.5], [0.0, 0.0, 1.0]])


def place_robot(model: mujoco.MjModel, data: mujoco.MjData, eta) -> None:
    """Put the robot of a twin model (:mod:`ucat_twin.plant.mjcf`: the hull under the mocap
    ``anchor``, attitude in the ``attitude`` ball joint) at pose ``eta`` (NED [x, y, z, phi, theta,
    psi]), fins and slides at zero, and update the kinematics and cameras (for rendering a
    frame at a known pose; as ``Twin.reset`` places it)."""
    import mujoco

    from ucat_twin.core.frames import pose_to_mj
    from ucat_twin.plant.mjcf import ANCHOR_BODY, ATTITUDE_JOINT

    pos, quat = pose_to_mj(np.asarray(eta, float))
    anchor = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_BODY, ANCHOR_BODY)
    ball = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_JOINT, ATTITUDE_JOINT)
    if anchor < 0 or ball < 0 or model.body_mocapid[anchor] < 0:
        raise ConfigError(f"the model has no mocap body {ANCHOR_BODY!r} with a joint {ATTITUDE_JOINT!r}; "
                          f"place_robot needs a twin model (ucat_twin.plant.mjcf.build_model)")
    data.qpos[:] = model.qpos0
    data.mocap_pos[model.body_mocapid[anchor]] = pos
    data.mocap_quat[model.body_mocapid[anchor]] = (1.0, 0.0, 0.0, 0.0)
    adr = model.jnt_qposadr[ball]
    data.qpos[adr:adr + 4] = quat
    mujoco.mj_kinematics(model, data)
    mujoco.mj_camlight(model, data)


def min_perimeter_rate(params: CameraParams, marker_bits: int) -> float:
    """OpenCV's ``minMarkerPerimeterRate`` for :data:`MIN_CELL_PX`: the smallest candidate perimeter,
    4 (marker_bits + 2) MIN_CELL_PX px, over the image's larger side."""
    return 4.0 * (marker_bits + 2) * MIN_CELL_PX / max(params.width, params.height)


def _dcm_to_psi(r: np.ndarray) -> float:
    return math.atan2(float(r[1, 0]), float(r[0, 0]))


class CameraSensor:
    """The onboard camera of a pool model: render, detect, solve, give a :class:`Fix`.

    ``CameraSensor(model, params).fix(data, t)`` renders the ``hull_camera`` of ``model`` at the
    state in ``data`` (the pose at the image's time ``t``; data is only read), detects the floor's
    markers and returns a Fix, or None when fewer than ``params.min_markers`` markers are found.
    The sensor renders a copy of the model whose camera it moves to ``params`` (pose, field of
    view, offscreen size), so the caller's model is never changed. Counters: ``frames``, ``fixes``.
    Call :meth:`close` (or use it as a context manager) to free the GL context.
    """

    def __init__(self, model: mujoco.MjModel, params: CameraParams = CameraParams(), *,
                 water: WaterParams = WaterParams(), pool: PoolParams = PoolParams(), seed: int = 0):
        import mujoco

        from ucat_twin.plant.mjcf import HULL_CAMERA, hull_camera_pose_mj
        from ucat_twin.plant.scene import configure_scene

        if not isinstance(params, CameraParams):
            raise ConfigError(f"params = {params!r} is not allowed; allowed: a CameraParams")
        cv2 = require_cv2()
        if mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_GEOM, "pool_floor") < 0:
            raise ConfigError("the camera needs the pool's marker floor, and this model has none ([scene] kind = "
                              "open_water or no scene); allowed: [scene] kind = 'pool'")
        cam = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_CAMERA, HULL_CAMERA)
        if cam < 0:
            raise ConfigError(f"the model has no camera {HULL_CAMERA!r}; allowed: a model built with a scene "
                              f"(ucat_twin.plant.mjcf.build_model(scene='pool'))")
        self.params = params
        self.water, self.pool = water, pool
        vm = copy.copy(model)
        pos, quat = hull_camera_pose_mj(params.position)
        vm.cam_pos[cam] = pos
        vm.cam_quat[cam] = quat
        vm.cam_fovy[cam] = params.fovy
        vm.vis.global_.offwidth = max(int(vm.vis.global_.offwidth), params.width)
        vm.vis.global_.offheight = max(int(vm.vis.global_.offheight), params.height)
        vm.vis.quality.offsamples = 0  # no anti-aliasing for the onboard camera
        self._mujoco = mujoco
        self._model = vm
        self._data = mujoco.MjData(vm)
        self._cam = cam
        try:
            self._renderer = mujoco.Renderer(vm, height=params.height, width=params.width)
        except Exception as e:  # no GL backend: one line
            raise ConfigError(f"the onboard camera cannot render ({type(e).__name__}: {e}); allowed: an offscreen "
                              f"OpenGL backend, MUJOCO_GL=egl set before MuJoCo is imported") from None
        configure_scene(self._renderer.scene)  # fog on; shadows, reflections off
        self._renderer.scene.flags[mujoco.mjtRndFlag.mjRND_SKYBOX] = 0
        self._option = mujoco.MjvOption()
        self._K = camera_matrix(params)
        self._board = floor_board(water, pool)
        self._board_ids = frozenset(int(i) for i in self._board.getIds().ravel())
        dictionary = cv2.aruco.getPredefinedDictionary(getattr(cv2.aruco, pool.marker_dictionary))
        dp = cv2.aruco.DetectorParameters()
        dp.cornerRefinementMethod = cv2.aruco.CORNER_REFINE_SUBPIX
        dp.adaptiveThreshWinSizeMin = ADAPTIVE_WINDOW_MIN
        dp.minMarkerPerimeterRate = min_perimeter_rate(params, int(dictionary.markerSize))
        self._detector = cv2.aruco.ArucoDetector(dictionary, dp)
        self._cv2 = cv2
        self._rng = np.random.default_rng(seed)
        self._r_cam = np.asarray(params.position, float)
        self.frames = 0
        self.fixes = 0
        self.rejected = 0
        """frames whose fix was rejected by the reprojection rule (:data:`REPROJ_REJECT_PX`)."""

    def _sync(self, data: mujoco.MjData) -> mujoco.MjData:
        """The sensor's own MjData at the state of ``data`` (positions and mocap poses copied,
        kinematics and cameras recomputed with the sensor's camera), so ``data`` is only read."""
        mujoco = self._mujoco
        d = self._data
        d.qpos[:] = data.qpos
        d.mocap_pos[:] = data.mocap_pos
        d.mocap_quat[:] = data.mocap_quat
        mujoco.mj_kinematics(self._model, d)
        mujoco.mj_camlight(self._model, d)
        return d

    # -- the three steps ---------------------------------------------------------------------
    def render(self, data: mujoco.MjData) -> np.ndarray:
        """The camera's grey image (height, width) uint8 at ``data``'s state, row 0 at the top,
        with the image model (blur, noise) applied."""
        r = self._renderer
        r.update_scene(self._sync(data), camera=self._cam, scene_option=self._option)
        rgb = r.render()
        grey = self._cv2.cvtColor(rgb, self._cv2.COLOR_RGB2GRAY)
        p = self.params
        if p.blur > 0:
            grey = self._cv2.GaussianBlur(grey, (0, 0), p.blur)
        if p.noise > 0:
            noisy = grey.astype(np.float64) + p.noise * self._rng.standard_normal(grey.shape)
            grey = np.clip(np.rint(noisy), 0, 255).astype(np.uint8)
        return grey

    def detect(self, image: np.ndarray) -> tuple[tuple, np.ndarray | None]:
        """(corners, ids) of the markers in ``image`` (OpenCV's ArucoDetector): corners a tuple of
        (1, 4, 2) float32 pixel arrays, ids an (n, 1) int32 array or None."""
        corners, ids, _rejected = self._detector.detectMarkers(image)
        return corners, ids

    def solve(self, corners, ids, t_image: float) -> Fix | None:
        """The fix from detected markers (ids not on the board are dropped), or None when fewer
        than ``min_markers`` remain, the solver fails or the fix's RMS reprojection error exceeds
        :data:`REPROJ_REJECT_PX` (then counted in ``rejected``)."""
        cv2 = self._cv2
        if ids is None:
            return None
        keep = [i for i, k in enumerate(ids.ravel()) if int(k) in self._board_ids]
        if len(keep) < self.params.min_markers:
            return None
        corners = tuple(corners[i] for i in keep)
        ids = ids[keep]
        obj, img = self._board.matchImagePoints(corners, ids)
        if obj is None or len(obj) < 4:
            return None
        obj = obj.reshape(-1, 3).astype(np.float64)
        img = img.reshape(-1, 2).astype(np.float64)
        ok, rvec, tvec = cv2.solvePnP(obj, img, self._K, None, flags=cv2.SOLVEPNP_SQPNP)
        if not ok:
            return None
        proj, _ = cv2.projectPoints(obj, rvec, tvec, self._K, None)
        reproj = float(np.sqrt(np.mean(np.sum((proj.reshape(-1, 2) - img) ** 2, axis=1))))
        if reproj > REPROJ_REJECT_PX:  # some matched corner is no correct detection: no fix, counted
            self.rejected += 1
            return None
        r_cw, _ = cv2.Rodrigues(rvec)  # earth -> camera
        r_wc = r_cw.T  # camera axes in the earth frame = body axes (the mount is unrotated)
        p_cam = -r_wc @ tvec.ravel()
        p_body = p_cam - r_wc @ self._r_cam
        return Fix(t_image=float(t_image), t_ready=float(t_image) + self.params.latency, x=float(p_body[0]),
                   y=float(p_body[1]), z=float(p_body[2]), psi=_dcm_to_psi(r_wc), n_markers=len(keep),
                   reproj_px=reproj)

    def fix(self, data: mujoco.MjData, t: float) -> Fix | None:
        """Render at ``data`` (the state at time ``t``, s), detect and solve: a Fix or None."""
        image = self.render(data)
        corners, ids = self.detect(image)
        out = self.solve(corners, ids, t)
        self.frames += 1
        self.fixes += out is not None
        return out

    # -- helpers -----------------------------------------------------------------------------
    @property
    def K(self) -> np.ndarray:
        """(3, 3) camera matrix of the images (a copy)."""
        return self._K.copy()

    @property
    def board(self):
        """The floor's ``cv2.aruco.Board``."""
        return self._board

    def camera_pose(self, data: mujoco.MjData) -> tuple[np.ndarray, np.ndarray]:
        """The true camera pose at ``data`` as OpenCV's (R earth->camera, camera centre in NED),
        from MuJoCo's own camera frame (for tests and the survey)."""
        from ucat_twin.core.frames import S

        d = self._sync(data)
        xmat = d.cam_xmat[self._cam].reshape(3, 3)  # MuJoCo camera axes (x right, y up, z back), z-up world
        r_wc = S @ xmat @ S  # OpenCV camera axes (x right, y down, z ahead) in the NED earth frame
        return r_wc.T, S @ d.cam_xpos[self._cam]

    def project(self, data: mujoco.MjData, points_ned: np.ndarray) -> np.ndarray:
        """(n, 2) pixel coordinates of earth points (NED, m) in the true camera at ``data``."""
        r_cw, c = self.camera_pose(data)
        pc = (np.asarray(points_ned, float) - c) @ r_cw.T
        uv = pc @ self._K.T
        return uv[:, :2] / uv[:, 2:3]

    def close(self) -> None:
        r = getattr(self, "_renderer", None)
        if r is not None:
            r.close()
            self._renderer = None

    def __enter__(self) -> "CameraSensor":
        return self

    def __exit__(self, *exc) -> None:
        self.close()
