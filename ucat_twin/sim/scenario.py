"""Scenario files: load a TOML file (with ``base`` inheritance), validate it, return a frozen
:class:`Scenario`.

A scenario is data only. It is parsed with :mod:`tomllib`; nothing in it is evaluated,
unpickled or imported, and the only files it can make the loader read are other scenario files
named by ``base`` and the existence check of ``[model] path``. Every relative path in a file
(``base``, ``[model] path``) resolves relative to the directory of the file that names it.

Units and frames follow the package convention (:mod:`ucat_twin.core.params`): SI, earth frame NED,
body frame x forward, y starboard, z down, fin order FR, RR, RL, FL. Numeric defaults come from
:mod:`ucat_twin.core.params`. Each field is defined once, in its section dataclass below (default,
unit, allowed values and doc in the field's metadata, :func:`_spec`); the loader's key lists, the
bounds of its checks, :meth:`Scenario.to_dict` and :func:`scenario_fields` (the field list that
docs/scenarios.md is generated from) are derived from those definitions.

Every problem raises :class:`~ucat_twin.core.errors.ScenarioError` with a one-line message::

    <file>: <field>: <problem> (got <value>; allowed <allowed>)

The exception also carries ``file``, ``field`` and ``value`` attributes.

Inheritance: ``base = "other.toml"`` loads the other file first, then this file's values
override it. Tables merge key by key; a ``[[faults]]`` list (or ``faults = []``) in the child
replaces the base's list. ``name`` and ``description`` are never inherited: a scenario's name
defaults to its file's stem, its description to "". A value's errors name the file that set it.
"""

from __future__ import annotations

import dataclasses
import math
import numbers
import os
import re
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Mapping

from ucat_twin.control.allocation import NOMINAL_METHODS
from ucat_twin.control.controller import FAULT_MODES, MAX_ALLOCATION_FAULTS
from ucat_twin.control.guidance import HEADINGS
from ucat_twin.control.laws import REGISTRY as _LAW_REGISTRY
from ucat_twin.control.laws import controller_options
from ucat_twin.control.nominal_model import NOMINAL_MODELS, SCALE_AXES, NominalScale, scale_allowed
from ucat_twin.core.constants import CAMERAS, FAULT_KINDS, RENDER_SIZE_MAX, RENDER_SIZE_MIN, SWITCHING_KINDS
from ucat_twin.core.faults import EFFECTIVENESS_KINDS
from ucat_twin.core.constants import SCENE_KINDS
from ucat_twin.core import inputs as _inputs
from ucat_twin.core.errors import ConfigError, ScenarioError
from ucat_twin.core.resources import data_dir
from ucat_twin.core.types import FaultSpec
from ucat_twin.plant.camera import CameraParams, camera_fields
from ucat_twin.plant.sensors import SensorParams
from ucat_twin.core.params import (
    DOF_NAMES,
    FIN_NAMES,
    FilterParams,
    FinParams,
    GuidanceParams,
    HullParams,
    PIDGains,
    SMCGains,
    SimParams,
    WaterParams,
)

#: The paper's ten runs (Table 5): each fault case (none, fins 1..4) under each law.
PAPER_SCENARIOS = tuple(f"{s}_{c}" for s in ("nominal", "rr", "rl", "fl", "fr") for c in ("pid", "smc"))
SCENARIO_DIR = data_dir("scenarios")
"""The folder of the shipped scenario files (the repository's scenarios/, shipped in the wheel as
ucat_twin/scenarios)."""

_SIM = SimParams()
_FIN = FinParams()
_HULL = HullParams()
_WATER = WaterParams()
_GUID = GuidanceParams()
_FILT = FilterParams()

ONE_LAP = 2.0 * math.pi / _GUID.omega_x
"""s, one lap of the reference ellipse, 2 pi / omega_x (Paper, Table 3, Eq. 46): 104.72 s."""

MAX_TIMESTEP = _SIM.timestep
"""s, the largest physics timestep a scenario may ask for (Twin: the issue requires <= 2 ms)."""
MIN_TIMESTEP = 1e-5
"""s, the smallest physics timestep (Twin: a guard against runs that would never end)."""
MIN_CONTROL_PERIOD = 0.001
"""s, the shortest control period: the compiled kernels keep fixed-size rows, and the longest
per-tick windows they hold are one fin cycle (2 pi / omega = 0.5 s: the thrust lock-in,
ucat_twin.plant.kernels.PLANT_MAX_WINDOW, and the fault detector's window,
ucat_twin.control.fault_detector.DET_MAX_WINDOW, 512 ticks each) and the guidance look-ahead
(zeta = 0.2 s, ucat_twin.control.guidance.GUIDANCE_LOOKAHEAD_MAX = 512 ticks): 0.5 s / 512 = 0.98 ms."""
MAX_CONTROL_PERIOD = 1.0 / max(_FILT.gamma_a, _FILT.gamma_phi, _GUID.gamma)
"""s, the longest control period, 1 / max(gamma_A, gamma_phi, gamma) = 0.1 s: the Euler steps of
Eqs. 33-34 and 45 run at the control period and stay free of overshoot only for gamma dt <= 1 (Twin;
control.filters)."""
MAX_DURATION = 3600.0
"""s, the longest run (Twin: one hour at 100 Hz is 360 000 log rows; a guard against typos)."""
MAX_RENDER_SIZE = RENDER_SIZE_MAX
"""px, the largest render width or height (4K UHD; core.constants.RENDER_SIZE_MAX)."""
FPS_RANGE = (1, 120)
"""frames per second allowed for renders."""
MAX_FAILED_FINS = MAX_ALLOCATION_FAULTS
"""fins that may be dead or stuck at once (the allocation handles at most two; with three lost,
one fin cannot hold any pose)."""
MAX_BASE_DEPTH = 16
"""longest ``base`` chain followed before the loader gives up."""
MAX_FILE_BYTES = 1 << 20
"""bytes, the largest scenario file read (a scenario is a few hundred bytes)."""
SEED_MAX = 2**63 - 1
"""largest seed (TOML integers are 64-bit signed; numpy seeds must be >= 0)."""

# The vocabularies below are the ones the code that uses each value defines (one home each):
# CONTROLLER_TYPES (module __getattr__ below): the registered control laws, read from
# ucat_twin.control.laws.REGISTRY when asked, so that a law registered after this import is a type too.


def controller_types() -> tuple[str, ...]:
    """The registered control laws (ucat_twin.control.laws.REGISTRY), read now: a law registered
    from Python after this module was imported is accepted by scenarios too."""
    return tuple(_LAW_REGISTRY)


def law_takes_model(controller_type: str) -> bool:
    """True when the registered law ``controller_type`` takes a model (a ``model`` option, as the
    SMC of Eq. 44): only such a law uses ``[controller] nominal_model`` and ``nominal_scale``."""
    return controller_type in _LAW_REGISTRY and "model" in controller_options(controller_type)


def __getattr__(name: str):
    if name == "CONTROLLER_TYPES":  # always the registry as it is now
        return controller_types()
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")


GAIN_TABLES: dict[str, tuple[str, ...]] = {"pid": ("kp", "ki", "kd"), "smc": ("k", "alpha", "a")}
"""The gain tables of a scenario: ``[controller.pid]`` holds Eq. 42's Kp, Ki, Kd, ``[controller.smc]``
Eq. 44's K, alpha and A (the paper's names), each a table keyed by controlled DOF name. Defaults:
Tables 4 and 5 (:class:`~ucat_twin.core.params.PIDGains`, :class:`~ucat_twin.core.params.SMCGains`)."""
GAIN_TYPES: dict[str, type] = {"pid": PIDGains, "smc": SMCGains}
"""The gains dataclass of each gain table (its fields are the table's keys, in order)."""
GAIN_UNITS: dict[str, tuple[str, str, str]] = {
    "kp": ("N/m", "N m/rad", "Eq. 42's proportional gain Kp"),
    "ki": ("N/(m s)", "N m/(rad s)", "Eq. 42's integral gain Ki"),
    "kd": ("N s/m", "N m s/rad", "Eq. 42's derivative gain Kd"),
    "k": ("m/s^2", "rad/s^2", "Eq. 44's switching gain K (an acceleration: M scales it)"),
    "alpha": ("1/s", "1/s", "Eq. 44's sliding-surface slope alpha"),
    "a": ("s/m", "s/rad", "Eq. 44's boundary-layer steepness A of tanh(A s)"),
}
"""Each gain: (unit for x, y, z; unit for phi, theta, psi; meaning)."""


def gain_unit(gain: str, dof: str) -> str:
    """The unit of ``gain`` (GAIN_UNITS) for the degree of freedom ``dof``."""
    return GAIN_UNITS[gain][0 if DOF_NAMES.index(dof) < 3 else 1]


GAIN_ALLOWED = "a finite number > 0"
GAIN_SOURCES: dict[str, str] = {"pid": "Table 4", "smc": "Table 5"}
"""Where each law's default gains come from (the paper's tables)."""


def gains_note(law: str, table: Mapping[str, Mapping[str, float]] | None) -> str:
    """A short text for run summaries: "Table 4" when the gains are the paper's, else the gains
    that differ ("kp.x=2.5, Table 4 else"); "" for a law without gains."""
    if table is None or law not in GAIN_TYPES:
        return ""
    default = GAIN_TYPES[law]()
    changed = [f"{g}.{d}={v:g}" for g, row in table.items() for d, v in row.items()
               if v != getattr(default, g)[DOF_NAMES.index(d)]]
    return GAIN_SOURCES[law] if not changed else ", ".join(changed) + f" ({GAIN_SOURCES[law]} else)"
ALLOCATIONS: tuple[str, ...] = NOMINAL_METHODS
"""the nominal allocation methods (ucat_twin.control.allocation.NOMINAL_METHODS)."""
_NAME_RE = _inputs.NAME_RE


# --------------------------------------------------------------------------- one definition per field


def _spec(default: Any = dataclasses.MISSING, *, unit: str = "", doc: str, lo: float | None = None,
          hi: float | None = None, lo_open: bool = False, hi_open: bool = False, choices: Any = None,
          allowed: str | None = None, keys: tuple[str, ...] | None = None, dump: Any = None,
          factory: Any = None) -> Any:
    """A scenario field, defined once: its default, ``unit``, ``doc`` and what it allows (number
    bounds ``lo``/``hi``, a vocabulary ``choices``: a tuple or a function that gives it now, or an
    ``allowed`` text), kept in the dataclass field's metadata. The loader's key lists, the bounds of
    its checks, :meth:`Scenario.to_dict` and :func:`scenario_fields` are derived from it. ``keys``:
    the file keys the field is read from when they are not its name; ``dump``: section -> its
    to_dict items, when they are not ``{name: value}``."""
    md = {"unit": unit, "doc": doc, "lo": lo, "hi": hi, "lo_open": lo_open, "hi_open": hi_open,
          "choices": choices, "allowed": allowed, "keys": keys, "dump": dump}
    if factory is not None:
        return field(default_factory=factory, metadata=md)
    return field(default=default, metadata=md)


def bounds_text(lo: float | None, hi: float | None, lo_open: bool = False, hi_open: bool = False) -> str:
    """What a number within bounds allows, as the loader's messages say it ("(0, 3.14159]", ">= 0")."""
    if lo is not None and hi is not None:
        return f"{'(' if lo_open else '['}{lo:g}, {hi:g}{')' if hi_open else ']'}"
    if lo is not None:
        return f"a number {'>' if lo_open else '>='} {lo:g}"
    if hi is not None:
        return f"a number {'<' if hi_open else '<='} {hi:g}"
    return "a finite number"


def _oneof(choices: tuple[str, ...]) -> str:
    return " | ".join(choices)


def _choices(md: Mapping) -> tuple[str, ...] | None:
    c = md.get("choices")
    return c() if callable(c) else c


def _allowed_of(md: Mapping) -> str:
    """The allowed text of a field (its ``allowed``, its vocabulary, or its bounds)."""
    if md.get("allowed"):
        return md["allowed"]
    choices = _choices(md)
    if choices is not None:
        return " | ".join(choices)
    return bounds_text(md.get("lo"), md.get("hi"), md.get("lo_open", False), md.get("hi_open", False))


def _meta(cls: type, name: str) -> Mapping:
    """The metadata of field ``name`` of the section dataclass ``cls``."""
    return next(f for f in dataclasses.fields(cls) if f.name == name).metadata


def _parameter_sets() -> tuple[str, ...]:
    from ucat_twin.core.paramsets import PARAMETER_SETS

    return PARAMETER_SETS


_NAME_ALLOWED = _inputs.NAME_ALLOWED
_DESCRIPTION_ALLOWED = _inputs.DESCRIPTION_ALLOWED
RENDER_SIZE_ALLOWED = f"an even integer in [{RENDER_SIZE_MIN}, {RENDER_SIZE_MAX}]"
"""The documented range of [render] width and height (core.constants, enforced by the renderer too)."""
_NOMINAL_SCALE_ALLOWED = (f"a table {{AXIS = factor}}: mass_* and inertia_* in "
                          f"{bounds_text(*scale_allowed('mass_x')[:2], scale_allowed('mass_x')[2])}, damping_* in "
                          f"{bounds_text(*scale_allowed('damping_x')[:2], scale_allowed('damping_x')[2])}")


# --------------------------------------------------------------------------- the dataclasses


@dataclass(frozen=True)
class SimSection:
    """[sim]: stepping. ``control_period`` must be a whole multiple of ``timestep``."""

    timestep: float = _spec(_SIM.timestep, unit="s", doc="physics timestep", lo=MIN_TIMESTEP, hi=MAX_TIMESTEP)
    control_period: float = _spec(
        _SIM.control_period, unit="s", doc="period of the fault-tolerant controller (Paper: 0.01 s)",
        lo=MIN_CONTROL_PERIOD, hi=MAX_CONTROL_PERIOD,
        allowed=f"[{MIN_CONTROL_PERIOD:g}, {MAX_CONTROL_PERIOD:g}], a whole multiple of sim.timestep")

    @property
    def substeps(self) -> int:
        """Physics steps per control tick (control_period / timestep, exact by validation)."""
        return int(round(self.control_period / self.timestep))

    @property
    def control_rate(self) -> float:
        """Hz, 1 / control_period."""
        return 1.0 / self.control_period


@dataclass(frozen=True)
class ControllerSection:
    """[controller]: which controller drives the robot and how its demand reaches the fins."""

    type: str = _spec("smc", doc="the control law, a registered name: pid (Eq. 42) | smc (Eq. 44) | open_loop "
                      "(constant wrench tau) | a law registered from Python", choices=controller_types)
    tau: tuple[float, float, float, float, float, float] | None = _spec(
        None, unit="N, N m", doc="body-frame wrench [X, Y, Z, K, M, N] of open_loop; required there, else absent",
        allowed="6 finite numbers [X, Y, Z, K, M, N] in N and N m")
    allocation: str = _spec("heaviside", doc="the allocation strategy of the allocation module",
                            choices=ALLOCATIONS)
    heading: str = _spec("los", doc="los (aim from the robot's position at the look-ahead point) | paper (Eq. 49 "
                         "as printed) | tangent (the path's tangent read of Eq. 49): control.guidance.HEADINGS",
                         choices=HEADINGS)
    a_max: float = _spec(_FIN.a_max, unit="rad", doc="largest fin oscillation amplitude", lo=0.0, hi=math.pi,
                         lo_open=True)
    lookahead_distance: float = _spec(
        _GUID.lookahead_distance, unit="m", doc="line-of-sight look-ahead distance along the path (heading = los); "
        "0 aims at the look-ahead point of Eq. 49 itself", lo=0.0, hi=5.0)
    dofs: tuple[str, ...] = _spec(("x", "z", "psi"), doc="controlled degrees of freedom (kept in the order x, y, z, "
                                  "phi, theta, psi)",
                                  allowed="a non-empty list of distinct names from " + ", ".join(DOF_NAMES))
    nominal_model: str = _spec(
        "plant", doc="the controller's model M, C, D, g of Eq. 1 (laws that take a model: smc): plant (the nominal "
        "values of [model] parameters' set) | derived | lab_sim (that set's nominal values) | rigid (the plant set's "
        "rigid body: no added mass, no damping; g(eta) kept). The designer's belief: the plant's uncertainty "
        "(campaign plant.* axes, [water] net_buoyancy) never moves it", choices=NOMINAL_MODELS)
    nominal_scale: NominalScale = _spec(
        NominalScale(), unit="-", doc="factors on the controller's model per DOF (control.nominal_model."
        "NominalScale): mass_x, mass_y, mass_z, inertia_phi, inertia_theta, inertia_psi on M's diagonal, "
        "damping_x ... damping_psi on D's diagonal; absent keys 1.0", allowed=_NOMINAL_SCALE_ALLOWED,
        dump=lambda c: {"nominal_scale": c.nominal_scale.changed()})
    gains: PIDGains | SMCGains | None = _spec(
        SMCGains(), doc="the law's gains, resolved: PIDGains for pid (Eq. 42, Table 4 overridden key by key by "
        "[controller.pid]), SMCGains for smc (Eq. 44, Table 5 overridden by [controller.smc]), None for a law "
        "without a gain table", keys=tuple(GAIN_TABLES), allowed="[controller.pid] / [controller.smc] tables",
        dump=lambda c: {} if c.gains is None else {c.type: c.gains_table(all_controlled=False)})

    def gains_table(self, all_controlled: bool = True) -> dict[str, dict[str, float]] | None:
        """The gains as the scenario writes them: {gain: {dof: value}} over the controlled DOFs
        (``all_controlled=False``: only the values > 0, which a file may state); None without gains."""
        if self.gains is None:
            return None
        out: dict[str, dict[str, float]] = {}
        for g in dataclasses.fields(self.gains):
            vec = getattr(self.gains, g.name)
            out[g.name] = {d: float(vec[DOF_NAMES.index(d)]) for d in self.dofs
                           if all_controlled or vec[DOF_NAMES.index(d)] > 0}
        return out


@dataclass(frozen=True)
class ScheduledFault:
    """One [[faults]] entry: the validated fault ``spec`` (fin, kind, effectiveness) happens at
    simulated time ``time``. The loop hands ``spec`` unchanged to the controller and the twin."""

    spec: FaultSpec
    """the fault (:class:`ucat_twin.core.types.FaultSpec`, validated when built)."""
    time: float = 0.0
    """s, when the fault occurs, in [0, duration)."""

    @property
    def fin(self) -> str:
        """FR | RR | RL | FL."""
        return self.spec.fin

    @property
    def kind(self) -> str:
        """dead (produces no thrust) | stuck (hinge frozen where it is) | partial (thrust scaled)."""
        return self.spec.kind

    @property
    def effectiveness(self) -> float | None:
        """-, partial only: remaining fraction of the fin's thrust, in (0, 1); None otherwise."""
        return self.spec.effectiveness

    @property
    def fin_index(self) -> int:
        """0..3, the fin's index in FR, RR, RL, FL (the paper's fin number minus one)."""
        return FIN_NAMES.index(self.fin)

    @property
    def failed(self) -> bool:
        """True for a fin that is lost (dead or stuck), False for a partial fault."""
        return self.spec.switches_allocation


@dataclass(frozen=True)
class FaultHandlingSection:
    """[fault_handling]: how the controller learns of a fault."""

    mode: str = _spec("known", doc="known (told the fault, as the paper assumes) | detector (isolates it from fin "
                      "residuals)", choices=FAULT_MODES)
    detection_delay: float = _spec(0.0, unit="s", doc="mode known: delay between the fault and the allocation switch",
                                   lo=0.0, hi=MAX_DURATION)


@dataclass(frozen=True)
class WaterSection:
    """[water]: the environment."""

    current: tuple[float, float, float] = _spec((0.0, 0.0, 0.0), unit="m/s",
                                                doc="uniform water velocity, earth frame NED [north, east, down]",
                                                allowed="3 finite numbers [north, east, down] in m/s")
    net_buoyancy: float = _spec(_HULL.net_buoyancy, unit="N", doc="buoyancy minus weight, positive floats up (the "
                                "true plant's: the controller's model keeps its set's nominal value)")


def _dump_camera(section) -> dict:
    """[sensors.camera] as written by to_dict: every key of the camera."""
    return {"camera": {f.name: _plain(getattr(section.camera, f.name)) for f in camera_fields()}}


@dataclass(frozen=True)
class SensorSection(SensorParams):
    """[sensors]: the sensor model's own parameters (:class:`ucat_twin.plant.sensors.SensorParams`):
    sampling and Gaussian noise (standard deviations) of the measurements; the keys of the section
    are its fields, so the list of sensor settings lives in one place. ``position_rate`` must lie in
    (0, control rate]; None (key absent) = a fix at every control tick. ``[sensors.camera]``: the
    onboard camera (:class:`ucat_twin.plant.camera.CameraParams`, its fields are the table's keys)."""

    camera: CameraParams = field(default=CameraParams(), metadata={
        "unit": "", "doc": "the onboard camera (ucat_twin.plant.camera.CameraParams)", "dump": _dump_camera,
        "allowed": "a [sensors.camera] table"})


@dataclass(frozen=True)
class InitialSection:
    """[initial]: the robot's initial pose."""

    eta: tuple[float, float, float, float, float, float] | None = _spec(
        None, unit="m, rad", doc="initial pose [x, y, z, phi, theta, psi], earth frame NED; absent = the pool's "
        "recommended start chosen by the twin",
        allowed=f"6 finite numbers [x, y, z, phi, theta, psi] in m and rad, NED, 0 <= z <= {_WATER.depth:g} m")


@dataclass(frozen=True)
class ModelSection:
    """[model]: an alternative MJCF model of the robot."""

    path: Path | None = _spec(None, doc="an alternative MJCF model file, written relative to the file that names "
                              "it (held resolved); absent = the package's own model",
                              allowed="an existing MJCF file, path relative to the scenario file that names it")
    parameters: str = _spec("derived", doc="the plant parameter set (ucat_twin.core.paramsets): derived "
                            "(hydrodynamics derived from the geometry) | lab_sim (the Lab sim's values)",
                            choices=_parameter_sets)


@dataclass(frozen=True)
class RenderSection:
    """[render]: video settings of ``ucat-twin render``."""

    width: int = _spec(960, unit="px", doc="video width", allowed=RENDER_SIZE_ALLOWED)
    height: int = _spec(540, unit="px", doc="video height", allowed=RENDER_SIZE_ALLOWED)
    fps: int = _spec(30, unit="1/s", doc="frames per second",
                     allowed=f"an integer in [{FPS_RANGE[0]}, {FPS_RANGE[1]}]")
    camera: str = _spec("chase", doc="chase (follows the robot) | top (looks down on the pool)", choices=CAMERAS)


@dataclass(frozen=True)
class SceneSection:
    """[scene]: what surrounds the robot."""

    kind: str = _spec("pool", doc="pool (the paper's pool: walls and a marker floor) | open_water (no wall or floor "
                      "within reach)", choices=SCENE_KINDS)


@dataclass(frozen=True)
class Scenario:
    """One validated scenario. Build it with :func:`load_scenario` or :func:`scenario_from_dict`.

    Frozen: ``with_overrides(duration=..., seed=...)`` gives a changed copy; every field, its unit
    and allowed values are those of the scenario file format.

    Example::

        >>> import ucat_twin
        >>> s = ucat_twin.load_scenario("rr_pid")
        >>> s.name, s.controller.type, s.faults[0].spec.fin, s.with_overrides(duration=5.0).duration
        ('rr_pid', 'pid', 'RR', 5.0)
    """

    name: str = _spec(doc="the scenario's name (never inherited); default: the file's stem", allowed=_NAME_ALLOWED)
    description: str = _spec("", doc="one line shown by ucat-twin list (never inherited)",
                             allowed=_DESCRIPTION_ALLOWED)
    source: Path | None = None
    """the file it was loaded from (resolved), None for a dict."""
    duration: float = _spec(ONE_LAP, unit="s", doc="simulated duration (default one lap, 2 pi / omega_x)", lo=0.0,
                            hi=MAX_DURATION, lo_open=True)
    seed: int = _spec(0, doc="seed of every random draw of the run (sensor noise)",
                      allowed=f"an integer in [0, {SEED_MAX}]")
    sim: SimSection = field(default_factory=SimSection)
    controller: ControllerSection = field(default_factory=ControllerSection)
    faults: tuple[ScheduledFault, ...] = ()
    fault_handling: FaultHandlingSection = field(default_factory=FaultHandlingSection)
    water: WaterSection = field(default_factory=WaterSection)
    sensors: SensorSection = field(default_factory=SensorSection)
    initial: InitialSection = field(default_factory=InitialSection)
    model: ModelSection = field(default_factory=ModelSection)
    render: RenderSection = field(default_factory=RenderSection)
    scene: SceneSection = field(default_factory=SceneSection)
    inherits: tuple[Path, ...] = ()
    """the ``base`` files it inherited from, nearest first (resolved paths)."""

    @property
    def n_ticks(self) -> int:
        """Control ticks in the run: round(duration / control_period)."""
        return int(round(self.duration / self.sim.control_period))

    def with_overrides(self, duration: float | None = None, seed: int | None = None) -> "Scenario":
        """A copy with a new duration and/or seed (CLI ``--duration``/``--seed``), validated like
        a file (a fault time must still lie before the new end)."""
        data = self.to_dict()
        changed = []
        if duration is not None:
            data["duration"] = duration
            changed.append("--duration")
        if seed is not None:
            data["seed"] = seed
            changed.append("--seed")
        if not changed:
            return self
        label = f"{self.source if self.source is not None else '<dict>'} (with {' '.join(changed)})"
        out = scenario_from_dict(data, source=label)
        return dataclasses.replace(out, source=self.source, inherits=self.inherits)

    def to_dict(self) -> dict[str, Any]:
        """A JSON- and TOML-compatible dict that :func:`scenario_from_dict` turns back into an
        equal scenario (``source`` and ``inherits`` aside). Absent optional values are omitted.
        Each section is written from its fields' definitions (:func:`_dump_section`)."""
        faults = []
        for f in self.faults:
            d: dict[str, Any] = {"fin": f.fin, "kind": f.kind, "time": f.time}
            if f.effectiveness is not None:
                d["effectiveness"] = f.effectiveness
            faults.append(d)
        out: dict[str, Any] = {"name": self.name, "description": self.description, "duration": self.duration,
                               "seed": self.seed}
        for key in _SECTIONS:
            out[key] = _dump_section(getattr(self, key))
        out["faults"] = faults
        return out


def _plain(value: Any) -> Any:
    """A field value as TOML/JSON data: tuples as lists, paths as strings."""
    if isinstance(value, (tuple, list)):
        return [_plain(v) for v in value]
    if isinstance(value, Path):
        return str(value)
    return value


def _dump_section(section: Any) -> dict[str, Any]:
    """A section's to_dict table: each field as ``{name: value}`` (its ``dump`` when it has one),
    fields that are None omitted."""
    out: dict[str, Any] = {}
    for f in dataclasses.fields(section):
        dump = f.metadata.get("dump")
        if dump is not None:
            out.update(dump(section))
            continue
        value = getattr(section, f.name)
        if value is not None:
            out[f.name] = _plain(value)
    return out


# --------------------------------------------------------------------------- the schema

_TOP_KEYS = ("name", "description", "base", "duration", "seed")
_SECTIONS: dict[str, type] = {
    "sim": SimSection,
    "controller": ControllerSection,
    "fault_handling": FaultHandlingSection,
    "water": WaterSection,
    "sensors": SensorSection,
    "initial": InitialSection,
    "model": ModelSection,
    "render": RenderSection,
    "scene": SceneSection,
}
"""The scenario's [tables], each a dataclass whose fields define its keys (in file order)."""


def _file_keys(cls: type) -> tuple[str, ...]:
    return tuple(k for f in dataclasses.fields(cls) for k in (f.metadata.get("keys") or (f.name,)))


_TABLES: dict[str, tuple[str, ...]] = {key: _file_keys(cls) for key, cls in _SECTIONS.items()}
"""The keys each [table] allows, derived from its dataclass."""
_NESTED: dict[str, tuple[tuple[str, ...], ...]] = {
    **{f"controller.{law}": (keys, DOF_NAMES) for law, keys in GAIN_TABLES.items()},
    "controller.nominal_scale": (SCALE_AXES,),
    "sensors.camera": (tuple(f.name for f in camera_fields()),),
}
"""Tables inside a section (dotted key -> the allowed keys at each level; the leaves are values).
They merge over their base key by key at every level, like the sections."""
_NESTED_WHAT: dict[str, tuple[str, ...]] = {
    **{f"controller.{law}": ("gain", "degree of freedom") for law in GAIN_TABLES},
    "controller.nominal_scale": ("scale axis",),
    "sensors.camera": ("camera key",),
}
_FAULT_FIELDS: tuple[tuple[str, str, Any, str, str], ...] = (
    ("fin", "", None, _oneof(FIN_NAMES), "the fin that fails (required)"),
    ("kind", "", None, _oneof(FAULT_KINDS), "dead (produces no thrust) | stuck (hinge frozen where it is) | "
     "partial (thrust scaled; required)"),
    ("time", "s", 0.0, "[0, duration)", "when the fault occurs"),
    ("effectiveness", "-", None, "a number in (0, 1), only with kind = 'partial'",
     "partial only: the remaining fraction of the fin's thrust (required there)"),
)
"""A [[faults]] entry's keys: (key, unit, default, allowed, doc)."""
_FAULT_KEYS = tuple(f[0] for f in _FAULT_FIELDS)
_ALL_TOP = _TOP_KEYS + tuple(_TABLES) + ("faults",)


# --------------------------------------------------------------------------- messages
# (the one-line form and the escaping are shared with the campaign loader: ucat_twin.core.inputs)

_show = _inputs.show
_one_line = _inputs.printable
MISSING = _inputs.MISSING


def _error(file: str, fld: str, problem: str, got: Any = None, allowed: str | None = None, *,
           show_got: bool = True) -> ScenarioError:
    return _inputs.field_error(ScenarioError, file, fld, problem, got, allowed, show_got=show_got)


def _suggest(word: Any, choices: tuple[str, ...]) -> str:
    """'; did you mean 'x'?' or '' (case-insensitive match of the closest allowed word)."""
    return _inputs.suggest(word, choices)




# --------------------------------------------------------------------------- reading files


@dataclass(frozen=True)
class _ModelPath:
    """A [model] path as written (``raw``) and resolved against its file's folder."""

    raw: str
    resolved: Path


def _parse_file(path: Path, shown: str) -> dict:
    """Read and parse one TOML file; every failure is a ScenarioError naming the file."""
    return _inputs.read_toml(path, shown, ScenarioError, "scenario file", MAX_FILE_BYTES)


def _parse_text(text: str, shown: str) -> dict:
    return _inputs.parse_toml(text, shown, ScenarioError)


# --------------------------------------------------------------------------- layers and merging


def _check_keys(file: str, prefix: str, table: Mapping, allowed: tuple[str, ...]) -> None:
    for key in table:
        if key not in allowed:
            plain = isinstance(key, str) and re.fullmatch(r"[A-Za-z0-9_\-]+", key)
            fld = f"{prefix}{key}" if plain else f"{prefix}{_show(key)}"
            raise _error(file, fld, "unknown key" + _suggest(key, allowed), key, ", ".join(allowed))


def _check_nested(file: str, fld: str, value: Any, levels: tuple[tuple[str, ...], ...],
                  what: tuple[str, ...]) -> dict:
    """A table inside a section: a table at every level, its keys from that level's words."""
    if not isinstance(value, Mapping):
        raise _error(file, fld, "wrong type, expected a table", value,
                     f"a table with keys from {', '.join(levels[0])}")
    for key in value:
        if key not in levels[0]:
            plain = isinstance(key, str) and re.fullmatch(r"[A-Za-z0-9_\-]+", key)
            sub = f"{fld}.{key}" if plain else f"{fld}.{_show(key)}"
            raise _error(file, sub, f"unknown {what[0]}" + _suggest(key, levels[0]), key, ", ".join(levels[0]))
    if len(levels) == 1:
        return dict(value)
    return {k: _check_nested(file, f"{fld}.{k}", v, levels[1:], what[1:]) for k, v in value.items()}


def _merge_nested(dst: Mapping, src: Mapping, fld: str, depth: int, prov: dict[str, str], file: str) -> dict:
    """``src`` over ``dst`` key by key down ``depth`` levels; provenance of every key set."""
    out = dict(dst) if isinstance(dst, Mapping) else {}
    prov[fld] = file
    for k, v in src.items():
        if depth > 1 and isinstance(v, Mapping):
            out[k] = _merge_nested(out.get(k, {}), v, f"{fld}.{k}", depth - 1, prov, file)
        else:
            out[k] = v
            prov[f"{fld}.{k}"] = file
    return out


def _layer(data: Any, file: str, base_dir: Path) -> dict:
    """Check one file's structure (known keys, tables are tables) and resolve its paths."""
    if not isinstance(data, Mapping):
        raise _error(file, "<top>", "a scenario must be a table of keys", data, "a TOML document / dict")
    _check_keys(file, "", data, _ALL_TOP)
    out: dict[str, Any] = {}
    for key, value in data.items():
        if key in _TABLES:
            if not isinstance(value, Mapping):
                raise _error(file, key, "wrong type, expected a table", value, f"[{key}] with keys "
                             + ", ".join(_TABLES[key]))
            _check_keys(file, f"{key}.", value, _TABLES[key])
            value = dict(value)
            for k in list(value):
                levels = _NESTED.get(f"{key}.{k}")
                if levels is not None:
                    value[k] = _check_nested(file, f"{key}.{k}", value[k], levels, _NESTED_WHAT[f"{key}.{k}"])
            if key == "model" and isinstance(value.get("path"), str):
                value["path"] = _ModelPath(value["path"], (base_dir / value["path"]))
        elif key == "faults":
            if not isinstance(value, (list, tuple)):
                raise _error(file, "faults", "wrong type, expected a list of [[faults]] tables", value,
                             "[[faults]] tables or faults = []")
            entries = []
            for i, entry in enumerate(value):
                if not isinstance(entry, Mapping):
                    raise _error(file, f"faults[{i}]", "wrong type, expected a table", entry,
                                 "a [[faults]] table with keys " + ", ".join(_FAULT_KEYS))
                _check_keys(file, f"faults[{i}].", entry, _FAULT_KEYS)
                entries.append(dict(entry))
            value = entries
        out[key] = value
    return out


def _resolve(data: Any, file: str, base_dir: Path, chain: tuple[tuple[Path, str], ...]
             ) -> tuple[dict, dict[str, str], tuple[Path, ...]]:
    """Merge ``data`` over its ``base`` chain. Returns (merged values, provenance: dotted key ->
    file that set it, the base files in order, nearest first)."""
    layer = _layer(data, file, base_dir)
    merged: dict[str, Any] = {}
    prov: dict[str, str] = {}
    bases: tuple[Path, ...] = ()
    if "base" in layer:
        base = layer.pop("base")
        if not isinstance(base, str) or not base.strip():
            raise _error(file, "base", "wrong type, expected a file name", base,
                         "a path to another scenario file, relative to this file")
        base_path = base_dir / base
        base_shown = str(base_path)
        names = " -> ".join([s for _, s in chain] + [base_shown])
        try:
            resolved = base_path.resolve()
            exists = resolved.is_file()
        except (OSError, ValueError, RuntimeError):
            raise _error(file, "base", f"not a usable path (chain {names})", base,
                         "a path to another scenario file, relative to this file") from None
        if any(resolved == p for p, _ in chain):
            raise _error(file, "base", f"inheritance loop: {names}", base, "a chain of bases without repeats")
        if len(chain) >= MAX_BASE_DEPTH:
            raise _error(file, "base", f"inheritance chain too long: {names}", base,
                         f"at most {MAX_BASE_DEPTH} files")
        if not exists:
            raise _error(file, "base", f"base file not found (chain {names})", base,
                         "an existing scenario file, relative to this file")
        base_data = _parse_file(resolved, base_shown)
        merged, prov, deeper = _resolve(base_data, base_shown, resolved.parent,
                                        chain + ((resolved, base_shown),))
        bases = (resolved,) + deeper
    for key, value in layer.items():
        if key in _TABLES:
            table = dict(merged.get(key, {}))
            for k, v in value.items():
                levels = _NESTED.get(f"{key}.{k}")
                if levels is not None:
                    table[k] = _merge_nested(table.get(k, {}), v, f"{key}.{k}", len(levels), prov, file)
                    continue
                table[k] = v
                prov[f"{key}.{k}"] = file
            merged[key] = table
        else:
            merged[key] = value
            prov[key] = file
    return merged, prov, bases


# --------------------------------------------------------------------------- value checks


class _Checker:
    """Typed getters over merged values; errors name the file that set each field."""

    def __init__(self, merged: dict, prov: dict[str, str], top: str):
        self.merged = merged
        self.prov = prov
        self.top = top

    def file(self, key: str) -> str:
        return self.prov.get(key, self.top)

    def fail(self, key: str, problem: str, got: Any, allowed: str, fld: str | None = None) -> ScenarioError:
        return _error(self.file(key), fld or key, problem, got, allowed)

    def get(self, key: str, default: Any = None) -> Any:
        if "." in key:
            table, k = key.split(".", 1)
            return self.merged.get(table, {}).get(k, default)
        return self.merged.get(key, default)

    def has(self, key: str) -> bool:
        sentinel = object()
        return self.get(key, sentinel) is not sentinel

    # scalar checks -----------------------------------------------------------------------
    def number(self, key: str, value: Any, allowed: str, fld: str | None = None) -> float:
        if isinstance(value, bool) or not isinstance(value, numbers.Real):
            raise self.fail(key, f"wrong type, expected a number, not {type(value).__name__}", value,
                            allowed, fld)
        try:
            x = float(value)
        except (OverflowError, ValueError, TypeError):
            x = math.inf
        if not math.isfinite(x):
            raise self.fail(key, "not a finite number", value, allowed, fld)
        return x

    def integer(self, key: str, value: Any, allowed: str) -> int:
        if isinstance(value, bool) or not isinstance(value, numbers.Integral):
            raise self.fail(key, f"wrong type, expected an integer, not {type(value).__name__}", value, allowed)
        return int(value)

    def string(self, key: str, value: Any, allowed: str, fld: str | None = None) -> str:
        if not isinstance(value, str):
            raise self.fail(key, f"wrong type, expected a string, not {type(value).__name__}", value,
                            allowed, fld)
        return str(value)

    def choice(self, key: str, value: Any, choices: tuple[str, ...], what: str,
               fld: str | None = None) -> str:
        s = self.string(key, value, _oneof(choices), fld)
        if s not in choices:
            raise self.fail(key, f"unknown {what}" + _suggest(s, choices), s, _oneof(choices), fld)
        return s

    def num_spec(self, key: str, cls: type, name: str) -> float:
        """:meth:`num_field` with the default and bounds of the field ``name`` of ``cls``."""
        md = _meta(cls, name)
        f = next(f for f in dataclasses.fields(cls) if f.name == name)
        return self.num_field(key, f.default, md["lo"], md["hi"], md["lo_open"], md["hi_open"])

    def vector(self, key: str, value: Any, n: int, allowed: str) -> tuple[float, ...]:
        if not isinstance(value, (list, tuple)):
            raise self.fail(key, f"wrong type, expected a list of {n} numbers, not {type(value).__name__}",
                            value, allowed)
        if len(value) != n:
            raise self.fail(key, f"expected {n} numbers, got {len(value)}", value, allowed)
        return tuple(self.number(key, v, allowed, fld=f"{key}[{i}]") for i, v in enumerate(value))

    def num_field(self, key: str, default: float, lo: float | None, hi: float | None,
                  lo_open: bool = False, hi_open: bool = False) -> float:
        """A number in [lo, hi] (open ends as asked); the allowed text is derived from the bounds."""
        allowed = bounds_text(lo, hi, lo_open, hi_open)
        if not self.has(key):
            return default
        raw = self.get(key)
        x = self.number(key, raw, allowed)
        if lo is not None and (x < lo or (lo_open and x == lo)):
            raise self.fail(key, "out of range", raw, allowed)
        if hi is not None and (x > hi or (hi_open and x == hi)):
            raise self.fail(key, "out of range", raw, allowed)
        return x


def _build(data: Any, file: str, base_dir: Path, source: Path | None,
           chain: tuple[tuple[Path, str], ...]) -> Scenario:
    merged, prov, bases = _resolve(data, file, base_dir, chain)
    ck = _Checker(merged, prov, file)
    name, description = _build_identity(data, file, source, ck)
    duration = ck.num_spec("duration", Scenario, "duration")
    sim = _build_sim(ck)
    if duration < sim.control_period * (1.0 - 1e-9):
        raise ck.fail("duration", f"shorter than one control tick (sim.control_period = {sim.control_period:g} s)",
                      duration, f"[{sim.control_period:g}, {MAX_DURATION:g}] s: at least one control tick")
    return Scenario(name=name, description=description, source=source, duration=duration,
                    seed=_build_seed(ck), sim=sim, controller=_build_controller(ck),
                    faults=_build_faults(ck, duration), fault_handling=_build_fault_handling(ck),
                    water=_build_water(ck), sensors=_build_sensors(ck, sim), initial=_build_initial(ck),
                    model=_build_model(ck), render=_build_render(ck), scene=_build_scene(ck),
                    inherits=bases)


def _build_identity(data: Mapping, file: str, source: Path | None, ck: "_Checker") -> tuple[str, str]:
    """name and description: from the top file only (never inherited)."""
    if "name" in data:
        name = ck.string("name", data["name"], _NAME_ALLOWED)
        if not _NAME_RE.match(name):
            raise _error(file, "name", "not a valid scenario name", name, _NAME_ALLOWED)
    elif source is not None:
        name = source.stem
        if not _NAME_RE.match(name):
            raise _error(file, "name", "file name is not a valid scenario name; set name", name, _NAME_ALLOWED)
    else:
        raise _error(file, "name", "missing required key", MISSING, _NAME_ALLOWED)
    description = ""
    if "description" in data:
        description = _inputs.check_description(ScenarioError, file,
                                                ck.string("description", data["description"], _DESCRIPTION_ALLOWED))
    return name, description


def _build_seed(ck: "_Checker") -> int:
    allowed = _meta(Scenario, "seed")["allowed"]
    if not ck.has("seed"):
        return 0
    seed = ck.integer("seed", ck.get("seed"), allowed)
    if not 0 <= seed <= SEED_MAX:
        raise ck.fail("seed", "out of range", seed, allowed)
    return seed


def _build_sim(ck: "_Checker") -> SimSection:
    timestep = ck.num_spec("sim.timestep", SimSection, "timestep")
    control_period = ck.num_spec("sim.control_period", SimSection, "control_period")
    ratio = control_period / timestep
    n_sub = round(ratio)
    if n_sub < 1 or abs(ratio - n_sub) > 1e-9 * max(ratio, 1.0):
        raise ck.fail("sim.control_period",
                      f"not a whole multiple of sim.timestep = {timestep:g} s "
                      f"(control_period / timestep = {ratio:.6g})",
                      control_period, f"k * {timestep:g} s for a whole k >= 1, in [{MIN_CONTROL_PERIOD:g}, "
                                      f"{MAX_CONTROL_PERIOD:g}] s")
    return SimSection(timestep=timestep, control_period=control_period)


def _build_controller(ck: "_Checker") -> ControllerSection:
    ctype = ControllerSection.type
    if ck.has("controller.type"):
        ctype = ck.choice("controller.type", ck.get("controller.type"), controller_types(), "controller type")
    tau_allowed = _meta(ControllerSection, "tau")["allowed"]
    tau = None
    if ck.has("controller.tau"):
        if ctype != "open_loop":
            raise ck.fail("controller.tau", f"only for controller.type = 'open_loop' (type is {ctype!r})",
                          ck.get("controller.tau"), "tau only with type = 'open_loop'")
        tau = ck.vector("controller.tau", ck.get("controller.tau"), 6, tau_allowed)
    elif ctype == "open_loop":
        raise _error(ck.file("controller.type"), "controller.tau", "required by controller.type = 'open_loop'",
                     MISSING, tau_allowed)
    allocation = ControllerSection.allocation
    if ck.has("controller.allocation"):
        allocation = ck.choice("controller.allocation", ck.get("controller.allocation"), ALLOCATIONS,
                               "allocation")
    heading = ControllerSection.heading
    if ck.has("controller.heading"):
        heading = ck.choice("controller.heading", ck.get("controller.heading"), HEADINGS, "heading mode")
    a_max = ck.num_spec("controller.a_max", ControllerSection, "a_max")
    lookahead = ck.num_spec("controller.lookahead_distance", ControllerSection, "lookahead_distance")
    dofs = _build_dofs(ck)
    nominal_model = ControllerSection.nominal_model
    if ck.has("controller.nominal_model"):
        nominal_model = ck.choice("controller.nominal_model", ck.get("controller.nominal_model"), NOMINAL_MODELS,
                                  "nominal model")
    return ControllerSection(type=ctype, tau=tau, allocation=allocation, heading=heading,
                             a_max=a_max, lookahead_distance=lookahead, dofs=dofs,
                             nominal_model=nominal_model, nominal_scale=_build_nominal_scale(ck),
                             gains=_build_gains(ck, ctype, dofs))


def _build_nominal_scale(ck: "_Checker") -> NominalScale:
    """[controller] nominal_scale = { AXIS = factor, ... } over 1.0 (control.nominal_model.NominalScale)."""
    values = {}
    for axis, raw in ck.get("controller.nominal_scale", {}).items():
        lo, hi, lo_open = scale_allowed(axis)
        allowed = f"{'(' if lo_open else '['}{lo:g}, {hi:g}]"
        fld = f"controller.nominal_scale.{axis}"
        x = ck.number(fld, raw, allowed)
        if x < lo or (lo_open and x == lo) or x > hi:
            raise ck.fail(fld, "out of range", raw, allowed)
        values[axis] = x
    return NominalScale(**values)


def _build_gains(ck: "_Checker", ctype: str, dofs: tuple[str, ...]) -> PIDGains | SMCGains | None:
    """The law's gain table over its defaults (Tables 4 and 5), key by key. A gain table of another
    law is refused (not ignored: a pid scenario with [controller.smc] is most likely a mistake),
    as is a gain for a DOF that is not controlled (the law would never use it)."""
    for law in GAIN_TABLES:
        key = f"controller.{law}"
        if ck.has(key) and law != ctype:
            allowed = (f"[controller.{ctype}] for controller.type = {ctype!r}" if ctype in GAIN_TABLES
                       else f"no gain table for controller.type = {ctype!r}")
            raise ck.fail(key, f"only for controller.type = {law!r} (type is {ctype!r})", ck.get(key), allowed)
    if ctype not in GAIN_TABLES:
        return None
    cls = GAIN_TYPES[ctype]
    table = ck.get(f"controller.{ctype}", {})
    values = {f.name: list(f.default) for f in dataclasses.fields(cls)}
    for g in GAIN_TABLES[ctype]:
        for dof, raw in table.get(g, {}).items():
            fld = f"controller.{ctype}.{g}.{dof}"
            allowed = f"{GAIN_ALLOWED} for a controlled DOF ({', '.join(dofs)})"
            if dof not in dofs:
                raise ck.fail(fld, f"degree of freedom {dof!r} is not controlled (controller.dofs)", raw, allowed)
            x = ck.number(fld, raw, allowed)
            if not x > 0.0:
                raise ck.fail(fld, "not a positive gain", raw, allowed)
            values[g][DOF_NAMES.index(dof)] = x
    return cls(**{k: tuple(float(x) for x in v) for k, v in values.items()})


def _build_dofs(ck: "_Checker") -> tuple[str, ...]:
    if not ck.has("controller.dofs"):
        return ControllerSection.dofs
    raw = ck.get("controller.dofs")
    allowed = _meta(ControllerSection, "dofs")["allowed"]
    if not isinstance(raw, (list, tuple)) or not raw:
        raise ck.fail("controller.dofs", "expected a non-empty list of names", raw, allowed)
    seen = []
    for i, d in enumerate(raw):
        d = ck.choice("controller.dofs", d, DOF_NAMES, "degree of freedom", fld=f"controller.dofs[{i}]")
        if d in seen:
            raise ck.fail("controller.dofs", "duplicate degree of freedom", d, allowed, fld=f"controller.dofs[{i}]")
        seen.append(d)
    return tuple(d for d in DOF_NAMES if d in seen)


def _build_faults(ck: "_Checker", duration: float) -> tuple[ScheduledFault, ...]:
    faults: list[ScheduledFault] = []
    failed: list[str] = []
    for i, entry in enumerate(ck.merged.get("faults", [])):
        fault = _build_fault(ck, entry, f"faults[{i}]", duration)
        pre = f"faults[{i}]"
        if any(f.fin == fault.fin for f in faults):
            raise ck.fail("faults", "duplicate fault on the same fin", fault.fin,
                          "at most one fault per fin", fld=f"{pre}.fin")
        if fault.failed:
            failed.append(fault.fin)
            if len(failed) > MAX_FAILED_FINS:
                raise ck.fail("faults", f"more than {MAX_FAILED_FINS} failed fins ({', '.join(failed)})", fault.fin,
                              f"at most {MAX_FAILED_FINS} fins dead or stuck", fld=f"{pre}.fin")
        faults.append(fault)
    return tuple(faults)


def _build_fault(ck: "_Checker", entry: Mapping, pre: str, duration: float) -> ScheduledFault:
    """One [[faults]] table -> ScheduledFault; each value checked here with the file and field
    named, then the FaultSpec built from the checked values (it cannot fail any more)."""
    for req in ("fin", "kind"):
        if req not in entry:
            raise ck.fail("faults", "missing required key", MISSING,
                          _oneof(FIN_NAMES) if req == "fin" else _oneof(FAULT_KINDS), fld=f"{pre}.{req}")
    fin = ck.choice("faults", entry["fin"], FIN_NAMES, "fin name", fld=f"{pre}.fin")
    kind = ck.choice("faults", entry["kind"], FAULT_KINDS, "fault kind", fld=f"{pre}.kind")
    t_allowed = f"[0, {duration:g}) s, before the end of the run (duration {duration:g} s)"
    t = 0.0
    if "time" in entry:
        t = ck.number("faults", entry["time"], t_allowed, fld=f"{pre}.time")
        if not 0.0 <= t < duration:
            raise ck.fail("faults", "fault time outside the run", entry["time"], t_allowed, fld=f"{pre}.time")
    eff = None
    e_kinds = " or ".join(f"kind = {k!r}" for k in EFFECTIVENESS_KINDS)
    e_allowed = f"a number in (0, 1), only with {e_kinds}"
    if "effectiveness" in entry:
        if kind not in EFFECTIVENESS_KINDS:
            raise ck.fail("faults", f"only for {e_kinds} (kind is {kind!r})", entry["effectiveness"],
                          e_allowed, fld=f"{pre}.effectiveness")
        eff = ck.number("faults", entry["effectiveness"], e_allowed, fld=f"{pre}.effectiveness")
        if not 0.0 < eff < 1.0:
            raise ck.fail("faults", "out of range", entry["effectiveness"], e_allowed, fld=f"{pre}.effectiveness")
    elif kind in EFFECTIVENESS_KINDS:
        raise ck.fail("faults", f"required by kind = {kind!r}", MISSING, e_allowed, fld=f"{pre}.effectiveness")
    return ScheduledFault(FaultSpec(fin=fin, kind=kind, effectiveness=eff), time=t)


def _build_fault_handling(ck: "_Checker") -> FaultHandlingSection:
    mode = FaultHandlingSection.mode
    if ck.has("fault_handling.mode"):
        mode = ck.choice("fault_handling.mode", ck.get("fault_handling.mode"), FAULT_MODES, "fault handling mode")
    delay = ck.num_spec("fault_handling.detection_delay", FaultHandlingSection, "detection_delay")
    return FaultHandlingSection(mode=mode, detection_delay=delay)


def _build_water(ck: "_Checker") -> WaterSection:
    current = WaterSection.current
    if ck.has("water.current"):
        current = ck.vector("water.current", ck.get("water.current"), 3, _meta(WaterSection, "current")["allowed"])
    net_buoyancy = ck.num_spec("water.net_buoyancy", WaterSection, "net_buoyancy")
    return WaterSection(current=current, net_buoyancy=net_buoyancy)


def _build_sensors(ck: "_Checker", sim: SimSection) -> SensorSection:
    """Every field of SensorParams: position_rate in (0, control rate] or absent, the noises >= 0."""
    values: dict[str, Any] = {}
    for f in dataclasses.fields(SensorParams):
        key = f"sensors.{f.name}"
        if f.name == "camera":
            continue
        if f.name == "position_rate":
            if ck.has(key):
                values[f.name] = ck.num_field(key, 0.0, 0.0, sim.control_rate * (1 + 1e-12), lo_open=True)
        elif f.name in _SENSING_FIELDS:
            if ck.has(key):
                values[f.name] = _sensing_field(ck, key, f)
        else:
            values[f.name] = ck.num_field(key, f.default, 0.0, None)
    _check_sensing(ck, values, sim)
    return SensorSection(**values, camera=_build_camera(ck))


def _build_camera(ck: "_Checker") -> CameraParams:
    """[sensors.camera] over CameraParams' defaults, key by key; each value checked by CameraParams
    itself (its one-line message, with the file that set the key)."""
    values: dict[str, Any] = {}
    for f in camera_fields():
        key = f"sensors.camera.{f.name}"
        if not ck.has("sensors.camera") or f.name not in ck.get("sensors.camera"):
            continue
        raw, allowed = ck.get("sensors.camera")[f.name], f.metadata["allowed"]
        if f.name == "position":
            values[f.name] = ck.vector(key, raw, 3, allowed)
        elif isinstance(f.default, int):
            values[f.name] = ck.integer(key, raw, allowed)
        else:
            values[f.name] = ck.number(key, raw, allowed)
        try:
            CameraParams(**{f.name: values[f.name]})
        except ConfigError as e:
            problem = "inside the hull" if "inside the hull" in str(e) else "out of range"
            raise ck.fail(key, problem, raw, allowed) from None
    return CameraParams(**values)


_SENSING_FIELDS = ("position_source", "velocity_source", "fix_latency", "fix_dropout", "fix_std", "estimator_accel")
"""[sensors] fields of the estimator and the camera (ucat_twin.plant.estimator), read by _sensing_field."""


def _sensing_field(ck: "_Checker", key: str, f) -> Any:
    """One estimator/camera field of [sensors]: a choice, or a number within its stated bounds."""
    md = f.metadata
    if md.get("choices"):
        return ck.choice(key, ck.get(key), tuple(md["choices"]), "source")
    x = ck.number(key, ck.get(key), md["allowed"])
    lo, hi = md.get("lo"), md.get("hi")
    bad = (x < lo if lo is not None else x <= 0.0) or (hi is not None and (x >= hi if hi == 1.0 else x > hi))
    if bad:
        raise ck.fail(key, "out of range", ck.get(key), md["allowed"])
    return x


def _check_sensing(ck: "_Checker", values: dict, sim: SimSection) -> None:
    """Cross-field rules: the camera needs the pool's marker floor; a fix latency needs the filter
    and must fit the filter's ring buffer."""
    from ucat_twin.plant.estimator import RING

    camera = values.get("position_source") == "camera"
    if camera and ck.get("scene.kind", "pool") == "open_water":
        raise ck.fail("sensors.position_source", "the camera needs the pool's marker floor ([scene] kind = "
                      "'open_water' has none)", "camera", "ideal with [scene] kind = 'open_water'")
    lat = values.get("fix_latency", 0.0)
    if lat > 0 and not (camera or values.get("velocity_source") == "estimated"):
        raise ck.fail("sensors.fix_latency", "needs the filter (velocity_source = 'estimated' or position_source "
                      "= 'camera')", lat, "0 with ideal sources")
    ring = (RING - 2) * sim.control_period
    if lat > ring:
        raise ck.fail("sensors.fix_latency", f"longer than the filter's ring buffer ({RING - 2} control ticks)",
                      lat, f"[0, {ring:g}] s")


def _build_initial(ck: "_Checker") -> InitialSection:
    """[initial] eta inside the scene's own limits (plant.scene.scene_limits: the pool's walls and
    floor, or open water's span and seabed), the hull's centre at or below the surface."""
    if not ck.has("initial.eta"):
        return InitialSection()
    from ucat_twin.plant.scene import scene_limits

    kind = ck.get("scene.kind", SceneSection.kind) if ck.has("scene.kind") else SceneSection.kind
    kind = kind if kind in SCENE_KINDS else SceneSection.kind  # (a bad kind is the scene's own error)
    hx, hy, zmax = scene_limits(kind)
    where = "pool's walls" if kind == "pool" else "open water's span"
    water = "pool's water (above its floor, below the surface)" if kind == "pool" else \
        "open water (above its seabed, below the surface)"
    allowed = (f"6 finite numbers [x, y, z, phi, theta, psi] in m and rad, NED, in the {kind} scene |x| <= {hx:g} m, "
               f"|y| <= {hy:g} m, 0 <= z <= {zmax:g} m")
    eta = ck.vector("initial.eta", ck.get("initial.eta"), 6, allowed)
    for i, (axis, lim) in enumerate((("x", hx), ("y", hy))):
        if not -lim <= eta[i] <= lim:
            raise ck.fail("initial.eta", f"position {axis} outside the {where}", ck.get("initial.eta")[i], allowed,
                          fld=f"initial.eta[{i}]")
    if not 0.0 <= eta[2] <= zmax:
        raise ck.fail("initial.eta", f"depth z outside the {water}", ck.get("initial.eta")[2], allowed,
                      fld="initial.eta[2]")
    return InitialSection(eta=eta)


def _build_model(ck: "_Checker") -> ModelSection:
    parameters = ModelSection.parameters
    if ck.has("model.parameters"):
        parameters = ck.choice("model.parameters", ck.get("model.parameters"), _parameter_sets(), "parameter set")
    if not ck.has("model.path"):
        return ModelSection(parameters=parameters)
    raw = ck.get("model.path")
    allowed = _meta(ModelSection, "path")["allowed"]
    if not isinstance(raw, _ModelPath):
        raise ck.fail("model.path", f"wrong type, expected a string, not {type(raw).__name__}", raw, allowed)
    if not raw.raw.strip():
        raise ck.fail("model.path", "empty path", raw.raw, allowed)
    try:
        ok = raw.resolved.is_file()
    except (OSError, ValueError):
        ok = False
    if not ok:
        raise ck.fail("model.path", f"model file not found at {raw.resolved}", raw.raw, allowed)
    return ModelSection(path=raw.resolved.resolve(), parameters=parameters)


def _build_render(ck: "_Checker") -> RenderSection:
    dims = {}
    for k in ("width", "height"):
        v = getattr(RenderSection, k)
        if ck.has(f"render.{k}"):
            v = ck.integer(f"render.{k}", ck.get(f"render.{k}"), RENDER_SIZE_ALLOWED)
            if not (RENDER_SIZE_MIN <= v <= RENDER_SIZE_MAX and v % 2 == 0):
                raise ck.fail(f"render.{k}", "not an even size within the limits", v, RENDER_SIZE_ALLOWED)
        dims[k] = v
    fps = RenderSection.fps
    fps_allowed = _meta(RenderSection, "fps")["allowed"]
    if ck.has("render.fps"):
        fps = ck.integer("render.fps", ck.get("render.fps"), fps_allowed)
        if not FPS_RANGE[0] <= fps <= FPS_RANGE[1]:
            raise ck.fail("render.fps", "out of range", fps, fps_allowed)
    camera = RenderSection.camera
    if ck.has("render.camera"):
        camera = ck.choice("render.camera", ck.get("render.camera"), CAMERAS, "camera")
    return RenderSection(width=dims["width"], height=dims["height"], fps=fps, camera=camera)


def _build_scene(ck: "_Checker") -> SceneSection:
    kind = SceneSection.kind
    if ck.has("scene.kind"):
        kind = ck.choice("scene.kind", ck.get("scene.kind"), SCENE_KINDS, "scene kind")
    return SceneSection(kind=kind)


# --------------------------------------------------------------------------- the fields, listed


@dataclass(frozen=True)
class FieldInfo:
    """One key a scenario file may hold (:func:`scenario_fields`)."""

    key: str
    """dotted key: ``duration``, ``controller.a_max``, ``controller.pid.kp`` (a table by DOF),
    ``controller.nominal_scale.mass_x``, ``faults[].fin``."""
    unit: str
    """SI unit ("" for words and counts, "-" for factors)."""
    default: Any
    """the default as TOML/JSON data (None: absent unless given)."""
    allowed: str
    """what the loader accepts (the text its messages use)."""
    doc: str
    """what the key means."""


def _info(key: str, f: dataclasses.Field, default: Any) -> FieldInfo:
    md = f.metadata
    return FieldInfo(key=key, unit=md.get("unit", ""), default=_plain(default), allowed=_allowed_of(md),
                     doc=md.get("doc", ""))


def _default_of(f: dataclasses.Field) -> Any:
    if f.default is not dataclasses.MISSING:
        return f.default
    if f.default_factory is not dataclasses.MISSING:  # type: ignore[misc]
        return f.default_factory()  # type: ignore[misc]
    return None


def scenario_fields():
    """Every key a scenario file may hold, as :class:`FieldInfo` records (key, unit, default,
    allowed, doc), in file order: the top-level keys, each [table]'s keys (the gain tables per gain,
    keyed by DOF; nominal_scale per axis), then the [[faults]] keys. Derived from the field
    definitions the loader itself uses, so it lists exactly what the loader accepts."""
    top = {f.name: f for f in dataclasses.fields(Scenario)}
    for key in _TOP_KEYS:
        if key == "base":
            yield FieldInfo("base", "", None, "a path to another scenario file, relative to this file",
                            "a scenario file this one inherits from: its values first, this file's over them "
                            "(tables key by key; name and description never inherited)")
        else:
            yield _info(key, top[key], _default_of(top[key]) if key != "name" else None)
    for table, cls in _SECTIONS.items():
        for f in dataclasses.fields(cls):
            if table == "controller" and f.name == "gains":
                for law, gains in GAIN_TABLES.items():
                    default = GAIN_TYPES[law]()
                    dofs = ControllerSection.dofs
                    for g in gains:
                        vec = getattr(default, g)
                        yield FieldInfo(
                            f"controller.{law}.{g}", GAIN_UNITS[g][0] if GAIN_UNITS[g][0] == GAIN_UNITS[g][1] else
                            f"{GAIN_UNITS[g][0]} (x, y, z), {GAIN_UNITS[g][1]} (phi, theta, psi)",
                            {d: float(vec[DOF_NAMES.index(d)]) for d in dofs},
                            f"a table {{DOF = value}} over the controlled DOFs, each {GAIN_ALLOWED}",
                            f"{GAIN_UNITS[g][2]}, per DOF (controller.type = {law!r} only; default "
                            f"{GAIN_SOURCES[law]}, key by key)")
                continue
            if table == "controller" and f.name == "nominal_scale":
                for axis in SCALE_AXES:
                    lo, hi, lo_open = scale_allowed(axis)
                    what, dof = axis.split("_", 1)
                    doc = (f"factor on the controller's model: M's {dof} entry (rigid body + added)"
                           if what != "damping" else f"factor on the controller's model: D's {dof} entry "
                           "(linear and quadratic)")
                    yield FieldInfo(f"controller.nominal_scale.{axis}", "-", 1.0, bounds_text(lo, hi, lo_open), doc)
                continue
            if cls is SensorSection and f.name == "camera":
                for cf in camera_fields():
                    yield _info(f"sensors.camera.{cf.name}", cf, cf.default)
                continue
            info = _info(f"{table}.{f.name}", f, _default_of(f))
            if cls is SensorSection and not f.metadata.get("allowed"):
                info = dataclasses.replace(info, allowed="(0, control rate]; absent = a fix at every control tick"
                                           if f.name == "position_rate" else bounds_text(0.0, None))
            yield info
    for key, unit, default, allowed, doc in _FAULT_FIELDS:
        yield FieldInfo(f"faults[].{key}", unit, default, allowed, doc)


# --------------------------------------------------------------------------- public API


def load_scenario(path: str | os.PathLike) -> Scenario:
    """Load, inherit (``base``) and validate a scenario file; raises ScenarioError only."""
    if not isinstance(path, (str, os.PathLike)):
        raise _error("<argument>", "path", "wrong type, expected a file path", path, "a str or Path")
    try:
        p = Path(path)
        shown = str(path) if isinstance(path, str) else str(p)
        resolved = p.resolve()
    except (OSError, ValueError, RuntimeError) as exc:
        raise _error(str(path), "file", f"not a usable path ({exc})", str(path), "an existing .toml file") from None
    data = _parse_file(p, shown)
    return _build(data, shown, resolved.parent, resolved, ((resolved, shown),))


def scenario_from_dict(data: dict, source: str = "<dict>", base_dir: Path | None = None) -> Scenario:
    """Validate a scenario given as a dict (the structure of the TOML file); ``source`` names it
    in error messages; ``base`` and ``[model] path`` resolve relative to ``base_dir`` (default:
    the current directory). Raises ScenarioError only."""
    folder = Path.cwd() if base_dir is None else Path(base_dir)
    return _build(data, str(source), folder, None, ((folder / "<dict>", str(source)),))


def list_scenarios(folder: Path = SCENARIO_DIR) -> list[tuple[Path, str, str]]:
    """(path, name, description) of every ``*.toml`` in ``folder`` (not recursive), sorted by file
    name. Each file is loaded and validated; a broken one raises its ScenarioError."""
    folder = Path(folder)
    if not folder.is_dir():
        raise _error(str(folder), "folder", "scenario folder not found", str(folder), "an existing folder")
    out = []
    for path in sorted(folder.glob("*.toml")):
        s = load_scenario(path)
        out.append((path, s.name, s.description))
    return out


__all__ = [
    "FieldInfo",
    "scenario_fields",
    "bounds_text",
    "GAIN_TABLES",
    "GAIN_UNITS",
    "gain_unit",
    "gains_note",
    "controller_types",
    "law_takes_model",
    "NOMINAL_MODELS",
    "SCALE_AXES",
    "PAPER_SCENARIOS",
    "SCENARIO_DIR",
    "ONE_LAP",
    "Scenario",
    "SimSection",
    "ControllerSection",
    "FaultSpec",
    "ScheduledFault",
    "FaultHandlingSection",
    "WaterSection",
    "SensorSection",
    "InitialSection",
    "ModelSection",
    "RenderSection",
    "SceneSection",
    "load_scenario",
    "scenario_from_dict",
    "list_scenarios",
    "CONTROLLER_TYPES",
    "ALLOCATIONS",
    "HEADINGS",
    "FAULT_KINDS",
    "FAULT_MODES",
    "CAMERAS",
]
