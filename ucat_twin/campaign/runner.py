"""The campaign's inner loop behind one narrow interface: ``run_samples(tasks) -> rows``.

Everything else in the campaign (the design, the store, the Dask driver, the maps) sees only
this function: a list of :class:`~ucat_twin.campaign.spec.SampleTask` in, one row (a plain dict)
per task out, in the same order. Today it builds each sample's scenario (and, for plant axes, its
parameter set with the sample's uncertain values, ``core.paramsets.vary``) and runs it through
:class:`ucat_twin.sim.loop.Simulation` (with the pool scene, as ``ucat-twin run``), one sample after
the other, keeping the metrics (``RunResult.metrics``) and dropping the log. The lockstep engine of issue 10 will replace this
body (one batch of twins stepped together per call) without changing its callers.

A sample never raises: a run that diverges is a result (``complete`` False in its metrics,
state ``done``); any other exception is recorded as state ``error`` with its one-line text, and
the next sample runs.
"""

from __future__ import annotations

import functools
import subprocess
import time
import traceback
from pathlib import Path

import ucat_twin

STATE_DONE = "done"
"""the sample ran to its end or stopped on a PhysicsError (a result either way: see metrics.complete)."""
STATE_ERROR = "error"
"""the sample could not be run (an exception, a lost worker): retried when the campaign resumes."""

_REPO = Path(__file__).resolve().parents[2]


@functools.lru_cache(maxsize=1)
def code_version() -> str:
    """The package version and, in a git checkout, its commit (``+dirty`` with local changes)."""
    version = ucat_twin.__version__
    try:
        rev = subprocess.run(["git", "-C", str(_REPO), "rev-parse", "--short=12", "HEAD"], capture_output=True,
                             text=True, timeout=10)
        if rev.returncode == 0 and rev.stdout.strip():
            dirty = subprocess.run(["git", "-C", str(_REPO), "status", "--porcelain", "--untracked-files=no"],
                                   capture_output=True, text=True, timeout=10)
            version += f"+g{rev.stdout.strip()}" + ("-dirty" if dirty.stdout.strip() else "")
    except (OSError, subprocess.SubprocessError):
        pass
    return version


def _one_line(text: str) -> str:
    return " ".join(str(text).split())[:2000]


def run_sample(task) -> dict:
    """Run one sample; its row (never raises except for KeyboardInterrupt/SystemExit)."""
    from ucat_twin.sim.loop import Simulation, build_twin
    from ucat_twin.sim.scenario import scenario_from_dict

    t0 = time.perf_counter()
    row = {"key": task.key, "index": task.index, "code_version": code_version()}
    try:
        sc = scenario_from_dict(task.scenario, source=f"sample {task.index}")
        plant = getattr(task, "plant", None)
        if plant:  # the scenario's parameter set with the sample's uncertain values
            from ucat_twin.core.paramsets import vary

            result = Simulation(sc, twin=build_twin(sc, parameters=vary(sc.model.parameters, **plant))).run()
        else:
            result = Simulation(sc).run()
        m = result.metrics
        row.update(state=STATE_DONE, metrics=m, error=None if result.complete else _one_line(result.error),
                   simulated_s=float(m.get("duration_s") or 0.0))
    except Exception as exc:  # recorded, not fatal to the campaign
        tb = traceback.extract_tb(exc.__traceback__)
        where = f" at {Path(tb[-1].filename).name}:{tb[-1].lineno}" if tb else ""
        row.update(state=STATE_ERROR, metrics=None, error=_one_line(f"{type(exc).__name__}: {exc}{where}"),
                   simulated_s=0.0)
    row["wall_s"] = time.perf_counter() - t0
    return row


def run_samples(tasks) -> list[dict]:
    """Run a chunk of samples; one row per task, in order (see the module docstring)."""
    return [run_sample(t) for t in tasks]


__all__ = ["STATE_DONE", "STATE_ERROR", "code_version", "run_sample", "run_samples"]
