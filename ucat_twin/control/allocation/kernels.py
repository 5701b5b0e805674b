"""The compiled kernels of the allocation (Eqs. 5-32 and 35-39) over packed rows.

Part of :mod:`ucat_twin.control.allocation` (its docstring describes the layouts and kernels)."""

from __future__ import annotations

import math


from ucat_twin.core.jit import njit
from ucat_twin.core.kinematics import wrap_pi_float
from ucat_twin.core.robot import N_FINS
from ucat_twin.control.allocation.heaviside import _HEAVI_NEG, _HEAVI_POS
from ucat_twin.control.allocation.layout import (
    AO_ACHIEVED, AO_AMP, AO_FORCE, AO_NEED_LP, AO_SAT, AO_SCALE, AO_ZERO, METHOD_CONSTRAINED,
    METHOD_HEAVISIDE, PLAN_SIZE, P_A_MAX, P_FAULT, P_F_MAX, P_K_THRUST, P_METHOD, P_ROW_SCALE, P_X_MAP,
    P_ZERO_TOL, _MASK_SLOT,
)
from ucat_twin.control.allocation.matrices import _B_SIGNS


# --------------------------------------------------------------------------------------------
# Kernels


@njit
def _eq32(f, k_thrust, a_max):
    """Eq. 32, A = arccos(1 - f / K) evaluated as 2 asin(sqrt(f / 2K)) (no loss near f = 0),
    capped at a_max; f in [0, f_max]."""
    return min(2.0 * math.asin(math.sqrt(f / (2.0 * k_thrust))), a_max)


@njit
def unit_demand_kernel(plan, tau, u_out):
    """Unit scaling of the demand: tau = m0 * tau_u with |tau_u| <= 1, u = tau_u / row_scale
    (the normalised demand of Eq. 6, unit-scaled), so that nothing overflows or underflows for
    any finite demand (1e-320 ... 1.7e308); everything up to the saturation is positively
    homogeneous. Writes u (6,) into ``u_out``, returns m0 = max |tau_j| (0 for a zero demand)."""
    m0 = 0.0
    for j in range(6):
        a = abs(tau[j])
        if a > m0:
            m0 = a
    m0_safe = m0 if m0 > 0.0 else 1.0
    for j in range(6):
        u_out[j] = (tau[j] / m0_safe) / plan[P_ROW_SCALE + j]
    return m0


@njit
def heaviside_x_kernel(u, x_out):
    """Eqs. 24-31 (self-consistent factor 2): x = [H; V] (8,) of the normalised demand u (6,),
    H_i = h_i / 2, V_i = v_i / 4, as max(u, 0) W+ + min(u, 0) W- (H(0) = 0 never matters)."""
    for i in range(8):
        acc_p = 0.0
        acc_n = 0.0
        for j in range(6):
            uj = u[j]
            acc_p += (uj if uj >= 0.0 else 0.0) * _HEAVI_POS[j, i]
            acc_n += (uj if uj <= 0.0 else 0.0) * _HEAVI_NEG[j, i]
        x_out[i] = acc_p + acc_n


@njit
def wrench_kernel(force, phi, row_scale, out):
    """Eq. 5: the body wrench [X, Y, Z, K, M, N] (6,) of fin forces f_i along zero-directions
    phi_i, via H_i = f_i cos(phi_i), V_i = f_i sin(phi_i) and tau = row_scale * (B [H; V])."""
    h0 = force[0] * math.cos(phi[0])
    h1 = force[1] * math.cos(phi[1])
    h2 = force[2] * math.cos(phi[2])
    h3 = force[3] * math.cos(phi[3])
    v0 = force[0] * math.sin(phi[0])
    v1 = force[1] * math.sin(phi[1])
    v2 = force[2] * math.sin(phi[2])
    v3 = force[3] * math.sin(phi[3])
    for r in range(6):
        b = _B_SIGNS[r]
        acc = ((h0 * b[0] + v0 * b[4]) + (h2 * b[2] + v2 * b[6])) + ((h1 * b[1] + v1 * b[5]) + (h3 * b[3] + v3 * b[7]))
        out[r] = acc * row_scale[r]


@njit
def _fin_norms(out):
    """f_u,i = hypot(H_i, V_i) of x held in out[AO_ZERO:AO_ZERO + 8] into the force slots;
    returns the largest."""
    f_u_max = 0.0
    for i in range(N_FINS):
        f = math.hypot(out[AO_ZERO + i], out[AO_ZERO + 4 + i])
        out[AO_FORCE + i] = f
        if i == 0 or f > f_u_max:
            f_u_max = f
    return f_u_max


@njit
def _finish(plan, gain, f_u_max, prev, has_prev, out):
    """Forces f_i = min(gain f_u,i, f_max) (zero forces below the tolerance, and faulty fins,
    hold the previous direction), zero-directions atan2(V_i, H_i) in (-pi, pi], amplitudes
    (Eq. 32) and the achieved wrench (Eq. 5); x and f_u as left by _fin_norms."""
    f_max = plan[P_F_MAX]
    tol = plan[P_ZERO_TOL] * f_u_max
    k_thrust = plan[P_K_THRUST]
    a_max = plan[P_A_MAX]
    for i in range(N_FINS):
        f_i = out[AO_FORCE + i]
        h = out[AO_ZERO + i]
        v = out[AO_AMP + i]
        f = min(f_i * gain, f_max)
        if f_i <= tol or f <= 0.0 or plan[P_FAULT + i] != 0.0:  # zero force: keep the previous direction
            out[AO_FORCE + i] = 0.0
            out[AO_ZERO + i] = wrap_pi_float(prev[i]) if has_prev != 0 else 0.0
        else:
            out[AO_FORCE + i] = f
            a = math.atan2(v, h)  # Eqs. 16-19, 24-27, 39 read as atan2; in [-pi, pi]
            out[AO_ZERO + i] = a if a > -math.pi else wrap_pi_float(a)
        out[AO_AMP + i] = _eq32(out[AO_FORCE + i], k_thrust, a_max)
    wrench_kernel(out[AO_FORCE:AO_FORCE + 4], out[AO_ZERO:AO_ZERO + 4], plan[P_ROW_SCALE:P_ROW_SCALE + 6],
                  out[AO_ACHIEVED:AO_ACHIEVED + 6])


@njit
def allocate_kernel(plan, tau, prev, has_prev, out):
    """The allocation of one demand ``tau`` (6,) with the plan row ``plan`` into ``out``
    (AO_SIZE,): unit scaling, [H; V] of the plan's method (heaviside / constrained: Eqs. 24-31;
    pseudoinverse: Eq. 7; column elimination: Eqs. 36-37 with Table 2; two_fault: the
    prioritised map), faulty fins zeroed, f_u = |(H, V)| per fin, common-scale saturation
    (gain = min(m0, f_max / max f_u), computed without m0 f_u), forces, directions (Eqs. 38-39
    as atan2), amplitudes (Eq. 32), achieved wrench (Eq. 5). ``prev`` (4,): previous
    zero-directions, used when ``has_prev`` != 0 (else 0 is held). A saturated "constrained"
    demand sets out[AO_NEED_LP] = 1.0 and returns (see allocate_lp)."""
    out[AO_NEED_LP] = 0.0
    u = out[AO_ACHIEVED:AO_ACHIEVED + 6]
    x = out[AO_ZERO:AO_ZERO + 8]
    m0 = unit_demand_kernel(plan, tau, u)
    m0_safe = m0 if m0 > 0.0 else 1.0
    method = plan[P_METHOD]
    if method == METHOD_HEAVISIDE or method == METHOD_CONSTRAINED:
        heaviside_x_kernel(u, x)
    else:  # pseudoinverse (Eq. 7), column elimination (Eqs. 36-37, Table 2), two_fault
        for i in range(8):
            acc = 0.0
            for j in range(6):
                acc += u[j] * plan[P_X_MAP + 8 * j + i]
            x[i] = acc
    for i in range(N_FINS):
        if plan[P_FAULT + i] != 0.0:
            x[i] = 0.0
            x[i + 4] = 0.0
    f_u_max = _fin_norms(out)
    f_max = plan[P_F_MAX]
    saturated = f_u_max > f_max / m0_safe
    if saturated:
        if method == METHOD_CONSTRAINED:
            out[AO_NEED_LP] = 1.0
            out[AO_SAT] = 1.0
            return
        gain = f_max / (f_u_max if f_u_max > 0.0 else 1.0)
        scale = max(gain / m0_safe, 5e-324)
        out[AO_SAT] = 1.0
    else:
        gain = m0
        scale = 1.0
        out[AO_SAT] = 0.0
    out[AO_SCALE] = scale
    _finish(plan, gain, f_u_max, prev, has_prev, out)


@njit
def allocate_batch_kernel(plan, taus, prevs, outs):
    """:func:`allocate_kernel` over n demands: taus (n, 6), prevs (n, 4), outs (n, AO_SIZE)."""
    for n in range(taus.shape[0]):
        allocate_kernel(plan, taus[n], prevs[n], 1.0, outs[n])


@njit
def allocate_finish_kernel(plan, x, gain, prev, has_prev, out):
    """Forces, directions, amplitudes and wrench of the given x = [H; V] (8,) times ``gain``,
    exactly as allocate_kernel finishes (used after the constrained LP, with gain 1). Leaves
    out[AO_SAT], out[AO_SCALE], out[AO_NEED_LP] as they are."""
    for i in range(8):
        out[AO_ZERO + i] = x[i]
    f_u_max = _fin_norms(out)
    _finish(plan, gain, f_u_max, prev, has_prev, out)


@njit
def fault_bits(mask):
    """The 4-bit fault mask of a (4,) 0/1 mask (nonzero = faulty): bit i for fin i (FR = bit 0)."""
    bits = 0
    for i in range(N_FINS):
        if mask[i] != 0.0:
            bits |= 1 << i
    return bits


@njit
def plan_offset(fault_mask_bits):
    """Offset of the plan of the fault set ``fault_mask_bits`` (bit i set = fin i faulty,
    FR = bit 0 .. FL = bit 3) inside a plan set row; -1 for a set the allocation cannot handle
    (three or four fins, or bits outside 0..15)."""
    b = int(fault_mask_bits)
    if b < 0 or b > 15:
        return -1
    k = _MASK_SLOT[b]
    if k < 0:
        return -1
    return k * PLAN_SIZE


@njit
def _amplitude_loop(f, k_thrust, a_max, f_max, out):
    for n in range(f.shape[0]):
        fn = min(max(f[n], 0.0), f_max)
        out[n] = _eq32(fn, k_thrust, a_max)


@njit
def _thrust_loop(a, k_thrust, out):
    for n in range(a.shape[0]):
        out[n] = 2.0 * k_thrust * math.sin(0.5 * a[n]) ** 2


@njit
def _wrench_loop(force, phi, row_scale, out):
    for n in range(force.shape[0]):
        wrench_kernel(force[n], phi[n], row_scale, out[n])


# --------------------------------------------------------------------------------------------
# Thrust model (drag model and Eq. 32)
