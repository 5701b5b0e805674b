"""Names and limits that several layers share, each defined once here.

Physical parameters live in :mod:`ucat_twin.core.params`; this module holds the vocabulary
(fault kinds, cameras) and the documented ranges that both validation and the code that uses
a value enforce, so that what the docs allow and what runs can never differ.
"""
from __future__ import annotations

#: Fault kinds and the kinds after which the controller switches to the column-elimination
#: allocation (Eqs. 35-39, Table 2): read from the fault table, ucat_twin.core.faults.
from ucat_twin.core.faults import FAULT_KINDS, SWITCHING_KINDS  # noqa: E402

#: Cameras of the scene (plant/scene.py defines them in MJCF), used by render and viewer.
CHASE_CAMERA = "chase"
TOP_CAMERA = "top"
CAMERAS: tuple[str, ...] = (CHASE_CAMERA, TOP_CAMERA)

#: px, the rendered frame's width and height: even integers (H.264 with yuv420p) in this range.
RENDER_SIZE_MIN = 16
RENDER_SIZE_MAX = 3840
#: frames per second of a render: integers in this range.
RENDER_FPS_MIN = 1
RENDER_FPS_MAX = 120

__all__ = ["CAMERAS", "CHASE_CAMERA", "FAULT_KINDS", "RENDER_SIZE_MAX", "RENDER_SIZE_MIN",
           "SWITCHING_KINDS", "TOP_CAMERA"]

#: Scenes around the robot (scenario ``[scene] kind``; plant/scene.py builds them): "pool", the
#: paper's pool with walls and a marker floor; "open_water", no wall or floor within reach.
SCENE_KINDS: tuple[str, ...] = ("pool", "open_water")
__all__ += ["SCENE_KINDS"]
__all__ += ["RENDER_FPS_MAX", "RENDER_FPS_MIN"]


LOG_MODES: tuple[str, ...] = ("full", "decimated", "none")
"""What a run keeps of its control-rate log (ucat_twin.sim.engine): every tick's row, every
DEFAULT_DECIMATE-th row, or none (the running metrics only, as campaigns do)."""
DEFAULT_DECIMATE = 10
"""Rows kept by the "decimated" log: one every 10 ticks (0.1 s at the default 10 ms period)."""

__all__ += ["LOG_MODES", "DEFAULT_DECIMATE"]

CAMPAIGN_MAX_SAMPLES = 100_000
"""Most samples (design points x base scenarios) of one campaign, and the largest ``--samples``:
a campaign's size is computed from its axes and refused above this before anything is expanded
(a sample scenario holds about 16 KB while its campaign runs: 1.6 GB at this bound)."""
WORKERS_PER_CORE = 2
"""Most local campaign worker processes per usable core (``--workers`` is at most this many times
the cores this process may run on): more only share the cores and multiply the memory."""
CONNECT_TIMEOUT_S = 5.0
"""Default seconds a campaign waits to connect to a ``--scheduler`` (``--connect-timeout``)."""

__all__ += ["CAMPAIGN_MAX_SAMPLES", "CONNECT_TIMEOUT_S", "WORKERS_PER_CORE"]
