"""Reading finished run folders (``metrics.json`` + ``log.csv``, see :mod:`ucat_twin.sim.runfolder`)
and checking them against :mod:`ucat_twin.report.schema`, and small accessors of a run's metrics
that the figures, the table and the findings share."""

from __future__ import annotations

import json
import warnings
from dataclasses import dataclass
from pathlib import Path
from typing import Iterable, Sequence

from ucat_twin.core.faults import FAULT_KINDS, fault_kind
from ucat_twin.core.errors import ConfigError
from ucat_twin.report.paper import PAPER_RUNS
from ucat_twin.report.schema import check_log_header, check_log_values, check_metrics
from ucat_twin.sim.runfolder import LOG_FILE, METRICS_FILE
from ucat_twin.sim.runlog import RunLog


@dataclass
class Run:
    """A finished run as read from its folder."""

    folder: Path
    metrics: dict
    log: RunLog | None = None

    @property
    def name(self) -> str:
        return str(self.metrics.get("scenario") or self.folder.name)

    @property
    def controller(self) -> str:
        return str(self.metrics.get("controller") or "")

    @property
    def complete(self) -> bool:
        return bool(self.metrics.get("complete", False))

    @property
    def faults(self) -> list[dict]:
        return list(self.metrics.get("faults") or [])

    @property
    def slot(self) -> tuple[str, str] | None:
        """(scenario, controller) when this is one of the paper's ten runs, else None."""
        name = self.name
        if name not in PAPER_RUNS:
            return None
        scen, ctrl = name.rsplit("_", 1)
        if self.controller and self.controller != ctrl:
            return None
        return scen, ctrl


def _one_line(err: BaseException) -> str:
    return " ".join(str(err).split())


def _read_log(folder: Path, complete: bool) -> RunLog:
    where = f"run folder {str(folder)!r}: {LOG_FILE}"
    path = folder / LOG_FILE
    try:
        with path.open() as fh:
            header = fh.readline().strip().split(",")
    except (OSError, UnicodeDecodeError) as err:
        raise ConfigError(f"{where}: not readable ({_one_line(err)})") from None
    check_log_header(header, where)
    try:
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")  # numpy warns about a log with no data rows
            log = RunLog.read_csv(path)
    except (OSError, ValueError) as err:
        raise ConfigError(f"{where}: not a table of numbers ({_one_line(err)}); allowed: one row of "
                          f"{len(header)} numbers per control tick") from None
    check_log_values(log.data, where, complete=complete)
    return log


def load_run(folder: str | Path, *, with_log: bool = True) -> Run:
    """Read a run folder and check it against :mod:`ucat_twin.report.schema`: ConfigError (one line
    naming the folder, the file, the field and what is allowed) if it lacks metrics.json or log.csv,
    or either is unreadable or breaks the schema. ``with_log=False`` reads metrics.json only."""
    folder = Path(folder)
    try:
        missing = [f for f in (METRICS_FILE, LOG_FILE) if not (folder / f).is_file()]
    except OSError as err:
        raise ConfigError(f"run folder {str(folder)!r}: not usable ({err.strerror or err})") from None
    if missing:
        raise ConfigError(
            f"run folder {str(folder)!r}: missing {' and '.join(missing)}; a run folder holds "
            f"{METRICS_FILE} and {LOG_FILE} (written by 'ucat-twin run' or 'ucat-twin render')"
        )
    where = f"run folder {str(folder)!r}: {METRICS_FILE}"
    try:
        metrics = json.loads((folder / METRICS_FILE).read_text())
    except (OSError, UnicodeDecodeError, json.JSONDecodeError, RecursionError) as err:
        raise ConfigError(f"{where} is not readable JSON ({_one_line(err)})") from None
    check_metrics(metrics, where)
    log = _read_log(folder, metrics["complete"]) if with_log else None
    return Run(folder, metrics, log)


def load_runs(run_dirs: Iterable[str | Path], *, with_log: bool = True) -> list[Run]:
    """Read and check every run folder (all of them before returning); ConfigError for an empty
    list, a bad folder, or two folders holding the same scenario name (the report would not know
    which one to show)."""
    dirs = [Path(d) for d in run_dirs]
    if not dirs:
        raise ConfigError("run_dirs: empty list; give at least one run folder (metrics.json + log.csv)")
    runs = [load_run(d, with_log=with_log) for d in dirs]
    seen: dict[str, Path] = {}
    for r in runs:
        if r.name in seen:
            raise ConfigError(
                f"run_dirs: scenario {r.name!r} appears twice ({str(seen[r.name])!r} and {str(r.folder)!r}); "
                "give one folder per scenario"
            )
        seen[r.name] = r.folder
    return runs


def paper_slots(runs: Sequence[Run]) -> dict[tuple[str, str], Run]:
    """The paper's runs among ``runs``, keyed by (scenario, controller)."""
    return {r.slot: r for r in runs if r.slot is not None}


def other_runs(runs: Sequence[Run]) -> list[Run]:
    """The runs outside the paper's ten, by name."""
    return sorted((r for r in runs if r.slot is None), key=lambda r: r.name)


# -- metrics accessors ----------------------------------------------------------------------------
def num(v) -> float:
    """A metrics number, NaN for None or anything not a finite-or-infinite number."""
    try:
        return float(v)
    except (TypeError, ValueError):
        return float("nan")


def rms_of(m: dict, key: str) -> float:
    """RMS of "x", "y", "z", "psi" or the 3-D "position" from a metrics dict (NaN if absent)."""
    if key == "position":
        return num(m.get("rms_position"))
    return num((m.get("rms") or {}).get(key))


def faults_text(faults: list[dict]) -> str:
    """"FR dead at 0 s, RL partial 50% at 30 s" (or "none")."""
    parts = []
    for f in faults:
        t = num(f.get("time"))
        kind = f.get("kind", "?")
        if kind in FAULT_KINDS:
            eff = f.get("effectiveness")
            kind = fault_kind(kind).text(None if eff is None else num(eff))
        parts.append(f"{f.get('fin', '?')} {kind} at {t:g} s")
    return ", ".join(parts) if parts else "none"


__all__ = ["Run", "faults_text", "load_run", "load_runs", "num", "other_runs", "paper_slots", "rms_of"]
