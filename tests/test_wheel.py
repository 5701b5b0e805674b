"""The wheel installs anywhere.

The wheel is built from a copy of the checkout (``pip wheel . --no-deps``), installed with its
dependencies into a fresh virtual environment outside the checkout (no system site-packages, so the
editable install is not visible; dependencies come from pip's configured index and cache), and run
there from a folder outside the checkout with no ``PYTHONPATH``: ``ucat-twin list`` shows the shipped
scenarios, and a 2 s ``ucat-twin run fr_smc`` writes its run folder in the current directory and gives
the numbers the checkout gives.
"""
from __future__ import annotations

import json
import os
import shutil
import subprocess
import sys
import zipfile
from pathlib import Path

import pytest

from ucat_twin.app.cli import RENDERS_DIR, build_parser
from ucat_twin.core.resources import data_dir
from ucat_twin.plant.mjcf import MODELS_DIR
from ucat_twin.report.claims import load_claims
from ucat_twin.sim.scenario import SCENARIO_DIR, list_scenarios, load_scenario

REPO = Path(__file__).resolve().parents[1]
#: not copied into the build folder: version control, environments, outputs, build leftovers.
_NOT_SOURCE = shutil.ignore_patterns(".git", ".venv", "venv", "runs", "renders", "build", "dist",
                                     "*.egg-info", "__pycache__", ".pytest_cache", ".hypothesis", "*.mp4")


def _shipped_data() -> set[str]:
    """Wheel paths the package data must have: every model, the scenes' shipped textures and every
    scenario (subfolders too)."""
    out = {f"ucat_twin/models/{p.relative_to(REPO / 'models').as_posix()}"
           for pattern in ("*.xml", "*.npz") for p in (REPO / "models").rglob(pattern)}
    out |= {f"ucat_twin/scenarios/{p.relative_to(REPO / 'scenarios').as_posix()}"
            for p in (REPO / "scenarios").rglob("*.toml")}
    out.add("ucat_twin/report/claims.toml")  # the claims table the report scores
    return out


def test_checkout_finds_the_top_level_data_folders():
    # The package runs from this checkout (editable install or PYTHONPATH): the data is the repository's.
    assert data_dir("models") == MODELS_DIR == REPO / "models"
    assert data_dir("scenarios") == SCENARIO_DIR == REPO / "scenarios"
    with pytest.raises(ValueError, match="'runs'"):
        data_dir("runs")


def test_default_output_folders_are_relative_to_the_current_directory():
    parser = build_parser()
    assert not RENDERS_DIR.is_absolute() and RENDERS_DIR == Path("renders")
    assert parser.parse_args(["report", "x"]).out == Path("renders")
    assert parser.parse_args(["run", "fr_smc"]).out == Path("runs")


def _venv_or_skip(path: Path) -> Path:
    p = subprocess.run([sys.executable, "-m", "venv", str(path)], capture_output=True, text=True, timeout=120)
    if p.returncode != 0:
        if "ensurepip" in p.stderr + p.stdout or "No module named venv" in p.stderr:
            pytest.skip(f"cannot make a virtual environment with pip here: {p.stderr.strip().splitlines()[-1]}")
        raise AssertionError(f"python -m venv failed:\n{p.stderr}")
    return path / ("Scripts" if os.name == "nt" else "bin")


def _check(cmd: list[str], cwd: Path, env: dict, timeout: float) -> subprocess.CompletedProcess:
    p = subprocess.run(cmd, cwd=cwd, env=env, capture_output=True, text=True, timeout=timeout)
    assert p.returncode == 0, f"{' '.join(cmd)} -> exit {p.returncode}\n{p.stdout[-2000:]}\n{p.stderr[-3000:]}"
    return p


def test_wheel_installs_and_runs_outside_the_checkout(tmp_path):
    env = {k: v for k, v in os.environ.items() if k not in ("PYTHONPATH", "PYTHONHOME", "VIRTUAL_ENV")}
    env["MUJOCO_GL"] = env.get("MUJOCO_GL", "egl")
    venv_bin = _venv_or_skip(tmp_path / "venv")
    py = venv_bin / "python"

    # Build from a copy of the source, so the checkout gets no build/ or egg-info of this test's.
    src = tmp_path / "src"
    shutil.copytree(REPO, src, ignore=_NOT_SOURCE)
    _check([str(py), "-m", "pip", "wheel", str(src), "--no-deps", "-q", "-w", str(tmp_path / "dist")],
           tmp_path, env, 300)
    (wheel,) = (tmp_path / "dist").glob("ucat_twin-*.whl")
    names = set(zipfile.ZipFile(wheel).namelist())
    missing = _shipped_data() - names
    assert not missing, f"package data missing from the wheel: {sorted(missing)}"
    code = {f"ucat_twin/{p.relative_to(REPO / 'ucat_twin').as_posix()}" for p in (REPO / "ucat_twin").rglob("*.py")}
    assert not code - names, f"modules missing from the wheel: {sorted(code - names)}"

    # --no-compile: no .pyc written for the dependencies at install time (half the install's CPU time)
    _check([str(py), "-m", "pip", "install", "-q", "--no-compile", str(wheel)], tmp_path, env, 600)

    work = tmp_path / "elsewhere"
    work.mkdir()
    where = _check([str(py), "-c", "import ucat_twin, ucat_twin.sim.scenario as s; "
                    "print(ucat_twin.__file__); print(s.SCENARIO_DIR)"], work, env, 60).stdout.split()
    site = Path(where[0]).resolve().parent
    assert tmp_path / "venv" in site.parents, f"ucat_twin imported from {site}, not the fresh venv"
    assert Path(where[1]) == site / "scenarios"

    n_claims = _check([str(py), "-c", "from ucat_twin.report.claims import load_claims; "
                       "print(len(load_claims().claims))"], work, env, 60).stdout
    assert int(n_claims) == len(load_claims().claims)

    listed = _check([str(venv_bin / "ucat-twin"), "list"], work, env, 300).stdout
    rows = {line.split()[0] for line in listed.splitlines() if line.strip()}
    assert {name for _, name, _ in list_scenarios()} <= rows, listed

    run = _check([str(venv_bin / "ucat-twin"), "run", "fr_smc", "--duration", "2"], work, env, 600)
    assert run.stdout.startswith("fr_smc: rms x"), run.stdout
    out = work / "runs" / "fr_smc"
    assert (out / "metrics.json").is_file() and (out / "log.csv").is_file()
    assert not (site / "runs").exists() and not (site.parent / "runs").exists()

    # The installed data is the checkout's: the same 2 s run here gives the same numbers.
    from ucat_twin.sim.loop import Simulation

    here = Simulation(load_scenario(SCENARIO_DIR / "fr_smc.toml").with_overrides(duration=2.0)).run().metrics
    there = json.loads((out / "metrics.json").read_text())
    assert there["complete"] and here["complete"]
    for k in ("x", "y", "z", "psi"):
        assert there["rms"][k] == pytest.approx(here["rms"][k], rel=1e-6, abs=1e-9), k
