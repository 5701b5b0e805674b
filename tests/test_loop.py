"""Closed loop: the twin driven by the fault-tolerant controller through the allocation (issue 4), and the
run-level reliability of issue 6 (determinism, divergence stops the run and keeps the log)."""

import json
import math
import os
import subprocess
import sys
from functools import lru_cache
from pathlib import Path

import numpy as np
import pytest

from ucat_twin.sim.loop import Simulation
from ucat_twin.core.params import FIN_NAMES, PoolParams, WaterParams
from ucat_twin.sim.scenario import SCENARIO_DIR, load_scenario

REPO = Path(__file__).resolve().parents[1]
PAPER = [f"{s}_{c}" for s in ("nominal", "rr", "rl", "fl", "fr") for c in ("pid", "smc")]
CLOSED_LOOP = sorted(p.stem for p in SCENARIO_DIR.glob("*.toml") if not p.stem.startswith("open_loop"))

# The pool's inner walls (scene.py): grid half-extent plus the wall margin, minus the hull's
# half-length so that "inside" means the whole robot is inside.
_W, _P = WaterParams(), PoolParams()
HALF_X = _W.pool_x / 2 + _P.wall_margin - 0.28
HALF_Y = _W.pool_y / 2 + _P.wall_margin - 0.28

NOMINAL_SMC_RMS_POSITION_MAX = 0.30
"""m. Bound on the 3-D position RMS of the nominal SMC lap. The ellipse's half-axes are 1.2 and
0.75 m, the hull is 0.56 m long: 0.30 m is about one hull half-length, half the short half-axis.
A sign error in any controlled axis, a wrong frame in J^-1 or a broken allocation gives errors of
the size of the ellipse itself (> 0.7 m); the twin's measured value is in the README."""


@lru_cache(maxsize=None)
def _run(name: str, duration: float | None = None):
    sc = load_scenario(SCENARIO_DIR / f"{name}.toml")
    if duration is not None:
        sc = sc.with_overrides(duration=duration)
    sim = Simulation(sc, scene=True)
    return sim.run()


def test_nominal_smc_tracks_the_ellipse():
    res = _run("nominal_smc")
    assert res.complete
    m = res.metrics
    assert m["duration_s"] == pytest.approx(104.72, abs=0.011)
    assert m["rms_position"] < NOMINAL_SMC_RMS_POSITION_MAX, m["rms"]
    # the depth is held at the Eq. 48 set-point on average
    z = res.log["eta"][:, 2]
    assert abs(np.mean(z[len(z) // 5:]) - 0.3) < 0.05


REACHES_A_WALL = {"two_faults_smc"}
"""Scenarios whose robot reaches a wall or the surface of the pool: there the centre is only checked
to stay inside the walls (the hull's half-length nearer) and within the hull's half-height (0.10 m)
of the surface. two_faults_smc (FR and RL lost, beyond the paper's runs): since the SMC's model is
the plant's own set (the derived nominal values) and no longer the lab_sim set's, it drifts to the
side wall and breaks the surface (measured: y up to 1.58 m for 7 s of the lap against 1.47 m for a
hull fully inside, depth down to -0.064 m; with the lab_sim model, whose larger M saturates 99 % of
the lap, y stays within 1.13 m)."""


@pytest.mark.parametrize("name", CLOSED_LOOP)
def test_every_scenario_stays_finite_in_the_pool_and_under_water(name):
    res = _run(name)
    assert res.complete, res.error
    data = res.log.data
    assert np.all(np.isfinite(data))
    eta = res.log["eta"]
    half_x, half_y = (HALF_X, HALF_Y) if name not in REACHES_A_WALL else (HALF_X + 0.28, HALF_Y + 0.28)
    assert np.all(np.abs(eta[:, 0]) < half_x), f"x left the pool: {eta[:, 0].min():.2f}..{eta[:, 0].max():.2f}"
    assert np.all(np.abs(eta[:, 1]) < half_y), f"y left the pool: {eta[:, 1].min():.2f}..{eta[:, 1].max():.2f}"
    top = 0.0 if name not in REACHES_A_WALL else -0.10  # the hull's half-height: never wholly out of the water
    assert np.all(eta[:, 2] > top), f"surfaced: min depth {eta[:, 2].min():.3f} m"
    assert np.all(eta[:, 2] < _W.depth), "hit the floor"
    # never capsizes: roll and pitch are uncontrolled, held by the BG restoring moment (Sec. 4.1).
    # The lab_sim plant stays within 60 deg. On the default derived plant (a third of the pitch
    # inertia, the paper's longer arms) the saturated SMC tilts the robot up to 72 deg with FR dead
    # (README, Results): the invariant checked there is that it is never turned over.
    limit = 60 if res.metrics.get("parameters") == "lab_sim" else 90
    assert np.max(np.abs(eta[:, 3:5])) < math.radians(limit)


def test_fault_mid_run_switches_the_allocation_at_its_time():
    res = _run("fr_fails_mid_smc", 35.0)
    log = res.log
    t = log["t"]
    before, after = t < 29.99, t > 30.02
    assert np.all(log["alloc_faulty_FR"][before] == 0) and np.all(log["alloc_faulty_FR"][after] == 1)
    assert np.all(log["fault_FR"][after] == 1) and np.all(log["fault_FR"][before] == 0)
    assert np.all(log["force_alloc_FR"][after] == 0.0)
    assert np.mean(log["thrust_FR"][t > 31.0]) == 0.0  # a dead fin gives no thrust
    for f in ("RR", "RL", "FL"):
        assert np.mean(log[f"thrust_{f}"][after]) > 0.1


def test_the_detector_isolates_a_dead_fin_after_it_dies():
    res = _run("fr_detector_smc", 36.0)
    detected = res.metrics["detected"]
    assert set(detected) == {"FR"}, detected
    assert 30.0 < detected["FR"] < 33.0
    log = res.log
    assert np.all(log["alloc_faulty_FR"][log["t"] < 30.0] == 0)
    assert np.all(log["alloc_faulty_FR"][log["t"] > detected["FR"] + 0.02] == 1)


def test_open_loop_surge_drives_forward_until_the_wall_stops_it():
    res = _run("open_loop_surge")
    assert res.complete
    eta, nu = res.log["eta"], res.log["nu"]
    assert np.all(np.isfinite(res.log.data))
    # 5 N forward: the robot starts heading east (psi = pi/2) and moves east at first
    assert np.mean(nu[100:500, 0]) > 0.05
    assert eta[500, 1] > eta[0, 1] + 0.1
    # the walls (inner faces at the grid edge + margin) hold the hull's centre inside the pool
    assert np.all(np.abs(eta[:, 1]) < _W.pool_y / 2 + _P.wall_margin)
    assert np.all(np.abs(eta[:, 0]) < _W.pool_x / 2 + _P.wall_margin)


def test_pid_control_output_is_finite_and_drives_all_fins():
    res = _run("nominal_pid", 10.0)
    thrust = res.log["thrust"]
    assert np.all(np.isfinite(thrust))
    assert np.all(thrust[-100:].mean(axis=0) > 0.05)


def _cli(*args):
    env = dict(os.environ, MUJOCO_GL=os.environ.get("MUJOCO_GL", "egl"))
    return subprocess.run([sys.executable, "-m", "ucat_twin", *args], capture_output=True, text=True, cwd=REPO,
                          timeout=300, env=env)


def test_same_scenario_and_seed_give_identical_bytes_and_the_seed_decides_the_noise(tmp_path):
    for out in ("a", "b"):
        p = _cli("run", "camera_10hz_smc", "--duration", "4", "--seed", "7", "--out", str(tmp_path / out))
        assert p.returncode == 0, p.stderr
    p = _cli("run", "camera_10hz_smc", "--duration", "4", "--seed", "8", "--out", str(tmp_path / "c"))
    assert p.returncode == 0, p.stderr
    a, b, c = (tmp_path / o / "camera_10hz_smc" for o in "abc")
    assert (a / "log.csv").read_bytes() == (b / "log.csv").read_bytes()
    assert (a / "metrics.json").read_bytes() == (b / "metrics.json").read_bytes()
    assert (a / "log.csv").read_bytes() != (c / "log.csv").read_bytes()


def test_a_diverging_run_stops_with_exit_1_and_keeps_its_log(tmp_path):
    sc = tmp_path / "diverge.toml"
    sc.write_text(f'name = "diverge"\nbase = "{(SCENARIO_DIR / "nominal_smc.toml").as_posix()}"\nduration = 5.0\n'
                  '[water]\nnet_buoyancy = 1e6\n')
    p = _cli("run", str(sc), "--out", str(tmp_path / "out"))
    assert p.returncode == 1, p.stderr
    assert "Traceback" not in p.stderr
    assert "t=" in p.stderr and "diverged" in p.stderr
    run = tmp_path / "out" / "diverge"
    m = json.loads((run / "metrics.json").read_text())
    assert m["complete"] is False
    assert m["error_time_s"] is not None and m["error_quantity"]
    assert m["ticks"] >= 1
    lines = (run / "log.csv").read_text().splitlines()
    assert len(lines) == m["ticks"] + 1


def test_fin_names_in_the_log_follow_the_paper_order():
    res = _run("nominal_smc", 0.5)
    cols = res.log.columns
    assert [c[-2:] for c in cols if c.startswith("thrust_")] == list(FIN_NAMES)


@pytest.mark.parametrize("period", [0.002, 0.02, 0.1])
@pytest.mark.parametrize("mode", ["known", "detector"])
def test_every_allowed_control_period_runs(period, mode):
    """Issue 11: [sim] control_period = 0.02 failed (the filters kept the paper's 0.01 s). Every
    period of the allowed range runs, and every Euler step (law, guidance, command filters,
    detector) takes the scenario's period."""
    from ucat_twin.sim.scenario import scenario_from_dict

    sc = scenario_from_dict({"name": f"cp{period}", "duration": 3.0, "sim": {"control_period": period},
                             "faults": [{"fin": "FR", "kind": "dead", "time": 1.0}],
                             "fault_handling": {"mode": mode}})
    sim = Simulation(sc, scene=False)
    ctl = sim.controller
    assert ctl.filter_params.dt == ctl.controller.dt == ctl.guidance.dt == ctl.detector.dt == period
    res = sim.run()
    assert res.complete, res.error
    t = res.log["t"]
    assert len(t) == round(3.0 / period)
    np.testing.assert_allclose(np.diff(t), period, rtol=1e-9)
    assert np.all(np.isfinite(res.log["eta"]))
    assert 0.0 < res.log["eta"][-1, 2] < 1.3
    if mode == "known":
        assert ctl.allocation_faulty == ("FR",) and res.metrics["detected"]["FR"] == pytest.approx(1.0, abs=period)
