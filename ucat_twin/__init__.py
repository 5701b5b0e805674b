"""ucat-twin: a MuJoCo digital twin of the U-CAT four-fin underwater robot.

Fault-tolerant control allocation after Remmas, Chemori, Kruusmaa (Ocean Engineering 285, 2023).

The public Python API is the names of ``__all__``, imported when first used (PEP 562), so that
``import ucat_twin`` stays cheap: it imports neither MuJoCo nor numba until a name is used.

>>> import ucat_twin
>>> result = ucat_twin.run("nominal_smc", duration=2.0, scene=False)
>>> result.complete
True

A name that moves keeps working from its old place for a while: ``_MOVED`` maps an old name to
its new one and a use warns with a DeprecationWarning.
"""

from __future__ import annotations

import importlib
import warnings

__version__ = "0.1.0"

_PUBLIC: dict[str, str] = {
    # scenarios
    "Scenario": "ucat_twin.sim.scenario",
    "load_scenario": "ucat_twin.app.api",
    "scenario_from_dict": "ucat_twin.app.api",
    # running
    "Simulation": "ucat_twin.sim.loop",
    "RunResult": "ucat_twin.sim.loop",
    "run": "ucat_twin.app.api",
    "write_run": "ucat_twin.app.api",
    "render_frame": "ucat_twin.app.api",
    "run_campaign": "ucat_twin.app.api",
    # faults and fins
    "FaultSpec": "ucat_twin.core.types",
    "FIN_NAMES": "ucat_twin.core.robot",
    "FAULT_KINDS": "ucat_twin.core.constants",
    # your own controller
    "register_controller": "ucat_twin.control.laws.user",
    "unregister_controller": "ucat_twin.control.laws.user",
    "controllers": "ucat_twin.control.laws.user",
    "ControlLaw": "ucat_twin.control.laws.base",
    "Measurement": "ucat_twin.core.types",
    "Reference": "ucat_twin.control.guidance",
    "FinCommand": "ucat_twin.core.types",
    "pose_error": "ucat_twin.control.laws.base",
    # errors
    "UcatError": "ucat_twin.core.errors",
    "ConfigError": "ucat_twin.core.errors",
    "PhysicsError": "ucat_twin.core.errors",
    "LawOutputError": "ucat_twin.control.laws.base",
}
"""Public name -> the module that defines it."""

_MOVED: dict[str, tuple[str, str]] = {
    "run_scenario": ("run", "0.1.0"),
}
"""Old name -> (its new public name, the version that moved it): a deprecation shim."""

__all__ = ["__version__", *_PUBLIC]


def __getattr__(name: str):
    if name in _PUBLIC:
        value = getattr(importlib.import_module(_PUBLIC[name]), name)
        globals()[name] = value  # looked up once
        return value
    if name in _MOVED:
        new, since = _MOVED[name]
        warnings.warn(f"ucat_twin.{name} is deprecated since {since}; use ucat_twin.{new}", DeprecationWarning,
                      stacklevel=2)
        return __getattr__(new)
    raise AttributeError(f"module 'ucat_twin' has no attribute {name!r}")


def __dir__() -> list[str]:
    return sorted(set(globals()) | set(_PUBLIC))
