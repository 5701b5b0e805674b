"""Offscreen MP4 renders (ucat_twin.viz.render): options, frame timing, the 2-second render in a child
process (decodes, frame count, size, not blank), rendering leaves the physics unchanged, and an
interrupted render leaves no file under the final name.

The rendering tests need offscreen OpenGL through EGL (on a machine without a GPU, Mesa's
software EGL); they skip with the reason when a probe process cannot create an EGL context.
"""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest

from ucat_twin.viz import render
from ucat_twin.core.errors import ConfigError
from ucat_twin.sim.loop import Simulation
from ucat_twin.sim.runlog import RunLog
from ucat_twin.sim.scenario import SCENARIO_DIR, load_scenario

from conftest import bundled_scenario

PY = sys.executable
REPO = Path(__file__).resolve().parents[1]
SMALL = dict(width=320, height=180, fps=30)
DURATION = 2.0


def _egl_probe() -> tuple[bool, str]:
    code = (
        "import os; os.environ['MUJOCO_GL'] = 'egl'\n"
        "import mujoco\n"
        "m = mujoco.MjModel.from_xml_string('<mujoco><worldbody><geom size=\"1\"/></worldbody></mujoco>')\n"
        "r = mujoco.Renderer(m, 16, 16); r.update_scene(mujoco.MjData(m)); r.render(); print('ok')\n"
    )
    try:
        p = subprocess.run([PY, "-c", code], capture_output=True, text=True, timeout=60,
                           env={**os.environ, "MUJOCO_GL": "egl"})
    except subprocess.TimeoutExpired:
        return False, "EGL probe timed out"
    if p.returncode == 0 and "ok" in p.stdout:
        return True, ""
    tail = (p.stderr or p.stdout).strip().splitlines()[-1:] or ["no output"]
    return False, f"offscreen EGL rendering unavailable: {tail[0]}"


_EGL = _egl_probe()
needs_egl = pytest.mark.skipif(not _EGL[0], reason=_EGL[1] or "EGL unavailable")


def _scenario(name: str = "fr_smc", duration: float = DURATION):
    return bundled_scenario(name, duration)


# ---------------------------------------------------------------------------- no GL needed
def test_options_take_the_scenarios_render_section_and_explicit_values_win():
    sc = _scenario()
    o = render.RenderOptions().resolve(sc)
    assert (o.width, o.height, o.fps, o.camera) == (sc.render.width, sc.render.height, sc.render.fps,
                                                    sc.render.camera)
    o = render.RenderOptions(width=320, height=180, fps=24, camera="top").resolve(sc)
    assert (o.width, o.height, o.fps, o.camera) == (320, 180, 24, "top")


class _Args:
    width, height, fps, camera = 640, None, None, "top"


def test_options_from_cli_args_leave_none_to_the_scenario():
    o = render.RenderOptions.from_args(_Args())
    assert (o.width, o.height, o.fps, o.camera) == (640, None, None, "top")
    r = o.resolve(_scenario())
    assert (r.width, r.height, r.fps, r.camera) == (640, 540, 30, "top")


@pytest.mark.parametrize(
    "kwargs, message",
    [
        (dict(width=161), "width = 161 is not allowed; it must be an even integer in [16, 3840]"),
        (dict(height=4000), "height = 4000 is not allowed; it must be an even integer in [16, 3840]"),
        (dict(fps=0), "fps = 0 is not allowed; it must be an integer in [1, 120]"),
        (dict(camera="side"), "camera = 'side' is not allowed; it must be one of chase, top"),
        (dict(crf=60), "crf = 60 is not allowed; it must be an integer in [0, 51]"),
        (dict(trail_seconds=-1.0), "trail_seconds = -1.0 is not allowed; it must be a finite number > 0 (s)"),
    ],
)
def test_bad_options_raise_config_error_naming_option_value_and_allowed(kwargs, message):
    with pytest.raises(ConfigError) as exc:
        render.RenderOptions(**kwargs).resolve(None)
    assert str(exc.value) == message
    assert isinstance(exc.value, ValueError)


def test_frame_count_rounds_duration_times_fps():
    assert render.frame_count(2.0, 30) == 60
    assert render.frame_count(104.72, 30) == 3142  # one lap: 3141.6 -> 3142 frames
    assert render.frame_count(0.01, 30) == 1


def test_chase_camera_stays_inside_the_pool_walls():
    box = ((-2.2, 2.2), (-1.7, 1.7))
    d_free = render.chase_distance([0.0, 0.0, -0.3], 90.0, -12.0, box)
    assert d_free == render.CHASE_DISTANCE  # mid-pool: the full distance
    for look, az in (([0.0, -1.0, -0.3], 90.0), ([1.6, 0.0, -0.3], 180.0), ([-1.5, 1.2, -0.3], 315.0)):
        d = render.chase_distance(look, az, -12.0, box)
        a, e = np.radians(az), np.radians(-12.0)
        cam = np.asarray(look) - d * np.array([np.cos(e) * np.cos(a), np.cos(e) * np.sin(a), np.sin(e)])
        assert render.CHASE_MIN_DISTANCE <= d < render.CHASE_DISTANCE
        assert box[0][0] < cam[0] < box[0][1] and box[1][0] < cam[1] < box[1][1], (look, az, cam)
    assert render.chase_distance([0.0, -1.69, -0.3], 90.0, -12.0, box) == render.CHASE_MIN_DISTANCE
    assert render.chase_distance([0.0, 0.0, -0.3], 90.0, -12.0, None) == render.CHASE_DISTANCE


def test_render_many_checks_targets_before_starting_processes(tmp_path):
    with pytest.raises(ConfigError, match="one per scenario"):
        render.render_many([_scenario()], [], render.RenderOptions(**SMALL))
    with pytest.raises(ConfigError, match="width = 15"):
        render.render_many([_scenario()], [tmp_path / "a.mp4"], render.RenderOptions(width=15))
    assert not list(tmp_path.iterdir())


def test_fault_clock_records_onset_at_the_tick_the_fault_was_applied():
    clock = render.FaultClock(0.0)
    clock.observe(0.01, {})
    clock.observe(0.02, {})
    clock.observe(0.03, {"FR": "dead"})  # injected between the ticks ending at 0.02 and 0.03
    clock.observe(0.04, {"FR": "dead"})
    assert clock.onset == {"FR": ("dead", 0.02)}
    clock.observe(0.05, {"FR": "dead", "RL": "stuck"})
    assert clock.onset["RL"] == ("stuck", 0.04) and clock.onset["FR"] == ("dead", 0.02)
    clock.observe(0.06, {})  # healed
    assert clock.onset == {}


def test_caption_names_scenario_controller_time_fault_and_allocation():
    sc = load_scenario(SCENARIO_DIR / "fr_fails_mid_smc.toml").with_overrides(duration=31.0)
    sim = Simulation(sc, scene=False)
    clock = render.FaultClock(sim.t)
    lines = [text for text, _ in render.caption_lines(sim, clock)]
    assert lines[0].startswith("fr_fails_mid_smc") and "SMC" in lines[0]
    assert lines[2] == "all fins healthy"
    while sim.t < 30.05:
        sim.tick()
        clock.observe(sim.t, sim.twin.faults)
    lines = render.caption_lines(sim, clock)
    assert lines[1][0] == f"t = {sim.t:6.1f} s"
    assert lines[2][0] == "fault: FR dead since 30.0 s"
    assert lines[2][1][0] > 200 and lines[2][1][1] < 150  # drawn in red
    assert "without FR" in lines[3][0]


def test_reference_path_is_the_ellipse_of_eqs_46_47_from_the_initial_position():
    sim = Simulation(_scenario("nominal_smc"), scene=False)
    eta0 = sim.twin.true_state().eta
    pts = render.reference_path_mj(sim)  # MuJoCo world: x north, y west, z up
    x, y_east, depth = pts[:, 0], -pts[:, 1], -pts[:, 2]
    np.testing.assert_allclose(pts[0], [eta0[0], -eta0[1], -0.3], atol=1e-12)  # starts at x_i, y_i
    np.testing.assert_allclose(pts[0], pts[-1], atol=1e-9)  # one closed lap
    assert np.isclose(x.max() - x.min(), 2 * 1.2, atol=1e-3)  # 2 L_x (Table 3)
    assert np.isclose(y_east.max() - y_east.min(), 2 * 0.75, atol=1e-3)  # 2 L_y
    np.testing.assert_allclose(depth, 0.3)  # z_p (Eq. 48)


# ---------------------------------------------------------------------------- rendering
@pytest.fixture(scope="module")
def small_render(tmp_path_factory):
    """One 2-second render of fr_smc (FR dead from t = 0) at 160 x 90, 30 fps, in a child process
    through render_many (as the CLI does)."""
    if not _EGL[0]:
        pytest.skip(_EGL[1])
    out = tmp_path_factory.mktemp("render")
    sc = _scenario("fr_smc")
    video = out / "fr_smc.mp4"
    res = render.render_many([sc], [video], render.RenderOptions(**SMALL), runs_dir=out / "runs",
                             processes=1, progress=False)
    return sc, out, video, res[0]


@needs_egl
def test_two_second_render_decodes_with_expected_frames_and_size(small_render):
    import imageio.v2 as imageio

    sc, out, video, res = small_render
    assert res["ok"], res.get("error")
    assert res["video"] == str(video) and video.is_file()
    assert not [p.name for p in out.iterdir() if ".tmp" in p.name]  # no temporary file left
    frames = np.stack(list(imageio.mimread(video, memtest=False)))
    # frame k at t = k / fps for k < round(duration x fps): 2 s x 30 fps = 60 frames
    assert frames.shape == (60, 180, 320, 3)
    assert res["frames"] == 60
    meta = imageio.get_reader(video).get_meta_data()
    assert meta["codec"] == "h264" and abs(meta["fps"] - 30) < 1e-6
    probe = subprocess.run(
        [_ffmpeg(), "-hide_banner", "-i", str(video)], capture_output=True, text=True
    ).stderr
    assert "yuv420p" in probe
    # not blank: below the caption (rows >= 40 %) every frame shows the robot, the floor markers
    # and the path (plain water alone has a pixel std of about 1), and the scene moves
    below = frames[:, int(0.4 * 180):].reshape(len(frames), -1)
    stds = below.std(axis=1)
    assert stds.min() > 15.0, stds.min()
    assert np.abs(frames[0].astype(int) - frames[-1].astype(int)).mean() > 1.0


@needs_egl
def test_render_child_writes_the_runs_metrics_and_log(small_render):
    sc, out, video, res = small_render
    folder = out / "runs" / sc.name
    metrics = json.loads((folder / "metrics.json").read_text())
    assert metrics["complete"] is True and metrics["scenario"] == sc.name
    log = RunLog.read_csv(folder / "log.csv")
    assert len(log) == sc.n_ticks
    assert res["metrics"]["rms"] == metrics["rms"]


@needs_egl
def test_rendering_does_not_change_the_physics(small_render):
    """The child's log (rendered) equals a headless run of the same scenario, bit for bit."""
    sc, out, video, res = small_render
    headless = Simulation(sc).run()
    rendered_log = RunLog.read_csv(out / "runs" / sc.name / "log.csv")
    assert rendered_log.data.shape == headless.log.data.shape
    assert np.array_equal(rendered_log.data, headless.log.data)  # CSV holds repr-exact floats
    rendered_metrics = json.loads((out / "runs" / sc.name / "metrics.json").read_text())
    assert rendered_metrics == json.loads(json.dumps(headless.metrics))


@needs_egl
def test_in_process_render_matches_headless_run_and_draws_the_faulty_fin_red(tmp_path):
    """Same scenario in this process, with and without a FrameRenderer reading every tick."""
    import mujoco
    from mujoco.rendering.classic import gl_context

    if not getattr(gl_context.GLContext, "__module__", "").startswith("mujoco.egl"):
        pytest.skip("MuJoCo was imported in this process before MUJOCO_GL=egl was set")
    sc = _scenario("fr_smc", 0.5)
    headless = Simulation(sc).run()
    sim = Simulation(sc)
    qpos0 = sim.twin.model.qpos0.copy()
    rgba0 = sim.twin.model.geom_rgba.copy()
    frames = []
    with render.FrameRenderer(sim, render.RenderOptions(width=320, height=180, antialias=0)) as fr:
        def grab(s):
            fr.observe(s)
            if s.tick_count % 10 == 0:
                frames.append(fr.render(s).copy())

        rendered = sim.run(on_tick=grab)
        # the faulty fin FR is red in the scene, the model's colours are untouched
        red = np.asarray(render.FAULT_RGBA["dead"], dtype=np.float32)
        fr_geoms = fr._fin_geoms["FR"]
        scene_geoms = [fr._renderer.scene.geoms[i] for i in range(fr._renderer.scene.ngeom)]
        fr_scene = [g for g in scene_geoms if g.objtype == mujoco.mjtObj.mjOBJ_GEOM and g.objid in fr_geoms]
        assert fr_scene and all(np.allclose(g.rgba, red) for g in fr_scene)
        others = [g for g in scene_geoms if g.objtype == mujoco.mjtObj.mjOBJ_GEOM
                  and g.objid in fr._fin_geoms["RL"]]
        assert others and not any(np.allclose(g.rgba, red) for g in others)
    assert np.array_equal(rendered.log.data, headless.log.data)
    assert rendered.metrics == headless.metrics
    assert np.array_equal(sim.twin.model.qpos0, qpos0) and np.array_equal(sim.twin.model.geom_rgba, rgba0)
    assert len(frames) == 5 and all(f.shape == (180, 320, 3) for f in frames)
    import imageio.v2 as imageio

    imageio.imwrite(tmp_path / "still.png", frames[-1])
    # strongly red pixels exist (the dead FR fin) in the chase view
    f = frames[-1].astype(int)
    assert np.count_nonzero((f[..., 0] > 150) & (f[..., 1] < 80) & (f[..., 2] < 80)) > 20


@needs_egl
def test_a_diverging_run_gives_ok_false_with_its_log_and_the_other_renders_go_on(tmp_path):
    from ucat_twin.sim.scenario import scenario_from_dict

    d = _scenario("nominal_smc", 1.0).to_dict()
    d["name"], d["water"]["net_buoyancy"] = "diverges", 1e6  # N: MuJoCo's qacc blows up at once
    bad = scenario_from_dict(d)
    good = _scenario("nominal_smc", 0.5)
    res = render.render_many([bad, good], [tmp_path / "bad.mp4", tmp_path / "good.mp4"],
                             render.RenderOptions(width=160, height=90), runs_dir=tmp_path / "runs",
                             processes=2, progress=False)
    assert res[0]["ok"] is False and "simulation failed" in res[0]["error"] and "diverged" in res[0]["error"]
    assert res[0]["metrics"]["complete"] is False
    metrics = json.loads((tmp_path / "runs" / "diverges" / "metrics.json").read_text())
    assert metrics["complete"] is False
    log = RunLog.read_csv(tmp_path / "runs" / "diverges" / "log.csv")
    assert 1 <= len(log) < bad.n_ticks  # the log up to the failure
    assert res[1]["ok"] is True and (tmp_path / "good.mp4").is_file() and res[1]["frames"] == 15
    assert not [p.name for p in tmp_path.iterdir() if ".tmp" in p.name]


@needs_egl
def test_render_still_writes_a_png_of_the_requested_time(tmp_path):
    import imageio.v2 as imageio
    from mujoco.rendering.classic import gl_context

    if not getattr(gl_context.GLContext, "__module__", "").startswith("mujoco.egl"):
        pytest.skip("MuJoCo was imported in this process before MUJOCO_GL=egl was set")
    out = render.render_still(_scenario("fr_smc", 1.0), 0.5, tmp_path / "still.png",
                              render.RenderOptions(width=320, height=180))
    image = imageio.imread(out)
    assert image.shape == (180, 320, 3) and image[int(0.4 * 180):].std() > 15.0
    assert [p.name for p in tmp_path.iterdir()] == ["still.png"]
    with pytest.raises(ConfigError, match="t = 5.0 is not allowed"):
        render.render_still(_scenario("fr_smc", 1.0), 5.0, tmp_path / "late.png")


def _ffmpeg() -> str:
    import imageio_ffmpeg

    return imageio_ffmpeg.get_ffmpeg_exe()


@needs_egl
def test_sigterm_during_render_leaves_no_mp4_and_no_temporary_file(tmp_path):
    """SIGTERM to a `render_many` job mid-render: the children delete their temporary MP4s."""
    video = tmp_path / "nominal_smc.mp4"
    code = (
        "import sys\n"
        "from ucat_twin.viz import render\n"
        "from ucat_twin.sim.scenario import SCENARIO_DIR, load_scenario\n"
        "sc = load_scenario(SCENARIO_DIR / 'nominal_smc.toml').with_overrides(duration=60.0)\n"
        f"render.render_many([sc], [{str(video)!r}], render.RenderOptions(width=160, height=90),"
        " processes=1, progress=False)\n"
        "print('finished')\n"
    )
    p = subprocess.Popen([PY, "-c", code], cwd=REPO, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
                         env={**os.environ, "MUJOCO_GL": "egl"})
    try:
        deadline = time.monotonic() + 90
        while time.monotonic() < deadline and not [q for q in tmp_path.iterdir() if ".tmp" in q.name]:
            assert p.poll() is None, p.communicate()
            time.sleep(0.05)
        tmp = [q for q in tmp_path.iterdir() if ".tmp" in q.name]
        assert tmp, "the render never started writing"
        time.sleep(1.0)  # the encoder is writing frames now
        p.send_signal(signal.SIGTERM)
        stdout, stderr = p.communicate(timeout=60)
    finally:
        if p.poll() is None:
            p.kill()
    assert "finished" not in stdout
    assert p.returncode != 0
    assert not video.exists()
    assert list(tmp_path.iterdir()) == [], stderr


# ---------------------------------------------------------------------------- ranges, one definition
def test_render_size_range_is_one_definition_for_readme_options_and_cli(tmp_path):
    """The docs, RenderOptions and the CLI allow exactly [RENDER_SIZE_MIN, RENDER_SIZE_MAX], even."""
    import re

    from ucat_twin.app.cli import main
    from ucat_twin.core.constants import RENDER_FPS_MAX, RENDER_FPS_MIN, RENDER_SIZE_MAX, RENDER_SIZE_MIN

    import importlib.util

    spec = importlib.util.spec_from_file_location("ucat_docs_hooks", REPO / "docs" / "hooks.py")
    hooks = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(hooks)
    row = hooks.scenario_field_row("[render] width")  # the docs' scenario-format row, generated from the loader
    assert re.search(rf"\[{RENDER_SIZE_MIN}, {RENDER_SIZE_MAX}\]", row), row
    row = hooks.scenario_field_row("[render] fps")
    assert re.search(rf"\[{RENDER_FPS_MIN}, {RENDER_FPS_MAX}\]", row), row
    lo, hi = RENDER_SIZE_MIN, RENDER_SIZE_MAX
    assert render.RenderOptions(width=lo, height=lo).resolve(None).width == lo
    assert render.RenderOptions(width=hi, height=hi).resolve(None).height == hi
    for bad in (lo - 2, hi + 2, lo + 1):
        with pytest.raises(ConfigError, match=rf"width = {bad} is not allowed; it must be an even integer in \[{lo}, {hi}\]"):
            render.RenderOptions(width=bad).resolve(None)
        with pytest.raises(SystemExit) as exc:
            main(["render", "nominal_smc", "--width", str(bad), "--out", str(tmp_path)])
        assert exc.value.code == 2
    assert list(tmp_path.iterdir()) == []


def test_a_size_from_the_scenario_file_names_the_file_and_field_when_refused():
    import dataclasses

    sc = _scenario()
    bad = dataclasses.replace(sc, render=dataclasses.replace(sc.render, width=2))
    with pytest.raises(ConfigError) as exc:
        render.RenderOptions().resolve(bad)
    assert str(exc.value).endswith("render.width = 2 is not allowed; it must be an even integer in [16, 3840]")
    assert str(exc.value).startswith(str(sc.source))


# ---------------------------------------------------------------------------- the GL backend
def test_importing_the_renderer_or_the_viewer_never_sets_mujoco_gl():
    env = {k: v for k, v in os.environ.items() if k != "MUJOCO_GL"}
    code = ("import os, ucat_twin.viz.render, ucat_twin.viz.viewer, ucat_twin.app.bench\n"
            "print(repr(os.environ.get('MUJOCO_GL')))")
    p = subprocess.run([PY, "-c", code], cwd=REPO, env=env, capture_output=True, text=True, timeout=120)
    assert p.returncode == 0, p.stderr
    assert p.stdout.strip() == "None"


def test_the_cli_chooses_the_backend_per_command(monkeypatch):
    from ucat_twin.viz.gl import backend_for_command

    monkeypatch.delenv("MUJOCO_GL", raising=False)
    assert backend_for_command("view") is None and "MUJOCO_GL" not in os.environ  # the platform's default
    assert backend_for_command("run") is None and "MUJOCO_GL" not in os.environ
    assert backend_for_command("render") == "egl" and os.environ["MUJOCO_GL"] == "egl"
    monkeypatch.setenv("MUJOCO_GL", "osmesa")  # the user's choice wins
    assert backend_for_command("bench") == "osmesa" and backend_for_command("view") == "osmesa"


def _env_without_gl() -> dict:
    return {k: v for k, v in os.environ.items() if k not in ("MUJOCO_GL", "PYOPENGL_PLATFORM")}


@needs_egl
def test_render_with_mujoco_gl_unset_works(tmp_path):
    video = tmp_path / "tiny.mp4"
    p = subprocess.run([PY, "-m", "ucat_twin", "render", "fr_smc", "--duration", "0.3", "--width", "64",
                        "--height", "36", "--out", str(video)], cwd=REPO, env=_env_without_gl(),
                       capture_output=True, text=True, timeout=300)
    assert p.returncode == 0, p.stderr
    assert "GLFW" not in p.stderr and "libc++abi" not in p.stderr, p.stderr
    import imageio.v3 as iio

    assert np.stack(list(iio.imiter(video))).shape == (9, 36, 64, 3)


@needs_egl
def test_bench_quick_with_mujoco_gl_unset_measures_the_renderer():
    p = subprocess.run([PY, "-m", "ucat_twin", "bench", "--quick"], cwd=REPO, env=_env_without_gl(),
                       capture_output=True, text=True, timeout=600)
    assert p.returncode == 0, p.stderr
    out = p.stdout + p.stderr
    assert "GLFW" not in out and "libc++abi" not in out and "unavailable" not in out, out
    import re

    for size in ("640x360", "960x540"):
        m = re.search(rf"4\. render +{size}: (\d+) frames/s rendering, (\d+) frames/s with H\.264 encoding", out)
        assert m and int(m.group(1)) > 0 and int(m.group(2)) > 0, out
    assert "one-core figures pinned to CPU" in out
    # every figure of the benchmark, measured (a number) with its target beside it
    assert re.search(r"1\. physics floor +: [\d,]+ mj_step/s", out), out
    m = re.search(r"2\. one run +: (\d+\.\d) simulated s per wall s .* = (\d+\.\d\d) of the floor by wall time, "
                  r"\d+\.\d\d by CPU time \[target >= 0\.8: (met|NOT met) by wall time", out)
    assert m and float(m.group(1)) > 0 and float(m.group(2)) > 0, out
    assert "same numbers as the compiled run: yes, bit for bit" in out, out  # the split times the same run
    for n in (1, 64):
        assert re.search(rf"N = +{n}, +[\d.]+ s: one core \d+\.\d\d of the floor by wall time", out), out
    assert re.search(r"nthread=2 on \d+ CPUs \d+\.\d\dx the one-core floor .*\[target >= 1\.7: ", out), out
    assert re.search(r"N = +64, .*\[target >= 0\.85: ", out), out
    assert "sims diverged" not in out, out
    m = re.search(r"5\. memory +: (\d+) MiB per 1,000 sims", out)
    assert m and int(m.group(1)) > 0, out
    cpus = len(os.sched_getaffinity(0)) if hasattr(os, "sched_getaffinity") else os.cpu_count()
    # the physics figures' pin does not carry into the render measurement
    assert re.search(rf"render process  : on {cpus} of {cpus} CPUs", out), out
    assert re.search(r"main job \(est\.\) : \d+\.\d min wall", out), out


# ---------------------------------------------------------------------------------------- the look
@needs_egl
def test_chase_view_in_the_pool_draws_no_skybox_and_no_slab_and_the_top_view_keeps_both():
    import mujoco
    from mujoco.rendering.classic import gl_context

    from ucat_twin.viz.frames import WATER_SLAB_GEOM, WATER_UNDERSIDE_GEOM

    if not getattr(gl_context.GLContext, "__module__", "").startswith("mujoco.egl"):
        pytest.skip("MuJoCo was imported in this process before MUJOCO_GL=egl was set")
    sim = Simulation(_scenario("fr_smc", 0.2))
    m = sim.twin.model
    slab = mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_GEOM, WATER_SLAB_GEOM)
    under = mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_GEOM, WATER_UNDERSIDE_GEOM)
    assert slab >= 0 and under >= 0
    rgba0 = m.geom_rgba.copy()
    for camera, expect in (("chase", False), ("top", True)):
        with render.FrameRenderer(sim, render.RenderOptions(width=64, height=36, camera=camera)) as fr:
            frame = fr.render(sim)
            scn = fr._renderer.scene
            ids = {int(scn.geoms[i].objid) for i in range(scn.ngeom)
                   if scn.geoms[i].objtype == mujoco.mjtObj.mjOBJ_GEOM}
            assert (slab in ids) is expect and (under in ids) is (not expect)
            assert bool(scn.flags[mujoco.mjtRndFlag.mjRND_SKYBOX]) is expect
            assert (fr._vis_model.vis.global_.offwidth, fr._vis_model.vis.global_.offheight) == (64, 36)
            assert frame.shape == (36, 64, 3) and frame[18:].std() > 5.0
    assert np.array_equal(m.geom_rgba, rgba0)  # the twin's model is untouched


def test_a_killed_writer_owner_takes_its_ffmpeg_with_it(tmp_path):
    """The ffmpeg of an FFmpegWriter dies when the process that owns it is SIGKILLed (no cleanup
    code runs there): PR_SET_PDEATHSIG, so it cannot finish the file later."""
    if not sys.platform.startswith("linux"):
        pytest.skip("PR_SET_PDEATHSIG is Linux's")
    out = tmp_path / "v.mp4"
    code = (
        "import sys, time, numpy as np\n"
        "from ucat_twin.viz.options import RenderOptions\n"
        "from ucat_twin.viz.video import FFmpegWriter\n"
        f"w = FFmpegWriter({str(out)!r}, RenderOptions(width=64, height=36, fps=30).resolve(None))\n"
        "w.append_data(np.zeros((36, 64, 3), np.uint8))\n"
        "print(w._p.pid, flush=True)\n"
        "time.sleep(120)\n"
    )
    p = subprocess.Popen([PY, "-c", code], cwd=REPO, stdout=subprocess.PIPE, text=True)
    try:
        pid = int(p.stdout.readline())
        assert Path(f"/proc/{pid}").exists()
        p.kill()
        p.wait(timeout=10)
        deadline = time.monotonic() + 5
        while _alive(pid) and time.monotonic() < deadline:
            time.sleep(0.05)
        assert not _alive(pid), "ffmpeg outlived the process that owned it"
    finally:
        if p.poll() is None:
            p.kill()
    time.sleep(0.5)
    assert not out.exists() or out.stat().st_size < 100  # killed, not a finished MP4


def _alive(pid: int) -> bool:
    try:
        state = Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()[0]
    except (FileNotFoundError, ProcessLookupError):
        return False
    return state not in ("Z", "X")
