"""The state estimator (ucat_twin.plant.estimator): a Kalman filter fed by late, lossy position
fixes, run inside the sensors' kernel; its out-of-sequence fusion; its place in the engine's tick,
the run log and metrics; the [sensors] fields that drive it."""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest

from conftest import egl_script_json
from ucat_twin.core.errors import ConfigError, ScenarioError
from ucat_twin.plant import estimator as est
from ucat_twin.plant.sensors import SS_EST, SensorModel, SensorParams

T = 0.01


def _truth(n: int, q: float, seed: int) -> np.ndarray:
    """(n, 2, 2) a constant-velocity truth [p, v] per horizontal axis driven by white acceleration
    of spectral density q, sampled exactly per tick (the filter's own model, so the filter is
    consistent with it)."""
    rng = np.random.default_rng(seed)
    Q = q * np.array([[T ** 3 / 3, T ** 2 / 2], [T ** 2 / 2, T]])
    L = np.linalg.cholesky(Q)
    F = np.array([[1.0, T], [0.0, 1.0]])
    x = np.zeros((n, 2, 2))
    x[0] = [[0.5, 0.05], [-0.3, 0.02]]
    for k in range(1, n):
        for a in range(2):
            x[k, a] = F @ x[k - 1, a] + L @ rng.standard_normal(2)
    return x


def _drive(params: SensorParams, truth: np.ndarray, seed: int = 3, offset: float = 0.0):
    """Feed the sensor model (and so the filter) the truth tick by tick; returns the model and
    per tick the estimate (x, y), the filter's position variances and the fixes fused."""
    m = SensorModel(params, seed, control_period=T)
    n = truth.shape[0]
    out = np.zeros((n, 2))
    var = np.zeros((n, 2))
    fused = np.zeros(n)
    nu = np.zeros(6)
    for k in range(n):
        eta = np.array([truth[k, 0, 0], truth[k, 1, 0], 0.3, 0.0, 0.0, 0.0])
        nu[0], nu[1] = truth[k, 0, 1], truth[k, 1, 1]
        meas = m.measure(k * T, eta, nu, np.zeros(4))
        if k == 0 and offset:  # start the filter off the truth: it must converge
            m.state[SS_EST + est.ES_XS] += offset
            m.state[SS_EST + est.ES_XS + 2] -= offset
        out[k] = meas.eta[:2] if k else (m.state[SS_EST + est.ES_XS], m.state[SS_EST + est.ES_XS + 2])
        P = est.xy_covariance(m.state[SS_EST:])
        var[k] = P[0, 0, 0], P[1, 0, 0]
        fused[k] = m.state[SS_EST + est.ES_FIX_FUSED]
    return m, out, var, fused


LAGGED = dict(position_rate=10.0, position_noise=0.02, velocity_source="estimated", fix_latency=0.05,
              fix_dropout=0.2)


def test_the_filter_converges_on_late_lossy_fixes_within_its_own_covariance():
    """Fixes at 10 Hz, 2 cm noise, 50 ms late, a fifth lost, the filter started 0.3 m off: after
    the start the position error stays within 3 sigma of the filter's own covariance (Gaussian:
    99.7 % of ticks; the bound allows 1 %), and its mean squared error is its mean variance."""
    p = SensorParams(**LAGGED)
    q = p.estimator_accel ** 2 * 0.1  # the filter's process noise (module rule): the truth is its model
    n = 3000
    truth = _truth(n, q, seed=11)
    m, xy, var, fused = _drive(p, truth, offset=0.3)
    err = xy - truth[:, :, 0]
    assert abs(err[0, 0]) == pytest.approx(0.3, abs=1e-9)  # it did start off
    settled = slice(200, n)  # 2 s: twenty fix periods
    within = np.abs(err[settled]) <= 3.0 * np.sqrt(var[settled])
    assert within.mean() >= 0.99, within.mean()
    # consistent: the mean squared error is the filter's mean variance (normalised error ~ 1;
    # the errors are correlated over about a fix period, so 2800 ticks are some 280 independent
    # samples: std of the ratio sqrt(2 / 280) = 0.085, 4 std allowed)
    ratio = float(np.mean(err[settled] ** 2) / np.mean(var[settled]))
    assert 1.0 - 0.34 <= ratio <= 1.0 + 0.34, ratio
    s = est.fix_error_summary(m.state[SS_EST:])
    assert s["frames"] == 300 and s["fixes"] + s["dropped"] == s["frames"]
    # a fifth lost: binomial std over 300 frames is 0.023; 4 std either side
    assert 0.8 - 0.093 <= s["detection_rate"] <= 0.8 + 0.093
    assert s["fused"] + int(m.state[SS_EST + est.ES_NQ]) == s["fixes"] == fused.sum() + m.state[SS_EST + est.ES_NQ]
    assert s["latency_mean_s"] == pytest.approx(0.05, abs=1e-12)
    # the fixes' error is the noise drawn: RMS of a 2-D Gaussian of 0.02 m per axis is 0.028 m
    assert s["rms_m"] == pytest.approx(0.02 * math.sqrt(2), rel=0.15)
    assert s["mean_m"] <= s["p95_m"] <= s["max_m"]


def test_out_of_sequence_fusion_equals_in_order_fusion_bit_for_bit():
    """The same fixes (same seed: the same noise, the same dropouts) delivered 50 ms late and
    fused at their image times, or delivered at once: once the late ones have all arrived the
    filter's state and covariance are the same numbers."""
    truth = _truth(1000, 0.05, seed=5)
    late = SensorParams(**LAGGED)
    now = SensorParams(**{**LAGGED, "fix_latency": 0.0})
    m_late, xy_late, _, fused_late = _drive(late, truth)
    m_now, xy_now, _, fused_now = _drive(now, truth)
    assert fused_late.sum() == fused_now.sum() > 50
    # every fix of tick k arrives at k + 5 in the late run
    assert np.array_equal(np.flatnonzero(fused_late), np.flatnonzero(fused_now) + 5)
    # at ticks 5..9 of each period the last fix has arrived in both: the estimates agree exactly
    ticks = [k for k in range(15, 1000) if k % 10 >= 5]
    assert np.array_equal(xy_late[ticks], xy_now[ticks])
    a, b = m_late.state[SS_EST:], m_now.state[SS_EST:]
    for name in ("xs", "pxy", "zs", "pz"):
        assert np.array_equal(a[est.EST_S.slice(name)], b[est.EST_S.slice(name)]), name
    # while a fix is in flight they differ (the late filter has not seen it yet)
    assert not np.array_equal(xy_late[[k for k in range(15, 1000) if k % 10 < 5]],
                              xy_now[[k for k in range(15, 1000) if k % 10 < 5]])


def test_a_fix_older_than_the_ring_is_counted_stale_not_fused():
    m = SensorModel(SensorParams(velocity_source="estimated", position_rate=10.0), 0, control_period=T)
    eta, nu = np.zeros(6), np.zeros(6)
    m.measure(0.0, eta, nu, np.zeros(4))
    es = m.state[SS_EST:]
    est.push_fix_kernel(es, 0.0, 0.0, 1.0, 1.0, 1.0, 1.0)  # an image of t = 0 ...
    t_late = (est.RING + 1) * T
    m.measure(t_late, eta, nu, np.zeros(4))  # ... that arrives past the ring
    assert es[est.ES_STALE] == 1.0


def test_estimated_velocities_reach_the_controller_in_the_body_frame():
    """The measurement row's u, v come from the filter (R^T of the earth velocity with the IMU's
    heading), not the truth; the angular rates stay the IMU's."""
    p = SensorParams(velocity_source="estimated")
    m = SensorModel(p, 0, control_period=T)
    psi = 0.7
    v_earth = np.array([0.2, -0.1])
    eta = np.array([0.0, 0.0, 0.3, 0.0, 0.0, psi])
    for k in range(400):  # a fix every tick at the true position, moving at v_earth
        eta[:2] = v_earth * k * T
        nu = np.array([9.0, 9.0, 0.0, 0.01, 0.02, 0.03])  # a true u, v the filter must not pass on
        meas = m.measure(k * T, eta, nu, np.zeros(4))
    c, s = math.cos(psi), math.sin(psi)
    u, v = c * v_earth[0] + s * v_earth[1], -s * v_earth[0] + c * v_earth[1]
    assert meas.nu[0] == pytest.approx(u, abs=2e-3) and meas.nu[1] == pytest.approx(v, abs=2e-3)
    assert list(meas.nu[3:]) == [0.01, 0.02, 0.03]


# ------------------------------------------------------------------------------ in the engine
def _short(seconds: float = 6.0, **sensors):
    from ucat_twin.sim.scenario import load_scenario
    from pathlib import Path

    sc = load_scenario(Path(__file__).resolve().parents[1] / "scenarios" / "nominal_smc.toml")
    return dataclasses.replace(sc, duration=seconds, sensors=dataclasses.replace(sc.sensors, **sensors))


def test_an_estimated_lap_logs_the_error_trace_and_fix_metrics_deterministically():
    from ucat_twin.sim.engine import Engine
    from ucat_twin.sim.loop import Simulation

    sc = _short(**LAGGED)
    runs = [Simulation(sc).run() for _ in range(2)]
    a, b = runs
    assert a.complete and np.array_equal(a.log.data, b.log.data)  # same scenario + seed: same numbers
    assert np.all(np.isfinite(a.log.data))
    fe = a.metrics["fix_error"]
    assert fe["frames"] == 60 and fe["fused"] == a.log["fix_fused"].sum() == fe["fixes"]
    e = a.log["est_err"]
    assert np.any(e[:, :2] != 0.0) and np.any(e[:, 3:] != 0.0)
    rms = a.metrics["estimator"]
    assert rms["rms_x"] == pytest.approx(float(np.sqrt(np.mean(e[:, 0] ** 2))), rel=1e-9)
    # the lockstep batch (two sims in one engine) gives the same numbers as the run alone
    eng = Engine([sc, sc.with_overrides(seed=4)])
    eng.run()
    assert np.array_equal(eng.log(0).data, a.log.data)
    assert not np.array_equal(eng.log(1).data, a.log.data)  # another seed, other noise
    # without the estimator its columns are zero and metrics.json has no fix_error
    plain = Simulation(_short(1.0)).run()
    assert not plain.log["est_err"].any() and "fix_error" not in plain.metrics


@pytest.mark.parametrize("text, field", [
    ('[sensors]\nvelocity_source = "kalman"\n', "sensors.velocity_source"),
    ('[sensors]\nposition_source = "camera"\n[scene]\nkind = "open_water"\n', "sensors.position_source"),
    ('[sensors]\nfix_latency = 0.05\n', "sensors.fix_latency"),
    ('[sensors]\nvelocity_source = "estimated"\nfix_latency = 0.6\n', "sensors.fix_latency"),
    ('[sensors]\nfix_dropout = 1.0\n', "sensors.fix_dropout"),
    ('[sensors]\nfix_std = 0.0\n', "sensors.fix_std"),
    ('[sensors]\nestimator_accel = -1\n', "sensors.estimator_accel"),
])
def test_bad_sensing_fields_are_refused_in_one_line(tmp_path, text, field):
    from ucat_twin.sim.scenario import load_scenario

    f = tmp_path / "s.toml"
    f.write_text('base = "nominal_smc.toml"\n' + text)
    import shutil
    from pathlib import Path

    shutil.copy(Path(__file__).resolve().parents[1] / "scenarios" / "nominal_smc.toml", tmp_path)
    with pytest.raises(ScenarioError) as info:
        load_scenario(f)
    msg = str(info.value)
    assert field in msg and "\n" not in msg and "allowed" in msg


def test_sensor_params_refuse_bad_sensing_values():
    with pytest.raises(ConfigError, match="fix_latency"):
        SensorParams(fix_latency=0.1)  # late fixes need the filter
    with pytest.raises(ConfigError, match="position_source"):
        SensorParams(position_source="gps")
    assert SensorParams(velocity_source="estimated", fix_latency=0.1).estimator
    assert not SensorParams().estimator and SensorParams().ideal


def test_the_cli_refuses_the_camera_over_open_water_in_one_line_and_writes_nothing(tmp_path, capsys):
    from ucat_twin.app.cli import main

    f = tmp_path / "cam_open.toml"
    f.write_text('name = "cam_open"\nduration = 1.0\n[controller]\ntype = "smc"\n[sensors]\n'
                 'position_source = "camera"\nvelocity_source = "estimated"\n[scene]\nkind = "open_water"\n')
    out = tmp_path / "out"
    assert main(["run", str(f), "--out", str(out)]) == 2
    err = [ln for ln in capsys.readouterr().err.splitlines() if ln.strip()]
    assert len(err) == 1 and "sensors.position_source" in err[0] and "open_water" in err[0]
    assert "Traceback" not in err[0] and not out.exists()


# ------------------------------------------------------------------------ the camera in the loop
_CAMERA_LAP = """
import json, os, sys
os.environ["MUJOCO_GL"] = "egl"
import dataclasses
import numpy as np
from ucat_twin.sim.scenario import SCENARIO_DIR, load_scenario
from ucat_twin.sim.loop import Simulation
try:
    import cv2  # noqa: F401
    from ucat_twin.plant.camera import CameraSensor, CameraParams
    from ucat_twin.plant.mjcf import build_model
    import mujoco
    m = build_model(scene="pool"); d = mujoco.MjData(m)
    cam = CameraSensor(m, CameraParams())
except Exception as e:
    print(json.dumps(dict(skip=repr(e)))); sys.exit(0)
out = {}
from ucat_twin.plant.camera import place_robot
place_robot(m, d, (0.4, -0.2, 0.3, 0.0, 0.0, 0.5))
a = cam.render(d); b = cam.render(d); c = CameraSensor(m, CameraParams()).render(d)
out["render_same"] = bool(np.array_equal(a, b) and np.array_equal(a, c))
base = load_scenario(SCENARIO_DIR / "nominal_smc.toml")
sens = dataclasses.replace(base.sensors, position_source="camera", velocity_source="estimated")
lap = Simulation(dataclasses.replace(base, sensors=sens)).run()
ideal = Simulation(base).run()
out["lap"] = dict(complete=lap.complete, finite=bool(np.all(np.isfinite(lap.log.data))), rows=len(lap.log),
                  metrics={k: lap.metrics[k] for k in ("rms_position", "fix_error", "estimator")},
                  fused=float(lap.log["fix_fused"].sum()), ideal_rms_position=ideal.metrics["rms_position"])
short = dataclasses.replace(base, duration=3.0, sensors=sens)
r1, r2 = Simulation(short).run(), Simulation(short).run()
r3 = Simulation(short).run(on_tick=lambda sim: None)  # the tick-by-tick path (a renderer's)
out["same_compiled"] = bool(np.array_equal(r1.log.data, r2.log.data))
out["same_tick_path"] = bool(np.array_equal(r1.log.data, r3.log.data))
from ucat_twin.sim.engine import Engine
eng = Engine([short, short.with_overrides(seed=7)], nthread=2)
eng.run()
out["batch_lanes"] = len(eng.lanes)
out["same_batched"] = bool(np.array_equal(eng.log(0).data, r1.log.data))
eng.close()
print(json.dumps(out))
"""


@pytest.fixture(scope="module")
def camera_lap():
    pytest.importorskip("cv2")
    return egl_script_json(_CAMERA_LAP, timeout=900, unavailable="camera unavailable")


def test_a_camera_in_the_loop_nominal_lap_completes_with_its_fixes_and_estimate(camera_lap):
    """nominal_smc, one lap, position from the hull camera's marker fixes and position and
    velocity from the filter: it completes with every logged number finite; a frame every
    1 / CAMERA_RATE s from t = 0; every fix fused but the last in flight; the fixes' error within
    the camera's round-trip bound (CAMERA_FIX_STD); the position RMS of the lap is stated beside
    the ideal lap's."""
    from ucat_twin.plant.camera import CameraParams
    from ucat_twin.plant.sensors import CAMERA_RATE
    from ucat_twin.sim.scenario import ONE_LAP

    lap = camera_lap["lap"]
    assert lap["complete"] and lap["finite"] and lap["rows"] == round(ONE_LAP / T)
    fe = lap["metrics"]["fix_error"]
    assert fe["frames"] == math.floor(ONE_LAP * CAMERA_RATE + 1e-9) + 1
    assert fe["dropped"] == 0 and fe["stale"] == 0 and fe["detection_rate"] == fe["fixes"] / fe["frames"] > 0.5
    assert fe["fixes"] - fe["fused"] <= 1 and lap["fused"] == fe["fused"]
    # every fix within the camera's round-trip bound with ten markers and more (CAMERA_FIX_STD):
    # no misread marker reaches the filter (a candidate under a pixel per cell once decoded as a
    # board id metres away and gave a fix 0.5 m off); the reprojection rule's rejections are counted
    assert fe["markers_min"] >= 10
    assert fe["mean_m"] <= fe["p95_m"] <= fe["max_m"] <= est.CAMERA_FIX_STD
    assert fe["rejected"] >= 0 and fe["fixes"] + fe["rejected"] <= fe["frames"]
    assert fe["latency_mean_s"] == pytest.approx(CameraParams().latency, abs=1e-9)  # the camera's stated latency
    e = lap["metrics"]["estimator"]
    assert e["position_source"] == "camera" and e["ticks"] == lap["rows"]
    # stated, not bounded by a tuned number: the lap's position RMS with the camera and without, the
    # estimate's error and the largest fix error
    print(f"camera lap rms_position {lap['metrics']['rms_position']:.4f} m, ideal {lap['ideal_rms_position']:.4f} m; "
          f"estimate rms x {e['rms_x']:.4f} m, y {e['rms_y']:.4f} m; largest fix error {fe['max_m']:.4f} m")
    assert all(math.isfinite(v) for v in (lap["metrics"]["rms_position"], e["rms_x"], e["rms_y"], e["rms_u"]))


def test_a_camera_run_is_deterministic_on_both_paths_and_the_render_repeats(camera_lap):
    assert camera_lap["render_same"]  # the same state renders the same image (a fresh sensor too)
    assert camera_lap["same_compiled"]  # the same scenario and seed: the same numbers, bit for bit
    assert camera_lap["same_tick_path"]  # tick by tick (as a renderer steps it): the same numbers
    # in a lockstep batch (one lane: the camera's GL context stays in the calling thread) sim 0 has
    # the numbers it has alone
    assert camera_lap["batch_lanes"] == 1 and camera_lap["same_batched"]


def test_the_campaign_axes_set_the_sensing_fields():
    from ucat_twin.campaign.spec import AXES, apply_point
    from ucat_twin.sim.scenario import scenario_from_dict

    base = _short(1.0)
    sc = scenario_from_dict(apply_point(base, {"position_source": "camera", "velocity_source": "estimated",
                                               "camera_noise": 4.0, "fix_latency": 0.0}))
    assert sc.sensors.position_source == "camera" and sc.sensors.velocity_source == "estimated"
    assert sc.sensors.camera.noise == 4.0 and sc.sensors.estimator
    sc = scenario_from_dict(apply_point(base, {"velocity_source": "estimated", "fix_latency": 0.1,
                                               "fix_dropout": 0.25}))
    assert (sc.sensors.fix_latency, sc.sensors.fix_dropout, sc.sensors.position_source) == (0.1, 0.25, "ideal")
    assert AXES["fix_dropout"].inside(0.0) and not AXES["fix_dropout"].inside(1.0)


def test_the_video_renderer_does_not_change_a_camera_run(tmp_path):
    """The camera is a sensor with its own renderer: a run rendered to MP4 (the chase camera's
    frames interleaved with the hull camera's) logs the numbers of the same run headless."""
    import os
    import subprocess
    import sys
    from pathlib import Path

    pytest.importorskip("cv2")
    base = Path(__file__).resolve().parents[1] / "scenarios" / "nominal_smc.toml"
    f = tmp_path / "cam_short.toml"
    f.write_text(f'name = "cam_short"\nbase = "{base.as_posix()}"\nduration = 1.0\n[sensors]\n'
                 'position_source = "camera"\nvelocity_source = "estimated"\n')
    env = dict(os.environ, MUJOCO_GL="egl")
    cmd = [sys.executable, "-m", "ucat_twin"]
    r = subprocess.run(cmd + ["render", str(f), "--out", str(tmp_path / "video"), "--width", "160", "--height", "96",
                              "--jobs", "1"], capture_output=True, text=True, env=env, timeout=600)
    if r.returncode != 0 and ("EGL" in r.stderr or "render" in r.stderr.lower() and "GL" in r.stderr):
        pytest.skip(f"no offscreen GL here: {r.stderr.strip()[-200:]}")
    assert r.returncode == 0, r.stderr[-2000:]
    h = subprocess.run(cmd + ["run", str(f), "--out", str(tmp_path / "headless")], capture_output=True, text=True,
                       env=env, timeout=600)
    assert h.returncode == 0, h.stderr[-2000:]
    a = (tmp_path / "video" / "runs" / "cam_short" / "log.csv").read_text()
    b = (tmp_path / "headless" / "cam_short" / "log.csv").read_text()
    assert a == b and len(a.splitlines()) == 101


def test_cli_run_with_the_camera_in_the_loop_picks_offscreen_gl(tmp_path):
    """`run` turns MuJoCo's GL off (it draws nothing) unless a scenario's onboard camera is in the
    loop: then the program takes the offscreen backend instead, with MUJOCO_GL unset by the user."""
    import json
    import os
    import subprocess
    import sys

    from ucat_twin.sim.scenario import SCENARIO_DIR

    pytest.importorskip("cv2")
    (tmp_path / "cam.toml").write_text(
        f'name = "cam_cli"\nbase = "{(SCENARIO_DIR / "nominal_smc.toml").as_posix()}"\nduration = 0.3\n'
        '[sensors]\nposition_source = "camera"\nvelocity_source = "estimated"\n')
    env = {k: v for k, v in os.environ.items() if k != "MUJOCO_GL"}
    p = subprocess.run([sys.executable, "-m", "ucat_twin", "run", "cam.toml", "--out", "o"], cwd=tmp_path, env=env,
                       capture_output=True, text=True, timeout=300)
    assert p.returncode == 0, p.stderr
    fe = json.loads((tmp_path / "o" / "cam_cli" / "metrics.json").read_text())["fix_error"]
    assert fe["frames"] == 3 and fe["fixes"] == 3, fe
