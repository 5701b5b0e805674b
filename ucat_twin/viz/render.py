"""Offscreen MP4 renders of a running :class:`~ucat_twin.sim.loop.Simulation`:
:func:`render_still` (one frame to a PNG), and, from the modules below, :func:`render_scenario`
(one run to one MP4, :mod:`ucat_twin.viz.video`) and :func:`render_many` (many in parallel
processes, :mod:`ucat_twin.viz.pool`).

The parts live in modules named for what they hold: :mod:`~ucat_twin.viz.options` (what a render
is asked for), :mod:`~ucat_twin.viz.overlays` (what the renderer and the viewer draw over the
scene), :mod:`~ucat_twin.viz.text` (the caption's rasteriser), :mod:`~ucat_twin.viz.camera` (the
chase camera), :mod:`~ucat_twin.viz.frames` (the frame renderer), :mod:`~ucat_twin.viz.video`
(H.264 encoding), :mod:`~ucat_twin.viz.pool` (the process pool) and :mod:`~ucat_twin.viz.gl` (the
OpenGL backend, chosen at the entry point). This module re-exports their public names.

Timing: frame k (k = 0, 1, ..., N - 1, N = round(duration x fps)) shows the state at the first
control tick whose time is >= k / fps (frame 0 is the initial state); the video therefore lasts
N / fps = duration seconds (to one frame) and plays in real time.

Files: every MP4 is written under a temporary name beside the final one and renamed when the
encoder has finished (:func:`ucat_twin.core.io.atomic_path`); an interrupted render (Ctrl-C,
SIGTERM, SIGHUP, or its parent's death) kills its ffmpeg, waits for it and deletes the temporary
file, so the final name holds either a complete video or nothing new.

OpenGL: this module does not choose a backend (``MUJOCO_GL``); the program does, before MuJoCo is
imported (``ucat-twin render`` and ``bench``: EGL unless the user set one; see
:mod:`ucat_twin.viz.gl`). :func:`render_many`'s workers set the backend their parent chose.
"""

from __future__ import annotations

import math
import os
from pathlib import Path

from ucat_twin.core.constants import CAMERAS
from ucat_twin.core.errors import ConfigError
from ucat_twin.core.io import atomic_path
from ucat_twin.viz.camera import (
    CHASE_AZIMUTH_ALTERNATIVES_DEG,
    CHASE_AZIMUTH_OFFSET_DEG,
    CHASE_DISTANCE,
    CHASE_ELEVATION_DEG,
    CHASE_MAX_CAMERA_Z,
    CHASE_MIN_DISTANCE,
    CHASE_ROOM_FRACTION,
    CHASE_TAU_HEADING,
    CHASE_TAU_POSITION,
    CHASE_WALL_CLEARANCE,
    ChaseCamera,
    chase_distance,
)
from ucat_twin.viz.frames import FrameRenderer
from ucat_twin.viz.options import RenderOptions, frame_count
from ucat_twin.viz.overlays import (
    ELLIPSE_SEGMENTS,
    FAULT_RGBA,
    REFERENCE_RGBA,
    TRAIL_FADE_MIN,
    TRAIL_FADE_RGB,
    TRAIL_RGBA,
    TRAIL_SAMPLE_PERIOD,
    FaultClock,
    caption_lines,
    fin_geom_ids,
    reference_path_mj,
)
from ucat_twin.viz.pool import render_many
from ucat_twin.viz.text import TextPainter
from ucat_twin.viz.video import FFmpegWriter, RenderResult, VideoRecorder, open_writer, render_scenario

__all__ = [
    "CAMERAS",
    "RenderOptions",
    "FrameRenderer",
    "VideoRecorder",
    "FFmpegWriter",
    "RenderResult",
    "ChaseCamera",
    "TextPainter",
    "FaultClock",
    "frame_count",
    "open_writer",
    "render_scenario",
    "render_many",
    "render_still",
    "reference_path_mj",
    "chase_distance",
    "fin_geom_ids",
    "caption_lines",
    "CHASE_AZIMUTH_ALTERNATIVES_DEG",
    "CHASE_AZIMUTH_OFFSET_DEG",
    "CHASE_DISTANCE",
    "CHASE_ELEVATION_DEG",
    "CHASE_MAX_CAMERA_Z",
    "CHASE_MIN_DISTANCE",
    "CHASE_ROOM_FRACTION",
    "CHASE_TAU_HEADING",
    "CHASE_TAU_POSITION",
    "CHASE_WALL_CLEARANCE",
    "ELLIPSE_SEGMENTS",
    "FAULT_RGBA",
    "REFERENCE_RGBA",
    "TRAIL_FADE_MIN",
    "TRAIL_FADE_RGB",
    "TRAIL_RGBA",
    "TRAIL_SAMPLE_PERIOD",
]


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
