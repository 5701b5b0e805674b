"""The RMS table: one row per run (the paper's ten first, in Fig. 10's order, then the others by
name), as CSV (exact floats) and as Markdown (rounded)."""

from __future__ import annotations

import csv
import io as _io
from typing import Sequence

import numpy as np

from ucat_twin.report.paper import CONTROLLER_LABELS, CONTROLLERS, SCENARIO_SHORT, SCENARIOS
from ucat_twin.report.runs import Run, faults_text, num, other_runs, paper_slots

TABLE_COLUMNS: tuple[str, ...] = (
    "run", "scenario", "controller", "faults", "rms_x_m", "rms_y_m", "rms_z_m", "rms_psi_rad",
    "rms_position_m", "saturation_fraction", "duration_s", "detected", "complete",
)


def _ordered(runs: Sequence[Run]) -> list[Run]:
    slots = paper_slots(runs)
    paper = [slots[(s, c)] for s in SCENARIOS for c in CONTROLLERS if (s, c) in slots]
    return paper + other_runs(runs)


def table_rows(runs: Sequence[Run]) -> list[dict]:
    """One dict per run (TABLE_COLUMNS), the paper's ten first in Fig. 10's order, then the others
    by name. Numbers are the metrics' own floats (None where the metrics have none)."""
    rows = []
    for r in _ordered(runs):
        m = r.metrics
        rms = m.get("rms") or {}
        det = m.get("detected") or {}
        rows.append({
            "run": r.name,
            "scenario": SCENARIO_SHORT[r.slot[0]] if r.slot else "other",
            "controller": r.controller,
            "faults": faults_text(r.faults),
            "rms_x_m": rms.get("x"),
            "rms_y_m": rms.get("y"),
            "rms_z_m": rms.get("z"),
            "rms_psi_rad": rms.get("psi"),
            "rms_position_m": m.get("rms_position"),
            "saturation_fraction": m.get("saturation_fraction"),
            "duration_s": m.get("duration_s"),
            "detected": ", ".join(f"{k} at {num(v):g} s" for k, v in sorted(det.items())) if det else "",
            "complete": bool(m.get("complete", False)),
        })
    return rows


def _csv_cell(v) -> str:
    if v is None:
        return ""
    if isinstance(v, bool):
        return "true" if v else "false"
    if isinstance(v, float):
        return repr(v)  # round-trips exactly
    return str(v)


def table_csv(rows: Sequence[dict]) -> str:
    buf = _io.StringIO()
    w = csv.writer(buf, lineterminator="\n")
    w.writerow(TABLE_COLUMNS)
    for row in rows:
        w.writerow([_csv_cell(row[c]) for c in TABLE_COLUMNS])
    return buf.getvalue()


def _md_num(v, digits: int) -> str:
    f = num(v)
    return "-" if not np.isfinite(f) else f"{f:.{digits}f}"


def table_markdown(rows: Sequence[dict]) -> str:
    """The RMS table as Markdown: m and rad to 4 decimals, saturation in percent."""
    head = ("| run | scenario | controller | faults | RMS x [m] | RMS y [m] | RMS z [m] | RMS psi [rad] "
            "| RMS position [m] | saturated [%] | duration [s] | complete |")
    lines = [head, "|" + "---|" * 4 + "---:|" * 8]
    for r in rows:
        sat = num(r["saturation_fraction"])
        cells = [
            r["run"], r["scenario"], CONTROLLER_LABELS.get(r["controller"], r["controller"]), r["faults"],
            _md_num(r["rms_x_m"], 4), _md_num(r["rms_y_m"], 4), _md_num(r["rms_z_m"], 4),
            _md_num(r["rms_psi_rad"], 4), _md_num(r["rms_position_m"], 4),
            "-" if not np.isfinite(sat) else f"{100 * sat:.1f}", _md_num(r["duration_s"], 2),
            "yes" if r["complete"] else "**no**",
        ]
        lines.append("| " + " | ".join(str(c).replace("|", "/") for c in cells) + " |")
    return "\n".join(lines) + "\n"


__all__ = ["TABLE_COLUMNS", "table_csv", "table_markdown", "table_rows"]
