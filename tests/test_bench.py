"""The benchmark's workloads (ucat_twin.app.bench): what the lockstep figures step is what they
claim to step. Speed itself is printed by ``ucat-twin bench``, never asserted here."""

from __future__ import annotations

import numpy as np

from ucat_twin.app import bench
from ucat_twin.sim.engine import Engine
from ucat_twin.sim.loop import Simulation


def test_lockstep_workload_differs_per_sim_shares_one_model_and_keeps_mid_run_faults():
    pool = bench.lockstep_pool()
    assert "nominal_smc" in pool and "fr_fails_mid_smc" in pool
    assert "open_loop_surge_open_water" not in pool  # another scene: another compiled model
    n = len(pool) + 2
    scs = bench.lockstep_scenarios(n, 0.4, pool)
    assert [s.seed for s in scs] == list(range(n))
    assert [s.name for s in scs[:len(pool)]] == pool and scs[len(pool)].name == pool[0]
    assert all(s.duration == 0.4 for s in scs)
    mid = scs[pool.index("fr_fails_mid_smc")]
    assert [f.time for f in mid.faults] == [0.2]  # 30 s in the file: moved inside the short run
    assert [f.time for f in scs[pool.index("fr_smc")].faults] == [0.0]  # a fault inside the run stays
    eng = Engine(scs, log="none")  # one model for all: it would raise otherwise
    eng.run()
    assert eng.ticks_done.tolist() == [40] * n and all(e is None for e in eng.errors)
    # the fault took effect mid-run in that sim only: its fin is dead after it
    i = pool.index("fr_fails_mid_smc")
    assert eng.FC[i].tolist() == [1.0, 0.0, 0.0, 0.0]
    assert eng.FC[pool.index("nominal_smc")].tolist() == [0.0] * 4
    # each sim as it would run alone (the bench's batch is the real workload, not a copy of one sim)
    alone = Simulation(scs[i], log="none")
    alone.run()
    np.testing.assert_array_equal(alone.engine.ACC[0], eng.ACC[i])


def test_lockstep_durations_cover_the_batch_sizes_within_bounds():
    for quick in (False, True):
        total, lo, hi = bench.LOCKSTEP_SIM_S[quick]
        for n in bench.LOCKSTEP_N:
            d = bench.lockstep_duration(n, quick)
            assert lo <= d <= hi
            assert d == hi or d == lo or abs(d * n - total) < n * 0.01


def test_the_gym_figure_counts_env_steps_over_the_whole_batch():
    """bench --gym's measurement (one tiny sample, not a timing): its rates are per sub-env step
    (steps x N env steps timed), and the floor is measured around it."""
    import pytest

    pytest.importorskip("gymnasium")
    from ucat_twin.app.bench import measure_gym

    for kind in ("vector", "sync"):
        r = measure_gym(3, 4, kind=kind, reps=1)
        assert r["n"] == 3 and r["kind"] == kind and r["steps"] == 4
        assert r["env_steps_per_wall_s"] == pytest.approx(r["sim_s_per_wall_s"] / 0.01) and r["env_steps_per_wall_s"] > 0
        assert r["us_per_env_step"] * r["env_steps_per_wall_s"] == pytest.approx(1e6)
        assert r["local_floor_sim_s_per_wall_s"] > 0
