"""ucat_twin.app.diagnostics: the counterfactual controller is the shipped one when nothing changes, the
options change what they name, the fin-wrench chain is the twin's own, the rig at an operating point is
the towing rig, the track split and the Routh test give their derived numbers, and the study writes its
files (short runs)."""
from __future__ import annotations

import json
import math

import numpy as np
import pytest

from ucat_twin.app import diagnostics as dg
from ucat_twin.core.errors import ConfigError
from ucat_twin.core.paramsets import parameter_set
from ucat_twin.sim.loop import Simulation
from ucat_twin.sim.runlog import RunLog


def test_variant_is_the_shipped_controller_and_its_rates_are_those_of_a_built_filter():
    from dataclasses import replace

    from ucat_twin.control.controller import FaultTolerantController
    from ucat_twin.control.guidance import Guidance
    from ucat_twin.core.params import FilterParams, FinParams, GuidanceParams

    sc = dg.load("fr_smc", 1.5)
    shipped = Simulation(sc).run().log.data
    _, res = dg.run_case("fr_smc", 1.5)
    assert np.array_equal(shipped, res.log.data)
    # rates written into the built controller's row = a controller built with those rates
    from ucat_twin.sim.build import controller_model_of

    c = sc.controller
    built = FaultTolerantController(
        c.type, controller_options={"dofs": tuple(c.dofs), "model": controller_model_of(sc)},
        guidance=Guidance(replace(GuidanceParams(), lookahead_distance=c.lookahead_distance), dt=0.01,
                          heading=c.heading),
        allocation_method=c.allocation, fin=replace(FinParams(), a_max=c.a_max),
        filter_params=FilterParams(gamma_a=10.0, gamma_phi=7.0, dt=0.01), control_period=0.01)
    direct = Simulation(sc, controller=built).run().log.data
    variant = Simulation(sc, controller=dg.build_controller_variant(sc, gamma_phi=7.0)).run().log.data
    assert np.array_equal(direct, variant) and not np.array_equal(direct, shipped)
    with pytest.raises(ConfigError):
        dg.build_controller_variant(sc, gamma_a=200.0)  # gamma dt > 1: refused like FilterParams


def test_counterfactual_options_change_what_they_name():
    base = dg.run_case("fr_smc", 1.5)[1].log
    fast = dg.run_case("fr_smc", 1.5, gamma_phi=10.0)[1].log
    i = slice(1, None)
    # the allocation's first demands are the same; the zero-direction filter then moves faster
    assert np.array_equal(base["tau"][0], fast["tau"][0])
    assert np.abs(np.diff(fast["zero_direction_cmd"][:20], axis=0)).sum() > \
        1.5 * np.abs(np.diff(base["zero_direction_cmd"][:20], axis=0)).sum()
    lab = dg.run_case("fr_smc", 1.5, nominal_model="lab_sim")[1].log
    plant = dg.run_case("fr_smc", 1.5, nominal_model="plant")[1].log
    # Eq. 44 scales by M: the plant's surge and heave inertia (22.5, 45.5 kg) against lab_sim's (59, 168 kg)
    rms = lambda x: float(np.sqrt(np.mean(x ** 2)))  # noqa: E731
    assert rms(plant["tau"][:, 0]) < 0.6 * rms(lab["tau"][:, 0])
    assert rms(plant["tau"][:, 2]) < 0.6 * rms(lab["tau"][:, 2])
    assert dg.load("fr_smc", 1.5, nominal_model="lab_sim").controller.nominal_model == "lab_sim"
    sc = dg.load("fr_smc", 1.5, a_max=math.pi)
    assert sc.controller.a_max == math.pi and not np.array_equal(base["amplitude_cmd"][i][:50], dg.run_case(
        "fr_smc", 0.5, a_max=math.pi)[1].log["amplitude_cmd"][i][:50])
    # a sway push to starboard on the hull: the uncontrolled sway follows it
    calm = dg.run_case("nominal_pid", 2.0)[1].log
    pushed = dg.run_case("nominal_pid", 2.0, sway_force=0.5)[1].log
    assert pushed["nu"][-50:, 1].mean() > calm["nu"][-50:, 1].mean() + 0.01
    with pytest.raises(ConfigError, match="nominal_model"):
        dg.load("fr_smc", 1.0, nominal_model="lab")  # the scenario loader's own error


def test_wrench_chain_is_the_twins_and_the_allocation_asks_no_roll_or_pitch():
    sc = dg.load("fr_smc", 2.0)
    sim = Simulation(sc)
    log = sim.run().log
    chain = dg.wrench_chain(log, sc)
    # the realised wrench of the last row is the twin's own thrust wrench (geometry, signs, hinge points)
    assert np.allclose(chain["realised"][-1], sim.twin.thrust_wrench_body(), rtol=1e-12, atol=1e-12)
    # the allocation meets K = M = 0 and the demanded (scaled) surge and heave on the twin's geometry
    assert np.abs(chain["allocated"][:, 3:5]).max() < 1e-9
    scale = log["scale"]
    assert np.allclose(chain["allocated"][:, [0, 2]], log["tau"][:, [0, 2]] * scale[:, None], atol=1e-9)
    # the dead fin gives nothing in any stage
    assert dg.dead_fins(log) == ("FR",)
    t = dg.tilt_summary(log, sc)
    assert t["allocated_K_rms"] < 1e-9 and t["commanded_K_rms"] > 1e-3


def test_restoring_moment_and_hinge_arms():
    assert dg.restoring_moment() == pytest.approx((19.0 * 9.81 + 0.5) * 0.02)
    ha = dg.hinge_arm_check()
    assert np.allclose(ha["derived"]["roll_arm_ratio"], 1.0) and np.allclose(ha["derived"]["pitch_arm_ratio"], 1.0)
    assert np.allclose(ha["lab_sim"]["roll_arm_ratio"], 0.096 / 0.15)
    assert np.allclose(ha["lab_sim"]["pitch_arm_ratio"], 0.226 / 0.26)
    assert ha["derived"]["max_unasked_moment"] < 1e-12 and ha["lab_sim"]["max_unasked_moment"] < 1e-12


def test_operating_point_damping_is_the_towing_rigs():
    from ucat_twin.plant import rig

    p = parameter_set("derived")
    d = dg.operating_point_damping([0.4] * 4, [0.0] * 4, (), 0.0)
    ref = rig.linear_damping("surge", 0.4, hull=p.hull, fin=p.fin, settle_cycles=dg.SETTLE_CYCLES,
                             average_cycles=dg.AVERAGE_CYCLES)
    assert d["surge"] - d["surge_idle"] == pytest.approx(ref, rel=1e-9, abs=1e-12)
    assert d["surge"] - d["surge_idle"] > 0.5  # the README's rig table: about 1.1 N s/m at 0.4 rad
    # zero-directions 0: the four thrusts cancel (Eq. 5's symmetry)
    assert np.abs(d["thrust_wrench"]).max() < 1e-3


def test_surge_routh_numbers():
    r = dg.surge_routh(0.0)
    m = 19.0 + 3.53  # derived: rigid + Lamb's surge added mass
    assert r["m"] == pytest.approx(m, rel=1e-3)
    assert r["d_required"] == pytest.approx(m * 0.18 / 1.15 - 1.2, rel=1e-3)  # Table 4: 2.33 N s/m
    assert r["margin"] < 0
    assert dg.surge_routh(r["d_required"] + 0.01)["margin"] > 0 > dg.surge_routh(r["d_required"] - 0.01)["margin"]


def _circle_log(offset: float) -> RunLog:
    """The reference on a circle of radius 1 m travelled anticlockwise seen from above (NED: x north,
    y east; heading decreasing), the robot ``offset`` m farther out, moving along it with sway v."""
    log = RunLog(2000)
    for k in range(2000):
        t = 0.01 * k
        a = 0.1 * t
        ref = np.array([math.cos(a), -math.sin(a)])
        pos = (1.0 + offset) * ref
        log.append(t=t, eta=[pos[0], pos[1], 0.5, 0, 0, -a - math.pi / 2], eta_d=[ref[0], ref[1], 0.5, 0, 0, 0],
                   nu=[0.1, 0.02, 0, 0, 0, -0.1])
    return log


def test_track_errors_split_along_and_across():
    tr = dg.track_errors(_circle_log(0.1), skip_s=1.0)
    assert tr["along_mean"] == pytest.approx(0.0, abs=1e-6)  # the one-sided tangent at the last row
    # anticlockwise (to port): outward is to starboard of the direction of travel; eta_d - eta points
    # inward, i.e. to port: negative
    assert tr["cross_mean"] == pytest.approx(-0.1, rel=1e-6)
    assert tr["sideslip_mean"] == pytest.approx(math.atan2(0.02, 0.1))
    assert tr["yaw_rate_mean"] == pytest.approx(-0.1)


def test_circular_mean_and_fin_statistics():
    assert dg.circular_mean(np.array([[math.pi - 0.1], [-math.pi + 0.1]]))[0] == pytest.approx(math.pi)
    sc, res = dg.run_case("rl_pid", 2.0)
    fs = dg.fin_statistics(res.log)
    i = 2  # RL dead: it neither flaps nor pushes
    assert fs["thrust_mean"][i] == 0.0 and fs["amplitude_median"][i] < 0.05
    assert all(fs["amplitude_p10"][j] <= fs["amplitude_median"][j] <= fs["amplitude_p90"][j] for j in range(4))


def test_study_writes_its_files(tmp_path):
    res = dg.study(1.0, pid_runs=("nominal_pid", "fr_pid"), smc_runs=("nominal_smc", "fr_smc"),
                   counterfactuals=(dg.BASE, f"{dg.BASE}, gamma_A = gamma_phi = 3", dg.PLANT))
    paths = dg.write_outputs(res, tmp_path)
    names = sorted(p.name for p in paths)
    assert names == ["diagnostics.json", "diagnostics.md", "diagnostics_pid_fins.png",
                     "diagnostics_pid_sideslip.png", "diagnostics_smc_moments.png"]
    md = (tmp_path / "diagnostics.md").read_text()
    assert "## 1. Why the PID" in md and "## 2. Why the SMC" in md and "1 s each" in md
    data = json.loads((tmp_path / "diagnostics.json").read_text())
    assert set(data["smc"]) == {"lab_sim model", "lab_sim model, gamma_A = gamma_phi = 3", "plant model"}
    assert data["pid"]["fr_pid"]["dead"] == ["FR"]
    row = data["pid_side_force"]["fr_pid"]
    assert row["delta_y"] == pytest.approx(data["pid"]["fr_pid"]["rig"]["side_force"]
                                           - data["pid"]["nominal_pid"]["rig"]["side_force"])
    rig = data["pid"]["fr_pid"]["rig"]
    assert rig["side_force"] == pytest.approx(rig["wrench"][1] - rig["thrust_wrench"][1])
    assert (tmp_path / "diagnostics_smc_moments.png").read_bytes()[:4] == b"\x89PNG"
    with pytest.raises(ConfigError, match="pid_runs"):
        dg.study(1.0, pid_runs=("fr_pid",))
    with pytest.raises(ConfigError, match="counterfactuals"):
        dg.study(1.0, counterfactuals=("plant model",))


def test_cli_bad_duration_is_one_line_and_writes_nothing(tmp_path, capsys):
    from ucat_twin.app.cli import main

    out = tmp_path / "d"
    assert main(["diagnose", "--duration", "0.001", "--out", str(out)]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "duration" in err[0] and "0.001" in err[0]
    assert not out.exists()
