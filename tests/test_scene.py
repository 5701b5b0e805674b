"""Tests of the scenes (ucat_twin/plant/scene.py): the marker floor texture,
the pool geometry in the compiled model, the cameras, and that the pool leaves the robot's mass
and fluid forces alone; open water (nothing to touch, the same cameras, a free 60 s surge run) and
the scenario's [scene] kind. Two tests render (EGL, in a subprocess) and skip when EGL is missing."""

from __future__ import annotations

import os
import textwrap

import mujoco
import numpy as np
import pytest
from scipy import ndimage

from conftest import egl_script_json
from ucat_twin.core.errors import ConfigError
from ucat_twin.core.frames import pose_to_mj
from ucat_twin.core.params import GuidanceParams, PoolParams, WaterParams
from ucat_twin.plant.scene import (
    FLOOR_PX_PER_M,
    CHASE_OFFSET_MJ,
    OPEN_WATER_SEABED_DEPTH,
    OPEN_WATER_SPAN,
    OPEN_WATER_TOP_HEIGHT,
    POOL_START_NED,
    add_open_water,
    add_pool,
    add_scene,
    seabed_texture,
    configure_scene,
    marker_floor_texture,
    marker_layout,
)

PPM = FLOOR_PX_PER_M  # default px_per_m of marker_floor_texture
HULL_HALF = (0.28, 0.165, 0.10)  # m, semi-axes of the test hull (MuJoCo body frame)


def robot_spec(density: float = 997.0) -> mujoco.MjSpec:
    """A tiny robot of our own: a free ellipsoid "hull" with a fluid shape and one small fin body."""
    spec = mujoco.MjSpec()
    spec.option.density = density
    spec.option.viscosity = 0.00089
    spec.option.timestep = 0.002
    hull = spec.worldbody.add_body(name="hull")
    hull.add_freejoint()
    hull.add_geom(
        type=mujoco.mjtGeom.mjGEOM_ELLIPSOID, size=list(HULL_HALF), mass=19.0, rgba=[0.95, 0.55, 0.1, 1.0]
    )
    for g in hull.geoms:
        g.fluid_ellipsoid = 1  # fluidshape="ellipsoid"
    fin = hull.add_body(name="fin", pos=[0.226, -0.2, 0.0])
    fin.add_joint(name="fin_hinge", type=mujoco.mjtJoint.mjJNT_HINGE, axis=[0, 1, 0])
    fin.add_geom(type=mujoco.mjtGeom.mjGEOM_BOX, size=[0.05, 0.09, 0.003], mass=0.1, fluid_ellipsoid=1)
    return spec


@pytest.fixture(scope="module")
def texture() -> np.ndarray:
    return marker_floor_texture()


@pytest.fixture(scope="module")
def pool_model() -> mujoco.MjModel:
    spec = robot_spec()
    add_pool(spec)
    return spec.compile()


def _place(model: mujoco.MjModel, data: mujoco.MjData, eta_ned) -> None:
    pos, quat = pose_to_mj(np.asarray(eta_ned, float))
    data.qpos[:3] = pos
    data.qpos[3:7] = quat
    mujoco.mj_forward(model, data)


# --------------------------------------------------------------------------------------------
# The texture (its markers, layout and OpenCV's reading of it: tests/test_camera.py)
# --------------------------------------------------------------------------------------------


def test_texture_is_deterministic_grey_uint8(texture):
    assert texture.shape == (840, 1120, 3)
    assert texture.dtype == np.uint8
    assert np.array_equal(texture, marker_floor_texture())
    assert np.array_equal(texture[..., 0], texture[..., 1]) and np.array_equal(texture[..., 0], texture[..., 2])
    assert set(np.unique(texture)) == {16, 240}


def test_layout_is_a_regular_lattice():
    layout = marker_layout()
    big = np.array([m.center for m in layout if m.size == 0.25])
    small = np.array([m.center for m in layout if m.size == 0.10])
    bx, by = np.unique(np.round(big[:, 0], 3)), np.unique(np.round(big[:, 1], 3))
    sx, sy = np.unique(np.round(small[:, 0], 3)), np.unique(np.round(small[:, 1], 3))
    assert (len(bx), len(by), len(sx), len(sy)) == (9, 8, 9, 24)
    snap = 1.0 / PPM  # centres snapped to the layout grid
    np.testing.assert_allclose(np.diff(bx), 4.0 / 9, atol=snap)
    np.testing.assert_allclose(np.diff(by), 3.0 / 8, atol=snap)
    np.testing.assert_allclose(np.diff(sy), 3.0 / 24, atol=snap)


# --------------------------------------------------------------------------------------------
# The pool in the compiled model
# --------------------------------------------------------------------------------------------


def test_floor_at_minus_depth_and_grid_4_by_3(pool_model, texture):
    m = pool_model
    d = mujoco.MjData(m)
    mujoco.mj_forward(m, d)
    g = m.geom("pool_floor")
    assert g.type[0] == mujoco.mjtGeom.mjGEOM_PLANE
    np.testing.assert_allclose(d.geom("pool_floor").xpos, [0.0, 0.0, -1.30], atol=1e-12)
    np.testing.assert_allclose(d.geom("pool_floor").xmat.reshape(3, 3), np.eye(3), atol=1e-12)
    np.testing.assert_allclose(g.size[:2], [2.0, 1.5])  # plane half sizes: 4 m along x, 3 m along y
    mat = m.mat(g.matid[0].item())
    tex = m.tex(int(mat.texid[mujoco.mjtTextureRole.mjTEXROLE_RGB]))
    assert (tex.width[0], tex.height[0], tex.nchannel[0]) == (texture.shape[1], texture.shape[0], 3)
    np.testing.assert_allclose(m.mat_texrepeat[g.matid[0]], [1.0, 1.0])
    assert not m.mat_texuniform[g.matid[0]]


def test_floor_and_walls_hold_the_robot():
    """Physically: the robot sinks onto the floor at -1.30 m, and thrown at each wall it stays in."""
    spec = robot_spec(density=0.0)  # no fluid drag, so nothing but the pool can stop it
    add_pool(spec)
    m = spec.compile()
    d = mujoco.MjData(m)
    _place(m, d, [0, 0, 1.0, 0, 0, 0])
    for _ in range(750):
        mujoco.mj_step(m, d)
    assert abs(d.qpos[2] - (-1.30 + HULL_HALF[2])) < 0.01
    inner_x, inner_y = 2.0 + PoolParams().wall_margin, 1.5 + PoolParams().wall_margin
    m.opt.gravity[:] = 0.0
    for v in ([3.0, 0, 0], [-3.0, 0, 0], [0, 3.0, 0], [0, -3.0, 0]):
        mujoco.mj_resetData(m, d)
        _place(m, d, [0, 0, 0.3, 0, 0, 0])
        d.qvel[:3] = v
        extreme = 0.0
        for _ in range(1000):
            mujoco.mj_step(m, d)
            extreme = max(extreme, abs(d.qpos[0]) / inner_x, abs(d.qpos[1]) / inner_y)
        assert extreme < 1.0, f"robot thrown at {v} left the pool"
        assert extreme > 0.85, f"robot thrown at {v} never reached the wall"


def test_walls_enclose_centre_grid_and_path(pool_model):
    m = pool_model
    d = mujoco.MjData(m)
    mujoco.mj_forward(m, d)
    walls = [n for n in (m.geom(i).name for i in range(m.ngeom)) if n.startswith("pool_wall_")]
    assert len(walls) == 4
    centre = np.array([0.0, 0.0, -0.65])
    for name in walls:
        gid = m.geom(name).id
        assert m.geom_contype[gid] and m.geom_conaffinity[gid]
        pos, half = d.geom_xpos[gid], m.geom_size[gid]
        axis = int(np.argmin(half[:2]))  # the thin horizontal direction
        inner = pos[axis] - np.sign(pos[axis]) * half[axis]
        # the centre and the whole grid lie on the inner side, a bit inside
        grid_edge = 2.0 if axis == 0 else 1.5
        assert abs(inner) > grid_edge + 0.1
        assert np.sign(pos[axis]) * (inner - centre[axis]) > 0
        # walls reach from below the floor to above the water surface
        assert pos[2] - half[2] <= -1.30 + 1e-9 and pos[2] + half[2] > 0.0
    # the paper's ellipse from POOL_START_NED, padded by the robot's half length, lies over the grid
    gp = GuidanceParams()
    t = np.linspace(0, 2 * np.pi / gp.omega_x, 400)
    xs = POOL_START_NED[0] + gp.l_x * (1 - np.cos(gp.omega_x * t))
    ys = POOL_START_NED[1] + gp.l_y * np.sin(gp.omega_y * t)
    pad = HULL_HALF[0]
    assert np.all(np.abs(xs) + pad < 2.0) and np.all(np.abs(ys) + pad < 1.5)
    np.testing.assert_allclose([xs.min() + xs.max(), ys.min() + ys.max()], [0.0, 0.0], atol=1e-2)


def test_pool_start_pose():
    np.testing.assert_allclose(POOL_START_NED, [-1.2, 0.0, 0.3, 0.0, 0.0, np.pi / 2])


def test_cameras_and_offscreen_buffer(pool_model):
    m = pool_model
    assert m.vis.global_.offwidth >= 1280 and m.vis.global_.offheight >= 720
    d = mujoco.MjData(m)
    _place(m, d, POOL_START_NED)
    top = m.camera("top")
    assert m.cam_projection[top.id] == mujoco.mjtProjection.mjPROJ_ORTHOGRAPHIC
    xmat = d.cam("top").xmat.reshape(3, 3)
    np.testing.assert_allclose(xmat[:, 2], [0, 0, 1], atol=1e-12)  # looks along -z: straight down
    np.testing.assert_allclose(xmat[:, 0], [1, 0, 0], atol=1e-12)  # image right = north
    assert d.cam("top").xpos[2] > 0.0  # above the water
    half_h = top.fovy[0] / 2  # orthographic: fovy is the visible height in metres
    for aspect in (16 / 9, 4 / 3):
        assert half_h >= 1.5 + 0.25 and half_h * aspect >= 2.0 + 0.25  # grid and walls in view
    # chase: follows the hull at a constant world offset and orientation,
    # looking straight at it, under water and inside the walls all along the path
    chase = m.camera("chase")
    assert chase.mode[0] == mujoco.mjtCamLight.mjCAMLIGHT_TRACK
    assert m.body(chase.bodyid[0].item()).name == "hull"
    hull = m.body("hull").id
    mat0 = None
    gp = GuidanceParams()
    for t in np.linspace(0, 2 * np.pi / gp.omega_x, 13):
        eta = POOL_START_NED.copy()
        eta[0] += gp.l_x * (1 - np.cos(gp.omega_x * t))
        eta[1] += gp.l_y * np.sin(gp.omega_y * t)
        eta[3:6] = [0.2 * np.sin(t), -0.1, t]  # any attitude: the camera must not follow it
        _place(m, d, eta)
        cam = d.cam("chase")
        np.testing.assert_allclose(cam.xpos - d.xpos[hull], CHASE_OFFSET_MJ, atol=1e-9)
        if mat0 is None:
            mat0 = cam.xmat.copy()
        np.testing.assert_allclose(cam.xmat, mat0, atol=1e-9)
        view = -cam.xmat.reshape(3, 3)[:, 2]
        to_robot = d.xpos[hull] - cam.xpos
        assert view @ to_robot / np.linalg.norm(to_robot) > 0.9999
        assert -1.30 < cam.xpos[2] < 0.0
        assert abs(cam.xpos[0]) < 2.25 and abs(cam.xpos[1]) < 1.75


def test_pool_changes_neither_mass_nor_fluid_forces():
    alone = robot_spec().compile()
    spec = robot_spec()
    add_pool(spec)
    pooled = spec.compile()
    assert (alone.nbody, alone.nv, alone.nq) == (pooled.nbody, pooled.nv, pooled.nq)
    np.testing.assert_array_equal(alone.body_mass, pooled.body_mass)
    np.testing.assert_array_equal(alone.body_inertia, pooled.body_inertia)
    np.testing.assert_array_equal(alone.body_ipos, pooled.body_ipos)
    for m in (alone, pooled):
        assert m.opt.density == 997.0 and np.all(m.opt.wind == 0)
    # new geoms belong to the world body, which the fluid model never touches
    new = [i for i in range(pooled.ngeom) if pooled.geom(i).name.startswith(("pool_", "water_"))]
    assert new and all(pooled.geom_bodyid[i] == 0 for i in new)
    # same state -> same fluid and passive forces, and no contact at the recommended start
    for nu in ([0.4, -0.2, 0.1, 0.3, -0.5, 0.8, 2.0], [-1.0, 0.5, -0.3, 0.0, 0.2, -1.5, -4.0]):
        out = []
        for m in (alone, pooled):
            d = mujoco.MjData(m)
            _place(m, d, POOL_START_NED)
            d.qvel[:] = nu
            mujoco.mj_forward(m, d)
            out.append((d.qfrc_fluid.copy(), d.qfrc_passive.copy(), d.ncon))
        assert np.abs(out[0][0]).max() > 1.0  # the fluid model is active: the check is not vacuous
        np.testing.assert_array_equal(out[0][0], out[1][0])
        np.testing.assert_array_equal(out[0][1], out[1][1])
        assert out[1][2] == 0


def test_add_pool_rejects_bad_input():
    with pytest.raises(ConfigError, match=r'no body named "hull"'):
        add_pool(mujoco.MjSpec())
    spec = robot_spec()
    add_pool(spec)
    with pytest.raises(ConfigError, match="called twice"):
        add_pool(spec)
    with pytest.raises(ConfigError, match=r"WaterParams.depth = -1.0 m is not allowed"):
        add_pool(robot_spec(), WaterParams(depth=-1.0))
    with pytest.raises(ConfigError, match=r"PoolParams.tiles = \(20, 8\)"):
        add_pool(robot_spec(), pool=PoolParams(tiles=(20, 8)))


def test_configure_scene_sets_fog_and_drops_shadows(pool_model):
    scn = mujoco.MjvScene(pool_model, maxgeom=100)
    assert scn.flags[mujoco.mjtRndFlag.mjRND_FOG] == 0  # MuJoCo's default: the reason for the helper
    configure_scene(scn)
    assert scn.flags[mujoco.mjtRndFlag.mjRND_FOG] == 1
    assert scn.flags[mujoco.mjtRndFlag.mjRND_SHADOW] == 0
    assert scn.flags[mujoco.mjtRndFlag.mjRND_REFLECTION] == 0
    fog0, fog1 = pool_model.vis.map.fogstart, pool_model.vis.map.fogend
    assert 0 < fog0 * pool_model.stat.extent < 1.3 < fog1 * pool_model.stat.extent  # metres


# --------------------------------------------------------------------------------------------
# Rendering (EGL in a subprocess; skipped where EGL is unavailable)
# --------------------------------------------------------------------------------------------

_RENDER_SCRIPT = textwrap.dedent(
    """
    import json, os, sys
    os.environ["MUJOCO_GL"] = "egl"
    import mujoco, numpy as np
    sys.path.insert(0, {tests!r})
    from test_scene import robot_spec, _place
    from ucat_twin.plant.scene import add_pool, configure_scene, POOL_START_NED
    spec = robot_spec(); add_pool(spec); m = spec.compile(); d = mujoco.MjData(m)
    try:
        r = mujoco.Renderer(m, 360, 640)
    except Exception as e:
        print(json.dumps(dict(skip=repr(e)))); sys.exit(0)
    _place(m, d, POOL_START_NED)
    out = {{}}
    configure_scene(r.scene)
    r.update_scene(d, "top"); top = r.render().astype(float)
    configure_scene(r.scene, fog=False)
    r.update_scene(d, "top"); top_nofog = r.render().astype(float)
    configure_scene(r.scene)
    r.update_scene(d, "chase"); chase = r.render().astype(float)
    np.save(os.environ["SCENE_OUT"] + "/top.npy", top_nofog)
    out["chase_centre"] = chase[170:190, 310:330].mean(axis=(0, 1)).tolist()
    out["fog_changes_image"] = float(np.abs(top - top_nofog).mean())
    print(json.dumps(out))
    """
)


def test_rendered_views(tmp_path, texture):
    script = _RENDER_SCRIPT.format(tests=os.path.dirname(os.path.abspath(__file__)))
    out = egl_script_json(script, timeout=120, env={"SCENE_OUT": str(tmp_path)})
    # the chase camera has the (orange) hull in the middle of its image
    r, g, b = out["chase_centre"]
    assert r > 150 and r > b + 60
    assert out["fog_changes_image"] > 1.0
    # the top view shows the texture the right way round: north right, east down
    img = np.load(tmp_path / "top.npy").mean(axis=2)
    h, w = img.shape
    m = robot_spec()
    add_pool(m)
    fovy = m.compile().camera("top").fovy[0]
    px = fovy / h  # m per pixel
    u, v = np.meshgrid(np.arange(w), np.arange(h))
    x = (u + 0.5 - w / 2) * px  # world x = NED x
    y_ned = (v + 0.5 - h / 2) * px  # image down = MuJoCo -y = NED +y
    inside = (np.abs(x) < 1.95) & (np.abs(y_ned) < 1.45) & ~((np.abs(x + 1.2) < 0.5) & (np.abs(y_ned) < 0.5))
    tex = texture.mean(axis=2)
    cols = ((x + 2.0) * PPM).astype(int).clip(0, tex.shape[1] - 1)
    rows = ((y_ned + 1.5) * PPM).astype(int).clip(0, tex.shape[0] - 1)
    blur = ndimage.uniform_filter(tex, size=int(round(px * PPM)))  # what a pixel averages over

    def corr(t):
        return np.corrcoef(img[inside], t[rows[inside], cols[inside]])[0, 1]

    right = corr(blur)  # about 0.98 at 640 x 360 (0.75 with the rows flipped: the layout repeats)
    assert right > 0.9, right
    for flipped in (blur[::-1], blur[:, ::-1], blur[::-1, ::-1]):
        assert right > corr(flipped) + 0.15


# --------------------------------------------------------------------------------------------
# Open water
# --------------------------------------------------------------------------------------------


@pytest.fixture(scope="module")
def sea_model() -> mujoco.MjModel:
    spec = robot_spec()
    add_open_water(spec)
    return spec.compile()


def test_open_water_has_nothing_to_touch(sea_model):
    m = sea_model
    world = [i for i in range(m.ngeom) if m.geom_bodyid[i] == 0]
    assert {m.geom(i).name for i in world} == {"seabed", "water_surface"}
    assert all(m.geom_contype[i] == 0 and m.geom_conaffinity[i] == 0 for i in world)  # visual only
    seabed = m.geom("seabed")
    assert seabed.type[0] == mujoco.mjtGeom.mjGEOM_PLANE and m.tex("seabed_sand").width[0] > 0
    assert seabed.pos[2] == -OPEN_WATER_SEABED_DEPTH and OPEN_WATER_SEABED_DEPTH > 5 * WaterParams().depth
    assert np.all(seabed.size[:2] >= OPEN_WATER_SPAN)
    # far from the origin and deep down the robot still touches nothing
    d = mujoco.MjData(m)
    for eta in ([1000.0, -800.0, 5.0, 0.3, -0.2, 2.0], [-4000.0, 4000.0, OPEN_WATER_SEABED_DEPTH + 1.0, 0, 0, 0]):
        _place(m, d, eta)
        assert d.ncon == 0


def test_open_water_changes_neither_mass_nor_fluid_forces(sea_model):
    alone = robot_spec().compile()
    m = sea_model
    assert (alone.nbody, alone.nv, alone.nq) == (m.nbody, m.nv, m.nq)
    np.testing.assert_array_equal(alone.body_mass, m.body_mass)
    np.testing.assert_array_equal(alone.body_inertia, m.body_inertia)
    out = []
    for model in (alone, m):
        d = mujoco.MjData(model)
        _place(model, d, POOL_START_NED)
        d.qvel[:] = [0.4, -0.2, 0.1, 0.3, -0.5, 0.8, 2.0]
        mujoco.mj_forward(model, d)
        out.append(d.qfrc_fluid.copy())
    assert np.abs(out[0]).max() > 1.0
    np.testing.assert_array_equal(out[0], out[1])


def test_open_water_cameras_follow_the_robot(sea_model):
    m = sea_model
    assert m.vis.global_.offwidth >= 1280 and m.vis.global_.offheight >= 720
    top, chase = m.camera("top"), m.camera("chase")
    assert m.cam_projection[top.id] == mujoco.mjtProjection.mjPROJ_ORTHOGRAPHIC
    for cam in (top, chase):
        assert cam.mode[0] == mujoco.mjtCamLight.mjCAMLIGHT_TRACK and m.body(cam.bodyid[0].item()).name == "hull"
    d = mujoco.MjData(m)
    hull = m.body("hull").id
    for eta in ([-1.2, 0.0, 0.3, 0.0, 0.0, np.pi / 2], [250.0, -40.0, 0.5, 0.2, -0.1, 2.5]):
        _place(m, d, eta)
        xmat = d.cam("top").xmat.reshape(3, 3)
        np.testing.assert_allclose(xmat[:, 2], [0, 0, 1], atol=1e-9)  # looks straight down
        np.testing.assert_allclose(xmat[:, 0], [1, 0, 0], atol=1e-9)  # image right = north
        np.testing.assert_allclose(d.cam("top").xpos - d.xpos[hull], [0, 0, OPEN_WATER_TOP_HEIGHT], atol=1e-9)
        np.testing.assert_allclose(d.cam("chase").xpos - d.xpos[hull], CHASE_OFFSET_MJ, atol=1e-9)
        view = -d.cam("chase").xmat.reshape(3, 3)[:, 2]
        assert view @ -CHASE_OFFSET_MJ / np.linalg.norm(CHASE_OFFSET_MJ) > 0.9999


def test_seabed_texture_is_deterministic_seamless_and_visible():
    a, b = seabed_texture(), seabed_texture()
    assert a.shape == (256, 256, 3) and a.dtype == np.uint8
    np.testing.assert_array_equal(a, b)
    g = a.astype(float).mean(axis=2)
    assert g.std() > 8.0  # ripples, blotches and pebbles: something to see moving
    inner = np.abs(np.diff(g, axis=1)).mean()
    assert np.abs(g[:, 0] - g[:, -1]).mean() < 2.0 * inner  # the tile repeats without a seam
    assert np.abs(g[0, :] - g[-1, :]).mean() < 2.0 * np.abs(np.diff(g, axis=0)).mean()
    with pytest.raises(ConfigError, match="px = 8 is not allowed"):
        seabed_texture(8)


def test_add_scene_kinds_and_errors():
    spec = robot_spec()
    add_scene(spec, kind="open_water")
    assert spec.geom("seabed") is not None and spec.geom("pool_floor") is None
    with pytest.raises(ConfigError, match="add one scene only"):
        add_open_water(spec)
    spec = robot_spec()
    add_scene(spec, kind=True)  # True: the pool
    assert spec.geom("pool_floor") is not None
    with pytest.raises(ConfigError, match="add one scene only"):
        add_open_water(spec)
    with pytest.raises(ConfigError, match=r"scene kind = 'reef' is not allowed; allowed: pool \| open_water"):
        add_scene(robot_spec(), kind="reef")
    with pytest.raises(ConfigError, match='no body named "hull"'):
        add_open_water(mujoco.MjSpec())


def test_scenario_scene_kind(tmp_path):
    from ucat_twin.core.errors import ScenarioError
    from ucat_twin.sim.scenario import SCENARIO_DIR, load_scenario, scenario_from_dict

    assert load_scenario(SCENARIO_DIR / "nominal_smc.toml").scene.kind == "pool"  # the default
    sea = load_scenario(SCENARIO_DIR / "open_loop_surge_open_water.toml")
    assert sea.scene.kind == "open_water" and sea.controller.type == "open_loop" and sea.duration == 60.0
    assert scenario_from_dict(sea.to_dict(), base_dir=SCENARIO_DIR).scene == sea.scene  # round trip
    child = tmp_path / "child.toml"  # inherited from a base like every table
    child.write_text(f'base = "{(SCENARIO_DIR / "open_loop_surge_open_water.toml").as_posix()}"\n')
    assert load_scenario(child).scene.kind == "open_water"
    for body, fld, got, allowed in (('kind = "reef"', "scene.kind", "'reef'", "pool | open_water"),
                                    ("kind = 1", "scene.kind", "1", "pool | open_water"),
                                    ('depth = 3.0', "scene.depth", "'depth'", "kind")):
        bad = tmp_path / "bad.toml"
        bad.write_text(f'name = "bad"\n[scene]\n{body}\n')
        with pytest.raises(ScenarioError) as exc:
            load_scenario(bad)
        msg = str(exc.value)
        assert "\n" not in msg and fld in msg and got in msg and allowed in msg, msg


def _surge(kind: str, duration: float, net_buoyancy: float | None = None, parameters: str | None = None):
    """The shipped open-water surge scenario in scene ``kind`` (and with ``net_buoyancy``, N, and the
    plant parameter set ``parameters`` when given): the run's log and its largest number of contacts
    over all control ticks."""
    from ucat_twin.sim.loop import Simulation
    from ucat_twin.sim.scenario import SCENARIO_DIR, load_scenario, scenario_from_dict

    sc = load_scenario(SCENARIO_DIR / "open_loop_surge_open_water.toml")
    d = sc.to_dict()
    d.update(duration=duration, scene={"kind": kind})
    if net_buoyancy is not None:
        d["water"]["net_buoyancy"] = net_buoyancy
    if parameters is not None:
        d["model"]["parameters"] = parameters
    sim = Simulation(scenario_from_dict(d, base_dir=SCENARIO_DIR))
    most = 0
    while sim.t < duration - 1e-9:
        sim.tick()
        most = max(most, int(sim.twin.data.ncon))
    assert sim.error is None
    return sim.log, most


def _steady_speed(log) -> float:
    """m/s, mean surge speed over the last 15 s of a 60 s run, after checking that it is steady."""
    t, u = log["t"], log["nu"][:, 0]
    u_mid, u_end = u[(t > 30) & (t <= 45)].mean(), u[t > 45].mean()
    assert abs(u_end - u_mid) < 0.02 * u_end, (u_mid, u_end)  # no longer accelerating or slowing
    late = t > 30
    slope = np.polyfit(t[late], log["eta"][late, 1], 1)[0]  # m/s along east from the positions
    assert slope == pytest.approx(u_end, rel=0.03)
    return float(u_end)


def test_open_water_surge_travels_freely():
    """The constant 5 N surge demand from the pool's start pose (heading east). In the
    pool the robot meets the east wall within 1.5 m; in open water it travels 60 s without a single
    contact, straight on, at a steady speed (measured: 12.6 m, 0.22 m/s)."""
    from ucat_twin.core.params import PoolParams

    wall = WaterParams().pool_y / 2 + PoolParams().wall_margin  # m, start (y = 0) to the east wall's face
    log, contacts = _surge("pool", 15.0)
    assert contacts > 0 and log["eta"][-1, 1] < wall  # the pool stops it at the wall

    log, contacts = _surge("open_water", 60.0)
    t, eta = log["t"], log["eta"]
    assert contacts == 0
    assert t[-1] == pytest.approx(60.0) and np.all(np.isfinite(log.data))
    dist = eta[-1, 1] - eta[0, 1]  # along east, the heading
    assert dist > 5 * wall, dist  # well past the pool's wall
    assert np.max(np.abs(eta[:, 0] - eta[0, 0])) < 0.05 and np.max(np.abs(eta[:, 5] - np.pi / 2)) < 0.01
    u = _steady_speed(log)
    u_all = log["nu"][:, 0]
    travelled = float(np.sum(0.5 * (u_all[1:] + u_all[:-1]) * np.diff(t)))  # integral of the surge speed
    assert dist == pytest.approx(travelled, rel=0.02)  # the speed is along the path
    assert 0.1 < u < 0.35


def test_open_water_surge_at_neutral_buoyancy_reaches_the_drag_limited_speed():
    """Level (net buoyancy 0, so no trim angle), the 5 N surge demand meets only the surge drag:
    the hull's reference 56 u|u| (HullParams, Lab sim; the twin's calibration matches it within 2 %,
    tests/test_twin_hydro.py) gives u = sqrt(X / 56) = 0.299 m/s. The flapping fins add a little
    drag, so the twin runs slightly slower (measured 0.286 m/s, 0.96 of it). A wall, a floor or
    friction would stop it, a lost drag would let it accelerate, a doubled thrust would exceed it.
    The reference drag is the lab_sim plant's (the derived plant's open-loop check: app.identify.open_loop_surge_check)."""
    from ucat_twin.core.params import HullParams

    log, contacts = _surge("open_water", 60.0, net_buoyancy=0.0, parameters="lab_sim")
    assert contacts == 0
    u = _steady_speed(log)
    x_thrust = log["tau"][log["t"] > 30, 0].mean()  # N, the demand, met: the allocation does not saturate
    assert np.all(log["saturated"] == 0) and x_thrust == pytest.approx(5.0)
    u_drag = np.sqrt(x_thrust / HullParams().quadratic_damping[0])
    assert 0.9 * u_drag < u < 1.02 * u_drag, (u, u_drag)


_SEA_RENDER_SCRIPT = textwrap.dedent(
    """
    import json, os, sys
    os.environ["MUJOCO_GL"] = "egl"
    import mujoco, numpy as np
    sys.path.insert(0, {tests!r})
    from test_scene import robot_spec, _place
    from ucat_twin.plant.scene import add_open_water, configure_scene
    spec = robot_spec(); add_open_water(spec); m = spec.compile(); d = mujoco.MjData(m)
    try:
        r = mujoco.Renderer(m, 180, 320)
    except Exception as e:
        print(json.dumps(dict(skip=repr(e)))); sys.exit(0)
    configure_scene(r.scene)
    out = {{}}
    for name, eta in (("start", [-1.2, 0.0, 0.3, 0.0, 0.0, 1.5708]), ("far", [300.0, -120.0, 0.3, 0.0, 0.0, 1.5708])):
        _place(m, d, eta)
        r.update_scene(d, "top"); top = r.render().astype(float)
        r.update_scene(d, "chase"); chase = r.render().astype(float)
        out[name] = dict(top_centre=top[80:100, 150:170].mean(axis=(0, 1)).tolist(),
                         top_ring=top[:, :100].mean(axis=(0, 1)).tolist(),
                         chase_ring=chase[:, :60].mean(axis=(0, 1)).tolist(),
                         top_ring_std=float(top[:, :100].mean(axis=2).std()),
                         chase_centre=chase[80:100, 150:170].mean(axis=(0, 1)).tolist(),
                         chase_bottom_std=float(chase[150:, :].mean(axis=2).std()))
    print(json.dumps(out))
    """
)


def test_rendered_open_water_views(tmp_path):
    """The robot sits in the middle of both views wherever it is, and the seabed shows texture
    (not the flat fog colour) below it in the top view and at the bottom of the chase view."""
    script = _SEA_RENDER_SCRIPT.format(tests=os.path.dirname(os.path.abspath(__file__)))
    out = egl_script_json(script, timeout=120)
    for where in ("start", "far"):
        o = out[where]
        for view in ("top", "chase"):  # the orange hull (tinted by the fog) against blue-green water
            (r, _, b), (r0, _, b0) = o[f"{view}_centre"], o[f"{view}_ring"]
            assert b0 > r0 + 30 and r - b > r0 - b0 + 40, (where, view, o)
        assert o["top_ring_std"] > 2.0 and o["chase_bottom_std"] > 1.0, (where, o)
