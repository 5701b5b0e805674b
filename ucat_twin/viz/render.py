"""Offscreen MP4 renders of a running :class:`~ucat_twin.sim.loop.Simulation` (issue 5, Renders).

What a frame shows: the pool scene (:mod:`ucat_twin.plant.scene`) from the ``chase`` camera (an
``mjvCamera`` driven here, following the robot with exponential smoothing) or the scene's fixed
``top`` camera; the reference ellipse of Eqs. 46-47 from the robot's initial position (through
:meth:`ucat_twin.control.guidance.Guidance.setpoint_xy`, the set-point function the controller uses), at
the depth z_p of Eq. 48; the current filtered reference eta_d of Eq. 45 as a small sphere; the
robot's trail (its last ``trail_seconds`` of positions); failed fins drawn in red (partial ones in
orange); and a caption with scenario, controller, simulated time, fault state and the allocation
in use.

Rendering never changes the physics. The renderer reads ``sim.twin.model`` and ``sim.twin.data``
only: it renders from a *copy* of the model (so the few visual settings changed for rendering,
the offscreen buffer size, never touch the twin's model), through its own ``mjvScene`` and
``MjvOption``; decorations are user geoms appended to that scene and the fin colour is changed in
the scene's geoms, never in the model; ``mj_forward`` is never called. ``mjv_updateScene`` reads
the kinematics that the twin's last physics step left in ``data`` (``xpos``, ``xmat``, ...).
Tested: a scenario gives bit-identical logs and metrics with and without a render.

Timing: frame k (k = 0, 1, ..., N - 1, N = round(duration x fps)) shows the state at the first
control tick whose time is >= k / fps (frame 0 is the initial state); the video therefore lasts
N / fps = duration seconds (to one frame) and plays in real time.

Files: every MP4 is written under a temporary name beside the final one and renamed when the
encoder has finished (:func:`ucat_twin.core.io.atomic_path`); an interrupted render (Ctrl-C, SIGTERM)
deletes the temporary file, so the final name holds either a complete video or nothing new.

``MUJOCO_GL`` is set to ``egl`` (if not already set) before MuJoCo is imported: MuJoCo picks its
OpenGL backend when it is first imported, so a program that imported MuJoCo earlier must set
``MUJOCO_GL=egl`` itself. :func:`render_many` runs each scenario in a fresh process, where the
variable is always in force.
"""

from __future__ import annotations

import os

os.environ.setdefault("MUJOCO_GL", "egl")

import collections
import copy
import math
import multiprocessing as mp
import queue as queue_mod
import signal
import sys
import time
from dataclasses import dataclass, replace
from pathlib import Path
from typing import Any, Sequence

import mujoco
import numpy as np

from ucat_twin.core.errors import ConfigError, OutputError, UcatError
from ucat_twin.core.frames import vec_to_mj
from ucat_twin.core.io import atomic_path
from ucat_twin.core.params import FIN_NAMES, GuidanceParams
from ucat_twin.plant.scene import TOP_CAMERA, configure_scene

__all__ = [
    "CAMERAS",
    "RenderOptions",
    "FrameRenderer",
    "VideoRecorder",
    "RenderResult",
    "frame_count",
    "render_scenario",
    "render_many",
    "render_still",
    "reference_path_mj",
    "chase_distance",
    "fin_geom_ids",
    "caption_lines",
]

CAMERAS: tuple[str, ...] = ("chase", "top")
"""Cameras a render may use: ``chase`` (follows the robot, driven here) and ``top`` (the scene's)."""

MAX_SIZE = 3840
"""px, the largest frame width or height (4K UHD, as scenario files allow)."""

FPS_RANGE = (1, 120)
"""frames per second allowed."""

# --- look of the decorations (Twin choices, visual only) -------------------------------------
REFERENCE_RGBA = (1.0, 0.85, 0.15, 1.0)
"""colour of the reference ellipse (Eqs. 46-47) and of the eta_d marker (Eq. 45). Decorations
are opaque: transparent geoms cost a sorted extra pass, about 4 ms a frame on llvmpipe."""
TRAIL_RGBA = (1.0, 0.45, 0.05, 1.0)
"""colour of the robot's trail; its oldest end fades towards TRAIL_FADE_RGB (by colour, opaque)."""
TRAIL_FADE_RGB = (0.10, 0.36, 0.42)
"""the water's colour (the scene's fog), which the trail's oldest end fades into."""
TRAIL_FADE_MIN = 0.25
"""weight of TRAIL_RGBA at the trail's oldest end (1 at the robot)."""
FAULT_RGBA = {"dead": (0.95, 0.05, 0.05, 1.0), "stuck": (0.95, 0.05, 0.05, 1.0), "partial": (1.0, 0.45, 0.0, 1.0)}
"""colour of a faulty fin by fault kind: failed fins red, a partial fin orange."""
ELLIPSE_SEGMENTS = 96
"""line segments of the drawn reference ellipse (one lap of Eqs. 46-47)."""
TRAIL_SAMPLE_PERIOD = 0.25
"""s, one trail point per this much simulated time (plus the robot's current position)."""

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


def _check_int(name: str, value: Any, lo: int, hi: int, *, even: bool = False) -> int:
    ok = isinstance(value, (int, np.integer)) and not isinstance(value, bool) and lo <= value <= hi
    if ok and even and value % 2:
        ok = False
    if not ok:
        what = f"an even integer in [{lo}, {hi}]" if even else f"an integer in [{lo}, {hi}]"
        raise ConfigError(f"{name} = {value!r} is not allowed; it must be {what}")
    return int(value)


@dataclass(frozen=True)
class RenderOptions:
    """Video settings. ``width``, ``height``, ``fps``, ``camera`` left at None take the scenario's
    ``[render]`` values (defaults 960 x 540, 30 fps, chase); :meth:`resolve` fills them in.

    width, height: px, even (H.264 with yuv420p needs even sizes), in [16, 3840].
    fps:           frames per second, in [1, 120].
    camera:        "chase" | "top".
    trail_seconds: s, how much of the robot's past path the trail shows (> 0).
    crf:           H.264 constant rate factor, 0 (lossless) .. 51 (worst); 23 is x264's default.
    preset:        x264 preset (speed against file size), e.g. "veryfast", "medium".
    caption:       draw the caption (scenario, controller, time, faults, allocation).
    antialias:     multisamples per pixel; None = auto: the model's (4) on a GPU, 0 on a software
                   renderer (Mesa llvmpipe), where multisampling costs 3-4x the frame time.
    """

    width: int | None = None
    height: int | None = None
    fps: int | None = None
    camera: str | None = None
    trail_seconds: float = 30.0
    crf: int = 23
    preset: str = "veryfast"
    caption: bool = True
    antialias: int | None = None

    _PRESETS = ("ultrafast", "superfast", "veryfast", "faster", "fast", "medium", "slow", "slower", "veryslow")

    @classmethod
    def from_args(cls, args) -> "RenderOptions":
        """From the CLI's parsed arguments (``width``, ``height``, ``fps``, ``camera``; None = the
        scenario's value)."""
        return cls(
            width=getattr(args, "width", None),
            height=getattr(args, "height", None),
            fps=getattr(args, "fps", None),
            camera=getattr(args, "camera", None),
        )

    def resolve(self, scenario=None) -> "RenderOptions":
        """These options with every None replaced by the scenario's ``[render]`` value (or the
        defaults 960, 540, 30, chase without a scenario), checked: ConfigError naming the option,
        the value and what is allowed."""
        sr = getattr(scenario, "render", None)

        def pick(name, default):
            v = getattr(self, name)
            if v is None and sr is not None:
                v = getattr(sr, name, None)
            return default if v is None else v

        out = replace(
            self,
            width=pick("width", 960),
            height=pick("height", 540),
            fps=pick("fps", 30),
            camera=pick("camera", "chase"),
        )
        _check_int("width", out.width, 16, MAX_SIZE, even=True)
        _check_int("height", out.height, 16, MAX_SIZE, even=True)
        _check_int("fps", out.fps, *FPS_RANGE)
        if out.camera not in CAMERAS:
            raise ConfigError(f"camera = {out.camera!r} is not allowed; it must be one of {', '.join(CAMERAS)}")
        ts = out.trail_seconds
        if not (isinstance(ts, (int, float)) and math.isfinite(ts) and ts > 0):
            raise ConfigError(f"trail_seconds = {ts!r} is not allowed; it must be a finite number > 0 (s)")
        _check_int("crf", out.crf, 0, 51)
        if out.antialias is not None:
            _check_int("antialias", out.antialias, 0, 16)
        if out.preset not in self._PRESETS:
            raise ConfigError(f"preset = {out.preset!r} is not allowed; it must be one of {', '.join(self._PRESETS)}")
        return out


def frame_count(duration: float, fps: int) -> int:
    """Frames of a render of ``duration`` s at ``fps``: round(duration x fps), at least 1; frame k
    is taken at simulated time k / fps, so the video lasts duration seconds (to one frame)."""
    return max(1, int(round(float(duration) * int(fps))))


# ============================================================================ scene helpers
def reference_path_mj(sim, n: int = ELLIPSE_SEGMENTS) -> np.ndarray:
    """(n + 1, 3) MuJoCo-world points of one lap of the reference ellipse, Eqs. 46-47 at depth z_p
    (Eq. 48), from the robot's initial position (x_i, y_i). Uses the plugin's own
    :class:`~ucat_twin.control.guidance.Guidance` (its ``setpoint_xy``, already reset to the initial pose),
    or a fresh one reset to the twin's current true pose when the plugin has none."""
    from ucat_twin.control.guidance import Guidance

    guidance = getattr(sim.plugin, "guidance", None)
    if not isinstance(guidance, Guidance) or getattr(guidance, "_origin", None) is None:
        guidance = Guidance(GuidanceParams(), dt=float(getattr(sim, "control_period", 0.01)))
        guidance.reset(sim.twin.true_state().eta)
    p = guidance.params
    omega = p.omega_x if p.omega_x > 0 else 1.0
    tau = np.linspace(0.0, 2.0 * math.pi / omega, n + 1)
    x_p, y_p = guidance.setpoint_xy(tau)  # Eqs. 46-47
    ned = np.column_stack([x_p, y_p, np.full_like(x_p, p.z_p)])  # Eq. 48
    return vec_to_mj(ned)


def _descendants(model: mujoco.MjModel, root: int) -> set[int]:
    out = {int(root)}
    for b in range(model.nbody):
        chain, bb = [], b
        while bb > 0 and bb not in out:
            chain.append(bb)
            bb = int(model.body_parentid[bb])
        if bb in out:
            out.update(chain)
    return out


def fin_geom_ids(model: mujoco.MjModel, fin_body_ids: Sequence[int]) -> dict[str, frozenset[int]]:
    """Geoms of each fin (FR, RR, RL, FL): the geoms of the fin body and of every body below it."""
    out = {}
    for name, bid in zip(FIN_NAMES, fin_body_ids):
        bodies = _descendants(model, int(bid))
        out[name] = frozenset(int(g) for g in range(model.ngeom) if int(model.geom_bodyid[g]) in bodies)
    return out


class FaultClock:
    """Onset times of the twin's faults, observed once per control tick.

    A fault (scheduled or injected by the viewer) is applied between ticks, when the twin's time is
    that of the previous observation; so its onset is the time of the last tick before it appeared.
    """

    def __init__(self, t0: float):
        self._last_t = float(t0)
        self.onset: dict[str, tuple[str, float]] = {}

    def observe(self, t: float, faults: dict) -> None:
        for fin in list(self.onset):
            if fin not in faults:
                del self.onset[fin]
        for fin, kind in faults.items():
            known = self.onset.get(fin)
            if known is None or known[0] != kind:
                self.onset[fin] = (kind, self._last_t)
        self._last_t = float(t)


_CONTROLLER_LABEL = {"pid": "PID (Eq. 42)", "smc": "SMC (Eq. 44)", "open_loop": "open loop"}


def caption_lines(sim, clock: FaultClock | None = None) -> list[tuple[str, tuple[int, int, int]]]:
    """The caption as (text, RGB colour) lines: scenario and controller; simulated time; fault state
    (e.g. "FR dead since 30.0 s", red); the allocation in use (Table 2 matrix or Eq. 6's B^-1)."""
    sc = sim.scenario
    ctype = getattr(getattr(sc, "controller", None), "type", "?")
    white, red, amber = (255, 255, 255), (255, 90, 80), (255, 210, 90)
    lines = [(f"{sc.name}  |  {_CONTROLLER_LABEL.get(ctype, str(ctype))}", white)]
    lines.append((f"t = {sim.t:6.1f} s", white))
    faults = dict(getattr(sim.twin, "faults", {}) or {})
    if faults:
        parts = []
        for fin in FIN_NAMES:
            if fin in faults:
                onset = clock.onset.get(fin) if clock is not None else None
                since = f" since {onset[1]:.1f} s" if onset is not None else ""
                parts.append(f"{fin} {faults[fin]}{since}")
        lines.append(("fault: " + ", ".join(parts), red))
    else:
        lines.append(("all fins healthy", white))
    used = tuple(getattr(sim.plugin, "allocation_faulty", ()) or ())
    if used:
        lines.append((f"allocation: fault-tolerant without {', '.join(used)} (Table 2)", amber))
    else:
        lines.append(("allocation: nominal, four fins (Eq. 6)", white))
    return lines


# ============================================================================ caption text
class TextPainter:
    """Draws text into RGB frames with matplotlib's FreeType rasteriser (no extra dependency).

    Each distinct string is rasterised once (an LRU cache of alpha masks), so a caption costs a
    few alpha blends of small arrays per frame."""

    def __init__(self, size_px: int, cache: int = 256):
        from matplotlib import font_manager
        from matplotlib.ft2font import FT2Font

        self.size_px = int(size_px)
        self._font = FT2Font(font_manager.findfont(font_manager.FontProperties(family="DejaVu Sans")))
        self._cache: collections.OrderedDict[str, tuple[np.ndarray, int]] = collections.OrderedDict()
        self._cache_size = int(cache)
        h = self._mask("Ag|y")[0].shape[0]  # tallest glyphs: sets the line pitch
        self.line_height = int(math.ceil(max(h, self.size_px) * 1.25))

    def _mask(self, text: str) -> tuple[np.ndarray, int]:
        """(alpha (h, w) float32 in [0, 1], descent in px below the baseline)."""
        hit = self._cache.get(text)
        if hit is not None:
            self._cache.move_to_end(text)
            return hit
        f = self._font
        f.set_size(self.size_px, 72)
        f.set_text(text, 0.0)
        f.draw_glyphs_to_bitmap(antialiased=True)
        img = np.asarray(f.get_image(), dtype=np.float32) / 255.0
        descent = int(round(f.get_descent() / 64.0))
        out = (img, descent)
        self._cache[text] = out
        if len(self._cache) > self._cache_size:
            self._cache.popitem(last=False)
        return out

    def width(self, text: str) -> int:
        return int(self._mask(text)[0].shape[1])

    def draw(self, frame: np.ndarray, text: str, x: int, baseline: int, rgb) -> None:
        """Blend ``text`` into ``frame`` (H, W, 3) uint8 with its baseline at row ``baseline``."""
        alpha, descent = self._mask(text)
        h, w = alpha.shape
        top = baseline + descent - h
        y0, x0 = max(top, 0), max(x, 0)
        y1, x1 = min(top + h, frame.shape[0]), min(x + w, frame.shape[1])
        if y1 <= y0 or x1 <= x0:
            return
        a = alpha[y0 - top : y1 - top, x0 - x : x1 - x, None]
        region = frame[y0:y1, x0:x1].astype(np.float32)
        region += a * (np.asarray(rgb, dtype=np.float32) - region)
        frame[y0:y1, x0:x1] = region.astype(np.uint8)


def _darken(frame: np.ndarray, x0: int, y0: int, x1: int, y1: int, factor: float = 0.45) -> None:
    y0, x0 = max(y0, 0), max(x0, 0)
    y1, x1 = min(y1, frame.shape[0]), min(x1, frame.shape[1])
    if y1 > y0 and x1 > x0:
        region = frame[y0:y1, x0:x1]
        region[...] = (region.astype(np.uint16) * int(round(factor * 256)) >> 8).astype(np.uint8)


# ============================================================================ frames
def _pool_interior(model: mujoco.MjModel) -> tuple[tuple[float, float], tuple[float, float]] | None:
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


_SOFTWARE_GL = ("llvmpipe", "softpipe", "swrast", "swiftshader", "software")


def _gl_renderer_name() -> str:
    """GL_RENDERER of the current OpenGL context ("" when it cannot be read)."""
    try:
        from OpenGL import GL

        name = GL.glGetString(GL.GL_RENDERER)
        return name.decode(errors="replace") if isinstance(name, bytes) else str(name or "")
    except Exception:  # noqa: BLE001 - only a hint for the antialiasing default
        return ""


def _is_software(name: str) -> bool:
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
        # A copy of the model for rendering: its visual settings may be changed (offscreen buffer)
        # without touching the twin's model; the copy has the same structure, so it renders the
        # twin's data as is.
        self._vis_model = copy.copy(src)
        vg = self._vis_model.vis.global_
        vg.offwidth = max(int(vg.offwidth), o.width)
        vg.offheight = max(int(vg.offheight), o.height)
        if o.antialias is not None:
            self._vis_model.vis.quality.offsamples = o.antialias
        self._renderer = mujoco.Renderer(self._vis_model, height=o.height, width=o.width)
        self.gl_renderer = _gl_renderer_name()
        if o.antialias is None and _is_software(self.gl_renderer) and self._vis_model.vis.quality.offsamples:
            self._renderer.close()
            self._vis_model.vis.quality.offsamples = 0
            self._renderer = mujoco.Renderer(self._vis_model, height=o.height, width=o.width)
        self._option = mujoco.MjvOption()
        configure_scene(self._renderer.scene)  # fog on; shadows, reflections off (the scene's flags)
        self._hull = int(twin.hull_body_id)
        self._fin_geoms = fin_geom_ids(src, tuple(twin.fin_body_ids))
        self._geom_fin: dict[int, str] = {g: fin for fin, gs in self._fin_geoms.items() for g in gs}
        self._ellipse = reference_path_mj(sim)
        self.clock = FaultClock(sim.t)
        maxlen = int(math.ceil(o.trail_seconds / TRAIL_SAMPLE_PERIOD)) + 1
        self._trail: collections.deque[np.ndarray] = collections.deque(maxlen=maxlen)
        self._next_trail_t = -math.inf
        self._top_id = mujoco.mj_name2id(src, mujoco.mjtObj.mjOBJ_CAMERA, TOP_CAMERA)
        self._cam = mujoco.MjvCamera()
        self._cam_state: tuple[np.ndarray, float, float] | None = None  # smoothed lookat, azimuth, distance
        self._pool_box = _pool_interior(src)
        self._az_offset = CHASE_AZIMUTH_OFFSET_DEG
        self._cam_t: float | None = None
        self._text = TextPainter(max(9, int(round(o.height * 0.034)))) if o.caption else None
        self._buffer = np.empty((o.height, o.width, 3), dtype=np.uint8)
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
    def _robot_yaw_mj_deg(self, data) -> float:
        xmat = np.asarray(data.xmat[self._hull]).reshape(3, 3)
        return math.degrees(math.atan2(xmat[1, 0], xmat[0, 0]))  # heading of body x in MuJoCo's world

    def _update_chase(self, sim) -> mujoco.MjvCamera:
        data = sim.twin.data
        pos = np.array(data.xpos[self._hull], dtype=float)
        yaw = self._robot_yaw_mj_deg(data)
        az_target = yaw + self._az_offset
        good = CHASE_ROOM_FRACTION * CHASE_DISTANCE
        if self._wall_distance(pos, az_target, CHASE_ELEVATION_DEG) < good:
            rooms = [(self._wall_distance(pos, yaw + off, CHASE_ELEVATION_DEG), -k, off)
                     for k, off in enumerate(CHASE_AZIMUTH_ALTERNATIVES_DEG)]
            fits = [off for room, _, off in rooms if room >= good]
            self._az_offset = fits[0] if fits else max(rooms)[2]
            az_target = yaw + self._az_offset
        t = float(sim.t)
        if self._cam_state is None:
            look, az = pos, az_target
            dist = self._wall_distance(look, az, CHASE_ELEVATION_DEG)
        else:
            look, az, dist = self._cam_state
            dt = max(t - (self._cam_t if self._cam_t is not None else t), 0.0)
            a_p = 1.0 - math.exp(-dt / CHASE_TAU_POSITION)
            a_h = 1.0 - math.exp(-dt / CHASE_TAU_HEADING)
            look = look + a_p * (pos - look)
            d_az = (az_target - az + 180.0) % 360.0 - 180.0  # shortest way round
            az = (az + a_h * d_az) % 360.0
            d_target = self._wall_distance(look, az, CHASE_ELEVATION_DEG)
            # move in towards a wall at once (never look from behind it), back out smoothly
            dist = d_target if d_target < dist else dist + a_p * (d_target - dist)
        self._cam_state, self._cam_t = (look, az, dist), t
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

    def _wall_distance(self, look: np.ndarray, az_deg: float, el_deg: float) -> float:
        return chase_distance(look, az_deg, el_deg, self._pool_box)

    def _camera(self, sim):
        if self.options.camera == "top":
            if self._top_id >= 0:
                return int(self._top_id)
            cam = self._cam
            cam.type = mujoco.mjtCamera.mjCAMERA_FREE
            mujoco.mjv_defaultFreeCamera(self._vis_model, cam)
            cam.elevation = -90.0
            cam.azimuth = 90.0
            return cam
        return self._update_chase(sim)

    # -- decorations ------------------------------------------------------------------------
    def _add(self, scn) -> mujoco.MjvGeom | None:
        if scn.ngeom >= scn.maxgeom:
            return None
        g = scn.geoms[scn.ngeom]
        scn.ngeom += 1
        return g

    _ZERO3 = np.zeros(3)
    _EYE9 = np.eye(3).ravel()

    def _line(self, scn, a, b, rgba, width) -> None:
        g = self._add(scn)
        if g is None:
            return
        mujoco.mjv_initGeom(g, mujoco.mjtGeom.mjGEOM_LINE, self._ZERO3, self._ZERO3, self._EYE9,
                            np.asarray(rgba, dtype=np.float32))
        mujoco.mjv_connector(g, mujoco.mjtGeom.mjGEOM_LINE, width, a, b)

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
            self._line(scn, pts[i], pts[i + 1], REFERENCE_RGBA, width)
        trail = list(self._trail)
        trail.append(np.array(sim.twin.data.xpos[self._hull], dtype=float))
        n = len(trail)
        base = np.asarray(TRAIL_RGBA, dtype=np.float32)
        fade = np.asarray(TRAIL_FADE_RGB + (1.0,), dtype=np.float32)
        for i in range(n - 1):
            w = TRAIL_FADE_MIN + (1.0 - TRAIL_FADE_MIN) * (i + 1) / max(n - 1, 1)
            self._line(scn, trail[i], trail[i + 1], fade + w * (base - fade), width * 1.3)
        info = getattr(sim.plugin, "info", None)
        ref = getattr(info, "ref", None)
        eta_d = getattr(ref, "eta_d", None)
        if eta_d is not None and np.all(np.isfinite(eta_d)):
            g = self._add(scn)
            if g is not None:
                mujoco.mjv_initGeom(g, mujoco.mjtGeom.mjGEOM_SPHERE, np.array([0.025, 0.0, 0.0]),
                                    vec_to_mj(np.asarray(eta_d[:3], dtype=float)), np.eye(3).ravel(),
                                    np.asarray(REFERENCE_RGBA, dtype=np.float32))

    def _caption(self, frame: np.ndarray, sim) -> None:
        tp = self._text
        if tp is None:
            return
        lines = caption_lines(sim, self.clock)
        pad = max(3, tp.size_px // 2)
        lh = tp.line_height
        w = max(tp.width(text) for text, _ in lines)
        _darken(frame, 0, 0, w + 2 * pad, pad + lh * len(lines) + pad // 2)
        for k, (text, rgb) in enumerate(lines):
            tp.draw(frame, text, pad, pad + lh * k + tp.size_px, rgb)

    def render(self, sim) -> np.ndarray:
        """The current frame, (height, width, 3) uint8 RGB (the same buffer on every call)."""
        cam = self._camera(sim)
        self._renderer.update_scene(sim.twin.data, cam, self._option)
        self._decorate(sim)
        frame = self._renderer.render(out=self._buffer)
        self._caption(frame, sim)
        return frame

    def close(self) -> None:
        if self._renderer is not None:
            self._renderer.close()
            self._renderer = None

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        self.close()


# ============================================================================ video
class VideoRecorder:
    """An ``on_tick`` callback for :meth:`Simulation.run` that writes frames to an open imageio
    writer: frame k is grabbed at the first tick with simulated time >= k / fps."""

    def __init__(self, sim, writer, options: RenderOptions | None = None, n_frames: int | None = None):
        self.frames = FrameRenderer(sim, options)
        self.options = self.frames.options
        self.writer = writer
        self.n_frames = frame_count(sim.scenario.duration, self.options.fps) if n_frames is None else int(n_frames)
        self.written = 0
        self.render_seconds = 0.0
        self.encode_seconds = 0.0
        self(sim, observe=False)  # frame 0: the initial state

    def __call__(self, sim, observe: bool = True) -> None:
        if observe:
            self.frames.observe(sim)
        fps = self.options.fps
        while self.written < self.n_frames and float(sim.t) + 1e-9 >= self.written / fps:
            t0 = time.perf_counter()
            frame = self.frames.render(sim)
            t1 = time.perf_counter()
            self.writer.append_data(frame)
            self.encode_seconds += time.perf_counter() - t1
            self.render_seconds += t1 - t0
            self.written += 1

    def close(self) -> None:
        self.frames.close()


def open_writer(path: Path, options: RenderOptions):
    """An imageio FFMPEG writer: H.264 (libx264), yuv420p, the given fps, crf and preset."""
    import imageio.v2 as imageio

    return imageio.get_writer(
        str(path),
        format="FFMPEG",
        mode="I",
        fps=options.fps,
        codec="libx264",
        pixelformat="yuv420p",
        quality=None,
        macro_block_size=1,
        ffmpeg_log_level="error",
        ffmpeg_params=["-preset", options.preset, "-crf", str(options.crf), "-movflags", "+faststart"],
    )


@dataclass
class RenderResult:
    """A finished render: the run's result (log, metrics, error), the video and timings."""

    run: Any  # ucat_twin.sim.loop.RunResult
    video: Path
    frames: int
    render_seconds: float
    encode_seconds: float
    wall_seconds: float

    @property
    def ok(self) -> bool:
        return self.run.error is None


def render_scenario(scenario, video: str | os.PathLike, options: RenderOptions | None = None, *,
                    progress=None, sim=None) -> RenderResult:
    """Run ``scenario`` and write its MP4 to ``video`` (atomically: a temporary name beside it,
    renamed when complete). A PhysicsError stops the run; the video then ends at the failure and
    the result carries the error. ``progress``: a tqdm-like object updated once per tick."""
    from ucat_twin.sim.loop import Simulation

    video = Path(video)
    if video.suffix.lower() != ".mp4":
        raise ConfigError(f"video = {str(video)!r} is not allowed; it must be a path ending in .mp4")
    opts = (options or RenderOptions()).resolve(scenario)
    if sim is None:
        sim = Simulation(scenario)
    t_start = time.perf_counter()
    try:
        with atomic_path(video) as tmp:
            writer = open_writer(tmp, opts)
            try:
                rec = VideoRecorder(sim, writer, opts)
                try:
                    result = sim.run(on_tick=rec, progress=progress)
                finally:
                    rec.close()
            finally:
                writer.close()
    except OSError as err:
        raise OutputError(f"video {str(video)!r}: cannot be written ({err})") from err
    return RenderResult(result, video, rec.written, rec.render_seconds, rec.encode_seconds,
                        time.perf_counter() - t_start)


def render_still(scenario, t: float, path: str | os.PathLike, options: RenderOptions | None = None) -> Path:
    """Run ``scenario`` headless to simulated time ``t`` (s) and write that frame as a PNG to
    ``path`` (atomically), e.g. for the README's gallery. Raises PhysicsError if the run fails."""
    import imageio.v2 as imageio

    from ucat_twin.sim.loop import Simulation

    t = float(t)
    if not (math.isfinite(t) and 0.0 <= t <= float(scenario.duration)):
        raise ConfigError(f"t = {t!r} is not allowed; it must be a time in [0, {scenario.duration}] s")
    path = Path(path)
    sim = Simulation(scenario)
    with FrameRenderer(sim, options) as frames:
        while sim.t + 1e-9 < t and not sim.done:
            sim.tick()  # a PhysicsError propagates
            frames.observe(sim)
        image = frames.render(sim).copy()
    with atomic_path(path) as tmp:
        imageio.imwrite(tmp, image)
    return path


# ============================================================================ many, in parallel
class _QueueProgress:
    """A tqdm-like ``update`` that forwards tick counts to the parent in batches."""

    def __init__(self, q, index: int, batch: int = 50):
        self.q, self.index, self.batch, self.pending = q, index, batch, 0

    def update(self, n: int = 1) -> None:
        self.pending += n
        if self.pending >= self.batch:
            self.flush()

    def flush(self) -> None:
        if self.pending:
            self.q.put(("tick", self.index, self.pending))
            self.pending = 0


def _raise_on_sigterm(signum, frame):  # pragma: no cover - runs in child processes
    raise SystemExit(128 + signum)


def _interrupt_on_sigterm(signum, frame):
    raise KeyboardInterrupt(f"signal {signum}")


def _child(index: int, scenario, video: str, options: RenderOptions, runs_dir: str | None, q) -> None:
    """One render in a child process; sends ("done", index, dict) on the queue."""
    # (MUJOCO_GL=egl is in force: this module set it before importing MuJoCo in this process)
    signal.signal(signal.SIGTERM, _raise_on_sigterm)
    progress = _QueueProgress(q, index)
    out: dict[str, Any] = {"ok": False, "video": str(video), "metrics": {}}
    try:
        res = render_scenario(scenario, video, options, progress=progress)
        progress.flush()
        if runs_dir is not None:
            from ucat_twin.sim.runfolder import write_run

            write_run(res.run, Path(runs_dir) / scenario.name)
        out.update(metrics=res.run.metrics, frames=res.frames, render_seconds=res.render_seconds,
                   encode_seconds=res.encode_seconds, wall_seconds=res.wall_seconds, ok=res.ok)
        if not res.ok:
            out["error"] = f"simulation failed: {res.run.error}"
    except (UcatError, ValueError, OSError, RuntimeError) as err:
        out["error"] = f"{type(err).__name__}: {err}"
    except KeyboardInterrupt:  # Ctrl-C reaches the whole process group; the temporary MP4 is gone
        raise SystemExit(130) from None
    q.put(("done", index, out))


def render_many(scenarios: Sequence, targets: Sequence[str | os.PathLike], options: RenderOptions | None = None,
                *, runs_dir: str | os.PathLike | None = None, processes: int | None = None,
                progress: bool | None = None) -> list[dict]:
    """Render each scenario to its target MP4, one process per scenario ('spawn' context), at most
    ``processes`` at once (default ``os.cpu_count()``), with ONE tqdm progress bar over all the
    control ticks of the job. Each child also writes ``runs_dir/NAME/metrics.json`` and ``log.csv``
    (:func:`ucat_twin.app.cli.write_run`) when ``runs_dir`` is given.

    Returns one dict per scenario, in order: ``ok`` (bool), ``video`` (str), ``metrics`` (dict),
    ``error`` (str, when not ok), plus ``frames``, ``render_seconds``, ``encode_seconds``,
    ``wall_seconds`` when the child finished. A simulation failure (PhysicsError) gives ok False
    with the run's log and metrics (complete False) still written. Ctrl-C or SIGTERM stops every
    child (each deletes its temporary MP4) and re-raises KeyboardInterrupt.
    ``progress``: None = a bar when stderr is a terminal (tqdm's ``disable=None``), True/False forces.
    """
    from tqdm import tqdm

    scenarios = list(scenarios)
    targets = [Path(t) for t in targets]
    if len(targets) != len(scenarios):
        raise ConfigError(f"targets: got {len(targets)} paths for {len(scenarios)} scenarios; one per scenario")
    if not scenarios:
        return []
    opts = options or RenderOptions()
    resolved = [opts.resolve(sc) for sc in scenarios]  # bad options fail here, before any process
    if processes is None or processes == 0:
        processes = os.cpu_count() or 1
    if not isinstance(processes, int) or processes < 1:
        raise ConfigError(f"processes = {processes!r} is not allowed; it must be an integer >= 1")
    processes = min(processes, len(scenarios))
    runs = None if runs_dir is None else str(runs_dir)

    ctx = mp.get_context("spawn")
    q = ctx.Queue()
    results: list[dict | None] = [None] * len(scenarios)
    running: dict[int, Any] = {}
    pending = list(range(len(scenarios)))
    total = sum(int(sc.n_ticks) for sc in scenarios)
    disable = None if progress is None else (not progress)
    bar = tqdm(total=total, desc=f"render {len(scenarios)} scenario{'s' * (len(scenarios) > 1)}", unit="tick",
               file=sys.stderr, disable=disable, dynamic_ncols=True)

    def handle(msg) -> None:
        kind, i, payload = msg
        if kind == "tick":
            bar.update(payload)
        elif kind == "done":
            results[i] = payload

    def drain(timeout: float) -> None:
        try:
            handle(q.get(timeout=timeout))
            while True:
                handle(q.get_nowait())
        except queue_mod.Empty:
            pass

    import threading

    previous = None
    if threading.current_thread() is threading.main_thread():
        # SIGTERM to the parent stops the children too (as Ctrl-C does), never orphans them
        previous = signal.signal(signal.SIGTERM, _interrupt_on_sigterm)
    try:
        while pending or running:
            while pending and len(running) < processes:
                i = pending.pop(0)
                p = ctx.Process(target=_child, name=f"ucat-render-{scenarios[i].name}",
                                args=(i, scenarios[i], str(targets[i]), resolved[i], runs, q))
                p.start()
                running[i] = p
            drain(0.2)
            for i, p in list(running.items()):
                if results[i] is not None or not p.is_alive():
                    p.join(timeout=30 if results[i] is not None else 1)
                    if results[i] is None:
                        drain(0.5)
                    if results[i] is None:
                        results[i] = {"ok": False, "video": str(targets[i]), "metrics": {},
                                      "error": f"render process for {scenarios[i].name} exited with code {p.exitcode}"}
                    del running[i]
        drain(0.0)
    except BaseException:
        for p in running.values():
            if p.is_alive():
                p.terminate()  # SIGTERM: the child raises SystemExit and deletes its temporary MP4
        for p in running.values():
            p.join(timeout=15)
            if p.is_alive():
                p.kill()
                p.join(timeout=5)
        raise
    finally:
        if previous is not None:
            signal.signal(signal.SIGTERM, previous)
        bar.close()
        q.close()
    return [r if r is not None else {"ok": False, "video": str(t), "metrics": {}, "error": "not rendered"}
            for r, t in zip(results, targets)]
