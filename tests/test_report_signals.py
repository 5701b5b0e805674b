"""A signal during ``ucat-twin report`` leaves the files completed before it, intact, and
no temporary file (SIGTERM and SIGHUP unwind like Ctrl-C; the report writes each file from memory
with those signals deferred, see ucat_twin/report/output.py)."""

from __future__ import annotations

import errno
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

from ucat_twin.report import load_runs
from ucat_twin.report.figures import FIGURES, figure_names, figure_png
from ucat_twin.report.output import signals_deferred, write_bytes

from report_runs import run_folder

REPO = Path(__file__).resolve().parents[1]
TEMPORARY = ".*.tmp*"


@pytest.fixture(scope="module")
def run_dirs(tmp_path_factory) -> list[Path]:
    """Two of the paper's runs and six others: 7 + 6 figures, several seconds of drawing."""
    root = tmp_path_factory.mktemp("runs")
    dirs = [run_folder(root, "nominal_pid"), run_folder(root, "fr_smc", "smc")]
    dirs += [run_folder(root, f"extra_{k}", "smc" if k % 2 else "pid", n=120) for k in range(6)]
    return dirs


class _Terminated(KeyboardInterrupt):
    pass


def _raise(signum, frame):
    raise _Terminated(signum)


@pytest.fixture
def raising_term_handler():
    previous = signal.signal(signal.SIGTERM, _raise)
    yield
    signal.signal(signal.SIGTERM, previous)


@pytest.mark.parametrize("where", ["creating the temporary", "writing", "renaming"])
def test_a_signal_during_a_write_acts_after_the_complete_file(tmp_path, monkeypatch, raising_term_handler, where):
    """TERM sent from inside each step of an atomic write (after the temporary file is created and
    before atomic_path's cleanup is armed; between two halves of the bytes; just before the
    rename): the file is complete, no temporary is left, and the signal's exception comes right
    after the write."""
    target = tmp_path / "fig.png"
    target.write_bytes(b"earlier")
    data = b"new complete content"

    def signal_then(real):
        def call(*args, **kwargs):
            os.kill(os.getpid(), signal.SIGTERM)  # the handler would raise here
            return real(*args, **kwargs)
        return call

    if where == "creating the temporary":
        monkeypatch.setattr(os, "chmod", signal_then(os.chmod))  # atomic_path: mkstemp, then chmod
    elif where == "renaming":
        monkeypatch.setattr(os, "replace", signal_then(os.replace))
    else:
        real_write = Path.write_bytes

        def write_halves(self, payload):
            real_write(self, payload[: len(payload) // 2])
            os.kill(os.getpid(), signal.SIGTERM)
            with open(self, "ab") as fh:
                fh.write(payload[len(payload) // 2:])
            return len(payload)

        monkeypatch.setattr(Path, "write_bytes", write_halves)
    with pytest.raises(_Terminated):
        write_bytes(target, data)
    monkeypatch.undo()
    assert target.read_bytes() == data
    assert not list(tmp_path.glob(TEMPORARY))
    # and outside a write the handler acts at once
    with pytest.raises(_Terminated):
        os.kill(os.getpid(), signal.SIGTERM)
        time.sleep(1.0)


def test_signals_deferred_restores_the_handlers_and_a_failed_write_leaves_nothing(tmp_path, monkeypatch,
                                                                                 raising_term_handler):
    before = {s: signal.getsignal(s) for s in (signal.SIGTERM, signal.SIGHUP, signal.SIGINT)}
    with signals_deferred():
        assert signal.getsignal(signal.SIGTERM) is not _raise
    assert {s: signal.getsignal(s) for s in before} == before
    previous = signal.signal(signal.SIGHUP, signal.SIG_IGN)  # as under nohup: stays ignored
    try:
        with signals_deferred():
            assert signal.getsignal(signal.SIGHUP) is signal.SIG_IGN
            os.kill(os.getpid(), signal.SIGHUP)
        assert signal.getsignal(signal.SIGHUP) is signal.SIG_IGN
    finally:
        signal.signal(signal.SIGHUP, previous)
    target = tmp_path / "table.csv"
    target.write_text("earlier, complete\n")

    def full(self, data):
        raise OSError(errno.ENOSPC, "No space left on device")

    monkeypatch.setattr(Path, "write_bytes", full)
    with pytest.raises(OSError, match="No space left"):
        write_bytes(target, b"new")
    assert target.read_text() == "earlier, complete\n"
    assert not list(tmp_path.glob(TEMPORARY))
    assert {s: signal.getsignal(s) for s in before} == before


def _default_signals() -> None:
    """In the child, before exec: the signals' default dispositions, as in a terminal (a shell
    starts background jobs with SIGINT ignored, nohup ignores SIGHUP; neither is the case tested)."""
    for s in (signal.SIGTERM, signal.SIGHUP, signal.SIGINT):
        signal.signal(s, signal.SIG_DFL)


_REFERENCE: dict[str, bytes] = {}


def _reference_png(name: str, run_dirs) -> bytes:
    """The bytes a complete report writes for figure ``name`` (drawn here, once per module)."""
    if name not in _REFERENCE:
        _REFERENCE[name] = figure_png(name, load_runs(run_dirs))
    return _REFERENCE[name]


def _wait_for(predicate, timeout: float, step: float = 0.005) -> bool:
    end = time.monotonic() + timeout
    while time.monotonic() < end:
        if predicate():
            return True
        time.sleep(step)
    return False


@pytest.mark.parametrize("sig", [signal.SIGTERM, signal.SIGHUP, signal.SIGINT], ids=["TERM", "HUP", "INT"])
def test_signal_while_report_writes_figures_leaves_complete_files_and_no_temporary(tmp_path, run_dirs, sig):
    out = tmp_path / "out"
    out.mkdir()
    first = out / FIGURES[0]
    p = subprocess.Popen([sys.executable, "-m", "ucat_twin", "report", *map(str, run_dirs), "--out", str(out)],
                         cwd=REPO, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
                         preexec_fn=_default_signals)
    try:
        # synchronise on the output itself: the first figure is complete (renamed into place), the
        # child is drawing the next one
        assert _wait_for(lambda: first.exists() or p.poll() is not None, 120), "no figure within 120 s"
        assert p.poll() is None, f"report ended before the signal: rc {p.returncode}, {p.stderr.read()}"
        p.send_signal(sig)
        _, err = p.communicate(timeout=60)
    finally:
        if p.poll() is None:
            p.kill()
            p.wait()
    assert p.returncode == 128 + sig, (p.returncode, err)
    assert err.strip().splitlines()[-1] in ("interrupted", f"terminated by signal {int(sig)}"), err
    assert not list(out.glob(TEMPORARY)), "temporary file left behind"
    names = figure_names(load_runs(run_dirs))
    done = sorted((f.name for f in out.iterdir()), key=names.index)
    assert done == names[: len(done)] and 1 <= len(done) < len(names), done
    for name in done:  # the files completed before the signal are whole: the bytes of a full report
        assert (out / name).read_bytes() == _reference_png(name, run_dirs), name


class _SignalsInDel:
    """Sends SIGTERM to this process from its ``__del__``, where Python swallows the exception the
    CLI's handler raises (it prints nothing: the CLI's unraisablehook keeps it quiet)."""

    def __del__(self):
        os.kill(os.getpid(), signal.SIGTERM)


def test_a_signal_swallowed_while_a_figure_is_drawn_stops_the_report_at_the_next_figure(tmp_path, run_dirs,
                                                                                       monkeypatch, capsys):
    """The cause of the figures case's rare failure: a signal whose exception Python swallowed (it
    landed in a weakref callback or ``__del__`` while Matplotlib drew) was recorded but not acted
    on until the report had written every figure; the report now checks between figures."""
    import ucat_twin.report.figures as figs
    from ucat_twin.app.cli import main

    real = figs.figure_png
    drawn = []

    def draw(name, runs):
        png = real(name, runs)
        drawn.append(name)
        if len(drawn) == 2:
            obj = _SignalsInDel()
            del obj  # the handler's Terminated is raised inside __del__ and swallowed
        return png

    monkeypatch.setattr(figs, "figure_png", draw)
    out = tmp_path / "out"
    assert main(["report", *map(str, run_dirs), "--out", str(out)]) == 128 + signal.SIGTERM
    assert capsys.readouterr().err.strip().splitlines()[-1] == f"terminated by signal {int(signal.SIGTERM)}"
    names = figure_names(load_runs(run_dirs))
    assert sorted(f.name for f in out.iterdir()) == sorted(names[:2])  # stopped before the third figure
    assert not list(out.glob(TEMPORARY))
