"""The renderer's chase camera: a free ``mjvCamera`` that follows the robot with exponential
smoothing, from behind and to its port side, and never leaves the pool (it moves in towards the
robot, or swings round, near a wall) or rises through the water surface.

Reads the twin's ``data`` (the hull's position and orientation) and the model's pool walls only.
"""

from __future__ import annotations

import math

import mujoco
import numpy as np

__all__ = [
    "CHASE_DISTANCE",
    "CHASE_ELEVATION_DEG",
    "CHASE_AZIMUTH_OFFSET_DEG",
    "CHASE_AZIMUTH_ALTERNATIVES_DEG",
    "CHASE_ROOM_FRACTION",
    "CHASE_TAU_POSITION",
    "CHASE_TAU_HEADING",
    "CHASE_WALL_CLEARANCE",
    "CHASE_MIN_DISTANCE",
    "CHASE_MAX_CAMERA_Z",
    "pool_interior",
    "chase_distance",
    "ChaseCamera",
]

# --- chase camera (Twin choices) -------------------------------------------------------------
CHASE_DISTANCE = 1.25
"""m, distance from the camera to the point it looks at (the smoothed robot position)."""
CHASE_ELEVATION_DEG = -12.0
"""deg, camera elevation (negative looks down): with the default depth 0.3 m the camera stays
under the water surface."""
CHASE_AZIMUTH_OFFSET_DEG = 40.0
"""deg, camera azimuth relative to the robot's heading: looking forward from behind and a little
to its port side, so that the port fins and the path ahead are both in view."""
CHASE_AZIMUTH_ALTERNATIVES_DEG = (40.0, -40.0, 90.0, -90.0, 140.0, -140.0, 180.0, 0.0)
"""deg, azimuth offsets tried, in order of preference, when a wall leaves the preferred one less
than CHASE_ROOM_FRACTION of CHASE_DISTANCE: the camera then swings (smoothly) to the side with
the most room."""
CHASE_ROOM_FRACTION = 0.7
CHASE_TAU_POSITION = 0.35
"""s, time constant of the exponential smoothing of the look-at point."""
CHASE_TAU_HEADING = 1.2
"""s, time constant of the exponential smoothing of the camera's azimuth (the robot's heading)."""
CHASE_WALL_CLEARANCE = 0.08
"""m, the chase camera stays this far inside the pool's walls: near a wall it moves closer to the
robot along its line of sight instead of looking at the wall from outside."""
CHASE_MIN_DISTANCE = 0.45
"""m, the closest the chase camera comes to the robot when a wall is behind it."""
CHASE_MAX_CAMERA_Z = -0.04
"""m (MuJoCo z, up), the chase camera is kept at least this far below the water surface while the
robot is deeper than that; it looks flatter rather than rise through the surface."""


def pool_interior(model: mujoco.MjModel) -> tuple[tuple[float, float], tuple[float, float]] | None:
    """((x_min, x_max), (y_min, y_max)) in MuJoCo's world between the inner faces of the scene's
    pool walls (geoms ``pool_wall_north/south/west/east``), None without a pool."""
    faces = {}
    for name, axis, sign in (("north", 0, -1), ("south", 0, 1), ("west", 1, -1), ("east", 1, 1)):
        gid = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_GEOM, f"pool_wall_{name}")
        if gid < 0:
            return None
        faces[name] = float(model.geom_pos[gid][axis] + sign * model.geom_size[gid][axis])
    return (faces["south"], faces["north"]), (faces["east"], faces["west"])


def chase_distance(look, az_deg: float, el_deg: float, box=None, distance: float = CHASE_DISTANCE) -> float:
    """The chase camera's distance to its look-at point ``look`` (MuJoCo world, m) for a free camera
    at azimuth/elevation ``az_deg``/``el_deg``: ``distance``, shortened so that the camera stays
    CHASE_WALL_CLEARANCE inside ``box`` = ((x_min, x_max), (y_min, y_max)) (the pool's walls), but
    not below CHASE_MIN_DISTANCE. The camera sits at look - d (cos el cos az, cos el sin az, sin el)."""
    d = float(distance)
    if box is None:
        return d
    az, el = math.radians(az_deg), math.radians(el_deg)
    back = -np.array([math.cos(el) * math.cos(az), math.cos(el) * math.sin(az)])  # towards the camera
    for k in range(2):
        lo, hi = box[k][0] + CHASE_WALL_CLEARANCE, box[k][1] - CHASE_WALL_CLEARANCE
        if back[k] > 1e-9:
            d = min(d, (hi - look[k]) / back[k])
        elif back[k] < -1e-9:
            d = min(d, (lo - look[k]) / back[k])
    return float(min(max(d, CHASE_MIN_DISTANCE), distance))


class ChaseCamera:
    """The smoothed chase camera of one render: :meth:`update` once per frame gives the camera."""

    def __init__(self, model: mujoco.MjModel, hull_body_id: int):
        self._hull = int(hull_body_id)
        self._box = pool_interior(model)
        self._cam = mujoco.MjvCamera()
        self._state: tuple[np.ndarray, float, float] | None = None  # smoothed lookat, azimuth, distance
        self._az_offset = CHASE_AZIMUTH_OFFSET_DEG
        self._t: float | None = None

    @property
    def camera(self) -> mujoco.MjvCamera:
        return self._cam

    def _yaw_mj_deg(self, data) -> float:
        xmat = np.asarray(data.xmat[self._hull]).reshape(3, 3)
        return math.degrees(math.atan2(xmat[1, 0], xmat[0, 0]))  # heading of body x in MuJoCo's world

    def _wall_distance(self, look: np.ndarray, az_deg: float, el_deg: float) -> float:
        return chase_distance(look, az_deg, el_deg, self._box)

    def update(self, data, t: float) -> mujoco.MjvCamera:
        """The camera at simulated time ``t`` for the twin's ``data`` (read only)."""
        pos = np.array(data.xpos[self._hull], dtype=float)
        yaw = self._yaw_mj_deg(data)
        az_target = yaw + self._az_offset
        good = CHASE_ROOM_FRACTION * CHASE_DISTANCE
        if self._wall_distance(pos, az_target, CHASE_ELEVATION_DEG) < good:
            rooms = [(self._wall_distance(pos, yaw + off, CHASE_ELEVATION_DEG), -k, off)
                     for k, off in enumerate(CHASE_AZIMUTH_ALTERNATIVES_DEG)]
            fits = [off for room, _, off in rooms if room >= good]
            self._az_offset = fits[0] if fits else max(rooms)[2]
            az_target = yaw + self._az_offset
        t = float(t)
        if self._state is None:
            look, az = pos, az_target
            dist = self._wall_distance(look, az, CHASE_ELEVATION_DEG)
        else:
            look, az, dist = self._state
            dt = max(t - (self._t if self._t is not None else t), 0.0)
            a_p = 1.0 - math.exp(-dt / CHASE_TAU_POSITION)
            a_h = 1.0 - math.exp(-dt / CHASE_TAU_HEADING)
            look = look + a_p * (pos - look)
            d_az = (az_target - az + 180.0) % 360.0 - 180.0  # shortest way round
            az = (az + a_h * d_az) % 360.0
            d_target = self._wall_distance(look, az, CHASE_ELEVATION_DEG)
            # move in towards a wall at once (never look from behind it), back out smoothly
            dist = d_target if d_target < dist else dist + a_p * (d_target - dist)
        self._state, self._t = (look, az, dist), t
        cam = self._cam
        cam.type = mujoco.mjtCamera.mjCAMERA_FREE
        cam.lookat[:] = look
        cam.distance = dist
        cam.azimuth = az
        elev = CHASE_ELEVATION_DEG
        # keep the camera under the surface: z_cam = z_look - d sin(elev) <= CHASE_MAX_CAMERA_Z
        room = CHASE_MAX_CAMERA_Z - look[2]
        if room > 0.0 and -dist * math.sin(math.radians(elev)) > room:
            elev = -math.degrees(math.asin(min(room / dist, 1.0)))
        cam.elevation = elev
        return cam
