"""The report layer: paper-style figures, the RMS table and the paper's claims scored, made from
finished run folders only (it never runs a simulation; it imports only ``core`` and ``sim``).

Modules: :mod:`.paper` (the paper's ten runs: names, labels), :mod:`.schema` (what a run folder
must hold), :mod:`.runs` (reading and checking run folders), :mod:`.figures` (Figs. 6-11,
saturation, one figure per other run), :mod:`.tables` (the RMS table), :mod:`.claims` (the claims
table ``claims.toml`` and its evaluators), :mod:`.findings` (the claims scored on any set of runs'
metrics), :mod:`.readings` (the claims under several readings of the trial), :mod:`.output` (atomic,
signal-safe writes),
:mod:`.make` (:func:`make_report`, the whole report). The package exports what the CLI, the
bench and campaigns use; ``findings`` here is the module (its function ``findings`` reads folders).
``make_report`` is imported on first use, so that reading runs and evaluating findings does not
import matplotlib.
"""

from ucat_twin.report.findings import FINDING_IDS, findings_from_metrics
from ucat_twin.report.paper import PAPER_RUNS
from ucat_twin.report.runs import Run, load_run, load_runs

__all__ = ["FINDING_IDS", "PAPER_RUNS", "Run", "findings_from_metrics", "load_run", "load_runs",
           "make_report", "write_report"]


def __getattr__(name: str):
    if name in ("make_report", "write_report"):
        from ucat_twin.report import make

        return getattr(make, name)
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")
