"""Small run folders for the report tests: a real RunLog and metrics from the real
compute_metrics, written as ucat_twin.sim.runfolder.write_run writes them."""

from __future__ import annotations

from pathlib import Path
from types import SimpleNamespace

import numpy as np

from ucat_twin.core.errors import PhysicsError
from ucat_twin.core.io import write_json
from ucat_twin.sim.metrics import compute_metrics
from ucat_twin.sim.runlog import COLUMNS, RunLog


def run_folder(root: Path, name: str, controller: str = "pid", n: int = 40, *, stopped: bool = False) -> Path:
    """A run folder of ``n`` ticks at 0.1 s: a slow straight path with a small error, fin FR dead from 1 s."""
    log = RunLog(capacity=n)
    for k in range(n):
        t = 0.1 * k
        eta_d = np.array([0.05 * t, 0.02 * t, 0.1, 0.0, 0.0, 0.3])
        amp = np.full(4, 0.5)
        log.append(t=t, eta=eta_d - 0.01, eta_d=eta_d, nu=np.zeros(6), tau=np.zeros(6), amplitude_cmd=amp,
                   zero_direction_cmd=np.full(4, 0.2), amplitude_real=amp, zero_direction_real=np.full(4, 0.2),
                   thrust=np.ones(4), force_alloc=np.ones(4), fault=np.zeros(4), alloc_faulty=np.zeros(4),
                   saturated=0.0, scale=1.0)
    error = None
    if stopped:  # as the loop logs a diverged tick: the last row holds the non-finite state
        log.data[-1, COLUMNS.index("x")] = np.nan
        log.data[-1, COLUMNS.index("psi")] = np.inf
        error = PhysicsError("non-finite qpos: the simulation diverged", t=float(log["t"][-1]), quantity="qpos")
    sc = SimpleNamespace(name=name, controller=SimpleNamespace(type=controller), seed=0, duration=0.1 * n,
                         faults=[SimpleNamespace(fin="FR", kind="dead", time=1.0, effectiveness=None)])
    folder = root / name
    folder.mkdir(parents=True)
    log.write_csv(folder / "log.csv")
    with np.errstate(invalid="ignore"):  # the diverged row's inf heading, wrapped by the metrics
        metrics = compute_metrics(log, sc, error=error)
    write_json(folder / "metrics.json", metrics)
    return folder
