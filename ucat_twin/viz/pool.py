"""Many renders in parallel: :func:`render_many` runs each scenario in its own process ('spawn'),
at most ``processes`` at once, with one progress bar over all their control ticks.

Process life:

* The parent chooses the OpenGL backend for its workers (``MUJOCO_GL`` as the user set it, else
  ``egl``) and ``LP_NUM_THREADS`` (the user's, else 1: one worker per core, so Mesa's llvmpipe
  needs no threads of its own), and each worker sets both before it imports MuJoCo.
* A worker dies with its parent: ``PR_SET_PDEATHSIG`` = SIGTERM on Linux
  (:func:`ucat_twin.viz.lifetime.die_with_parent`) and, everywhere, a watchdog thread on the
  parent's process sentinel (the pipe that closes when the parent dies) that sends the worker
  SIGTERM. Its ffmpeg dies with it (:mod:`ucat_twin.viz.video`). A worker stopped so deletes its
  temporary MP4 and writes no run folder; a SIGKILLed parent leaves no process and no file.
* SIGTERM/SIGHUP/SIGINT in a worker (or its parent's death) make it leave at once, from wherever
  it was (:func:`ucat_twin.viz.lifetime.exit_now`, no Python unwinding that a finaliser could
  swallow): its ffmpeg killed and reaped, then its temporary MP4 deleted. A stop waits for the
  end of a critical section (lifetime.critical_section): while ffmpeg starts and is registered,
  while the temporary file is created and announced, while the run folder is written (whole).
* Ctrl-C, SIGTERM or SIGHUP to the parent stops every worker (SIGTERM, then SIGKILL after
  STOP_TIMEOUT s) and re-raises; a worker that had to be killed has its temporary MP4 deleted by
  the parent (the worker reports its name when it creates it).
"""

from __future__ import annotations

import multiprocessing as mp
import os
import signal
import sys
import threading
from pathlib import Path
from typing import Any, Sequence

from ucat_twin.core import signals
from ucat_twin.core.errors import ConfigError, UcatError
from ucat_twin.viz.gl import OFFSCREEN_BACKEND
from ucat_twin.viz.lifetime import critical_section, die_with_parent, disown_file, own_file, stop_handler
from ucat_twin.viz.options import RenderOptions

__all__ = ["render_many", "worker_environment", "STOP_TIMEOUT"]

STOP_TIMEOUT = 15.0
"""s a stopped worker is given to clean up before it is killed."""

_STOP_SIGNALS = tuple(getattr(signal, n) for n in ("SIGTERM", "SIGHUP", "SIGINT") if hasattr(signal, n))


def worker_environment() -> dict[str, str]:
    """The variables a render worker sets before importing MuJoCo: the GL backend (the user's
    ``MUJOCO_GL``, else egl) and Mesa's llvmpipe threads (the user's ``LP_NUM_THREADS``, else 1)."""
    return {"MUJOCO_GL": os.environ.get("MUJOCO_GL") or OFFSCREEN_BACKEND,
            "LP_NUM_THREADS": os.environ.get("LP_NUM_THREADS") or "1"}


# ---------------------------------------------------------------------------- the worker
def _watch_parent(sentinel) -> None:  # pragma: no cover - runs in the worker
    """Watchdog thread: when the parent's sentinel becomes ready (the parent died), stop."""
    from multiprocessing.connection import wait

    wait([sentinel])
    os.kill(os.getpid(), signal.SIGTERM)


class _Channel:
    """The worker's end of its own pipe to the parent. One pipe per worker, written by the
    worker's main thread only: no lock shared between processes and no feeder thread, so a worker
    that leaves at once (or is killed) can never leave a lock held that another worker waits on."""

    def __init__(self, conn):
        self.conn = conn

    def put(self, msg) -> None:
        try:
            self.conn.send(msg)
        except (BrokenPipeError, EOFError, OSError):  # the parent is gone: the watchdog stops us
            pass


class _QueueProgress:
    """A tqdm-like ``update`` that forwards tick counts to the parent in batches."""

    def __init__(self, q, index: int, batch: int = 50):
        self.q, self.index, self.batch, self.pending = q, index, batch, 0

    def update(self, n: int = 1) -> None:
        self.pending += n
        if self.pending >= self.batch:
            self.flush()

    def flush(self) -> None:
        if self.pending:
            self.q.put(("tick", self.index, self.pending))
            self.pending = 0


def _child(index: int, parent_pid: int, env: dict, scenario, video: str, options: RenderOptions,
           runs_dir: str | None, conn) -> None:  # pragma: no cover - runs in the worker (tested end to end)
    """One render in a worker process; sends ("temp", index, path) when its temporary MP4 exists
    and ("done", index, dict) at the end, on its own pipe ``conn``."""
    # leave at once (lifetime.exit_now) on every stop signal, even one the parent ignored
    signals.install({sig: stop_handler for sig in _STOP_SIGNALS}, keep_ignored=False)
    die_with_parent(parent_pid, signal.SIGTERM)
    parent = mp.parent_process()
    if parent is not None:
        threading.Thread(target=_watch_parent, args=(parent.sentinel,), name="parent-watchdog", daemon=True).start()
    os.environ.update(env)  # before MuJoCo is imported in this process (the GL backend is chosen then)
    q = _Channel(conn)
    progress = _QueueProgress(q, index)
    out: dict[str, Any] = {"ok": False, "video": str(video), "metrics": {}}
    temps: list[str] = []

    def on_temp(path) -> None:
        own_file(path)  # exit_now deletes it
        temps.append(str(path))
        q.put(("temp", index, str(path)))

    try:
        from ucat_twin.viz.video import render_scenario

        res = render_scenario(scenario, video, options, progress=progress, on_temp=on_temp)
        for t in temps:
            disown_file(t)  # renamed into place
        progress.flush()
        if runs_dir is not None:
            from ucat_twin.sim.runfolder import write_run

            with critical_section():  # the run folder is written whole (a stop waits for it)
                write_run(res.run, Path(runs_dir) / scenario.name)
        out.update(metrics=res.run.metrics, frames=res.frames, render_seconds=res.render_seconds,
                   encode_seconds=res.encode_seconds, wall_seconds=res.wall_seconds, ok=res.ok)
        if not res.ok:
            out["error"] = f"simulation failed: {res.run.error}"
    except (UcatError, ValueError, OSError, RuntimeError) as err:
        out["error"] = f"{type(err).__name__}: {err}"
    q.put(("done", index, out))


# ---------------------------------------------------------------------------- the parent
def _usable_cpus() -> int:
    try:
        return len(os.sched_getaffinity(0)) or 1
    except (AttributeError, OSError):  # pragma: no cover - not Linux
        return os.cpu_count() or 1


def render_many(scenarios: Sequence, targets: Sequence[str | os.PathLike], options: RenderOptions | None = None,
                *, runs_dir: str | os.PathLike | None = None, processes: int | None = None,
                progress: bool | None = None) -> list[dict]:
    """Render each scenario to its target MP4, one process per scenario ('spawn' context), at most
    ``processes`` at once (default: the CPUs this process may use), with ONE tqdm progress bar over
    all the control ticks of the job. Each worker also writes ``runs_dir/NAME/metrics.json`` and
    ``log.csv`` (:func:`ucat_twin.sim.runfolder.write_run`) when ``runs_dir`` is given.

    Returns one dict per scenario, in order: ``ok`` (bool), ``video`` (str), ``metrics`` (dict),
    ``error`` (str, when not ok), plus ``frames``, ``render_seconds``, ``encode_seconds``,
    ``wall_seconds`` when the worker finished. A simulation failure (PhysicsError) gives ok False
    with the run's log and metrics (complete False) still written. Ctrl-C, SIGTERM or SIGHUP stops
    every worker (each deletes its temporary MP4) and re-raises (KeyboardInterrupt, or what the
    signal handler in force raises, e.g. the CLI's Terminated).
    ``progress``: None = a bar when stderr is a terminal (tqdm's ``disable=None``), True/False forces.
    """
    scenarios = list(scenarios)
    targets = [Path(t) for t in targets]
    if len(targets) != len(scenarios):
        raise ConfigError(f"targets: got {len(targets)} paths for {len(scenarios)} scenarios; one per scenario")
    if not scenarios:
        return []
    opts = options or RenderOptions()
    resolved = [opts.resolve(sc) for sc in scenarios]  # bad options fail here, before any process
    if processes is None or processes == 0:
        processes = _usable_cpus()
    if not isinstance(processes, int) or processes < 1:
        raise ConfigError(f"processes = {processes!r} is not allowed; it must be an integer >= 1")
    processes = min(processes, len(scenarios))
    return _RenderJob(scenarios, targets, resolved, processes, None if runs_dir is None else str(runs_dir),
                      progress).run()


class _RenderJob:
    """The parent's side of one :func:`render_many`: the workers, their pipes and temporary files,
    the progress bar, and the stop signals (module docstring)."""

    def __init__(self, scenarios: list, targets: list[Path], resolved: list, processes: int, runs: str | None,
                 progress: bool | None):
        from tqdm import tqdm

        self.scenarios, self.targets, self.resolved, self.processes, self.runs = (
            scenarios, targets, resolved, processes, runs)
        self.env = worker_environment()
        self.ctx = mp.get_context("spawn")
        self.results: list[dict | None] = [None] * len(scenarios)
        self.temps: dict[int, list[str]] = {}
        self.running: dict[int, Any] = {}
        self.conns: dict[int, Any] = {}  # index -> the parent's (reading) end of that worker's pipe
        self.pending = list(range(len(scenarios)))
        total = sum(int(sc.n_ticks) for sc in scenarios)
        disable = None if progress is None else (not progress)
        self.bar = tqdm(total=total, desc=f"render {len(scenarios)} scenario{'s' * (len(scenarios) > 1)}",
                        unit="tick", file=sys.stderr, disable=disable, dynamic_ncols=True)
        # A stop signal to the parent: remember it, then do what the handler in force does (the
        # CLI's raises Terminated, Python's SIGINT handler KeyboardInterrupt); should that exception
        # be lost (a signal inside a finaliser prints "Exception ignored" and goes on), the loop
        # raises it again at its next turn.
        self.stopped: list[int] = []
        self.previous: dict[int, Any] = {}  # signal -> the handler in force before (signals.install)

    # -- messages from the workers -------------------------------------------------------------
    def handle(self, msg) -> None:
        kind, i, payload = msg
        if kind == "tick":
            self.bar.update(payload)
        elif kind == "temp":
            self.temps.setdefault(i, []).append(payload)
        elif kind == "done":
            self.results[i] = payload

    def drain(self, timeout: float) -> None:
        from multiprocessing.connection import wait

        if not self.conns:
            return
        for c in wait(list(self.conns.values()), timeout=timeout):
            i = next(k for k, v in self.conns.items() if v is c)
            try:
                while c.poll():
                    self.handle(c.recv())
            except (EOFError, OSError):  # the worker ended (its end of the pipe is closed)
                c.close()
                del self.conns[i]

    def remove_temps(self, i: int) -> None:
        for t in self.temps.pop(i, ()):
            try:
                os.unlink(t)
            except FileNotFoundError:
                pass
            except OSError:  # pragma: no cover - nothing more can be done
                pass

    # -- stop signals --------------------------------------------------------------------------
    def on_signal(self, signum, frame):
        self.stopped.append(signum)
        prev = self.previous.get(signum)
        if callable(prev):
            prev(signum, frame)
        raise KeyboardInterrupt(f"signal {signum}")

    def reraise(self) -> None:
        signum = self.stopped[-1]
        prev = self.previous.get(signum)
        if callable(prev):
            prev(signum, None)
        raise KeyboardInterrupt(f"signal {signum}")

    def install_signals(self) -> None:
        # (main thread only; a signal ignored on purpose, or handled outside Python, is left alone)
        self.previous = signals.install({sig: self.on_signal for sig in _STOP_SIGNALS})

    # -- the workers ---------------------------------------------------------------------------
    def start(self, i: int) -> None:
        reader, writer = self.ctx.Pipe(duplex=False)
        sc = self.scenarios[i]
        p = self.ctx.Process(target=_child, name=f"ucat-render-{sc.name}",
                             args=(i, os.getpid(), self.env, sc, str(self.targets[i]), self.resolved[i], self.runs,
                                   writer))
        self.conns[i] = reader
        try:
            p.start()
        finally:
            writer.close()  # the worker holds the only writing end: EOF when it ends
        self.running[i] = p

    def reap(self, i: int, p) -> None:
        """A worker that reported or ended: joined, its result (or its exit code) recorded."""
        results = self.results
        p.join(timeout=30 if results[i] is not None else 1)
        if results[i] is None:
            self.drain(0.5)
        if i in self.conns:
            self.drain(0.0)
        if results[i] is None:
            results[i] = {"ok": False, "video": str(self.targets[i]), "metrics": {},
                          "error": f"render process for {self.scenarios[i].name} exited with code {p.exitcode}"}
        if p.exitcode != 0:
            self.remove_temps(i)
        self.temps.pop(i, None)
        c = self.conns.pop(i, None)
        if c is not None:
            c.close()
        del self.running[i]

    def stop_all(self) -> None:
        """Stop every running worker (SIGTERM, then SIGKILL) and delete what they left."""
        # a second signal must not cut the clean-up short (run() restores self.previous after)
        signals.install({sig: lambda signum, frame: self.stopped.append(signum) for sig in self.previous})
        for p in self.running.values():
            if p.is_alive():
                p.terminate()  # SIGTERM: the worker leaves at once, its ffmpeg and temporary MP4 gone
        for i, p in self.running.items():
            p.join(timeout=STOP_TIMEOUT)
            if p.is_alive():
                p.kill()
                p.join(timeout=5)
        try:
            self.drain(0.0)
        except BaseException:  # noqa: BLE001 - a broken pipe must not hide the interrupt
            pass
        for i in list(self.running):
            self.remove_temps(i)  # only a killed worker can have left one

    def run(self) -> list[dict]:
        self.install_signals()
        try:
            while self.pending or self.running:
                if self.stopped:
                    self.reraise()
                while self.pending and len(self.running) < self.processes:
                    self.start(self.pending.pop(0))
                self.drain(0.2)
                for i, p in list(self.running.items()):
                    if self.results[i] is not None or not p.is_alive():
                        self.reap(i, p)
            self.drain(0.0)
        except BaseException:
            self.stop_all()
            raise
        finally:
            try:
                signals.restore(self.previous)
            finally:
                self.bar.close()
                for c in self.conns.values():
                    c.close()
        return [r if r is not None else {"ok": False, "video": str(t), "metrics": {}, "error": "not rendered"}
                for r, t in zip(self.results, self.targets)]
