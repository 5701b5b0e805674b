"""Which OpenGL backend MuJoCo uses, chosen once at a program's entry point.

MuJoCo reads ``MUJOCO_GL`` when it is first imported and keeps that backend for the process, so
the choice must be made before anything imports MuJoCo, and by the program, not by whichever
module happens to be imported first. This module imports nothing but the standard library.

* Offscreen work (``ucat-twin render``, ``bench``, ``camera-survey``, the render pool's workers): EGL unless the user
  set ``MUJOCO_GL`` (``egl``, ``osmesa``, ``glfw``): :func:`use_offscreen`.
* The interactive viewer (``ucat-twin view``): the platform's default (GLFW windows), i.e.
  ``MUJOCO_GL`` left as the user set it or unset: :func:`use_window`.
"""

from __future__ import annotations

import os
import sys

__all__ = ["OFFSCREEN_BACKEND", "use_offscreen", "use_window", "mujoco_imported", "backend_for_command",
           "HEADLESS_COMMANDS", "use_headless", "use_offscreen_after_all"]

OFFSCREEN_BACKEND = "egl"
"""the backend for offscreen rendering when the user chose none (headless, GPU or Mesa)."""

OFFSCREEN_COMMANDS = ("render", "bench", "camera-survey")
WINDOW_COMMANDS = ("view",)


def mujoco_imported() -> bool:
    """Whether MuJoCo is already imported in this process (then its backend is fixed)."""
    return "mujoco" in sys.modules


def use_offscreen() -> str:
    """Set ``MUJOCO_GL`` to egl unless the user set it; returns the backend in force."""
    if not os.environ.get("MUJOCO_GL"):
        os.environ["MUJOCO_GL"] = OFFSCREEN_BACKEND
    return os.environ["MUJOCO_GL"]


def use_window() -> str | None:
    """Leave ``MUJOCO_GL`` as the user set it (unset: MuJoCo's platform default, GLFW)."""
    return os.environ.get("MUJOCO_GL") or None


HEADLESS_COMMANDS = ("run", "warm")
"""Commands that draw nothing: the program (:func:`ucat_twin.app.cli.entry`) turns MuJoCo's GL
off for them (:func:`use_headless`)."""
HEADLESS_BACKEND = "disable"
"""``MUJOCO_GL`` for a process that draws nothing: MuJoCo then loads no OpenGL backend (its GLFW
backend looks for the GLFW library by starting a Python process to ask each candidate's version)."""


def use_headless(command: str | None) -> str | None:
    """For a command of :data:`HEADLESS_COMMANDS`, set ``MUJOCO_GL`` to "disable" unless the user
    set it (before MuJoCo is imported); returns the backend in force. Only the program calls
    this, for its one command: ``main()`` called in a process that may render later (a test) must
    not turn rendering off for it."""
    global _HEADLESS_BY_US
    if command in HEADLESS_COMMANDS and not os.environ.get("MUJOCO_GL") and not mujoco_imported():
        os.environ["MUJOCO_GL"] = HEADLESS_BACKEND
        _HEADLESS_BY_US = True
    return os.environ.get("MUJOCO_GL") or None


_HEADLESS_BY_US = False
"""Whether :func:`use_headless` (not the user) turned GL off in this process."""


def use_offscreen_after_all() -> str | None:
    """A headless command that turns out to draw (``run`` of a scenario whose onboard camera is in
    the loop, ``[sensors] position_source = "camera"``): the offscreen backend instead of the GL
    that :func:`use_headless` turned off, while MuJoCo is not imported yet; a backend the user set
    is kept. Returns the backend in force."""
    global _HEADLESS_BY_US
    if _HEADLESS_BY_US and not mujoco_imported():
        os.environ["MUJOCO_GL"] = OFFSCREEN_BACKEND
        _HEADLESS_BY_US = False
    return os.environ.get("MUJOCO_GL") or None


def backend_for_command(command: str | None) -> str | None:
    """Choose the backend for a CLI command (before MuJoCo is imported); returns it (None: the
    platform's default). Commands that render nothing leave the environment alone."""
    if command in OFFSCREEN_COMMANDS:
        return use_offscreen()
    if command in WINDOW_COMMANDS:
        return use_window()
    return os.environ.get("MUJOCO_GL") or None
