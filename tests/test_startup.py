"""Start-up: what a command does before its first tick is done once, or not at all.

* The scenes' deterministic artefacts (marker codes, floor image, seabed tile) are shipped in
  models/ for the default parameters and give the same bytes as drawing them: the same arrays and
  the same compiled model either way; a missing, damaged or stale file is only drawn around.
* The incremental marker draw makes the same choices as the plain one (a reference kept here).
* Commands import only what they use.
"""
from __future__ import annotations

import subprocess
import sys
import zipfile

import mujoco
import numpy as np
import pytest

from ucat_twin.core.params import PoolParams, WaterParams
from ucat_twin.plant import scene
from ucat_twin.plant.mjcf import build_model


def _reference_codes(n, bits=4, seed=2023, min_distance=3):
    """The plain draw: every candidate compared with every rotation of every kept code."""
    nbits = bits * bits
    weights = 1 << np.arange(nbits)
    rng = np.random.default_rng(seed)
    accepted, taken = [], []
    for _ in range(50 * max(n, 1) + 5_000):
        if len(accepted) == n:
            return accepted
        grid = rng.integers(0, 2, size=(bits, bits), dtype=np.int64)
        rots = [np.rot90(grid, k).ravel() for k in range(4)]
        if min(int(np.sum(rots[0] != r)) for r in rots[1:]) < min_distance:
            continue
        if taken and int(np.min(np.sum(np.asarray(taken) != rots[0], axis=1))) < min_distance:
            continue
        accepted.append(int(rots[0] @ weights))
        taken.extend(rots)
    return None


@pytest.mark.parametrize("args", [(288,), (50, 4, 7), (120, 5, 9), (40, 6, 3, 4), (20, 3, 3, 2), (3, 2, 1, 1), (0,)])
def test_marker_codes_make_the_plain_draws_choices(args):
    # both paths: the table of every code (<= 20 bits) and the one-by-one comparison (5x5, 6x6)
    assert scene.marker_codes(*args) == _reference_codes(*args)


def test_marker_codes_run_out_as_the_plain_draw_does():
    assert _reference_codes(30, 4, 2023, 5) is None
    with pytest.raises(scene.ConfigError, match="could not be drawn"):
        scene.marker_codes(30, 4, 2023, 5)


def test_shipped_artefacts_are_the_drawn_ones():
    shipped = scene._load_artefacts()
    hint = "models/scene_textures.npz is stale: run ucat_twin.plant.scene.write_scene_artefacts()"
    assert set(shipped) == {"codes", "floor", "seabed"}, hint
    water, pool = WaterParams(), PoolParams()
    n = 4 * pool.tiles[0] * pool.tiles[1]
    assert shipped["codes"][0] == scene._codes_key(n, pool.marker_bits, pool.marker_seed, 3), hint
    assert shipped["codes"][1].tolist() == scene.marker_codes(n, pool.marker_bits, pool.marker_seed), hint
    assert shipped["floor"][0] == scene._floor_key(480, water, pool), hint
    assert np.array_equal(shipped["floor"][1], scene._draw_floor(480, water, pool)), hint
    assert shipped["seabed"][0] == scene._seabed_key(256, 7), hint
    assert np.array_equal(shipped["seabed"][1], scene._draw_seabed(256, 7)), hint


def _model_bytes(model) -> bytes:
    buf = np.zeros(mujoco.mj_sizeModel(model), dtype=np.uint8)
    mujoco.mj_saveModel(model, None, buf)
    return buf.tobytes()


@pytest.mark.parametrize("kind", ["pool", "open_water"])
def test_model_is_bit_identical_from_the_file_or_drawn(monkeypatch, kind):
    from_file = _model_bytes(build_model(scene=kind))
    assert scene._SHIPPED, "the shipped artefacts were not read"
    monkeypatch.setattr(scene, "_SHIPPED", {})  # nothing shipped: everything drawn
    drawn = _model_bytes(build_model(scene=kind))
    assert from_file == drawn


def test_textures_are_fresh_arrays():
    a = scene.marker_floor_texture()
    a[:] = 0  # a caller may change its copy
    assert scene.marker_floor_texture().max() == 240
    b = scene.seabed_texture()
    b[:] = 0
    assert scene.seabed_texture().max() > 0


def test_other_parameters_are_drawn(monkeypatch):
    pool = PoolParams(marker_seed=7)
    assert scene._shipped("codes", scene._codes_key(288, 4, 7, 3)) is None
    assert [m.code for m in scene.marker_layout(pool=pool)] == scene.marker_codes(288, 4, 7)
    img = scene.marker_floor_texture(240, pool=pool)
    assert img.shape == (720, 960, 3) and np.array_equal(img[:, :, 0], scene._draw_floor(240, WaterParams(), pool))


def test_damaged_or_missing_file_is_drawn_around(tmp_path, monkeypatch):
    good = scene.write_scene_artefacts(tmp_path / "ok.npz")
    assert set(scene._load_artefacts(good)) == {"codes", "floor", "seabed"}
    data = good.read_bytes()
    cases = {
        "missing": None,
        "empty": b"",
        "truncated": data[: len(data) // 2],
        "not a zip": b"not a zip file" * 100,
    }
    for name, content in cases.items():
        path = tmp_path / f"{name.replace(' ', '_')}.npz"
        if content is not None:
            path.write_bytes(content)
        assert scene._load_artefacts(path) == {}, name
    # a member whose bytes are damaged (CRC or zlib error) loses the whole file, not the process
    bad = tmp_path / "flipped.npz"
    raw = bytearray(data)
    raw[len(raw) // 3] ^= 0xFF
    bad.write_bytes(bytes(raw))
    got = scene._load_artefacts(bad)
    assert got == {} or set(got) == {"codes", "floor", "seabed"}
    # a stale key is not used: the request is drawn
    with zipfile.ZipFile(good) as z:
        assert "floor_key.npy" in z.namelist()
    monkeypatch.setattr(scene, "_SHIPPED", {"floor": ("another key", np.zeros((1440, 1920), np.uint8))})
    assert scene.marker_floor_texture().max() == 240


def test_written_file_is_complete_or_absent(tmp_path):
    path = scene.write_scene_artefacts(tmp_path / "a.npz")
    assert [p.name for p in tmp_path.iterdir()] == ["a.npz"]  # no temporary left beside it
    assert set(scene._load_artefacts(path)) == {"codes", "floor", "seabed"}
