"""The campaign driver: the samples still missing from the store, sent to Dask in chunks.

One code path: a ``distributed.Client``, either on an embedded ``LocalCluster`` (default: one
worker process per core, ``processes=True``, ``threads_per_worker=1``) or on an existing
scheduler (``scheduler="tcp://host:8786"``, e.g. a lab cluster or a SLURM allocation through
dask-jobqueue; its workers need ucat_twin installed). A task is a chunk of samples, of one plant
where possible (:func:`plan_chunks`), run by :func:`ucat_twin.campaign.runner.run_samples` as
lockstep batches; each finished chunk is written to the store in one transaction as it arrives,
so that an interrupted campaign keeps what it finished and a second run with the same output
folder runs only the missing samples. A chunk whose task fails (a worker lost more often than
Dask's retries allow, an exception outside the runner) is recorded as state ``error`` for each
of its samples, with the error text, and the campaign goes on.
"""

from __future__ import annotations

import contextlib
import logging
import math
import os
import sys
import time
from dataclasses import dataclass
from pathlib import Path

from ucat_twin.campaign.runner import BATCH_MAX, STATE_DONE, STATE_ERROR, code_version, run_samples, task_group
from ucat_twin.campaign.store import Store
from ucat_twin.core.constants import CONNECT_TIMEOUT_S
from ucat_twin.core.errors import ConfigError


@dataclass
class CampaignRun:
    """What one invocation of the driver did."""

    planned: int
    """samples in the design (after --samples)."""
    already_done: int
    ran: int
    """samples sent to the workers by this invocation."""
    done: int
    """of those, finished (state done; includes runs that diverged)."""
    errors: int
    simulated_s: float
    wall_s: float
    store: Path
    workers: int
    cpu_s: float = 0.0
    """CPU seconds the workers spent in the lockstep batches of this invocation (rows' cpu_s)."""

    @property
    def throughput(self) -> float:
        """simulated seconds per wall second of this invocation (the whole driver wall time)."""
        return self.simulated_s / self.wall_s if self.wall_s > 0 else float("nan")


CHUNKS_PER_WORKER = 16
"""Tasks per worker that :func:`default_chunk` aims at: Dask hands a chunk to whichever worker is
free, so the workers finish within about one chunk of each other (1/16 of a worker's share)."""


def default_chunk(n: int, workers: int) -> int:
    """Samples per task: about :data:`CHUNKS_PER_WORKER` tasks per worker (balance), at most one
    lockstep batch (runner.BATCH_MAX, 64 one-lap sims: about 20 s of one core, little lost with a
    lost worker, and a progress step). Larger batches would not pay: per sim, a lockstep batch
    steps at the same rate from 1 to 128 sims (measured here, 0.78-0.81 of the floor, a full lap);
    what a chunk of one plant saves is compiling its model and building its engine once."""
    return max(1, min(BATCH_MAX, math.ceil(n / max(1, CHUNKS_PER_WORKER * workers))))


def plan_chunks(tasks, size: int) -> list[list]:
    """The tasks in chunks of at most ``size``, samples of one engine group together
    (runner.task_group: one plant, control period and time step): the tasks sorted by group (in
    design order within one), whole groups packed into a chunk while they fit, a group larger than
    ``size`` split evenly, so that each chunk runs as few, large lockstep batches as possible."""
    by_group: dict[str, list] = {}
    for t in tasks:
        by_group.setdefault(task_group(t), []).append(t)
    chunks: list[list] = []
    cur: list = []
    for g in sorted(by_group):
        members = by_group[g]
        if len(members) > size:
            if cur:
                chunks.append(cur)
                cur = []
            n = math.ceil(len(members) / size)
            bounds = [round(b * len(members) / n) for b in range(n + 1)]
            chunks.extend(members[a:b] for a, b in zip(bounds, bounds[1:]))
            continue
        if cur and len(cur) + len(members) > size:
            chunks.append(cur)
            cur = []
        cur.extend(members)
    if cur:
        chunks.append(cur)
    return chunks


SCHEDULER_SCHEMES = ("tcp", "tls")
"""Address schemes of ``--scheduler`` (Dask's network protocols)."""


class SchedulerError(ConfigError):
    """A ``--scheduler`` that cannot be used: a malformed address, nothing listening, no Dask
    scheduler answering within the connect timeout (one line, exit 2, nothing written)."""


def check_scheduler_address(address: str) -> tuple[str, str, int]:
    """``scheme://host:port`` with a scheme of :data:`SCHEDULER_SCHEMES`, a host that resolves
    and a port in [1, 65535]: (scheme, host, port), or SchedulerError, before anything connects."""
    import socket
    from urllib.parse import urlsplit

    from ucat_twin.core.inputs import show

    allowed = f"{' or '.join(s + '://HOST:PORT' for s in SCHEDULER_SCHEMES)}, PORT in [1, 65535]"
    bad = f"--scheduler {show(address)}"
    if not isinstance(address, str) or not address.strip() or not address.isprintable():
        raise SchedulerError(f"{bad}: not an address (allowed {allowed})")
    try:
        parts = urlsplit(address)
        port = parts.port
    except ValueError as exc:  # a port that is not a number or out of range
        raise SchedulerError(f"{bad}: bad port ({exc}; allowed {allowed})") from None
    if parts.scheme not in SCHEDULER_SCHEMES:
        raise SchedulerError(f"{bad}: unknown scheme {show(parts.scheme or 'none')} (allowed {allowed})")
    if not parts.hostname:
        raise SchedulerError(f"{bad}: no host (allowed {allowed})")
    if port is None or not 1 <= port <= 65535:
        raise SchedulerError(f"{bad}: no port or port 0 (allowed {allowed})")
    if parts.path not in ("", "/") or parts.query or parts.fragment:
        raise SchedulerError(f"{bad}: an address has no path or query (allowed {allowed})")
    try:
        socket.getaddrinfo(parts.hostname, port, type=socket.SOCK_STREAM)
    except (OSError, UnicodeError) as exc:
        cause = getattr(exc, "strerror", None) or str(exc)
        raise SchedulerError(f"{bad}: host {parts.hostname!r} does not resolve ({cause})") from None
    return parts.scheme, parts.hostname, port


def _probe(address: str, host: str, port: int, timeout: float) -> None:
    """Is a Dask scheduler listening at host:port? A Dask listener writes its handshake first (an
    8-byte frame length, then the frames): read it within ``timeout`` seconds. Refused, silent
    or another protocol: SchedulerError (distributed's own client would wait far longer for a
    silent peer, or try to allocate the length a stranger's first bytes spell)."""
    import socket
    import struct

    def fail(why: str) -> SchedulerError:
        return SchedulerError(f"--scheduler {address!r}: no Dask scheduler answered within {timeout:g} s ({why}); "
                              "allowed the address of a running 'dask scheduler' (--connect-timeout sets the wait)")

    def recv_exact(sock, n: int) -> bytes:
        buf = b""
        while len(buf) < n:
            part = sock.recv(min(n - len(buf), 1 << 16))
            if not part:
                raise fail("the peer closed the connection: not a Dask scheduler")
            buf += part
        return buf

    deadline = time.monotonic() + timeout
    try:
        with socket.create_connection((host, port), timeout=timeout) as sock:
            sock.settimeout(max(0.05, deadline - time.monotonic()))
            (n,) = struct.unpack("<Q", recv_exact(sock, 8))
            if not 0 < n <= 1 << 20:
                raise fail("the peer answered, but not as a Dask scheduler does")
            sock.settimeout(max(0.05, deadline - time.monotonic()))
            recv_exact(sock, n)
    except SchedulerError:
        raise
    except socket.timeout:
        raise fail("the peer sent nothing: not a Dask scheduler, or a stuck one") from None
    except ConnectionRefusedError:
        raise fail("connection refused: nothing listens there") from None
    except OSError as exc:
        raise fail(exc.strerror or str(exc)) from None


def connect_scheduler(address: str, timeout: float = CONNECT_TIMEOUT_S):
    """A distributed.Client on the scheduler at ``address`` within ``timeout`` seconds; every
    failure (refused, nothing answering, a peer that is not a Dask scheduler) is SchedulerError."""
    import threading

    from distributed import Client

    scheme, host, port = check_scheduler_address(address)
    if scheme == "tcp":
        _probe(address, host, port, timeout)
    box: dict = {}

    def connect():
        try:
            box["client"] = Client(address, timeout=timeout)
        except BaseException as exc:  # (reported below)
            box["error"] = exc

    th = threading.Thread(target=connect, name="ucat-twin-connect", daemon=True)
    th.start()
    th.join(timeout + 5.0)  # distributed's own timeout, and a margin: never longer
    if "client" in box:
        return box["client"]
    exc = box.get("error")
    cause = "no answer" if exc is None else " ".join(f"{type(exc).__name__}: {exc}".split())[:300]
    raise SchedulerError(f"--scheduler {address!r}: no Dask scheduler answered within {timeout:g} s ({cause}); "
                         "allowed the address of a running 'dask scheduler' (--connect-timeout sets the wait)")


def _quiet_dask() -> None:
    for name in ("distributed", "distributed.worker", "distributed.scheduler", "distributed.nanny",
                 "distributed.core", "distributed.comm", "distributed.client"):
        logging.getLogger(name).setLevel(logging.CRITICAL)


@contextlib.contextmanager
def open_client(workers: int | None = None, scheduler: str | None = None, client=None,
                connect_timeout: float = CONNECT_TIMEOUT_S):
    """A distributed.Client on a new LocalCluster (``workers`` processes, default one per core)
    or on the scheduler at ``scheduler`` (``client``: one already connected to it). Yields
    (client, number of workers, description). An interrupt (SIGTERM, Ctrl-C) closes the client
    and the cluster with short timeouts, so the command ends within seconds."""
    from distributed import Client, LocalCluster

    _quiet_dask()
    if scheduler is not None:
        client = client if client is not None else connect_scheduler(scheduler, connect_timeout)
        try:
            n = len(client.scheduler_info().get("workers", {}))
            yield client, max(1, n), f"scheduler {scheduler} ({n} workers)"
        finally:
            with contextlib.suppress(Exception):
                client.close(timeout=2)
        return
    n = workers if workers else (len(os.sched_getaffinity(0)) if hasattr(os, "sched_getaffinity")
                                 else (os.cpu_count() or 1))
    cluster = LocalCluster(n_workers=n, processes=True, threads_per_worker=1, dashboard_address=":0",
                           silence_logs=logging.CRITICAL)
    interrupted = True
    try:
        client = Client(cluster)
        try:
            yield client, n, f"LocalCluster ({n} worker processes)"
            interrupted = False
        finally:
            if interrupted:  # the workers first: a busy one does not answer until its batch ends
                _kill_workers(cluster)
            with contextlib.suppress(Exception):
                client.close(timeout=2)
    finally:
        if interrupted:
            _kill_workers(cluster)
        with contextlib.suppress(Exception):
            cluster.close(timeout=5)


def _kill_workers(cluster) -> None:
    """SIGKILL the LocalCluster's worker processes (after an interrupt: a worker inside a compiled
    kernel does not answer a close until its batch ends, which can take a minute)."""
    procs = []
    for w in list(getattr(cluster, "workers", {}).values()):
        proc = getattr(getattr(w, "process", None), "process", None)  # Nanny -> WorkerProcess -> AsyncProcess
        pid = getattr(proc, "pid", None)
        if pid:
            procs.append(pid)
    import signal

    for pid in procs:
        with contextlib.suppress(OSError):
            os.kill(pid, signal.SIGKILL)


def run_campaign(campaign, out: Path, *, samples: int | None = None, workers: int | None = None,
                 scheduler: str | None = None, chunk: int | None = None, progress: bool | None = None,
                 log=None, connect_timeout: float = CONNECT_TIMEOUT_S) -> CampaignRun:
    """Run the samples of ``campaign`` that ``out``'s store does not hold yet (see module doc).
    A ``scheduler`` is checked and connected to before the store is touched: a bad one writes
    nothing."""
    from tqdm import tqdm

    log = sys.stderr if log is None else log
    tasks = campaign.tasks(samples)  # validated before the store is touched
    t0 = time.perf_counter()
    client = connect_scheduler(scheduler, connect_timeout) if scheduler is not None else None
    try:
        store = Store.open(Path(out), campaign)
    except BaseException:
        if client is not None:
            with contextlib.suppress(Exception):
                client.close(timeout=2)
        raise
    try:
        done = store.done_keys()
        missing = [t for t in tasks if t.key not in done]
        run = CampaignRun(planned=len(tasks), already_done=len(tasks) - len(missing), ran=0, done=0, errors=0,
                          simulated_s=0.0, wall_s=0.0, store=store.path, workers=0)
        if not missing:
            if client is not None:
                with contextlib.suppress(Exception):
                    client.close(timeout=2)
            run.wall_s = time.perf_counter() - t0
            return run
        with open_client(workers, scheduler, client=client,
                         connect_timeout=connect_timeout) as (client, n_workers, where):
            run.workers = n_workers
            store.begin_invocation(code_version(), len(missing), where)
            size = chunk or default_chunk(len(missing), n_workers)
            chunks = plan_chunks(missing, size)
            from distributed import as_completed

            futures = client.map(run_samples, chunks, pure=False)
            by_future = dict(zip((f.key for f in futures), chunks))
            bar = tqdm(total=len(missing), unit="sample", desc=campaign.name, disable=None if progress is None else not progress,  # None: only on a terminal
                       file=log, dynamic_ncols=True, smoothing=0.1)
            try:
                for fut in as_completed(futures):
                    part = by_future[fut.key]
                    try:
                        rows = fut.result()
                    except Exception as exc:  # the chunk's task failed as a whole
                        text = " ".join(f"{type(exc).__name__}: {exc}".split())[:2000]
                        rows = [{"key": t.key, "index": t.index, "state": STATE_ERROR, "metrics": None,
                                 "error": text, "simulated_s": 0.0, "wall_s": None, "code_version": None}
                                for t in part]
                    store.write(part, rows, campaign.file_hash)
                    fut.release()
                    run.ran += len(rows)
                    run.done += sum(r["state"] == STATE_DONE for r in rows)
                    run.errors += sum(r["state"] == STATE_ERROR for r in rows)
                    run.simulated_s += sum(r.get("simulated_s") or 0.0 for r in rows)
                    run.cpu_s += sum(r.get("cpu_s") or 0.0 for r in rows)
                    elapsed = time.perf_counter() - t0
                    bar.set_postfix_str(f"{run.simulated_s / elapsed:.0f} sim s/wall s, {run.errors} errors",
                                        refresh=False)
                    bar.update(len(rows))
            except BaseException:
                with contextlib.suppress(Exception):
                    client.cancel(futures, force=True)
                raise
            finally:
                bar.close()
                run.wall_s = time.perf_counter() - t0
                with contextlib.suppress(Exception):
                    store.end_invocation(n_workers, run.ran, run.simulated_s, run.wall_s)
        run.wall_s = time.perf_counter() - t0
        return run
    finally:
        store.close()


__all__ = ["CHUNKS_PER_WORKER", "CampaignRun", "SCHEDULER_SCHEMES", "SchedulerError", "check_scheduler_address",
           "connect_scheduler", "default_chunk", "open_client", "plan_chunks", "run_campaign"]
