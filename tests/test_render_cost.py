"""What makes a frame cheaper must not change what it shows: the decorations copied as kept raw
geoms (viz.geomblock) give the frame of the per-call path pixel for pixel, the raw view of the
scene's geoms is checked against the bindings, and the floor's texture filter is the one asked for
and leaves the picture all but unchanged.

Rendering in this process needs MUJOCO_GL=egl before MuJoCo was imported (the test command sets
it); otherwise these tests skip.
"""

from __future__ import annotations

import numpy as np
import pytest

from conftest import bundled_scenario


def _egl_in_process() -> tuple[bool, str]:
    try:
        import mujoco
        from mujoco.rendering.classic import gl_context
    except Exception as err:  # noqa: BLE001
        return False, f"MuJoCo's renderer is unavailable ({err})"
    if not getattr(gl_context.GLContext, "__module__", "").startswith("mujoco.egl"):
        return False, "MuJoCo was imported in this process without MUJOCO_GL=egl"
    try:
        m = mujoco.MjModel.from_xml_string('<mujoco><worldbody><geom size="1"/></worldbody></mujoco>')
        r = mujoco.Renderer(m, 16, 16)
        r.close()
    except Exception as err:  # noqa: BLE001
        return False, f"offscreen EGL rendering unavailable ({err})"
    return True, ""


_EGL = _egl_in_process()
needs_egl = pytest.mark.skipif(not _EGL[0], reason=_EGL[1] or "EGL unavailable")


def _run_to(sim, frames, t):
    while sim.t + 1e-9 < t:
        sim.tick()
        frames.observe(sim)


@needs_egl
def test_block_copied_decorations_give_the_per_call_frame_pixel_for_pixel():
    """fr_fails_mid_smc (a fault at mid-run: red fin, ellipse, a full fading trail and eta_d):
    frames with the kept-geom copy and with one MuJoCo call per geom are the same image, and the
    scenes hold the same decorations."""
    import mujoco

    from ucat_twin.sim.loop import Simulation
    from ucat_twin.viz.frames import FrameRenderer
    from ucat_twin.viz.options import RenderOptions

    sc = bundled_scenario("fr_fails_mid_smc")
    sim = Simulation(sc)
    with FrameRenderer(sim, RenderOptions(width=320, height=180, trail_seconds=8.0)) as fr:
        assert fr.block_copy
        checked = 0
        for t in (0.0, 0.3, 5.0, 11.0, float(sc.faults[0].time) + 1.0):
            _run_to(sim, fr, t)
            images, decor = {}, {}
            for mode in (True, False):
                fr.block_copy = mode
                images[mode] = fr.render(sim).copy()
                scn = fr._renderer.scene
                decor[mode] = [(int(g.type), g.size.copy(), g.pos.copy(), g.mat.copy(), g.rgba.copy())
                               for g in (scn.geoms[i] for i in range(scn.ngeom))
                               if g.objtype != mujoco.mjtObj.mjOBJ_GEOM]
            assert np.array_equal(images[True], images[False]), t
            assert len(decor[True]) == len(decor[False]) > 96  # the ellipse's 96 segments and more
            for a, b in zip(decor[True], decor[False]):
                assert a[0] == b[0] and all(np.array_equal(x, y) for x, y in zip(a[1:], b[1:]))
            checked += 1
        assert checked == 5
        assert sim.twin.faults  # the last frame shows the fault


@needs_egl
def test_the_raw_geom_view_is_the_bindings_memory():
    import mujoco

    from ucat_twin.viz.geomblock import RGBA_OFFSET, SIZE_OFFSET, geom_rows

    m = mujoco.MjModel.from_xml_string('<mujoco><worldbody><geom size="1"/></worldbody></mujoco>')
    scn = mujoco.MjvScene(m, 50)
    rows = geom_rows(scn)
    assert rows is not None and rows.shape[0] == 50
    g = scn.geoms[7]
    mujoco.mjv_initGeom(g, mujoco.mjtGeom.mjGEOM_SPHERE, np.array([0.5, 0, 0]), np.array([1.0, 2.0, 3.0]),
                        np.eye(3).ravel(), np.array([0.1, 0.2, 0.3, 1.0], np.float32))
    assert rows[7, :4].view(np.int32)[0] == int(mujoco.mjtGeom.mjGEOM_SPHERE)
    assert rows[7, SIZE_OFFSET + 12 : SIZE_OFFSET + 24].view(np.float32).tolist() == [1.0, 2.0, 3.0]
    assert np.array_equal(rows[7, RGBA_OFFSET : RGBA_OFFSET + 16].view(np.float32), g.rgba)
    # writing a row writes the geom the bindings see
    rows[8] = rows[7]
    assert scn.geoms[8].type == int(mujoco.mjtGeom.mjGEOM_SPHERE) and scn.geoms[8].pos.tolist() == [1.0, 2.0, 3.0]


@needs_egl
def test_texture_filter_is_set_and_changes_the_picture_only_slightly():
    import mujoco
    from OpenGL import GL

    from ucat_twin.sim.loop import Simulation
    from ucat_twin.viz.frames import FrameRenderer
    from ucat_twin.viz.options import RenderOptions

    sc = bundled_scenario("nominal_smc", 3.0)
    images = {}
    for name, gl_filter in (("nearest_mip", GL.GL_LINEAR_MIPMAP_NEAREST), ("linear_mip", GL.GL_LINEAR_MIPMAP_LINEAR)):
        sim = Simulation(sc)
        with FrameRenderer(sim, RenderOptions(width=480, height=270, texture_filter=name)) as fr:
            assert fr.texture_filter == name
            vm = fr._vis_model
            tex = mujoco.mj_name2id(vm, mujoco.mjtObj.mjOBJ_TEXTURE, "pool_markers")
            fr._renderer._gl_context.make_current()
            GL.glBindTexture(GL.GL_TEXTURE_2D, int(fr._renderer._mjr_context.texture[tex]))
            assert int(GL.glGetTexParameteriv(GL.GL_TEXTURE_2D, GL.GL_TEXTURE_MIN_FILTER)) == int(gl_filter)
            _run_to(sim, fr, 2.0)
            images[name] = fr.render(sim).astype(int)
    diff = np.abs(images["nearest_mip"] - images["linear_mip"])
    # the same scene: a fraction of a grey level on average; the floor's far markers differ a little
    assert 0.0 < diff.mean() < 2.0
    assert (diff.max(axis=2) > 32).mean() < 0.02


@needs_egl
def test_the_deck_left_out_of_the_chase_view_could_not_be_seen_there():
    """The chase frames without the deck are those with it, pixel for pixel; the top view keeps it."""
    import mujoco

    from ucat_twin.sim.loop import Simulation
    from ucat_twin.viz.frames import DECK_GEOM_PREFIX, FrameRenderer
    from ucat_twin.viz.options import RenderOptions

    sc = bundled_scenario("fr_smc", 6.0)
    sim = Simulation(sc)
    m = sim.twin.model
    decks = [g for g in range(m.ngeom)
             if (mujoco.mj_id2name(m, mujoco.mjtObj.mjOBJ_GEOM, g) or "").startswith(DECK_GEOM_PREFIX)]
    assert len(decks) == 4
    with FrameRenderer(sim, RenderOptions(width=320, height=180)) as fr:
        assert not fr.deck and (fr._vis_model.geom_rgba[decks, 3] == 0).all()
        for t in (0.0, 2.0, 5.5):
            _run_to(sim, fr, t)
            without = fr.render(sim).copy()
            fr._vis_model.geom_rgba[decks, 3] = m.geom_rgba[decks, 3]
            with_deck = fr.render(sim).copy()
            ids = {int(fr._renderer.scene.geoms[i].objid) for i in range(fr._renderer.scene.ngeom)
                   if fr._renderer.scene.geoms[i].objtype == mujoco.mjtObj.mjOBJ_GEOM}
            assert set(decks) <= ids  # drawn this time
            fr._vis_model.geom_rgba[decks, 3] = 0.0
            assert np.array_equal(without, with_deck), t
    with FrameRenderer(Simulation(sc), RenderOptions(width=64, height=36, camera="top")) as fr:
        assert fr.deck and (fr._vis_model.geom_rgba[decks, 3] > 0).all()


def test_caption_text_is_blended_as_the_numpy_expression_did():
    from ucat_twin.viz.text import TextPainter

    tp = TextPainter(14)
    rng = np.random.default_rng(5)
    frame = rng.integers(0, 256, size=(120, 300, 3), dtype=np.uint8)
    fast, slow = frame.copy(), frame.copy()
    for k, (text, rgb) in enumerate([("nominal_smc  |  SMC (Eq. 44)", (255, 255, 255)),
                                     ("fault: FR dead since 30.0 s", (255, 90, 80)),
                                     ("edge clipped at the right border of the frame", (255, 210, 90))]):
        x, baseline = 6 + 120 * (k == 2), 20 + 30 * k
        tp.draw(fast, text, x, baseline, rgb)
        alpha, descent = tp._mask(text)
        h, w = alpha.shape
        top = baseline + descent - h
        w = min(w, slow.shape[1] - x)
        region = slow[top : top + h, x : x + w].astype(np.float32)
        region += alpha[:, :w, None] * (np.asarray(rgb, dtype=np.float32) - region)
        slow[top : top + h, x : x + w] = region.astype(np.uint8)
    assert (fast != frame).any(axis=2).sum() > 500
    assert np.array_equal(fast, slow)


def test_each_undone_step_is_an_option_that_differs_from_todays_default():
    """bench --render-cost's steps (app.bench.RENDER_STEPS) each set something back; together with
    the decorations' per-call path they make the 'before' variant."""
    from ucat_twin.app.bench import RENDER_STEP_LABELS, RENDER_STEPS, RENDER_VARIANTS
    from ucat_twin.viz.options import RenderOptions

    today = RenderOptions().resolve(None)
    before = RenderOptions(**RENDER_VARIANTS["before"]["options"]).resolve(None)
    assert set(RENDER_STEPS) == set(RENDER_STEP_LABELS)
    merged = {}
    for step, opts in RENDER_STEPS.items():
        undone = RenderOptions(**opts).resolve(None)
        assert (undone != today) == bool(opts), step  # block_copy is no option: the renderer's attribute
        merged.update(opts)
    assert RenderOptions(**merged).resolve(None) == before
    assert RENDER_VARIANTS["before"]["block_copy"] is False and RENDER_VARIANTS["after"]["block_copy"] is True


@needs_egl
def test_paired_render_measurement_times_every_setup_on_the_same_frames():
    from ucat_twin.app.bench import RENDER_STEPS, measure_render_paired

    r = measure_render_paired(64, 36, frames=3)
    assert set(r["setups"]) == {"before", "after"} | {f"undo:{k}" for k in RENDER_STEPS}
    assert r["physics_cpu_ms_per_frame"] > 0 and r["ticks_per_frame"] == 3
    for name, c in r["setups"].items():
        assert c["render_cpu_ms_per_frame"] > 0 and c["ffmpeg_cpu_ms_per_frame"] > 0, name
        assert c["encode_cpu_ms_per_frame"] == pytest.approx(c["convert_cpu_ms_per_frame"] + c["ffmpeg_cpu_ms_per_frame"])


@needs_egl
def test_render_cost_stills_put_before_and_after_side_by_side(tmp_path, monkeypatch):
    import imageio.v2 as imageio

    from ucat_twin.app import bench

    monkeypatch.setattr(bench, "RENDER_COST_STILLS", (("nominal_smc", 0.3, "chase"), ("nominal_smc", 0.3, "top")))
    stats = bench.render_cost_stills(tmp_path, size=(96, 54))
    image = imageio.imread(tmp_path / bench.RENDER_COST_PNG)
    assert image.shape[:2] == (2 * 54 + 6, 2 * 96 + 6)
    assert [s["camera"] for s in stats] == ["chase", "top"]
    for s in stats:  # the same scene both ways: a small difference, not none at all and not another picture
        assert 0.0 <= s["mean_abs"] < 3.0 and s["share_over_8"] < 0.1
    left, right = image[:54, :96, :3].astype(int), image[:54, 102:, :3].astype(int)
    assert left.std() > 5.0 and np.abs(left - right).mean() < 3.0
