"""The metrics accumulator kernel and the run-log row layout: the kernel against the
old NumPy compute_metrics (kept here only, as the oracle), on synthetic logs with non-finite rows
and on real short runs; RunLog over an array a kernel fills."""

import math

import numpy as np
import pytest

from ucat_twin.core.jit import njit
from ucat_twin.core.params import FIN_NAMES
from ucat_twin.sim import runlog as rl
from ucat_twin.sim.metrics import (MA_DEPTH_MAX, MA_DEPTH_MIN, MA_FINITE, MA_LAST_T, MA_ROWS, MA_SIZE, METRIC_ACC,
                                   compute_metrics, metrics_acc, metrics_accumulate_batch_kernel,
                                   metrics_accumulate_kernel, metrics_accumulate_rows_kernel, metrics_from_acc)
from ucat_twin.sim.runlog import COLUMNS, L_ETA, L_ETA_D, L_SATURATED, L_SCALE, L_SIZE, L_T, L_THRUST, RunLog

from conftest import scenario_stub


# -- the oracle: compute_metrics as it was before the kernels (commit b0a5f65), verbatim ---------
def _oracle_wrap(a):
    return (np.asarray(a) + np.pi) % (2.0 * np.pi) - np.pi


def _oracle_rms(x):
    x = np.asarray(x, dtype=float)
    return float(np.sqrt(np.mean(x * x))) if x.size else float("nan")


def _oracle_tracking_errors(log):
    eta, eta_d = log["eta"], log["eta_d"]
    e = eta_d - eta
    return {"x": e[:, 0], "y": e[:, 1], "z": e[:, 2], "psi": _oracle_wrap(e[:, 5])}


def _scenario_fields_added_later(scenario) -> dict:
    """metrics.json's scenario fields added after the oracle (the law's gains and the controller's
    model): copied from the scenario, never accumulated, so not what the oracle checks."""
    from ucat_twin.sim.build import nominal_model_record

    table = getattr(getattr(scenario, "controller", None), "gains_table", None)
    has_model = hasattr(getattr(scenario, "controller", None), "nominal_model")
    return {"gains": table() if table is not None else None,
            "nominal_model": nominal_model_record(scenario) if has_model else None}


def oracle_compute_metrics(log, scenario, error=None) -> dict:
    n = len(log)
    out: dict = {
        "scenario": scenario.name,
        "controller": scenario.controller.type,
        "faults": [
            {"fin": f.fin, "kind": f.kind, "time": f.time, "effectiveness": f.effectiveness}
            for f in scenario.faults
        ],
        "seed": scenario.seed,
        "parameters": getattr(getattr(scenario, "model", None), "parameters", None),
        **_scenario_fields_added_later(scenario),
        "complete": error is None,
        "ticks": n,
        "duration_s": float(log["t"][-1]) if n else 0.0,
        "duration_requested_s": float(scenario.duration),
    }
    if error is not None:
        out["error"] = str(error)
        out["error_time_s"] = getattr(error, "t", None)
        out["error_quantity"] = getattr(error, "quantity", None)
    if n == 0:
        out["rms"] = {k: None for k in ("x", "y", "z", "psi")}
        out["rms_position"] = None
        return out
    finite = np.all(np.isfinite(log.data), axis=1)
    with np.errstate(invalid="ignore"):
        errs = _oracle_tracking_errors(log)
    errs = {k: v[finite] for k, v in errs.items()}
    out["rms"] = {k: _oracle_rms(v) for k, v in errs.items()}
    out["rms_position"] = float(np.sqrt(np.mean(errs["x"] ** 2 + errs["y"] ** 2 + errs["z"] ** 2)))
    out["max_abs_error"] = {k: float(np.max(np.abs(v))) for k, v in errs.items()}
    sat_col = log["saturated"][finite]
    out["saturation_fraction"] = float(np.mean(sat_col))
    out["mean_scale"] = float(np.mean(log["scale"][finite]))
    z = log["eta"][finite][:, 2]
    out["depth_min_m"] = float(np.min(z))
    out["depth_max_m"] = float(np.max(z))
    thrust = log["thrust"][finite]
    out["mean_thrust_N"] = {f: float(np.mean(thrust[:, i])) for i, f in enumerate(FIN_NAMES)}
    out.update(oracle_command_metrics(log, finite, errs, out["duration_s"]))
    return out


def oracle_command_metrics(log, finite, errs, duration) -> dict:
    """The fields added for the paper's claims, written directly in NumPy over the finite rows:
    signed mean errors; per fin the total variation of the commanded amplitude and zero-direction
    per second of run; the share of rows whose wrapped zero-direction is within pi/4 of pi; sign
    changes of the wrapped zero-direction per second (a step to or from exactly 0 is no change)."""
    amp = log["amplitude_cmd"][finite]
    zero = log["zero_direction_cmd"][finite]
    w = _oracle_wrap(zero)
    sign = np.sign(w)
    changes = (sign[1:] * sign[:-1]) < 0

    def per_s(total):
        return float(total) / duration if duration > 0 else float("nan")

    return {
        "mean_error": {k: float(np.mean(v)) for k, v in errs.items()},
        "command_tv_per_s": {
            "amplitude": {f: per_s(np.sum(np.abs(np.diff(amp[:, i])))) for i, f in enumerate(FIN_NAMES)},
            "zero_direction": {f: per_s(np.sum(np.abs(np.diff(zero[:, i])))) for i, f in enumerate(FIN_NAMES)}},
        "zero_direction_near_pi_fraction": {f: float(np.mean(np.abs(w[:, i]) > 0.75 * np.pi))
                                            for i, f in enumerate(FIN_NAMES)},
        "zero_direction_sign_changes_per_s": {f: per_s(np.sum(changes[:, i])) for i, f in enumerate(FIN_NAMES)},
    }


EXACT = ("ticks", "duration_s", "max_abs_error", "depth_min_m", "depth_max_m", "zero_direction_near_pi_fraction",
         "zero_direction_sign_changes_per_s")


def assert_metrics_agree(new: dict, old: dict, rel: float = 1e-12) -> float:
    """Same keys; counts, times and extremes equal; sums and means within ``rel``. Returns the
    largest relative difference seen."""
    assert new.keys() == old.keys()
    worst = 0.0

    def cmp(key, a, b):
        nonlocal worst
        if isinstance(b, dict):
            assert a.keys() == b.keys(), key
            for k in b:
                cmp(f"{key}.{k}", a[k], b[k])
        elif isinstance(b, float) and not isinstance(b, bool):
            assert isinstance(a, float), key
            if math.isnan(b):
                assert math.isnan(a), key
            elif key.split(".")[0] in EXACT:
                assert a == b, (key, a, b)
            else:
                d = abs(a - b) / max(abs(b), 1e-300) if b != 0.0 else abs(a)
                worst = max(worst, d)
                assert d <= rel, (key, a, b, d)
        else:
            assert a == b, key

    for k in old:
        cmp(k, new[k], old[k])
    return worst


def _scenario(name="synthetic", duration=1.0):
    return scenario_stub(name, "smc", [("RL", "stuck", 0.5)], seed=3, duration=duration)


def _synthetic_log(n: int, seed: int, bad_rows: int = 0) -> RunLog:
    """Random rows of plausible size, headings anywhere (errors across +-pi), some non-finite."""
    rng = np.random.default_rng(seed)
    log = RunLog(capacity=n)
    data = rng.normal(0.0, 1.0, (n, L_SIZE))
    data[:, L_T] = 0.01 * np.arange(n)
    data[:, L_ETA + 5] = rng.uniform(-4.0, 4.0, n)
    data[:, L_ETA_D + 5] = rng.uniform(-4.0, 4.0, n)
    data[:, L_ETA + 2] = rng.uniform(0.0, 1.3, n)
    data[:, L_SATURATED] = rng.integers(0, 2, n)
    data[:, L_SCALE] = rng.uniform(0.2, 1.0, n)
    data[:, L_THRUST:L_THRUST + 4] = rng.uniform(0.0, 0.4, (n, 4))
    for _ in range(bad_rows):
        data[rng.integers(n), rng.integers(L_SIZE)] = rng.choice([np.nan, np.inf, -np.inf])
    log._data[:n] = data
    log.n = n
    return log


@pytest.mark.parametrize("n, seed, bad", [(1, 0, 0), (2, 1, 1), (257, 2, 0), (4000, 3, 40), (20000, 4, 500)])
def test_kernel_agrees_with_the_old_numpy_metrics_on_synthetic_logs(n, seed, bad):
    log = _synthetic_log(n, seed, bad)
    new = compute_metrics(log, _scenario())
    old = oracle_compute_metrics(log, _scenario())
    assert_metrics_agree(new, old)
    assert new["ticks"] == n


def test_non_finite_last_row_counts_as_a_tick_not_as_an_error_sample():
    from ucat_twin.core.errors import PhysicsError

    log = _synthetic_log(50, 7)
    log.data[-1, COLUMNS.index("x")] = np.nan
    log.data[-1, COLUMNS.index("tau_N")] = np.inf  # any column makes the row non-finite
    log.data[-2, COLUMNS.index("alloc_faulty_FL")] = -np.inf
    err = PhysicsError("non-finite qpos: the simulation diverged", t=0.49, quantity="qpos")
    new = compute_metrics(log, _scenario(), error=err)
    assert_metrics_agree(new, oracle_compute_metrics(log, _scenario(), error=err))
    assert new["ticks"] == 50 and new["duration_s"] == 0.49 and new["complete"] is False
    acc = metrics_acc()
    assert metrics_accumulate_rows_kernel(acc, log.data) == 48
    assert acc[MA_ROWS] == 50 and acc[MA_FINITE] == 48 and acc[MA_LAST_T] == 0.49


def test_all_rows_non_finite_gives_nan_not_an_exception():
    log = _synthetic_log(3, 8)
    log.data[:, COLUMNS.index("thrust_RR")] = np.nan
    m = compute_metrics(log, _scenario())
    assert m["ticks"] == 3 and math.isnan(m["rms"]["x"]) and math.isnan(m["rms_position"])
    assert m["depth_min_m"] is None and m["max_abs_error"]["psi"] is None


def test_empty_log():
    m = compute_metrics(RunLog(), _scenario())
    assert m["ticks"] == 0 and m["duration_s"] == 0.0 and m["rms_position"] is None
    assert m == oracle_compute_metrics(RunLog(), _scenario())


def test_kernel_on_analytic_rows():
    # error (0.3, -0.4, 1.2) m and a heading error of 0.1 rad given as 0.1 - 2 pi: wrapped to 0.1
    acc = metrics_acc()
    row = np.zeros(L_SIZE)
    row[L_ETA:L_ETA + 6] = [1.0, 2.0, 0.5, 0.0, 0.0, math.pi - 0.05]
    row[L_ETA_D:L_ETA_D + 6] = row[L_ETA:L_ETA + 6] + [0.3, -0.4, 1.2, 0.0, 0.0, 0.1 - 2.0 * math.pi]
    row[L_THRUST:L_THRUST + 4] = [0.1, 0.2, 0.3, 0.4]
    row[L_SCALE] = 0.5
    for k in range(8):
        row[L_T] = 0.01 * k
        row[L_SATURATED] = float(k < 2)
        assert metrics_accumulate_kernel(acc, row) == 1
    m = metrics_from_acc(acc, _scenario())
    assert m["rms"]["x"] == pytest.approx(0.3, rel=1e-15) and m["rms"]["z"] == pytest.approx(1.2, rel=1e-15)
    assert m["rms"]["psi"] == pytest.approx(0.1, abs=1e-13)
    assert m["rms_position"] == pytest.approx(1.3, rel=1e-15)  # sqrt(0.09 + 0.16 + 1.44)
    assert m["saturation_fraction"] == 0.25 and m["mean_scale"] == 0.5
    assert m["mean_thrust_N"] == pytest.approx({"FR": 0.1, "RR": 0.2, "RL": 0.3, "FL": 0.4}, rel=1e-15)
    assert m["depth_min_m"] == m["depth_max_m"] == 0.5 and m["duration_s"] == 0.07 and m["ticks"] == 8
    assert acc[MA_DEPTH_MIN] == acc[MA_DEPTH_MAX] == 0.5


def test_accumulating_row_by_row_equals_the_rows_kernel_bit_for_bit():
    log = _synthetic_log(1000, 9, bad_rows=10)
    a = metrics_acc()
    metrics_accumulate_rows_kernel(a, log.data)
    b = metrics_acc()
    for k in range(len(log)):  # as the engine does, one tick at a time (in two halves)
        metrics_accumulate_kernel(b, log.data[k])
    c = metrics_acc()
    metrics_accumulate_rows_kernel(c, log.data[:400])
    metrics_accumulate_rows_kernel(c, log.data[400:])
    assert np.array_equal(a, b) and np.array_equal(a, c)
    assert a.shape == (MA_SIZE,) == (METRIC_ACC.size,)


def test_batch_tick_kernel_equals_each_sim_alone_and_skips_stopped_sims():
    logs = [_synthetic_log(300, 20 + i, bad_rows=3) for i in range(3)]
    accs = np.stack([metrics_acc() for _ in range(3)])
    active = np.array([1.0, 1.0, 1.0])
    for k in range(300):
        if k == 200:
            active[1] = 0.0  # sim 1 diverged at tick 199 and stopped: ticks 0..199 only
        rows = np.stack([log.data[k] for log in logs])
        metrics_accumulate_batch_kernel(accs, rows, active)
    for i, log in enumerate(logs):
        alone = metrics_acc()
        metrics_accumulate_rows_kernel(alone, log.data[:200] if i == 1 else log.data)
        assert np.array_equal(accs[i], alone), i
    assert accs[1, MA_ROWS] == 200 and accs[0, MA_ROWS] == 300


def test_compensated_sums_hold_their_accuracy_over_a_long_run():
    # 10^6 rows of the same error 0.1 m: a plain running sum of 0.01 gives an RMS 8.6e-12 relative
    # off; the compensated sums give 0.1 to an ulp or two
    rows = np.zeros((1000, L_SIZE))
    rows[:, L_ETA_D] = 0.1
    acc = metrics_acc()
    for _ in range(1000):
        metrics_accumulate_rows_kernel(acc, rows)
    m = metrics_from_acc(acc, _scenario())
    assert abs(m["rms"]["x"] - 0.1) <= 4e-17 and m["ticks"] == 1_000_000


# -- the log layout ----------------------------------------------------------------------------------
def test_log_layout_matches_the_columns():
    assert L_SIZE == len(COLUMNS) == 67
    expect = {"L_T": "t", "L_ETA": "x", "L_ETA_D": "x_d", "L_NU": "u", "L_TAU": "tau_X", "L_AMP_CMD": "A_cmd_FR",
              "L_ZERO_CMD": "phi_cmd_FR", "L_AMP_REAL": "A_real_FR", "L_ZERO_REAL": "phi_real_FR",
              "L_THRUST": "thrust_FR", "L_FORCE_ALLOC": "force_alloc_FR", "L_FAULT": "fault_FR",
              "L_ALLOC_FAULTY": "alloc_faulty_FR", "L_SATURATED": "saturated", "L_SCALE": "scale"}
    for const, column in expect.items():
        assert getattr(rl, const) == COLUMNS.index(column), const
    assert COLUMNS[rl.L_ETA + 5] == "psi" and COLUMNS[rl.L_FAULT + 3] == "fault_FL"
    log = RunLog(capacity=1)
    log.append(t=1.5, eta=np.arange(6.0), thrust=np.array([7.0, 8.0, 9.0, 10.0]), scale=0.25)
    row = log.data[0]
    assert row[rl.L_T] == 1.5 and row[rl.L_ETA + 5] == 5.0 and row[rl.L_THRUST + 3] == 10.0
    assert row[rl.L_SCALE] == 0.25


@njit
def _fill_rows(rows, counter, n):
    """What the engine does: write log rows in a kernel and advance the row count."""
    for k in range(n):
        i = int(counter[0])
        rows[i, L_T] = 0.01 * i
        for j in range(6):
            rows[i, L_ETA_D + j] = 0.1 * j
        rows[i, L_SCALE] = 1.0
        counter[0] += 1


def test_runlog_over_an_array_the_engine_fills(tmp_path):
    buf = np.zeros((3, 10, L_SIZE))  # three sims' logs in one block
    counts = np.zeros(3, dtype=np.int64)
    log = RunLog.over(buf[1], counts[1:2])
    assert len(log) == 0 and log.data.shape == (0, L_SIZE)
    _fill_rows(buf[1], counts[1:2], 4)
    assert len(log) == 4 and np.shares_memory(log.data, buf)
    assert np.array_equal(log["t"], [0.0, 0.01, 0.02, 0.03]) and log["psi_d"][2] == pytest.approx(0.5)
    log.append(t=0.04, scale=1.0)  # append goes into the same array and advances the counter
    assert counts[1] == 5 and buf[1, 4, L_T] == 0.04 and counts[0] == counts[2] == 0
    log.write_csv(tmp_path / "log.csv")
    assert np.array_equal(RunLog.read_csv(tmp_path / "log.csv").data, buf[1, :5])
    m = compute_metrics(log, _scenario())
    assert m["ticks"] == 5 and m["rms"]["psi"] == pytest.approx(math.sqrt(4 * 0.25 / 5), rel=1e-15)  # 4 rows of 0.5, 1 of 0
    # without a counter the owner sets n
    plain = RunLog.over(buf[1], n=2)
    assert len(plain) == 2
    plain.n = 5
    assert np.array_equal(plain.data, log.data)
    with pytest.raises(ValueError, match="outside 0..10"):
        plain.n = 11
    with pytest.raises(ValueError, match=rf"\(capacity, {L_SIZE}\) float64"):
        RunLog.over(np.zeros((4, 58)))
    # past its capacity the log grows into a copy of its own (the counter is left alone)
    for _ in range(6):
        log.append(t=1.0)
    assert len(log) == 11 and counts[1] == 10 and not np.shares_memory(log.data, buf)


# -- real runs ------------------------------------------------------------------------------------------
@pytest.mark.parametrize("name, duration", [("nominal_smc", 4.0), ("fr_smc", 4.0)])
def test_kernel_agrees_with_the_old_numpy_metrics_on_real_runs(name, duration):
    from pathlib import Path

    from ucat_twin.sim.loop import Simulation
    from ucat_twin.sim.scenario import load_scenario

    sc = load_scenario(Path(__file__).parents[1] / "scenarios" / f"{name}.toml").with_overrides(duration=duration)
    res = Simulation(sc, scene=False).run()
    old = oracle_compute_metrics(res.log, sc, error=res.error)
    new = dict(res.metrics)
    new.pop("detected")
    assert_metrics_agree(new, old)
    assert new["ticks"] == round(duration / 0.01)


def test_command_metrics_on_analytic_rows():
    # RR's zero-direction 0.1, -0.1, 3.0, 3.2 (wraps to 3.2 - 2 pi), 3.2 and amplitude 0, 0.5, 0.5,
    # 1.0, 0.2 over t = 0 .. 0.04 s; a depth error of +0.2 m throughout (the robot above z_d)
    from ucat_twin.sim.runlog import L_AMP_CMD, L_ZERO_CMD

    acc = metrics_acc()
    zero = [0.1, -0.1, 3.0, 3.2, 3.2]
    amp = [0.0, 0.5, 0.5, 1.0, 0.2]
    for k in range(5):
        row = np.zeros(L_SIZE)
        row[L_T] = 0.01 * k
        row[L_ETA_D + 2] = 0.5
        row[L_ETA + 2] = 0.3
        row[L_ZERO_CMD + 1] = zero[k]
        row[L_AMP_CMD + 1] = amp[k]
        metrics_accumulate_kernel(acc, row)
    m = metrics_from_acc(acc, _scenario())
    assert m["mean_error"]["z"] == pytest.approx(0.2, rel=1e-14) and m["mean_error"]["x"] == 0.0
    tv = m["command_tv_per_s"]
    assert tv["zero_direction"]["RR"] == pytest.approx((0.2 + 3.1 + 0.2) / 0.04, rel=1e-12)
    assert tv["amplitude"]["RR"] == pytest.approx((0.5 + 0.5 + 0.8) / 0.04, rel=1e-12)
    assert tv["zero_direction"]["FR"] == 0.0 and tv["amplitude"]["FL"] == 0.0
    assert m["zero_direction_near_pi_fraction"]["RR"] == pytest.approx(0.6, rel=1e-15)
    assert m["zero_direction_near_pi_fraction"]["FR"] == 0.0  # a fin held at 0 faces forward
    # 0.1 -> -0.1, -0.1 -> 3.0, 3.0 -> 3.2 (wrapped: -3.08): three sign changes in 0.04 s
    assert m["zero_direction_sign_changes_per_s"]["RR"] == pytest.approx(3 / 0.04, rel=1e-12)
    assert m["zero_direction_sign_changes_per_s"]["FR"] == 0.0
