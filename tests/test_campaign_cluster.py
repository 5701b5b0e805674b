"""Campaign clusters: ``--scheduler`` checked before anything is written, a short connect timeout,
a non-Dask peer in one line, a real ``dask scheduler`` and ``dask worker`` started as separate
processes, and SIGTERM ending a campaign within seconds whatever its workers are doing.
"""
from __future__ import annotations

import contextlib
import os
import signal
import socket
import sqlite3
import subprocess
import sys
import textwrap
import threading
import time
from pathlib import Path

import pytest

from ucat_twin.app.cli import main
from ucat_twin.campaign.store import DB_FILE, Store

REPO = Path(__file__).resolve().parents[1]
BIN = Path(sys.executable).parent
ENV = dict(os.environ, PYTHONPATH=str(REPO) + os.pathsep + os.environ.get("PYTHONPATH", ""))


def _campaign(tmp_path: Path, duration: float = 0.5, seeds=(1, 2)) -> Path:
    p = tmp_path / "c.toml"
    p.write_text(textwrap.dedent(f"""
        base = ["nominal_smc"]
        duration = {duration}
        [axes.seed]
        values = {list(seeds)}
        """))
    return p


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def _one_line(err: str) -> str:
    lines = [ln for ln in err.splitlines() if ln.strip()]
    assert len(lines) == 1, err
    assert "Traceback" not in err
    return lines[0]


@pytest.mark.parametrize("address, says", [
    ("tcp://127.0.0.1:99999", "bad port"),
    ("tcp://127.0.0.1:0", "no port or port 0"),
    ("tcp://127.0.0.1", "no port"),
    ("gopher://127.0.0.1:8786", "unknown scheme 'gopher'"),
    ("127.0.0.1:8786", "unknown scheme"),
    ("tcp://:8786", "no host"),
    ("tcp://no-such-host.invalid:8786", "does not resolve"),
    ("tcp://127.0.0.1:8786/path", "no path or query"),
    ("tcp://127.0.0.1:8786\x1b[2J", "not an address"),
])
def test_a_malformed_scheduler_address_is_one_line_exit_2_and_nothing_written(tmp_path, capsys, address, says):
    out = tmp_path / "out"
    assert main(["campaign", str(_campaign(tmp_path)), "--out", str(out), "--scheduler", address]) == 2
    line = _one_line(capsys.readouterr().err)
    assert line.startswith("error: --scheduler ") and says in line and line.isprintable(), line
    assert not out.exists()


def test_a_refused_port_fails_within_the_connect_timeout_and_writes_nothing(tmp_path, capsys):
    out = tmp_path / "out"
    addr = f"tcp://127.0.0.1:{_free_port()}"  # nothing listens there
    rc = main(["campaign", str(_campaign(tmp_path)), "--out", str(out), "--scheduler", addr,
               "--connect-timeout", "1"])
    assert rc == 2
    line = _one_line(capsys.readouterr().err)
    assert f"--scheduler '{addr}': no Dask scheduler answered within 1 s" in line
    assert not out.exists()


@pytest.mark.parametrize("answer", [b"", b"HTTP/1.1 200 OK\r\nContent-Length: 0\r\n\r\n", b"\xff" * 64])
def test_a_listener_that_is_not_dask_is_one_line(tmp_path, capsys, answer):
    srv = socket.socket()
    srv.bind(("127.0.0.1", 0))
    srv.listen(8)
    srv.settimeout(0.2)
    stop = threading.Event()
    conns = []

    def serve():
        while not stop.is_set():
            try:
                c, _ = srv.accept()
            except OSError:
                continue
            conns.append(c)
            with contextlib.suppress(OSError):
                c.sendall(answer)

    th = threading.Thread(target=serve, daemon=True)
    th.start()
    out = tmp_path / "out"
    try:
        rc = main(["campaign", str(_campaign(tmp_path)), "--out", str(out), "--scheduler",
                   f"tcp://127.0.0.1:{srv.getsockname()[1]}", "--connect-timeout", "2"])
    finally:
        stop.set()
        th.join(5)
        for c in conns:
            c.close()
        srv.close()
    assert rc == 2
    assert "no Dask scheduler answered within 2 s" in _one_line(capsys.readouterr().err)
    assert not out.exists()


def _kill_group(proc: subprocess.Popen) -> None:
    with contextlib.suppress(ProcessLookupError):
        os.killpg(proc.pid, signal.SIGKILL)
    with contextlib.suppress(subprocess.TimeoutExpired):
        proc.wait(timeout=30)


def test_a_campaign_runs_on_a_real_dask_scheduler_and_worker_started_as_processes(tmp_path, capsys):
    port = _free_port()
    addr = f"tcp://127.0.0.1:{port}"
    log = open(tmp_path / "dask.log", "wb")
    sched = subprocess.Popen([str(BIN / "dask"), "scheduler", "--host", "127.0.0.1", "--port", str(port),
                              "--no-dashboard"], env=ENV, stdout=log, stderr=log, start_new_session=True)
    worker = None
    try:
        worker = subprocess.Popen([str(BIN / "dask"), "worker", addr, "--nworkers", "1", "--nthreads", "1",
                                   "--no-dashboard", "--no-nanny"], env=ENV, stdout=log, stderr=log,
                                  start_new_session=True)
        from distributed import Client

        deadline = time.monotonic() + 120
        while True:  # the scheduler is up and has its worker
            try:
                with Client(addr, timeout=2, set_as_default=False) as c:
                    c.wait_for_workers(1, timeout=max(1.0, deadline - time.monotonic()))
                break
            except OSError:
                if time.monotonic() > deadline:
                    raise
                time.sleep(0.5)
        out = tmp_path / "out"
        rc = main(["campaign", str(_campaign(tmp_path)), "--out", str(out), "--scheduler", addr])
        captured = capsys.readouterr()
        assert rc == 0, captured.err
        assert "2 done" in captured.out and f"scheduler {addr} (1 workers)" in Store.read(out).invocations()[0]["cluster"]
        st = Store.read(out)
        try:
            rows = st.rows()
        finally:
            st.close()
        assert sorted(r["state"] for r in rows) == ["done", "done"] and all(r["metrics"]["complete"] for r in rows)
    finally:
        for p in (worker, sched):
            if p is not None:
                _kill_group(p)
        log.close()


def _group_alive(pgid: int) -> bool:
    try:
        os.killpg(pgid, 0)
        return True
    except ProcessLookupError:
        return False


def test_sigterm_ends_a_running_campaign_within_seconds(tmp_path):
    """Workers inside long lockstep batches (600 s runs, minutes each) do not answer a close: the driver kills them."""
    path = _campaign(tmp_path, duration=600.0, seeds=(1, 2, 3, 4))
    out = tmp_path / "out"

    def default_sigint():
        signal.signal(signal.SIGINT, signal.SIG_DFL)

    proc = subprocess.Popen([sys.executable, "-m", "ucat_twin", "campaign", str(path), "--out", str(out),
                             "--workers", "2"], env=ENV, start_new_session=True, preexec_fn=default_sigint,
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE)
    try:
        deadline = time.monotonic() + 180
        started = False
        while time.monotonic() < deadline and proc.poll() is None and not started:
            time.sleep(0.5)
            if (out / DB_FILE).exists():
                with contextlib.suppress(sqlite3.Error):
                    with sqlite3.connect(f"file:{out / DB_FILE}?mode=ro", uri=True, timeout=1) as c:
                        started = c.execute("SELECT COUNT(*) FROM invocations").fetchone()[0] > 0
                    c.close()
        assert started, "the campaign did not start its cluster in time"
        time.sleep(3.0)  # the workers are inside their batches now
        t0 = time.monotonic()
        proc.send_signal(signal.SIGTERM)
        _, err = proc.communicate(timeout=60)
        took = time.monotonic() - t0
    finally:
        if proc.poll() is None:
            os.killpg(proc.pid, signal.SIGKILL)
            proc.wait(timeout=30)
    assert proc.returncode == 128 + signal.SIGTERM, err
    assert took < 30.0, f"SIGTERM took {took:.1f} s"
    assert _one_line(err.decode()) == f"terminated by signal {signal.SIGTERM}"
    deadline = time.monotonic() + 10
    while _group_alive(proc.pid) and time.monotonic() < deadline:
        time.sleep(0.2)
    assert not _group_alive(proc.pid), "worker processes outlived the campaign"
