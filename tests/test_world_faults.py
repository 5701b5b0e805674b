"""Reliability against the world outside the scenario file, one test (or a few) per class:
allowed values that cannot run, output failures (full disk, no permission, over-long argument),
model-file errors, signals during `run`, silent surprises and the re-wrapped message.

Full disk: a real 64 KiB tmpfs where the tests run as root and `mount` works, else ENOSPC from a
monkeypatched os.replace. No permission: chmod where it blocks (not root), else PermissionError
from a monkeypatched mkstemp (root writes through any mode bits)."""

from __future__ import annotations

import errno
import glob
import json
import os
import shutil
import signal
import subprocess
import sys
import time
import uuid
from pathlib import Path

import pytest

from ucat_twin.app.cli import EXIT_BAD_INPUT, EXIT_FAILURE, main, printable
from ucat_twin.core.constants import RENDER_SIZE_MAX, RENDER_SIZE_MIN
from ucat_twin.core.errors import ScenarioError
from ucat_twin.sim.scenario import MAX_CONTROL_PERIOD, SCENARIO_DIR, load_scenario

from conftest import scenario_file

REPO = Path(__file__).resolve().parents[1]
GOOD_MODEL = (REPO / "models" / "ucat.xml").read_text()
IS_ROOT = hasattr(os, "geteuid") and os.geteuid() == 0

def _default_sigint() -> None:
    """In the child before exec: SIGINT at its default, as a terminal gives it, even when this
    test process inherited it ignored (a shell starts background jobs with SIGINT ignored)."""
    import signal as _signal

    _signal.signal(_signal.SIGINT, _signal.SIG_DFL)



_scenario = scenario_file


def _files(folder: Path) -> list[str]:
    """Every file below ``folder`` (hidden ones too), relative, sorted."""
    return sorted(str(p.relative_to(folder)) for p in folder.rglob("*") if p.is_file()) if folder.exists() else []


def _one_error_line(err: str) -> str:
    lines = err.strip().splitlines()
    assert len(lines) == 1, err
    assert "Traceback" not in err
    return lines[0]


# -- allowed values that cannot run ------------------------------------------------------------
def test_a_documented_control_period_other_than_the_papers_runs(tmp_path, capsys):
    sc = _scenario(tmp_path, "cp", "[sim]\ncontrol_period = 0.02\n", duration=0.2)
    assert main(["run", str(sc), "--out", str(tmp_path / "out")]) == 0, capsys.readouterr().err
    assert _files(tmp_path / "out") == ["cp/log.csv", "cp/metrics.json"]
    sc.write_text(f'name = "cp"\nduration = 0.3\n[sim]\ncontrol_period = {MAX_CONTROL_PERIOD}\n')
    assert main(["run", str(sc), "--out", str(tmp_path / "out")]) == 0, capsys.readouterr().err


def test_render_sizes_the_scenario_allows_are_the_ones_the_renderer_takes(tmp_path):
    from ucat_twin.viz.render import RenderOptions

    for size in (RENDER_SIZE_MIN, RENDER_SIZE_MAX):
        sc = load_scenario(_scenario(tmp_path, "ok", f"[render]\nwidth = {size}\nheight = {size}\n"))
        RenderOptions().resolve(sc)  # the renderer accepts both ends of the documented range
    f = _scenario(tmp_path, "small", "[render]\nwidth = 2\n")
    with pytest.raises(ScenarioError, match=rf"small.toml: render.width: .*got 2; allowed an even integer in "
                                            rf"\[{RENDER_SIZE_MIN}, {RENDER_SIZE_MAX}\]"):
        load_scenario(f)


# -- output failures ---------------------------------------------------------------------------
@pytest.fixture
def small_disk(tmp_path, monkeypatch):
    """A 64 KiB file system (tmpfs) when possible, else a folder whose os.replace says ENOSPC."""
    mnt = tmp_path / "disk"
    mnt.mkdir()
    mounted = False
    if IS_ROOT and shutil.which("mount"):
        p = subprocess.run(["mount", "-t", "tmpfs", "-o", "size=64k", "tmpfs", str(mnt)], capture_output=True)
        mounted = p.returncode == 0
    if not mounted:
        import ucat_twin.core.io as uio

        real = os.replace

        def replace(src, dst, *a, **k):
            if str(dst).startswith(str(mnt)) and os.path.getsize(src) > 32 * 1024:
                raise OSError(errno.ENOSPC, os.strerror(errno.ENOSPC))
            return real(src, dst, *a, **k)

        monkeypatch.setattr(uio.os, "replace", replace)
    try:
        yield mnt
    finally:
        if mounted:
            subprocess.run(["umount", "-l", str(mnt)], capture_output=True)


def test_a_full_disk_is_one_line_exit_1_and_keeps_the_earlier_complete_run(tmp_path, small_disk, capsys):
    out = small_disk / "runs"
    small = _scenario(tmp_path, "p", duration=0.05)
    assert main(["run", str(small), "--out", str(out)]) == 0
    earlier = {f: (out / f).read_bytes() for f in _files(out)}
    assert sorted(earlier) == ["p/log.csv", "p/metrics.json"]
    capsys.readouterr()
    big = _scenario(tmp_path, "p", duration=3.0)  # its log does not fit
    assert main(["run", str(big), "--out", str(out)]) == EXIT_FAILURE
    line = _one_error_line(capsys.readouterr().err)
    assert str(out / "p") in line and "No space left on device" in line, line
    assert {f: (out / f).read_bytes() for f in _files(out)} == earlier  # nothing half-written
    capsys.readouterr()
    fresh = small_disk / "fresh"
    assert main(["run", str(big), "--out", str(fresh)]) == EXIT_FAILURE
    assert "No space left on device" in _one_error_line(capsys.readouterr().err)
    assert not fresh.exists()  # the folders this command made are gone again


def test_a_run_folder_without_write_permission_is_one_line_exit_1(tmp_path, monkeypatch, capsys):
    out = tmp_path / "out"
    (out / "p").mkdir(parents=True)
    if IS_ROOT:  # root writes through mode bits: the system's refusal, from mkstemp
        import ucat_twin.core.io as uio

        real = uio.tempfile.mkstemp

        def mkstemp(*a, dir=None, **k):
            if dir is not None and Path(dir) == out / "p":
                raise PermissionError(errno.EACCES, os.strerror(errno.EACCES), str(dir))
            return real(*a, dir=dir, **k)

        monkeypatch.setattr(uio.tempfile, "mkstemp", mkstemp)
    else:
        (out / "p").chmod(0o555)
    try:
        rc = main(["run", str(_scenario(tmp_path, "p")), "--out", str(out)])
    finally:
        (out / "p").chmod(0o755)
    assert rc == EXIT_FAILURE
    line = _one_error_line(capsys.readouterr().err)
    assert str(out / "p") in line and "Permission denied" in line, line
    assert _files(out) == []


def test_an_over_long_scenario_argument_is_bad_input_in_one_line(tmp_path, capsys, monkeypatch):
    monkeypatch.chdir(tmp_path)
    for arg in ("a" * 300, "a" * 300 + ".toml"):
        assert main(["run", arg, "--out", str(tmp_path / "out")]) == EXIT_BAD_INPUT
        line = _one_error_line(capsys.readouterr().err)
        assert "File name too long" in line and len(line) < 600, line
    assert not (tmp_path / "out").exists()


# -- model-file errors -------------------------------------------------------------------------
def _with(head: str) -> str:
    return GOOD_MODEL.replace('<mujoco model="ucat">', '<mujoco model="ucat">\n  ' + head)


BAD_MODELS = {
    "does_not_parse": (GOOD_MODEL[: len(GOOD_MODEL) // 2], "not well-formed XML"),
    "lacks_the_bodies": ('<mujoco><worldbody><body name="x"><geom size="0.1"/></body></worldbody></mujoco>',
                         "has no body named 'hull'"),
    "includes_a_file": (_with('<include file="other.xml"/>'), "includes another file"),
    "declares_a_plugin": (_with('<extension><plugin plugin="mujoco.pid"/></extension>'), "engine plugin"),
    "asks_for_memory": (_with('<size memory="1000T"/>'), "of memory"),
    "asks_for_a_heightfield": (_with('<asset><hfield name="h" nrow="200000" ncol="200000" size="1 1 1 1"/></asset>'),
                               "hfield of 40000000000 cells"),
    "does_not_compile": (_with('<worldbody><geom type="mesh" mesh="none"/></worldbody>'), "mesh 'none' not found"),
}


@pytest.mark.parametrize("command, case", [("run", c) for c in sorted(BAD_MODELS)]
                         + [("render", "does_not_parse"), ("render", "declares_a_plugin")])
def test_a_bad_model_file_is_one_line_naming_the_scenario_and_nothing_is_written(tmp_path, capsys, case, command):
    text, cause = BAD_MODELS[case]
    (tmp_path / "other.xml").write_text("<mujoco/>")
    (tmp_path / "robot.xml").write_text(text)
    good = _scenario(tmp_path, "first")
    bad = _scenario(tmp_path, "second", '[model]\npath = "robot.xml"\n')
    out = tmp_path / "out"
    extra = ["--width", "32", "--height", "32"] if command == "render" else []
    assert main([command, str(good), str(bad), "--out", str(out), *extra]) == EXIT_BAD_INPUT
    line = _one_error_line(capsys.readouterr().err)
    assert line.startswith(f"error: {bad}: model.path: "), line
    assert cause in line and line.endswith(f"(got {str(tmp_path / 'robot.xml')!r})"), line
    assert not out.exists()  # the first scenario did not run either


# -- signals -----------------------------------------------------------------------------------
def test_a_signal_while_the_temporary_is_made_leaves_no_temporary(tmp_path, monkeypatch):
    """The window between mkstemp and the cleanup's try: a signal there (here an interrupt raised
    by the chmod that follows mkstemp) left a hidden 0-byte file."""
    import ucat_twin.core.io as uio

    def chmod(*a, **k):
        raise KeyboardInterrupt("a signal right after mkstemp")

    monkeypatch.setattr(uio.os, "chmod", chmod)
    with pytest.raises(KeyboardInterrupt):
        uio.write_text(tmp_path / "log.csv", "x")
    assert _files(tmp_path) == []


def test_a_signal_inside_a_held_block_is_handled_at_its_end_even_with_other_threads():
    """The kernel gives a signal to any thread that does not block it (tqdm's monitor thread);
    a per-thread mask therefore did not hold it back from the main thread's Python handler."""
    import threading

    from ucat_twin.app.cli import Terminated, _raise_terminated
    from ucat_twin.core.io import signals_held

    stop = threading.Event()
    other = threading.Thread(target=stop.wait, daemon=True)
    other.start()
    previous = signal.signal(signal.SIGTERM, _raise_terminated)
    done = []
    try:
        with pytest.raises(Terminated):
            with signals_held():
                os.kill(os.getpid(), signal.SIGTERM)
                for _ in range(200):  # give the handler every chance to run early
                    time.sleep(0.001)
                done.append("the block ran to its end")
        assert done == ["the block ran to its end"]
        assert signal.getsignal(signal.SIGTERM) is _raise_terminated
    finally:
        signal.signal(signal.SIGTERM, previous)
        stop.set()


def test_a_signal_swallowed_in_a_del_still_ends_the_run(tmp_path, capsys, monkeypatch):
    """Python swallows an exception a signal handler raises inside a weakref callback or
    __del__ ("Exception ignored"; seen once in 50 loaded runs, in importlib's module-lock
    callback): the command must still stop, print one line and write nothing."""
    from ucat_twin.app import cli
    from ucat_twin.sim.engine import Engine

    class Collected:
        def __del__(self):
            cli._raise_terminated(signal.SIGTERM, None)  # the real handler, where Python swallows it

    real_run_until = Engine.run_until

    def run_until(self, k_end):
        real_run_until(self, k_end)
        if self.tick_count == 100:  # after the first compiled stretch (sim.loop.CHUNK_TICKS)
            Collected()  # dropped at once: __del__ runs here

    monkeypatch.setattr(Engine, "run_until", run_until)
    out = tmp_path / "out"
    assert main(["run", "nominal_smc", "--duration", "3", "--out", str(out)]) == 128 + signal.SIGTERM
    err = capsys.readouterr().err
    assert _one_error_line(err) == f"terminated by signal {int(signal.SIGTERM)}" and "Exception ignored" not in err
    assert _files(out) == []


def _run_and_signal(out: Path, sig: int, wait_for) -> subprocess.CompletedProcess:
    env = {**os.environ, "MUJOCO_GL": "egl", "PYTHONPATH": str(REPO)}
    p = subprocess.Popen([sys.executable, "-m", "ucat_twin", "run", "nominal_smc", "--duration", "20",
                          "--out", str(out)], preexec_fn=_default_sigint, cwd=REPO, env=env, stdout=subprocess.PIPE, stderr=subprocess.PIPE,
                         text=True)
    try:
        end = time.monotonic() + 120
        while not wait_for() and p.poll() is None and time.monotonic() < end:
            time.sleep(0.0005)
        p.send_signal(sig)
        o, e = p.communicate(timeout=60)
    finally:
        if p.poll() is None:
            p.kill()
    return subprocess.CompletedProcess(p.args, p.returncode, o, e)


@pytest.mark.parametrize("sig", [signal.SIGTERM, signal.SIGHUP])
@pytest.mark.parametrize("when", ["running", "writing"])
def test_term_and_hup_during_run_leave_nothing_or_the_complete_files(tmp_path, sig, when):
    out = tmp_path / "out"
    # "running": the output folder exists (made after every scenario was built); "writing": the
    # run folder exists (made just before its two files are written)
    target = out if when == "running" else out / "nominal_smc"
    p = _run_and_signal(out, sig, target.is_dir)
    assert "Traceback" not in p.stderr
    files = _files(out)
    assert not [f for f in files if Path(f).name.startswith(".")], files  # no hidden temporary
    if files:  # the signal came after the pair was written: both complete
        assert files == ["nominal_smc/log.csv", "nominal_smc/metrics.json"]
        assert json.loads((out / files[1]).read_text())["complete"] is True
        assert len((out / files[0]).read_text().splitlines()) == 2001
    else:
        assert p.returncode == 128 + sig, p.stderr
        assert f"terminated by signal {int(sig)}" in p.stderr


# -- silent surprises --------------------------------------------------------------------------
def test_a_duration_shorter_than_one_control_tick_is_refused(tmp_path, capsys):
    assert main(["run", "nominal_smc", "--duration", "0.001", "--out", str(tmp_path / "o")]) == EXIT_BAD_INPUT
    line = _one_error_line(capsys.readouterr().err)
    assert "(with --duration): duration: shorter than one control tick" in line and "0.001" in line, line
    assert not (tmp_path / "o").exists()


@pytest.mark.parametrize("command", ["run", "render"])
def test_two_scenarios_with_one_name_are_refused(tmp_path, capsys, command, monkeypatch):
    a = tmp_path / "a"
    a.mkdir()
    # paths relative to the working directory: short enough to be shown whole, however long tmp_path is
    monkeypatch.chdir(tmp_path)
    one = _scenario(tmp_path, "same").relative_to(tmp_path)
    two = _scenario(a, "same").relative_to(tmp_path)
    assert main([command, str(one), str(two), "--out", str(tmp_path / "o")]) == EXIT_BAD_INPUT
    line = _one_error_line(capsys.readouterr().err)
    assert "both have the name 'same'" in line and str(two) in line, line
    assert not (tmp_path / "o").exists()


@pytest.mark.parametrize("text", ["\\u001b]0;pwned\\u0007 title", "line\\u2028separator", "tab\\there",
                                  "bidi \\u202e override"])
def test_a_description_with_control_characters_is_refused(tmp_path, text):
    f = tmp_path / "d.toml"
    f.write_text(f'name = "d"\ndescription = "{text}"\n')
    with pytest.raises(ScenarioError, match=r"d.toml: description: holds the control or separator character U\+") as e:
        load_scenario(f)
    assert str(e.value).isprintable()


def test_list_never_prints_a_raw_control_character(capsys):
    assert main(["list"]) == 0
    out = capsys.readouterr().out
    assert all(line.isprintable() for line in out.splitlines())
    assert printable("a\x1b]0;x\x07b\u2028c") == "a\\x1b]0;x\\x07b\\u2028c"


# -- the re-wrapped message --------------------------------------------------------------------
def test_a_missing_scenario_file_is_one_clean_line(tmp_path, capsys, monkeypatch):
    monkeypatch.chdir(tmp_path)
    assert main(["run", "nope.toml"]) == EXIT_BAD_INPUT
    line = _one_error_line(capsys.readouterr().err)
    assert line == "error: nope.toml: file: scenario file not found (got 'nope.toml'; allowed an existing .toml file)"
