"""The whole report of a set of finished run folders: check every folder, then write.

Files written by :func:`make_report` (each atomically, see :mod:`ucat_twin.report.output`):

- ``fig6_paths_pid.png`` / ``fig7_paths_smc.png``: per scenario (nominal, RR, RL, FL, FR) the x-y
  path against the reference, z and psi against time with their references (paper Figs. 6-7);
- ``fig8_fins_pid.png`` / ``fig9_fins_smc.png``: per scenario each fin's zero-direction and
  amplitude, commanded (after the Eq. 33-34 filters) and realised, the failed fin marked
  (Figs. 8-9);
- ``fig10_rms.png``: RMS of x, y, z, psi and of the 3-D position, PID against SMC (Fig. 10);
- ``fig11_xy_errors.png``: x and y tracking errors against time, PID against SMC (Fig. 11);
- ``saturation.png``: fraction of control ticks with a saturated allocation, per run;
- ``run_<name>.png``: one figure per run that is not one of the paper's ten;
- ``rms_table.md`` / ``rms_table.csv``: one row per run;
- ``findings.json`` / ``findings.md``: the paper's claims (``ucat_twin/report/claims.toml``) scored on
  the runs: every result with its numbers / every claim in full (quotation, reading, verdict);
- ``claims.md``: the verdict table and the band table, for the documentation to include.
"""

from __future__ import annotations

import json
from pathlib import Path
from typing import Sequence

from ucat_twin.report.figures import figure_names, write_figure
from ucat_twin.report.claims import claims_markdown, findings_markdown, results_jsonable
from ucat_twin.report.findings import claims_of_runs, findings_jsonable
from ucat_twin.core import signals
from ucat_twin.report.output import write_text
from ucat_twin.report.runs import Run, load_runs
from ucat_twin.report.tables import table_csv, table_markdown, table_rows


def make_report(run_dirs: Sequence[str | Path], out_dir: str | Path) -> list[Path]:
    """Write the figures, the RMS table and the findings for the runs in ``run_dirs`` into
    ``out_dir``; returns the files written. Every folder is read and checked first
    (:func:`~ucat_twin.report.runs.load_runs`): a ConfigError for any of them is raised before
    anything is written. A signal while it writes leaves the files completed before it, and no
    temporary file."""
    return write_report(load_runs(run_dirs, with_log=True), out_dir)


def write_report(runs: Sequence[Run], out_dir: str | Path) -> list[Path]:
    """Write the report of runs already read and checked by :func:`~ucat_twin.report.runs.load_runs`
    (so that a caller can check its output folder in between, once the input is known to be good)."""
    names = figure_names(runs)
    rows = table_rows(runs)
    found = claims_of_runs(runs)
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    written = []
    for name in names:
        signals.check()  # a signal swallowed while the last figure was drawn stops the report here
        written.append(write_figure(name, runs, out))
    signals.check()
    written.append(write_text(out / "rms_table.md", table_markdown(rows)))
    written.append(write_text(out / "rms_table.csv", table_csv(rows)))
    # as ucat_twin.core.io.write_json writes it
    written.append(write_text(out / "findings.json", json.dumps(findings_jsonable(results_jsonable(found)), indent=2,
                                                                sort_keys=True) + "\n"))
    written.append(write_text(out / "findings.md", findings_markdown(found)))
    written.append(write_text(out / "claims.md", claims_markdown(found)))
    return written


__all__ = ["make_report", "write_report"]
