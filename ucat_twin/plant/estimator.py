"""The robot's state estimator: a Kalman filter fed by delayed position fixes (no MuJoCo here).

Model (Twin; the paper's robot gets its position from the camera's marker fixes at 10 Hz, Sec.
4.1, and does not say how velocities are obtained):

* x and y (earth frame, NED): each a constant-velocity model, state [p, v], with continuous
  white-noise acceleration of spectral density q_xy (Bar-Shalom, Li, Kirubarajan 2001, Sec.
  6.2.2: F = [[1, T], [0, 1]], Q = q [[T^3/3, T^2/2], [T^2/2, T]] per control tick T). Rule for
  q (ibid.): the velocity change over one fix period T_f, sqrt(q T_f), of the order of the
  largest acceleration times T_f, so q_xy = a^2 T_f with a = ``estimator_accel``.
  Measured by the position fixes (x, y), std ``fix_std`` (absent: ``position_noise``, floor
  FIX_STD_FLOOR, for fixes from the true state; CAMERA_FIX_STD for the camera).
* z: the same model, measured by the pressure sensor at every tick (std ``depth_noise``, floor
  DEPTH_STD_FLOOR, a pressure sensor's resolution); q_z = a^2 T.
* attitude and body rates: the IMU's (the sensor model's attitude and rate channels, with their
  noise), passed through; the estimated linear body velocity is R(Theta)^T (vx, vy, vz) with the
  IMU's attitude (Eq. 2, Fossen's zyx rotation).

The filter starts at tick 0 from the robot's start (it is placed at a known pose, at rest) with
P0 = diag(fix_std^2, P0_VEL_STD^2) per horizontal axis and diag(depth std^2, P0_VEL_STD^2) in z.

Latency and out-of-sequence fusion: a fix of image time t_i arrives at t_r = t_i + latency (a
queue of pending fixes). The filter keeps a ring buffer of the last RING ticks: the predicted
(prior) state and covariance of x and y at each tick and the fix fused at it. A fix due at tick
k is stored at its image tick k_i = round(t_i / T) and the filter replayed from k_i to k: prior
at k_i, update with the fix, predict, update with any later stored fix, ... So the estimate at
k equals, operation for operation, that of a filter that had received the same fixes at their
image times (tests/test_estimator.py checks it bit for bit). A fix older than the ring is
discarded (counted); the scenario refuses a latency the ring cannot hold.

Compiled: :func:`estimator_kernel` runs inside the sensors' kernel after the measurement, so it
sits between the sensors and the controller in the engine's pre-tick, and overwrites the
measurement row's position (and, with ``velocity_source = "estimated"``, the linear velocity).

EST_P (float64, EST_P_SIZE): on, camera, est_vel, T, latency, q_xy, q_z, r_xy, r_z, p0_pos,
p0_vel, p0_z, period (fix period, s).
EST_S (float64, EST_S_SIZE): see :data:`EST_S`'s fields; the per-tick outputs (err: estimate
minus truth of x, y, z, u, v, w; fix_err, fix_fused: the horizontal error of the fixes fused at
this tick and their count) are what the run log's estimator columns hold; the statistics
(frames, fixes, dropped, ...) and the histogram of fix errors give the run's fix_error metrics.
"""

from __future__ import annotations

import math

import numpy as np

from ucat_twin.core.jit import njit
from ucat_twin.core.layout import Layout

RING = 128
"""Ticks of the out-of-sequence ring buffer (1.28 s at the 100 Hz control rate)."""
QUEUE = 8
"""Pending fixes (received by the camera, not yet due) a filter holds."""
SLOT = 13
"""Per ring tick: prior x state (2), y state (2), prior P of x (3: p_pp, p_pv, p_vv), of y (3),
fix present (1), fix x, y (2)."""
QREC = 6
"""Per pending fix: t_image, t_ready, x, y, error x, error y (against the truth at t_image)."""
HIST_BINS = 500
HIST_BIN = 0.001
"""m: the fix-error histogram's bins (1 mm up to 0.5 m, then one overflow bin): the p95 is
quoted as the upper edge of the bin that holds it (capped by the largest error)."""

FIX_STD_FLOOR = 0.001
"""m: the filter's std of a fix from the true state when position_noise is 0 (a 1 mm floor: a
Kalman gain of exactly one would make the velocity a raw difference of fixes)."""
CAMERA_FIX_STD = 0.005
"""m: the filter's std of a camera fix: the camera's horizontal round-trip bound with at least
ten markers in view (tests/test_camera.py, POS_TOL_M; measured there at most 1.4 mm), a bound
fixed before any lap ran with the camera in the loop."""
DEPTH_STD_FLOOR = 0.002
"""m: the pressure sensor's std floor when depth_noise is 0: a 0.2 mbar resolution
(MS5837-class sensors) is 2 mm of water."""
P0_VEL_STD = 0.05
"""m/s: the start's velocity std (the robot starts at rest, placed by hand)."""
DEFAULT_ACCEL = 0.8
"""m/s^2: the filter's largest acceleration (q rule above): two fins' peak thrust, about 9.2 N
each at A = 1.2 rad, over the derived plant's surge inertia (rigid + added), 22.5 kg."""

EST_P = Layout(("on", 1), ("camera", 1), ("est_vel", 1), ("T", 1), ("latency", 1), ("q_xy", 1), ("q_z", 1),
               ("r_xy", 1), ("r_z", 1), ("p0_pos", 1), ("p0_vel", 1), ("p0_z", 1), ("period", 1))
EST_S = Layout(
    ("init", 1), ("k_last", 1), ("xs", 4), ("pxy", 6), ("zs", 2), ("pz", 3), ("next_frame", 1),
    ("nq", 1), ("queue", QUEUE * QREC),
    ("err", 6), ("fix_err", 1), ("fix_fused", 1),
    ("frames", 1), ("fixes", 1), ("dropped", 1), ("fused", 1), ("stale", 1), ("sum_err", 1), ("sum_err2", 1),
    ("max_err", 1), ("sum_latency", 1), ("max_latency", 1), ("sum_est2", 6), ("est_ticks", 1),
    ("hist", HIST_BINS + 1), ("ring", RING * SLOT),
)
EST_P_SIZE = EST_P.size
EST_S_SIZE = EST_S.size
EP_ON, EP_CAMERA, EP_EST_VEL, EP_T, EP_LATENCY = (EST_P.offset(n) for n in ("on", "camera", "est_vel", "T", "latency"))
EP_Q_XY, EP_Q_Z, EP_R_XY, EP_R_Z = (EST_P.offset(n) for n in ("q_xy", "q_z", "r_xy", "r_z"))
EP_P0_POS, EP_P0_VEL, EP_P0_Z, EP_PERIOD = (EST_P.offset(n) for n in ("p0_pos", "p0_vel", "p0_z", "period"))
ES_INIT, ES_K_LAST, ES_XS, ES_PXY, ES_ZS, ES_PZ = (EST_S.offset(n) for n in ("init", "k_last", "xs", "pxy", "zs", "pz"))
ES_NEXT_FRAME, ES_NQ, ES_QUEUE = EST_S.offset("next_frame"), EST_S.offset("nq"), EST_S.offset("queue")
ES_ERR, ES_FIX_ERR, ES_FIX_FUSED = EST_S.offset("err"), EST_S.offset("fix_err"), EST_S.offset("fix_fused")
ES_FRAMES, ES_FIXES, ES_DROPPED, ES_FUSED, ES_STALE = (EST_S.offset(n) for n in ("frames", "fixes", "dropped",
                                                                              "fused", "stale"))
ES_SUM_ERR, ES_SUM_ERR2, ES_MAX_ERR = EST_S.offset("sum_err"), EST_S.offset("sum_err2"), EST_S.offset("max_err")
ES_SUM_LAT, ES_MAX_LAT = EST_S.offset("sum_latency"), EST_S.offset("max_latency")
ES_HIST, ES_RING = EST_S.offset("hist"), EST_S.offset("ring")
ES_SUM_EST2, ES_EST_TICKS = EST_S.offset("sum_est2"), EST_S.offset("est_ticks")


def estimator_params_row(*, on: bool, camera: bool, est_vel: bool, control_period: float, latency: float,
                         accel: float, fix_period: float, fix_std: float, depth_std: float) -> np.ndarray:
    """The EST_P row (module docstring's rules for q and the noises)."""
    T = float(control_period)
    return EST_P.pack(on=float(on), camera=float(camera), est_vel=float(est_vel), T=T, latency=float(latency),
                      q_xy=accel * accel * fix_period, q_z=accel * accel * T, r_xy=fix_std * fix_std,
                      r_z=depth_std * depth_std, p0_pos=fix_std * fix_std, p0_vel=P0_VEL_STD * P0_VEL_STD,
                      p0_z=depth_std * depth_std, period=float(fix_period))


# ------------------------------------------------------------------------------------ kernels
@njit
def _predict(x, P, o, po, T, q):
    """One CV prediction of the axis at x[o:o+2], covariance (pp, pv, vv) at P[po:po+3]."""
    p, v = x[o], x[o + 1]
    a, b, c = P[po], P[po + 1], P[po + 2]
    x[o] = p + T * v
    # F P F^T + Q, F = [[1, T], [0, 1]]
    P[po] = a + 2.0 * T * b + T * T * c + q * T * T * T / 3.0
    P[po + 1] = b + T * c + q * T * T / 2.0
    P[po + 2] = c + q * T


@njit
def _update(x, P, o, po, m, r):
    """Kalman update of the axis with a measurement m of its position, variance r."""
    a, b, c = P[po], P[po + 1], P[po + 2]
    s = a + r
    k0, k1 = a / s, b / s
    innov = m - x[o]
    x[o] += k0 * innov
    x[o + 1] += k1 * innov
    # Joseph-free form (P - K H P), symmetric by construction
    P[po] = a - k0 * a
    P[po + 1] = b - k0 * b
    P[po + 2] = c - k1 * b


@njit
def _save_slot(es, k, x, P, has, mx, my):
    s = ES_RING + (k % RING) * SLOT
    for j in range(4):
        es[s + j] = x[j]
    for j in range(6):
        es[s + 4 + j] = P[j]
    es[s + 10] = has
    es[s + 11] = mx
    es[s + 12] = my


@njit
def _replay(ep, es, k_i, k, x, P):
    """The x, y filter from the prior stored at tick k_i to the posterior at tick k (x, P out),
    re-storing the priors of ticks k_i + 1 .. k."""
    T, q, r = ep[EP_T], ep[EP_Q_XY], ep[EP_R_XY]
    s = ES_RING + (k_i % RING) * SLOT
    for j in range(4):
        x[j] = es[s + j]
    for j in range(6):
        P[j] = es[s + 4 + j]
    kk = k_i
    while True:
        s = ES_RING + (kk % RING) * SLOT
        if es[s + 10] != 0.0:
            _update(x, P, 0, 0, es[s + 11], r)
            _update(x, P, 2, 3, es[s + 12], r)
        if kk >= k:
            break
        _predict(x, P, 0, 0, T, q)
        _predict(x, P, 2, 3, T, q)
        kk += 1
        s = ES_RING + (kk % RING) * SLOT
        for j in range(4):
            es[s + j] = x[j]
        for j in range(6):
            es[s + 4 + j] = P[j]


@njit
def push_fix_kernel(es, t_image, t_ready, x, y, ex, ey) -> int:
    """Queue a fix (image time, ready time, x, y and its error against the truth at the image
    time); returns 0, or 1 when the queue was full (the fix is counted as dropped)."""
    n = int(es[ES_NQ])
    if n >= QUEUE:
        es[ES_DROPPED] += 1.0
        return 1
    o = ES_QUEUE + n * QREC
    es[o], es[o + 1], es[o + 2], es[o + 3], es[o + 4], es[o + 5] = t_image, t_ready, x, y, ex, ey
    es[ES_NQ] = n + 1
    es[ES_FIXES] += 1.0
    e = math.sqrt(ex * ex + ey * ey)
    es[ES_SUM_ERR] += e
    es[ES_SUM_ERR2] += e * e
    if e > es[ES_MAX_ERR]:
        es[ES_MAX_ERR] = e
    lat = t_ready - t_image
    es[ES_SUM_LAT] += lat
    if lat > es[ES_MAX_LAT]:
        es[ES_MAX_LAT] = lat
    b = int(e / HIST_BIN)
    if b > HIST_BINS:
        b = HIST_BINS
    es[ES_HIST + b] += 1.0
    return 0


@njit
def estimator_kernel(ep, es, t, eta, nu, fix_new, fix_x, fix_y, meas_out, m_eta, m_nu, m_fresh):
    """Tick at time t of the filter: predict to t, queue the sensors' new fix (fix_new: one taken
    from the true state at this tick), update z with the depth in meas_out, fuse the due fixes
    (out of sequence, module docstring), write the estimate into meas_out (the MEAS row:
    position at m_eta, linear velocity at m_nu when estimated, fresh flag at m_fresh) and the
    per-tick outputs (estimate minus the true eta, nu)."""
    T = ep[EP_T]
    k = int(math.floor(t / T + 0.5))
    x = es[ES_XS:ES_XS + 4]
    P = es[ES_PXY:ES_PXY + 6]
    zs = es[ES_ZS:ES_ZS + 2]
    pz = es[ES_PZ:ES_PZ + 3]
    if es[ES_INIT] == 0.0:
        x[0], x[1], x[2], x[3] = eta[0], 0.0, eta[1], 0.0
        P[0], P[1], P[2] = ep[EP_P0_POS], 0.0, ep[EP_P0_VEL]
        P[3], P[4], P[5] = ep[EP_P0_POS], 0.0, ep[EP_P0_VEL]
        zs[0], zs[1] = eta[2], 0.0
        pz[0], pz[1], pz[2] = ep[EP_P0_Z], 0.0, ep[EP_P0_VEL]
        es[ES_INIT] = 1.0
        es[ES_K_LAST] = k
        _save_slot(es, k, x, P, 0.0, 0.0, 0.0)
    else:
        kl = int(es[ES_K_LAST])
        while kl < k:
            _predict(x, P, 0, 0, T, ep[EP_Q_XY])
            _predict(x, P, 2, 3, T, ep[EP_Q_XY])
            _predict(zs, pz, 0, 0, T, ep[EP_Q_Z])
            kl += 1
            _save_slot(es, kl, x, P, 0.0, 0.0, 0.0)
        es[ES_K_LAST] = k
    if fix_new:
        es[ES_FRAMES] += 1.0
        push_fix_kernel(es, t, t + ep[EP_LATENCY], fix_x, fix_y, fix_x - eta[0], fix_y - eta[1])
    # depth: the pressure sensor, now
    _update(zs, pz, 0, 0, meas_out[m_eta + 2], ep[EP_R_Z])
    # the due fixes, in the order they were queued
    fused = 0
    fix_err = 0.0
    n = int(es[ES_NQ])
    j = 0
    while j < n:
        o = ES_QUEUE + j * QREC
        if es[o + 1] <= t + 1e-9:
            k_i = int(math.floor(es[o] / T + 0.5))
            if k_i > k:
                k_i = k
            if k - k_i >= RING:
                es[ES_STALE] += 1.0
            else:
                s = ES_RING + (k_i % RING) * SLOT
                es[s + 10], es[s + 11], es[s + 12] = 1.0, es[o + 2], es[o + 3]
                _replay(ep, es, k_i, k, x, P)
                fused += 1
                fix_err += math.sqrt(es[o + 4] * es[o + 4] + es[o + 5] * es[o + 5])
            for jj in range(j + 1, n):  # remove entry j, keep the order
                for c in range(QREC):
                    es[ES_QUEUE + (jj - 1) * QREC + c] = es[ES_QUEUE + jj * QREC + c]
            n -= 1
        else:
            j += 1
    es[ES_NQ] = n
    es[ES_FUSED] += fused
    es[ES_FIX_FUSED] = fused
    es[ES_FIX_ERR] = fix_err / fused if fused > 0 else 0.0
    # the measurement row the controller reads
    meas_out[m_eta] = x[0]
    meas_out[m_eta + 1] = x[2]
    meas_out[m_eta + 2] = zs[0]
    # the estimated linear velocity in the body frame: R^T (vx, vy, vz) with the IMU's attitude
    cf, sf = math.cos(meas_out[m_eta + 3]), math.sin(meas_out[m_eta + 3])
    ct, st = math.cos(meas_out[m_eta + 4]), math.sin(meas_out[m_eta + 4])
    cp, sp = math.cos(meas_out[m_eta + 5]), math.sin(meas_out[m_eta + 5])
    vx, vy, vz = x[1], x[3], zs[1]
    # R (Eq. 2, Fossen zyx) columns = body axes in the earth frame; R^T v = their dot products
    u = cp * ct * vx + sp * ct * vy - st * vz
    v = (cp * st * sf - sp * cf) * vx + (sp * st * sf + cp * cf) * vy + ct * sf * vz
    w = (cp * st * cf + sp * sf) * vx + (sp * st * cf - cp * sf) * vy + ct * cf * vz
    if ep[EP_EST_VEL] != 0.0:
        meas_out[m_nu] = u
        meas_out[m_nu + 1] = v
        meas_out[m_nu + 2] = w
    meas_out[m_fresh] = 1.0 if fused > 0 else 0.0
    es[ES_ERR] = x[0] - eta[0]
    es[ES_ERR + 1] = x[2] - eta[1]
    es[ES_ERR + 2] = zs[0] - eta[2]
    es[ES_ERR + 3] = u - nu[0]
    es[ES_ERR + 4] = v - nu[1]
    es[ES_ERR + 5] = w - nu[2]
    for j in range(6):
        es[ES_SUM_EST2 + j] += es[ES_ERR + j] * es[ES_ERR + j]
    es[ES_EST_TICKS] += 1.0


# ------------------------------------------------------------------------------------ results
def fix_error_summary(es: np.ndarray) -> dict:
    """metrics.json's ``fix_error``: the fixes' horizontal error against the truth at their image
    time (mean, p95: upper edge of its 1 mm bin capped by the max, max; m), frames, fixes,
    detection rate (fixes / frames), dropped, fused, stale, latency (mean, max; s)."""
    es = np.asarray(es, dtype=float)
    frames, fixes = float(es[ES_FRAMES]), float(es[ES_FIXES])
    out = {"frames": int(frames), "fixes": int(fixes), "dropped": int(es[ES_DROPPED]), "fused": int(es[ES_FUSED]),
           "stale": int(es[ES_STALE]), "detection_rate": fixes / frames if frames > 0 else 0.0}
    if fixes > 0:
        hist = es[ES_HIST:ES_HIST + HIST_BINS + 1]
        c = np.cumsum(hist)
        b = int(np.searchsorted(c, 0.95 * fixes))
        mx = float(es[ES_MAX_ERR])
        out.update(mean_m=float(es[ES_SUM_ERR]) / fixes, p95_m=min((b + 1) * HIST_BIN, mx), max_m=mx,
                   rms_m=math.sqrt(float(es[ES_SUM_ERR2]) / fixes),
                   latency_mean_s=float(es[ES_SUM_LAT]) / fixes, latency_max_s=float(es[ES_MAX_LAT]))
    else:
        out.update(mean_m=0.0, p95_m=0.0, max_m=0.0, rms_m=0.0, latency_mean_s=0.0, latency_max_s=0.0)
    return out


def estimate_error_summary(es: np.ndarray) -> dict:
    """metrics.json's ``estimator``: the RMS over the run's ticks of the estimate minus the truth
    (position x, y, z in m; linear body velocity u, v, w in m/s) and the tick count."""
    es = np.asarray(es, dtype=float)
    n = float(es[ES_EST_TICKS])
    names = ("x", "y", "z", "u", "v", "w")
    rms = {f"rms_{c}": (math.sqrt(float(es[ES_SUM_EST2 + j]) / n) if n > 0 else 0.0) for j, c in enumerate(names)}
    return {"ticks": int(n), **rms}


def xy_covariance(es: np.ndarray) -> np.ndarray:
    """The filter's current (2, 2, 2) covariances [[pp, pv], [pv, vv]] of x and y."""
    P = np.asarray(es)[ES_PXY:ES_PXY + 6]
    return np.array([[[P[0], P[1]], [P[1], P[2]]], [[P[3], P[4]], [P[4], P[5]]]])


__all__ = ["EST_P", "EST_S", "EST_P_SIZE", "EST_S_SIZE", "RING", "QUEUE", "estimator_kernel", "push_fix_kernel",
           "estimator_params_row", "fix_error_summary", "estimate_error_summary", "xy_covariance", "FIX_STD_FLOOR", "CAMERA_FIX_STD",
           "DEPTH_STD_FLOOR", "P0_VEL_STD", "DEFAULT_ACCEL"]
