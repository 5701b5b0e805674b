"""What the renderer and the viewer draw over the scene, shared by both: the reference ellipse of
Eqs. 46-47 at the depth of Eq. 48, the filtered reference eta_d of Eq. 45, the robot's trail, the
faulty fins' colours, the fault onset clock and the caption's lines; plus the helpers that append
such decorations as user geoms to an ``mjvScene``.

Everything here reads a :class:`~ucat_twin.sim.loop.Simulation` and never writes it.
"""

from __future__ import annotations

import math
from typing import Sequence

import mujoco
import numpy as np

from ucat_twin.core.frames import vec_to_mj
from ucat_twin.core.faults import FAULT_RGBA as _FAULT_RGBA
from ucat_twin.core.params import FIN_NAMES, GuidanceParams

__all__ = [
    "REFERENCE_RGBA",
    "TRAIL_RGBA",
    "TRAIL_FADE_RGB",
    "TRAIL_FADE_MIN",
    "FAULT_RGBA",
    "ELLIPSE_SEGMENTS",
    "TRAIL_SAMPLE_PERIOD",
    "REFERENCE_MARKER_RADIUS",
    "reference_path_mj",
    "fin_geom_ids",
    "FaultClock",
    "caption_lines",
    "add_geom",
    "add_line",
    "add_sphere",
    "eta_d_of",
]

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
FAULT_RGBA = dict(_FAULT_RGBA)
"""colour of a faulty fin by fault kind (the fault table, ucat_twin.core.faults): failed fins red, a partial fin orange."""
ELLIPSE_SEGMENTS = 96
"""line segments of the drawn reference ellipse (one lap of Eqs. 46-47)."""
TRAIL_SAMPLE_PERIOD = 0.25
"""s, one trail point per this much simulated time (plus the robot's current position)."""
REFERENCE_MARKER_RADIUS = 0.025
"""m, radius of the sphere drawn at eta_d (Eq. 45)."""

_ZERO3 = np.zeros(3)
_EYE9 = np.eye(3).ravel()


def reference_path_mj(sim, n: int = ELLIPSE_SEGMENTS) -> np.ndarray:
    """(n + 1, 3) MuJoCo-world points of one lap of the reference ellipse, Eqs. 46-47 at depth z_p
    (Eq. 48), from the robot's initial position (x_i, y_i). Uses the plugin's own
    :class:`~ucat_twin.control.guidance.Guidance` (its ``setpoint_xy``, already reset to the initial pose),
    or a fresh one reset to the twin's current true pose when the plugin has none."""
    from ucat_twin.control.guidance import Guidance

    guidance = getattr(sim.controller, "guidance", None)
    if not isinstance(guidance, Guidance) or guidance.origin is None:
        guidance = Guidance(GuidanceParams(), dt=float(getattr(sim, "control_period", 0.01)))
        guidance.reset(sim.twin.true_state().eta)
    p = guidance.config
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
    used = tuple(getattr(sim.controller, "allocation_faulty", ()) or ())
    if used:
        lines.append((f"allocation: fault-tolerant without {', '.join(used)} (Table 2)", amber))
    else:
        lines.append(("allocation: nominal, four fins (Eq. 6)", white))
    return lines


def eta_d_of(sim) -> np.ndarray | None:
    """The controller's current filtered reference eta_d (Eq. 45), NED, or None when it has none."""
    info = getattr(sim.controller, "info", None)
    ref = getattr(info, "ref", None)
    eta_d = getattr(ref, "eta_d", None)
    if eta_d is None or not np.all(np.isfinite(eta_d)):
        return None
    return np.asarray(eta_d, dtype=float)


# ---------------------------------------------------------------------------- user geoms
def add_geom(scn: mujoco.MjvScene) -> mujoco.MjvGeom | None:
    """The next free geom of ``scn`` (its ``ngeom`` incremented), or None when the scene is full."""
    if scn.ngeom >= scn.maxgeom:
        return None
    g = scn.geoms[scn.ngeom]
    scn.ngeom += 1
    # a decoration, of no model object: mjv_initGeom leaves these three as the slot had them (a
    # geom of an earlier scene in that memory), which made a line pass for a fin geom at random
    g.objtype, g.objid, g.category = mujoco.mjtObj.mjOBJ_UNKNOWN, -1, mujoco.mjtCatBit.mjCAT_DECOR
    return g


def add_line(scn: mujoco.MjvScene, a, b, rgba, width: float) -> None:
    """A line segment from ``a`` to ``b`` (MuJoCo world, m), ``width`` px, colour ``rgba``."""
    g = add_geom(scn)
    if g is None:
        return
    mujoco.mjv_initGeom(g, mujoco.mjtGeom.mjGEOM_LINE, _ZERO3, _ZERO3, _EYE9, np.asarray(rgba, dtype=np.float32))
    mujoco.mjv_connector(g, mujoco.mjtGeom.mjGEOM_LINE, width, a, b)


def add_sphere(scn: mujoco.MjvScene, centre_mj, radius: float, rgba) -> None:
    """A sphere at ``centre_mj`` (MuJoCo world, m)."""
    g = add_geom(scn)
    if g is None:
        return
    mujoco.mjv_initGeom(g, mujoco.mjtGeom.mjGEOM_SPHERE, np.array([radius, 0.0, 0.0]),
                        np.asarray(centre_mj, dtype=float), np.eye(3).ravel(), np.asarray(rgba, dtype=np.float32))
