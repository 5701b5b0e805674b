"""The frame renderer: :class:`FrameRenderer` turns the current state of a running
:class:`~ucat_twin.sim.loop.Simulation` into an RGB frame (offscreen OpenGL through
``mujoco.Renderer``).

What a frame shows: the pool scene (:mod:`ucat_twin.plant.scene`) from the ``chase`` camera
(:class:`~ucat_twin.viz.camera.ChaseCamera`) or the scene's fixed ``top`` camera; the overlays of
:mod:`ucat_twin.viz.overlays` (reference ellipse, eta_d, trail, faulty fins in red or orange);
and the caption (:mod:`ucat_twin.viz.text`).

Rendering never changes the physics. The renderer reads ``sim.twin.model`` and ``sim.twin.data``
only: it renders from a *copy* of the model (so the few visual settings changed for rendering,
the offscreen buffer size, the hidden water slab, never touch the twin's model), through its own
``mjvScene`` and ``MjvOption``; decorations are user geoms appended to that scene and the fin
colour is changed in the scene's geoms, never in the model; ``mj_forward`` is never called.
``mjv_updateScene`` reads the kinematics that the twin's last physics step left in ``data``.

Speed (measured on Mesa llvmpipe, where ``mjr_render`` is most of a frame): the
offscreen buffer has the frame's size (not the model's 1920 x 1080, so no larger buffer is
cleared per frame); inside the pool the chase camera sees neither the skybox (hidden by the walls
and the opaque underside of the water surface) nor needs the translucent slab, so neither is
drawn; see :class:`~ucat_twin.viz.options.RenderOptions` ``skybox``, ``water_slab``, ``offscreen``.
"""

from __future__ import annotations

import collections
import copy
import math

import mujoco
import numpy as np

from ucat_twin.core.constants import CHASE_CAMERA, TOP_CAMERA
from ucat_twin.viz.camera import ChaseCamera, pool_interior
from ucat_twin.viz.options import RenderOptions
from ucat_twin.viz.overlays import (
    FAULT_RGBA,
    REFERENCE_MARKER_RADIUS,
    REFERENCE_RGBA,
    TRAIL_FADE_MIN,
    TRAIL_FADE_RGB,
    TRAIL_RGBA,
    TRAIL_SAMPLE_PERIOD,
    FaultClock,
    add_line,
    add_sphere,
    caption_lines,
    eta_d_of,
    fin_geom_ids,
    reference_path_mj,
)
from ucat_twin.core.frames import vec_to_mj
from ucat_twin.plant.scene import UNDERSIDE_GROUP, configure_scene
from ucat_twin.viz.text import TextPainter, darken

__all__ = ["FrameRenderer", "WATER_SLAB_GEOM", "WATER_UNDERSIDE_GEOM", "gl_renderer_name", "is_software"]

WATER_SLAB_GEOM = "water_surface"
"""the scene's translucent water-surface slab (plant/scene.py)."""
WATER_UNDERSIDE_GEOM = "water_surface_underside"
"""the scene's opaque, downward-facing water surface (plant/scene.py, geom group UNDERSIDE_GROUP),
shown by the chase view inside the pool only."""

_SOFTWARE_GL = ("llvmpipe", "softpipe", "swrast", "swiftshader", "software")


def gl_renderer_name() -> str:
    """GL_RENDERER of the current OpenGL context ("" when it cannot be read)."""
    try:
        from OpenGL import GL

        name = GL.glGetString(GL.GL_RENDERER)
        return name.decode(errors="replace") if isinstance(name, bytes) else str(name or "")
    except Exception:  # noqa: BLE001 - only a hint for the antialiasing default
        return ""


def is_software(name: str) -> bool:
    """Whether a GL_RENDERER string names a software rasteriser (Mesa llvmpipe and the like)."""
    low = name.lower()
    return any(s in low for s in _SOFTWARE_GL)


class FrameRenderer:
    """Renders frames of a :class:`~ucat_twin.sim.loop.Simulation`, reading its model and data only.

    ``observe(sim)`` must be called once per control tick (it records the trail and fault onsets);
    ``render(sim)`` returns the current frame, (height, width, 3) uint8.
    """

    def __init__(self, sim, options: RenderOptions | None = None):
        self.options = (options or RenderOptions()).resolve(sim.scenario)
        o = self.options
        twin = sim.twin
        src = twin.model
        # A copy of the model for rendering: its visual settings may be changed (offscreen buffer,
        # the slab's alpha) without touching the twin's model; the copy has the same structure, so
        # it renders the twin's data as is.
        self._vis_model = copy.copy(src)
        vm = self._vis_model
        vg = vm.vis.global_
        if o.offscreen == "frame":
            vg.offwidth, vg.offheight = o.width, o.height
        else:
            vg.offwidth = max(int(vg.offwidth), o.width)
            vg.offheight = max(int(vg.offheight), o.height)
        if o.antialias is not None:
            vm.vis.quality.offsamples = o.antialias
        self._pool_box = pool_interior(src)
        underside = mujoco.mj_name2id(src, mujoco.mjtObj.mjOBJ_GEOM, WATER_UNDERSIDE_GEOM) >= 0
        enclosed = o.camera == CHASE_CAMERA and self._pool_box is not None and underside
        # the look: the translucent slab only where it is seen through (the top view); the skybox
        # only where anything of it can be seen (not from the chase camera inside the pool)
        self.water_slab = (not enclosed) if o.water_slab is None else bool(o.water_slab)
        self.skybox = (not enclosed) if o.skybox is None else bool(o.skybox)
        slab = mujoco.mj_name2id(src, mujoco.mjtObj.mjOBJ_GEOM, WATER_SLAB_GEOM)
        if slab >= 0 and not self.water_slab:
            vm.geom_rgba[slab, 3] = 0.0  # a geom of alpha 0 is not added to the scene
        self._renderer = mujoco.Renderer(vm, height=o.height, width=o.width)
        self.gl_renderer = gl_renderer_name()
        if o.antialias is None and is_software(self.gl_renderer) and vm.vis.quality.offsamples:
            self._renderer.close()
            vm.vis.quality.offsamples = 0
            self._renderer = mujoco.Renderer(vm, height=o.height, width=o.width)
        self._option = mujoco.MjvOption()
        # the surface's underside, seen from below, stands in for the slab (and the sky behind it)
        self.underside = enclosed and not self.water_slab
        self._option.geomgroup[UNDERSIDE_GROUP] = int(self.underside)
        configure_scene(self._renderer.scene)  # fog on; shadows, reflections off (the scene's flags)
        self._renderer.scene.flags[mujoco.mjtRndFlag.mjRND_SKYBOX] = int(self.skybox)
        self._hull = int(twin.hull_body_id)
        self._fin_geoms = fin_geom_ids(src, tuple(twin.fin_body_ids))
        self._geom_fin: dict[int, str] = {g: fin for fin, gs in self._fin_geoms.items() for g in gs}
        self._ellipse = reference_path_mj(sim)
        self.clock = FaultClock(sim.t)
        maxlen = int(math.ceil(o.trail_seconds / TRAIL_SAMPLE_PERIOD)) + 1
        self._trail: collections.deque[np.ndarray] = collections.deque(maxlen=maxlen)
        self._next_trail_t = -math.inf
        self._top_id = mujoco.mj_name2id(src, mujoco.mjtObj.mjOBJ_CAMERA, TOP_CAMERA)
        self._chase = ChaseCamera(src, self._hull)
        self._free = mujoco.MjvCamera()
        self._text = TextPainter(max(9, int(round(o.height * 0.034)))) if o.caption else None
        self._buffer = np.empty((o.height, o.width, 3), dtype=np.uint8)
        self._inset = None
        if o.onboard:  # the onboard camera's picture-in-picture (OpenCV, imported only then)
            from ucat_twin.viz.onboard import OnboardInset

            self._inset = OnboardInset(sim, o.width, o.height)
        self.observe(sim)

    # -- per tick ---------------------------------------------------------------------------
    def observe(self, sim) -> None:
        """Record what the frames need between frames (trail points, fault onsets); read only."""
        t = float(sim.t)
        self.clock.observe(t, dict(getattr(sim.twin, "faults", {}) or {}))
        if t + 1e-9 >= self._next_trail_t:
            self._trail.append(np.array(sim.twin.data.xpos[self._hull], dtype=float))
            self._next_trail_t = t + TRAIL_SAMPLE_PERIOD

    # -- camera -----------------------------------------------------------------------------
    def _camera(self, sim):
        if self.options.camera == TOP_CAMERA:
            if self._top_id >= 0:
                return int(self._top_id)
            cam = self._free
            cam.type = mujoco.mjtCamera.mjCAMERA_FREE
            mujoco.mjv_defaultFreeCamera(self._vis_model, cam)
            cam.elevation = -90.0
            cam.azimuth = 90.0
            return cam
        return self._chase.update(sim.twin.data, sim.t)

    # -- decorations ------------------------------------------------------------------------
    def _decorate(self, sim) -> None:
        scn = self._renderer.scene
        # faulty fins in red: the scene's copy of each fin geom, never the model's rgba
        faults = dict(getattr(sim.twin, "faults", {}) or {})
        if faults:
            for i in range(scn.ngeom):
                g = scn.geoms[i]
                if g.objtype == mujoco.mjtObj.mjOBJ_GEOM:
                    fin = self._geom_fin.get(int(g.objid))
                    if fin is not None and fin in faults:
                        g.rgba[:] = FAULT_RGBA.get(faults[fin], FAULT_RGBA["dead"])
        width = max(1.5, self.options.height / 300.0)
        pts = self._ellipse
        for i in range(len(pts) - 1):
            add_line(scn, pts[i], pts[i + 1], REFERENCE_RGBA, width)
        trail = list(self._trail)
        trail.append(np.array(sim.twin.data.xpos[self._hull], dtype=float))
        n = len(trail)
        base = np.asarray(TRAIL_RGBA, dtype=np.float32)
        fade = np.asarray(TRAIL_FADE_RGB + (1.0,), dtype=np.float32)
        for i in range(n - 1):
            w = TRAIL_FADE_MIN + (1.0 - TRAIL_FADE_MIN) * (i + 1) / max(n - 1, 1)
            add_line(scn, trail[i], trail[i + 1], fade + w * (base - fade), width * 1.3)
        eta_d = eta_d_of(sim)
        if eta_d is not None:
            add_sphere(scn, vec_to_mj(eta_d[:3]), REFERENCE_MARKER_RADIUS, REFERENCE_RGBA)

    def _caption(self, frame: np.ndarray, sim) -> None:
        tp = self._text
        if tp is None:
            return
        lines = caption_lines(sim, self.clock)
        pad = max(3, tp.size_px // 2)
        lh = tp.line_height
        w = max(tp.width(text) for text, _ in lines)
        darken(frame, 0, 0, w + 2 * pad, pad + lh * len(lines) + pad // 2)
        for k, (text, rgb) in enumerate(lines):
            tp.draw(frame, text, pad, pad + lh * k + tp.size_px, rgb)

    def render(self, sim) -> np.ndarray:
        """The current frame, (height, width, 3) uint8 RGB (the same buffer on every call)."""
        cam = self._camera(sim)
        self._renderer.update_scene(sim.twin.data, cam, self._option)
        self._decorate(sim)
        frame = self._renderer.render(out=self._buffer)
        self._caption(frame, sim)
        if self._inset is not None:
            self._inset.draw(frame, sim)
        return frame

    def close(self) -> None:
        if getattr(self, "_inset", None) is not None:
            self._inset.close()
            self._inset = None
        if self._renderer is not None:
            self._renderer.close()
            self._renderer = None

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        self.close()
