"""Campaign files: a TOML file (data only) naming base scenarios and the axes to vary.

A campaign is parsed with :mod:`tomllib`; nothing in it is evaluated. It is validated field by
field, and every problem raises :class:`CampaignError` (a ConfigError, so the CLI exits 2) with
the scenario loader's one-line form::

    <file>: <field>: <problem> (got <value>; allowed <allowed>)

Format (docs/campaigns.md)::

    name = "fault_time"                 # default: the file's stem
    description = "one line"
    base = ["nominal_pid", "nominal_smc"]   # scenario names (scenarios/NAME.toml), paths
                                        # relative to this file (*.toml), or "paper" (the ten)
    duration = 104.72                   # s, optional: overrides every base's duration
    sampling = "grid"                   # grid | sobol | lhs | one_at_a_time
    samples = 64                        # sobol / lhs only: design points drawn
    seed = 0                            # seed of the quasi-random design (same file -> same samples)

    [axes.fault_fin]                    # one table per axis, names from AXES below
    values = ["FR", "RR", "RL", "FL"]
    [axes.fault_time]
    range = [0.0, 100.0]                # uniform over [lo, hi] (lo < hi)
    steps = 11                          # grid only: linspace(lo, hi, steps)
    [axes.plant.drag_surge]             # plant.NAME: an uncertain value of the bases' parameter set
    scale = [0.8, 1.2]                  # (the true plant only: the controller's model stays)
    [axes.gain.pid.kp.x]                # gain.LAW.GAIN.DOF: [controller.LAW] GAIN.DOF of the bases
    values = [0.8, 1.15, 1.5]           # that run LAW (the others run unchanged)
    [axes.nominal_model]                # the controller's model (bases whose law takes one: smc)
    values = ["plant", "lab_sim"]
    [axes.nominal_scale.mass_x]         # nominal_scale.AXIS: a factor on the controller's model
    range = [0.5, 2.0]

The design is a list of points (axis -> value): the full grid (the product of every axis's
values, in file order), or ``samples`` points of a scrambled Sobol sequence or a Latin hypercube
(:mod:`scipy.stats.qmc`, seeded by ``seed``) mapped onto each axis (a ``range`` uniformly, a
``values`` list by equal shares), or one axis at a time (``one_at_a_time``: the base as it is,
then each axis alone at each of its values, or at both ends of its ``range``, the other axes at
the base's values). Every point is crossed with every base scenario: the campaign
has points x bases samples. Each sample scenario is the base's dict (:meth:`Scenario.to_dict`)
with the point's overrides, validated again by :func:`ucat_twin.sim.scenario.scenario_from_dict`,
so that a sample that is not a valid scenario is refused with the scenario loader's message.
"""

from __future__ import annotations

import dataclasses
import hashlib
import itertools
import json
import math
import numbers
import os
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from ucat_twin.core import inputs as _inputs
from ucat_twin.core.constants import CAMPAIGN_MAX_SAMPLES, FAULT_KINDS
from ucat_twin.core.faults import EFFECTIVENESS_KINDS
from ucat_twin.core.errors import ConfigError
from ucat_twin.core.params import DOF_NAMES, FIN_NAMES, WaterParams
from ucat_twin.core.paramsets import parameter_set, vary
from ucat_twin.control.nominal_model import NOMINAL_MODELS, SCALE_AXES, scale_allowed
from ucat_twin.plant.sensors import MAX_FIX_LATENCY, POSITION_SOURCES, VELOCITY_SOURCES
from ucat_twin.plant.scene import OPEN_WATER_SEABED_DEPTH, OPEN_WATER_SPAN, scene_limits
from ucat_twin.sim.scenario import (
    PAPER_SCENARIOS,
    SCENARIO_DIR,
    GAIN_ALLOWED,
    GAIN_TABLES,
    GAIN_UNITS,
    SEED_MAX,
    gain_unit,
    law_takes_model,
    Scenario,
    load_scenario,
    scenario_from_dict,
)

CAMPAIGN_DIR = SCENARIO_DIR / "campaigns"
"""The folder of the shipped campaign files (repository root / scenarios / campaigns)."""

SAMPLINGS = ("grid", "sobol", "lhs", "one_at_a_time")
MAX_SAMPLES = CAMPAIGN_MAX_SAMPLES
"""largest number of samples (points x bases) of one campaign's design, and of ``--samples``:
computed from the axes before anything is expanded. A sample scenario holds about 16 KB while the
campaign runs (1.6 GB at this bound) and is validated in about 5 ms (a few minutes at this bound)."""
MAX_STEPS = 10_000
"""largest ``steps`` of one grid axis."""
MAX_FILE_BYTES = _inputs.MAX_FILE_BYTES
PLANT_PREFIX = "plant."
"""plant axes are named plant.<uncertain value> ([axes.plant.drag_surge] in a file)."""
SCALE_PREFIX = "nominal_scale."
"""scale axes are named nominal_scale.<axis> ([axes.nominal_scale.mass_x] in a file): the factor
``[controller] nominal_scale.<axis>`` on the controller's model of the bases whose law takes a model
(control.nominal_model.NominalScale); the other bases run unchanged."""
_MODEL_AXES = ("nominal_model",)
GAIN_PREFIX = "gain."
"""gain axes are named gain.<law>.<gain>.<dof> ([axes.gain.pid.kp.x] in a file): the value of
``[controller.<law>] <gain>.<dof>`` in every base whose controller type is <law>; the bases of
another type are run unchanged (once: their samples are the same scenario)."""
NO_FAULT = "none"
"""the fault_fin value that means "no fault" (the other fault axes are then ignored)."""

_WATER = WaterParams()
_POOL_LIMITS = scene_limits("pool")
_TOP_KEYS = ("name", "description", "base", "duration", "sampling", "samples", "seed", "axes")
_AXIS_KEYS = ("values", "range", "steps")


class CampaignError(ConfigError):
    """A campaign file that cannot be used: names the file, the field, the value, what is allowed."""


# --------------------------------------------------------------------------- the axes


@dataclass(frozen=True)
class AxisDef:
    """What an axis varies and which values it allows."""

    name: str
    kind: str
    """float | int | choice."""
    unit: str
    doc: str
    lo: float | None = None
    hi: float | None = None
    lo_open: bool = False
    hi_open: bool = False
    choices: tuple[str, ...] = ()

    def allowed(self) -> str:
        if self.kind == "choice":
            return " | ".join(self.choices)
        lo = "(" if self.lo_open else "["
        hi = ")" if self.hi_open else "]"
        what = "an integer" if self.kind == "int" else "a number"
        unit = f" {self.unit}" if self.unit not in ("", "-") else ""
        return f"{what} in {lo}{self.lo:g}, {self.hi:g}{hi}{unit}"

    def inside(self, x: float) -> bool:
        if x < self.lo or (self.lo_open and x == self.lo):
            return False
        if x > self.hi or (self.hi_open and x == self.hi):
            return False
        return True


_AXIS_LIST = (
    AxisDef("fault_fin", "choice", "", "the failing fin ('none': no fault; the other fault axes are "
            "then ignored). The fault axes replace the base's [[faults]] list with one fault.",
            choices=FIN_NAMES + (NO_FAULT,)),
    AxisDef("fault_kind", "choice", "", "the fault's kind (default: the base's first fault's, else dead)",
            choices=FAULT_KINDS),
    AxisDef("fault_time", "float", "s", "when the fault occurs, before the end of the run",
            0.0, 3600.0, hi_open=True),
    AxisDef("fault_effectiveness", "float", "-", "remaining thrust fraction of a partial fault "
            "(ignored for other kinds)", 0.0, 1.0, lo_open=True, hi_open=True),
    AxisDef("current_speed", "float", "m/s", "horizontal water speed (the base's vertical "
            "component is kept)", 0.0, 1.0),
    AxisDef("current_direction_deg", "float", "deg", "direction the water flows toward, clockwise "
            "from north (earth NED: 0 = north, 90 = east)", 0.0, 360.0),
    AxisDef("position_noise", "float", "m", "sensor noise on x and y of each position fix", 0.0, 1.0),
    AxisDef("depth_noise", "float", "m", "sensor noise on the depth", 0.0, 1.0),
    AxisDef("attitude_noise", "float", "rad", "sensor noise on phi, theta, psi", 0.0, math.pi),
    AxisDef("rate_noise", "float", "rad/s", "sensor noise on p, q, r", 0.0, 10.0),
    AxisDef("fin_angle_noise", "float", "rad", "sensor noise on the fin hinge angles", 0.0, math.pi),
    AxisDef("position_source", "choice", "", "where the position fixes come from ([sensors] position_source): "
            "ideal (the true state) | camera (the hull camera's marker detections; the bases' scene must be "
            "the pool)", choices=POSITION_SOURCES),
    AxisDef("velocity_source", "choice", "", "the controllers' linear velocities ([sensors] velocity_source): "
            "ideal | estimated (the Kalman filter's)", choices=VELOCITY_SOURCES),
    AxisDef("fix_latency", "float", "s", "delay of a position fix from the true state ([sensors] fix_latency; "
            "needs the filter)", 0.0, MAX_FIX_LATENCY),
    AxisDef("fix_dropout", "float", "-", "probability that a position fix from the true state is lost",
            0.0, 1.0, hi_open=True),
    AxisDef("camera_noise", "float", "grey levels", "std of the camera image's Gaussian pixel noise "
            "([sensors.camera] noise; used with position_source = camera)", 0.0, 100.0),
    AxisDef("initial_x", "float", "m", "initial north position (the rest of the pose from the base, "
            "or the pool's recommended start); each sample's scene limits it (the pool: inside its walls, "
            f"|x| <= {_POOL_LIMITS[0]:g} m; open water: its span)", -OPEN_WATER_SPAN, OPEN_WATER_SPAN),
    AxisDef("initial_y", "float", "m", f"initial east position (the pool: |y| <= {_POOL_LIMITS[1]:g} m)",
            -OPEN_WATER_SPAN, OPEN_WATER_SPAN),
    AxisDef("initial_z", "float", "m", f"initial depth (the pool: at most {_POOL_LIMITS[2]:g} m; open water: "
            f"above its seabed at {OPEN_WATER_SEABED_DEPTH:g} m)", 0.0, OPEN_WATER_SEABED_DEPTH),
    AxisDef("initial_psi", "float", "rad", "initial heading", -math.pi, math.pi),
    AxisDef("seed", "int", "", "the run's seed (sensor noise draws)", 0, SEED_MAX),
    AxisDef("nominal_model", "choice", "", "the controller's model ([controller] nominal_model) of the bases "
            "whose law takes a model (smc); the others run unchanged", choices=NOMINAL_MODELS),
)
AXES: dict[str, AxisDef] = {a.name: a for a in _AXIS_LIST}
"""Every axis a campaign may vary, by name."""
_FAULT_AXES = ("fault_fin", "fault_kind", "fault_time", "fault_effectiveness")
_NOISE_AXES = ("position_noise", "depth_noise", "attitude_noise", "rate_noise", "fin_angle_noise")
_SENSING_AXES = ("position_source", "velocity_source", "fix_latency", "fix_dropout")
_INITIAL_AXES = {"initial_x": 0, "initial_y": 1, "initial_z": 2, "initial_psi": 5}


@dataclass(frozen=True)
class Axis:
    """One axis of a campaign: a list of ``values`` or a uniform ``range`` (with ``steps`` on a grid)."""

    name: str
    values: tuple | None = None
    range: tuple[float, float] | None = None
    steps: int | None = None
    adef: AxisDef | None = None
    """the definition of a plant axis (from the parameter set); None: AXES[name]."""

    @property
    def definition(self) -> AxisDef:
        return self.adef if self.adef is not None else AXES[self.name]

    def grid_size(self) -> int:
        """len(grid_values()), computed without building them."""
        if self.values is not None:
            return len(self.values)
        if self.definition.kind == "int":
            return int(self.range[1]) - int(self.range[0]) + 1
        return int(self.steps)

    def grid_values(self) -> tuple:
        if self.values is not None:
            return self.values
        lo, hi = self.range
        if self.definition.kind == "int":
            return tuple(range(int(lo), int(hi) + 1))
        return tuple(float(v) for v in np.linspace(lo, hi, self.steps))

    def from_unit(self, u: float):
        """The axis value at the design coordinate u in [0, 1)."""
        if self.values is not None:
            return self.values[min(int(u * len(self.values)), len(self.values) - 1)]
        lo, hi = self.range
        if self.definition.kind == "int":
            return int(min(int(lo) + math.floor(u * (int(hi) - int(lo) + 1)), int(hi)))
        return float(lo + u * (hi - lo))


# --------------------------------------------------------------------------- messages

_show = _inputs.show


def _error(file: str, fld: str, problem: str, got: Any = None, allowed: str | None = None,
           show_got: bool = True) -> CampaignError:
    return _inputs.field_error(CampaignError, file, fld, problem, got, allowed, show_got=show_got)


def _is_number(v: Any) -> bool:
    return isinstance(v, numbers.Real) and not isinstance(v, bool) and math.isfinite(float(v))


def _is_int(v: Any) -> bool:
    return isinstance(v, numbers.Integral) and not isinstance(v, bool)


# --------------------------------------------------------------------------- the campaign


@dataclass(frozen=True)
class SampleTask:
    """One sample: plain data, picklable, the unit that :func:`ucat_twin.campaign.runner.run_samples`
    runs. ``scenario`` is the validated sample scenario as a dict (Scenario.to_dict)."""

    index: int
    """position in the design: point index x number of bases + base index."""
    key: str
    """sha256 of the sample scenario's canonical JSON: the sample's identity in the store."""
    base: str
    point: dict
    scenario: dict
    controller: str
    plant: dict = dataclasses.field(default_factory=dict)
    """uncertain plant values (physical units) given to ``core.paramsets.vary`` on the scenario's
    ``[model] parameters`` set; empty: the set's nominal values."""


@dataclass(frozen=True)
class Campaign:
    """A validated campaign file."""

    name: str
    description: str
    source: Path
    """the campaign file, resolved (absolute) when it was loaded."""
    file_hash: str
    """sha256 of the campaign file's parsed content (canonical JSON): a comment, spacing or key
    order does not change it (:func:`ucat_twin.core.inputs.content_digest`)."""
    bases: tuple[Scenario, ...]
    duration: float | None
    sampling: str
    samples: int | None
    seed: int
    axes: tuple[Axis, ...]
    design_hash: str = ""
    """sha256 of the resolved design: the campaign's parsed content and every base scenario's full
    resolved scenario (Scenario.to_dict, after its own ``base`` inheritance), so that a changed base
    file is a different design (the store refuses it)."""

    @property
    def axis_names(self) -> tuple[str, ...]:
        return tuple(a.name for a in self.axes)

    @property
    def base_names(self) -> tuple[str, ...]:
        return tuple(b.name for b in self.bases)

    def design_size(self) -> int:
        """Points of the full design, computed from the axes (nothing expanded)."""
        if self.sampling == "one_at_a_time":  # the base, then each axis alone at each value / range end
            return 1 + sum(len(a.values) if a.values is not None else len(a.range) for a in self.axes)
        if self.sampling != "grid":
            return int(self.samples)
        return math.prod(a.grid_size() for a in self.axes)

    def n_points(self, samples: int | None = None) -> int:
        """Points that ``design(samples)`` gives, computed without expanding it."""
        n = self.design_size()
        if samples is None:
            return n
        if self.sampling == "grid":
            return len(self._grid_indices(samples)) if samples < n else n
        if self.sampling == "one_at_a_time":
            return min(samples, n)
        return samples

    def _grid_indices(self, samples: int) -> np.ndarray:
        n = self.design_size()
        return np.unique(np.round(np.linspace(0, n - 1, samples)).astype(np.int64))

    def _grid_point(self, index: int, values: list[tuple]) -> dict:
        """The grid point at ``index`` of the product in file order (last axis fastest)."""
        out = {}
        for a, vals in zip(reversed(self.axes), reversed(values)):
            index, r = divmod(int(index), len(vals))
            out[a.name] = vals[r]
        return {a.name: out[a.name] for a in self.axes}

    def design(self, samples: int | None = None) -> list[dict]:
        """The design points (axis -> value), deterministic: the same file gives the same points.

        ``samples`` (CLI ``--samples``) overrides the file's sample count; on a grid it takes that
        many points evenly spread over the grid's order (a quick look before the full grid), found
        by index arithmetic: only the points that run are ever built."""
        if samples is not None and not (_is_int(samples) and 1 <= samples <= MAX_SAMPLES):
            raise _error(str(self.source), "samples", "not a sample count", samples,
                         f"an integer in [1, {MAX_SAMPLES}]")
        if self.sampling == "grid":
            n = self.design_size()
            if n * len(self.bases) > MAX_SAMPLES and (samples is None or samples * len(self.bases) > MAX_SAMPLES):
                raise _error(str(self.source), "axes", "design too large (points x bases)",
                             n * len(self.bases), f"at most {MAX_SAMPLES} samples")
            values = [a.grid_values() for a in self.axes]
            if samples is not None and samples < n:
                return [self._grid_point(i, values) for i in self._grid_indices(samples)]
            return [dict(zip(self.axis_names, combo)) for combo in itertools.product(*values)]
        if self.sampling == "one_at_a_time":  # the base, then each axis alone at each value / range end
            pts = [{}] + [{a.name: v} for a in self.axes for v in (a.values if a.values is not None else a.range)]
            return pts if samples is None else pts[:samples]
        n = self.samples if samples is None else samples
        d = len(self.axes)
        from scipy.stats import qmc

        if self.sampling == "sobol":
            eng = qmc.Sobol(d, scramble=True, rng=np.random.default_rng(self.seed))
            # the first n points of a Sobol sequence do not depend on how many are drawn after them
            u = eng.random_base2(max(0, math.ceil(math.log2(n))))[:n]
        else:
            u = qmc.LatinHypercube(d, rng=np.random.default_rng(self.seed)).random(n)
        return [{a.name: a.from_unit(float(u[i, j])) for j, a in enumerate(self.axes)} for i in range(n)]

    def tasks(self, samples: int | None = None) -> list[SampleTask]:
        """Every sample of the design as a validated SampleTask (points x bases, in that order;
        samples that give the same scenario are kept once). Raises ScenarioError (the scenario
        loader's message, naming the sample) for a sample that is not a valid scenario. The
        result is kept: a second call with the same ``samples`` validates nothing again."""
        cache = self.__dict__.setdefault("_tasks", {})
        if samples in cache:
            return list(cache[samples])
        if self.n_points(samples) * len(self.bases) > MAX_SAMPLES:
            raise _error(str(self.source), "samples", "too many samples (points x bases)",
                         self.n_points(samples) * len(self.bases), f"at most {MAX_SAMPLES}")
        out: list[SampleTask] = []
        seen: set[str] = set()
        points = self.design(samples)
        nb = len(self.bases)
        for p, point in enumerate(points):
            for b, base in enumerate(self.bases):
                task = self._task(p * nb + b, base, point)
                if task.key in seen:
                    continue
                seen.add(task.key)
                out.append(task)
        cache[samples] = tuple(out)
        return out

    def _task(self, index: int, base: Scenario, point: dict) -> SampleTask:
        data = apply_point(base, point, self.duration)
        shown = ", ".join(f"{k} = {_show(v)}" for k, v in point.items())
        what = f"sample {index}" if index >= 0 else "design check"
        label = f"{self.source} {what} (base {base.name}{'; ' + shown if shown else ''})"
        sc = scenario_from_dict(data, source=label)
        d = sc.to_dict()
        plant = plant_values(point)
        if plant:
            try:
                vary(sc.model.parameters, **plant)  # the parameter set's own range checks
            except ValueError as exc:
                raise _error(label, "plant", str(exc), plant, "values inside the set's ranges") from None
        ident = d if not plant else {"scenario": d, "plant": plant}
        key = hashlib.sha256(json.dumps(ident, sort_keys=True).encode()).hexdigest()
        return SampleTask(index=index, key=key, base=base.name, point=dict(point), scenario=d,
                          controller=sc.controller.type, plant=plant)

    def check_axes(self) -> None:
        """The cheap structural check of the whole design, without expanding it: with every other
        axis at its first value (a list's first, a range's low end), each value of each axis (each
        listed value; a range's two ends) on every base is validated as a sample scenario, so that
        a value no base can take (a pose outside a pool's walls, a fault after the end) is refused
        before anything runs. What depends on other combinations is checked as each sample is
        built (:meth:`tasks`)."""
        first = {a.name: (a.values[0] if a.values is not None else a.range[0]) for a in self.axes}
        checked: set[str] = set()
        for a in self.axes:
            ends = a.values if a.values is not None else a.range
            for v in dict.fromkeys(ends):
                point = dict(first, **{a.name: v})
                pj = point_json(point)
                if pj in checked:
                    continue
                checked.add(pj)
                for base in self.bases:
                    self._task(-1, base, point)


def apply_point(base: Scenario, point: dict, duration: float | None = None) -> dict:
    """The base scenario's dict with a design point's overrides (not yet validated)."""
    data = base.to_dict()
    if duration is not None:
        data["duration"] = duration
    if any(k in point for k in _FAULT_AXES):
        first = base.faults[0] if base.faults else None
        fin = point.get("fault_fin", first.fin if first else None)
        if fin == NO_FAULT or fin is None:
            data["faults"] = []
        else:
            kind = point.get("fault_kind", first.kind if first else "dead")
            f: dict[str, Any] = {"fin": fin, "kind": kind,
                                 "time": float(point.get("fault_time", first.time if first else 0.0))}
            if kind in EFFECTIVENESS_KINDS:
                eff = point.get("fault_effectiveness", first.effectiveness if first else None)
                if eff is not None:
                    f["effectiveness"] = float(eff)
            data["faults"] = [f]
    if "current_speed" in point or "current_direction_deg" in point:
        n, e, dn = base.water.current
        speed = float(point.get("current_speed", math.hypot(n, e)))
        direction = (math.radians(point["current_direction_deg"]) if "current_direction_deg" in point
                     else math.atan2(e, n))
        # + 0.0 turns -0.0 into 0.0: still water from every direction is one scenario
        data["water"] = dict(data["water"], current=[speed * math.cos(direction) + 0.0,
                                                     speed * math.sin(direction) + 0.0, dn])
    for k in _NOISE_AXES:
        if k in point:
            data["sensors"] = dict(data["sensors"], **{k: float(point[k])})
    for k in _SENSING_AXES:  # the estimator's and the camera's [sensors] fields
        if k in point:
            v = point[k]
            data["sensors"] = dict(data["sensors"], **{k: v if isinstance(v, str) else float(v)})
    if "camera_noise" in point:
        sens = dict(data["sensors"])
        sens["camera"] = dict(sens.get("camera") or {}, noise=float(point["camera_noise"]))
        data["sensors"] = sens
    if any(k in point for k in _INITIAL_AXES):
        from ucat_twin.plant.scene import POOL_START_NED

        eta = list(base.initial.eta) if base.initial.eta is not None else [float(v) for v in POOL_START_NED]
        for k, i in _INITIAL_AXES.items():
            if k in point:
                eta[i] = float(point[k])
        data["initial"] = {"eta": eta}
    if "seed" in point:
        data["seed"] = int(point["seed"])
    if law_takes_model(base.controller.type):  # the controller's model: only laws that take one
        if "nominal_model" in point:
            data["controller"]["nominal_model"] = point["nominal_model"]
        scale = {k[len(SCALE_PREFIX):]: float(v) for k, v in point.items() if k.startswith(SCALE_PREFIX)}
        if scale:
            data["controller"]["nominal_scale"] = dict(data["controller"].get("nominal_scale", {}), **scale)
    for k, v in point.items():
        if k.startswith(GAIN_PREFIX):  # [controller.LAW] GAIN.DOF, for the bases that run LAW
            law, g, dof = k[len(GAIN_PREFIX):].split(".")
            if base.controller.type == law:
                table = data["controller"].setdefault(law, {})
                table[g] = dict(table.get(g, {}), **{dof: float(v)})
    if PLANT_PREFIX + "net_buoyancy" in point:  # a scenario field: the twin takes it from [water]
        data["water"] = dict(data["water"], net_buoyancy=float(point[PLANT_PREFIX + "net_buoyancy"]))
    return data


def plant_values(point: dict) -> dict:
    """The uncertain plant values of a point that go to ``vary`` (net_buoyancy goes to [water])."""
    return {k[len(PLANT_PREFIX):]: float(v) for k, v in point.items()
            if k.startswith(PLANT_PREFIX) and k != PLANT_PREFIX + "net_buoyancy"}


# --------------------------------------------------------------------------- loading


def resolve_campaign_path(arg: str | os.PathLike) -> Path:
    """A campaign argument: a path, or the name of a file in scenarios/campaigns/."""
    p = Path(arg)
    if p.suffix == ".toml" or p.exists() or os.sep in str(arg):
        return p
    cand = CAMPAIGN_DIR / f"{arg}.toml"
    return cand if cand.exists() else p


def _resolve_base(file: str, folder: Path, entry: Any, fld: str) -> Path:
    allowed = "a scenario name (scenarios/NAME.toml), a path to a .toml file relative to the campaign, or 'paper'"
    if not isinstance(entry, str) or not entry.strip():
        raise _error(file, fld, "wrong type, expected a scenario name or path", entry, allowed)
    if entry.endswith(".toml") or "/" in entry or os.sep in entry:
        path = folder / entry
    else:
        path = SCENARIO_DIR / f"{entry}.toml"
    if not path.is_file():
        raise _error(file, fld, f"base scenario not found at {path}", entry, allowed)
    return path


def load_campaign(path: str | os.PathLike, samples: int | None = None) -> Campaign:
    """Load and validate a campaign file: its fields, its base scenarios, the design's size
    (computed from the axes, before anything is expanded), a structural check of every axis value
    (:meth:`Campaign.check_axes`) and every sample scenario that will run (all of them, or the
    ``samples`` of a quick look); raises CampaignError or ScenarioError (both ConfigError) with
    one line."""
    quick_look = samples  # (the name ``samples`` is the file's field below)
    p = Path(path)
    file = str(path)
    try:
        p.resolve()
    except (OSError, ValueError, RuntimeError) as exc:
        raise _error(file, "file", f"not a usable path ({exc})", file, "an existing .toml file") from None
    data = _inputs.read_toml(p, file, CampaignError, "campaign file", MAX_FILE_BYTES)
    file_hash = _inputs.content_digest(data)
    folder = p.resolve().parent

    for key in data:
        if key not in _TOP_KEYS:
            raise _error(file, _inputs.key_field("", key), "unknown key" + _inputs.suggest(key, _TOP_KEYS), key,
                         ", ".join(_TOP_KEYS))

    if "name" in data:
        name = _inputs.check_name(CampaignError, file, data["name"], "campaign name")
    else:
        name = _inputs.check_name(CampaignError, file, p.stem, "campaign name (the file's stem); set name")
    description = _inputs.check_description(CampaignError, file, data.get("description", ""))

    # base scenarios -----------------------------------------------------------------------------
    if "base" not in data:
        raise _error(file, "base", "missing required key", "nothing",
                     "a scenario name or path, a list of them, or 'paper'")
    base = data["base"]
    if base == "paper":
        entries = [(n, f"base ('paper': {n})") for n in PAPER_SCENARIOS]
    elif isinstance(base, str):
        entries = [(base, "base")]
    elif isinstance(base, list):
        if not base:
            raise _error(file, "base", "empty list", base, "at least one scenario")
        entries = [(b, f"base[{i}]") for i, b in enumerate(base)]
    else:
        raise _error(file, "base", "wrong type", base, "a scenario name or path, a list of them, or 'paper'")
    bases = []
    for entry, fld in entries:
        sc = load_scenario(_resolve_base(file, folder, entry, fld))
        if any(b.name == sc.name for b in bases):
            raise _error(file, fld, "duplicate base scenario", sc.name, "each base once")
        bases.append(sc)

    duration = None
    if "duration" in data:
        duration = data["duration"]
        if not _is_number(duration) or not 0 < float(duration) <= 3600.0:
            raise _error(file, "duration", "not a duration", duration, "a number in (0, 3600] s")
        duration = float(duration)

    sampling = data.get("sampling", "grid")
    if sampling not in SAMPLINGS:
        raise _error(file, "sampling", "unknown sampling", sampling, " | ".join(SAMPLINGS))
    samples = None
    if sampling in ("grid", "one_at_a_time"):
        if "samples" in data:
            raise _error(file, "samples", "only for sampling = 'sobol' or 'lhs' (a grid's size is the "
                         "product of its axes)", data["samples"], f"no samples key with sampling = {sampling!r}")
    else:
        if "samples" not in data:
            raise _error(file, "samples", f"required by sampling = {sampling!r}", "nothing",
                         f"an integer in [1, {MAX_SAMPLES}]")
        samples = data["samples"]
        if not _is_int(samples) or not 1 <= samples <= MAX_SAMPLES:
            raise _error(file, "samples", "not a sample count", samples, f"an integer in [1, {MAX_SAMPLES}]")
    seed = data.get("seed", 0)
    if not _is_int(seed) or not 0 <= seed <= SEED_MAX:
        raise _error(file, "seed", "not a seed", seed, f"an integer in [0, {SEED_MAX}]")

    # axes ---------------------------------------------------------------------------------------
    axes_tab = data.get("axes", {})
    if not isinstance(axes_tab, dict):
        raise _error(file, "axes", "wrong type, expected a table of [axes.NAME] tables", axes_tab,
                     ", ".join(AXES))
    axes = []
    for aname, table in axes_tab.items():
        if aname == "plant":
            axes.extend(_plant_axes(file, table, sampling, bases))
            continue
        if aname == "gain":
            axes.extend(_gain_axes(file, table, sampling, bases))
            continue
        if aname == "nominal_scale":
            axes.extend(_scale_axes(file, table, sampling, bases))
            continue
        if aname in _MODEL_AXES and not any(law_takes_model(b.controller.type) for b in bases):
            raise _error(file, f"axes.{aname}", "no base scenario runs a law that takes a model",
                         [b.name for b in bases], "at least one base with a model-based law (smc)")
        if aname not in AXES:
            import difflib

            hit = difflib.get_close_matches(str(aname), list(AXES), n=1, cutoff=0.6)
            hint = f"; did you mean {hit[0]!r}?" if hit else ""
            raise _error(file, f"axes.{aname}", "unknown axis" + hint, aname,
                         ", ".join(AXES) + ", plant.NAME, gain.LAW.GAIN.DOF, nominal_scale.AXIS")
        axes.append(_axis(file, aname, table, sampling))
    if sampling != "grid" and not axes:
        raise _error(file, "axes", f"sampling = {sampling!r} needs at least one axis", {}, ", ".join(AXES))

    # cross-field checks -------------------------------------------------------------------------
    names = {a.name for a in axes}
    for a in axes:
        if a.name == "fault_time":
            for b in bases:
                dur = duration if duration is not None else b.duration
                hi = max(a.values) if a.values is not None else a.range[1]
                if not hi < dur:
                    fld = f"axes.fault_time.{'values' if a.values is not None else 'range'}"
                    raise _error(file, fld, f"fault time outside the run of {b.name} (duration {dur:g} s)",
                                 hi, f"times in [0, {dur:g}) s")
        if a.name in _FAULT_AXES and "fault_fin" not in names:
            for b in bases:
                if not b.faults:
                    raise _error(file, f"axes.{a.name}", f"base scenario {b.name} has no fault to vary and "
                                 "the campaign has no fault_fin axis", b.name,
                                 "a fault_fin axis, or base scenarios with a fault")
    if "fault_effectiveness" in names:
        kinds = next((a.values for a in axes if a.name == "fault_kind"), None)
        partial = (any(k in EFFECTIVENESS_KINDS for k in kinds) if kinds is not None
                   else any(b.faults and b.faults[0].kind in EFFECTIVENESS_KINDS for b in bases))
        if not partial:
            raise _error(file, "axes.fault_effectiveness", "no sample has a partial fault to apply it to",
                         "fault_effectiveness", "a fault_kind axis with 'partial', or partial base faults")
    design_hash = _inputs.content_digest({"campaign": data, "bases": [b.to_dict() for b in bases]})
    camp = Campaign(name=name, description=description, source=p.resolve(), file_hash=file_hash,
                    bases=tuple(bases), duration=duration, sampling=sampling, samples=samples, seed=int(seed),
                    axes=tuple(axes), design_hash=design_hash)
    size = camp.design_size() * len(bases)
    if size > MAX_SAMPLES:  # computed, nothing expanded
        raise _error(file, "axes", "design too large (points x bases)", size, f"at most {MAX_SAMPLES} samples")
    camp.check_axes()
    camp.tasks(quick_look)  # every sample that will run validated as a scenario before anything is written
    return camp


def _plant_axes(file: str, table: Any, sampling: str, bases) -> list[Axis]:
    """[axes.plant.NAME] tables: one axis per uncertain value of the bases' parameter set."""
    sets = sorted({b.model.parameters for b in bases})
    if len(sets) != 1:
        raise _error(file, "axes.plant", "the base scenarios use different parameter sets", sets,
                     "bases with one [model] parameters set when the plant is varied")
    pset = parameter_set(sets[0])
    if not isinstance(table, dict) or not table:
        raise _error(file, "axes.plant", "expected [axes.plant.NAME] tables", table, ", ".join(pset.uncertain))
    out = []
    for k, sub in table.items():
        if k not in pset.uncertain:
            raise _error(file, f"axes.plant.{k}", f"unknown uncertain value of parameter set {pset.name!r}", k,
                         ", ".join(pset.uncertain))
        u = pset.uncertain[k]
        ad = AxisDef(PLANT_PREFIX + k, "float", u.unit, u.reason, u.low, u.high)
        if isinstance(sub, dict) and "scale" in sub:
            if "range" in sub or "values" in sub:
                raise _error(file, f"axes.plant.{k}", "give one of values, range and scale", sorted(sub),
                             "values = [...], range = [lo, hi] or 'documented', or scale = [lo, hi]")
            sc = sub["scale"]
            if not isinstance(sc, list) or len(sc) != 2 or not all(_is_number(v) and v > 0 for v in sc):
                raise _error(file, f"axes.plant.{k}.scale", "expected [lo, hi], two positive factors of the "
                             "nominal", sc, f"factors of the nominal {u.nominal:.6g} {u.unit} within "
                             f"[{u.low / u.nominal:.4g}, {u.high / u.nominal:.4g}]")
            sub = dict(sub, range=[float(sc[0]) * u.nominal, float(sc[1]) * u.nominal])
            del sub["scale"]
        elif isinstance(sub, dict) and sub.get("range") == "documented":
            sub = dict(sub, range=[u.low, u.high])
        out.append(_axis(file, PLANT_PREFIX + k, sub, sampling, ad, f"axes.plant.{k}"))
    return out


def _scale_axes(file: str, table: Any, sampling: str, bases) -> list[Axis]:
    """[axes.nominal_scale.AXIS] tables: factors on the controller's model (NominalScale)."""
    if not any(law_takes_model(b.controller.type) for b in bases):
        raise _error(file, "axes.nominal_scale", "no base scenario runs a law that takes a model",
                     [b.name for b in bases], "at least one base with a model-based law (smc)")
    if not isinstance(table, dict) or not table:
        raise _error(file, "axes.nominal_scale", "expected [axes.nominal_scale.AXIS] tables", table,
                     ", ".join(SCALE_AXES))
    out = []
    for k, sub in table.items():
        if k not in SCALE_AXES:
            raise _error(file, f"axes.nominal_scale.{k}", "unknown scale axis", k, ", ".join(SCALE_AXES))
        lo, hi, lo_open = scale_allowed(k)
        ad = AxisDef(SCALE_PREFIX + k, "float", "-", f"factor [controller] nominal_scale.{k} on the controller's "
                     "model", lo, hi, lo_open=lo_open)
        out.append(_axis(file, ad.name, sub, sampling, ad, f"axes.nominal_scale.{k}"))
    return out


def _gain_axes(file: str, table: Any, sampling: str, bases) -> list[Axis]:
    """[axes.gain.LAW.GAIN.DOF] tables: one axis per gain of a law's table (scenario [controller.LAW]);
    at least one base must run that law, and every base that runs it must control the DOF."""
    laws = ", ".join(GAIN_TABLES)
    if not isinstance(table, dict) or not table:
        raise _error(file, "axes.gain", "expected [axes.gain.LAW.GAIN.DOF] tables", table, f"LAW from {laws}")
    out = []
    for law, gains in table.items():
        if law not in GAIN_TABLES:
            raise _error(file, f"axes.gain.{law}", "unknown law with a gain table", law, laws)
        users = [b for b in bases if b.controller.type == law]
        if not users:
            raise _error(file, f"axes.gain.{law}", f"no base scenario runs controller type {law!r}",
                         [b.name for b in bases], f"at least one base with [controller] type = {law!r}")
        names = ", ".join(GAIN_TABLES[law])
        if not isinstance(gains, dict) or not gains:
            raise _error(file, f"axes.gain.{law}", "expected [axes.gain.LAW.GAIN.DOF] tables", gains, names)
        for g, dofs in gains.items():
            if g not in GAIN_TABLES[law]:
                raise _error(file, f"axes.gain.{law}.{g}", f"unknown gain of {law}", g, names)
            if not isinstance(dofs, dict) or not dofs:
                raise _error(file, f"axes.gain.{law}.{g}", "expected [axes.gain.LAW.GAIN.DOF] tables", dofs,
                             ", ".join(DOF_NAMES))
            for dof, sub in dofs.items():
                pre = f"axes.gain.{law}.{g}.{dof}"
                if dof not in DOF_NAMES:
                    raise _error(file, pre, "unknown degree of freedom", dof, ", ".join(DOF_NAMES))
                for b in users:
                    if dof not in b.controller.dofs:
                        raise _error(file, pre, f"base scenario {b.name} does not control {dof!r}",
                                     list(b.controller.dofs), "a DOF that every base of this law controls")
                ad = AxisDef(GAIN_PREFIX + f"{law}.{g}.{dof}", "float", gain_unit(g, dof),
                             f"[controller.{law}] {g}.{dof}: {GAIN_UNITS[g][2]} ({GAIN_ALLOWED})",
                             0.0, math.inf, lo_open=True, hi_open=True)
                out.append(_axis(file, ad.name, sub, sampling, ad, pre))
    return out


def _axis(file: str, aname: str, table: Any, sampling: str, ad: AxisDef | None = None,
          pre: str | None = None) -> Axis:
    ad = ad if ad is not None else AXES[aname]
    pre = pre or f"axes.{aname}"
    if not isinstance(table, dict):
        raise _error(file, pre, "wrong type, expected a table with values or range", table,
                     "values = [...] or range = [lo, hi]")
    for k in table:
        if k not in _AXIS_KEYS:
            raise _error(file, f"{pre}.{k}", "unknown key", k, ", ".join(_AXIS_KEYS))
    if ("values" in table) == ("range" in table):
        raise _error(file, pre, "give exactly one of values and range", sorted(table),
                     "values = [...] or range = [lo, hi]")
    if "values" in table:
        vals = table["values"]
        if "steps" in table:
            raise _error(file, f"{pre}.steps", "only with range", table["steps"], "steps with range = [lo, hi]")
        if not isinstance(vals, list):
            raise _error(file, f"{pre}.values", "wrong type, expected a list", vals, ad.allowed())
        if not vals:
            raise _error(file, f"{pre}.values", "empty list of values", vals, "at least one value, each " + ad.allowed())
        out = []
        for i, v in enumerate(vals):
            out.append(_value(file, f"{pre}.values[{i}]", ad, v))
        if len(set(out)) != len(out):
            raise _error(file, f"{pre}.values", "duplicate values", vals, "distinct values")
        return Axis(aname, values=tuple(out), adef=None if aname in AXES else ad)
    if ad.kind == "choice":
        raise _error(file, f"{pre}.range", "a choice axis takes values, not a range", table["range"],
                     f"values = [...] from {ad.allowed()}")
    rng = table["range"]
    if not isinstance(rng, list) or len(rng) != 2 or not all(_is_number(v) for v in rng):
        raise _error(file, f"{pre}.range", "expected [lo, hi], two finite numbers", rng, ad.allowed())
    lo, hi = (_value(file, f"{pre}.range[{i}]", ad, v) for i, v in enumerate(rng))
    if not lo < hi:
        raise _error(file, f"{pre}.range", "empty range (lo must be below hi)", rng, "[lo, hi] with lo < hi")
    steps = None
    if sampling == "grid":
        if ad.kind == "int":
            if "steps" in table:
                raise _error(file, f"{pre}.steps", "an integer range on a grid takes every integer in it",
                             table["steps"], "no steps for an integer axis")
            if hi - lo + 1 > MAX_STEPS:
                raise _error(file, f"{pre}.range", "too many integers for a grid", rng,
                             f"at most {MAX_STEPS} integers")
        else:
            if "steps" not in table:
                raise _error(file, f"{pre}.steps", "required by range with sampling = 'grid'", "nothing",
                             f"an integer in [2, {MAX_STEPS}]")
            steps = table["steps"]
            if not _is_int(steps) or not 2 <= steps <= MAX_STEPS:
                raise _error(file, f"{pre}.steps", "not a step count", steps, f"an integer in [2, {MAX_STEPS}]")
    elif "steps" in table:
        raise _error(file, f"{pre}.steps", f"only with sampling = 'grid' (sampling is {sampling!r})",
                     table["steps"], "no steps with sobol or lhs")
    return Axis(aname, range=(lo, hi), steps=steps, adef=None if aname in AXES else ad)


def _value(file: str, fld: str, ad: AxisDef, v: Any):
    if ad.kind == "choice":
        if not isinstance(v, str) or v not in ad.choices:
            raise _error(file, fld, f"not a valid {ad.name} value", v, ad.allowed())
        return v
    if ad.kind == "int":
        if not _is_int(v):
            raise _error(file, fld, "wrong type, expected an integer", v, ad.allowed())
        if not ad.inside(v):
            raise _error(file, fld, "outside the axis's allowed values", v, ad.allowed())
        return int(v)
    if not _is_number(v):
        raise _error(file, fld, "wrong type, expected a finite number", v, ad.allowed())
    if not ad.inside(float(v)):
        raise _error(file, fld, "outside the axis's allowed values", v, ad.allowed())
    return float(v)


def point_json(point: dict) -> str:
    """The canonical JSON of a design point (sorted keys)."""
    return json.dumps(point, sort_keys=True)


__all__ = ["AXES", "Axis", "AxisDef", "CAMPAIGN_DIR", "Campaign", "CampaignError", "GAIN_PREFIX", "SCALE_PREFIX",
           "NO_FAULT", "SAMPLINGS", "SampleTask", "apply_point", "load_campaign", "point_json", "resolve_campaign_path"]
