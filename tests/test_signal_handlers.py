"""Signal handlers are installed and restored in one place (ucat_twin.core.signals): the render
pool's parent, its workers and the atomic writer's hold all go through it, and each puts back
exactly the handlers it found (a signal ignored on purpose, as under nohup, stays ignored)."""
from __future__ import annotations

import ast
import os
import signal
from pathlib import Path
from types import SimpleNamespace

import pytest

import ucat_twin
from ucat_twin.core import signals
from ucat_twin.core.io import signals_held

PACKAGE = Path(ucat_twin.__file__).resolve().parent


def _sets_a_handler(node: ast.AST) -> bool:
    """``signal.signal(...)`` or ``signal(...)`` imported from the signal module."""
    if not isinstance(node, ast.Call):
        return False
    f = node.func
    return (isinstance(f, ast.Attribute) and f.attr == "signal" and isinstance(f.value, ast.Name)
            and f.value.id == "signal")


def test_only_core_signals_calls_signal_signal():
    where = []
    for path in sorted(PACKAGE.rglob("*.py")):
        text = path.read_text(encoding="utf-8")
        if "signal" not in text:  # (no call to look for: skip the parse)
            continue
        tree = ast.parse(text, filename=str(path))
        imports_bare = any(isinstance(n, ast.ImportFrom) and n.module == "signal"
                           and any(a.name == "signal" for a in n.names) for n in ast.walk(tree))
        for n in ast.walk(tree):
            if _sets_a_handler(n) or (imports_bare and isinstance(n, ast.Call) and isinstance(n.func, ast.Name)
                                      and n.func.id == "signal"):
                where.append(f"{path.relative_to(PACKAGE).as_posix()}:{n.lineno}")
    assert where and all(w.startswith("core/signals.py:") for w in where), where


@pytest.fixture
def handlers():
    """A custom SIGTERM handler, SIGHUP ignored (as under nohup), Python's SIGINT handler; all
    three put back after the test."""
    def custom(signum, frame):  # pragma: no cover - never called
        raise AssertionError("not expected")

    saved = {s: signal.getsignal(s) for s in (signal.SIGTERM, signal.SIGHUP, signal.SIGINT)}
    signal.signal(signal.SIGTERM, custom)
    signal.signal(signal.SIGHUP, signal.SIG_IGN)
    signal.signal(signal.SIGINT, signal.default_int_handler)
    yield {s: signal.getsignal(s) for s in saved}
    for s, h in saved.items():
        signal.signal(s, h)


def test_the_render_parent_installs_its_stop_handler_and_restores_the_previous_ones(handlers):
    from ucat_twin.viz.pool import _RenderJob

    job = _RenderJob([SimpleNamespace(name="x", n_ticks=1)], [Path("x.mp4")], [None], 1, None, False)
    seen = {}

    def start(i):  # the first worker start: record the handlers in force, then fail
        seen.update({s: signal.getsignal(s) for s in handlers})
        raise RuntimeError("no worker in this test")

    job.start = start
    with pytest.raises(RuntimeError, match="no worker"):
        job.run()
    # while the job ran: its handler for SIGTERM and SIGINT, SIGHUP still ignored
    assert seen[signal.SIGTERM] == job.on_signal and seen[signal.SIGINT] == job.on_signal
    assert seen[signal.SIGHUP] is signal.SIG_IGN
    assert job.previous == {signal.SIGTERM: handlers[signal.SIGTERM], signal.SIGINT: handlers[signal.SIGINT]}
    # after it (stop_all's clean-up handler included): exactly the handlers that were there before
    assert {s: signal.getsignal(s) for s in handlers} == handlers


def test_a_signal_to_the_render_parent_goes_to_the_previous_handler_and_stops_the_job(handlers):
    from ucat_twin.viz.pool import _RenderJob

    got = []
    signal.signal(signal.SIGTERM, lambda signum, frame: got.append(signum))
    before = {s: signal.getsignal(s) for s in handlers}
    job = _RenderJob([SimpleNamespace(name="x", n_ticks=1)], [Path("x.mp4")], [None], 1, None, False)
    job.start = lambda i: os.kill(os.getpid(), signal.SIGTERM)
    with pytest.raises(KeyboardInterrupt, match=f"signal {int(signal.SIGTERM)}"):
        job.run()
    assert got == [signal.SIGTERM] and job.stopped == [signal.SIGTERM]
    assert {s: signal.getsignal(s) for s in handlers} == before


def test_signals_held_hands_a_held_signal_on_after_the_block_and_keeps_an_ignored_one_ignored(handlers):
    got = []
    signal.signal(signal.SIGTERM, lambda signum, frame: got.append(signum))
    before = {s: signal.getsignal(s) for s in handlers}
    with signals_held():
        os.kill(os.getpid(), signal.SIGTERM)
        os.kill(os.getpid(), signal.SIGHUP)  # ignored outside the block: dropped
        assert got == []  # held back inside
        assert all(signal.getsignal(s) != before[s] for s in handlers)  # all three held
    assert got == [signal.SIGTERM]
    assert {s: signal.getsignal(s) for s in handlers} == before


def test_install_keeps_an_ignored_signal_unless_told_and_restore_puts_back_what_it_replaced(handlers):
    def h(signum, frame):  # pragma: no cover - never called
        pass

    prev = signals.install({signal.SIGTERM: h, signal.SIGHUP: h})
    assert prev == {signal.SIGTERM: handlers[signal.SIGTERM]}
    assert signal.getsignal(signal.SIGHUP) is signal.SIG_IGN and signal.getsignal(signal.SIGTERM) is h
    signals.restore(prev)
    prev = signals.install({signal.SIGHUP: h}, keep_ignored=False)  # a render worker's choice
    assert prev == {signal.SIGHUP: signal.SIG_IGN} and signal.getsignal(signal.SIGHUP) is h
    signals.restore(prev)
    assert {s: signal.getsignal(s) for s in handlers} == handlers
