"""The campaign store: one SQLite database (standard library) per campaign output folder.

``OUT/campaign.sqlite`` holds:

- ``meta``: the store's identity: the campaign's name, its source file (resolved when it was
  written), the digest of its parsed content (``file_hash``) and of its resolved design
  (``design_hash``: the content and every base scenario's full resolved scenario), the design as
  JSON (``design_json``: the bases' scenarios, the axes, the sampling), the schema version;
- ``invocations``: one row per time the driver ran (start time, code version, samples planned);
- ``samples``: one row per sample, keyed by the sample's identity (sha256 of its scenario):
  its design index, base scenario, controller, parameters (``params_json`` and one tidy column
  ``p_<axis>`` per axis), the whole scenario (``scenario_json``), completion ``state`` (done |
  error), the error text, the metrics (``metrics_json`` and tidy columns), simulated and wall
  seconds, the code version that ran it, the campaign's content hash, the invocation, the time.

One campaign, one design: a store whose ``design_hash`` is not the campaign's (another campaign
file, a changed base scenario) is refused, and so is a store without its identity (an emptied
``meta``, a store of an older schema). A new store is built under a temporary name and linked
into place complete, so a failure while it is made (a full disk) leaves no store behind.

One writer: :meth:`Store.open` takes an exclusive lock (``flock``) on the store for as long as the
campaign runs; a second run into the same folder is refused at once (it does not wait). Readers
(``report``) take no lock. The store uses SQLite's rollback journal, so a finished (or killed)
campaign leaves ``campaign.sqlite`` alone (a killed one may leave ``campaign.sqlite-journal``,
which SQLite rolls back at the next open).

A store that cannot be used (an empty, truncated or corrupted file, a missing table, a row whose
JSON does not parse, a read-only file for a run that must write) raises :class:`StoreError` (a
ConfigError: one line naming the store and the cause, exit 2) before anything is written.

A row in state ``done`` is never rewritten (an insert that meets it does nothing); a row in
state ``error`` (the sample could not run: an exception, a lost worker) is replaced when the
campaign resumes and the sample runs again. Every write is one transaction: a driver killed at
any moment leaves the rows committed before it.
"""

from __future__ import annotations

import contextlib
import csv
import datetime as _dt
import errno
import fcntl
import json
import math
import os
import sqlite3
from pathlib import Path

from ucat_twin.campaign.runner import STATE_DONE, STATE_ERROR
from ucat_twin.core.errors import ConfigError, OutputError
from ucat_twin.core.io import atomic_path, make_dirs, remove_empty_dirs

DB_FILE = "campaign.sqlite"
CSV_FILE = "campaign.csv"
SCHEMA_VERSION = 2
"""2: the store keeps its design (design_hash, design_json); a store of schema 1 is refused."""
METRIC_COLUMNS = ("complete", "rms_x", "rms_y", "rms_z", "rms_psi", "rms_position", "saturation_fraction",
                  "duration_s")
"""tidy metric columns (m, rad, -, s) copied out of metrics_json."""
IDENTITY_KEYS = ("name", "source", "file_hash", "design_hash", "schema_version")
"""meta keys a store must hold to be used."""
_SQLITE_HEADER = b"SQLite format 3\x00"
_LOW_SPACE = 1 << 16
"""bytes free below which a failed write is reported as a full disk."""


class StoreError(ConfigError):
    """A campaign store that cannot be used: one line naming the store and the cause (exit 2)."""


def _store_error(path: Path, cause: str) -> StoreError:
    from ucat_twin.core.inputs import printable

    return StoreError(printable(f"{path}: {cause}"))


def _cause(path: Path, exc: BaseException) -> str:
    """The cause of a failed write, with a full disk named as such (SQLite says "disk I/O error"
    or "database or disk is full" for ENOSPC)."""
    if isinstance(exc, OSError) and exc.errno == errno.ENOSPC:
        return os.strerror(errno.ENOSPC)
    if getattr(exc, "sqlite_errorcode", None) == sqlite3.SQLITE_FULL:
        return os.strerror(errno.ENOSPC)
    try:
        st = os.statvfs(path.parent)
        if st.f_bavail * st.f_frsize < _LOW_SPACE:
            return f"{os.strerror(errno.ENOSPC)}: {exc}"
    except OSError:
        pass
    return (exc.strerror or str(exc)) if isinstance(exc, OSError) else str(exc)


def check_file(path: Path, write: bool) -> None:
    """A store file that exists: a regular, non-empty SQLite file (and writable with ``write``);
    else StoreError naming the cause."""
    if not path.is_file():
        raise _store_error(path, "not a regular file (a campaign store is a SQLite file)")
    try:
        with open(path, "rb") as fh:
            head = fh.read(len(_SQLITE_HEADER))
    except OSError as exc:
        raise _store_error(path, f"cannot read the campaign store ({exc.strerror or exc})") from None
    if not head:
        raise _store_error(path, "empty file (0 bytes), not a campaign store; remove it or use another --out")
    if head != _SQLITE_HEADER:
        raise _store_error(path, "not a SQLite database (damaged or another file); remove it or use another --out")
    if write:
        try:
            fd = os.open(path, os.O_RDWR)
            os.close(fd)
        except OSError as exc:
            raise _store_error(path, f"read-only campaign store ({exc.strerror or exc}); a run must write to it") \
                from None


def column(axis: str) -> str:
    """The tidy column of an axis: p_<axis>, dots as underscores (p_plant_drag_surge)."""
    return "p_" + axis.replace(".", "_")


def _now() -> str:
    return _dt.datetime.now(_dt.timezone.utc).isoformat(timespec="seconds")


def _tidy(metrics: dict | None) -> dict:
    if not metrics:
        return {c: None for c in METRIC_COLUMNS}
    rms = metrics.get("rms") or {}
    out = {"complete": int(bool(metrics.get("complete"))), "rms_position": metrics.get("rms_position"),
           "saturation_fraction": metrics.get("saturation_fraction"), "duration_s": metrics.get("duration_s")}
    for k in ("x", "y", "z", "psi"):
        out[f"rms_{k}"] = rms.get(k)
    return out


def _finite_json(obj):
    """metrics as JSON: non-finite floats become null (JSON has no NaN)."""
    if isinstance(obj, float) and not math.isfinite(obj):
        return None
    if isinstance(obj, dict):
        return {k: _finite_json(v) for k, v in obj.items()}
    if isinstance(obj, (list, tuple)):
        return [_finite_json(v) for v in obj]
    return obj


class Store:
    """The SQLite store of one campaign output folder."""

    def __init__(self, path: Path, conn: sqlite3.Connection, axes: tuple[str, ...], lock_fd: int | None = None):
        self.path = path
        self.conn = conn
        self.axes = axes
        self.invocation: int | None = None
        self._lock_fd = lock_fd

    # -- opening ------------------------------------------------------------------------------
    @classmethod
    def open(cls, out: Path, campaign) -> "Store":
        """Open (or create) ``out/campaign.sqlite`` for ``campaign`` and lock it for writing. A
        store of another design, without its identity, damaged or read-only is refused with
        StoreError, a store that another run holds with StoreError; the world's refusals (a full
        disk while the store is made) raise OutputError naming the cause, with no store left."""
        out = Path(out)
        path = out / DB_FILE
        created = make_dirs(out)
        try:
            if not path.exists() and not path.is_symlink():
                _create(path, campaign)
            check_file(path, write=True)
            lock_fd = _lock(path)
        except BaseException:
            remove_empty_dirs(created)
            raise
        try:
            conn = _connect(path, readonly=False)
            try:
                _check_store(path, conn)
                conn.execute("PRAGMA journal_mode=DELETE")  # (a store of an older run in WAL mode: one file)
                meta = dict(conn.execute("SELECT key, value FROM meta"))
                _check_identity(path, meta, campaign)
                cols = [r[1] for r in conn.execute("PRAGMA table_info(samples)")]
            except BaseException:
                conn.close()
                raise
        except sqlite3.Error as exc:
            os.close(lock_fd)
            what = "damaged campaign store" if _damaged(exc) else "cannot use the campaign store"
            raise _store_error(path, f"{what} ({_cause(path, exc)})") from None
        except BaseException:
            os.close(lock_fd)
            raise
        return cls(path, conn, tuple(c[2:] for c in cols if c.startswith("p_")), lock_fd)

    @classmethod
    def read(cls, out: Path) -> "Store":
        """Open an existing store read-only (reports, export); StoreError if it cannot be used."""
        path = Path(out) / DB_FILE
        if not path.exists():
            raise ConfigError(f"{out}: not a campaign folder (no {DB_FILE})")
        check_file(path, write=False)
        try:
            conn = _connect(path, readonly=True)
            try:
                _check_store(path, conn)
                meta = dict(conn.execute("SELECT key, value FROM meta"))
                missing = [k for k in IDENTITY_KEYS if k not in meta]
                if missing:
                    raise _store_error(path, f"the store's identity is missing ({', '.join(missing)} not in its "
                                             "meta table): damaged, or made by an older ucat-twin")
                cols = [r[1] for r in conn.execute("PRAGMA table_info(samples)")]
            except BaseException:
                conn.close()
                raise
        except sqlite3.Error as exc:
            what = "damaged campaign store" if _damaged(exc) else "cannot read the campaign store"
            raise _store_error(path, f"{what} ({exc})") from None
        return cls(path, conn, tuple(c[2:] for c in cols if c.startswith("p_")))

    def close(self) -> None:
        """Close the connection (SQLite's rollback journal is gone after each transaction: the
        folder holds the one file) and release the lock."""
        try:
            self.conn.close()
        finally:
            if self._lock_fd is not None:
                with contextlib.suppress(OSError):
                    os.close(self._lock_fd)
                self._lock_fd = None

    # -- writing ------------------------------------------------------------------------------
    def begin_invocation(self, code_version: str, planned: int, cluster: str) -> int:
        cur = self.conn.execute("INSERT INTO invocations (started_at, code_version, planned, cluster) "
                                "VALUES (?, ?, ?, ?)", (_now(), code_version, planned, cluster))
        self.invocation = int(cur.lastrowid)
        return self.invocation

    def end_invocation(self, workers: int, ran: int, simulated_s: float, wall_s: float) -> None:
        """Record how this invocation ended (also after an interrupt, where it can)."""
        if self.invocation is None:
            return
        self.conn.execute("UPDATE invocations SET workers = ?, ended_at = ?, ran = ?, simulated_s = ?, wall_s = ? "
                          "WHERE id = ?", (workers, _now(), ran, simulated_s, wall_s, self.invocation))

    def invocations(self) -> list[dict]:
        cur = self.conn.execute("SELECT * FROM invocations ORDER BY id")
        names = [d[0] for d in cur.description]
        return [dict(zip(names, r)) for r in cur]

    def write(self, tasks, rows, campaign_hash: str) -> int:
        """Record finished samples (one transaction). A done row already there is kept as it is;
        an error row is replaced. Returns how many rows were written."""
        cols = (["key", "sample_index", "base", "controller", "params_json"] + [column(a) for a in self.axes]
                + ["scenario_json", "state", "error", "metrics_json", *METRIC_COLUMNS, "simulated_s", "wall_s",
                   "code_version", "campaign_hash", "invocation", "finished_at"])
        sql = (f"INSERT INTO samples ({', '.join(cols)}) VALUES ({', '.join('?' * len(cols))}) "
               f"ON CONFLICT(key) DO UPDATE SET " + ", ".join(f"{c} = excluded.{c}" for c in cols[1:])
               + f" WHERE samples.state = '{STATE_ERROR}'")
        now = _now()
        values = []
        for task, row in zip(tasks, rows):
            tidy = _tidy(row.get("metrics"))
            values.append([task.key, task.index, task.base, task.controller, json.dumps(task.point, sort_keys=True)]
                          + [task.point.get(a) for a in self.axes]
                          + [json.dumps(task.scenario, sort_keys=True), row["state"], row.get("error"),
                             None if row.get("metrics") is None else json.dumps(_finite_json(row["metrics"]),
                                                                                sort_keys=True),
                             *(tidy[c] for c in METRIC_COLUMNS), row.get("simulated_s"), row.get("wall_s"),
                             row.get("code_version"), campaign_hash, self.invocation, now])
        c = self.conn
        try:
            c.execute("BEGIN IMMEDIATE")
            before = c.total_changes
            c.executemany(sql, values)
            n = c.total_changes - before
            c.execute("COMMIT")
        except sqlite3.Error as exc:
            if c.in_transaction:
                c.execute("ROLLBACK")
            raise OutputError(f"{self.path}: cannot write samples ({_cause(self.path, exc)})") from None
        return n

    # -- reading ------------------------------------------------------------------------------
    def done_keys(self) -> set[str]:
        return {k for (k,) in self.conn.execute("SELECT key FROM samples WHERE state = ?", (STATE_DONE,))}

    def meta(self) -> dict:
        return dict(self.conn.execute("SELECT key, value FROM meta"))

    def rows(self) -> list[dict]:
        """Every sample row as a dict (metrics and params parsed), in design order."""
        cur = self.conn.execute("SELECT * FROM samples ORDER BY sample_index, key")
        names = [d[0] for d in cur.description]
        out = []
        for r in cur:
            d = dict(zip(names, r))
            try:
                d["params"] = json.loads(d["params_json"])
                d["metrics"] = json.loads(d["metrics_json"]) if d["metrics_json"] else None
            except (TypeError, ValueError) as exc:
                raise _store_error(self.path, f"damaged row: sample {d.get('sample_index')} (key "
                                              f"{str(d.get('key'))[:12]}) has invalid JSON ({exc})") from None
            out.append(d)
        return out

    def export_csv(self, path: Path) -> Path:
        """A tidy CSV (one row per sample, one column per parameter and metric), written atomically."""
        cols = (["sample_index", "key", "base", "controller"] + [column(a) for a in self.axes]
                + ["state", *METRIC_COLUMNS, "simulated_s", "wall_s", "error", "code_version", "campaign_hash",
                   "invocation", "finished_at"])
        cur = self.conn.execute(f"SELECT {', '.join(cols)} FROM samples ORDER BY sample_index, key")
        with atomic_path(path) as tmp:
            with open(tmp, "w", newline="") as fh:
                w = csv.writer(fh)
                w.writerow([c[2:] if c.startswith("p_") else c for c in cols])
                for r in cur:
                    w.writerow(["" if v is None else v for v in r])
        return Path(path)


def _damaged(exc: sqlite3.Error) -> bool:
    return getattr(exc, "sqlite_errorcode", None) in (sqlite3.SQLITE_CORRUPT, sqlite3.SQLITE_NOTADB)


def _connect(path: Path, readonly: bool) -> sqlite3.Connection:
    if readonly:
        return sqlite3.connect(f"file:{path}?mode=ro", uri=True, timeout=30.0)
    return sqlite3.connect(path, timeout=30.0, isolation_level=None)


def _lock(path: Path) -> int:
    """An exclusive lock on the store for this run (released when its fd closes, also when the
    process dies); StoreError at once if another run holds it."""
    fd = os.open(path, os.O_RDONLY)
    try:
        fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
    except BlockingIOError:
        os.close(fd)
        raise _store_error(path, "in use by another campaign run (its lock is held); wait for it to end or use "
                                 "another --out") from None
    except OSError:
        os.close(fd)
        raise
    return fd


def _check_store(path: Path, conn: sqlite3.Connection) -> None:
    """A readable SQLite database with the store's tables."""
    try:
        ok = conn.execute("PRAGMA quick_check").fetchone()
    except sqlite3.DatabaseError as exc:
        raise _store_error(path, f"damaged campaign store ({exc})") from None
    if not ok or ok[0] != "ok":
        raise _store_error(path, f"damaged campaign store (integrity check: {ok[0] if ok else 'no answer'})")
    tables = {n for (n,) in conn.execute("SELECT name FROM sqlite_master WHERE type = 'table'")}
    for t in ("meta", "invocations", "samples"):
        if t not in tables:
            raise _store_error(path, f"not a campaign store (no {t} table)")


def _check_identity(path: Path, meta: dict, campaign) -> None:
    missing = [k for k in IDENTITY_KEYS if k not in meta]
    if missing:
        raise _store_error(path, f"the store's identity is missing ({', '.join(missing)} not in its meta table): "
                                 "damaged, or made by an older ucat-twin; use another --out")
    if meta["design_hash"] != campaign.design_hash:
        what = ("the same campaign file with changed base scenarios"
                if meta["file_hash"] == campaign.file_hash else "another campaign file or content")
        raise _store_error(path, f"holds another design of campaign {meta['name']!r} ({what}: design "
                                 f"{meta['design_hash'][:12]}, this run {campaign.design_hash[:12]}); use another --out")


def _schema(campaign) -> list[str]:
    p_cols = "".join(f", {column(a)} {'TEXT' if a in ('fault_fin', 'fault_kind') else 'REAL'}"
                     for a in campaign.axis_names)
    return [
        "CREATE TABLE meta (key TEXT PRIMARY KEY, value TEXT NOT NULL)",
        "CREATE TABLE invocations (id INTEGER PRIMARY KEY AUTOINCREMENT, started_at TEXT, code_version TEXT, "
        "planned INTEGER, cluster TEXT, workers INTEGER, ended_at TEXT, ran INTEGER, simulated_s REAL, wall_s REAL)",
        "CREATE TABLE samples (key TEXT PRIMARY KEY, sample_index INTEGER NOT NULL, "
        "base TEXT NOT NULL, controller TEXT, params_json TEXT NOT NULL" + p_cols +
        ", scenario_json TEXT NOT NULL, state TEXT NOT NULL, error TEXT, metrics_json TEXT, "
        "complete INTEGER, rms_x REAL, rms_y REAL, rms_z REAL, rms_psi REAL, rms_position REAL, "
        "saturation_fraction REAL, duration_s REAL, simulated_s REAL, wall_s REAL, code_version TEXT, "
        "campaign_hash TEXT NOT NULL, invocation INTEGER, finished_at TEXT)",
    ]


def design_json(campaign) -> str:
    """The resolved design a store holds: sampling, axes and every base's full scenario."""
    axes = [{"name": a.name, "values": list(a.values) if a.values is not None else None,
             "range": list(a.range) if a.range is not None else None, "steps": a.steps} for a in campaign.axes]
    return json.dumps({"sampling": campaign.sampling, "samples": campaign.samples, "seed": campaign.seed,
                       "duration": campaign.duration, "axes": axes,
                       "bases": {b.name: b.to_dict() for b in campaign.bases}}, sort_keys=True)


def _create(path: Path, campaign) -> None:
    """A new store, built under a temporary name and linked into place when complete (a full
    disk leaves nothing; of two runs that create it at once, one links it, the other uses it)."""
    tmp = path.with_name(f".{path.name}.{os.getpid()}.tmp")
    try:
        conn = sqlite3.connect(tmp, isolation_level=None)
        try:
            conn.execute("BEGIN IMMEDIATE")
            for sql in _schema(campaign):
                conn.execute(sql)
            for k, v in (("name", campaign.name), ("source", str(Path(campaign.source).resolve())),
                         ("file_hash", campaign.file_hash), ("design_hash", campaign.design_hash),
                         ("design_json", design_json(campaign)), ("schema_version", str(SCHEMA_VERSION)),
                         ("axes", json.dumps(list(campaign.axis_names))),
                         ("bases", json.dumps(list(campaign.base_names))), ("created_at", _now())):
                conn.execute("INSERT INTO meta VALUES (?, ?)", (k, v))
            conn.execute("COMMIT")
        finally:
            conn.close()
        try:
            os.link(tmp, path)
        except FileExistsError:
            pass  # another run made it first: its store is used (and its lock decides)
    except (OSError, sqlite3.Error) as exc:
        out = OutputError(f"{path}: cannot create the campaign store ({_cause(path, exc)})")
        out.errno = getattr(exc, "errno", None) or errno.EIO
        out.path = str(path)
        raise out from None
    finally:
        for p in (tmp, tmp.with_name(tmp.name + "-journal")):
            with contextlib.suppress(OSError):
                p.unlink()


__all__ = ["CSV_FILE", "DB_FILE", "IDENTITY_KEYS", "METRIC_COLUMNS", "SCHEMA_VERSION", "Store", "StoreError", "check_file",
           "design_json"]
