"""The scenes around the robot, added to a model through MjSpec: the pool of the paper's
experiments (Sec. 4.1, Fig. 5, :func:`add_pool`) and open water (:func:`add_open_water`), chosen by
a scenario's ``[scene] kind`` (:data:`SCENE_KINDS`, :func:`add_scene`).

What the paper describes: a laboratory pool 1.30 m deep whose floor carries a 3 m x 4 m grid of
ArUco markers, 72 of 0.25 m and 216 of 0.1 m, seen by the robot's camera for position fixes.
What the twin builds (everything belongs to the world body, so it adds no mass and no fluid
force to the robot):

* ``pool_floor``: a plane at the pool floor (MuJoCo z = -depth) carrying ONE texture
  (:func:`marker_floor_texture`) that covers exactly the pool_x x pool_y grid with real ArUco
  markers of OpenCV's :data:`MARKER_DICTIONARY` laid out by :func:`marker_layout` (the one
  definition of the layout, from which :mod:`ucat_twin.plant.camera` also builds its OpenCV
  board), plus a plain floor around it out to the walls (visual only);
* four thin ``pool_wall_*`` boxes ``PoolParams.wall_margin`` outside the grid, from the floor up
  to the rim; they collide, so the robot cannot leave the pool;
* ``water_surface``: a translucent visual-only slab at z = 0 (contype = conaffinity = 0, group 1),
  seen through from above; ``water_surface_underside``: an opaque plane at z = 0 facing down, the
  surface as seen from below, in geom group 3 (hidden by default; the renderer's chase view shows
  it instead of the slab and the sky);
* a deck around the pool at rim height, visual only, so that the top view has a frame;
* the underwater look: a blue-green gradient skybox, blue-green fog (``<visual><map fogstart
  fogend>``, ``<rgba fog haze>``), one directional light without shadows, a tinted headlight;
* cameras ``top`` (fixed, orthographic, looking straight down; image right = north = earth +x,
  image down = east = earth +y, i.e. the NED map seen from above) and ``chase`` (a camera in the
  ``hull`` body in mode ``track``: it keeps a constant world-frame offset from the hull's frame
  origin and a constant world orientation, so it follows the robot smoothly, without the roll,
  pitch and yaw wobble of the flapping fins); with a scene, :func:`ucat_twin.plant.mjcf.build_model`
  also adds the robot's onboard ``hull_camera`` (looking down at the markers, see
  :mod:`ucat_twin.plant.camera`);
* ``<visual><global offwidth=1920 offheight=1080>``, i.e. an offscreen framebuffer of 1920 x 1080.

Fog is a render flag that MuJoCo leaves off by default; :func:`configure_scene` switches it on
(and shadows and reflections off, for speed on software renderers) for an ``MjvScene``.

Frames: MuJoCo's world is z-up (see :mod:`ucat_twin.core.frames`): x north, y west, z up; the water
surface is z = 0 and the floor z = -depth. The grid is centred on the origin; earth NED x equals
MuJoCo x (the pool's 4 m side), NED y = -MuJoCo y (the 3 m side).

Open water (:func:`add_open_water`): no wall and no floor within reach, for runs away from walls
(currents, long transits). The same cameras (``top`` follows the robot from above there, see the
function) and the same underwater look; a procedural sand seabed (:func:`seabed_texture`, visual
only, ``OPEN_WATER_SEABED_DEPTH`` below the surface) shows the motion.

The recommended initial pose :data:`POOL_START_NED` puts the robot at NED (-1.2, 0, 0.3) heading
east, so that the ellipse of Eqs. 46-47 (x_i + L_x (1 - cos w t), y_i + L_y sin w t, with
L_x = 1.2 m, L_y = 0.75 m) is centred on the pool's centre and starts along its own tangent.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import mujoco
import numpy as np

from ucat_twin.core.constants import SCENE_KINDS
from ucat_twin.core.errors import ConfigError
from ucat_twin.core.params import GuidanceParams, PoolParams, WaterParams

__all__ = [
    "POOL_START_NED",
    "TOP_CAMERA",
    "CHASE_CAMERA",
    "OFFSCREEN_SIZE",
    "OFFSCREEN_SAMPLES",
    "CHASE_OFFSET_MJ",
    "Marker",
    "MARKER_DICTIONARY",
    "MARKER_BITS",
    "FLOOR_PX_PER_M",
    "marker_dictionary_bits",
    "marker_layout",
    "marker_floor_texture",
    "SCENE_ARTEFACTS",
    "write_scene_artefacts",
    "add_pool",
    "configure_scene",
    "SCENE_KINDS",
    "OPEN_WATER_SEABED_DEPTH",
    "OPEN_WATER_SPAN",
    "seabed_texture",
    "add_open_water",
    "add_scene",
]

POOL_START_NED = np.array([-GuidanceParams().l_x, 0.0, GuidanceParams().z_p, 0.0, 0.0, math.pi / 2])
"""Recommended initial pose eta = [x, y, z, phi, theta, psi] (NED; m, rad): x_i = -L_x so that the
ellipse of Eqs. 46-47 (x from x_i to x_i + 2 L_x, y within +-L_y of y_i) is centred on the grid;
depth z_p = 0.3 m (Eq. 48); heading pi/2 (east), the path's tangent at t = 0 (dx/dt = 0,
dy/dt = L_y w_y > 0), so that Eq. 49's line of sight starts where the robot already points."""

TOP_CAMERA = "top"
CHASE_CAMERA = "chase"

OFFSCREEN_SIZE = (1920, 1080)
"""px, (width, height) of the offscreen framebuffer written into ``<visual><global>``."""

OFFSCREEN_SAMPLES = 0
"""Multisamples of the offscreen framebuffer (``<visual><quality offsamples>``); see add_pool."""

CHASE_OFFSET_MJ = np.array([-0.95, 0.60, 0.24])
"""m, constant offset of the chase camera from the hull's frame origin in MuJoCo's world frame
(x north, y west, z up): behind-left-above the robot at its start heading, still under water at
the default 0.3 m depth."""

_INK = 16
"""Grey level of a marker's black cells (uint8)."""
_PAPER = 240
"""Grey level of the white marker background (uint8)."""

# Underwater look (visual only, Twin choices; distances in metres).
_FOG_START_M = 0.6
_FOG_END_M = 8.0
_WATER_RGB = (0.16, 0.46, 0.54)
_SURFACE_BELOW_RGB = (0.24, 0.52, 0.60)  # the water surface seen from below (as the slab over the sky looked)
_SURFACE_BELOW_EMISSION = 0.38
UNDERSIDE_GROUP = 3
"""geom group of ``water_surface_underside`` (hidden by MuJoCo's default MjvOption, groups 0-2 shown)."""
_TOP_FOVY_MARGIN = 0.12  # m added around the outer wall faces in the top camera's view


# --- deterministic artefacts, drawn once and shipped ----------------------------------------
SCENE_ARTEFACTS = "scene_textures.npz"
"""File in ``models/`` (:func:`ucat_twin.core.resources.data_dir`) holding what the scenes draw
from their parameters alone, for the default parameters: the floor's grey-level image
(:func:`marker_floor_texture`, drawn from the marker bits of :data:`MARKER_BITS_FILE`) and the
open-water seabed tile (:func:`seabed_texture`). Drawing them costs about a tenth of a second per
process; reading them, a few milliseconds. Each array is stored with a key naming every parameter it was drawn from, and is
used only when the key of the request is equal (any other parameters are drawn as before), so a
model compiles to the same bytes from the file or from the drawing (tested), and a missing,
unreadable or stale file only costs the drawing. Written by :func:`write_scene_artefacts`."""

_ARTEFACT_FORMAT = 2
"""Version of the drawing code in every key: a change of any drawing function raises it
(2: the floor carries real ArUco markers of :data:`MARKER_DICTIONARY`)."""

_SHIPPED: dict | None = None

MARKER_DICTIONARY = "DICT_ARUCO_ORIGINAL"
"""The OpenCV predefined dictionary of the floor markers (``PoolParams.marker_dictionary``): the
original ArUco dictionary of Garrido-Jurado et al. 2014, the marker work the paper cites, so the
floor carries the kind of markers the paper's robot read. 1024 markers of 5 x 5 inner bits."""

MARKER_BITS = 5
"""Inner bits per side of a :data:`MARKER_DICTIONARY` marker (a one-cell black border around them,
so a marker is MARKER_BITS + 2 = 7 cells wide)."""

MARKER_DICTIONARY_SIZE = 1024
"""Markers in :data:`MARKER_DICTIONARY` (ids 0..1023)."""

MARKER_BITS_FILE = "marker_dictionary.npz"
"""File in ``models/`` with the bit patterns of every marker of :data:`MARKER_DICTIONARY`
(``bits``: (1024, 7, 7) uint8, one value per cell, border included, 1 = white, row 0 the marker
image's top), as OpenCV's ``cv2.aruco.generateImageMarker(dictionary, id, 7)`` draws them; with
it, drawing the floor needs no OpenCV (tests/test_camera.py checks it against OpenCV's dictionary).
Written by :func:`write_marker_dictionary` (needs OpenCV)."""

FLOOR_PX_PER_M = 280
"""px/m, the default resolution of the floor texture (:func:`marker_floor_texture`), by the rule
"4 texels per bit of the smallest marker": a 0.1 m marker of 7 cells gets 28 px, 4 px per cell
(and a 0.25 m marker 10 px per cell), the fewest that leave a cell's middle flat under the
renderer's bilinear filtering (one texel of blur on each edge). 280 px/m also equals the ``top``
view's scale at 1080 p (3.84 m over 1080 px) and is finer than the hull camera's default pixel
footprint on the floor (see :mod:`ucat_twin.plant.camera`). The texture is 1120 x 840 px."""

LAYOUT_GRID = 1.0 / FLOOR_PX_PER_M
"""m, every marker's corners lie on multiples of this grid (the layout snaps to it), so a texture
of a multiple of FLOOR_PX_PER_M px/m draws each marker exactly where the layout (and the board
the camera matches against) puts it."""


def _floor_key(px_per_m: int, water: WaterParams, pool: PoolParams) -> str:
    return repr((_ARTEFACT_FORMAT, "floor", int(px_per_m), water.pool_x, water.pool_y, pool.big_marker,
                 pool.small_marker, pool.tiles, pool.marker_dictionary, _INK, _PAPER))


def _seabed_key(px: int, seed: int) -> str:
    return repr((_ARTEFACT_FORMAT, "seabed", int(px), seed, tuple(_SEABED_SAND.tolist())))


def _load_artefacts(path=None) -> dict:
    """{name: (key, array)} from :data:`SCENE_ARTEFACTS` (or ``path``); {} when the file is
    missing or unreadable (truncated, not a zip, not NumPy's)."""
    import zipfile
    import zlib

    from ucat_twin.core.resources import data_dir

    out = {}
    try:
        with np.load(data_dir("models") / SCENE_ARTEFACTS if path is None else path, allow_pickle=False) as z:
            for name in ("floor", "seabed"):
                if f"{name}_key" in z.files and name in z.files:
                    out[name] = (str(z[f"{name}_key"]), z[name])
    except (OSError, ValueError, EOFError, KeyError, zipfile.BadZipFile, zlib.error):
        return {}
    return out


def _shipped(name: str, key: str) -> np.ndarray | None:
    """The shipped array ``name`` if it was drawn with ``key`` (read once per process), else None.
    Callers copy it before handing it out."""
    global _SHIPPED
    if _SHIPPED is None:
        _SHIPPED = _load_artefacts()
    got = _SHIPPED.get(name)
    return got[1] if got is not None and got[0] == key else None


def write_scene_artefacts(path=None) -> "Path":
    """Draw the default parameters' artefacts and write :data:`SCENE_ARTEFACTS` (``path``: another
    file), atomically; returns the path. Run after changing a drawing function or a default
    (tests/test_startup.py fails until then, naming this function)."""
    from pathlib import Path

    from ucat_twin.core.io import atomic_path
    from ucat_twin.core.resources import data_dir

    water, pool = WaterParams(), PoolParams()
    arrays = {
        "floor_key": np.array(_floor_key(FLOOR_PX_PER_M, water, pool)),
        "floor": _draw_floor(FLOOR_PX_PER_M, water, pool),
        "seabed_key": np.array(_seabed_key(256, 7)),
        "seabed": _draw_seabed(256, 7),
    }
    path = Path(path) if path is not None else data_dir("models") / SCENE_ARTEFACTS
    with atomic_path(path) as tmp:
        with open(tmp, "wb") as fh:
            np.savez_compressed(fh, **arrays)
    global _SHIPPED
    _SHIPPED = None
    return path


# --- the markers ----------------------------------------------------------------------------
_DICT_BITS: np.ndarray | None = None


def opencv_dictionary_bits(name: str = MARKER_DICTIONARY) -> np.ndarray:
    """(n, 7, 7) uint8 cells (1 = white) of every marker of OpenCV's predefined dictionary
    ``name``, drawn by OpenCV (``cv2.aruco.generateImageMarker`` at one pixel per cell). Needs
    OpenCV (the ``camera`` extra); raises ConfigError in one line without it."""
    from ucat_twin.plant.opencv import require_cv2

    cv2 = require_cv2("drawing the floor markers")
    d = cv2.aruco.getPredefinedDictionary(getattr(cv2.aruco, name))
    cells = d.markerSize + 2
    n = d.bytesList.shape[0]
    return np.stack([(cv2.aruco.generateImageMarker(d, i, cells) > 127).astype(np.uint8) for i in range(n)])


def write_marker_dictionary(path=None) -> "Path":
    """Write :data:`MARKER_BITS_FILE` (``path``: another file) from OpenCV's dictionary,
    atomically; returns the path. Needs OpenCV."""
    from pathlib import Path

    from ucat_twin.core.io import atomic_path
    from ucat_twin.core.resources import data_dir

    bits = opencv_dictionary_bits(MARKER_DICTIONARY)
    path = Path(path) if path is not None else data_dir("models") / MARKER_BITS_FILE
    with atomic_path(path) as tmp:
        with open(tmp, "wb") as fh:
            np.savez_compressed(fh, name=np.array(MARKER_DICTIONARY), bits=bits)
    global _DICT_BITS
    _DICT_BITS = None
    return path


def marker_dictionary_bits(name: str = MARKER_DICTIONARY) -> np.ndarray:
    """(1024, 7, 7) uint8 cells (1 = white, border included) of every marker of ``name`` (only
    :data:`MARKER_DICTIONARY`), read from :data:`MARKER_BITS_FILE` (once per process); drawn by
    OpenCV when the file is missing or damaged. A read-only array."""
    global _DICT_BITS
    if name != MARKER_DICTIONARY:
        raise ConfigError(f"PoolParams.marker_dictionary = {name!r} is not allowed; allowed: {MARKER_DICTIONARY}")
    if _DICT_BITS is None:
        import zipfile
        import zlib

        from ucat_twin.core.resources import data_dir

        bits = None
        try:
            with np.load(data_dir("models") / MARKER_BITS_FILE, allow_pickle=False) as z:
                if str(z["name"]) == name:
                    bits = z["bits"]
        except (OSError, ValueError, EOFError, KeyError, zipfile.BadZipFile, zlib.error):
            bits = None
        cells = MARKER_BITS + 2
        if bits is None or bits.shape != (MARKER_DICTIONARY_SIZE, cells, cells):
            bits = opencv_dictionary_bits(name)
        bits = np.ascontiguousarray(bits, dtype=np.uint8)
        bits.flags.writeable = False
        _DICT_BITS = bits
    return _DICT_BITS


@dataclass(frozen=True)
class Marker:
    """One floor marker: its dictionary id and where it lies on the grid."""

    id: int
    """the marker's id in :data:`MARKER_DICTIONARY`: 0..n-1, row-major over tiles (x fastest), the
    large marker of a tile before its small ones."""
    size: float
    """m, side length, black border included."""
    center: tuple[float, float]
    """m, (x, y) of the marker's centre in the earth frame (NED), the grid centred on the origin."""

    def corners(self, depth: float) -> np.ndarray:
        """(4, 3) corners (m, earth NED, on the floor z = ``depth``) in OpenCV's ArUco order: the
        marker image's top-left, top-right, bottom-right, bottom-left. The image lies on the floor
        with its rows along +y (east) and its columns along +x (north), as the floor texture and
        a camera looking down with image right = north show it."""
        x, y, h = self.center[0], self.center[1], self.size / 2
        return np.array([[x - h, y - h, depth], [x + h, y - h, depth], [x + h, y + h, depth],
                         [x - h, y + h, depth]])


def _check_pool(water: WaterParams, pool: PoolParams) -> None:
    for name, value in (
        ("WaterParams.depth", water.depth),
        ("WaterParams.pool_x", water.pool_x),
        ("WaterParams.pool_y", water.pool_y),
        ("PoolParams.big_marker", pool.big_marker),
        ("PoolParams.small_marker", pool.small_marker),
        ("PoolParams.wall_margin", pool.wall_margin),
        ("PoolParams.wall_thickness", pool.wall_thickness),
        ("PoolParams.rim_height", pool.rim_height),
    ):
        if not (isinstance(value, (int, float)) and math.isfinite(value) and value > 0):
            raise ConfigError(f"{name} = {value!r} m is not allowed; it must be a finite number > 0")
    nx, ny = pool.tiles
    if not (isinstance(nx, int) and isinstance(ny, int) and nx >= 1 and ny >= 1):
        raise ConfigError(f"PoolParams.tiles = {pool.tiles!r} is not allowed; it must be two integers >= 1")
    if pool.marker_dictionary != MARKER_DICTIONARY:
        raise ConfigError(f"PoolParams.marker_dictionary = {pool.marker_dictionary!r} is not allowed; "
                          f"allowed: {MARKER_DICTIONARY}")
    if 4 * nx * ny > MARKER_DICTIONARY_SIZE:
        raise ConfigError(f"PoolParams.tiles = {pool.tiles!r} needs {4 * nx * ny} markers; allowed: at most "
                          f"{MARKER_DICTIONARY_SIZE} (the markers of {MARKER_DICTIONARY})")
    if pool.small_marker >= pool.big_marker:
        raise ConfigError(
            f"PoolParams.small_marker = {pool.small_marker} m is not allowed; it must be smaller than "
            f"PoolParams.big_marker = {pool.big_marker} m"
        )
    for name, size in (("PoolParams.small_marker", pool.small_marker), ("PoolParams.big_marker", pool.big_marker)):
        cells = size / LAYOUT_GRID / (MARKER_BITS + 2)
        if abs(cells - round(cells)) > 1e-6:
            raise ConfigError(f"{name} = {size} m is not allowed; it must be a whole number of cells of "
                              f"{MARKER_BITS + 2} x {LAYOUT_GRID * 1000:.4g} mm (a multiple of 0.025 m)")
    # A tile holds the large marker and, beside it, a column of three small markers, each with a
    # quiet zone of at least one cell of a small marker (the ArUco rule of a white margin).
    cell = pool.small_marker / (MARKER_BITS + 2)
    px, py = water.pool_x / nx, water.pool_y / ny
    need_x = pool.big_marker + pool.small_marker + 2 * cell
    need_y = max(pool.big_marker, 3 * pool.small_marker + 2 * cell) + cell
    if px < need_x or py < need_y:
        raise ConfigError(
            f"PoolParams.tiles = {pool.tiles!r} on a {water.pool_x} m x {water.pool_y} m grid gives tiles of "
            f"{px:.3f} m x {py:.3f} m; allowed: at least {need_x:.3f} m x {need_y:.3f} m (one "
            f"{pool.big_marker} m marker beside three {pool.small_marker} m markers with margins)"
        )


def _snap(corner: float) -> float:
    """A marker's low corner (m) moved to the nearest multiple of :data:`LAYOUT_GRID`."""
    return round(corner / LAYOUT_GRID) * LAYOUT_GRID


def marker_layout(water: WaterParams = WaterParams(), pool: PoolParams = PoolParams()) -> list[Marker]:
    """The floor markers, the one definition of the layout (the texture and the camera's board are
    both built from it): ``tiles[0] x tiles[1]`` tiles over the pool_x x pool_y grid, each with
    one large marker and a column of three small markers (72 + 216 = 288 with the defaults,
    Sec. 4.1; the paper's total of 328 is not their sum). Marker ids 0..287 of
    :data:`MARKER_DICTIONARY`, in order.

    In a tile (pitch p_x = pool_x / tiles[0] along x, p_y = pool_y / tiles[1] along y) the large
    marker and the small column are spread along x with equal gaps g = (p_x - big - small) / 2
    (g/2 at the tile's edges, g between them), both centred in y; the small markers are spaced
    p_y / 3 apart, so every column of small markers is evenly spaced over the whole grid. Each
    marker's low corner is then snapped to :data:`LAYOUT_GRID` (at most 1.8 mm).
    """
    _check_pool(water, pool)
    nx, ny = pool.tiles
    px, py = water.pool_x / nx, water.pool_y / ny
    gap = (px - pool.big_marker - pool.small_marker) / 2.0
    markers: list[Marker] = []
    for j in range(ny):
        for i in range(nx):
            x0 = -water.pool_x / 2 + i * px
            yc = -water.pool_y / 2 + (j + 0.5) * py
            xb = x0 + gap / 2 + pool.big_marker / 2
            xs = x0 + gap / 2 + pool.big_marker + gap + pool.small_marker / 2
            places = [(pool.big_marker, xb, yc)] + [(pool.small_marker, xs, yc + k * py / 3) for k in (-1, 0, 1)]
            for size, x, y in places:
                cx = _snap(x - size / 2) + size / 2
                cy = _snap(y - size / 2) + size / 2
                markers.append(Marker(id=len(markers), size=size, center=(cx, cy)))
    return markers


def _check_px_per_m(px_per_m: int, pool: PoolParams) -> None:
    ok = isinstance(px_per_m, (int, np.integer)) and 1 <= px_per_m <= 1024 and px_per_m % FLOOR_PX_PER_M == 0
    if not ok:
        raise ConfigError(
            f"px_per_m = {px_per_m!r} is not allowed; it must be a multiple of {FLOOR_PX_PER_M} in "
            f"[{FLOOR_PX_PER_M}, 1024] (every marker corner on the layout grid of 1/{FLOOR_PX_PER_M} m)"
        )


def marker_floor_texture(
    px_per_m: int = FLOOR_PX_PER_M, *, water: WaterParams = WaterParams(), pool: PoolParams = PoolParams()
) -> np.ndarray:
    """The floor grid as one RGB image, shape (round(pool_y px_per_m), round(pool_x px_per_m), 3),
    uint8; deterministic.

    Pixel (row r, column c) covers earth x = -pool_x/2 + (c + 0.5) / px_per_m and
    y = -pool_y/2 + (r + 0.5) / px_per_m (NED): the image is the grid seen from above with north to
    the right and east down, as the ``top`` camera shows it. Each marker of
    :func:`marker_layout` is its :data:`MARKER_DICTIONARY` image, upright (its top row towards
    -y), near-black (16) on near-white (240), grey-level (the three channels equal). With the
    default 280 px/m the image is 1120 x 840 and the cells are 4 px (0.1 m markers, 28 px) and
    10 px (0.25 m markers, 70 px). The image of the default parameters is read from
    :data:`SCENE_ARTEFACTS` (drawn once and shipped, see :func:`write_scene_artefacts`); any other
    is drawn here.
    """
    _check_px_per_m(px_per_m, pool)
    grey = _shipped("floor", _floor_key(px_per_m, water, pool))
    if grey is None or grey.shape != (round(water.pool_y * px_per_m), round(water.pool_x * px_per_m)):
        grey = _draw_floor(px_per_m, water, pool)
    return np.repeat(grey[:, :, None], 3, axis=2)


def _draw_floor(px_per_m: int, water: WaterParams, pool: PoolParams) -> np.ndarray:
    """The grey-level floor image of :func:`marker_floor_texture`, drawn (one channel)."""
    markers = marker_layout(water, pool)
    bits = marker_dictionary_bits(pool.marker_dictionary)
    width, height = round(water.pool_x * px_per_m), round(water.pool_y * px_per_m)
    img = np.full((height, width), _PAPER, dtype=np.uint8)
    cells = MARKER_BITS + 2
    for m in markers:
        cell_px = round(px_per_m * m.size / cells)
        side = cells * cell_px
        c0 = round((m.center[0] - m.size / 2 + water.pool_x / 2) * px_per_m)
        r0 = round((m.center[1] - m.size / 2 + water.pool_y / 2) * px_per_m)
        white = np.kron(bits[m.id], np.ones((cell_px, cell_px), dtype=np.uint8)).astype(bool)
        img[r0 : r0 + side, c0 : c0 + side] = np.where(white, _PAPER, _INK)
    return img


def _mj_quat_from_axes(x_axis: np.ndarray, y_axis: np.ndarray) -> np.ndarray:
    """Quaternion (w, x, y, z) of the frame whose x and y axes are given (z = x cross y)."""
    x = np.asarray(x_axis, float) / np.linalg.norm(x_axis)
    y = np.asarray(y_axis, float)
    y = y - x * (x @ y)
    y /= np.linalg.norm(y)
    mat = np.column_stack([x, y, np.cross(x, y)])
    q = np.empty(4)
    mujoco.mju_mat2Quat(q, mat.ravel())
    return q


def _look_at_quat(direction: np.ndarray) -> np.ndarray:
    """Camera quaternion looking along ``direction`` (a MuJoCo camera looks along its -z), with the
    image's x axis horizontal and its up on the world's up side."""
    d = np.asarray(direction, float) / np.linalg.norm(direction)
    x_axis = np.cross(d, [0.0, 0.0, 1.0])  # right of the view direction, horizontal
    y_axis = np.cross(-d, x_axis)  # z_cam x x_cam with z_cam = -d
    return _mj_quat_from_axes(x_axis, y_axis)


def _add_track_camera(hull, name: str, offset_mj, quat_world, **kwargs) -> None:
    """A camera in the ``hull`` body in mode ``track``: constant world-frame offset ``offset_mj``
    (m, MuJoCo world) from the hull's origin and constant world orientation ``quat_world``. Its pose
    is given in the hull's frame at qpos0, so both are rotated back by the hull's spec orientation."""
    q_hull = np.asarray(hull.quat, float)
    r_hull = np.empty(9)
    mujoco.mju_quat2Mat(r_hull, q_hull)
    quat_local = np.empty(4)
    q_hull_conj = np.empty(4)
    mujoco.mju_negQuat(q_hull_conj, q_hull)
    mujoco.mju_mulQuat(quat_local, q_hull_conj, np.asarray(quat_world, float))
    hull.add_camera(name=name, mode=mujoco.mjtCamLight.mjCAMLIGHT_TRACK,
                    pos=r_hull.reshape(3, 3).T @ np.asarray(offset_mj, float), quat=quat_local, **kwargs)


def _add_underwater_look(spec: mujoco.MjSpec, prefix: str, *, extent: float, center, fog_end: float = _FOG_END_M,
                         zfar: float = 40.0) -> None:
    """The underwater look shared by the scenes: the blue-green gradient skybox (texture
    PREFIX + "water_sky"), one directional light without shadows (PREFIX + "sun"), the model's
    statistic ``extent`` (m) and ``center`` (so that fog distances are in metres), the fog from
    _FOG_START_M to ``fog_end`` m, the near plane at 2 cm and the far one at ``zfar`` m, the tinted
    headlight and the offscreen framebuffer."""
    spec.add_texture(
        name=f"{prefix}water_sky",
        type=mujoco.mjtTexture.mjTEXTURE_SKYBOX,
        builtin=mujoco.mjtBuiltin.mjBUILTIN_GRADIENT,
        rgb1=[0.35, 0.62, 0.68],
        rgb2=[0.03, 0.16, 0.22],
        width=64,
        height=64,
    )
    spec.worldbody.add_light(
        name=f"{prefix}sun",
        type=mujoco.mjtLightType.mjLIGHT_DIRECTIONAL,
        pos=[0.0, 0.0, 3.0],
        dir=[0.25, -0.15, -1.0],
        castshadow=False,
        diffuse=[0.55, 0.75, 0.80],
        specular=[0.1, 0.1, 0.1],
        ambient=[0.10, 0.16, 0.18],
    )
    spec.stat.extent = extent
    spec.stat.center = list(center)
    vis = spec.visual
    vis.global_.offwidth, vis.global_.offheight = OFFSCREEN_SIZE
    # No multisampling: on Mesa's llvmpipe 4x MSAA cost 2-4x the frame time at 640 x 360 (measured
    # 20-35 fps against 85-125 fps). A renderer that wants smooth edges sets
    # model.vis.quality.offsamples before creating its context.
    vis.quality.offsamples = OFFSCREEN_SAMPLES
    vis.map.fogstart = _FOG_START_M / extent
    vis.map.fogend = fog_end / extent
    vis.map.znear = 0.02 / extent  # 2 cm near plane: the chase camera is close to the robot
    vis.map.zfar = zfar / extent
    vis.rgba.fog = [*_WATER_RGB, 1.0]
    vis.rgba.haze = [*_WATER_RGB, 1.0]
    vis.headlight.ambient = [0.12, 0.18, 0.20]
    vis.headlight.diffuse = [0.35, 0.45, 0.48]
    vis.headlight.specular = [0.05, 0.05, 0.05]


def add_pool(spec: mujoco.MjSpec, water: WaterParams = WaterParams(), *, pool: PoolParams = PoolParams()) -> None:
    """Add the pool to a spec whose worldbody already holds the robot body named "hull".

    Adds (all names prefixed ``pool_`` where they could clash): the marker floor at z = -water.depth,
    the plain floor around it, four walls, the water surface, the deck, a light, the ``top`` and
    ``chase`` cameras, the underwater visual settings and the offscreen framebuffer size. Adds no
    body, joint, mass or fluid-interacting geom (all geoms belong to the world body), so the robot's
    dynamics are unchanged except for contacts with the floor and the walls. The model's statistic
    extent and centre are set to the pool's so that fog distances are in metres as documented.
    Raises ConfigError for impossible parameters or a spec without a "hull" body, or when the pool
    was already added.
    """
    _check_pool(water, pool)
    hull = spec.body("hull")
    if hull is None:
        raise ConfigError('spec has no body named "hull"; add_pool needs the robot body "hull" in the worldbody')
    if spec.geom("pool_floor") is not None:
        raise ConfigError('spec already has a geom named "pool_floor"; add_pool was called twice on this spec')

    hx, hy, depth = water.pool_x / 2, water.pool_y / 2, water.depth
    ix, iy = hx + pool.wall_margin, hy + pool.wall_margin  # inner faces of the walls
    t, rim = pool.wall_thickness, pool.rim_height
    world = spec.worldbody
    visual_only = dict(contype=0, conaffinity=0, group=1)

    # --- textures and materials -------------------------------------------------------------
    img = marker_floor_texture(water=water, pool=pool)
    tex = spec.add_texture(
        name="pool_markers", type=mujoco.mjtTexture.mjTEXTURE_2D, width=img.shape[1], height=img.shape[0], nchannel=3
    )
    # Image row 0 is the grid's west edge (NED y = -pool_y/2, MuJoCo y = +pool_y/2) and column 0
    # its south edge (x = -pool_x/2). MuJoCo puts the buffer's first row on a plane's +y edge and
    # its first column on the -x edge, so the rows go in unflipped (checked by rendering the top
    # camera against the image: correlation 0.98 as uploaded, 0.75 with the rows flipped).
    tex.data = np.ascontiguousarray(img).tobytes()
    mat = spec.add_material(name="pool_markers", texrepeat=[1.0, 1.0], texuniform=False, specular=0.1, shininess=0.1)
    mat.textures[mujoco.mjtTextureRole.mjTEXROLE_RGB] = "pool_markers"

    # the surface from below glows with the daylight above it: emissive, so lights do not change it
    spec.add_material(name="pool_surface_below", rgba=[*_SURFACE_BELOW_RGB, 1.0], emission=_SURFACE_BELOW_EMISSION,
                      specular=0.0, shininess=0.0)

    # --- floor, walls, deck, water surface -------------------------------------------------
    world.add_geom(
        name="pool_floor",
        type=mujoco.mjtGeom.mjGEOM_PLANE,
        pos=[0.0, 0.0, -depth],
        size=[hx, hy, 0.5],
        material="pool_markers",
        rgba=[1, 1, 1, 1],
    )
    world.add_geom(
        name="pool_floor_surround",
        type=mujoco.mjtGeom.mjGEOM_BOX,
        pos=[0.0, 0.0, -depth - 0.002 - 0.01],
        size=[ix, iy, 0.01],
        rgba=[0.55, 0.72, 0.78, 1.0],
        **visual_only,
    )
    wall_rgba = [0.62, 0.80, 0.86, 1.0]
    zc, hz = (rim - depth) / 2, (rim + depth) / 2
    for name, pos, size in (
        ("pool_wall_north", [ix + t / 2, 0.0, zc], [t / 2, iy + t, hz]),
        ("pool_wall_south", [-ix - t / 2, 0.0, zc], [t / 2, iy + t, hz]),
        ("pool_wall_west", [0.0, iy + t / 2, zc], [ix, t / 2, hz]),  # MuJoCo +y is west
        ("pool_wall_east", [0.0, -iy - t / 2, zc], [ix, t / 2, hz]),
    ):
        world.add_geom(name=name, type=mujoco.mjtGeom.mjGEOM_BOX, pos=pos, size=size, rgba=wall_rgba)
    deck = 1.2  # m, width of the deck around the pool: fills the top view out to 16:9
    ox, oy = ix + t, iy + t
    deck_rgba = [0.78, 0.78, 0.74, 1.0]
    for name, pos, size in (
        ("pool_deck_north", [ox + deck / 2, 0.0, rim - 0.01], [deck / 2, oy + deck, 0.01]),
        ("pool_deck_south", [-ox - deck / 2, 0.0, rim - 0.01], [deck / 2, oy + deck, 0.01]),
        ("pool_deck_west", [0.0, oy + deck / 2, rim - 0.01], [ox, deck / 2, 0.01]),
        ("pool_deck_east", [0.0, -oy - deck / 2, rim - 0.01], [ox, deck / 2, 0.01]),
    ):
        world.add_geom(name=name, type=mujoco.mjtGeom.mjGEOM_BOX, pos=pos, size=size, rgba=deck_rgba, **visual_only)
    world.add_geom(
        name="water_surface",
        type=mujoco.mjtGeom.mjGEOM_BOX,
        pos=[0.0, 0.0, -0.0005],
        size=[ix, iy, 0.0005],
        rgba=[*_WATER_RGB, 0.18],
        **visual_only,
    )
    # The surface seen from below: an opaque plane facing down, in geom group 3 (hidden unless
    # a renderer shows that group: MuJoCo draws a plane seen from behind translucent, so the top
    # view and the viewer leave it out). Under water the chase render draws it instead of the
    # slab over the sky: no translucent pass and no skybox behind it (faster on a software renderer).
    world.add_geom(
        name="water_surface_underside",
        type=mujoco.mjtGeom.mjGEOM_PLANE,
        pos=[0.0, 0.0, 0.0],
        quat=[0.0, 1.0, 0.0, 0.0],  # 180 deg about x: the plane's normal points down
        size=[ix, iy, 0.5],
        material="pool_surface_below",  # its colour: the geom keeps the default rgba, so the material's counts
        contype=0,
        conaffinity=0,
        group=UNDERSIDE_GROUP,
    )

    # --- cameras --------------------------------------------------------------------------
    # top: orthographic, above the pool centre, looking down (-z); camera x (image right) = world +x
    # (north), camera y (image up) = world +y (west), so image down is east: the NED map from above.
    # Orthographic fovy is the visible height in metres: the pool's outer walls plus a margin.
    world.add_camera(
        name=TOP_CAMERA,
        pos=[0.0, 0.0, rim + 0.5],
        quat=[1.0, 0.0, 0.0, 0.0],
        proj=mujoco.mjtProjection.mjPROJ_ORTHOGRAPHIC,
        fovy=2 * (oy + _TOP_FOVY_MARGIN),
    )
    # chase: in the hull, mode track (constant world offset and orientation, see module doc);
    # "track" rather than "trackcom" so that the offset is exactly CHASE_OFFSET_MJ from the hull
    # origin whatever the fins weigh (trackcom would add the subtree's centre-of-mass shift).
    _add_track_camera(hull, CHASE_CAMERA, CHASE_OFFSET_MJ, _look_at_quat(-CHASE_OFFSET_MJ), fovy=55.0)

    # --- visual settings ------------------------------------------------------------------
    extent = math.sqrt((ox + deck) ** 2 + (oy + deck) ** 2 + ((depth + rim) / 2) ** 2)
    _add_underwater_look(spec, "pool_", extent=extent, center=(0.0, 0.0, (rim - depth) / 2))


def configure_scene(scene: mujoco.MjvScene, fog: bool = True) -> None:
    """Render flags for the pool: fog on (the underwater tint; MuJoCo's default is off), shadows
    and reflections off (no light casts shadows and no material reflects, so these passes would
    only cost time on a software renderer). Call after creating an ``MjvScene`` or a
    ``mujoco.Renderer`` (``configure_scene(renderer.scene)``)."""
    scene.flags[mujoco.mjtRndFlag.mjRND_FOG] = int(bool(fog))
    scene.flags[mujoco.mjtRndFlag.mjRND_SHADOW] = 0
    scene.flags[mujoco.mjtRndFlag.mjRND_REFLECTION] = 0


# ============================================================================ open water
OPEN_WATER_SEABED_DEPTH = 8.0
"""m, depth of the open-water seabed below the surface (MuJoCo z = -8): far below the pool's
1.30 m and out of reach (Twin choice, visual only: the seabed never collides)."""

OPEN_WATER_SPAN = 5000.0
"""m, half-size of the open-water surface and seabed around the origin (Twin choice): more than a
run of the longest allowed duration (3600 s) covers at the robot's speeds (about 0.3 m/s)."""

OPEN_WATER_TILE = 2.0
"""m, side of one repeat of the seabed texture (Twin choice)."""

OPEN_WATER_TOP_HEIGHT = 2.0
"""m, height of the open-water ``top`` camera above the hull (it follows the robot)."""

OPEN_WATER_TOP_VIEW = 4.0
"""m, visible height of the open-water ``top`` camera's orthographic view (the pool's shows its
3.84 m between the outer walls plus margins)."""

_SEABED_FOG_END_M = 16.0  # fog end in open water: the seabed 8 m down stays visible, hazy
_SEABED_SAND = np.array([196.0, 182.0, 140.0])  # RGB of the sand (uint8 scale)


def _periodic_noise(rng: np.random.Generator, px: int, cutoff: float) -> np.ndarray:
    """(px, px) noise of zero mean and unit standard deviation that tiles seamlessly (white noise
    low-passed in the Fourier domain, so periodic by construction); ``cutoff`` in cycles per tile."""
    f = np.fft.fftfreq(px) * px
    r2 = f[:, None] ** 2 + f[None, :] ** 2
    spectrum = np.fft.fft2(rng.standard_normal((px, px))) * np.exp(-r2 / (2.0 * cutoff**2))
    out = np.real(np.fft.ifft2(spectrum))
    return (out - out.mean()) / (out.std() + 1e-12)


def seabed_texture(px: int = 256, seed: int = 7) -> np.ndarray:
    """One seamless tile of sand seabed, (px, px, 3) uint8, deterministic: ripples (8 crests per
    tile, i.e. 0.25 m apart with the 2 m tile, wavy along their length), blotches of lighter and
    darker sand and scattered pebbles. Visual only: it shows motion in open water. The tile of the default arguments is read from
    :data:`SCENE_ARTEFACTS` (drawn once and shipped); any other is drawn here."""
    if not (isinstance(px, (int, np.integer)) and 16 <= px <= 2048):
        raise ConfigError(f"px = {px!r} is not allowed; it must be an integer in [16, 2048]")
    img = _shipped("seabed", _seabed_key(px, seed))
    if img is None or img.shape != (px, px, 3):
        img = _draw_seabed(px, seed)
    return img.copy()


def _draw_seabed(px: int, seed: int) -> np.ndarray:
    """The tile of :func:`seabed_texture`, drawn."""
    rng = np.random.default_rng(seed)
    u = np.arange(px) / px
    warp = 0.06 * _periodic_noise(rng, px, 2.0)
    ripples = np.sin(2.0 * math.pi * (8.0 * u[None, :] + warp)) ** 3  # sharp crests
    blotch = _periodic_noise(rng, px, 3.0)
    grain = _periodic_noise(rng, px, px / 6.0)
    shade = 1.0 + 0.10 * ripples + 0.12 * blotch + 0.05 * grain
    img = _SEABED_SAND[None, None, :] * shade[:, :, None]
    rows, cols = np.mgrid[0:px, 0:px]
    for _ in range(24):  # pebbles, wrapped around the tile's edges
        r0, c0 = rng.uniform(0, px, 2)
        rad = rng.uniform(0.006, 0.018) * px
        d2 = ((rows - r0 + px / 2) % px - px / 2) ** 2 + ((cols - c0 + px / 2) % px - px / 2) ** 2
        img[d2 <= rad**2] *= rng.uniform(0.45, 0.7)
    return np.clip(img, 0, 255).astype(np.uint8)


def add_open_water(spec: mujoco.MjSpec, water: WaterParams = WaterParams()) -> None:
    """Add open water to a spec whose worldbody already holds the robot body named "hull".

    No wall and no floor within reach: the only geoms added are visual (contype = conaffinity = 0,
    group 1), so the robot never touches anything. ``seabed``: a plane OPEN_WATER_SEABED_DEPTH
    below the surface carrying :func:`seabed_texture` every OPEN_WATER_TILE metres;
    ``water_surface``: the translucent slab at z = 0, as in the pool; the pool's underwater look
    (skybox, light, fog, reaching further here so that the seabed shows). Cameras: ``chase`` as in
    the pool; ``top`` is orthographic and looks straight down as in the pool (image right = north,
    image down = east), but follows the robot (mode track in the hull, OPEN_WATER_TOP_HEIGHT above
    it), since open water has no place to look at. Adds no body, joint or mass and no geom that
    collides or meets the fluid model, so the robot's dynamics are those of :func:`add_pool`'s
    without its contacts. ``water`` is accepted for the signature of :func:`add_scene` (its depth
    is the pool's). Raises ConfigError for a spec without a "hull" body or a scene added twice.
    """
    hull = spec.body("hull")
    if hull is None:
        raise ConfigError('spec has no body named "hull"; add_open_water needs the robot body "hull" in the worldbody')
    if spec.geom("seabed") is not None or spec.geom("pool_floor") is not None:
        raise ConfigError("spec already has a scene (a geom named seabed or pool_floor); add one scene only")
    world = spec.worldbody
    visual_only = dict(contype=0, conaffinity=0, group=1)
    img = seabed_texture()
    tex = spec.add_texture(name="seabed_sand", type=mujoco.mjtTexture.mjTEXTURE_2D, width=img.shape[1],
                           height=img.shape[0], nchannel=3)
    tex.data = np.ascontiguousarray(img).tobytes()
    mat = spec.add_material(name="seabed_sand", texrepeat=[1.0 / OPEN_WATER_TILE] * 2, texuniform=True,
                            specular=0.05, shininess=0.05)
    mat.textures[mujoco.mjtTextureRole.mjTEXROLE_RGB] = "seabed_sand"
    span = OPEN_WATER_SPAN
    world.add_geom(name="seabed", type=mujoco.mjtGeom.mjGEOM_PLANE, pos=[0.0, 0.0, -OPEN_WATER_SEABED_DEPTH],
                   size=[span, span, OPEN_WATER_TILE], material="seabed_sand", rgba=[1, 1, 1, 1], **visual_only)
    world.add_geom(name="water_surface", type=mujoco.mjtGeom.mjGEOM_BOX, pos=[0.0, 0.0, -0.0005],
                   size=[span, span, 0.0005], rgba=[*_WATER_RGB, 0.18], **visual_only)
    _add_track_camera(hull, TOP_CAMERA, [0.0, 0.0, OPEN_WATER_TOP_HEIGHT], [1.0, 0.0, 0.0, 0.0],
                      proj=mujoco.mjtProjection.mjPROJ_ORTHOGRAPHIC, fovy=OPEN_WATER_TOP_VIEW)
    _add_track_camera(hull, CHASE_CAMERA, CHASE_OFFSET_MJ, _look_at_quat(-CHASE_OFFSET_MJ), fovy=55.0)
    _add_underwater_look(spec, "sea_", extent=OPEN_WATER_SEABED_DEPTH, center=(0.0, 0.0, -0.5),
                         fog_end=_SEABED_FOG_END_M, zfar=60.0)


def add_scene(spec: mujoco.MjSpec, water: WaterParams = WaterParams(), kind: str | bool = "pool") -> None:
    """Add the scene ``kind`` (one of :data:`SCENE_KINDS`; True means "pool") to ``spec``:
    :func:`add_pool` or :func:`add_open_water`. Raises ConfigError for another kind."""
    kind = "pool" if kind is True else kind
    if kind == "pool":
        add_pool(spec, water)
    elif kind == "open_water":
        add_open_water(spec, water)
    else:
        raise ConfigError(f"scene kind = {kind!r} is not allowed; allowed: {' | '.join(SCENE_KINDS)}")


def scene_limits(kind: str, water: WaterParams = WaterParams(), pool: PoolParams = PoolParams()
                 ) -> tuple[float, float, float]:
    """Where the robot's centre may start in a scene: (|x| max, |y| max, z max) in m, earth NED
    (z down from the surface, 0 <= z). The pool: inside its walls' inner faces (the grid's half
    extent plus ``PoolParams.wall_margin``: 2.25 m and 1.75 m) and above its floor (``WaterParams.depth``,
    1.30 m). Open water: its surface's half span (``OPEN_WATER_SPAN``) and above its seabed
    (``OPEN_WATER_SEABED_DEPTH``, 8 m)."""
    if kind == "open_water":
        return OPEN_WATER_SPAN, OPEN_WATER_SPAN, OPEN_WATER_SEABED_DEPTH
    return water.pool_x / 2 + pool.wall_margin, water.pool_y / 2 + pool.wall_margin, water.depth


__all__ += ["scene_limits"]
