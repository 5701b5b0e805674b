"""The robot description (ucat_twin.core.robot): one home for the fins, read by the model, the
parameter sets and the allocation; a second robot built from another description runs."""

from __future__ import annotations

import math
from dataclasses import replace

import numpy as np
import pytest

from ucat_twin.control import allocation as alloc
from ucat_twin.core import robot as rb
from ucat_twin.core.params import AllocationParams, FinParams
from ucat_twin.core.paramsets import blade_centroids
from ucat_twin.plant import mjcf
from ucat_twin.sim.build import build_controller, build_twin
from ucat_twin.sim.loop import Simulation
from ucat_twin.sim.scenario import SCENARIO_DIR, load_scenario

SECOND = replace(
    rb.UCAT,
    name="second",
    psi_f=math.radians(40.0),  # another fin orientation (Eq. 5)
    mount_x=0.30,
    mount_y=0.12,
    mount_z=0.01,
    m_phi=0.12,
    m_theta=0.30,
    m_psi=0.31,
)
"""A second four-fin robot: other hinge points, psi_f and Eq. 5 arms, U-CAT's fin layout."""


def test_defaults_come_from_the_description():
    f, a = FinParams(), AllocationParams()
    assert (f.psi_f, f.mount_x, f.mount_y, f.mount_z) == (rb.UCAT.psi_f, rb.UCAT.mount_x, rb.UCAT.mount_y,
                                                          rb.UCAT.mount_z)
    assert (a.psi_f, a.m_phi, a.m_theta, a.m_psi) == (rb.UCAT.psi_f, rb.UCAT.m_phi, rb.UCAT.m_theta, rb.UCAT.m_psi)
    assert rb.FIN_NAMES == ("FR", "RR", "RL", "FL") and rb.N_FINS == 4
    assert rb.UCAT.fin_params(FinParams()) == FinParams() and rb.UCAT.allocation_params(AllocationParams()) == AllocationParams()


@pytest.mark.parametrize("robot", [rb.UCAT, SECOND], ids=lambda r: r.name)
def test_model_and_parameter_sets_read_the_description(robot):
    fin = robot.fin_params(FinParams())
    centroids, _, _ = blade_centroids(fin)
    for i in range(robot.n_fins):
        np.testing.assert_allclose(mjcf.mount_point(i, fin), robot.hinge_point(i), atol=0)
        sx, sy = robot.fin_signs[i]
        d = mjcf.thrust_direction(i, 0.0, fin)
        np.testing.assert_allclose(d, [sx * math.cos(robot.psi_f), sy * math.sin(robot.psi_f), 0.0], atol=1e-15)
        np.testing.assert_allclose(centroids[i], np.array(robot.hinge_point(i)) - fin.r_c * d, atol=1e-15)


def test_allocation_signs_are_the_hinge_points_moments():
    """Eq. 6's B from the sign pairs has the signs of the twin's exact wrench map of forces at the
    hinge points (mjcf.fin_wrench_matrix) for hinges in the centre-of-gravity plane (mount_z = 0;
    a mount_z adds roll and pitch moments of the horizontal forces, which Eq. 5 leaves out)."""
    b = np.array(rb.UCAT.allocation_signs(), dtype=float)
    np.testing.assert_array_equal(b, alloc.allocation_matrix())
    for robot in (rb.UCAT, replace(SECOND, mount_z=0.0)):
        exact = mjcf.fin_wrench_matrix(robot.fin_params(FinParams()))
        np.testing.assert_array_equal(np.sign(np.round(exact, 12)), b)


def test_second_robot_allocation_reproduces_its_demand():
    """Eqs. 5-7 with the second robot's psi_f and arms: the allocated fins give back the demand."""
    params = SECOND.allocation_params(AllocationParams())
    tau = np.array([1.5, -0.4, 0.8, 0.05, -0.1, 0.2])
    for method in ("pseudoinverse", "heaviside"):
        r = alloc.allocate(tau, None, method=method, params=params)
        assert not bool(r.saturated)
        np.testing.assert_allclose(alloc.wrench_from_fins(r.force, r.zero_direction, params), tau, atol=1e-12)
        # the same fins read with U-CAT's Eq. 5 give another wrench: the description is used
        assert not np.allclose(alloc.wrench_from_fins(r.force, r.zero_direction), tau, atol=1e-3)
    r1 = alloc.allocate(tau, "FR", params=params)
    np.testing.assert_allclose(r1.force[0], 0.0, atol=0)
    np.testing.assert_allclose(alloc.wrench_from_fins(r1.force, r1.zero_direction, params), tau, atol=1e-12)


def _short_run(robot):
    sc = load_scenario(SCENARIO_DIR / "nominal_smc.toml").with_overrides(duration=4.0)
    sim = Simulation(sc, scene=False, twin=build_twin(sc, scene=False, robot=robot),
                     controller=build_controller(sc, robot=robot))
    return sim.run()


def test_second_robot_runs_and_differs_from_the_default():
    default = _short_run(None)
    second = _short_run(SECOND)
    assert default.complete and second.complete, second.error
    eta2 = second.log["eta"]
    assert np.all(np.isfinite(eta2)) and len(eta2) == len(default.log["eta"])
    # another geometry, another trajectory (same scenario, same seed)
    assert np.max(np.abs(eta2 - default.log["eta"])) > 1e-4
    assert np.all(np.isfinite(second.log["thrust"]))
