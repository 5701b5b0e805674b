"""A run folder: the one place that names its files and writes them.

A finished run is a folder ``DIR/NAME/`` holding ``metrics.json`` (the run's metrics, see
:func:`ucat_twin.sim.metrics.compute_metrics`) and ``log.csv`` (the control-rate log, see
:class:`ucat_twin.sim.runlog.RunLog`). ``ucat-twin run`` and ``ucat-twin render`` write them;
``ucat-twin report`` reads them. Each file is written atomically (temporary name, then rename).
"""
from __future__ import annotations

from pathlib import Path

from ucat_twin.core.io import atomic_paths, json_text, make_dirs, remove_empty_dirs

METRICS_FILE = "metrics.json"
LOG_FILE = "log.csv"
RUN_FILES = (METRICS_FILE, LOG_FILE)
#: Sub-folder of a render output folder that holds the rendered runs' folders.
RUNS_SUBDIR = "runs"


def is_run_folder(folder: Path) -> bool:
    """True if ``folder`` holds both files of a finished run."""
    return all((Path(folder) / f).is_file() for f in RUN_FILES)


def write_run(result, folder: Path) -> None:
    """metrics.json and log.csv of one run (a :class:`~ucat_twin.sim.loop.RunResult`), together:
    both texts are formatted, then both written under temporary names, and only when both are
    complete renamed into place (the two renames with the signals held: never one without the
    other). A failure (full disk, no permission: OutputError; a signal)
    leaves the folder as it was: the earlier pair of files, or no folder if this call made it."""
    folder = Path(folder)
    log_text = result.log.to_csv_text()
    metrics_text = json_text(result.metrics)
    created = make_dirs(folder)
    try:
        with atomic_paths([folder / LOG_FILE, folder / METRICS_FILE]) as (log_tmp, metrics_tmp):
            log_tmp.write_text(log_text)
            metrics_tmp.write_text(metrics_text)
    except BaseException:
        remove_empty_dirs(created)
        raise


__all__ = ["LOG_FILE", "METRICS_FILE", "RUNS_SUBDIR", "RUN_FILES", "is_run_folder", "write_run"]
