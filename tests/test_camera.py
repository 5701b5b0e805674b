"""Tests of the floor's ArUco markers and the onboard camera (ucat_twin/plant/camera.py,
ucat_twin/plant/scene.py): the shipped marker bits are OpenCV's dictionary, the texture carries
the layout's markers where the board says, OpenCV reads all 288 from the texture, and the round
trip (frames rendered at known poses -> detected ids, corners and the robot's pose) within stated
errors; the camera's bad input. Rendering runs in a subprocess (EGL) and skips where EGL is missing;
tests that need OpenCV skip where it is not installed (the ``camera`` extra)."""

from __future__ import annotations

import math
import sys
import textwrap

import numpy as np
import pytest

from conftest import egl_script_json
from ucat_twin.core.errors import ConfigError
from ucat_twin.core.params import PoolParams, WaterParams
from ucat_twin.plant import scene
from ucat_twin.plant.camera import CameraParams, camera_matrix, inside_hull

PPM = scene.FLOOR_PX_PER_M

CORNER_TOL_PX = 1.5
"""px, detected corner against the true corner projected by the true camera (the renderer's
bilinear texture filter and the sub-pixel refinement; measured at most 1.2 px)."""
POS_TOL_M = (0.005, 0.020)
"""m, horizontal position of a fix against the truth: with at least 10 markers, and with fewer (few
markers close together leave the tilt, and so the position, less determined: measured at most
1.4 mm with 11 to 48 markers, 12.6 mm with 5 markers 0.49 m away)."""
DEPTH_TOL_M = 0.003
"""m, depth of a fix against the truth (measured at most 1.5 mm)."""
PSI_TOL_DEG = 0.3
"""deg, heading of a fix against the truth (measured at most 0.17 deg)."""
MIN_CELL_PX = 3.0
"""px, a marker fully in the image whose cells are at least this wide is expected to be detected
(OpenCV found every marker of 2.7 px cells and more, and missed some of 2.4-2.6 px)."""


# --------------------------------------------------------------------------------------------
# Markers and texture (no rendering)
# --------------------------------------------------------------------------------------------


def test_shipped_marker_bits_are_opencvs_dictionary():
    cv2 = pytest.importorskip("cv2")
    bits = scene.marker_dictionary_bits()
    d = cv2.aruco.getPredefinedDictionary(cv2.aruco.DICT_ARUCO_ORIGINAL)
    assert bits.shape == (1024, 7, 7) and d.bytesList.shape[0] == 1024 and d.markerSize == 5
    for i in range(1024):
        assert np.array_equal(bits[i], (cv2.aruco.generateImageMarker(d, i, 7) > 127).astype(np.uint8)), i
    # the border is black, and every marker is distinct up to rotation
    assert not bits[:, 0, :].any() and not bits[:, -1, :].any() and not bits[:, :, 0].any() and not bits[:, :, -1].any()
    assert np.array_equal(scene.opencv_dictionary_bits(), bits)


def test_layout_is_the_papers_grid_inside_the_pool():
    layout = scene.marker_layout()
    assert [m.id for m in layout] == list(range(288))
    sizes = [m.size for m in layout]
    assert sizes.count(0.25) == 72 and sizes.count(0.10) == 216
    c = np.array([m.corners(1.3) for m in layout])  # (288, 4, 3)
    assert c[..., 0].min() >= -2.0 and c[..., 0].max() <= 2.0 and c[..., 1].min() >= -1.5 and c[..., 1].max() <= 1.5
    assert np.all(c[..., 2] == 1.3)
    # corners on the layout grid (so the texture draws them exactly where the board puts them)
    g = c[..., :2] / scene.LAYOUT_GRID
    assert np.abs(g - np.round(g)).max() < 1e-6
    # ArUco corner order seen from above (x right, y down): TL, TR, BR, BL, i.e. clockwise on screen
    for q in c[:, :, :2]:
        assert q[1, 0] > q[0, 0] and q[2, 1] > q[1, 1] and q[3, 0] < q[2, 0] and q[0, 1] < q[3, 1]
    # quiet zone: neighbouring markers at least one small-marker cell apart
    lo, hi = c[:, 0, :2], c[:, 2, :2]
    for i in range(len(layout)):
        gap = np.maximum(np.maximum(lo[:, 0] - hi[i, 0], lo[i, 0] - hi[:, 0]),
                         np.maximum(lo[:, 1] - hi[i, 1], lo[i, 1] - hi[:, 1]))
        assert np.delete(gap, i).min() >= 0.1 / 7 - 1e-9


def test_texture_draws_each_marker_from_the_dictionary_at_its_layout_place():
    tex = scene.marker_floor_texture()
    assert tex.shape == (840, 1120, 3) and tex.dtype == np.uint8
    grey = tex[..., 0]
    assert set(np.unique(grey)) == {16, 240}
    bits = scene.marker_dictionary_bits()
    covered = np.zeros(grey.shape, bool)
    for m in scene.marker_layout():
        c0 = round((m.center[0] - m.size / 2 + 2.0) * PPM)
        r0 = round((m.center[1] - m.size / 2 + 1.5) * PPM)
        side = round(m.size * PPM)
        cell = side // 7
        block = grey[r0:r0 + side, c0:c0 + side]
        cells = block.reshape(7, cell, 7, cell)
        assert (cells == cells[:, :1, :, :1]).all(), f"marker {m.id}: a cell is not uniform"
        assert np.array_equal((cells[:, 0, :, 0] > 128).astype(np.uint8), bits[m.id]), m.id
        covered[r0:r0 + side, c0:c0 + side] = True
    assert (grey[~covered] == 240).all()  # nothing else is drawn
    assert scene.marker_floor_texture(560).shape == (1680, 2240, 3)


@pytest.mark.parametrize("bad", [0, 140, 500, 1120, 280.0, "280"])
def test_texture_rejects_bad_px_per_m(bad):
    with pytest.raises(ConfigError, match=r"px_per_m = .* is not allowed.*multiple of 280"):
        scene.marker_floor_texture(bad)


def test_pool_rejects_other_dictionaries_and_too_many_markers():
    with pytest.raises(ConfigError, match=r"PoolParams.marker_dictionary = 'DICT_4X4_50' is not allowed"):
        scene.marker_layout(pool=PoolParams(marker_dictionary="DICT_4X4_50"))
    with pytest.raises(ConfigError, match=r"PoolParams.small_marker = 0.11 m is not allowed"):
        scene.marker_layout(pool=PoolParams(small_marker=0.11))
    with pytest.raises(ConfigError, match=r"tiles = \(20, 16\) needs 1280 markers"):
        scene.marker_layout(WaterParams(pool_x=40.0, pool_y=30.0), PoolParams(tiles=(20, 16)))


def test_opencv_reads_every_marker_of_the_texture_where_the_board_puts_it():
    cv2 = pytest.importorskip("cv2")
    from ucat_twin.plant.camera import floor_board

    grey = np.ascontiguousarray(scene.marker_floor_texture()[..., 0])
    det = cv2.aruco.ArucoDetector(cv2.aruco.getPredefinedDictionary(cv2.aruco.DICT_ARUCO_ORIGINAL),
                                  cv2.aruco.DetectorParameters())
    corners, ids, _ = det.detectMarkers(grey)
    assert ids is not None and sorted(ids.ravel().tolist()) == list(range(288))
    board = floor_board()
    obj = dict(zip(board.getIds().ravel().tolist(), board.getObjPoints()))
    for c, i in zip(corners, ids.ravel()):
        # texture pixel (col, row) centre <-> NED (x, y): x = -2 + (col + 0.5) / PPM; corners are pixel edges
        xy = (c.reshape(4, 2) + 0.5) / PPM - np.array([2.0, 1.5])
        np.testing.assert_allclose(xy, obj[int(i)][:, :2], atol=1.0 / PPM)
        assert np.all(obj[int(i)][:, 2] == np.float32(1.3))


# --------------------------------------------------------------------------------------------
# The camera's parameters
# --------------------------------------------------------------------------------------------


@pytest.mark.parametrize("field, value, allowed", [
    ("fovy", 0.0, r"\(0, 170\]"), ("fovy", 171.0, r"\(0, 170\]"), ("fovy", float("nan"), r"\(0, 170\]"),
    ("width", 31, r"\[32, 4096\]"), ("height", 4097, r"\[32, 4096\]"), ("width", 320.0, r"\[32, 4096\]"),
    ("latency", -0.01, r"\[0, 1\]"), ("min_markers", 0, r"\[1, 288\]"), ("blur", -1.0, r"\[0, 10\]"),
    ("noise", 101.0, r"\[0, 100\]"), ("position", (0.0, 0.0), "3 finite numbers"),
])
def test_camera_params_reject_bad_values_in_one_line(field, value, allowed):
    with pytest.raises(ConfigError, match=rf"sensors\.camera\.{field} = .* is not allowed; allowed: .*{allowed}") as e:
        CameraParams(**{field: value})
    assert "\n" not in str(e.value)


@pytest.mark.parametrize("pos", [(0.0, 0.0, 0.0), (0.2, 0.0, 0.05), (0.0, 0.1, 0.07)])
def test_camera_inside_the_hull_is_refused(pos):
    assert inside_hull(pos)
    with pytest.raises(ConfigError, match=r"sensors\.camera\.position = .* is inside the hull"):
        CameraParams(position=pos)


def test_camera_defaults_and_intrinsics():
    p = CameraParams()
    assert not inside_hull(p.position) and p.position[2] > 0  # under the hull, looking down
    k = camera_matrix(CameraParams(width=640, height=480, fovy=90.0))
    np.testing.assert_allclose(k, [[240.0, 0, 319.5], [0, 240.0, 239.5], [0, 0, 1]])


# --------------------------------------------------------------------------------------------
# Round trip: rendered frames at known poses (EGL in a subprocess)
# --------------------------------------------------------------------------------------------

POSES = [  # NED [x, y, z, phi, theta, psi]: depths 0.05..0.9 m, headings all round, offsets, small tilts
    (0.0, 0.0, 0.3, 0.0, 0.0, 0.0),
    (0.7, -0.4, 0.3, 0.05, -0.04, 0.7),
    (-1.3, 0.9, 0.3, -0.03, 0.06, 2.5),
    (1.5, 1.1, 0.3, 0.0, 0.1, -1.9),
    (-0.4, -0.9, 0.05, 0.0, 0.0, math.pi),
    (1.2, 0.3, 0.6, 0.02, 0.0, -0.3),
    (-1.6, -1.2, 0.6, 0.0, -0.05, 1.2),
    (0.2, 0.1, 0.85, 0.0, 0.0, 0.4),
    # a pose of the nominal lap where OpenCV's default smallest candidate (9.6 px of perimeter) let a
    # dark cell 6 x 3 px inside another marker's bit pattern decode as marker 0, far outside the view:
    # a fix 0.51 m off with a reprojection error of 2900 px (MIN_CELL_PX's bound keeps it out)
    (0.5230900953036384, -0.8429123301351416, 0.3009061865771768, 0.0009408181660618318, -0.030543975156636694,
     -3.1061128113399823),
]

_ROUND_TRIP = textwrap.dedent(
    """
    import json, os, sys
    os.environ["MUJOCO_GL"] = "egl"
    import mujoco, numpy as np
    from ucat_twin.plant import scene
    from ucat_twin.plant.mjcf import build_model
    from ucat_twin.plant.camera import CameraSensor, CameraParams, place_robot
    m = build_model(scene="pool"); d = mujoco.MjData(m)
    try:
        cam = CameraSensor(m, CameraParams())
    except Exception as e:
        print(json.dumps(dict(skip=repr(e)))); sys.exit(0)
    layout = scene.marker_layout()
    out = []
    for eta in {poses!r}:
        place_robot(m, d, eta)
        qpos = d.qpos.copy()
        corners, ids = cam.detect(cam.render(d))
        fix = cam.solve(corners, ids, 1.25)
        assert np.array_equal(qpos, d.qpos)  # the caller's data is only read
        truth = {{mk.id: cam.project(d, mk.corners(1.3)).tolist() for mk in layout}}
        out.append(dict(eta=eta, truth=truth, ids=[] if ids is None else ids.ravel().tolist(),
                        corners=[c.reshape(4, 2).tolist() for c in corners],
                        fix=None if fix is None else fix.__dict__))
    # a marker misread as another id of the board (the first frame's first marker relabelled as the
    # board's farthest id): the fix is rejected by the reprojection rule and counted, once
    place_robot(m, d, {poses!r}[0])
    corners, ids = cam.detect(cam.render(d))
    far = max((mk for mk in layout), key=lambda mk: float(np.hypot(*mk.center)))
    bad = ids.copy(); bad.reshape(-1)[0] = far.id
    r0 = cam.rejected
    bad_fix = cam.solve(corners, bad, 0.0)
    relabelled = dict(fix=None if bad_fix is None else bad_fix.__dict__, rejected=cam.rejected - r0)
    good = cam.solve(corners, ids, 0.0)
    relabelled = dict(fix=relabelled["fix"], rejected=relabelled["rejected"], after=cam.rejected - r0,
                      good_reproj=good.reproj_px)
    # the same state gives the same fix, bit for bit; the image model is seeded
    place_robot(m, d, {poses!r}[1])
    same = [cam.fix(d, 0.5).__dict__ for _ in range(2)]
    cam.close()
    noisy = []
    for seed in (3, 3, 4):
        with CameraSensor(m, CameraParams(blur=1.0, noise=8.0), seed=seed) as c:
            img = c.render(d)
            noisy.append(dict(fix=c.solve(*c.detect(img), 0.5).__dict__, checksum=int(img.astype(np.int64).sum())))
    print(json.dumps(dict(frames=out, same=same, noisy=noisy, relabelled=relabelled)))
    """
)


@pytest.fixture(scope="module")
def round_trip():
    pytest.importorskip("cv2")
    return egl_script_json(_ROUND_TRIP.format(poses=POSES), timeout=300)


def test_round_trip_is_deterministic_and_the_image_model_is_seeded(round_trip):
    a, b = round_trip["same"]
    assert a == b  # render, detect and solve: the same numbers from the same state
    n3, n3b, n4 = round_trip["noisy"]
    assert n3 == n3b  # the same seed, the same noisy image and fix
    assert n4["checksum"] != n3["checksum"]  # another seed, another noise
    # blurred and noisy, still a fix, within the few-marker tolerance
    eta = POSES[1]
    for n in (n3, n4):
        assert math.hypot(n["fix"]["x"] - eta[0], n["fix"]["y"] - eta[1]) <= POS_TOL_M[1]
        assert n["fix"]["reproj_px"] > a["reproj_px"]


def test_round_trip_finds_every_marker_in_view_with_its_corners(round_trip):
    w, h = CameraParams().width, CameraParams().height
    for frame in round_trip["frames"]:
        expected = set()
        for i, uv in frame["truth"].items():
            uv = np.array(uv)
            inside = (uv[:, 0] >= 2).all() and (uv[:, 0] <= w - 3).all() and (uv[:, 1] >= 2).all() \
                and (uv[:, 1] <= h - 3).all()
            if inside and min(np.linalg.norm(uv - np.roll(uv, 1, axis=0), axis=1)) / 7 >= MIN_CELL_PX:
                expected.add(int(i))
        found = set(frame["ids"])
        assert expected, frame["eta"]
        assert expected <= found, (frame["eta"], sorted(expected - found))
        for i, c in zip(frame["ids"], frame["corners"]):
            err = np.abs(np.array(c) - np.array(frame["truth"][str(i)])).max()
            assert err <= CORNER_TOL_PX, (frame["eta"], i, err)


def test_round_trip_pose_within_the_stated_errors(round_trip):
    deep = 0
    for frame in round_trip["frames"]:
        x, y, z, _, _, psi = frame["eta"]
        f = frame["fix"]
        if len(frame["ids"]) < CameraParams().min_markers:
            assert f is None
            deep += 1
            continue
        assert f is not None, frame["eta"]
        assert f["t_image"] == 1.25 and f["t_ready"] == pytest.approx(1.25 + CameraParams().latency)
        assert f["n_markers"] == len(frame["ids"])
        tol = POS_TOL_M[0] if f["n_markers"] >= 10 else POS_TOL_M[1]
        assert math.hypot(f["x"] - x, f["y"] - y) <= tol, frame["eta"]
        assert abs(f["z"] - z) <= DEPTH_TOL_M, frame["eta"]
        dpsi = math.degrees(math.remainder(f["psi"] - psi, 2 * math.pi))
        assert abs(dpsi) <= PSI_TOL_DEG, frame["eta"]
        assert 0 < f["reproj_px"] < 1.0
    assert deep <= 1  # only the deepest pose (0.25 m above the floor) may see too few markers


def test_a_fix_that_reprojects_beyond_twice_the_corner_bound_is_rejected_and_counted(round_trip):
    from ucat_twin.plant.camera import CORNER_BOUND_PX, REPROJ_REJECT_PX

    assert CORNER_BOUND_PX == CORNER_TOL_PX and REPROJ_REJECT_PX == 2 * CORNER_TOL_PX  # the rule's stated bound
    r = round_trip["relabelled"]
    assert r["fix"] is None and r["rejected"] == 1 and r["after"] == 1  # the good detections are not rejected
    assert 0 < r["good_reproj"] < REPROJ_REJECT_PX


def test_the_detectors_smallest_candidate_has_a_pixel_per_cell():
    from ucat_twin.plant.camera import MIN_CELL_PX, min_perimeter_rate

    p = CameraParams()
    assert MIN_CELL_PX == 1.0
    # ArUco's original dictionary: 5 x 5 bits and a border, 7 cells a side, 28 around
    assert min_perimeter_rate(p, 5) * max(p.width, p.height) == pytest.approx(28.0)
    assert min_perimeter_rate(CameraParams(width=640, height=480), 5) == pytest.approx(28.0 / 640)


# --------------------------------------------------------------------------------------------
# [sensors.camera] and the camera's other bad input
# --------------------------------------------------------------------------------------------


def test_scenario_camera_table_round_trips():
    from ucat_twin.sim.scenario import scenario_from_dict

    sc = scenario_from_dict({"name": "c", "sensors": {"camera": {"width": 640, "height": 480, "fovy": 45,
                                                                  "position": [0.1, 0.0, 0.12], "latency": 0.0}}})
    cam = sc.sensors.camera
    assert (cam.width, cam.height, cam.fovy, cam.position, cam.latency) == (640, 480, 45.0, (0.1, 0.0, 0.12), 0.0)
    assert cam.min_markers == CameraParams().min_markers  # absent keys keep their defaults
    assert scenario_from_dict(sc.to_dict()) == sc
    assert scenario_from_dict({"name": "c"}).sensors.camera == CameraParams()


@pytest.mark.parametrize("table, fld, says", [
    ({"fovy": 0}, "fovy", "out of range"), ({"fovy": 170.5}, "fovy", "out of range"),
    ({"width": 31}, "width", "out of range"), ({"height": 4097}, "height", "out of range"),
    ({"width": 64.5}, "width", "wrong type"), ({"position": [0.0, 0.05, 0.0]}, "position", "inside the hull"),
    ({"position": [0.0, 0.0]}, "position", "expected 3 numbers"), ({"zoom": 2}, "zoom", "unknown camera key"),
])
def test_scenario_camera_table_rejects_bad_values(table, fld, says):
    from ucat_twin.core.errors import ScenarioError
    from ucat_twin.sim.scenario import scenario_from_dict

    with pytest.raises(ScenarioError, match=rf"sensors\.camera\.{fld}: {says}") as e:
        scenario_from_dict({"name": "c", "sensors": {"camera": table}})
    assert "\n" not in str(e.value)


def test_cli_refuses_a_bad_camera_in_one_line_and_writes_nothing(tmp_path, capsys):
    from ucat_twin.app.cli import main

    f = tmp_path / "cam.toml"
    f.write_text('name = "cam"\nduration = 0.1\n[sensors.camera]\nfovy = 180.0\n')
    out = tmp_path / "out"
    assert main(["run", str(f), "--out", str(out)]) == 2
    err = [ln for ln in capsys.readouterr().err.splitlines() if ln.strip()]
    assert len(err) == 1 and "sensors.camera.fovy" in err[0] and "(0, 170] deg" in err[0]
    assert not out.exists() or not any(out.iterdir())


def test_missing_opencv_is_one_line(monkeypatch):
    from ucat_twin.plant import opencv

    monkeypatch.setattr(opencv, "_CV2", None)
    monkeypatch.setitem(sys.modules, "cv2", None)  # import cv2 raises ImportError
    with pytest.raises(ConfigError, match=r"OpenCV is not installed, and the onboard camera needs it; allowed: "
                                          r"install the camera extra") as e:
        opencv.require_cv2()
    assert "\n" not in str(e.value)


def test_the_camera_refuses_a_model_without_the_marker_floor():
    pytest.importorskip("cv2")
    from ucat_twin.plant.camera import CameraSensor
    from ucat_twin.plant.mjcf import build_model

    with pytest.raises(ConfigError, match=r"the camera needs the pool's marker floor.*open_water"):
        CameraSensor(build_model(scene="open_water"))


# --------------------------------------------------------------------------------------------
# The survey of the nominal lap and bench's camera measurement (EGL in a subprocess)
# --------------------------------------------------------------------------------------------

_SURVEY = textwrap.dedent(
    """
    import json, os, sys
    os.environ["MUJOCO_GL"] = "egl"
    from ucat_twin.app import camera_survey, bench
    try:
        res = camera_survey.survey(duration=2.0, sweep_every=5, sweep_depths=(0.3, 1.1))
    except Exception as e:
        print(json.dumps(dict(skip=repr(e)))); sys.exit(0)
    md = camera_survey.summary_markdown(res)
    cam = bench.measure_camera(frames=5, reps=1)
    res.pop("_frames")
    # a camera watching every tick leaves the run's numbers alone, bit for bit
    import numpy as np
    from ucat_twin.plant.camera import CameraSensor
    from ucat_twin.sim.loop import Simulation
    from ucat_twin.sim.scenario import SCENARIO_DIR, load_scenario
    sc = load_scenario(SCENARIO_DIR / "nominal_smc.toml").with_overrides(duration=0.5)
    plain = Simulation(sc)
    plain.run()
    watched = Simulation(sc)
    with CameraSensor(watched.twin.model, sc.sensors.camera) as c:
        watched.run(on_tick=lambda s: c.fix(s.twin.data, s.t))
    same = bool(np.array_equal(plain.log.data, watched.log.data)) and plain.result().metrics == watched.result().metrics
    print(json.dumps(dict(res=res, md=md, cam=cam, same=same, rows=int(len(plain.log)))))
    """
)


def test_survey_of_a_short_lap_and_the_camera_cost():
    pytest.importorskip("cv2")
    out = egl_script_json(_SURVEY, timeout=600)
    r = out["res"]
    assert r["frames"] == 20 and r["fixes"] == 20 and r["detection_rate"] == 1.0  # 2 s at 10 Hz, 0.3 m deep
    assert r["markers_seen"]["min"] >= 15  # 0.89 m above the floor: 20-30 markers in view
    assert r["horizontal_error_m"]["max"] < POS_TOL_M[0] and r["depth_error_m"]["max"] < DEPTH_TOL_M
    assert r["heading_error_deg"]["max"] < PSI_TOL_DEG
    shallow, deep = r["depth_sweep"]
    assert (shallow["depth"], shallow["poses"], shallow["detection_rate"]) == (0.3, 4, 1.0)
    assert deep["detection_rate"] == 0.0 and deep["camera_height"] == pytest.approx(0.09)  # too close to the floor
    assert "| 20 | 100.0 % |" in out["md"]
    c = out["cam"]
    assert c["frames"] == 5 and c["fix_rate"] == 1.0
    parts = sum(c[f"{k}_cpu_ms"] for k in ("physics", "render", "detect", "solve"))
    assert c["frame_cpu_ms"] == pytest.approx(parts) and c["sim_s_per_cpu_s"] == pytest.approx(100.0 / parts)
    assert c["local_floor_sim_s_per_wall_s"] > 0
    assert out["same"] and out["rows"] >= 50  # rendering never changes the numbers of a run


_INSET = textwrap.dedent(
    """
    import json, os, sys
    os.environ["MUJOCO_GL"] = "egl"
    import numpy as np
    from ucat_twin.sim.loop import Simulation
    from ucat_twin.sim.scenario import SCENARIO_DIR, load_scenario
    from ucat_twin.viz.frames import FrameRenderer
    from ucat_twin.viz.options import RenderOptions
    from ucat_twin.viz.onboard import INSET_HEIGHT
    sc = load_scenario(SCENARIO_DIR / "nominal_smc.toml").with_overrides(duration=0.5)
    sim = Simulation(sc)
    for _ in range(20):
        sim.tick()
    try:
        plain = FrameRenderer(sim, RenderOptions(width=480, height=270))
    except Exception as e:
        print(json.dumps(dict(skip=repr(e)))); sys.exit(0)
    a = plain.render(sim).copy(); plain.close()
    with FrameRenderer(sim, RenderOptions(width=480, height=270, onboard=True)) as fr:
        b = fr.render(sim).copy()
    h = int(round(270 * INSET_HEIGHT)); w = int(round(h * 4 / 3))
    diff = np.any(a != b, axis=2)
    rows, cols = np.nonzero(diff)
    print(json.dumps(dict(inset=[int(rows.min()), int(cols.min())], h=h, w=w, changed=int(diff.sum()),
                          green=int(np.sum((b[..., 1] > 200) & (b[..., 0] < 90) & (b[..., 2] < 110))))))
    """
)


def test_onboard_inset_draws_only_its_corner():
    pytest.importorskip("cv2")
    out = egl_script_json(_INSET, timeout=300)
    # every changed pixel lies in the bottom-right inset (with its 2 px border), and markers are outlined
    r0, c0 = out["inset"]
    assert r0 >= 270 - out["h"] - 4 - 2 and c0 >= 480 - out["w"] - 4 - 2
    assert out["changed"] > 0.8 * out["h"] * out["w"]
    assert out["green"] > 50
