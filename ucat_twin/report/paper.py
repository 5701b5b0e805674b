"""The paper's ten runs (Sec. 4.1): five scenarios times two controllers, their names and labels.

A run folder whose ``scenario`` is ``<scenario>_<controller>`` (e.g. ``rl_pid``) is one of the
paper's ten and gets its slot in Figs. 6-11; every other run is drawn on its own."""

from __future__ import annotations

import math

from ucat_twin.core.params import GuidanceParams

SCENARIOS: tuple[str, ...] = ("nominal", "rr", "rl", "fl", "fr")
"""The paper's five scenarios (Sec. 4.1), in its order: Scenario 1 nominal, 2 RR, 3 RL, 4 FL, 5 FR."""
CONTROLLERS: tuple[str, ...] = ("pid", "smc")
SCENARIO_FAULTY_FIN: dict[str, str | None] = {"nominal": None, "rr": "RR", "rl": "RL", "fl": "FL", "fr": "FR"}
SCENARIO_LABELS: dict[str, str] = {
    "nominal": "Scenario 1: nominal",
    "rr": "Scenario 2: RR fin failed",
    "rl": "Scenario 3: RL fin failed",
    "fl": "Scenario 4: FL fin failed",
    "fr": "Scenario 5: FR fin failed",
}
SCENARIO_SHORT: dict[str, str] = {"nominal": "nominal", "rr": "RR", "rl": "RL", "fl": "FL", "fr": "FR"}
CONTROLLER_LABELS: dict[str, str] = {"pid": "PID", "smc": "SMC", "open_loop": "open loop"}
PAPER_RUNS: tuple[str, ...] = tuple(f"{s}_{c}" for s in SCENARIOS for c in CONTROLLERS)

LAP_DURATION_S: float = 2.0 * math.pi / GuidanceParams().omega_x
"""s, one lap of the Eq. 46-47 ellipse (2 pi / 0.06 = 104.72 s, Table 3)."""

__all__ = ["CONTROLLERS", "CONTROLLER_LABELS", "LAP_DURATION_S", "PAPER_RUNS", "SCENARIOS",
           "SCENARIO_FAULTY_FIN", "SCENARIO_LABELS", "SCENARIO_SHORT"]
