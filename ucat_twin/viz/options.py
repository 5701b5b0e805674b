"""What a render is asked for: :class:`RenderOptions` (size, rate, camera, encoder, look) and the
frame timing :func:`frame_count`. No OpenGL, no MuJoCo: importing this module never picks a GL
backend, so the render pool can send options to a child before the child chooses one.

The ranges are those of :mod:`ucat_twin.core.constants` (``RENDER_SIZE_MIN/MAX``,
``RENDER_FPS_MIN/MAX``, ``CAMERAS``), the same definition the scenario loader and the CLI use, so
what a scenario file may say and what the renderer accepts never differ.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, replace
from typing import Any

import numpy as np

from ucat_twin.core.constants import (
    CAMERAS,
    CHASE_CAMERA,
    RENDER_FPS_MAX,
    RENDER_FPS_MIN,
    RENDER_SIZE_MAX,
    RENDER_SIZE_MIN,
)
from ucat_twin.core.errors import ConfigError

__all__ = ["RenderOptions", "frame_count", "PRESETS", "OFFSCREEN_CHOICES"]

PRESETS = ("ultrafast", "superfast", "veryfast", "faster", "fast", "medium", "slow", "slower", "veryslow")
"""x264 presets, fastest first."""

OFFSCREEN_CHOICES = ("frame", "model")
"""Offscreen framebuffer size: "frame" = exactly the frame's size (the default: nothing larger is
cleared per frame); "model" = the model's ``<visual><global offwidth offheight>`` (1920 x 1080 for
the pool scene, the earlier renderer's look; kept for the benchmark's comparison)."""

DEFAULT_WIDTH, DEFAULT_HEIGHT, DEFAULT_FPS = 960, 540, 30


def _check_int(name: str, value: Any, lo: int, hi: int, *, even: bool = False, where: str = "") -> int:
    ok = isinstance(value, (int, np.integer)) and not isinstance(value, bool) and lo <= value <= hi
    if ok and even and value % 2:
        ok = False
    if not ok:
        what = f"an even integer in [{lo}, {hi}]" if even else f"an integer in [{lo}, {hi}]"
        raise ConfigError(f"{where}{name} = {value!r} is not allowed; it must be {what}")
    return int(value)


def _check_bool_or_none(name: str, value: Any) -> None:
    if value is not None and not isinstance(value, bool):
        raise ConfigError(f"{name} = {value!r} is not allowed; it must be true, false or None (automatic)")


@dataclass(frozen=True)
class RenderOptions:
    """Video settings. ``width``, ``height``, ``fps``, ``camera`` left at None take the scenario's
    ``[render]`` values (defaults 960 x 540, 30 fps, chase); :meth:`resolve` fills them in.

    width, height: px, even (H.264 with yuv420p needs even sizes), in [RENDER_SIZE_MIN, RENDER_SIZE_MAX]
                   = [16, 3840] (core.constants).
    fps:           frames per second, in [RENDER_FPS_MIN, RENDER_FPS_MAX] = [1, 120].
    camera:        "chase" | "top".
    trail_seconds: s, how much of the robot's past path the trail shows (> 0).
    crf:           H.264 constant rate factor, 0 (lossless) .. 51 (worst); 23 is x264's default.
    preset:        x264 preset (speed against file size at the same crf): "superfast" by default
                   (measured on 300 chase frames at 960 x 540: 6.2 ms of encoder CPU per frame
                   against 8.8 for "veryfast", the file 1.9x larger at the same crf 23); one of PRESETS.
    caption:       draw the caption (scenario, controller, time, faults, allocation).
    antialias:     multisamples per pixel; None = auto: the model's (4) on a GPU, 0 on a software
                   renderer (Mesa llvmpipe), where multisampling costs 3-4x the frame time.
    skybox:        draw the model's skybox; None = auto: only where it can be seen (not inside the
                   pool, whose walls and opaque water surface hide it: a full-screen pass saved).
    water_slab:    draw the translucent water-surface slab; None = auto: in the top view only (seen
                   through from above it tints the pool); the chase camera, under water, sees the
                   scene's opaque underside of the surface instead, without a sorted blending pass.
    offscreen:     "frame" (an offscreen buffer of the frame's size) | "model" (the model's size);
                   see OFFSCREEN_CHOICES.
    """

    width: int | None = None
    height: int | None = None
    fps: int | None = None
    camera: str | None = None
    trail_seconds: float = 30.0
    crf: int = 23
    preset: str = "superfast"
    caption: bool = True
    antialias: int | None = None
    skybox: bool | None = None
    water_slab: bool | None = None
    offscreen: str = "frame"
    onboard: bool = False
    """draw the onboard camera's view with its detected markers as a picture-in-picture
    (:mod:`ucat_twin.viz.onboard`; needs OpenCV); off by default."""

    _PRESETS = PRESETS

    @classmethod
    def from_args(cls, args) -> "RenderOptions":
        """From the CLI's parsed arguments (``width``, ``height``, ``fps``, ``camera``; None = the
        scenario's value)."""
        return cls(
            width=getattr(args, "width", None),
            height=getattr(args, "height", None),
            fps=getattr(args, "fps", None),
            camera=getattr(args, "camera", None),
            onboard=bool(getattr(args, "onboard", False)),
        )

    def resolve(self, scenario=None) -> "RenderOptions":
        """These options with every None replaced by the scenario's ``[render]`` value (or the
        defaults 960, 540, 30, chase without a scenario), checked: ConfigError naming the option,
        the value and what is allowed (and the scenario file, ``render.NAME``, when the value came
        from it)."""
        sr = getattr(scenario, "render", None)
        origin: dict[str, str] = {}

        def pick(name, default):
            v = getattr(self, name)
            if v is None and sr is not None:
                v = getattr(sr, name, None)
                if v is not None:
                    src = getattr(scenario, "source", None) or getattr(scenario, "name", "scenario")
                    origin[name] = f"{src}: render."
            return default if v is None else v

        out = replace(
            self,
            width=pick("width", DEFAULT_WIDTH),
            height=pick("height", DEFAULT_HEIGHT),
            fps=pick("fps", DEFAULT_FPS),
            camera=pick("camera", CHASE_CAMERA),
        )
        _check_int("width", out.width, RENDER_SIZE_MIN, RENDER_SIZE_MAX, even=True, where=origin.get("width", ""))
        _check_int("height", out.height, RENDER_SIZE_MIN, RENDER_SIZE_MAX, even=True, where=origin.get("height", ""))
        _check_int("fps", out.fps, RENDER_FPS_MIN, RENDER_FPS_MAX, where=origin.get("fps", ""))
        if out.camera not in CAMERAS:
            raise ConfigError(f"{origin.get('camera', '')}camera = {out.camera!r} is not allowed; "
                              f"it must be one of {', '.join(CAMERAS)}")
        ts = out.trail_seconds
        if not (isinstance(ts, (int, float)) and math.isfinite(ts) and ts > 0):
            raise ConfigError(f"trail_seconds = {ts!r} is not allowed; it must be a finite number > 0 (s)")
        _check_int("crf", out.crf, 0, 51)
        if out.antialias is not None:
            _check_int("antialias", out.antialias, 0, 16)
        if out.preset not in PRESETS:
            raise ConfigError(f"preset = {out.preset!r} is not allowed; it must be one of {', '.join(PRESETS)}")
        _check_bool_or_none("skybox", out.skybox)
        _check_bool_or_none("water_slab", out.water_slab)
        if not isinstance(out.onboard, bool):
            raise ConfigError(f"onboard = {out.onboard!r} is not allowed; it must be true or false")
        if out.offscreen not in OFFSCREEN_CHOICES:
            raise ConfigError(f"offscreen = {out.offscreen!r} is not allowed; it must be one of "
                              f"{', '.join(OFFSCREEN_CHOICES)}")
        return out


def frame_count(duration: float, fps: int) -> int:
    """Frames of a render of ``duration`` s at ``fps``: round(duration x fps), at least 1; frame k
    is taken at simulated time k / fps, so the video lasts duration seconds (to one frame)."""
    return max(1, int(round(float(duration) * int(fps))))
