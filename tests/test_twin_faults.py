"""Fin faults (dead, stuck, partial, heal), divergence -> PhysicsError, input checks with their
messages, the sensor model, reset and the stepping API's invariants."""

from __future__ import annotations

import math
import re

import numpy as np
import pytest

from ucat_twin.core.errors import ConfigError, PhysicsError
from ucat_twin.core.types import FinCommand
from ucat_twin.core.params import FIN_NAMES, SimParams, thrust_constant
from ucat_twin.plant.sensors import SensorModel, SensorParams
from ucat_twin.plant.twin import Twin

F08 = thrust_constant() * (1.0 - math.cos(0.8))
FLAP = FinCommand([0.8] * 4, [0.0] * 4)  # balanced: the thrusts cancel, the robot stays put


def run(tw: Twin, ticks: int, cmd: FinCommand = FLAP) -> None:
    for _ in range(ticks):
        tw.command(cmd)
        tw.advance()


@pytest.fixture
def flapping():
    tw = Twin(scene=False)
    run(tw, 60)
    assert np.allclose(tw.thrust, F08, rtol=0.03)
    return tw


# ------------------------------------------------------------------------------- faults
def test_dead_fin_hangs_free_and_gives_no_thrust(flapping):
    tw = flapping
    tw.inject_fault("FR", "dead")
    m = tw.model
    servo, damper = m.actuator("servo_FR").id, m.actuator("damper_FR").id
    assert np.all(m.actuator_gainprm[[servo, damper], :3] == 0) and np.all(m.actuator_biasprm[[servo, damper], :3] == 0)
    angles = []
    for _ in range(100):
        tw.command(FLAP)
        tw.advance()
        angles.append(tw.true_state().fin_angle[0])
    assert tw.faults == {"FR": "dead"}
    assert tw.thrust[0] == 0.0 and tw.thrust_wrench_body() @ tw.thrust_wrench_body() > 0
    # it no longer follows the sine: it swings passively, rocked by the hull
    sine = 0.8 * np.sin(tw.fin.omega * (np.arange(1, 101) * 0.01 + 0.6))
    assert np.abs(np.array(angles) - sine).max() > 0.3
    np.testing.assert_allclose(tw.thrust[1:], F08, rtol=0.03)
    tw.heal("FR")
    run(tw, 60)
    assert tw.faults == {}
    assert tw.thrust[0] == pytest.approx(F08, rel=0.03)


def test_stuck_fin_is_locked_where_it_was_and_gives_no_thrust(flapping):
    tw = flapping
    run(tw, 7)  # somewhere mid-stroke
    angle = tw.true_state().fin_angle[1]
    assert abs(angle) > 0.3
    tw.inject_fault("RR", "stuck")
    angles = []
    for _ in range(100):
        tw.command(FLAP)
        tw.advance()
        angles.append(tw.true_state().fin_angle[1])
    assert np.abs(np.array(angles[5:]) - angle).max() < 0.01
    assert tw.realised_amplitude[1] < 0.01
    assert tw.thrust[1] < 0.001 * F08
    tw.heal()
    run(tw, 60)
    assert tw.thrust[1] == pytest.approx(F08, rel=0.03)


def test_partial_fin_flaps_but_thrusts_less(flapping):
    tw = flapping
    tw.inject_fault("RL", "partial", 0.4)
    run(tw, 10)
    assert tw.realised_amplitude[2] == pytest.approx(0.8, rel=0.02)
    assert tw.thrust[2] == pytest.approx(0.4 * F08, rel=0.03)
    tw.inject_fault("RL", "partial", 0.7)  # replaces the old one
    run(tw, 1)
    assert tw.thrust[2] == pytest.approx(0.7 * F08, rel=0.03)
    tw.inject_fault("RL", "dead")
    assert tw.faults == {"RL": "dead"}
    run(tw, 100)
    assert tw.thrust[2] == 0.0


def test_stuck_fin_on_the_rig_pushes_nothing():
    """A stuck fin gives no thrust (measured on the rig: only the net buoyancy remains)."""
    tw = Twin(scene=False, clamped=True)
    tw.inject_fault("FL", "stuck")
    ws = []
    for k in range(150):
        tw.command(FinCommand([0, 0, 0, 0.8], [0, 0, 0, 0]))
        tw.advance()
        if k >= 100:
            ws.append(tw.rig_wrench_body())
    w = np.mean(ws, axis=0)
    w[2] += tw.hull.net_buoyancy
    assert np.abs(w[:3]).max() < 0.01 * F08


@pytest.mark.parametrize(
    "args, pattern",
    [
        (("XX", "dead"), r"fault fin='XX' is unknown; allowed: FR, RR, RL, FL"),
        (("FR", "broken"), r"fault kind='broken' for fin FR is invalid; allowed: dead, stuck, partial"),
        (("FR", "partial"), r"effectiveness=None for a partial fault of fin FR is invalid; allowed: a number in \(0, 1\)"),
        (("FR", "partial", 1.0), r"effectiveness=1.0 .* allowed: a number in \(0, 1\)"),
        (("FR", "partial", 0.0), r"effectiveness=0.0 .* allowed: a number in \(0, 1\)"),
        (("FR", "dead", 0.5), r"effectiveness=0.5 given for a 'dead' fault of fin FR; allowed: only with kind 'partial'"),
    ],
)
def test_fault_input_errors(args, pattern):
    tw = Twin(scene=False)
    with pytest.raises(ConfigError, match=pattern):
        tw.inject_fault(*args)
    assert tw.faults == {}


def test_heal_unknown_fin_is_an_error():
    with pytest.raises(ConfigError, match="unknown fin 'front'"):
        Twin(scene=False).heal("front")


# ------------------------------------------------------------------------------- divergence
def test_divergence_raises_physics_error_with_time_and_quantity():
    tw = Twin(scene=False)
    run(tw, 10)
    tw.set_external_wrench([1e12, 0, 0, 0, 0, 1e12])
    with pytest.raises(PhysicsError) as info:
        run(tw, 50)
    err = info.value
    assert err.t == pytest.approx(0.11)
    assert err.quantity in ("mjWARN_BADQACC", "mjWARN_BADQVEL", "mjWARN_BADQPOS", "qpos", "qvel", "qacc")
    assert "t=0.110 s" in str(err) and err.quantity in str(err)


# ------------------------------------------------------------------------------- input checks
def test_control_period_must_be_a_multiple_of_the_timestep():
    with pytest.raises(ConfigError) as info:
        Twin(scene=False, sim=SimParams(timestep=0.002, control_period=0.011))
    msg = str(info.value)
    assert "control_period=0.011" in msg and "timestep=0.002" in msg and "whole multiple" in msg


def test_timestep_at_most_2_ms():
    with pytest.raises(ConfigError, match=r"sim.timestep=0.004 s is too long; allowed: at most 0.002 s"):
        Twin(scene=False, sim=SimParams(timestep=0.004, control_period=0.008))


def test_other_periods_work():
    tw = Twin(scene=False, sim=SimParams(timestep=0.001, control_period=0.02))
    assert tw.n_substeps == 20
    run(tw, 60)  # a window that is not a whole cycle's multiple falls back to least squares
    assert tw.realised_amplitude == pytest.approx(np.full(4, 0.8), rel=0.03)


@pytest.mark.parametrize(
    "cmd, pattern",
    [
        (FinCommand([0.8, 0.8, 1.3, 0.8], [0, 0, 0, 0]), r"amplitude=\[0.8, 0.8, 1.3, 0.8\] rad is invalid; allowed: each in \[0, a_max=1.2\]"),
        (FinCommand([0.8, -0.1, 0.8, 0.8], [0, 0, 0, 0]), r"amplitude=.* allowed: each in \[0, a_max=1.2\]"),
        (FinCommand([0.8, float("nan"), 0.8, 0.8], [0, 0, 0, 0]), r"amplitude=\[0.8, nan, 0.8, 0.8\]"),
        (FinCommand([0.8] * 4, [0, float("inf"), 0, 0]), r"zero_direction=\[0.0, inf, 0.0, 0.0\] rad is invalid"),
    ],
)
def test_bad_commands(cmd, pattern):
    tw = Twin(scene=False)
    with pytest.raises(ConfigError, match=pattern):
        tw.command(cmd)


@pytest.mark.parametrize(
    "kwargs, pattern",
    [
        ({"eta0": [0, 0, 0.3]}, r"eta0=\[0, 0, 0.3\] is invalid; allowed: 6 finite numbers"),
        ({"eta0": [0, 0, float("nan"), 0, 0, 0]}, r"eta0=.* allowed: 6 finite numbers"),
        ({"current": (0.1, "x", 0)}, r"current=.* allowed: 3 finite numbers"),
        ({"sensors": {"position_rate": 10}}, r"sensors=.* allowed: a SensorParams"),
        ({"model_path": "/nonexistent/robot.xml"}, r"model_path='/nonexistent/robot.xml' does not exist"),
    ],
)
def test_bad_construction(kwargs, pattern):
    with pytest.raises(ConfigError, match=pattern):
        Twin(scene=False, **kwargs)


def test_config_error_is_a_value_error():
    with pytest.raises(ValueError):
        Twin(scene=False, eta0=[1, 2])


# ------------------------------------------------------------------------------- sensors
def test_default_measurement_is_the_true_state():
    tw = Twin(scene=False, eta0=[0.5, -0.2, 0.4, 0.1, -0.05, 1.0])
    run(tw, 30, FinCommand([0.9, 0.3, 0.5, 0.1], [0.2, 0, -0.4, 1.0]))
    meas, true = tw.measure(), tw.true_state()
    assert meas.t == true.t == pytest.approx(0.3)
    np.testing.assert_array_equal(meas.eta, true.eta)
    np.testing.assert_array_equal(meas.nu, true.nu)
    np.testing.assert_array_equal(meas.fin_angle, true.fin_angle)
    assert meas.position_fresh
    assert tw.measure() is meas  # one measurement per tick, however often it is read
    meas.eta[0] = 99.0  # a controller scribbling on it does not touch the twin
    assert tw.true_state().eta[0] != 99.0


def test_camera_fixes_at_10_hz_are_held_between():
    tw = Twin(scene=False, sensors=SensorParams(position_rate=10.0))
    tw.set_external_wrench([20, 10, 10, 0, 0, 0])
    fresh, xs, zs, true_x = [], [], [], []
    for _ in range(40):
        m = tw.measure()
        fresh.append(m.position_fresh)
        xs.append(m.eta[0])
        zs.append(m.eta[2])
        true_x.append(tw.true_state().eta[0])
        tw.advance()
    assert [k for k, f in enumerate(fresh) if f] == [0, 10, 20, 30]
    for k in range(40):
        assert xs[k] == true_x[10 * (k // 10)]  # held since the last fix
    assert len(set(zs)) > 30  # depth comes every tick


def test_noise_is_seeded_and_has_the_asked_spread():
    p = SensorParams(position_noise=0.02, depth_noise=0.01, attitude_noise=0.005, rate_noise=0.003, fin_angle_noise=0.002)
    eta, nu, fa = np.array([1.0, 2.0, 0.3, 0.0, 0.0, 0.5]), np.zeros(6), np.zeros(4)

    def sample(seed, n=3000):
        sm = SensorModel(p, seed)
        ms = [sm.measure(0.01 * k, eta, nu, fa) for k in range(n)]
        return np.array([np.concatenate([m.eta, m.nu, m.fin_angle]) for m in ms])

    a, b, c = sample(4), sample(4), sample(5)
    assert a.tobytes() == b.tobytes()
    assert a.tobytes() != c.tobytes()
    std = (a - np.concatenate([eta, nu, fa])).std(axis=0)
    np.testing.assert_allclose(std, [0.02, 0.02, 0.01, 0.005, 0.005, 0.005, *[0.003] * 6, *[0.002] * 4], rtol=0.1)


def test_twin_noise_follows_the_seed():
    def readings(seed):
        tw = Twin(scene=False, sensors=SensorParams(position_noise=0.01, rate_noise=0.01), seed=seed)
        out = []
        for _ in range(20):
            out.append(tw.measure().eta.copy())
            tw.advance()
        return np.array(out)

    assert readings(1).tobytes() == readings(1).tobytes()
    assert readings(1).tobytes() != readings(2).tobytes()


@pytest.mark.parametrize(
    "kwargs, pattern",
    [
        ({"position_rate": 0.0}, r"sensors.position_rate=0.0 Hz is invalid"),
        ({"position_rate": float("inf")}, r"sensors.position_rate=inf Hz is invalid"),
        ({"depth_noise": -0.1}, r"sensors.depth_noise=-0.1 is invalid; allowed: a finite number >= 0"),
    ],
)
def test_bad_sensor_params(kwargs, pattern):
    with pytest.raises(ConfigError, match=pattern):
        SensorParams(**kwargs)


# ------------------------------------------------------------------------------- reset and API
def test_reset_returns_to_rest_and_heals():
    tw = Twin(scene=False, eta0=[0.1, 0.2, 0.6, 0, 0, 0.5])
    run(tw, 50, FinCommand([1.0, 0.2, 0.5, 0.0], [0.3, 0.0, 1.0, 0.0]))
    tw.inject_fault("FR", "dead")
    tw.set_external_wrench([1, 0, 0, 0, 0, 0])
    tw.reset()
    st = tw.true_state()
    assert tw.t == 0.0 and tw.faults == {}
    np.testing.assert_allclose(st.eta, [0.1, 0.2, 0.6, 0, 0, 0.5], atol=1e-12)
    assert np.all(st.nu == 0) and np.all(tw.thrust == 0)
    assert tw.model.actuator("servo_FR").gainprm[0] == tw.fin.servo_kp
    tw.reset(eta0=[0, 0, 1.0, 0, 0, 0])
    assert tw.true_state().eta[2] == pytest.approx(1.0)


def test_public_ids_and_names():
    tw = Twin(scene=False)
    assert tw.model.body(tw.hull_body_id).name == "hull"
    assert [tw.model.body(i).name for i in tw.fin_body_ids] == [f"fin_{n}" for n in FIN_NAMES]
    assert tw.n_substeps == 5 and tw.control_period == 0.01
    w = tw.thrust_wrench_body()
    w[0] = 5.0
    assert tw.thrust_wrench_body()[0] == 0.0  # a copy
    with pytest.raises(ConfigError, match=re.escape("rig_wrench_body() needs Twin(clamped=True)")):
        tw.rig_wrench_body()


def test_scene_pool_is_added_and_default_start_is_the_pools():
    from ucat_twin.plant.scene import POOL_START_NED

    tw = Twin()  # scene=True: the pool
    assert tw.model.ngeom > Twin(scene=False).model.ngeom
    np.testing.assert_allclose(tw.true_state().eta, POOL_START_NED, atol=1e-12)
    run(tw, 5)
