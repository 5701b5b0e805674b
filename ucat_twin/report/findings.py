"""The paper's five findings (Sec. 4.2), evaluated on any set of runs' metrics.

:func:`findings_from_metrics` takes the metrics of the paper's ten runs (``metrics.json`` dicts,
as :func:`ucat_twin.sim.metrics.compute_metrics` makes them, keyed by run name ``nominal_pid``,
..., ``fr_smc``; any subset) and returns, per finding, whether it holds (True / False, None when a
run it needs is missing or cannot decide it), the numbers behind it and a one-line explanation.
A campaign calls it once per seed or parameter set; the report calls it on its runs."""

from __future__ import annotations

import math
from pathlib import Path
from typing import Callable, Iterable, Mapping, Sequence

import numpy as np

from ucat_twin.core.errors import ConfigError
from ucat_twin.report.paper import CONTROLLERS, LAP_DURATION_S, SCENARIO_SHORT, SCENARIOS
from ucat_twin.report.runs import Run, load_runs, num, rms_of
from ucat_twin.report.schema import FINDINGS_FIELDS, check_metrics

NOMINAL_RMS_POSITION_MAX: float = 0.10
"""m, the 3-D position RMS below which a nominal run "tracks well" (finding 1). Justification:
0.10 m is 18 % of the hull's length (0.56 m, HullParams.size) and 13 % of the ellipse's smaller
half-axis (L_y = 0.75 m, Table 3): the robot stays well inside its own footprint of the path.
At the reference's speed (0.045 to 0.072 m/s, L omega of Table 3) it is a lag of 1.4 to 2.2 s on a
104.7 s lap, the "lags slightly behind ... catches up" the paper describes for Fig. 11."""

RL_HEADING_RATIO_MIN: float = 2.0
"""-, finding 5 ("the RL fault hurts PID's heading badly"): PID's heading RMS with RL failed must be
at least this many times its nominal heading RMS (and above SMC's with RL failed). "Badly" read
as "at least doubled" (Sec. 4.2: with RL failed, PID's tracking "declines significantly" in all
degrees of freedom, the RL fin being the one that turns the robot on this clockwise ellipse)."""

FINDING_IDS: tuple[str, ...] = ("nominal_tracking", "smc_better_under_faults", "fr_hardest_for_pid",
                                "fl_degrades_x", "rl_hurts_pid_heading")
"""The five findings, in the paper's order."""

_FAULT_SCENARIOS = [s for s in SCENARIOS if s != "nominal"]


# -- helpers --------------------------------------------------------------------------------------
def _score(m: dict | None, key: str) -> float:
    """An RMS for comparisons: a run that stopped early counts as infinitely bad."""
    if m is None:
        return float("nan")
    if not m.get("complete", False):
        return float("inf")
    return rms_of(m, key)


def _lap_note(ms: dict[str, dict]) -> tuple[bool, str]:
    short = [n for n, m in ms.items()
             if num(m.get("duration_requested_s", m.get("duration_s"))) < LAP_DURATION_S - 0.05]
    if short:
        return False, f" (note: {', '.join(short)} shorter than one {LAP_DURATION_S:.2f} s lap)"
    return True, ""


def _stopped_note(ms: dict[str, dict]) -> str:
    stopped = [n for n, m in ms.items() if not m.get("complete", False)]
    return f" ({', '.join(stopped)} stopped early: counted as worst)" if stopped else ""


def _f(v: float, unit: str = "m") -> str:
    if v == float("inf"):
        return "stopped early"
    return "nan" if not np.isfinite(v) else f"{v:.3f} {unit}"


def _rms_numbers(key: str, suffix: str) -> Callable[[dict[str, dict]], dict]:
    """Numbers of a finding: each given run's RMS of ``key``, as ``<run>_<suffix>``."""
    return lambda ms: {f"{n}_{suffix}": rms_of(m, key) for n, m in ms.items()}


Evaluation = tuple[bool | None, dict, str]  # holds, numbers, explanation (without the lap note)


def _finding(fid: str, claim: str, names: Sequence[str], metrics: Mapping[str, dict],
             evaluate: Callable[[dict[str, dict]], Evaluation],
             partial_numbers: Callable[[dict[str, dict]], dict] = lambda ms: {}) -> dict:
    """One finding on the runs ``names``: not evaluated (holds None, "not run: ...", the
    ``partial_numbers`` of the runs there are) when any of them is missing from ``metrics``; else
    ``evaluate`` on their metrics, with ``full_lap`` and the short-run note added."""
    present = {n: metrics[n] for n in names if n in metrics}
    missing = [n for n in names if n not in metrics]
    if missing:
        holds, numbers, explanation = None, partial_numbers(present), f"not run: {', '.join(missing)}"
    else:
        holds, numbers, explanation = evaluate(present)
        numbers["full_lap"], lap = _lap_note(present)
        explanation += lap
    return {"id": fid, "claim": claim, "holds": holds, "numbers": numbers, "explanation": explanation,
            "runs": list(names)}


# -- the five findings ----------------------------------------------------------------------------
def _nominal_tracking(metrics: Mapping[str, dict], threshold: float) -> dict:
    """1. Both controllers track well in the nominal case."""
    names = ["nominal_pid", "nominal_smc"]

    def evaluate(ms):
        vals = {n: _score(ms[n], "position") for n in names}
        nums = {"threshold_m": threshold, **{f"{n}_rms_position_m": rms_of(ms[n], "position") for n in names}}
        holds = all(v < threshold for v in vals.values())
        expl = (f"position RMS PID {_f(vals['nominal_pid'])}, SMC {_f(vals['nominal_smc'])}; "
                + ("both" if holds else "not both") + f" below {threshold:.2f} m")
        return holds, nums, expl

    return _finding("nominal_tracking", "Both controllers track the ellipse well in the nominal case.", names,
                    metrics, evaluate, lambda ms: {"threshold_m": threshold})


def _smc_better_under_faults(metrics: Mapping[str, dict]) -> dict:
    """2. SMC tracks better than PID under every fault."""
    names = [f"{s}_{c}" for s in _FAULT_SCENARIOS for c in CONTROLLERS]

    def evaluate(ms):
        nums = _rms_numbers("position", "rms_position_m")(ms)
        worse = []
        for s in _FAULT_SCENARIOS:
            p, q = _score(ms[f"{s}_pid"], "position"), _score(ms[f"{s}_smc"], "position")
            nums[f"{s}_smc_minus_pid_m"] = q - p if np.isfinite(p) and np.isfinite(q) else None
            if not q < p:
                worse.append(f"{SCENARIO_SHORT[s]} (SMC {_f(q)} vs PID {_f(p)})")
        if not worse:
            expl = "SMC below PID in all four: " + ", ".join(
                f"{SCENARIO_SHORT[s]} {_f(_score(ms[f'{s}_smc'], 'position'))} "
                f"vs {_f(_score(ms[f'{s}_pid'], 'position'))}" for s in _FAULT_SCENARIOS)
        else:
            expl = "SMC not better in " + "; ".join(worse)
        return not worse, nums, expl + _stopped_note(ms)

    return _finding("smc_better_under_faults",
                    "SMC tracks better than PID (lower 3-D position RMS) under every single-fin fault.", names,
                    metrics, evaluate, _rms_numbers("position", "rms_position_m"))


def _fr_hardest_for_pid(metrics: Mapping[str, dict]) -> dict:
    """3. The FR fault is the hardest for PID."""
    names = [f"{s}_pid" for s in SCENARIOS]

    def evaluate(ms):
        nums = _rms_numbers("position", "rms_position_m")(ms)
        vals = {s: _score(ms[f"{s}_pid"], "position") for s in SCENARIOS}
        fr = vals["fr"]
        others = {s: v for s, v in vals.items() if s != "fr"}
        holds = all(fr > v for v in others.values())
        worst_other = max(others, key=lambda s: (others[s], s))
        nums["hardest"] = max(vals, key=lambda s: (vals[s], s == "fr"))
        expl = (f"PID position RMS with FR failed {_f(fr)}; next worst {SCENARIO_SHORT[worst_other]} "
                f"{_f(others[worst_other])}" + ("" if holds else f"; hardest is {SCENARIO_SHORT[nums['hardest']]}")
                + _stopped_note(ms))
        return holds, nums, expl

    return _finding("fr_hardest_for_pid",
                    "The FR fault is the hardest case for PID (largest 3-D position RMS of its five runs).", names,
                    metrics, evaluate, _rms_numbers("position", "rms_position_m"))


def _fl_degrades_x(metrics: Mapping[str, dict]) -> dict:
    """4. The FL fault mainly degrades x (the paper says it of the PID runs, Fig. 10)."""
    names = ["nominal_pid", "fl_pid"]

    def evaluate(ms):
        nums, deltas = {}, {}
        for ctrl in CONTROLLERS:  # SMC's changes are reported too, where both its runs are there
            a, b = metrics.get(f"nominal_{ctrl}"), metrics.get(f"fl_{ctrl}")
            if a is None or b is None:
                continue
            for k in ("x", "y", "z"):
                d = rms_of(b, k) - rms_of(a, k)
                nums[f"{ctrl}_delta_rms_{k}_m"] = d
                if ctrl == "pid":
                    deltas[k] = d
        stopped = [n for n in names if not ms[n].get("complete", False)]
        if stopped:
            return None, nums, f"cannot compare: {', '.join(stopped)} stopped early"
        dx, dy, dz = deltas["x"], deltas["y"], deltas["z"]
        holds = bool(dx > 0 and dx > dy and dx > dz)
        expl = (f"PID RMS change FL - nominal: x {dx:+.3f} m, y {dy:+.3f} m, z {dz:+.3f} m; "
                + ("x grows most" if holds else "x does not grow most"))
        return holds, nums, expl

    return _finding("fl_degrades_x",
                    "The FL fault mainly degrades x: with PID, x's RMS grows more than y's and z's over nominal.",
                    names, metrics, evaluate)


def _rl_hurts_pid_heading(metrics: Mapping[str, dict], ratio_min: float) -> dict:
    """5. The RL fault hurts PID's heading badly."""
    names = ["nominal_pid", "rl_pid", "rl_smc"]

    def evaluate(ms):
        nums = _rms_numbers("psi", "rms_psi_rad")(ms)
        nom, rl, smc = (_score(ms[n], "psi") for n in names)
        ratio = rl / nom if nom > 0 else float("inf")
        nums["ratio_to_nominal"] = ratio if np.isfinite(ratio) else None
        nums["ratio_min"] = ratio_min
        holds = bool(ratio >= ratio_min and rl > smc)
        expl = (f"PID psi RMS with RL failed {_f(rl, 'rad')} = {ratio:.1f} x nominal {_f(nom, 'rad')}; "
                f"SMC with RL failed {_f(smc, 'rad')}" + _stopped_note(ms))
        return holds, nums, expl

    claim = (f"The RL fault hurts PID's heading badly: psi RMS at least {ratio_min:g} x nominal PID's "
             "and above SMC's with RL failed.")
    return _finding("rl_hurts_pid_heading", claim, names, metrics, evaluate, _rms_numbers("psi", "rms_psi_rad"))


# -- public ---------------------------------------------------------------------------------------
def findings_from_metrics(metrics: Mapping[str, dict], *, nominal_threshold: float = NOMINAL_RMS_POSITION_MAX,
                          heading_ratio: float = RL_HEADING_RATIO_MIN) -> list[dict]:
    """The paper's five findings (Sec. 4.2, :data:`FINDING_IDS`) evaluated on runs' metrics, keyed
    by run name ("nominal_pid", ..., "fr_smc"; other names are ignored). Each result: id, claim,
    holds (True/False, None when a run it needs is missing or cannot decide it), numbers (m, rad),
    explanation (one line), runs. ConfigError for a bad threshold, or a metrics dict whose fields
    the findings read (:data:`~ucat_twin.report.schema.FINDINGS_FIELDS`) break the schema."""
    if not (isinstance(nominal_threshold, (int, float)) and 0 < nominal_threshold < float("inf")):
        raise ConfigError(f"nominal_threshold: {nominal_threshold!r}; allowed: a number > 0 (m)")
    if not (isinstance(heading_ratio, (int, float)) and 1 <= heading_ratio < float("inf")):
        raise ConfigError(f"heading_ratio: {heading_ratio!r}; allowed: a number >= 1")
    if not isinstance(metrics, Mapping):
        raise ConfigError(f"metrics: got {type(metrics).__name__}; allowed: a mapping run name -> metrics dict")
    for name, m in metrics.items():
        check_metrics(m, f"metrics of {name!r}", FINDINGS_FIELDS)
    return [
        _nominal_tracking(metrics, nominal_threshold),
        _smc_better_under_faults(metrics),
        _fr_hardest_for_pid(metrics),
        _fl_degrades_x(metrics),
        _rl_hurts_pid_heading(metrics, heading_ratio),
    ]


def findings_of_runs(runs: Sequence[Run], **kwargs) -> list[dict]:
    """:func:`findings_from_metrics` of loaded runs (the paper's ten among them)."""
    return findings_from_metrics({r.name: r.metrics for r in runs if r.slot is not None}, **kwargs)


def findings(run_dirs: Iterable[str | Path], **kwargs) -> list[dict]:
    """The paper's five findings on the runs in ``run_dirs`` (see :func:`findings_from_metrics`);
    reads only metrics.json (but checks each folder holds log.csv too)."""
    return findings_of_runs(load_runs(run_dirs, with_log=False), **kwargs)


def findings_markdown(found: Sequence[dict]) -> str:
    """The findings as a Markdown list: claim, verdict (reproduced / not reproduced / not evaluated)
    and the one-line explanation with its numbers."""
    verdict = {True: "**reproduced**", False: "**not reproduced**", None: "*not evaluated*"}
    lines = [f"{i}. {f['claim']} {verdict[f['holds']]}: {f['explanation']}." for i, f in enumerate(found, 1)]
    return "\n".join(lines) + "\n"


def findings_jsonable(obj):
    """``obj`` (findings) with non-finite floats as None and numpy scalars as Python ones, for JSON."""
    if isinstance(obj, dict):
        return {k: findings_jsonable(v) for k, v in obj.items()}
    if isinstance(obj, (list, tuple)):
        return [findings_jsonable(v) for v in obj]
    if isinstance(obj, float) and not math.isfinite(obj):
        return None
    if isinstance(obj, np.generic):
        return findings_jsonable(obj.item())
    return obj


__all__ = ["FINDING_IDS", "NOMINAL_RMS_POSITION_MAX", "RL_HEADING_RATIO_MIN", "findings", "findings_from_metrics",
           "findings_jsonable", "findings_markdown", "findings_of_runs"]
