"""Campaign throughput for ``ucat-twin bench --campaign`` (the floor is measured by app/bench.py).

A campaign of ``laps`` one-lap runs (half PID, half SMC, over a Sobol design of fault fin and
time and current speed and direction, the sort of mix a real campaign has) runs on the local
cluster into a temporary folder; the figure is the simulated seconds per wall second of the whole
driver, cluster start-up included; beside it the throughput inside the lockstep batches (twins built
and stepped), per core-s of wall time and per CPU-s of the workers (on a shared machine the
first drops with the other jobs' load, the second does not).
"""

from __future__ import annotations

import tempfile
import textwrap
import time
from pathlib import Path

BENCH_CAMPAIGN = """
name = "bench"
description = "ucat-twin bench --campaign"
base = ["nominal_pid", "nominal_smc"]
sampling = "sobol"
samples = {points}
seed = 0
[axes.fault_fin]
values = ["none", "FR", "RR", "RL", "FL"]
[axes.fault_time]
range = [0.0, 100.0]
[axes.current_speed]
range = [0.0, 0.1]
[axes.current_direction_deg]
range = [0.0, 360.0]
"""


def measure_floor_cpu(seconds: float = 1.0) -> dict:
    """The bare ``mj_step`` floor (the twin's model, fins flapping, ``nstep`` steps per call, as
    app/bench.py's measure_floor) per CPU second of this process: comparable with the batches'
    simulated s per CPU-s when other jobs share the cores."""
    import copy

    import mujoco
    import numpy as np

    from ucat_twin.core.types import FinCommand
    from ucat_twin.plant.twin import Twin

    twin = Twin()
    twin.command(FinCommand(np.full(4, 0.8), np.zeros(4)))
    for _ in range(100):
        twin.advance()
    m, d, n = twin.model, copy.copy(twin.data), twin.n_substeps
    calls, c0 = 0, time.process_time()
    while time.process_time() - c0 < seconds:
        for _ in range(100):
            mujoco.mj_step(m, d, nstep=n)
        calls += 100
    cpu = time.process_time() - c0
    return {"sim_s_per_cpu_s": calls * n * m.opt.timestep / cpu}


def measure_campaign(laps: int = 1000, workers: int | None = None, progress: bool | None = None) -> dict:
    """Run a ``laps``-run campaign (rounded up to even) on a LocalCluster; its throughput: of the
    whole driver (cluster start-up, planning, the store included), and inside the lockstep
    batches (building the twins and stepping them) per core-s of wall time (the rows' wall_s)
    and per CPU-s (the workers' CPU time: what other jobs on a shared machine do not change)."""
    from ucat_twin.campaign.driver import run_campaign
    from ucat_twin.campaign.spec import load_campaign
    from ucat_twin.campaign.store import Store

    points = max(1, (laps + 1) // 2)
    with tempfile.TemporaryDirectory() as tmp:
        path = Path(tmp) / "bench.toml"
        path.write_text(textwrap.dedent(BENCH_CAMPAIGN.format(points=points)))
        camp = load_campaign(path)
        t0 = time.perf_counter()
        res = run_campaign(camp, Path(tmp) / "out", workers=workers, progress=progress)
        wall = time.perf_counter() - t0
        st = Store.read(Path(tmp) / "out")
        try:
            batch_core_s = sum(r["wall_s"] or 0.0 for r in st.rows())
        finally:
            st.close()
    per_sample_wall = wall * res.workers / max(1, res.ran)
    return {"laps": res.ran, "workers": res.workers, "simulated_s": res.simulated_s, "wall_s": wall,
            "sim_s_per_wall_s": res.simulated_s / wall, "errors": res.errors,
            "core_s_per_lap": per_sample_wall, "batch_core_s": batch_core_s,
            "batch_sim_s_per_core_s": res.simulated_s / batch_core_s if batch_core_s > 0 else float("nan"),
            "batch_cpu_s": res.cpu_s,
            "batch_sim_s_per_cpu_s": res.simulated_s / res.cpu_s if res.cpu_s > 0 else float("nan")}


__all__ = ["measure_campaign", "measure_floor_cpu"]
