"""What the report accepts in a run folder: a schema for ``metrics.json`` (every field the report
reads, with its type and range) and the checks on ``log.csv`` (its columns, numbers, and finite,
bounded values in every column a figure plots).

``ucat-twin report`` checks every run folder with these before it writes anything, so a bad
folder gives one line (``run folder 'DIR': FILE: FIELD: got VALUE; allowed: ...``) and no figure
or table. Fields of metrics.json the report does not read are not checked.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any, Callable, Mapping, Sequence

import numpy as np

from ucat_twin.core.constants import FAULT_KINDS
from ucat_twin.core.errors import ConfigError
from ucat_twin.core.params import FIN_NAMES
from ucat_twin.sim.runlog import COLUMNS

VALUE_MAX: float = 1e10
"""Largest magnitude accepted in a plotted log column or a metrics number (m, rad, s, N).
MuJoCo's own bound on a state value (mjMAXVAL = 1e10): beyond it MuJoCo declares the state bad and
resets it, so no real run logs more; larger finite values (1e308) overflow the figures' axes."""


# -- field specifications -------------------------------------------------------------------------
@dataclass(frozen=True)
class Spec:
    """One field: ``check(value) -> bool`` and the words for what is allowed."""

    check: Callable[[Any], bool]
    allowed: str


def _is_number(v) -> bool:
    return isinstance(v, (int, float)) and not isinstance(v, bool)


def number(lo: float, hi: float, *, nan: bool = False, null: bool = False, unit: str = "") -> Spec:
    """A JSON number in [lo, hi] (NaN too if ``nan``, null if ``null``)."""

    def check(v) -> bool:
        if v is None:
            return null
        if not _is_number(v):
            return False
        if isinstance(v, float) and math.isnan(v):
            return nan
        return lo <= v <= hi

    extra = "".join([", NaN (no data)" if nan else "", " or null" if null else ""])
    return Spec(check, f"a number in [{lo:g}, {hi:g}]{(' ' + unit) if unit else ''}{extra}")


def string(*, nonempty: bool = False, null: bool = False) -> Spec:
    def check(v) -> bool:
        if v is None:
            return null
        return isinstance(v, str) and (bool(v) or not nonempty)

    return Spec(check, ("a non-empty string" if nonempty else "a string") + (" or null" if null else ""))


def one_of(values: Sequence[str]) -> Spec:
    return Spec(lambda v: isinstance(v, str) and v in values, "one of " + ", ".join(values))


def _numbers_in(v, depth: int) -> bool:
    """An object nested ``depth`` deep whose leaves are numbers within +-VALUE_MAX, NaN or null."""
    if not isinstance(v, dict):
        return False
    if depth > 1:
        return all(_numbers_in(x, depth - 1) for x in v.values())
    return all(x is None or (_is_number(x) and (math.isnan(x) or abs(x) <= VALUE_MAX)) for x in v.values())


BOOLEAN = Spec(lambda v: isinstance(v, bool), "true or false")

_RMS = number(0.0, VALUE_MAX, nan=True, null=True, unit="(m or rad)")
_TIME = number(0.0, VALUE_MAX, unit="s")

#: metrics.json: field -> (spec, required). Nested objects are checked by :data:`RMS_FIELDS`,
#: :data:`FAULT_FIELDS` and the ``detected`` rule.
METRICS_FIELDS: dict[str, tuple[Spec, bool]] = {
    "scenario": (string(nonempty=True), True),
    "controller": (string(), True),
    "faults": (Spec(lambda v: isinstance(v, list), "a list of faults ({fin, kind, time, effectiveness})"), True),
    "complete": (BOOLEAN, True),
    "duration_s": (_TIME, True),
    "duration_requested_s": (_TIME, True),
    "rms": (Spec(lambda v: isinstance(v, dict), "an object {x, y, z, psi} of RMS errors"), True),
    "rms_position": (_RMS, True),
    "saturation_fraction": (number(0.0, 1.0, nan=True, null=True), False),
    "detected": (Spec(lambda v: isinstance(v, dict), "an object fin -> detection time (s)"), False),
    "error_time_s": (number(0.0, VALUE_MAX, null=True, unit="s"), False),
    "error_quantity": (string(null=True), False),
    "mean_error": (Spec(lambda v: _numbers_in(v, 1), "an object {x, y, z, psi} of numbers (m, rad) or null"), False),
    "command_tv_per_s": (Spec(lambda v: _numbers_in(v, 2), "an object {zero_direction, amplitude} of objects fin -> "
                                                           "number (rad/s) or null"), False),
    "zero_direction_near_pi_fraction": (Spec(lambda v: _numbers_in(v, 1), "an object fin -> number or null"), False),
    "zero_direction_sign_changes_per_s": (Spec(lambda v: _numbers_in(v, 1), "an object fin -> number (1/s) or null"),
                                          False),
}
RMS_FIELDS: dict[str, Spec] = {k: _RMS for k in ("x", "y", "z", "psi")}
FAULT_FIELDS: dict[str, tuple[Spec, bool]] = {
    "fin": (one_of(FIN_NAMES), True),
    "kind": (one_of(FAULT_KINDS), True),
    "time": (_TIME, True),
    "effectiveness": (number(0.0, 1.0, null=True), False),
}
#: The metrics fields the paper's claims read (:mod:`ucat_twin.report.claims`; ``faults`` only where
#: present, for the healthy fins); the last four are optional (metrics of an older version lack
#: them: the claims that need them are not evaluated).
FINDINGS_FIELDS: tuple[str, ...] = ("complete", "duration_s", "duration_requested_s", "rms", "rms_position",
                                    "mean_error", "command_tv_per_s", "zero_direction_near_pi_fraction",
                                    "zero_direction_sign_changes_per_s")


def _shown(v) -> str:
    """A value for an error line: repr (escapes control characters), cut to 60 characters."""
    text = repr(v)
    return text if len(text) <= 60 else text[:57] + "..."


def _type_name(v) -> str:
    return {dict: "object", list: "list", str: "string", bool: "boolean", type(None): "null",
            int: "number", float: "number"}.get(type(v), type(v).__name__)


def _check(where: str, field: str, value, spec: Spec) -> None:
    if not spec.check(value):
        raise ConfigError(f"{where}: {field}: got {_shown(value)} ({_type_name(value)}); allowed: {spec.allowed}")


def check_metrics(metrics, where: str, fields: Sequence[str] | None = None) -> dict:
    """Check a metrics dict against :data:`METRICS_FIELDS` (only ``fields`` if given); returns it.
    ConfigError ``WHERE: FIELD: got VALUE (TYPE); allowed: ...`` for the first field that fails."""
    if not isinstance(metrics, Mapping):
        raise ConfigError(f"{where}: holds {_type_name(metrics)} {_shown(metrics)}, expected an object")
    for name in (fields if fields is not None else METRICS_FIELDS):
        spec, required = METRICS_FIELDS[name]
        if name not in metrics:
            if required:
                raise ConfigError(f"{where}: {name}: missing; allowed: {spec.allowed}")
            continue
        value = metrics[name]
        _check(where, name, value, spec)
        if name == "rms":
            for k, sub in RMS_FIELDS.items():
                if k not in value:
                    raise ConfigError(f"{where}: rms.{k}: missing; allowed: {sub.allowed}")
                _check(where, f"rms.{k}", value[k], sub)
        elif name == "faults":
            for i, fault in enumerate(value):
                if not isinstance(fault, dict):
                    raise ConfigError(f"{where}: faults[{i}]: got {_shown(fault)} ({_type_name(fault)}); "
                                      "allowed: an object {fin, kind, time, effectiveness}")
                for k, (sub, req) in FAULT_FIELDS.items():
                    if k not in fault:
                        if req:
                            raise ConfigError(f"{where}: faults[{i}].{k}: missing; allowed: {sub.allowed}")
                        continue
                    _check(where, f"faults[{i}].{k}", fault[k], sub)
        elif name == "detected":
            for fin, t in value.items():
                _check(where, f"detected key {fin!r}", fin, one_of(FIN_NAMES))
                _check(where, f"detected.{fin}", t, _TIME)
    return metrics


# -- log.csv ---------------------------------------------------------------------------------------
PLOTTED_COLUMNS: tuple[str, ...] = tuple(
    ["t", "x", "y", "z", "psi", "x_d", "y_d", "z_d", "psi_d"]
    + [f"{p}_{f}" for p in ("A_cmd", "phi_cmd", "A_real", "phi_real") for f in FIN_NAMES]
)
"""The log.csv columns the figures draw: time, position and heading with their references, and
each fin's commanded and realised amplitude and zero-direction."""


def check_log_header(header: list[str], where: str) -> None:
    """The header must be the run log's columns (:data:`ucat_twin.sim.runlog.COLUMNS`), in order."""
    if header == COLUMNS:
        return
    missing = [c for c in COLUMNS if c not in header]
    extra = [c for c in header if c not in COLUMNS]
    if missing:
        what = f"column {missing[0]!r} missing" + (f" (and {len(missing) - 1} more)" if len(missing) > 1 else "")
    elif extra:
        what = f"unknown column {_shown(extra[0])}"
    elif len(header) != len(set(header)):
        what = "a column appears twice"
    else:
        what = "columns in another order"
    raise ConfigError(f"{where}: {what}; allowed: the {len(COLUMNS)} run-log columns "
                      f"{', '.join(COLUMNS[:3])}, ..., {COLUMNS[-1]} in that order (written by 'ucat-twin run')")


def check_log_values(data: np.ndarray, where: str, *, complete: bool) -> None:
    """Every plotted column finite and within +-VALUE_MAX in every row. The one exception: in a
    run that stopped early (``complete`` false) the last row, logged at the tick where the
    simulation diverged, may hold NaN or infinity (never a huge finite value); time never."""
    for name in PLOTTED_COLUMNS:
        col = data[:, COLUMNS.index(name)]
        finite = np.isfinite(col)
        bad = ~finite | (np.abs(np.where(finite, col, 0.0)) > VALUE_MAX)
        if not complete and name != "t" and len(col) and not finite[-1]:
            bad[-1] = False
        if np.any(bad):
            row = int(np.flatnonzero(bad)[0])
            raise ConfigError(
                f"{where}: column {name!r}: got {float(col[row])!r} in data row {row + 1}; allowed: finite numbers "
                f"within +-{VALUE_MAX:g} (NaN or infinity only in the last row of a run that stopped early)")


__all__ = ["BOOLEAN", "FAULT_FIELDS", "FINDINGS_FIELDS", "METRICS_FIELDS", "PLOTTED_COLUMNS", "RMS_FIELDS",
           "Spec", "VALUE_MAX", "check_log_header", "check_log_values", "check_metrics", "number", "one_of",
           "string"]
