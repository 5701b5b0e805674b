"""Start-up: what a command does before its first tick is done once, or not at all.

* The scenes' deterministic artefacts (floor image, seabed tile) are shipped in
  models/ for the default parameters and give the same bytes as drawing them: the same arrays and
  the same compiled model either way; a missing, damaged or stale file is only drawn around.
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


def test_shipped_artefacts_are_the_drawn_ones():
    shipped = scene._load_artefacts()
    hint = "models/scene_textures.npz is stale: run ucat_twin.plant.scene.write_scene_artefacts()"
    assert set(shipped) == {"floor", "seabed"}, hint
    water, pool = WaterParams(), PoolParams()
    ppm = scene.FLOOR_PX_PER_M
    assert shipped["floor"][0] == scene._floor_key(ppm, water, pool), hint
    assert np.array_equal(shipped["floor"][1], scene._draw_floor(ppm, water, pool)), hint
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
    pool = PoolParams(tiles=(8, 8))
    assert scene._shipped("floor", scene._floor_key(280, WaterParams(), pool)) is None
    assert len(scene.marker_layout(pool=pool)) == 256
    img = scene.marker_floor_texture(560, pool=pool)
    assert img.shape == (1680, 2240, 3) and np.array_equal(img[:, :, 0], scene._draw_floor(560, WaterParams(), pool))


def test_damaged_or_missing_file_is_drawn_around(tmp_path, monkeypatch):
    good = scene.write_scene_artefacts(tmp_path / "ok.npz")
    assert set(scene._load_artefacts(good)) == {"floor", "seabed"}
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
    assert got == {} or set(got) == {"floor", "seabed"}
    # a stale key is not used: the request is drawn
    with zipfile.ZipFile(good) as z:
        assert "floor_key.npy" in z.namelist()
    monkeypatch.setattr(scene, "_SHIPPED", {"floor": ("another key", np.zeros((840, 1120), np.uint8))})
    assert scene.marker_floor_texture().max() == 240


def test_written_file_is_complete_or_absent(tmp_path):
    path = scene.write_scene_artefacts(tmp_path / "a.npz")
    assert [p.name for p in tmp_path.iterdir()] == ["a.npz"]  # no temporary left beside it
    assert set(scene._load_artefacts(path)) == {"floor", "seabed"}


# -- commands import only what they use ------------------------------------------------------
_HEAVY = ("dask", "distributed", "matplotlib", "scipy.linalg", "scipy.optimize", "scipy.special", "scipy.stats", "imageio", "PIL",
          "sqlite3")


def _modules_after(argv: list[str], cwd) -> tuple[int, set[str]]:
    """Run ``main(argv)`` in a fresh interpreter; its exit code and the modules it imported."""
    import json
    import os
    from pathlib import Path

    code = ("import json, sys\n"
            "from ucat_twin.app.cli import main\n"
            f"rc = main({argv!r})\n"
            "print(json.dumps([rc, sorted(sys.modules)]))\n")
    env = {**os.environ, "PYTHONPATH": str(Path(__file__).resolve().parents[1])}
    p = subprocess.run([sys.executable, "-c", code], cwd=cwd, capture_output=True, text=True, env=env, timeout=600)
    assert p.returncode == 0, p.stderr[-2000:]
    rc, mods = json.loads(p.stdout.strip().splitlines()[-1])
    return rc, set(mods)


def _top(mods: set[str], name: str) -> bool:
    return name in mods or any(m.startswith(name + ".") for m in mods)


def test_run_imports_only_what_it_uses(tmp_path):
    rc, mods = _modules_after(["run", "fr_smc", "--duration", "0.5", "--out", str(tmp_path / "runs")], tmp_path)
    assert rc == 0 and (tmp_path / "runs" / "fr_smc" / "log.csv").is_file()
    assert "mujoco" in mods and "numba" in mods  # it did run
    assert [m for m in _HEAVY if _top(mods, m)] == []


def test_the_program_loads_no_gl_backend_for_run_and_main_leaves_it_alone(tmp_path):
    # the program (entry) turns MuJoCo's GL off for `run` unless the user chose a backend; main(),
    # which tests call in a process that may render later, leaves MUJOCO_GL as it was
    import json
    import os
    from pathlib import Path

    code = ("import json, os, sys\n"
            "argv = ['run', 'fr_smc', '--duration', '0.2', '--out', 'runs']\n"
            "sys.argv = ['ucat-twin', *argv]\n"
            "from ucat_twin.app import cli\n"
            "def report(rc):\n"
            "    print(json.dumps([rc, os.environ.get('MUJOCO_GL'), sorted(sys.modules)]), flush=True)\n"
            "end = cli.exit_now\n"
            "cli.exit_now = lambda rc: (report(rc), end(rc))\n"  # entry ends `run` here
            "if os.environ['HOW'] == 'entry':\n"
            "    cli.entry()\n"
            "else:\n"
            "    report(cli.main(argv))\n")
    base = {k: v for k, v in os.environ.items() if k != "MUJOCO_GL"}
    base["PYTHONPATH"] = str(Path(__file__).resolve().parents[1])
    for how, user, expected in (("entry", None, "disable"), ("entry", "egl", "egl"), ("main", None, None)):
        env = {**base, "HOW": how} if user is None else {**base, "HOW": how, "MUJOCO_GL": user}
        p = subprocess.run([sys.executable, "-c", code], cwd=tmp_path, capture_output=True, text=True, env=env,
                           timeout=600)
        assert p.returncode == 0, p.stderr[-2000:]
        rc, gl, mods = json.loads(p.stdout.strip().splitlines()[-1])
        assert (how, rc, gl) == (how, 0, expected)
        assert how != "entry" or user is not None or not _top(set(mods), "glfw")


def test_list_imports_only_what_it_uses(tmp_path):
    rc, mods = _modules_after(["list"], tmp_path)
    assert rc == 0
    assert [m for m in (*_HEAVY, "mujoco", "tqdm") if _top(mods, m)] == []


# -- warm: after it, no command compiles anything ----------------------------------------------
def test_warm_from_an_empty_cache_leaves_nothing_for_run_to_compile(tmp_path):
    """``ucat-twin warm`` into an empty numba cache (NUMBA_CACHE_DIR) compiles the kernels; a
    ``run`` and a lockstep batch after it load every kernel from that cache and compile none."""
    import os
    from pathlib import Path

    env = {**os.environ, "NUMBA_CACHE_DIR": str(tmp_path / "cache"),
           "PYTHONPATH": str(Path(__file__).resolve().parents[1])}
    p = subprocess.run([sys.executable, "-m", "ucat_twin", "warm"], cwd=tmp_path, capture_output=True, text=True,
                       env=env, timeout=1800)
    assert p.returncode == 0, p.stderr[-2000:]
    compiled = int(p.stdout.split(" signatures compiled now")[0].rsplit("(", 1)[1])
    assert compiled > 0, p.stdout  # the cache was empty: warm compiled
    assert str(tmp_path / "cache") in p.stdout  # and says where the kernels went
    assert "modules byte-compiled" in p.stdout
    code = ("import sys\n"
            "from ucat_twin.app.cli import main\n"
            "from ucat_twin.app.startup import kernels\n"
            "from ucat_twin.sim.engine import Engine\n"
            "from ucat_twin.sim.scenario import SCENARIO_DIR, load_scenario\n"
            "assert main(['run', 'fr_smc', '--duration', '2', '--out', 'runs']) == 0\n"
            "scs = [load_scenario(SCENARIO_DIR / f'{n}.toml').with_overrides(duration=0.5, seed=i)\n"
            "       for i, n in enumerate(['nominal_smc', 'fr_pid', 'fr_smc'])]\n"
            "Engine(scs, log='none').run()\n"
            "ks = kernels()\n"
            "print(sum(sum(k.stats.cache_misses.values()) for k in ks), sum(sum(k.stats.cache_hits.values()) for k in ks))\n")
    p = subprocess.run([sys.executable, "-c", code], cwd=tmp_path, capture_output=True, text=True, env=env,
                       timeout=600)
    assert p.returncode == 0, p.stderr[-2000:]
    misses, hits = map(int, p.stdout.strip().splitlines()[-1].split())
    assert hits > 0 and misses == 0, p.stdout


# -- the start-up figures measure what `run` does ----------------------------------------------
def test_probe_does_what_run_does_and_its_phases_add_up(tmp_path):
    from ucat_twin.app import startup

    lap = startup.cli_lap("fr_smc", tmp_path / "cli", args=("--duration", "5"))
    r = startup.probe("fr_smc", tmp_path / "probe", duration=5.0)
    # the same run: the probe's files are the CLI's, byte for byte
    for name in ("log.csv", "metrics.json"):
        assert (tmp_path / "probe" / "fr_smc" / name).read_bytes() == (tmp_path / "cli" / "fr_smc" / name).read_bytes()
    assert r["simulated_s"] == 5.0 and r["complete"] and lap["wall_s"] > 0
    ph = r["phases"]
    assert list(ph) != [] and set(ph) == set(startup.PHASES)
    assert all(w >= 0 for w, _ in ph.values()) and all(c >= 0 for _, c in ph.values() if c is not None)
    # exclusive phases: together they are the whole process, from before its start to its end
    total = sum(w for w, _ in ph.values())
    assert abs(total - r["wall_s"]) < 0.02 + 0.01 * r["wall_s"], (total, r["wall_s"])
    # numba's set-up is paid at the first kernel call, in the twin's reset, whichever kernel that is
    loads = r["numba_loads"]
    assert loads and loads[0][0] == "plant_state_kernel"
    assert abs(sum(x[1] for x in loads) - ph["numba"][0]) < 1e-6


def test_bench_startup_quick_prints_the_figures_beside_their_targets(tmp_path):
    import os
    import re
    from pathlib import Path

    env = {**os.environ, "PYTHONPATH": str(Path(__file__).resolve().parents[1])}
    p = subprocess.run([sys.executable, "-m", "ucat_twin", "bench", "--startup", "--quick"], cwd=tmp_path,
                       capture_output=True, text=True, env=env, timeout=900)
    assert p.returncode == 0, p.stderr[-2000:]
    out = p.stdout
    m = re.search(r"6\. CLI lap +: `ucat-twin run fr_smc` \(104\.7 s simulated, .*\) (\d+\.\d\d) s wall, .* = "
                  r"(\d+\.\d\d) of the floor by wall time, \d+\.\d\d by CPU time .*\[target >= 0\.25: ", out)
    assert m and float(m.group(1)) > 0 and float(m.group(2)) > 0, out
    m = re.search(r"start-up +: (\d+\.\d\d) s wall, (\d+\.\d\d) CPU s .*\[target <= 1\.0: (met|NOT met)\]; by phase "
                  r"\(s wall\): "
                  r"python [\d.]+, imports [\d.]+, scenario [\d.]+, model [\d.]+, numba [\d.]+, prepare [\d.]+, "
                  r"stepping [\d.]+, log [\d.]+, exit [\d.]+", out)
    assert m and float(m.group(1)) > 0 and float(m.group(2)) > 0, out
    assert re.search(r"numba +: [\d.]+ s wall, [\d.]+ CPU s = the first kernel call \(plant_state_kernel", out), out
    assert not (tmp_path / "renders").exists()  # --quick prints only


def test_startup_markdown_has_every_phase_and_the_targets():
    from ucat_twin.app import startup

    ph = {k: [0.1 * (i + 1), 0.05 * (i + 1)] for i, k in enumerate(startup.PHASES)}
    ph["python"][1] = ph["exit"][1] = None
    r = {"scenario": "fr_smc", "reps": 3, "lap_wall_s": 2.0, "lap_cpu_s": 1.8, "simulated_s": 104.7,
         "floor_wall": 400.0, "floor_cpu": 420.0,
         "probe": {"phases": ph, "wall_s": 4.5, "numba_loads": [["plant_state_kernel", 0.3, 0.25], ["k", 0.1, 0.1]]}}
    text = startup.startup_markdown(r, "a machine", "0.00 0.00 0.00")
    for k in startup.PHASES:
        assert f"| {k} | " in text
    start = sum(ph[k][0] for k in startup.PHASES if k != "stepping")
    assert f"| **start-up** (all but stepping) | **{start:.3f}** |" in text and "not met" in text
    assert f"**{104.7 / 2.0 / 400.0:.2f}** by wall time" in text  # the lap's rate over the floor's
    assert ">= 0.25: **not met**" in text


def test_compile_package_leaves_every_module_an_up_to_date_pyc():
    # what a wheel's install does; warm does it too, so that no command compiles a module
    import importlib.util
    import struct
    from pathlib import Path

    import ucat_twin
    from ucat_twin.app.startup import compile_package

    assert compile_package() is True
    sources = sorted(Path(ucat_twin.__file__).parent.rglob("*.py"))
    assert len(sources) > 50
    for src in sources:
        pyc = Path(importlib.util.cache_from_source(str(src)))
        head = pyc.read_bytes()[:16]
        assert head[:4] == importlib.util.MAGIC_NUMBER, src
        flags, mtime, size = struct.unpack("<III", head[4:16])
        assert flags == 0 and mtime == int(src.stat().st_mtime) & 0xFFFFFFFF and size == src.stat().st_size, src


def test_run_ends_without_the_shutdown_with_every_output_complete(tmp_path):
    # the program ends `run` with os._exit after flushing: the summary still reaches a pipe, the
    # log and metrics are complete, and a reader that went away is no error
    import json
    import os
    from pathlib import Path

    from ucat_twin.app.cli import FAST_EXIT_COMMANDS

    assert FAST_EXIT_COMMANDS == ("run",)
    env = {**os.environ, "PYTHONPATH": str(Path(__file__).resolve().parents[1])}
    cmd = [sys.executable, "-m", "ucat_twin", "run", "fr_smc", "--duration", "0.5", "--out", "runs"]
    p = subprocess.run(cmd, cwd=tmp_path, capture_output=True, text=True, env=env, timeout=600)
    assert p.returncode == 0, p.stderr[-2000:]
    assert p.stdout.startswith("fr_smc: rms") and p.stdout.endswith("[ok]\n")
    assert len((tmp_path / "runs" / "fr_smc" / "log.csv").read_text().splitlines()) == 1 + 50
    assert json.loads((tmp_path / "runs" / "fr_smc" / "metrics.json").read_text())["ticks"] == 50
    q = subprocess.Popen(cmd, cwd=tmp_path, stdout=subprocess.PIPE, stderr=subprocess.PIPE, env=env)
    q.stdout.close()  # the reader goes away before the summary is printed
    _, err = q.communicate(timeout=600)
    assert q.returncode == 0 and b"Exception ignored" not in err and b"Traceback" not in err, err[-2000:]


def test_kernel_caches_follow_the_code_they_are_built_from(tmp_path):
    # a kernel compiles in what it calls and the layouts it reads from other modules; numba's own
    # stamp covers only the kernel's file, so every cache entry carries the digest of the kernel
    # layers too: an edit anywhere there changes it (and only there)
    import shutil
    from pathlib import Path

    import ucat_twin
    from ucat_twin.core import jit
    from ucat_twin.sim import engine

    pkg = Path(ucat_twin.__file__).parent
    stamp = engine.run_single_kernel._cache._cache_file._source_stamp
    assert stamp[1] == jit.code_stamp() and len(stamp[1]) == 64
    copy = tmp_path / "pkg"
    for layer in (*jit.KERNEL_LAYERS, "app"):
        shutil.copytree(pkg / layer, copy / layer, ignore=shutil.ignore_patterns("__pycache__"))
    base = jit.code_stamp(str(copy))
    assert base == jit.code_stamp()  # the same bytes, the same digest
    layout = copy / "control" / "guidance.py"
    layout.write_text(layout.read_text() + "\n")
    edited = jit.code_stamp.__wrapped__(str(copy))
    assert edited != base
    cli = copy / "app" / "cli.py"
    cli.write_text(cli.read_text() + "\n")  # not a kernel layer: no kernel recompiles for it
    assert jit.code_stamp.__wrapped__(str(copy)) == edited
