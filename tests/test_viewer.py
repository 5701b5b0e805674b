"""The interactive passive viewer (ucat_twin.viz.viewer) under a virtual X display.

`ucat-twin view` runs in a subprocess (MUJOCO_GL=glfw) on an Xvfb display started here (unless
DISPLAY is already set); xdotool sends a real key press "1" to the viewer window; the viewer's
final state (UCAT_TWIN_VIEWER_STATE) must show FR failed and the fault-tolerant allocation of
Table 2 for FR in use (column elimination, FR's force exactly 0). Skips with the reason when Xvfb
or xdotool is missing (CI installs both).
"""

from __future__ import annotations

import json
import os
import select
import shutil
import subprocess
import sys
import time
from pathlib import Path

import pytest

from ucat_twin.viz import viewer

PY = sys.executable
REPO = Path(__file__).resolve().parents[1]


def test_key_help_lists_every_key_and_the_actions_match():
    for key, fin in (("1", "FR"), ("2", "RR"), ("3", "RL"), ("4", "FL")):
        assert viewer.KEY_ACTIONS[key] == ("fail", fin)
        assert f"  {key}  " in viewer.KEY_HELP and f"({fin})" in viewer.KEY_HELP
    assert viewer.KEY_ACTIONS["0"] == ("heal", None) and "heal every fin" in viewer.KEY_HELP
    assert viewer.KEY_ACTIONS[" "] == ("pause", None) and "space  pause" in viewer.KEY_HELP


def test_view_without_display_is_a_clear_error(monkeypatch):
    from ucat_twin.core.errors import UcatError
    from ucat_twin.sim.scenario import SCENARIO_DIR, load_scenario

    if not sys.platform.startswith("linux"):
        pytest.skip("the DISPLAY check is for X11/Wayland systems")
    monkeypatch.delenv("DISPLAY", raising=False)
    monkeypatch.delenv("WAYLAND_DISPLAY", raising=False)
    sc = load_scenario(SCENARIO_DIR / "nominal_smc.toml")
    with pytest.raises(UcatError, match="no display"):
        viewer.view(sc, max_time=1.0)


def _start_xvfb() -> tuple[subprocess.Popen, int | None, str]:
    """Xvfb on a display number it chooses itself (``-displayfd``: no race with another X server
    starting at the same time, e.g. a parallel test run); (process, number or None, why not)."""
    r, w = os.pipe()
    proc = subprocess.Popen(["Xvfb", "-displayfd", str(w), "-screen", "0", "1280x800x24", "-nolisten", "tcp"],
                            stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, pass_fds=(w,))
    os.close(w)
    buf, deadline = b"", time.monotonic() + 20
    try:
        while not buf.endswith(b"\n"):
            left = deadline - time.monotonic()
            if left <= 0 or not select.select([r], [], [], left)[0]:
                return proc, None, "timeout"
            chunk = os.read(r, 16)
            if not chunk:  # Xvfb ended without a display
                proc.wait(timeout=5)
                return proc, None, proc.stderr.read().decode(errors="replace")
            buf += chunk
    finally:
        os.close(r)
    return proc, int(buf), ""


@pytest.fixture(scope="module")
def display():
    if shutil.which("xdotool") is None:
        pytest.skip("xdotool is not installed (apt-get install xdotool)")
    if os.environ.get("DISPLAY"):
        yield os.environ["DISPLAY"]
        return
    if shutil.which("Xvfb") is None:
        pytest.skip("Xvfb is not installed (apt-get install xvfb)")
    proc, n, err = _start_xvfb()
    if n is None:
        proc.kill()
        proc.wait(timeout=10)
        pytest.skip(f"Xvfb did not start: {err.strip()[-200:]}")
    try:
        yield f":{n}"
    finally:
        proc.terminate()
        try:
            proc.wait(timeout=10)
        except subprocess.TimeoutExpired:
            proc.kill()


def _xdotool(display: str, *args: str, timeout: float = 10) -> subprocess.CompletedProcess:
    return subprocess.run(["xdotool", *args], capture_output=True, text=True, timeout=timeout,
                          env={**os.environ, "DISPLAY": display})


def test_key_1_in_the_viewer_fails_fr_and_switches_to_its_fault_tolerant_allocation(display, tmp_path):
    state = tmp_path / "state.json"
    env = {**os.environ, "DISPLAY": display, "MUJOCO_GL": "glfw", viewer.STATE_ENV: str(state)}
    # max_time is simulated time; the key lands within the first seconds of wall time
    p = subprocess.Popen([PY, "-m", "ucat_twin", "view", "nominal_smc", "--max-time", "8"], cwd=REPO, env=env,
                         stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    try:
        wid = ""
        deadline = time.monotonic() + 60
        while not wid and time.monotonic() < deadline:
            assert p.poll() is None, p.communicate()
            r = _xdotool(display, "search", "--onlyvisible", "--name", "MuJoCo")
            wid = r.stdout.split()[0] if r.returncode == 0 and r.stdout.split() else ""
            time.sleep(0.2)
        assert wid, "the viewer window did not appear"
        time.sleep(0.5)
        _xdotool(display, "windowfocus", "--sync", wid)
        r = _xdotool(display, "key", "--clearmodifiers", "1")
        assert r.returncode == 0, r.stderr
        stdout, stderr = p.communicate(timeout=120)
    finally:
        if p.poll() is None:
            p.kill()
            p.communicate()
    assert p.returncode == 0, stderr
    assert "key '1'" in stdout and "FR dead" in stdout, stdout
    s = json.loads(state.read_text())
    assert s["faults"] == {"FR": "dead"}
    assert s["allocation_faulty"] == ["FR"]
    fr_events = [e for e in s["events"] if e["key"] == "1"]
    assert len(fr_events) == 1 and fr_events[0]["result"] == "FR dead"
    assert fr_events[0]["t"] < s["t"]  # the run went on after the key press
    # the allocation used at the last tick is Table 2's FR matrix (column elimination)
    assert s["allocation"]["method"] == "column_elimination"
    assert s["allocation"]["faulty"] == ["FR"]
    assert s["allocation"]["force"][0] == 0.0 and max(s["allocation"]["force"][1:]) > 0.0
    assert s["t"] == pytest.approx(8.0, abs=0.011) and s["error"] is None
