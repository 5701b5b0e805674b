"""The controller plugin contract, fault switching, the fault detector, and a fin-driven loop."""

from __future__ import annotations

import math

import numpy as np
import pytest

from ucat_twin.control.allocation import AllocationResult, thrust_from_amplitude, wrench_from_fins
from ucat_twin.control.laws.open_loop import OpenLoop
from ucat_twin.core.errors import ConfigError
from ucat_twin.control.fault_detector import FaultDetector
from ucat_twin.control.guidance import Guidance
from ucat_twin.core.types import FaultSpec, FinCommand, Measurement
from ucat_twin.core.kinematics import jacobian
from ucat_twin.control.nominal_model import NominalModel
from ucat_twin.core.params import FIN_NAMES, FilterParams, FinParams
from ucat_twin.control.controller import ControllerInfo, FaultRefused, FaultTolerantController

DT = 0.01
ETA0 = np.array([0.5, 0.5, 0.3, 0.0, 0.0, 0.0])
A_MAX = FinParams().a_max


def meas_at(t, eta=ETA0, nu=np.zeros(6), fin_angle=np.zeros(4)):
    return Measurement(t=t, eta=np.array(eta, dtype=float), nu=np.array(nu, dtype=float),
                       fin_angle=np.array(fin_angle, dtype=float))


def started(controller="smc", **kw) -> FaultTolerantController:
    p = FaultTolerantController(controller, **kw)
    p.reset(meas_at(0.0))
    return p


# -- contract -------------------------------------------------------------------------------
def test_step_returns_fin_command_and_fills_info():
    p = started("smc")
    assert p.info is None and p.allocation_faulty == ()
    for k in range(50):
        cmd = p.step(k * DT, meas_at(k * DT))
    assert isinstance(cmd, FinCommand)
    assert cmd.amplitude.shape == (4,) and cmd.zero_direction.shape == (4,)
    info = p.info
    assert isinstance(info, ControllerInfo) and isinstance(info.allocation, AllocationResult)
    assert info.t == pytest.approx(49 * DT)
    assert info.tau.shape == (6,) and info.ref.eta_d.shape == (6,)
    for a in (info.amplitude_cmd, info.zero_direction_cmd, info.amplitude_f, info.zero_direction_f, info.residual):
        assert a.shape == (4,) and np.all(np.isfinite(a))
    np.testing.assert_array_equal(cmd.amplitude, info.amplitude_f)
    np.testing.assert_array_equal(cmd.zero_direction, info.zero_direction_f)
    assert np.all((info.amplitude_cmd >= 0) & (info.amplitude_cmd <= A_MAX + 1e-12))
    assert np.all((cmd.amplitude >= 0) & (cmd.amplitude <= A_MAX + 1e-12))
    # uncontrolled DOFs: zero demand
    assert info.tau[1] == info.tau[3] == info.tau[4] == 0.0
    assert info.faulty == () and info.detected == {}


def test_filters_start_at_rest_and_follow_eqs_33_34():
    # open loop, pure surge: the first filtered amplitude is 0 (at rest, one Euler step), then it rises
    p = started("open_loop", controller_options={"tau": [6.0, 0, 0, 0, 0, 0]})
    c0 = p.step(0.0, meas_at(0.0))
    np.testing.assert_array_equal(c0.amplitude, 0.0)
    a_cmd = p.info.amplitude_cmd.copy()
    for k in range(1, 300):
        c = p.step(k * DT, meas_at(k * DT))
    np.testing.assert_allclose(c.amplitude, a_cmd, atol=1e-3)  # 3 s >> 2 / gamma_A = 0.2 s
    # the demanded wrench is what the fins give once settled (Eq. 5 of the allocated forces)
    np.testing.assert_allclose(wrench_from_fins(p.info.allocation.force, p.info.allocation.zero_direction),
                               [6.0, 0, 0, 0, 0, 0], atol=1e-9)


def test_controller_instance_and_options():
    law = OpenLoop(tau=[1.0, 0, 0, 0, 0, 0])
    p = FaultTolerantController(law)
    assert p.controller is law
    q = FaultTolerantController("pid", controller_options={"dofs": ("x", "psi")})
    assert q.controller.dofs == ("x", "psi") and q.controller.dt == 0.01


def test_same_inputs_same_outputs():
    a, b = started("smc"), started("smc")
    for k in range(100):
        m = meas_at(k * DT, eta=ETA0 + [0.001 * k, 0, 0, 0, 0, 0.002 * k])
        ca, cb = a.step(k * DT, m), b.step(k * DT, m)
        np.testing.assert_array_equal(ca.amplitude, cb.amplitude)
        np.testing.assert_array_equal(ca.zero_direction, cb.zero_direction)


# -- known faults ---------------------------------------------------------------------------
def test_fault_switches_after_detection_delay_and_faulty_force_is_zero():
    p = started("smc", detection_delay=0.5)
    for k in range(100):
        p.step(k * DT, meas_at(k * DT))
    p.notify_fault(FaultSpec("FR", "dead"), 1.0)
    for k in range(100, 150):  # t = 1.00 .. 1.49 s: still nominal
        p.step(k * DT, meas_at(k * DT))
        assert p.allocation_faulty == () and p.info.allocation.faulty == ()
        assert p.info.allocation.force[0] > 0.0
    p.step(1.5, meas_at(1.5))
    assert p.allocation_faulty == ("FR",) and p.info.faulty == ("FR",)
    assert p.info.allocation.force[0] == 0.0 and p.info.amplitude_cmd[0] == 0.0
    assert p.info.detected == {"FR": 1.5}
    for k in range(151, 250):
        p.step(k * DT, meas_at(k * DT))
        assert p.info.allocation.force[0] == 0.0
    assert p.info.amplitude_f[0] < 0.01  # the filter brought the dead fin's amplitude to 0


def test_partial_fault_keeps_nominal_allocation():
    p = started("smc")
    p.notify_fault(FaultSpec("RL", "partial", 0.5), 0.0)
    p.step(0.0, meas_at(0.0))
    assert p.allocation_faulty == () and p.notified == {"RL": "partial"}


def test_two_faults_then_heal():
    p = started("smc")
    p.notify_fault(FaultSpec("RL", "stuck"), 0.0)
    p.notify_fault(FaultSpec("FR", "dead"), 0.0)
    p.step(0.0, meas_at(0.0))
    assert p.allocation_faulty == ("FR", "RL")
    assert p.info.allocation.force[0] == 0.0 and p.info.allocation.force[2] == 0.0
    with pytest.raises(FaultRefused, match="handles at most 2 failed fins"):
        p.notify_fault(FaultSpec("FL", "dead"), 0.01)
    assert p.notified == {"RL": "stuck", "FR": "dead"}  # the refused fault changed nothing
    p.notify_fault(FaultSpec("FL", "partial", 0.5), 0.01)  # a partial fault is never refused
    p.step(DT, meas_at(DT))
    assert p.allocation_faulty == ("FR", "RL")
    p.heal("FL")
    p.heal("FR")
    p.step(DT, meas_at(DT))
    assert p.allocation_faulty == ("RL",) and p.info.allocation.force[0] > 0.0
    assert p.info.detected == {"RL": 0.0}
    p.heal()
    p.step(2 * DT, meas_at(2 * DT))
    assert p.allocation_faulty == () and p.info.allocation.faulty == ()


def test_a_partial_fault_replacing_a_dead_one_returns_the_fin_to_the_allocation():
    p = started("smc")
    p.notify_fault(FaultSpec("RR", "dead"), 0.0)
    p.step(0.0, meas_at(0.0))
    assert p.allocation_faulty == ("RR",)
    p.notify_fault(FaultSpec("RR", "partial", 0.3), DT)
    p.step(DT, meas_at(DT))
    assert p.allocation_faulty == () and p.notified == {"RR": "partial"}
    assert p.info.allocation.force[1] > 0.0


def test_detector_mode_also_refuses_a_third_lost_fin():
    p = started("smc", fault_mode="detector")
    p.notify_fault(FaultSpec("FR", "dead"), 0.0)
    p.notify_fault(FaultSpec("RR", "stuck"), 0.0)
    assert p.refusal(FaultSpec("FL", "dead")) is not None and p.refusal(FaultSpec("FR", "stuck")) is None
    with pytest.raises(FaultRefused, match=r"cannot treat fin 'RL' as failed: FR, RR already are"):
        p.notify_fault(FaultSpec("RL", "dead"), 0.0)
    assert p.notified == {"FR": "dead", "RR": "stuck"}


def test_heal_cancels_a_pending_switch():
    p = started("smc", detection_delay=1.0)
    p.notify_fault(FaultSpec("FL", "dead"), 0.0)
    p.heal("FL")
    for k in range(150):
        p.step(k * DT, meas_at(k * DT))
    assert p.allocation_faulty == ()


def test_fault_survives_reset():
    p = started("smc")
    p.notify_fault(FaultSpec("RR", "dead"), 0.0)
    p.step(0.0, meas_at(0.0))
    p.reset(meas_at(5.0))
    p.step(5.0, meas_at(5.0))
    assert p.allocation_faulty == ("RR",)


# -- detector -------------------------------------------------------------------------------
def test_detector_on_synthetic_residuals():
    det = FaultDetector(dt=DT)  # window 0.5 s (one cycle), threshold 0.1 + 0.5 A/sqrt2, 0.3 s
    omega = FinParams().omega
    rng = np.random.default_rng(1)
    amplitude = np.array([1.0, 0.8, 1.2, 0.5])
    fired = {}
    for k in range(400):
        t = k * DT
        # healthy: a servo lag of 10 degrees (residual 2 A sin(5 deg)) plus 0.01 rad noise
        lag = math.radians(10.0)
        residual = amplitude * (np.sin(omega * t - lag) - np.sin(omega * t)) + rng.normal(0, 0.01, 4)
        if t >= 2.0:  # RR dies at its zero-direction: the whole oscillation is missing
            residual[1] = -amplitude[1] * math.sin(omega * t)
        for fin in det.update(t, residual, amplitude):
            fired[fin] = t
    assert list(fired) == ["RR"]
    # RMS 0.566 over a full window against a limit 0.1 + 0.5 * 0.566 = 0.383: crossed when
    # (0.383 / 0.566)^2 = 46% of the window is faulty (0.23 s), then 0.3 s of persistence
    assert 2.0 + 0.3 < fired["RR"] < 2.0 + 0.8
    assert det.detected == {"RR": fired["RR"]}
    det.clear("RR")
    assert det.detected == {}


def test_detector_sees_a_stuck_fin_and_not_a_partial_one():
    det = FaultDetector(dt=DT)
    for k in range(200):
        # FR stuck 0.5 rad away from a zero-direction it is asked to hold still (A = 0):
        # residual -0.5 constant > 0.1; RL partial: it tracks perfectly, residual 0
        fins = det.update(k * DT, [-0.5, 0.0, 0.0, 0.0], [0.0, 0.6, 0.6, 0.6])
    assert set(det.detected) == {"FR"}
    # window 50 ticks, persistence 30 ticks: first decision at tick 49, detection at tick 78
    assert det.detected["FR"] == pytest.approx(0.78)


def test_plugin_detector_mode_isolates_a_dead_fin():
    p = started("smc", fault_mode="detector")
    p.notify_fault(FaultSpec("FR", "dead"), 0.0)  # ignored in detector mode
    frozen = None
    t_fault = 2.0
    for k in range(400):
        t = k * DT
        angles = p.fin_target(t)  # healthy fins follow their command exactly
        if t >= t_fault:
            frozen = angles[0] if frozen is None else frozen
            angles[0] = frozen  # FR dead: stays where it was
        p.step(t, meas_at(t, fin_angle=angles))
        if t < t_fault:
            assert p.allocation_faulty == ()
    assert p.allocation_faulty == ("FR",)
    # measured 1.10 s after the fault with the SMC's default model (the derived set's nominal values),
    # 0.67 s with the lab_sim set's (its 59 / 168 kg ask larger amplitudes, so FR's frozen hinge
    # leaves its command sooner); the detector's own window and persistence give at least 0.3 s
    assert t_fault + 0.3 < p.info.detected["FR"] < t_fault + 1.5
    assert p.info.allocation.force[0] == 0.0


# -- input checks ---------------------------------------------------------------------------
def test_plugin_config_errors():
    with pytest.raises(ConfigError, match="fault_mode must be one of known, detector; got 'oracle'"):
        FaultTolerantController("smc", fault_mode="oracle")
    with pytest.raises(ConfigError, match="detection_delay must be a finite time >= 0 s, got -1"):
        FaultTolerantController("smc", detection_delay=-1)
    with pytest.raises(ConfigError, match="unknown controller 'mpc'; allowed: open_loop, pid, smc"):
        FaultTolerantController("mpc")
    with pytest.raises(ConfigError, match="guidance dt = 0.02 s differs from control_period = 0.01 s"):
        FaultTolerantController("smc", guidance=Guidance(dt=0.02))
    with pytest.raises(ConfigError, match="FilterParams.dt = 0.02 s differs from control_period = 0.01 s"):
        FaultTolerantController("smc", filter_params=FilterParams(dt=0.02))
    with pytest.raises(ConfigError):
        FaultTolerantController("smc", allocation_method="magic")
    p = FaultTolerantController("smc")
    with pytest.raises(ConfigError, match=r"step called before reset\(meas\)"):
        p.step(0.0, meas_at(0.0))
    with pytest.raises(ConfigError, match="a fault must be a FaultSpec, got str"):
        p.notify_fault("FR", 0.0)
    with pytest.raises(ConfigError, match="t must be a finite time >= 0 s, got -1"):
        p.notify_fault(FaultSpec("FR", "dead"), -1)
    assert p.faults == {}


# -- a fin-driven loop on the nominal Fossen model -----------------------------------------
def fin_loop(controller: str, faulty=(), n: int = 2500):
    """Plugin -> fins (mean thrust of Eq. 32's drag model along each zero-direction, Eq. 5) ->
    6-DOF Fossen model of the nominal parameters; a dead fin gives no thrust."""
    plant = NominalModel()
    # an SMC believes the plant it drives here (the lab_sim set's Fossen model, NominalModel())
    p = FaultTolerantController(controller, controller_options={"model": plant} if controller == "smc" else None)
    eta, nu = ETA0.copy(), np.zeros(6)
    p.reset(meas_at(0.0, eta, nu))
    for fin in faulty:
        p.notify_fault(FaultSpec(fin, "dead"), 0.0)
    errors, forces = [], []
    for k in range(n):
        t = k * DT
        cmd = p.step(t, meas_at(t, eta, nu, p.fin_target(t)))
        f = thrust_from_amplitude(cmd.amplitude)
        for fin in faulty:
            f[FIN_NAMES.index(fin)] = 0.0
        tau = wrench_from_fins(f, cmd.zero_direction)
        errors.append(p.info.ref.eta_d - eta)
        forces.append(p.info.allocation.force)
        for _ in range(2):
            nu = nu + 0.005 * plant.acceleration(eta, nu, tau)
            eta = eta + 0.005 * jacobian(eta) @ nu
    return np.array(errors), np.array(forces), eta


def test_smc_fin_loop_tracks_nominal_and_with_fr_dead():
    # Through the fins and their filters the SMC is saturated much of the time (K M is large,
    # ../shared/paper_notes.md), so the bound is looser than with a direct wrench: measured
    # position RMS after 10 s 0.11 m nominal and 0.10 m with FR dead (25 s runs).
    for faulty in ((), ("FR",)):
        errors, forces, eta = fin_loop("smc", faulty)
        tail = errors[1000:]
        assert np.all(np.isfinite(errors))
        assert math.sqrt(np.mean(np.sum(tail[:, :3] ** 2, axis=1))) < 0.2
        assert np.max(np.abs(tail[:, 2])) < 0.15  # depth held near 0.3 m
        assert 0.0 < eta[2] < 1.3  # below the surface, above the floor
        if faulty:
            assert np.all(forces[:, 0] == 0.0)
