"""The interactive passive viewer: ``ucat-twin view SCENARIO``.

MuJoCo's passive viewer (:func:`mujoco.viewer.launch_passive`) shows the twin running in real time
under the controller plugin: this thread owns the loop, calls :meth:`Simulation.tick` once per
control period (paced to the wall clock) and :meth:`Handle.sync` to show the new state. Drawn in
the viewer's user scene: the reference ellipse of Eqs. 46-47 (at the depth of Eq. 48), the current
filtered reference eta_d (Eq. 45), the robot's trail and a red shell over each failed fin; a text
overlay gives the scenario, controller, time, fault state and allocation in use.

Keys (see :data:`KEY_HELP`): 1-4 fail FR, RR, RL, FL on the spot through :func:`apply_key` and
:meth:`Simulation.fail` (the same call the fault schedule makes: the controller is asked first and
may refuse, e.g. a third fin, and only then the twin's fin fails, so the two always agree), 0 heals
every fin (:meth:`Simulation.heal`), space pauses.
MuJoCo calls the key callback on the viewer's thread; the callback only queues the key, and the
loop thread applies it under ``viewer.lock()`` between two ticks.

The viewer needs a display (``DISPLAY``) and OpenGL through GLFW, the platform's default backend:
this module does not set ``MUJOCO_GL``; ``ucat-twin view`` leaves it as the user set it (see
:mod:`ucat_twin.viz.gl`). For a test or a headless check,
set ``UCAT_TWIN_VIEWER_STATE=FILE`` (or pass ``state_path``): on exit the viewer writes a small JSON
of its final state there (time, faults, allocation in use, the keys it applied).
"""

from __future__ import annotations

import collections
import math
import os
import queue
import sys
import time
from pathlib import Path

import numpy as np

from ucat_twin.core.errors import PhysicsError, UcatError
from ucat_twin.core.frames import vec_to_mj

__all__ = ["KEY_HELP", "KEY_ACTIONS", "STATE_ENV", "apply_key", "view", "ViewerLoop"]

KEY_ACTIONS: dict[str, tuple[str, str | None]] = {
    "1": ("fail", "FR"),
    "2": ("fail", "RR"),
    "3": ("fail", "RL"),
    "4": ("fail", "FL"),
    "0": ("heal", None),
    " ": ("pause", None),
}
"""Key -> (action, fin): what each key of the viewer does."""

KEY_HELP = """\
keys in the viewer window:
  1      fail the front-right fin (FR) now; the allocation switches to FR's fault-tolerant one
  2      fail the rear-right fin (RR) now
  3      fail the rear-left fin (RL) now
  4      fail the front-left fin (FL) now
  0      heal every fin; the allocation returns to the nominal four-fin one
  space  pause / resume the simulation
(MuJoCo's own viewer keys and mouse work as usual: drag to rotate, scroll to zoom, Esc frees the camera.)"""
"""The viewer's keys, for ``ucat-twin view --help`` and the README."""

STATE_ENV = "UCAT_TWIN_VIEWER_STATE"
"""Environment variable: a path where the viewer writes its final state as JSON on exit."""

FAULT_SHELL_RGBA = (1.0, 0.05, 0.05, 0.55)
"""colour of the shell drawn over a failed fin in the viewer (translucent red)."""
FAULT_SHELL_SCALE = 1.15
"""the shell is the fin geom's bounding box scaled by this factor."""
SYNC_PERIOD = 1.0 / 60.0
"""s of wall time between two viewer.sync() calls at most (the window shows up to 60 Hz)."""
MAX_LAG = 0.25
"""s: when the twin falls further behind the wall clock than this, the clock is reset (the run
goes slower than real time rather than try to catch up in a burst)."""


def apply_key(sim, key: str) -> tuple[str | None, str | None, str]:
    """Apply one viewer key to the Simulation ``sim``: (action, fin, message); action None for a
    key without one. A fail key builds one FaultSpec and hands it to :meth:`Simulation.fail`,
    which asks the controller before it changes the twin; "pause" is left to the caller."""
    from ucat_twin.control.controller import FaultRefused
    from ucat_twin.core.types import FaultSpec

    action = KEY_ACTIONS.get(key)
    if action is None:
        return None, None, ""
    kind, fin = action
    if kind == "fail":
        if fin in sim.twin.faults:
            return kind, fin, f"{fin} is already failed"
        try:
            sim.fail(FaultSpec(fin, "dead"))
        except FaultRefused as err:  # e.g. a third fin: neither the controller nor the twin changed
            return kind, fin, f"{fin} not failed: {err}"
        return kind, fin, f"{fin} dead"
    if kind == "heal":
        sim.heal()
        return kind, fin, "all fins healed"
    return kind, fin, ""


class ViewerLoop:
    """The loop of :func:`view`, separated from the window for clarity: keys, pacing, drawing."""

    def __init__(self, sim, handle, *, max_time: float | None = None, realtime: float = 1.0, out=sys.stdout):
        from ucat_twin.viz import overlays

        self.sim = sim
        self.handle = handle
        self.max_time = max_time
        self.realtime = float(realtime)
        self.out = out
        self.keys: queue.SimpleQueue[int] = queue.SimpleQueue()
        self.events: list[dict] = []
        self.paused = False
        self.error: PhysicsError | None = None
        model = sim.twin.model
        self._hull = int(sim.twin.hull_body_id)
        self._fin_geoms = overlays.fin_geom_ids(model, tuple(sim.twin.fin_body_ids))
        self._ellipse = overlays.reference_path_mj(sim)
        self.clock = overlays.FaultClock(sim.t)
        self._trail: collections.deque[np.ndarray] = collections.deque(maxlen=301)
        self._next_trail = -math.inf
        self._overlays = overlays
        self.lag_resets = 0

    # -- keys (viewer thread) ------------------------------------------------------------------
    def key_callback(self, keycode: int) -> None:
        """Called by MuJoCo on the viewer's thread: only queue the key."""
        self.keys.put(int(keycode))

    # -- keys (loop thread) ------------------------------------------------------------------
    def _apply_keys(self) -> bool:
        applied = False
        while True:
            try:
                code = self.keys.get_nowait()
            except queue.Empty:
                return applied
            key = chr(code) if 0 <= code < 0x110000 else ""
            if key not in KEY_ACTIONS:
                continue
            t = float(self.sim.t)
            with self.handle.lock():
                kind, fin, msg = apply_key(self.sim, key)
                if kind == "pause":
                    self.paused = not self.paused
                    msg = "paused" if self.paused else "resumed"
            self.events.append({"key": key, "t": t, "action": kind, "fin": fin, "result": msg,
                                "allocation_faulty": list(self.sim.controller.allocation_faulty)})
            print(f"viewer: key {key!r} at t = {t:.2f} s: {msg}", file=self.out, flush=True)
            applied = True

    # -- drawing -------------------------------------------------------------------------------
    def _observe(self) -> None:
        t = float(self.sim.t)
        self.clock.observe(t, dict(self.sim.twin.faults))
        if t + 1e-9 >= self._next_trail:
            self._trail.append(np.array(self.sim.twin.data.xpos[self._hull], dtype=float))
            self._next_trail = t + 0.2

    def _draw(self) -> None:
        import mujoco

        ov = self._overlays
        scn = self.handle.user_scn
        if scn is None:
            return
        scn.ngeom = 0
        pts = self._ellipse
        for i in range(len(pts) - 1):
            ov.add_line(scn, pts[i], pts[i + 1], ov.REFERENCE_RGBA, 2.0)
        trail = list(self._trail) + [np.array(self.sim.twin.data.xpos[self._hull], dtype=float)]
        for i in range(len(trail) - 1):
            ov.add_line(scn, trail[i], trail[i + 1], ov.TRAIL_RGBA, 3.0)
        eta_d = ov.eta_d_of(self.sim)
        if eta_d is not None:
            ov.add_sphere(scn, vec_to_mj(eta_d[:3]), ov.REFERENCE_MARKER_RADIUS, ov.REFERENCE_RGBA)
        model, data = self.sim.twin.model, self.sim.twin.data
        for fin, kind in self.sim.twin.faults.items():
            rgba = np.asarray(ov.FAULT_RGBA.get(kind, ov.FAULT_RGBA["dead"])[:3] + (FAULT_SHELL_RGBA[3],),
                              dtype=np.float32)
            for gid in self._fin_geoms.get(fin, ()):
                aabb = np.asarray(model.geom_aabb[gid], dtype=float)  # centre (3), half sizes (3), geom frame
                xmat = np.asarray(data.geom_xmat[gid], dtype=float).reshape(3, 3)
                pos = np.asarray(data.geom_xpos[gid], dtype=float) + xmat @ aabb[:3]
                g = ov.add_geom(scn)
                if g is not None:
                    mujoco.mjv_initGeom(g, mujoco.mjtGeom.mjGEOM_BOX, aabb[3:] * FAULT_SHELL_SCALE + 0.002,
                                        pos, xmat.ravel(), rgba)

    def _texts(self) -> None:
        import mujoco

        lines = self._overlays.caption_lines(self.sim, self.clock)
        left = "\n".join(text for text, _ in lines)
        state = "PAUSED" if self.paused else ("finished" if self.sim.done else "running")
        if self.error is not None:
            state = "STOPPED: simulation failed"
        keys = "1-4 fail FR RR RL FL   0 heal all   space pause"
        try:
            self.handle.set_texts([
                (mujoco.mjtFontScale.mjFONTSCALE_150, mujoco.mjtGridPos.mjGRID_TOPLEFT, left, state),
                (mujoco.mjtFontScale.mjFONTSCALE_100, mujoco.mjtGridPos.mjGRID_BOTTOMLEFT, keys, ""),
            ])
        except (AttributeError, TypeError):  # pragma: no cover - older viewers without text overlays
            pass

    # -- the loop ------------------------------------------------------------------------------
    def _finished(self) -> bool:
        if self.error is not None:
            return False
        if self.max_time is not None and (self.sim.t + 1e-9 >= self.max_time or self.sim.done):
            return True
        return False

    def run(self) -> int:
        """Run until the window closes (or max_time of simulated time). Returns 0, or 1 after a
        PhysicsError (the window then stays open on the last state until closed or max_time)."""
        h = self.handle
        period = float(self.sim.control_period)
        wall0, sim0 = time.perf_counter(), float(self.sim.t)
        last_sync = -math.inf
        self._observe()
        while h.is_running():
            was_paused = self.paused
            if self._apply_keys() and was_paused and not self.paused:
                wall0, sim0 = time.perf_counter(), float(self.sim.t)  # resume: restart the clock
            if self._finished():
                break
            stepping = not self.paused and not self.sim.done and self.error is None
            if stepping:
                now = time.perf_counter()
                target = sim0 + (now - wall0) * self.realtime
                if self.max_time is not None:
                    target = min(target, self.max_time)
                if target - self.sim.t > MAX_LAG:
                    wall0, sim0 = now, float(self.sim.t)
                    target = sim0 + period
                    self.lag_resets += 1
                n = 0
                while self.sim.t + 1e-9 < target and not self.sim.done and n < 50:
                    try:
                        with h.lock():
                            self.sim.tick()
                    except PhysicsError as err:
                        self.error = err
                        print(f"viewer: simulation failed: {err}", file=self.out, flush=True)
                        break
                    self._observe()
                    n += 1
                    if self.keys.qsize():
                        break  # apply a key press at the next tick boundary
            else:
                wall0, sim0 = time.perf_counter(), float(self.sim.t)
            now = time.perf_counter()
            if now - last_sync >= SYNC_PERIOD or not stepping:
                with h.lock():
                    self._draw()
                self._texts()
                h.sync()
                last_sync = now
            # sleep until the next tick is due (or a short idle wait)
            if stepping:
                due = wall0 + (self.sim.t + period - sim0) / self.realtime
                delay = min(max(due - time.perf_counter(), 0.0), SYNC_PERIOD)
            else:
                delay = SYNC_PERIOD
            if delay > 0:
                time.sleep(delay)
        return 1 if self.error is not None else 0

    def state(self) -> dict:
        """The final state written by :func:`view` to ``state_path``: time, faults, the allocation
        in use (the fins it treats as failed, its method, its per-fin forces) and the keys applied."""
        alloc = getattr(getattr(self.sim.controller, "info", None), "allocation", None)
        allocation = None
        if alloc is not None:
            allocation = {"method": str(alloc.method), "faulty": list(alloc.faulty),
                          "force": [float(f) for f in np.asarray(alloc.force, dtype=float).reshape(-1)]}
        return {
            "allocation": allocation,
            "scenario": self.sim.scenario.name,
            "t": float(self.sim.t),
            "ticks": int(self.sim.tick_count),
            "faults": dict(self.sim.twin.faults),
            "allocation_faulty": list(self.sim.controller.allocation_faulty),
            "paused": self.paused,
            "events": self.events,
            "lag_resets": self.lag_resets,
            "error": None if self.error is None else str(self.error),
        }


def _interrupt(signum, frame):
    raise KeyboardInterrupt(f"signal {signum}")


def _check_display() -> None:
    if sys.platform.startswith("linux") and not (os.environ.get("DISPLAY") or os.environ.get("WAYLAND_DISPLAY")):
        raise UcatError(
            "view: no display (DISPLAY is not set); the viewer needs a window. On a headless machine "
            "run it under a virtual display (xvfb-run -a ucat-twin view ...) or render a video with "
            "'ucat-twin render'"
        )
    try:
        import glfw
    except ImportError as err:  # pragma: no cover - glfw comes with mujoco
        raise UcatError(f"view: the viewer needs the glfw package ({err})") from err
    if not glfw.init():
        raise UcatError(f"view: GLFW could not open the display {os.environ.get('DISPLAY', '')!r}")


def view(scenario, max_time: float | None = None, *, state_path: str | os.PathLike | None = None,
         realtime: float = 1.0, show_ui: bool = False, out=sys.stdout) -> int:
    """Run ``scenario`` in MuJoCo's passive viewer in real time (``realtime`` x wall clock).

    max_time: s of simulated time after which the viewer closes by itself (None: when the window
    is closed; the simulation stops at the scenario's duration and the window stays open).
    state_path: where to write the final state as JSON on exit (default: $UCAT_TWIN_VIEWER_STATE).
    Returns the exit code: 0, or 1 when the simulation failed. No display: UcatError.
    """
    from ucat_twin.core.errors import ConfigError
    from ucat_twin.sim.loop import Simulation

    if max_time is not None and not (isinstance(max_time, (int, float)) and math.isfinite(max_time) and max_time > 0):
        raise ConfigError(f"max_time = {max_time!r} is not allowed; it must be a finite number > 0 (s) or None")
    if not (isinstance(realtime, (int, float)) and math.isfinite(realtime) and realtime > 0):
        raise ConfigError(f"realtime = {realtime!r} is not allowed; it must be a finite number > 0")
    if state_path is None and os.environ.get(STATE_ENV):
        state_path = os.environ[STATE_ENV]
    _check_display()

    import mujoco
    import mujoco.viewer

    sim = Simulation(scenario)
    model, data = sim.twin.model, sim.twin.data
    holder: dict = {}

    def key_callback(keycode: int) -> None:
        loop = holder.get("loop")
        if loop is not None:
            loop.key_callback(keycode)
        else:
            holder.setdefault("early", []).append(int(keycode))

    import signal
    import threading

    from ucat_twin.core import signals

    previous = signals.install({signal.SIGTERM: _interrupt}, keep_ignored=False)  # SIGTERM closes the window
    before = set(threading.enumerate())
    handle = mujoco.viewer.launch_passive(model, data, key_callback=key_callback,
                                          show_left_ui=show_ui, show_right_ui=show_ui)
    viewer_threads = [t for t in threading.enumerate() if t not in before]
    loop = ViewerLoop(sim, handle, max_time=max_time, realtime=realtime, out=out)
    for code in holder.pop("early", []):
        loop.key_callback(code)
    holder["loop"] = loop
    try:
        with handle.lock():
            from ucat_twin.plant.scene import configure_scene

            if handle.user_scn is not None:
                configure_scene(handle.user_scn)
            cam = handle.cam
            cam.type = mujoco.mjtCamera.mjCAMERA_TRACKING
            cam.trackbodyid = int(sim.twin.hull_body_id)
            cam.distance = 1.6
            cam.elevation = -15.0
            cam.azimuth = math.degrees(math.atan2(*np.asarray(data.xmat[sim.twin.hull_body_id])[[3, 0]])) + 40.0
        print(f"viewer: {scenario.name}, {sim.n_ticks * sim.control_period:.1f} s at 1x real time; "
              "1-4 fail FR RR RL FL, 0 heal, space pause", file=out, flush=True)
        rc = loop.run()
    finally:
        handle.close()
        # Wait for the viewer's render loop to end: if this thread returned (and the interpreter
        # ran glfw.terminate at exit) while it still renders, the two deadlock.
        for t in viewer_threads:
            t.join(timeout=10.0)
        signals.restore(previous)
        if state_path is not None:
            from ucat_twin.core.io import write_json

            write_json(Path(state_path), loop.state())
    return rc
