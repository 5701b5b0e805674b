"""A scenario's ``[model] path``: an alternative MJCF file of the robot, checked before anything
of a command runs or is written.

Two stages, both before the first output of a command:

1. :func:`check_model_file` reads the file as XML (no MuJoCo) and refuses what a robot model
   must not do: be larger than :data:`MAX_MODEL_BYTES`, not parse, not be a ``<mujoco>``
   document, include another file (``<include>``: a scenario names every file it makes the
   program read), declare a MuJoCo engine plugin (``<extension>``, ``<plugin>``, ``<instance>``
   or a ``plugin`` attribute: native code, and physics the twin does not compute), or ask for
   more memory than :data:`MAX_MODEL_MEMORY` or grids and counts beyond the limits below
   (MuJoCo would try to allocate them, and a 200 000 x 200 000 heightfield does not fail, it
   swaps the machine to a halt).
2. :func:`prepare` builds the Simulation (robot, pool scene, controller), exactly what the run
   will use; every error of a custom model becomes one line,
   ``<scenario file>: model.path: <cause> (got <path>)``, a ScenarioError (exit 2).
"""
from __future__ import annotations

import re
from pathlib import Path

from ucat_twin.core.errors import ConfigError, ScenarioError

MAX_MODEL_BYTES = 4 << 20
"""bytes, the largest model file read (the package's model is 9 kB)."""
MAX_MODEL_MEMORY = 1 << 30
"""bytes, the largest ``<size memory>`` a model may ask for (the package's model: 14 MB)."""
MAX_SIZE_COUNT = 1_000_000
"""largest integer of any other ``<size>`` attribute (nuserdata, nkey, nuser_*)."""
MAX_GRID_CELLS = 4096 * 4096
"""largest heightfield (nrow x ncol) or texture (width x height)."""
MAX_REPLICAS = 10_000
"""largest element count of a ``<replicate>``, ``<composite>`` or ``<flexcomp>`` (product of
its ``count``)."""

_PLUGIN_TAGS = ("extension", "plugin", "instance")
_SUFFIX = {"": 1, "k": 1 << 10, "m": 1 << 20, "g": 1 << 30, "t": 1 << 40, "p": 1 << 50, "e": 1 << 60}


def _int(text: str | None) -> int | None:
    try:
        return int(str(text).strip())
    except (TypeError, ValueError):
        return None  # not an integer: MuJoCo's own parser reports it


def _ints(text: str | None) -> list[int]:
    vals = [_int(t) for t in str(text or "").split()]
    return [v for v in vals if v is not None]


def _memory_bytes(text: str) -> int | None:
    m = re.fullmatch(r"\s*(\d+)\s*([kmgtpe]?)\s*", text, flags=re.IGNORECASE)
    return int(m.group(1)) * _SUFFIX[m.group(2).lower()] if m else None


def check_model_file(path: str | Path) -> None:
    """Refuse a model file that cannot be a self-contained robot model (module docstring);
    raises ConfigError whose message is the cause, one line."""
    path = Path(path)
    try:
        size = path.stat().st_size
        if size > MAX_MODEL_BYTES:
            raise ConfigError(f"model file too large ({size} bytes; at most {MAX_MODEL_BYTES})")
        raw = path.read_bytes()
    except OSError as err:
        raise ConfigError(f"cannot read the model file ({err.strerror or err})") from None
    import xml.etree.ElementTree as ET  # only for a scenario with its own model file

    try:
        root = ET.fromstring(raw)
    except ET.ParseError as err:
        raise ConfigError(f"not well-formed XML ({err})") from None
    if root.tag != "mujoco":
        raise ConfigError(f"not an MJCF model: the top element is <{root.tag}>, not <mujoco>")
    for el in root.iter():
        tag = el.tag if isinstance(el.tag, str) else ""
        if tag == "include":
            raise ConfigError(f"includes another file (<include file={el.get('file')!r}>); a robot model "
                              "must be one self-contained file")
        if tag in _PLUGIN_TAGS or "plugin" in el.attrib:
            raise ConfigError(f"declares a MuJoCo engine plugin (<{tag}>); a robot model may not load plugins")
        if tag == "size":
            for key, value in el.attrib.items():
                if key == "memory":
                    n = _memory_bytes(value)
                    if n is not None and n > MAX_MODEL_MEMORY:
                        raise ConfigError(f"asks for {value.strip()} of memory (<size memory>); at most "
                                          f"{MAX_MODEL_MEMORY >> 20} MiB")
                else:
                    n = _int(value)
                    if n is not None and n > MAX_SIZE_COUNT:
                        raise ConfigError(f"asks for <size {key}={value.strip()!r}>; at most {MAX_SIZE_COUNT}")
        cells = None
        if tag == "hfield":
            cells = (_int(el.get("nrow")) or 0) * (_int(el.get("ncol")) or 0)
        elif tag == "texture":
            cells = (_int(el.get("width")) or 0) * (_int(el.get("height")) or 0)
        if cells is not None and cells > MAX_GRID_CELLS:
            raise ConfigError(f"asks for a {tag} of {cells} cells; at most {MAX_GRID_CELLS} (4096 x 4096)")
        if tag in ("replicate", "composite", "flexcomp"):
            n = 1
            for c in _ints(el.get("count")):
                n *= max(c, 0)
            if n > MAX_REPLICAS:
                raise ConfigError(f"asks for {n} copies in a <{tag}>; at most {MAX_REPLICAS}")


def model_error(scenario, cause: object) -> ScenarioError:
    """``<scenario file>: model.path: <cause> (got <path>)``, one line."""
    from ucat_twin.sim.scenario import _one_line

    text = " ".join(str(cause).split())
    text = re.sub(r"^model_path='[^']*'\s*:?\s*", "", text)  # the plant names the path itself
    file = str(scenario.source) if scenario.source is not None else "<dict>"
    path = str(scenario.model.path)
    err = ScenarioError(_one_line(f"{file}: model.path: {text or type(cause).__name__} (got {path!r})"))
    err.file, err.field, err.value = file, "model.path", path
    return err


def prepare(scenario, *, scene: bool = True, log: str = "full"):
    """The Simulation of ``scenario``, built and so validated down to the compiled model; a
    problem of a ``[model] path`` file is a ScenarioError naming the scenario file and field.
    ``log``: the engine's log mode (ucat_twin.sim.engine.LOG_MODES)."""
    from ucat_twin.sim.loop import Simulation

    if scenario.model.path is None:
        return Simulation(scenario, scene=scene, log=log)
    try:
        check_model_file(scenario.model.path)
        return Simulation(scenario, scene=scene, log=log)
    except (KeyboardInterrupt, SystemExit):
        raise
    except Exception as err:  # MuJoCo's parser and compiler raise ValueError, FatalError, ...
        raise model_error(scenario, err) from None


__all__ = ["MAX_GRID_CELLS", "MAX_MODEL_BYTES", "MAX_MODEL_MEMORY", "MAX_REPLICAS", "MAX_SIZE_COUNT",
           "check_model_file", "model_error", "prepare"]
