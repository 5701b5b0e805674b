"""Output that is never half-written under SIGINT/SIGTERM, renders that repeat frame for
frame, and scenario files that are data only."""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest

from ucat_twin.sim.scenario import SCENARIO_DIR, load_scenario

REPO = Path(__file__).resolve().parents[1]
ENV = {**os.environ, "MUJOCO_GL": "egl"}

def _default_sigint() -> None:
    """In the child before exec: SIGINT at its default, as a terminal gives it, even when this
    test process inherited it ignored (a shell starts background jobs with SIGINT ignored)."""
    import signal as _signal

    _signal.signal(_signal.SIGINT, _signal.SIG_DFL)



def _egl_ok() -> bool:
    code = ("import os; os.environ['MUJOCO_GL']='egl'\nimport mujoco\n"
            "m=mujoco.MjModel.from_xml_string('<mujoco><worldbody><geom size=\"1\"/></worldbody></mujoco>')\n"
            "r=mujoco.Renderer(m,16,16); r.update_scene(mujoco.MjData(m)); r.render(); print('ok')")
    try:
        p = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=60, env=ENV)
    except subprocess.TimeoutExpired:
        return False
    return p.returncode == 0 and "ok" in p.stdout


needs_egl = pytest.mark.skipif(not _egl_ok(), reason="offscreen EGL rendering unavailable")


def _wait_for(predicate, timeout: float) -> bool:
    end = time.monotonic() + timeout
    while time.monotonic() < end:
        if predicate():
            return True
        time.sleep(0.05)
    return False


@needs_egl
@pytest.mark.parametrize("sig", [signal.SIGINT, signal.SIGTERM])
def test_interrupted_render_keeps_the_earlier_good_file_and_leaves_no_temporary(tmp_path, sig):
    target = tmp_path / "nominal_smc.mp4"
    target.write_bytes(b"an earlier, complete video")
    p = subprocess.Popen([sys.executable, "-m", "ucat_twin", "render", "nominal_smc", "--duration", "60",
                          "--width", "160", "--height", "90", "--out", str(target)],
                         preexec_fn=_default_sigint, cwd=REPO, env=ENV, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    try:
        # wait until the child is writing its temporary MP4, then interrupt the parent halfway
        started = _wait_for(lambda: any(tmp_path.glob(".nominal_smc.*.tmp.mp4")), 120)
        assert started, "the render never started writing"
        time.sleep(0.5)
        p.send_signal(sig)
        out, err = p.communicate(timeout=60)
    finally:
        if p.poll() is None:
            p.kill()
    assert p.returncode != 0
    assert "Traceback" not in err
    assert target.read_bytes() == b"an earlier, complete video"
    assert not list(tmp_path.glob(".*.tmp*")), list(tmp_path.iterdir())
    # no orphaned render process is left to finish later and overwrite the file
    time.sleep(1.0)
    assert target.read_bytes() == b"an earlier, complete video"


def test_interrupted_run_writes_nothing_half(tmp_path):
    out = tmp_path / "out"
    # a long run (a lap takes well under a second of wall time on the compiled engine)
    p = subprocess.Popen([sys.executable, "-m", "ucat_twin", "run", "nominal_smc", "--duration", "3000", "--out",
                          str(out)], preexec_fn=_default_sigint, cwd=REPO, env=ENV, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    # the CLI creates the output folder once the scenario is loaded, just before the lap starts
    assert _wait_for(out.exists, 120), "the run never started"
    time.sleep(1.0)  # a part of the run
    p.send_signal(signal.SIGINT)
    _, err = p.communicate(timeout=60)
    assert p.returncode == 130, err
    assert "Traceback" not in err
    leftovers = [q for q in out.rglob("*") if q.is_file()] if out.exists() else []
    assert leftovers == [], leftovers


@needs_egl
def test_two_renders_of_one_scenario_give_identical_frames(tmp_path):
    import imageio.v3 as iio

    frames = []
    for k in range(2):
        video = tmp_path / f"r{k}.mp4"
        p = subprocess.run([sys.executable, "-m", "ucat_twin", "render", "fr_smc", "--duration", "1",
                            "--width", "160", "--height", "90", "--out", str(video)],
                           cwd=REPO, env=ENV, capture_output=True, text=True, timeout=300)
        assert p.returncode == 0, p.stderr
        frames.append(np.stack(list(iio.imiter(video))))
    assert frames[0].shape == frames[1].shape and frames[0].shape[0] == 30
    assert np.array_equal(frames[0], frames[1])


def test_scenario_model_path_resolves_relative_to_the_scenario_file(tmp_path):
    from ucat_twin.core.errors import ScenarioError

    sub = tmp_path / "sub"
    sub.mkdir()
    (sub / "robot.xml").write_text((REPO / "models" / "ucat.xml").read_text())
    sc_file = sub / "custom.toml"
    sc_file.write_text('name = "custom"\nduration = 1.0\n[model]\npath = "robot.xml"\n')
    sc = load_scenario(sc_file)
    assert Path(sc.model.path) == (sub / "robot.xml").resolve() or Path(sc.model.path) == sub / "robot.xml"
    (sub / "missing.toml").write_text('name = "missing"\n[model]\npath = "nope.xml"\n')
    with pytest.raises(ScenarioError, match="model.path"):
        load_scenario(sub / "missing.toml")
    # run from another working directory: the path still resolves against the scenario file
    p = subprocess.run([sys.executable, "-m", "ucat_twin", "run", str(sc_file), "--out", str(tmp_path / "o")],
                       cwd=tmp_path, env=ENV, capture_output=True, text=True, timeout=300)
    assert p.returncode == 0, p.stderr
    assert (tmp_path / "o" / "custom" / "metrics.json").is_file()


def _descendants(pid: int) -> set[int]:
    """Every live process below ``pid`` (children, grandchildren, ...), from /proc."""
    parents: dict[int, list[int]] = {}
    for d in Path("/proc").iterdir():
        if d.name.isdigit():
            try:
                ppid = int((d / "stat").read_text().rsplit(")", 1)[1].split()[1])
            except (OSError, IndexError, ValueError):
                continue
            parents.setdefault(ppid, []).append(int(d.name))
    out, todo = set(), [pid]
    while todo:
        for c in parents.get(todo.pop(), ()):
            if c not in out:
                out.add(c)
                todo.append(c)
    return out


def _alive(pid: int) -> bool:
    try:
        state = Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()[0]
    except OSError:
        return False
    return state not in ("Z", "X")


def _cmdline(pid: int) -> str:
    try:
        return Path(f"/proc/{pid}/cmdline").read_bytes().replace(b"\0", b" ").decode(errors="replace")
    except OSError:
        return ""


@needs_egl
@pytest.mark.skipif(not sys.platform.startswith("linux"), reason="reads /proc; PR_SET_PDEATHSIG is Linux's")
def test_a_sigkilled_render_parent_leaves_no_process_and_no_file(tmp_path):
    """SIGKILL to `ucat-twin render` (no handler can run in it): its worker and the worker's
    ffmpeg are gone within 5 s, and no MP4, temporary file or run folder appears afterwards."""
    target = tmp_path / "nominal_smc.mp4"
    p = subprocess.Popen([sys.executable, "-m", "ucat_twin", "render", "nominal_smc", "--duration", "60",
                          "--width", "160", "--height", "90", "--out", str(target)],
                         preexec_fn=_default_sigint, cwd=REPO, env=ENV, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    family: set[int] = set()
    names: dict[int, str] = {}
    try:
        # wait until the worker's ffmpeg runs (frames are being encoded), then kill the parent;
        # every process seen below the parent on the way counts (a /proc read can miss one)
        def encoding() -> bool:
            for c in _descendants(p.pid):
                family.add(c)
                names[c] = _cmdline(c) or names.get(c, "")
            return any("ffmpeg" in names[c] for c in family if _alive(c))

        assert _wait_for(encoding, 120), "the render never started encoding"
        time.sleep(0.3)
        encoding()
        # the processes that write: the worker and its ffmpeg; besides them multiprocessing's
        # resource tracker (it writes nothing and exits when the worker's end of its pipe closes)
        writers = {c for c in family if "resource_tracker" not in names[c]}
        assert any("ffmpeg" in names[c] for c in writers) and any("spawn_main" in names[c] for c in writers), names
        p.kill()
        p.wait(timeout=10)
        gone = _wait_for(lambda: not any(_alive(c) for c in writers), 5.0)
        assert gone, [(c, _cmdline(c)) for c in writers if _alive(c)]
        # the tracker follows once it is scheduled (seconds at a load average of 14 on 2 cores)
        rest = _wait_for(lambda: not any(_alive(c) for c in family), 30.0)
        assert rest, [(c, _cmdline(c)) for c in family if _alive(c)]
    finally:
        if p.poll() is None:
            p.kill()
        for c in family | _descendants(p.pid):  # orphans of a failed check: never leave them running
            if _alive(c):
                try:
                    os.kill(c, signal.SIGKILL)
                except OSError:
                    pass
    time.sleep(2.0)  # an orphan would go on and write the video and the run folder now
    assert not target.exists()
    assert not list(tmp_path.glob(".*.tmp*")), list(tmp_path.iterdir())
    runs = tmp_path / "runs"
    assert not runs.exists() or not [q for q in runs.rglob("*") if q.is_file()]
