"""One line, always: the CLI's top-level handler, ``list`` with a broken file, MuJoCo's and GLFW's
warnings kept out of stderr, initial poses bounded by the scene's own limits."""
from __future__ import annotations

import os
import re
import shutil
import sqlite3
import subprocess
import sys
from pathlib import Path

import pytest

import ucat_twin.app.cli as cli
import ucat_twin.sim.scenario as scenario_mod
from ucat_twin.app.cli import main
from ucat_twin.core.errors import ScenarioError
from ucat_twin.sim.scenario import SCENARIO_DIR, scenario_from_dict, load_scenario

REPO = Path(__file__).resolve().parents[1]
ENV = dict(os.environ, PYTHONPATH=str(REPO) + os.pathsep + os.environ.get("PYTHONPATH", ""))


def _one_line(err: str) -> str:
    lines = [ln for ln in err.splitlines() if ln.strip()]
    assert len(lines) == 1, err
    assert "Traceback" not in err
    return lines[0]


@pytest.mark.parametrize("exc, code, says", [
    (sqlite3.OperationalError("database is locked"), 1, "error: campaign store: database is locked"),
    (sqlite3.DatabaseError("file is not a database"), 1, "error: campaign store: file is not a database"),
    (RecursionError("maximum recursion depth exceeded"), 1, "error: input nested too deep (recursion limit reached)"),
    (MemoryError(), 1, "error: out of memory"),
    (ValueError("math domain error\nsecond line"), 2, "error: math domain error second line"),
])
def test_the_top_level_handler_turns_each_class_into_one_line(monkeypatch, capsys, exc, code, says):
    def boom(args):
        raise exc

    monkeypatch.setattr(cli, "cmd_list", boom)
    assert main(["list"]) == code
    assert _one_line(capsys.readouterr().err) == says


def test_list_shows_the_valid_files_and_marks_the_invalid_one(tmp_path, monkeypatch, capsys):
    for name in ("nominal_smc", "fr_smc"):
        shutil.copy(SCENARIO_DIR / f"{name}.toml", tmp_path / f"{name}.toml")
    (tmp_path / "broken.toml").write_text('duration = "long"\n')
    monkeypatch.setattr(scenario_mod, "SCENARIO_DIR", tmp_path)
    assert main(["list"]) == 2
    out = capsys.readouterr().out.splitlines()
    assert [ln.split()[0] for ln in out] == ["broken", "fr_smc", "nominal_smc"]
    assert "[INVALID]" in out[0] and "duration" in out[0] and str(tmp_path / "broken.toml") in out[0]
    assert "[derived" in out[1] or "[lab_sim" in out[1]  # the plant set, then the controller's model note


def test_a_diverging_run_prints_its_one_error_line_and_no_mujoco_warning(tmp_path):
    sc = tmp_path / "diverge.toml"
    sc.write_text(f'name = "diverge"\nbase = "{(SCENARIO_DIR / "nominal_smc.toml").as_posix()}"\nduration = 1.0\n'
                  '[water]\nnet_buoyancy = 1e6\n')
    p = subprocess.run([sys.executable, "-m", "ucat_twin", "run", str(sc), "--out", "out"], cwd=tmp_path,
                       capture_output=True, text=True, env=ENV, timeout=300)
    assert p.returncode == 1
    assert _one_line(p.stderr).startswith("error: diverge: MuJoCo warning mjWARN_BADQACC at t=")
    assert "WARNING" not in p.stdout and "Nan, Inf" not in p.stdout + p.stderr
    assert not (tmp_path / "MUJOCO_LOG.TXT").exists()


def test_mujoco_warnings_are_kept_in_the_process_record():
    import mujoco

    from ucat_twin.plant import mjc

    n = len(mjc.WARNINGS)
    model = mujoco.MjModel.from_xml_string("<mujoco><worldbody><body><freejoint/><geom size='.1'/></body>"
                                           "</worldbody></mujoco>")
    data = mujoco.MjData(model)
    data.qacc_warmstart[:] = 0
    data.qvel[0] = float("nan")
    mujoco.mj_step(model, data)
    assert len(mjc.WARNINGS) > n or mjc.WARNINGS.maxlen == len(mjc.WARNINGS)
    assert "Nan, Inf or huge value" in mjc.WARNINGS[-1]


def test_a_glfw_warning_does_not_reach_stderr(tmp_path):
    env = dict(ENV, DISPLAY=":65000")  # no X server: above the numbers Xvfb -displayfd chooses from
    env.pop("MUJOCO_GL", None)
    p = subprocess.run([sys.executable, "-m", "ucat_twin", "view", "nominal_smc", "--max-time", "0.1"], cwd=tmp_path,
                       capture_output=True, text=True, env=env, timeout=300)
    assert p.returncode == 1
    assert "GLFWError" not in p.stderr and "site-packages" not in p.stderr
    assert _one_line(p.stderr).startswith("error: view: ")


def _with_eta(eta, kind="pool"):
    data = load_scenario(SCENARIO_DIR / "nominal_smc.toml").to_dict()
    data["initial"] = {"eta": list(eta)}
    data["scene"] = {"kind": kind}
    return data


@pytest.mark.parametrize("eta, fld", [
    ([3.0, 0.0, 0.5, 0, 0, 0], "initial.eta[0]"),
    ([0.0, -2.0, 0.5, 0, 0, 0], "initial.eta[1]"),
    ([0.0, 0.0, 1.6, 0, 0, 0], "initial.eta[2]"),
])
def test_an_initial_pose_outside_the_pools_walls_is_refused(eta, fld):
    with pytest.raises(ScenarioError, match=re.escape(fld) + ": .*outside the pool"):
        scenario_from_dict(_with_eta(eta))


def test_open_water_takes_its_own_limits_not_the_pools():
    sc = scenario_from_dict(_with_eta([3.0, -2.0, 5.0, 0, 0, 0], "open_water"))  # beyond the pool, in the sea
    assert sc.initial.eta[:3] == (3.0, -2.0, 5.0)
    with pytest.raises(ScenarioError, match=r"initial.eta\[2\]: .*outside the open water"):
        scenario_from_dict(_with_eta([0.0, 0.0, 9.0, 0, 0, 0], "open_water"))  # below its seabed
