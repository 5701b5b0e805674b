"""Decoration geoms appended to an ``mjvScene`` as one block copy instead of one Python call each.

The frame renderer draws about 220 line segments a frame (the reference ellipse of Eqs. 46-47 and
the robot's trail). Through the bindings each segment costs ``mjv_initGeom`` and ``mjv_connector``
(measured 1.6 ms of CPU a frame at 960 x 540 on Mesa llvmpipe, a tenth of the frame's rendering).
The segments hardly change between frames: the ellipse never, the trail by one segment every
TRAIL_SAMPLE_PERIOD. So each segment's ``mjvGeom`` is made once, by the same two MuJoCo calls on a
scratch geom, and kept as its raw bytes; a frame copies the kept rows into the scene's geom array
with one NumPy assignment and writes the trail's fading colours as one column. The scene then
holds exactly the geoms the per-call path would have added (tested: the same frame, pixel for
pixel).

The raw view is the ``mjvGeom`` struct of MuJoCo's header (mjvisualize.h: ten ints, then size,
pos, mat, rgba, ...). :func:`geom_rows` checks the layout against the bindings' own field
addresses before it is used, and returns None when it does not match (another MuJoCo version):
the renderer then adds its geoms one call at a time, as before.
"""

from __future__ import annotations

import ctypes

import mujoco
import numpy as np

__all__ = ["geom_rows", "GeomBlock", "SIZE_OFFSET", "RGBA_OFFSET"]

SIZE_OFFSET = 40
"""bytes from the start of an ``mjvGeom`` to its ``size`` field (ten 4-byte ints before it)."""
RGBA_OFFSET = SIZE_OFFSET + 4 * (3 + 3 + 9)
"""bytes from the start of an ``mjvGeom`` to its ``rgba`` field (after size, pos and mat)."""
_PROBE = 0x5A17C0DE


def geom_rows(scn: mujoco.MjvScene) -> np.ndarray | None:
    """The scene's geom array as a (maxgeom, sizeof(mjvGeom)) uint8 view, or None when the struct
    layout differs from the one this module assumes (checked on the first two geoms)."""
    geoms = scn.geoms
    if scn.maxgeom < 2:
        return None
    g0, g1 = geoms[0], geoms[1]
    a0 = g0.size.ctypes.data
    stride = g1.size.ctypes.data - a0
    ok = (stride >= RGBA_OFFSET + 16 and g0.pos.ctypes.data - a0 == 12 and g0.mat.ctypes.data - a0 == 24
          and g0.rgba.ctypes.data - a0 == RGBA_OFFSET - SIZE_OFFSET)
    if not ok:
        return None
    start = a0 - SIZE_OFFSET
    rows = np.frombuffer((ctypes.c_uint8 * (stride * scn.maxgeom)).from_address(start), dtype=np.uint8)
    rows = rows.reshape(scn.maxgeom, stride)
    saved = g0.type, g0.segid
    g0.type, g0.segid = _PROBE, _PROBE + 1  # the first int and the tenth, through the bindings
    ints = rows[0, :SIZE_OFFSET].view(np.int32)
    ok = int(ints[0]) == _PROBE and int(ints[-1]) == _PROBE + 1
    g0.type, g0.segid = saved
    return rows if ok else None


class GeomBlock:
    """Kept decoration geoms (raw ``mjvGeom`` rows) and the copy of them into a scene.

    ``make(kind, size, pos, mat, rgba, connector=None)`` runs MuJoCo's own ``mjv_initGeom`` (and
    ``mjv_connector`` for a segment) on a scratch geom, the scene's last, and returns its bytes;
    ``append(rows, rgba=None)`` copies rows after the scene's current geoms (ngeom increased),
    optionally with one colour per row, and returns how many fitted."""

    def __init__(self, scn: mujoco.MjvScene, rows: np.ndarray):
        self.scn = scn  # holds the memory the rows view
        self.rows = rows
        self._scratch = scn.geoms[scn.maxgeom - 1]
        self._zero3 = np.zeros(3)
        self._eye9 = np.eye(3).ravel()

    def segment(self, a, b, rgba, width: float) -> np.ndarray:
        """The bytes of a line segment from ``a`` to ``b`` (MuJoCo world, m), as overlays.add_line."""
        g = self._scratch
        mujoco.mjv_initGeom(g, mujoco.mjtGeom.mjGEOM_LINE, self._zero3, self._zero3, self._eye9,
                            np.asarray(rgba, dtype=np.float32))
        mujoco.mjv_connector(g, mujoco.mjtGeom.mjGEOM_LINE, width, a, b)
        return self.rows[-1].copy()

    def append(self, rows: np.ndarray, rgba: np.ndarray | None = None) -> int:
        scn = self.scn
        n0 = scn.ngeom
        # the last geom is the scratch: never filled (the per-call path could use it; 10,000 geoms
        # of the renderer's scene are far more than a frame adds)
        k = max(0, min(len(rows), scn.maxgeom - 1 - n0))
        if k:
            self.rows[n0 : n0 + k] = rows[:k]
            if rgba is not None:
                self.rows[n0 : n0 + k, RGBA_OFFSET : RGBA_OFFSET + 16] = (
                    np.ascontiguousarray(rgba[:k], dtype=np.float32).view(np.uint8).reshape(k, 16))
            scn.ngeom = n0 + k
        return k
