"""The campaign's inner loop behind one narrow interface: ``run_samples(tasks) -> rows``.

Everything else in the campaign (the design, the store, the Dask driver, the maps) sees only
this function: a list of :class:`~ucat_twin.campaign.spec.SampleTask` in, one row (a plain dict)
per task out, in the same order. It builds each sample's scenario (and, for plant axes, its
parameter set with the sample's uncertain values, ``core.paramsets.vary``), groups the samples
by what a lockstep engine must share (:func:`engine_group`: the model key of the twin each would
build, from :func:`ucat_twin.sim.build.twin_model_key`, the control period and the time step),
and runs each group as lockstep batches of at most :data:`BATCH_MAX` sims
(:class:`ucat_twin.sim.engine.Engine`, ``log="none"``: the running metrics only, with the pool
scene as ``ucat-twin run``). A batch gives each sim the result it has alone, bit for bit, so a
row is the metrics of the same scenario run by ``ucat-twin run``.

A sample never raises: a run that diverges is a result (``complete`` False in its metrics,
state ``done``); a sample whose scenario or parameters are invalid is recorded as state
``error`` with its one-line text, and the others run. A batch that fails as a whole (its twins
do not build together, an exception while stepping) is run again sample by sample, so that only
the sample at fault gets an ``error`` row and no other group or sample is lost.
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
    """The package's own version (``ucat_twin.__version__``) and, only where the package *is* a
    git checkout (the folder above it is the top of a work tree that tracks the package's files),
    its commit (``+dirty`` with local changes). A package installed inside another repository (a
    wheel in somebody's virtual environment there) records its version alone, never that
    repository's commit."""
    version = ucat_twin.__version__
    try:
        top = subprocess.run(["git", "-C", str(_REPO), "rev-parse", "--show-toplevel"], capture_output=True,
                             text=True, timeout=10)
        if top.returncode != 0 or Path(top.stdout.strip()).resolve() != _REPO:
            return version
        tracked = subprocess.run(["git", "-C", str(_REPO), "ls-files", "--error-unmatch", "ucat_twin/__init__.py"],
                                 capture_output=True, text=True, timeout=10)
        if tracked.returncode != 0:
            return version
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


BATCH_MAX = 64
"""Most sims one lockstep engine steps (a larger group runs as several even batches). Per sim, a
batch steps at the same rate from 1 to 128 sims (measured here on a full lap: 0.78-0.81 of the
bare mj_step floor; the compiled per-tick kernels already keep one sim near the floor), so the
batch size is set by what a batch keeps in one piece (a lost worker, a batch run again sample by
sample) and its memory, not by speed."""


def _error_text(exc: BaseException) -> str:
    tb = traceback.extract_tb(exc.__traceback__)
    where = f" at {Path(tb[-1].filename).name}:{tb[-1].lineno}" if tb else ""
    return _one_line(f"{type(exc).__name__}: {exc}{where}")


def _error_row(task, text: str, wall_s: float = 0.0) -> dict:
    return {"key": task.key, "index": task.index, "code_version": code_version(), "state": STATE_ERROR,
            "metrics": None, "error": text, "simulated_s": 0.0, "wall_s": wall_s}


def prepare(task):
    """A task's validated scenario and parameter set (None: the scenario's named set); raises the
    ScenarioError/ValueError of an invalid sample."""
    from ucat_twin.sim.scenario import scenario_from_dict

    sc = scenario_from_dict(task.scenario, source=f"sample {task.index}")
    plant = getattr(task, "plant", None)
    pset = None
    if plant:  # the scenario's parameter set with the sample's uncertain values
        from ucat_twin.core.paramsets import vary

        pset = vary(sc.model.parameters, **plant)
    return sc, pset


def engine_group(scenario, parameters=None) -> tuple:
    """What samples must share to be stepped by one lockstep engine: the model key of the twin
    (ucat_twin.sim.build.twin_model_key, with the pool scene), the control period and the time step."""
    from ucat_twin.sim.build import twin_model_key

    return (twin_model_key(scenario, parameters=parameters), float(scenario.sim.control_period),
            float(scenario.sim.timestep))


def task_group(task) -> str:
    """A sortable form of the task's :func:`engine_group` (the driver sorts by it so that a chunk
    holds samples of one plant); an invalid sample gets "" (its error is recorded when it runs)."""
    try:
        return repr(engine_group(*prepare(task)))
    except Exception:
        return ""


def _run_batch(tasks, scenarios, psets) -> list[dict]:
    """One lockstep engine over samples of one group; their rows (raises if the batch fails)."""
    from ucat_twin.sim.engine import Engine

    t0, c0 = time.perf_counter(), time.process_time()
    engine = Engine(scenarios, parameters=psets, log="none")
    engine.run()
    wall, cpu = time.perf_counter() - t0, time.process_time() - c0
    ticks = engine.ticks_done.astype(float)
    share = ticks / ticks.sum() if ticks.sum() > 0 else [1.0 / len(tasks)] * len(tasks)
    rows = []
    for i, task in enumerate(tasks):
        m = engine.metrics(i)
        err = engine.errors[i]
        rows.append({"key": task.key, "index": task.index, "code_version": code_version(), "state": STATE_DONE,
                     "metrics": m, "error": None if err is None else _one_line(err),
                     "simulated_s": float(m.get("duration_s") or 0.0),
                     # the batch's wall and CPU time, shared by simulated ticks
                     "wall_s": wall * float(share[i]), "cpu_s": cpu * float(share[i])})
    return rows


def run_samples(tasks, batch_max: int = BATCH_MAX) -> list[dict]:
    """Run a chunk of samples in lockstep batches; one row per task, in order (module docstring).
    ``wall_s`` and ``cpu_s`` (this process's CPU time, not stored: the benchmark's figure that a
    busy machine does not change) of a batched row are its share, by simulated ticks, of the
    batch's."""
    tasks = list(tasks)
    rows: list[dict | None] = [None] * len(tasks)
    groups: dict[tuple, list[tuple[int, object, object]]] = {}
    for i, task in enumerate(tasks):
        t0 = time.perf_counter()
        try:
            sc, pset = prepare(task)
            key = engine_group(sc, pset)
        except Exception as exc:  # recorded, not fatal to the campaign
            rows[i] = _error_row(task, _error_text(exc), time.perf_counter() - t0)
            continue
        groups.setdefault(key, []).append((i, sc, pset))
    for members in groups.values():
        n_batches = -(-len(members) // batch_max)  # even batches: 88 sims at most 64 -> 44 + 44
        bounds = [round(b * len(members) / n_batches) for b in range(n_batches + 1)]
        for j0, j1 in zip(bounds, bounds[1:]):
            part = members[j0:j1]
            idx = [i for i, _, _ in part]
            t0 = time.perf_counter()
            try:
                got = _run_batch([tasks[i] for i in idx], [sc for _, sc, _ in part], [p for _, _, p in part])
            except Exception as exc:
                if len(part) == 1:  # recorded, not fatal to the campaign
                    got = [_error_row(tasks[idx[0]], _error_text(exc), time.perf_counter() - t0)]
                else:  # the batch failed as a whole: its samples alone, so that only the culprit fails
                    got = [_run_alone(tasks[i], sc, p) for i, sc, p in part]
            for i, row in zip(idx, got):
                rows[i] = row
    return rows


def _run_alone(task, scenario, pset) -> dict:
    t0 = time.perf_counter()
    try:
        return _run_batch([task], [scenario], [pset])[0]
    except Exception as exc:  # recorded, not fatal to the campaign
        return _error_row(task, _error_text(exc), time.perf_counter() - t0)


def run_sample(task) -> dict:
    """Run one sample; its row (never raises except for KeyboardInterrupt/SystemExit)."""
    return run_samples([task])[0]


__all__ = ["BATCH_MAX", "STATE_DONE", "STATE_ERROR", "code_version", "engine_group", "prepare", "run_sample",
           "run_samples", "task_group"]
