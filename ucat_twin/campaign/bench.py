"""Campaign throughput for ``ucat-twin bench --campaign`` (the floor is measured by app/bench.py).

A campaign of ``laps`` one-lap runs (half PID, half SMC, over a Sobol design of fault fin and
time and current speed and direction, the sort of mix a real campaign has) runs on the local
cluster into a temporary folder; the figure is the simulated seconds per wall second of the whole
driver, cluster start-up included.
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


def measure_campaign(laps: int = 1000, workers: int | None = None, progress: bool | None = None) -> dict:
    """Run a ``laps``-run campaign (rounded up to even) on a LocalCluster; its throughput."""
    from ucat_twin.campaign.driver import run_campaign
    from ucat_twin.campaign.spec import load_campaign

    points = max(1, (laps + 1) // 2)
    with tempfile.TemporaryDirectory() as tmp:
        path = Path(tmp) / "bench.toml"
        path.write_text(textwrap.dedent(BENCH_CAMPAIGN.format(points=points)))
        camp = load_campaign(path)
        t0 = time.perf_counter()
        res = run_campaign(camp, Path(tmp) / "out", workers=workers, progress=progress)
        wall = time.perf_counter() - t0
    per_sample_wall = wall * res.workers / max(1, res.ran)
    return {"laps": res.ran, "workers": res.workers, "simulated_s": res.simulated_s, "wall_s": wall,
            "sim_s_per_wall_s": res.simulated_s / wall, "errors": res.errors,
            "core_s_per_lap": per_sample_wall}


__all__ = ["measure_campaign"]
