"""Metrics of a run, from its log rows: RMS tracking errors as in the paper's Fig. 10 and friends.

One implementation for a logged run and for a batch that keeps no log: a running accumulator row
``METRIC_ACC`` that :func:`metrics_accumulate_kernel` updates with one log row (the row layout
:data:`ucat_twin.sim.runlog.LOG`), and :func:`metrics_from_acc` that turns it into the
``metrics.json`` dict. :func:`compute_metrics` (a logged run) loops the same kernel over the
log's rows (:func:`metrics_accumulate_rows_kernel`); a batch's tick is
:func:`metrics_accumulate_batch_kernel` over (N, ...) rows.

Counting rule (as the metrics have always been counted): every row counts as a tick and its ``t``
is the run's duration so far; only *finite* rows (every one of the L_SIZE columns finite, the
estimator's error trace included) enter the errors, saturation, scale, depth and thrust. Tracking errors e = eta_d - eta for x, y, z and
psi, the heading error wrapped to [-pi, pi) (``(e + pi) % 2 pi - pi``, NumPy's floor-mod rule;
:func:`ucat_twin.core.kinematics.wrap_angle`).

Accumulator ``METRIC_ACC`` (float64 (MA_SIZE,) = (81,); start from :func:`metrics_acc` or
``METRIC_ACC.zeros()`` followed by :func:`metrics_reset_kernel`):

  MA_ROWS = 0      rows seen (ticks), finite or not
  MA_FINITE = 1    finite rows
  MA_LAST_T = 2    t of the last row seen (finite or not; 0 before the first)
  MA_SUM = 3 (31)  running sums over finite rows, index MS_*: MS_X, MS_Y, MS_Z, MS_PSI = 0..3
                   (squared errors), MS_POS = 4 (ex^2 + ey^2 + ez^2 per row), MS_SAT = 5
                   (saturated), MS_SCALE = 6 (scale), MS_THRUST = 7..10 (thrust per fin FR..FL),
                   MS_ERR = 11..14 (signed errors x, y, z, psi), MS_TV_AMP = 15..18 and
                   MS_TV_ZERO = 19..22 (per fin, |change| of the commanded amplitude and
                   zero-direction from the previous finite row), MS_NEAR_PI = 23..26 (per fin,
                   rows whose wrapped zero-direction command is nearest pi of 0, +-pi/2, pi:
                   |wrap(phi)| > 3 pi / 4), MS_SIGN = 27..30 (per fin, rows where the sign of the
                   wrapped zero-direction command differs from the previous finite row's)
  MA_COMP = 34 (31) Neumaier compensation of each sum (the sum is MA_SUM[i] + MA_COMP[i])
  MA_MAX_ABS = 65 (4) max |error| x, y, z, psi over finite rows (0 before the first)
  MA_DEPTH_MIN = 69, MA_DEPTH_MAX = 70   min / max of z (+inf / -inf before the first)
  MA_SPARE = 71    unused (0)
  MA_PREV = 72 (9) the previous finite row's commanded amplitudes (4) and zero-directions (4),
                   and 1 once there is one (slot 8): the changes above start at the second
                   finite row

The sums are compensated (Neumaier) so that a run of 10^4..10^6 ticks keeps about one rounding
of accuracy (a plain running sum loses up to n eps); the old NumPy means (pairwise sums) agree
with them to about 1e-15 relative (tests/test_metrics_kernels.py keeps the old function as the
oracle and checks 1e-12).

What the engine fills per tick (the engine calls ``metrics_accumulate_kernel(acc_i, row_i)``
once per control tick of sim i, with the log row it builds, whether or not it keeps a log):
- The kernel reads t (L_T), eta (L_ETA: x, y, z, psi), eta_d (L_ETA_D: x, y, z, psi),
  thrust (L_THRUST), saturated (L_SATURATED) and scale (L_SCALE) ...
- ... but the finite-row rule looks at *every* column, so the engine must build the whole row
  (all L_SIZE columns, exactly as it would log them: nu, tau, commands, realised fin values,
  allocated forces, fault codes, alloc_faulty) before accumulating; a row built only partly
  would count a tick whose unread columns are non-finite, which a logged run would not.
- It must accumulate the diverged tick too: the loop logs the row of the tick that raised the
  PhysicsError (its non-finite state makes it a non-finite row: a tick, and the duration, but no
  error sample), then stops that sim.
- With a decimated log, metrics still come from the accumulator fed every tick (not from the
  decimated rows), so they are the same as those of a full log.
Not in the accumulator: the scenario fields (name, controller, faults, seed, parameters, gains,
nominal_model, duration_requested_s) and the error (complete, error, error_time_s, error_quantity), which
:func:`metrics_from_acc` takes as arguments; ``detected`` (fin -> detection time), which the
loop adds from the controller (the engine: from the detector's / controller's rows).
"""

from __future__ import annotations

import math

import numpy as np

from ucat_twin.core.jit import njit
from ucat_twin.core.kinematics import wrap_angle, wrap_angle_float
from ucat_twin.core.layout import Layout
from ucat_twin.core.params import FIN_NAMES
from ucat_twin.core.robot import N_FINS
from ucat_twin.sim.runlog import (L_AMP_CMD, L_ETA, L_ETA_D, L_SATURATED, L_SCALE, L_SIZE, L_T, L_THRUST,
                                  L_ZERO_CMD)

N_SUMS = 31
MS_X, MS_Y, MS_Z, MS_PSI, MS_POS, MS_SAT, MS_SCALE, MS_THRUST = 0, 1, 2, 3, 4, 5, 6, 7
MS_ERR, MS_TV_AMP, MS_TV_ZERO, MS_NEAR_PI, MS_SIGN = 11, 15, 19, 23, 27

NEAR_PI_MIN: float = 0.75 * math.pi
"""rad: a zero-direction counts as "at pi" (the fin turned to face backwards) when its wrapped
value is nearer pi than any other of the four principal directions 0, +-pi/2, pi, i.e.
|wrap(phi)| > 3 pi / 4. A geometric choice (the quadrant around pi), made before any run."""

METRIC_ACC = Layout(("rows", 1), ("finite", 1), ("last_t", 1), ("sum", N_SUMS), ("comp", N_SUMS),
                    ("max_abs", 4), ("depth_min", 1), ("depth_max", 1), ("spare", 1), ("prev", 9))
MA_ROWS = METRIC_ACC.offset("rows")
MA_FINITE = METRIC_ACC.offset("finite")
MA_LAST_T = METRIC_ACC.offset("last_t")
MA_SUM = METRIC_ACC.offset("sum")
MA_COMP = METRIC_ACC.offset("comp")
MA_MAX_ABS = METRIC_ACC.offset("max_abs")
MA_DEPTH_MIN = METRIC_ACC.offset("depth_min")
MA_DEPTH_MAX = METRIC_ACC.offset("depth_max")
MA_PREV = METRIC_ACC.offset("prev")
MA_SIZE = METRIC_ACC.size



# -- kernels ------------------------------------------------------------------------------------
@njit
def metrics_reset_kernel(acc):
    """Empty accumulator: counts and sums 0, depth extremes +inf / -inf."""
    for i in range(MA_SIZE):
        acc[i] = 0.0
    acc[MA_DEPTH_MIN] = math.inf
    acc[MA_DEPTH_MAX] = -math.inf


@njit(inline="always")
def _add(acc, i, x):
    """Neumaier-compensated acc[MA_SUM + i] += x."""
    s = acc[MA_SUM + i]
    t = s + x
    if abs(s) >= abs(x):
        acc[MA_COMP + i] += (s - t) + x
    else:
        acc[MA_COMP + i] += (x - t) + s
    acc[MA_SUM + i] = t


@njit(inline="always")
def _max_abs(acc, i, e):
    a = abs(e)
    if a > acc[MA_MAX_ABS + i]:
        acc[MA_MAX_ABS + i] = a


@njit
def metrics_accumulate_kernel(acc, row):
    """Add one log row (L_SIZE,) to the accumulator (MA_SIZE,). Returns 1 when the row was
    finite (it entered the errors), 0 when it only counted as a tick."""
    acc[MA_ROWS] += 1.0
    acc[MA_LAST_T] = row[L_T]
    for j in range(L_SIZE):
        if not math.isfinite(row[j]):
            return 0
    acc[MA_FINITE] += 1.0
    ex = row[L_ETA_D] - row[L_ETA]
    ey = row[L_ETA_D + 1] - row[L_ETA + 1]
    ez = row[L_ETA_D + 2] - row[L_ETA + 2]
    epsi = wrap_angle_float(row[L_ETA_D + 5] - row[L_ETA + 5])
    _add(acc, MS_X, ex * ex)
    _add(acc, MS_Y, ey * ey)
    _add(acc, MS_Z, ez * ez)
    _add(acc, MS_PSI, epsi * epsi)
    _add(acc, MS_POS, ex * ex + ey * ey + ez * ez)
    _add(acc, MS_SAT, row[L_SATURATED])
    _add(acc, MS_SCALE, row[L_SCALE])
    for i in range(N_FINS):
        _add(acc, MS_THRUST + i, row[L_THRUST + i])
    _max_abs(acc, 0, ex)
    _max_abs(acc, 1, ey)
    _max_abs(acc, 2, ez)
    _max_abs(acc, 3, epsi)
    z = row[L_ETA + 2]
    if z < acc[MA_DEPTH_MIN]:
        acc[MA_DEPTH_MIN] = z
    if z > acc[MA_DEPTH_MAX]:
        acc[MA_DEPTH_MAX] = z
    _add(acc, MS_ERR, ex)
    _add(acc, MS_ERR + 1, ey)
    _add(acc, MS_ERR + 2, ez)
    _add(acc, MS_ERR + 3, epsi)
    has_prev = acc[MA_PREV + 8] != 0.0
    for i in range(4):
        a = row[L_AMP_CMD + i]
        ph = row[L_ZERO_CMD + i]
        w = wrap_angle_float(ph)
        if abs(w) > NEAR_PI_MIN:
            _add(acc, MS_NEAR_PI + i, 1.0)
        if has_prev:
            _add(acc, MS_TV_AMP + i, abs(a - acc[MA_PREV + i]))
            _add(acc, MS_TV_ZERO + i, abs(ph - acc[MA_PREV + 4 + i]))
            w0 = wrap_angle_float(acc[MA_PREV + 4 + i])
            if (w > 0.0 and w0 < 0.0) or (w < 0.0 and w0 > 0.0):
                _add(acc, MS_SIGN + i, 1.0)
        acc[MA_PREV + i] = a
        acc[MA_PREV + 4 + i] = ph
    acc[MA_PREV + 8] = 1.0
    return 1


@njit
def metrics_accumulate_rows_kernel(acc, rows):
    """:func:`metrics_accumulate_kernel` over the rows (n, L_SIZE) in order; returns the number
    of finite rows among them."""
    n_finite = 0
    for k in range(rows.shape[0]):
        n_finite += metrics_accumulate_kernel(acc, rows[k])
    return n_finite


@njit
def metrics_accumulate_batch_kernel(accs, rows, active):
    """One tick of a batch: :func:`metrics_accumulate_kernel` (accs[i], rows[i]) for every sim i
    with active[i] != 0 (accs (N, MA_SIZE), rows (N, L_SIZE), active (N,)); a stopped sim's
    accumulator is left alone. Returns the number of active sims whose row was finite."""
    n_finite = 0
    for i in range(accs.shape[0]):
        if active[i] != 0:
            n_finite += metrics_accumulate_kernel(accs[i], rows[i])
    return n_finite


# -- Python side ----------------------------------------------------------------------------------
def metrics_acc() -> np.ndarray:
    """A fresh, empty accumulator row (MA_SIZE,)."""
    acc = METRIC_ACC.zeros()
    metrics_reset_kernel(acc)
    return acc


def _mean(acc: np.ndarray, i: int, n: float) -> float:
    return float((acc[MA_SUM + i] + acc[MA_COMP + i]) / n)


def _gains(scenario) -> dict | None:
    ctl = getattr(scenario, "controller", None)
    table = getattr(ctl, "gains_table", None)
    return table() if table is not None else None


def _nominal_model(scenario) -> dict | None:
    if not hasattr(getattr(scenario, "controller", None), "nominal_model"):
        return None
    from ucat_twin.sim.build import nominal_model_record

    return nominal_model_record(scenario)


def metrics_from_acc(acc, scenario, error=None, ticks: int | None = None) -> dict:
    """metrics.json content from an accumulator (module docstring): RMS over the run (m, rad) as
    in Fig. 10, the 3-D position RMS, saturation fraction, mean scale, depth range, mean thrust per
    fin; ``complete`` is False when the run stopped on a PhysicsError (whose message, time and
    quantity are kept). ``ticks`` defaults to the rows accumulated. A run whose rows are all
    non-finite gives NaN RMS values and means and None extremes."""
    acc = np.asarray(acc, dtype=float)
    n = int(acc[MA_ROWS]) if ticks is None else int(ticks)
    out: dict = {
        "scenario": scenario.name,
        "controller": scenario.controller.type,
        "faults": [
            {"fin": f.fin, "kind": f.kind, "time": f.time, "effectiveness": f.effectiveness}
            for f in scenario.faults
        ],
        "seed": scenario.seed,
        "parameters": getattr(getattr(scenario, "model", None), "parameters", None),  # the plant parameter set
        "gains": _gains(scenario),  # the law's resolved gains {gain: {dof: value}}, None without a gain table
        "nominal_model": _nominal_model(scenario),  # the controller's model (sim.build.nominal_model_record)
        "complete": error is None,
        "ticks": n,
        "duration_s": float(acc[MA_LAST_T]) if acc[MA_ROWS] > 0 else 0.0,
        "duration_requested_s": float(scenario.duration),
    }
    if error is not None:
        out["error"] = str(error)
        out["error_time_s"] = getattr(error, "t", None)
        out["error_quantity"] = getattr(error, "quantity", None)
    if acc[MA_ROWS] == 0:
        out["rms"] = {k: None for k in ("x", "y", "z", "psi")}
        out["rms_position"] = None
        return out
    m = float(acc[MA_FINITE])
    if m == 0.0:  # nothing finite to average (the old NumPy code raised here on np.max of nothing)
        nan = float("nan")
        out["rms"] = {k: nan for k in ("x", "y", "z", "psi")}
        out["rms_position"] = nan
        out["max_abs_error"] = {k: None for k in ("x", "y", "z", "psi")}
        out["saturation_fraction"] = nan
        out["mean_scale"] = nan
        out["depth_min_m"] = None
        out["depth_max_m"] = None
        out["mean_thrust_N"] = {f: nan for f in FIN_NAMES}
        out.update(_command_metrics(acc, m, out["duration_s"]))
        return out
    out["rms"] = {k: math.sqrt(_mean(acc, i, m)) for k, i in (("x", MS_X), ("y", MS_Y), ("z", MS_Z), ("psi", MS_PSI))}
    out["rms_position"] = math.sqrt(_mean(acc, MS_POS, m))
    out["max_abs_error"] = {k: float(acc[MA_MAX_ABS + i]) for i, k in enumerate(("x", "y", "z", "psi"))}
    out["saturation_fraction"] = _mean(acc, MS_SAT, m)
    out["mean_scale"] = _mean(acc, MS_SCALE, m)
    out["depth_min_m"] = float(acc[MA_DEPTH_MIN])
    out["depth_max_m"] = float(acc[MA_DEPTH_MAX])
    out["mean_thrust_N"] = {f: _mean(acc, MS_THRUST + i, m) for i, f in enumerate(FIN_NAMES)}
    out.update(_command_metrics(acc, m, out["duration_s"]))
    return out


COMMAND_METRICS: tuple[str, ...] = ("mean_error", "command_tv_per_s", "zero_direction_near_pi_fraction",
                                    "zero_direction_sign_changes_per_s")
"""The metrics.json fields of :func:`_command_metrics` (the claims of the paper's Sec. 4.2 read
them: an offset, the smoothness of the fin commands, a fin turned to pi, sign switches)."""


def _command_metrics(acc: np.ndarray, m: float, duration: float) -> dict:
    """The signed mean errors, and per fin the commands' total variation per second (amplitude
    and zero-direction, rad/s: the sum of |change| between consecutive finite rows over the run's
    duration), the fraction of finite rows with the zero-direction at pi (:data:`NEAR_PI_MIN`) and
    its sign changes per second. NaN where there is no finite row (or no duration)."""
    nan = float("nan")
    if m == 0.0:
        return {"mean_error": {k: nan for k in ("x", "y", "z", "psi")},
                "command_tv_per_s": {"amplitude": {f: nan for f in FIN_NAMES},
                                     "zero_direction": {f: nan for f in FIN_NAMES}},
                "zero_direction_near_pi_fraction": {f: nan for f in FIN_NAMES},
                "zero_direction_sign_changes_per_s": {f: nan for f in FIN_NAMES}}

    def per_s(i):
        return float((acc[MA_SUM + i] + acc[MA_COMP + i]) / duration) if duration > 0 else nan

    return {
        "mean_error": {k: _mean(acc, MS_ERR + j, m) for j, k in enumerate(("x", "y", "z", "psi"))},
        "command_tv_per_s": {"amplitude": {f: per_s(MS_TV_AMP + i) for i, f in enumerate(FIN_NAMES)},
                             "zero_direction": {f: per_s(MS_TV_ZERO + i) for i, f in enumerate(FIN_NAMES)}},
        "zero_direction_near_pi_fraction": {f: _mean(acc, MS_NEAR_PI + i, m) for i, f in enumerate(FIN_NAMES)},
        "zero_direction_sign_changes_per_s": {f: per_s(MS_SIGN + i) for i, f in enumerate(FIN_NAMES)},
    }


def compute_metrics(log, scenario, error=None) -> dict:
    """metrics.json content of a logged run: the log's rows through the accumulator kernel, then
    :func:`metrics_from_acc` (see there and the module docstring)."""
    acc = metrics_acc()
    data = np.ascontiguousarray(log.data, dtype=np.float64)
    metrics_accumulate_rows_kernel(acc, data)
    return metrics_from_acc(acc, scenario, error)


def rms(x: np.ndarray) -> float:
    x = np.asarray(x, dtype=float)
    return float(np.sqrt(np.mean(x * x))) if x.size else float("nan")


def tracking_errors(log) -> dict[str, np.ndarray]:
    """eta_d - eta per tracked coordinate over every row (m, rad; the heading error wrapped to
    [-pi, pi)), as time series for figures: the same errors the metrics kernel accumulates."""
    eta, eta_d = log["eta"], log["eta_d"]
    e = eta_d - eta
    return {"x": e[:, 0], "y": e[:, 1], "z": e[:, 2], "psi": wrap_angle(e[:, 5])}


__all__ = ["METRIC_ACC", "MA_ROWS", "MA_FINITE", "MA_LAST_T", "MA_SUM", "MA_COMP", "MA_MAX_ABS", "MA_DEPTH_MIN",
           "MA_DEPTH_MAX", "MA_PREV", "MA_SIZE",
           "MS_X", "MS_Y", "MS_Z", "MS_PSI", "MS_POS", "MS_SAT", "MS_SCALE", "MS_THRUST",
           "MS_ERR", "MS_TV_AMP", "MS_TV_ZERO", "MS_NEAR_PI", "MS_SIGN", "NEAR_PI_MIN", "COMMAND_METRICS",
           "N_SUMS", "metrics_reset_kernel", "metrics_accumulate_kernel", "metrics_accumulate_rows_kernel",
           "metrics_accumulate_batch_kernel",
           "metrics_acc", "metrics_from_acc", "compute_metrics", "rms", "tracking_errors"]
