"""The allocation's compiled kernels: plan rows, output rows, the plan set of all fault
sets, and the kernels' numbers (Eq. 5 residuals, analytic values, an independent NumPy oracle of
Eqs. 5-39 + saturation, batch == single bit for bit, the LP hand-off of "constrained")."""

from __future__ import annotations

import itertools
import math
import os

import numpy as np
import pytest

from ucat_twin.control import allocation as al
from ucat_twin.control.allocation import (
    AO_ACHIEVED, AO_AMP, AO_FORCE, AO_NEED_LP, AO_SAT, AO_SCALE, AO_SIZE, AO_ZERO, FAULT_SETS, P_FAULT, P_METHOD,
    PLAN_SET_SIZE, PLAN_SIZE, allocate, allocate_batch_kernel, allocate_kernel, allocate_lp, allocate_one,
    fault_bits, plan_allocation, plan_offset, plan_row, plan_set_row, pseudo_inverse, reduced_inverse,
    result_from_out, wrench_kernel,
)  # fmt: skip
from ucat_twin.core.params import FIN_NAMES, AllocationParams, FinParams, thrust_constant

F_MAX = al.max_thrust()
K = thrust_constant()
ALL_SETS = [None, *FIN_NAMES, *itertools.combinations(FIN_NAMES, 2)]
JIT = os.environ.get("NUMBA_DISABLE_JIT", "0") != "1"


def eq5(f, phi, p=AllocationParams()):
    """Eq. 5 as printed, row by row."""
    c, s = np.cos(phi) * f, np.sin(phi) * f
    return np.array([
        math.cos(p.psi_f) * (c[0] - c[1] - c[2] + c[3]),
        math.sin(p.psi_f) * (-c[0] - c[1] + c[2] + c[3]),
        s[0] + s[1] + s[2] + s[3],
        p.m_phi * (s[0] + s[1] - s[2] - s[3]),
        p.m_theta * (-s[0] + s[1] + s[2] - s[3]),
        p.m_psi * (-c[0] + c[1] - c[2] + c[3]),
    ])  # fmt: skip


def run_kernel(plan, tau, prev=None):
    out = np.full(AO_SIZE, np.nan)
    allocate_kernel(plan, np.asarray(tau, dtype=float), np.zeros(4) if prev is None else np.asarray(prev, float),
                    0.0 if prev is None else 1.0, out)
    return out


def oracle(tau, faulty, prev, p=AllocationParams()):
    """An independent NumPy evaluation of the allocation of one demand (heaviside /
    column elimination): [H; V] from the paper's printed forms, common-scale saturation."""
    tn = np.asarray(tau, float) / np.array([math.cos(p.psi_f), math.sin(p.psi_f), 1, p.m_phi, p.m_theta, p.m_psi])
    if faulty is None:
        h, v = al.heaviside_terms(tn)
        hh, vv = 0.5 * h, 0.25 * v  # Eqs. 24-31, self-consistent factor 2
    else:
        i = FIN_NAMES.index(faulty)
        g = reduced_inverse(faulty) @ tn  # Eqs. 36-37, Table 2
        healthy = [j for j in range(4) if j != i]
        hh, vv = np.zeros(4), np.zeros(4)
        hh[healthy], vv[healthy] = g[:3], g[3:]
    f = np.hypot(hh, vv)
    scale = min(1.0, F_MAX / f.max()) if f.max() > 0 else 1.0
    force = f * scale
    zero = f <= 1e-12 * f.max()
    force[zero] = 0.0
    phi = np.where(zero, prev, np.arctan2(vv, hh))
    amp = np.arccos(1.0 - force / K)  # Eq. 32 as printed
    return force, phi, amp, scale


# ---------------------------------------------------------------------------- layouts and plans


def test_output_layout_is_the_documented_contract():
    assert (AO_FORCE, AO_ZERO, AO_AMP, AO_SAT, AO_SCALE, AO_ACHIEVED, AO_NEED_LP, AO_SIZE) == (0, 4, 8, 12, 13, 14, 20, 21)
    assert PLAN_SET_SIZE == 11 * PLAN_SIZE and len(FAULT_SETS) == 11
    assert [len(s) for s in FAULT_SETS] == [0, 1, 1, 1, 1, 2, 2, 2, 2, 2, 2]


@pytest.mark.parametrize("method", ["heaviside", "pseudoinverse", "constrained"])
def test_plan_set_row_and_plan_offset_pick_the_plan_of_every_fault_set(method):
    prio = (("yaw",), ("surge", "heave"))
    params = AllocationParams(psi_f=math.radians(35), m_psi=0.31)
    fin = FinParams(a_max=1.0)
    row = plan_set_row(method, prio, params, fin)
    assert row.shape == (PLAN_SET_SIZE,)
    seen = set()
    for bits in range(16):
        names = [FIN_NAMES[i] for i in range(4) if bits >> i & 1]
        mask = np.array([1.0 if bits >> i & 1 else 0.0 for i in range(4)])
        assert fault_bits(mask) == bits
        off = plan_offset(bits)
        assert plan_offset(float(bits)) == off  # the bits may come from a float row
        if len(names) > 2:
            assert off == -1
            continue
        assert off % PLAN_SIZE == 0 and 0 <= off < PLAN_SET_SIZE and off not in seen
        seen.add(off)
        ref = plan_allocation(names or None, method=method, priorities=prio, params=params, fin=fin)
        np.testing.assert_array_equal(row[off:off + PLAN_SIZE], plan_row(ref))
        np.testing.assert_array_equal(row[off + P_FAULT:off + P_FAULT + 4], mask)
        assert al.METHOD_NAMES[int(row[off + P_METHOD])] == ref.used
    assert len(seen) == 11
    assert plan_offset(16) == -1 and plan_offset(-1) == -1


def test_plan_row_carries_the_priorities_and_rejects_non_plans():
    plan = plan_allocation(None, method="constrained", priorities=(("yaw", "heave"), "surge"))
    assert al._levels_of_row(plan.row) == plan.levels == ((5, 2), (0,), (1, 3, 4))
    r = plan_row(plan)
    r[0] = 99.0  # a copy
    assert plan.row[0] == al.METHOD_CONSTRAINED
    with pytest.raises(al.ConfigError, match="AllocationPlan"):
        plan_row("heaviside")


# ---------------------------------------------------------------------------- kernel numbers


def test_kernel_analytic_values():
    # pseudo-inverse of a pure heave demand Z: V_i = Z / 4, H_i = 0 -> f_i = Z / 4 at +pi/2
    plan = plan_allocation(None, method="pseudoinverse").row
    out = run_kernel(plan, [0, 0, 4.0, 0, 0, 0])
    np.testing.assert_array_equal(out[AO_FORCE:AO_FORCE + 4], 1.0)
    np.testing.assert_array_equal(out[AO_ZERO:AO_ZERO + 4], math.pi / 2)
    np.testing.assert_allclose(out[AO_AMP:AO_AMP + 4], math.acos(1.0 - 1.0 / K), rtol=1e-13)
    assert out[AO_SAT] == 0.0 and out[AO_SCALE] == 1.0 and out[AO_NEED_LP] == 0.0
    np.testing.assert_allclose(out[AO_ACHIEVED:AO_ACHIEVED + 6], [0, 0, 4.0, 0, 0, 0], atol=1e-15)
    # heaviside, pure surge X: FR and FL give X / (2 cos psi_f) forward, RR and RL nothing and
    # hold the previous direction (wrapped)
    plan = plan_allocation(None).row
    out = run_kernel(plan, [6.0, 0, 0, 0, 0, 0], prev=[0.5, 7.0, -2.0, 1.0])
    np.testing.assert_allclose(out[AO_FORCE:AO_FORCE + 4], [3 / math.cos(math.radians(30)), 0, 0, 3 / math.cos(math.radians(30))], rtol=1e-15)
    np.testing.assert_array_equal(out[AO_ZERO:AO_ZERO + 4], [0.0, 7.0 - 2 * math.pi, -2.0, 0.0])
    # saturation: 10 x the heave of fin capacity -> every fin at f_max, scale = f_max / (Z / 4)
    out = run_kernel(plan, [0, 0, 400.0, 0, 0, 0])
    assert out[AO_SAT] == 1.0
    np.testing.assert_allclose(out[AO_FORCE:AO_FORCE + 4], F_MAX, rtol=1e-15)
    np.testing.assert_allclose(out[AO_SCALE], F_MAX / 100.0, rtol=1e-15)
    np.testing.assert_allclose(out[AO_AMP:AO_AMP + 4], 1.2, rtol=1e-14)
    np.testing.assert_allclose(out[AO_ACHIEVED + 2], 4 * F_MAX, rtol=1e-14)


@pytest.mark.parametrize("faulty", [None, *FIN_NAMES])
def test_kernel_matches_an_independent_numpy_oracle(faulty):
    rng = np.random.default_rng(21)
    plan = plan_allocation(faulty).row
    for k in range(300):
        tau = rng.normal(size=6) * np.array([10, 10, 10, 1, 1, 1.5]) * (0.2 if k % 3 else 4.0)
        tau[rng.random(6) < 0.2] = 0.0
        prev = rng.uniform(-3, 3, 4)
        out = run_kernel(plan, tau, prev)
        force, phi, amp, scale = oracle(tau, faulty, prev)
        np.testing.assert_allclose(out[AO_FORCE:AO_FORCE + 4], force, rtol=1e-13, atol=1e-13)
        np.testing.assert_allclose(out[AO_ZERO:AO_ZERO + 4], phi, rtol=0, atol=1e-12)
        np.testing.assert_allclose(out[AO_AMP:AO_AMP + 4], amp, rtol=0, atol=1e-7)  # arccos near f = 0
        np.testing.assert_allclose(out[AO_SCALE], scale, rtol=1e-13)
        assert out[AO_SAT] == (1.0 if scale < 1.0 else 0.0)


@pytest.mark.parametrize("faulty", ALL_SETS)
def test_exact_residuals_through_the_kernel(faulty):
    """Eq. 5 (as printed) of the kernel's forces and directions returns the demand (scaled when
    saturated), for every fault set the plan set row holds; achieved is that wrench."""
    rng = np.random.default_rng(22)
    bits = sum(1 << FIN_NAMES.index(n) for n in ([] if faulty is None else [faulty] if isinstance(faulty, str) else faulty))
    rows = plan_set_row()
    plan = rows[plan_offset(bits):plan_offset(bits) + PLAN_SIZE]
    idx = [FIN_NAMES.index(n) for n in ([] if faulty is None else [faulty] if isinstance(faulty, str) else faulty)]
    healthy = [i for i in range(4) if i not in idx]
    b = al.allocation_matrix()
    scale6 = 1.0 / al.normalised_wrench(np.ones(6))
    for k in range(200):
        if len(idx) == 2:  # wrenches the two fins can produce
            hv = rng.uniform(-2.0, 2.0, 4) * (1.0 if k % 2 else 4.0)
            tau = (b[:, healthy + [i + 4 for i in healthy]] @ hv) * scale6
        else:
            tau = rng.normal(size=6) * np.array([10, 10, 10, 1, 1, 1.5]) * (0.2 if k % 2 else 5.0)
        out = run_kernel(plan, tau, rng.uniform(-3, 3, 4))
        f, phi = out[AO_FORCE:AO_FORCE + 4], out[AO_ZERO:AO_ZERO + 4]
        w = eq5(f, phi)
        np.testing.assert_allclose(w, out[AO_SCALE] * tau, atol=1e-12 * max(1.0, np.abs(tau).max()))
        np.testing.assert_allclose(out[AO_ACHIEVED:AO_ACHIEVED + 6], w, atol=1e-12 * max(1.0, np.abs(tau).max()))
        assert np.all(f[idx] == 0.0) and np.all(out[AO_AMP + np.array(idx, dtype=int)] == 0.0)
        assert np.all(f <= F_MAX) and np.all((phi > -math.pi) & (phi <= math.pi))
        assert (out[AO_SAT] == 1.0) == (out[AO_SCALE] < 1.0)


def test_wrench_kernel_is_eq5():
    rng = np.random.default_rng(23)
    rs = np.array(1.0 / al.normalised_wrench(np.ones(6)))
    out = np.empty(6)
    for _ in range(50):
        f, phi = rng.uniform(0, 9, 4), rng.uniform(-math.pi, math.pi, 4)
        wrench_kernel(f, phi, rs, out)
        np.testing.assert_allclose(out, eq5(f, phi), atol=1e-13)


# ---------------------------------------------------------------------------- batch, views, LP


@pytest.mark.parametrize("faulty", [None, "RL", ("FR", "FL")])
def test_batch_kernel_equals_single_kernel_bit_for_bit_and_rows_adopted_into_views(faulty):
    rng = np.random.default_rng(24)
    n = 400
    taus = rng.choice([0.0, 1e-300, -3.0, 1e300, 7.5], size=(n, 6)) * rng.uniform(0.5, 1.5, (n, 6))
    taus[n // 2:] = rng.normal(size=(n // 2, 6)) * 30.0
    prevs = rng.uniform(-7, 7, (n, 4))
    plan = plan_allocation(faulty)
    outs = np.empty((n, AO_SIZE))
    allocate_batch_kernel(plan.row, taus, prevs, outs)
    assert np.all(np.isfinite(outs))
    # the engine's situation: N sims' plan sets stacked, each sim's plan a view of its row
    sets = np.stack([plan_set_row(), plan_set_row("pseudoinverse")])
    bits = sum(1 << i for i in plan.fault_idx)
    view = sets[0, plan_offset(bits):plan_offset(bits) + PLAN_SIZE]
    for j in range(n):
        out = np.empty(AO_SIZE)
        allocate_kernel(view, taus[j], prevs[j], 1.0, out)
        np.testing.assert_array_equal(out, outs[j])
        r = allocate_one(plan, taus[j], prevs[j])
        np.testing.assert_array_equal(r.force, outs[j, :4])
        np.testing.assert_array_equal(r.zero_direction, outs[j, 4:8])
    r = allocate(taus, faulty, previous_zero_direction=prevs)
    np.testing.assert_array_equal(r.amplitude, outs[:, AO_AMP:AO_AMP + 4])
    np.testing.assert_array_equal(r.achieved, outs[:, AO_ACHIEVED:AO_ACHIEVED + 6])
    np.testing.assert_array_equal(r.scale, outs[:, AO_SCALE])
    rr = result_from_out(plan.row, outs[3])
    assert rr.method == plan.used and rr.faulty == plan.faulty


def test_constrained_hands_saturated_demands_to_the_lp():
    plan = plan_allocation(None, method="constrained").row
    heavi = plan_allocation(None).row
    # below saturation: no LP, the Heaviside numbers bit for bit
    tau = np.array([2.0, -1.0, 3.0, 0.1, 0.0, 0.2])
    out = run_kernel(plan, tau, [0.1, 0.2, 0.3, 0.4])
    assert out[AO_NEED_LP] == 0.0
    np.testing.assert_array_equal(out, run_kernel(heavi, tau, [0.1, 0.2, 0.3, 0.4]))
    # saturated: flagged, then allocate_lp from the plan row alone gives allocate()'s result
    tau = np.array([0.0, 0.0, 30.0, 0.0, 0.0, 3.6])
    prev = np.array([0.3, -0.2, 0.1, 2.0])
    out = run_kernel(plan, tau, prev)
    assert out[AO_NEED_LP] == 1.0
    allocate_lp(plan, tau, prev, 1.0, out)
    assert out[AO_NEED_LP] == 0.0
    r = allocate(tau, method="constrained", previous_zero_direction=prev)
    np.testing.assert_array_equal(out[AO_FORCE:AO_FORCE + 4], r.force)
    np.testing.assert_array_equal(out[AO_ZERO:AO_ZERO + 4], r.zero_direction)
    assert out[AO_SCALE] == r.scale == 1.0 and out[AO_SAT] == 0.0  # the null space meets it in full
    np.testing.assert_allclose(out[AO_ACHIEVED:AO_ACHIEVED + 6], tau, atol=1e-7)


@pytest.mark.skipif(not JIT, reason="NUMBA_DISABLE_JIT=1: the kernels run as Python")
def test_kernels_are_compiled():
    run_kernel(plan_allocation(None).row, np.ones(6))
    for kernel in (allocate_kernel, allocate_batch_kernel, plan_offset, fault_bits, wrench_kernel):
        assert hasattr(kernel, "signatures")
    assert allocate_kernel.signatures and plan_offset.signatures and fault_bits.signatures


def test_pseudo_inverse_plan_row_is_eq7():
    plan = plan_allocation(None, method="pseudoinverse").row
    x_map = plan[al.P_X_MAP:al.P_X_MAP + 48].reshape(6, 8)
    np.testing.assert_array_equal(x_map, pseudo_inverse().T)
    plan = plan_allocation("RR").row
    x_map = plan[al.P_X_MAP:al.P_X_MAP + 48].reshape(6, 8)
    np.testing.assert_array_equal(x_map[:, [1, 5]], 0.0)
    np.testing.assert_array_equal(x_map[:, [0, 2, 3, 4, 6, 7]], reduced_inverse("RR").T)
