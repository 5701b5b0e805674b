"""The twin's per-tick arithmetic as compiled kernels over one simulation's packed rows.

One control tick k (from t = k T to (k + 1) T, T the control period) of one simulation is::

    plant_pre_kernel(pp, ps, k, amp, zero, act, ctrl, xfrc)      # set-points and the hull's wrench
    mj_step(model, data, nstep=n)                                 # or mujoco.batch over N sims
    code = diverged_one_kernel(qvel, warn, warn0)                 # or diverged_kernel over N sims
    plant_post_kernel(pp, ps, k, qpos, qvel, mocap_pos)           # re-anchor, state, thrust lock-in

``pp`` is the PLANT_P row (never changed by a tick; :class:`ucat_twin.plant.twin.Twin` rewrites it
only in ``reset``, ``set_current`` and ``set_external_wrench``), ``ps`` the PLANT_S row (the tick's
state); the MuJoCo arrays are one simulation's (``MjData`` fields, or row ``i`` of
``mujoco.batch.Batch.bind`` arrays): ``act`` (na,), ``ctrl`` (nu,), ``xfrc`` (nbody, 6),
``qpos`` (nq,), ``qvel`` (nv,), ``mocap_pos`` (nmocap, 3). Model addresses are slots of PLANT_P
(integers stored as floats). The equations and their reasons are in the module docstring of
:mod:`ucat_twin.plant.twin` (Eq. 4 fin drive along the chord, the added-mass frame term with its
Adams-Bashforth 2 extrapolation, the drag-model thrust of the realised fin motion, Eq. 5's
directions); every frame conversion comes from :mod:`ucat_twin.core.frames` (``*_nb`` helpers).

PLANT_P (float64, PLANT_P_SIZE), fixed layout:
  omega (1, rad/s), tc (1, s: control period), k_thrust (1, N: drag-model constant),
  n_window (1: lock-in window length, 2..PLANT_MAX_WINDOW), periodic (1: 1.0 when the window is a
  whole cycle), wrench (48: the (6, 8) fin wrench map, column c (H_1..H_4, V_1..V_4) at
  [6 c, 6 c + 6)), added_lin (3, kg: X_udot, Y_vdot, Z_wdot), basis (3 x PLANT_MAX_WINDOW: rows
  mean, sin, cos weights of the periodic lock-in, row r at [r * MAXW, r * MAXW + n)),
  current (3, m/s NED), has_current (1), external (6, N / N m body wrench), has_external (1),
  clamped (1), anchor_quat (4, MuJoCo wxyz, the rig's anchor attitude), act_adr (4: servo
  activation addresses), servo_id (4), damper_id (4: ctrl addresses), hinge_q (4: qpos addresses),
  hull_q (1: qpos address of the ball joint; slides follow), hull_v (1: dof address of the ball),
  hull_body (1: xfrc row), mocap (1: mocap row of the anchor).
PLANT_S (float64, PLANT_S_SIZE):
  tick (1: ticks done), eta (6), nu (6), r (9: R_mj row-major), fin_angle (4), amp (4),
  zero (4: the Eq. 4 command applied), stuck (4: 1.0 = stuck), stuck_angle (4), effectiveness (4),
  ring (PLANT_MAX_WINDOW x 4: slot j at [4 j, 4 j + 4)), ring_t (PLANT_MAX_WINDOW, s),
  thrust_body (6: Fossen body wrench of the thrusts for the next tick), frame_prev (3),
  amp_real (4), mean_real (4), thrust (4, N).
"""

from __future__ import annotations

import math

import numpy as np

from ucat_twin.core.frames import body_state_to_ned_nb, body_wrench_to_mj_world_nb, world_ned_to_body_ned_nb
from ucat_twin.core.jit import njit
from ucat_twin.core.layout import Layout
from ucat_twin.core.robot import N_FINS

assert N_FINS == 4, "plant_thrust_kernel's lock-in is written out for four fins"

PLANT_MAX_WINDOW = 512
"""Most control ticks in one lock-in window (one fin cycle, 2 pi / (omega T)): 512 ticks, e.g. a
2.56 s cycle at a 5 ms control period."""

PLANT_P = Layout(
    ("omega", 1), ("tc", 1), ("k_thrust", 1), ("n_window", 1), ("periodic", 1), ("wrench", 48),
    ("added_lin", 3), ("basis", 3 * PLANT_MAX_WINDOW), ("current", 3), ("has_current", 1),
    ("external", 6), ("has_external", 1), ("clamped", 1), ("anchor_quat", 4), ("act_adr", N_FINS),
    ("servo_id", N_FINS), ("damper_id", N_FINS), ("hinge_q", N_FINS), ("hull_q", 1), ("hull_v", 1), ("hull_body", 1),
    ("mocap", 1),
)
PLANT_S = Layout(
    ("tick", 1), ("eta", 6), ("nu", 6), ("r", 9), ("fin_angle", N_FINS), ("amp", N_FINS), ("zero", N_FINS),
    ("stuck", N_FINS), ("stuck_angle", N_FINS), ("effectiveness", N_FINS), ("ring", N_FINS * PLANT_MAX_WINDOW),
    ("ring_t", PLANT_MAX_WINDOW), ("thrust_body", 6), ("frame_prev", 3), ("amp_real", N_FINS),
    ("mean_real", N_FINS), ("thrust", N_FINS),
)
PLANT_P_SIZE = PLANT_P.size
PLANT_S_SIZE = PLANT_S.size

PP_OMEGA = PLANT_P.offset("omega")
PP_TC = PLANT_P.offset("tc")
PP_K = PLANT_P.offset("k_thrust")
PP_NWIN = PLANT_P.offset("n_window")
PP_PERIODIC = PLANT_P.offset("periodic")
PP_WRENCH = PLANT_P.offset("wrench")
PP_ADDED = PLANT_P.offset("added_lin")
PP_BASIS = PLANT_P.offset("basis")
PP_CURRENT = PLANT_P.offset("current")
PP_HAS_CURRENT = PLANT_P.offset("has_current")
PP_EXTERNAL = PLANT_P.offset("external")
PP_HAS_EXTERNAL = PLANT_P.offset("has_external")
PP_CLAMPED = PLANT_P.offset("clamped")
PP_ANCHOR_QUAT = PLANT_P.offset("anchor_quat")
PP_ACT = PLANT_P.offset("act_adr")
PP_SERVO = PLANT_P.offset("servo_id")
PP_DAMPER = PLANT_P.offset("damper_id")
PP_HINGE_Q = PLANT_P.offset("hinge_q")
PP_HULL_Q = PLANT_P.offset("hull_q")
PP_HULL_V = PLANT_P.offset("hull_v")
PP_HULL_BODY = PLANT_P.offset("hull_body")
PP_MOCAP = PLANT_P.offset("mocap")

PS_TICK = PLANT_S.offset("tick")
PS_ETA = PLANT_S.offset("eta")
PS_NU = PLANT_S.offset("nu")
PS_R = PLANT_S.offset("r")
PS_FIN = PLANT_S.offset("fin_angle")
PS_AMP = PLANT_S.offset("amp")
PS_ZERO = PLANT_S.offset("zero")
PS_STUCK = PLANT_S.offset("stuck")
PS_STUCK_ANGLE = PLANT_S.offset("stuck_angle")
PS_EFF = PLANT_S.offset("effectiveness")
PS_RING = PLANT_S.offset("ring")
PS_RING_T = PLANT_S.offset("ring_t")
PS_THRUST_BODY = PLANT_S.offset("thrust_body")
PS_FRAME_PREV = PLANT_S.offset("frame_prev")
PS_AMP_REAL = PLANT_S.offset("amp_real")
PS_MEAN_REAL = PLANT_S.offset("mean_real")
PS_THRUST = PLANT_S.offset("thrust")

DIVERGED_OK = 0
DIVERGED_NONFINITE = 1
"""Codes of :func:`diverged_one_kernel`: 0 fine, 1 a non-finite qvel, 2 + k MuJoCo warning k
(``mujoco.mjtWarning`` value k) counted since ``warn0``."""
DIVERGED_WARNING = 2


@njit
def plant_pre_kernel(pp, ps, tick, amp, zero, act, ctrl, xfrc) -> None:
    """Start of control tick ``tick`` (t0 = tick T): the Eq. 4 set-points of the fin servos along
    the chord of the sine over the tick (activation phi_i(t0), rate (phi_i(t0 + T) - phi_i(t0)) / T,
    stuck fins held with rate 0) and the hull's applied wrench (drag-model thrusts + external
    wrench + the added mass's frame term, AB2-extrapolated to the tick's middle), body -> MuJoCo
    world. ``amp``/``zero`` (4,) are the command (stored into ps); writes act, ctrl, xfrc."""
    tc = pp[PP_TC]
    omega = pp[PP_OMEGA]
    t0 = tick * tc
    # --- fin drive (Eq. 4) along the chord of the sine over this tick
    s0 = math.sin(omega * t0)
    chord = (math.sin(omega * (t0 + tc)) - s0) / tc
    for i in range(N_FINS):
        a = amp[i]
        z = zero[i]
        ps[PS_AMP + i] = a
        ps[PS_ZERO + i] = z
        target0 = a * s0 + z
        rate = a * chord
        if ps[PS_STUCK + i] != 0.0:
            target0 = ps[PS_STUCK_ANGLE + i]
            rate = 0.0
        act[int(pp[PP_ACT + i])] = target0
        ctrl[int(pp[PP_SERVO + i])] = rate
        ctrl[int(pp[PP_DAMPER + i])] = rate

    # --- frame term of the added mass: -M_A (omega x (nu + c_b)), Fossen body
    r = ps[PS_R:PS_R + 9]
    u, v, w = ps[PS_NU], ps[PS_NU + 1], ps[PS_NU + 2]
    p, q, rr = ps[PS_NU + 3], ps[PS_NU + 4], ps[PS_NU + 5]
    if pp[PP_HAS_CURRENT] != 0.0:  # + the current seen from the body
        cu, cv, cw = world_ned_to_body_ned_nb(pp[PP_CURRENT], pp[PP_CURRENT + 1], pp[PP_CURRENT + 2], r)
        u, v, w = u + cu, v + cv, w + cw
    m0, m1, m2 = pp[PP_ADDED], pp[PP_ADDED + 1], pp[PP_ADDED + 2]
    fx = -m0 * (q * w - rr * v)
    fy = -m1 * (rr * u - p * w)
    fz = -m2 * (p * v - q * u)
    # held for the whole tick: extrapolated to the tick's middle (Adams-Bashforth 2)
    gx, gy, gz = ps[PS_FRAME_PREV], ps[PS_FRAME_PREV + 1], ps[PS_FRAME_PREV + 2]
    ps[PS_FRAME_PREV], ps[PS_FRAME_PREV + 1], ps[PS_FRAME_PREV + 2] = fx, fy, fz
    fx, fy, fz = 1.5 * fx - 0.5 * gx, 1.5 * fy - 0.5 * gy, 1.5 * fz - 0.5 * gz

    # --- thrust (+ external) + frame term: body wrench (Fossen) -> MuJoCo world (core.frames)
    X, Y, Z = ps[PS_THRUST_BODY], ps[PS_THRUST_BODY + 1], ps[PS_THRUST_BODY + 2]
    K, M, N = ps[PS_THRUST_BODY + 3], ps[PS_THRUST_BODY + 4], ps[PS_THRUST_BODY + 5]
    if pp[PP_HAS_EXTERNAL] != 0.0:
        X, Y, Z = X + pp[PP_EXTERNAL], Y + pp[PP_EXTERNAL + 1], Z + pp[PP_EXTERNAL + 2]
        K, M, N = K + pp[PP_EXTERNAL + 3], M + pp[PP_EXTERNAL + 4], N + pp[PP_EXTERNAL + 5]
    body_wrench_to_mj_world_nb(X + fx, Y + fy, Z + fz, K, M, N, r, xfrc[int(pp[PP_HULL_BODY])])


@njit
def plant_state_kernel(pp, ps, qpos, qvel, mocap_pos) -> None:
    """Read the hull's state and re-anchor: anchor <- hull position, slides <- 0, slide rates <-
    the body-frame velocity (the physical state does not change; on the clamped rig the anchor
    holds). Writes eta, nu, R, fin angles into ps (and qpos, qvel, mocap_pos when re-anchoring)."""
    qb = int(pp[PP_HULL_Q])
    vb = int(pp[PP_HULL_V])
    mc = int(pp[PP_MOCAP])
    qw, qx, qy, qz = qpos[qb], qpos[qb + 1], qpos[qb + 2], qpos[qb + 3]
    sx, sy, sz = qpos[qb + 4], qpos[qb + 5], qpos[qb + 6]
    wx, wy, wz = qvel[vb], qvel[vb + 1], qvel[vb + 2]
    ux, uy, uz = qvel[vb + 3], qvel[vb + 4], qvel[vb + 5]
    # body-frame velocity of the hull origin: s' + omega x s
    bu, bv, bw = ux + wy * sz - wz * sy, uy + wz * sx - wx * sz, uz + wx * sy - wy * sx
    clamped = pp[PP_CLAMPED] != 0.0
    if clamped:  # quaternion product anchor * ball
        aw, ax_, ay_, az_ = pp[PP_ANCHOR_QUAT], pp[PP_ANCHOR_QUAT + 1], pp[PP_ANCHOR_QUAT + 2], pp[PP_ANCHOR_QUAT + 3]
        qw, qx, qy, qz = (
            aw * qw - ax_ * qx - ay_ * qy - az_ * qz,
            aw * qx + ax_ * qw + ay_ * qz - az_ * qy,
            aw * qy - ax_ * qz + ay_ * qw + az_ * qx,
            aw * qz + ax_ * qy - ay_ * qx + az_ * qw,
        )
    ax, ay, az = mocap_pos[mc, 0], mocap_pos[mc, 1], mocap_pos[mc, 2]
    eta = ps[PS_ETA:PS_ETA + 6]
    r = ps[PS_R:PS_R + 9]
    body_state_to_ned_nb(ax, ay, az, qw, qx, qy, qz, bu, bv, bw, wx, wy, wz, eta, ps[PS_NU:PS_NU + 6], r)
    if sx != 0.0 or sy != 0.0 or sz != 0.0:
        ax += r[0] * sx + r[1] * sy + r[2] * sz  # world position = anchor + R s (MuJoCo)
        ay += r[3] * sx + r[4] * sy + r[5] * sz
        az += r[6] * sx + r[7] * sy + r[8] * sz
        eta[0], eta[1], eta[2] = ax, -ay, -az
        if not clamped:
            mocap_pos[mc, 0], mocap_pos[mc, 1], mocap_pos[mc, 2] = ax, ay, az
            qpos[qb + 4], qpos[qb + 5], qpos[qb + 6] = 0.0, 0.0, 0.0
            qvel[vb + 3], qvel[vb + 4], qvel[vb + 5] = bu, bv, bw
    for i in range(N_FINS):
        ps[PS_FIN + i] = qpos[int(pp[PP_HINGE_Q + i])]


@njit
def lstsq_sincos_kernel(ph, y, n, coef) -> None:
    """Least-squares fit y_j ~ mean + a sin(ph_j) + b cos(ph_j) over rows j < n (ph (>= n,),
    y (>= n, 4) as a flat (>= 4 n,) array, row j at [4 j, 4 j + 4)), minimum-norm when the rows are
    rank-deficient, as ``numpy.linalg.lstsq(x, y, rcond=None)`` gives it: Givens QR of [x | y]
    row by row, then a one-sided Jacobi SVD of the 3 x 3 R, singular values <= eps max(n, 3)
    s_max dropped. Writes coef (12,): mean (4), a (4), b (4)."""
    t = np.zeros((3, 7))
    row = np.zeros(7)
    for j in range(n):
        row[0] = 1.0
        row[1] = math.sin(ph[j])
        row[2] = math.cos(ph[j])
        for c in range(N_FINS):
            row[3 + c] = y[4 * j + c]
        for k in range(3):
            b = row[k]
            if b == 0.0:
                continue
            a = t[k, k]
            h = math.hypot(a, b)
            cs, sn = a / h, b / h
            for c in range(k, 7):
                tk, rc = t[k, c], row[c]
                t[k, c] = cs * tk + sn * rc
                row[c] = -sn * tk + cs * rc
    # one-sided Jacobi on the columns of R (3 x 3): R V = U S
    v = np.eye(3)
    for _sweep in range(60):
        rotated = False
        for p in range(2):
            for q in range(p + 1, 3):
                alpha = t[0, p] * t[0, p] + t[1, p] * t[1, p] + t[2, p] * t[2, p]
                beta = t[0, q] * t[0, q] + t[1, q] * t[1, q] + t[2, q] * t[2, q]
                gamma = t[0, p] * t[0, q] + t[1, p] * t[1, q] + t[2, p] * t[2, q]
                if gamma == 0.0 or abs(gamma) <= 2.220446049250313e-16 * math.sqrt(alpha * beta):
                    continue
                rotated = True
                zeta = (beta - alpha) / (2.0 * gamma)
                tt = (1.0 if zeta >= 0.0 else -1.0) / (abs(zeta) + math.sqrt(1.0 + zeta * zeta))
                cs = 1.0 / math.sqrt(1.0 + tt * tt)
                sn = cs * tt
                for k in range(3):
                    tp, tq = t[k, p], t[k, q]
                    t[k, p] = cs * tp - sn * tq
                    t[k, q] = sn * tp + cs * tq
                    vp, vq = v[k, p], v[k, q]
                    v[k, p] = cs * vp - sn * vq
                    v[k, q] = sn * vp + cs * vq
        if not rotated:
            break
    s = np.zeros(3)
    smax = 0.0
    for c in range(3):
        s[c] = math.sqrt(t[0, c] * t[0, c] + t[1, c] * t[1, c] + t[2, c] * t[2, c])
        smax = max(smax, s[c])
    cut = 2.220446049250313e-16 * max(n, 3) * smax
    for k in range(12):
        coef[k] = 0.0
    for c in range(3):
        if s[c] <= cut or s[c] == 0.0:
            continue
        for f in range(N_FINS):
            # (U_c . C_f) / s_c with U_c = R[:, c] / s_c, C = Q^T y (columns 3.. of t)
            g = (t[0, c] * t[0, 3 + f] + t[1, c] * t[1, 3 + f] + t[2, c] * t[2, 3 + f]) / (s[c] * s[c])
            for k in range(3):
                coef[4 * k + f] += v[k, c] * g


@njit
def plant_thrust_kernel(pp, ps) -> None:
    """Lock-in over the last cycle -> realised amplitude and mean angle -> drag-model thrust
    f_i = K effectiveness_i (1 - cos A_i) along d_i(mean) (Eq. 5's direction) at the hinge point:
    writes amp_real, mean_real, thrust and thrust_body (the body wrench for the next tick)."""
    n = int(pp[PP_NWIN])
    coef = np.zeros(12)  # mean (4), in-phase (4), quadrature (4)
    if pp[PP_PERIODIC] != 0.0:
        # the three projections of the four fins in one pass over the ring, slot by slot: each
        # of the 12 sums still adds its terms in ascending slot order (the same bits as one sum
        # at a time), read once and in memory order
        bm_, bs_, bc_ = PP_BASIS, PP_BASIS + PLANT_MAX_WINDOW, PP_BASIS + 2 * PLANT_MAX_WINDOW
        m0 = m1 = m2 = m3 = 0.0
        s0 = s1 = s2 = s3 = 0.0
        c0 = c1 = c2 = c3 = 0.0
        for j in range(n):
            bm, bs, bc = pp[bm_ + j], pp[bs_ + j], pp[bc_ + j]
            q = PS_RING + 4 * j
            a0, a1, a2, a3 = ps[q], ps[q + 1], ps[q + 2], ps[q + 3]
            m0 += bm * a0
            m1 += bm * a1
            m2 += bm * a2
            m3 += bm * a3
            s0 += bs * a0
            s1 += bs * a1
            s2 += bs * a2
            s3 += bs * a3
            c0 += bc * a0
            c1 += bc * a1
            c2 += bc * a2
            c3 += bc * a3
        coef[0], coef[1], coef[2], coef[3] = m0, m1, m2, m3
        coef[4], coef[5], coef[6], coef[7] = s0, s1, s2, s3
        coef[8], coef[9], coef[10], coef[11] = c0, c1, c2, c3
    else:
        # the window is not a whole cycle: least-squares fit of mean + a sin + b cos
        omega = pp[PP_OMEGA]
        ph = np.empty(n)
        for j in range(n):
            ph[j] = omega * ps[PS_RING_T + j]
        lstsq_sincos_kernel(ph, ps[PS_RING:PS_RING + 4 * n], n, coef)
    k = pp[PP_K]
    for j in range(6):
        ps[PS_THRUST_BODY + j] = 0.0
    for i in range(N_FINS):
        mean = coef[i]
        a = math.hypot(coef[4 + i], coef[8 + i])
        ps[PS_AMP_REAL + i] = a
        ps[PS_MEAN_REAL + i] = mean
        f = k * ps[PS_EFF + i] * (1.0 - math.cos(a))
        ps[PS_THRUST + i] = f
        if f != 0.0:
            h, v = f * math.cos(mean), f * math.sin(mean)
            wh = PP_WRENCH + 6 * i
            wv = PP_WRENCH + 6 * (4 + i)
            for j in range(6):
                ps[PS_THRUST_BODY + j] += pp[wh + j] * h + pp[wv + j] * v


@njit
def plant_post_kernel(pp, ps, tick, qpos, qvel, mocap_pos) -> int:
    """End of control tick ``tick`` (after the physics steps; the same ``tick`` as the pre
    kernel's): the state re-anchored (:func:`plant_state_kernel`), the fin angles into the ring
    (slot tick % n_window, time (tick + 1) T), the thrust lock-in (:func:`plant_thrust_kernel`);
    ps.tick <- tick + 1. Returns 0, or DIVERGED_NONFINITE when the state read is not finite."""
    tc = pp[PP_TC]
    ps[PS_TICK] = tick + 1
    plant_state_kernel(pp, ps, qpos, qvel, mocap_pos)
    n = int(pp[PP_NWIN])
    slot = int(tick) % n
    for i in range(N_FINS):
        ps[PS_RING + 4 * slot + i] = ps[PS_FIN + i]
    if pp[PP_PERIODIC] == 0.0:
        ps[PS_RING_T + slot] = (tick + 1) * tc
    plant_thrust_kernel(pp, ps)
    acc = 0.0
    for j in range(6):
        acc += ps[PS_ETA + j] + ps[PS_NU + j]
    if not math.isfinite(acc):
        return DIVERGED_NONFINITE
    return 0


@njit
def diverged_one_kernel(qvel, warn, warn0) -> int:
    """One simulation's divergence check after its physics steps: DIVERGED_NONFINITE when
    qvel . qvel is not finite, else DIVERGED_WARNING + k for the first MuJoCo warning counter k
    that differs from ``warn0`` (MuJoCo resets the data on a bad qacc, so the counters are the
    reliable signal), else 0."""
    acc = 0.0
    for j in range(qvel.shape[0]):
        acc += qvel[j] * qvel[j]
    if not math.isfinite(acc):
        return DIVERGED_NONFINITE
    for k in range(warn.shape[0]):
        if warn[k] != warn0[k]:
            return DIVERGED_WARNING + k
    return 0


@njit
def diverged_kernel(qvel, warn, warn0, out_code) -> int:
    """:func:`diverged_one_kernel` over N simulations: qvel (N, nv), warn and warn0 (N, k) warning
    counters, out_code (N,) the codes (float64 or int); returns how many diverged."""
    count = 0
    for i in range(qvel.shape[0]):
        c = diverged_one_kernel(qvel[i], warn[i], warn0[i])
        out_code[i] = c
        if c != 0:
            count += 1
    return count


__all__ = [
    "PLANT_MAX_WINDOW", "PLANT_P", "PLANT_S", "PLANT_P_SIZE", "PLANT_S_SIZE",
    "DIVERGED_OK", "DIVERGED_NONFINITE", "DIVERGED_WARNING",
    "plant_pre_kernel", "plant_state_kernel", "plant_thrust_kernel", "plant_post_kernel",
    "lstsq_sincos_kernel", "diverged_one_kernel", "diverged_kernel",
]
