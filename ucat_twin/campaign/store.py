"""The campaign store: one SQLite database (standard library) per campaign output folder.

``OUT/campaign.sqlite`` holds:

- ``meta``: the campaign's name, source file and file hash (sha256 of its bytes), schema version;
- ``invocations``: one row per time the driver ran (start time, code version, samples planned);
- ``samples``: one row per sample, keyed by the sample's identity (sha256 of its scenario):
  its design index, base scenario, controller, parameters (``params_json`` and one tidy column
  ``p_<axis>`` per axis), the whole scenario (``scenario_json``), completion ``state`` (done |
  error), the error text, the metrics (``metrics_json`` and tidy columns), simulated and wall
  seconds, the code version that ran it, the campaign file's hash, the invocation, the time.

A row in state ``done`` is never rewritten (an insert that meets it does nothing); a row in
state ``error`` (the sample could not run: an exception, a lost worker) is replaced when the
campaign resumes and the sample runs again. Every write is one transaction: a driver killed at
any moment leaves the rows committed before it.
"""

from __future__ import annotations

import csv
import datetime as _dt
import json
import math
import sqlite3
from pathlib import Path

from ucat_twin.campaign.runner import STATE_DONE, STATE_ERROR
from ucat_twin.core.errors import ConfigError, OutputError
from ucat_twin.core.io import atomic_path

DB_FILE = "campaign.sqlite"
CSV_FILE = "campaign.csv"
SCHEMA_VERSION = 1
METRIC_COLUMNS = ("complete", "rms_x", "rms_y", "rms_z", "rms_psi", "rms_position", "saturation_fraction",
                  "duration_s")
"""tidy metric columns (m, rad, -, s) copied out of metrics_json."""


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

    def __init__(self, path: Path, conn: sqlite3.Connection, axes: tuple[str, ...]):
        self.path = path
        self.conn = conn
        self.axes = axes
        self.invocation: int | None = None

    # -- opening ------------------------------------------------------------------------------
    @classmethod
    def open(cls, out: Path, campaign) -> "Store":
        """Open (or create) ``out/campaign.sqlite`` for ``campaign``; a folder holding another
        campaign (another file hash) is refused with ConfigError."""
        out = Path(out)
        try:
            out.mkdir(parents=True, exist_ok=True)
            path = out / DB_FILE
            conn = sqlite3.connect(path, timeout=30.0, isolation_level=None)
            conn.execute("PRAGMA journal_mode=WAL")
            conn.execute("PRAGMA synchronous=NORMAL")
        except (OSError, sqlite3.Error) as exc:
            raise OutputError(f"{out / DB_FILE}: cannot open the campaign store ({exc})") from None
        axes = campaign.axis_names
        store = cls(path, conn, axes)
        try:
            store._init(campaign)
        except sqlite3.Error as exc:
            conn.close()
            raise OutputError(f"{path}: cannot use the campaign store ({exc})") from None
        return store

    @classmethod
    def read(cls, out: Path) -> "Store":
        """Open an existing store read-only (reports, export)."""
        path = Path(out) / DB_FILE
        if not path.is_file():
            raise ConfigError(f"{out}: not a campaign folder (no {DB_FILE})")
        conn = sqlite3.connect(f"file:{path}?mode=ro", uri=True, timeout=30.0)
        cols = [r[1] for r in conn.execute("PRAGMA table_info(samples)")]
        return cls(path, conn, tuple(c[2:] for c in cols if c.startswith("p_")))

    def _init(self, campaign) -> None:
        c = self.conn
        c.execute("BEGIN IMMEDIATE")
        try:
            c.execute("CREATE TABLE IF NOT EXISTS meta (key TEXT PRIMARY KEY, value TEXT NOT NULL)")
            meta = dict(c.execute("SELECT key, value FROM meta"))
            if meta:
                if meta.get("file_hash") != campaign.file_hash:
                    raise ConfigError(
                        f"{self.path}: holds campaign {meta.get('name')!r} from another campaign file "
                        f"(file hash {meta.get('file_hash', '?')[:12]}, this file {campaign.file_hash[:12]}); "
                        "use another --out")
            else:
                for k, v in (("name", campaign.name), ("source", str(campaign.source)),
                             ("file_hash", campaign.file_hash), ("schema_version", str(SCHEMA_VERSION)),
                             ("axes", json.dumps(list(campaign.axis_names))),
                             ("bases", json.dumps(list(campaign.base_names))), ("created_at", _now())):
                    c.execute("INSERT INTO meta VALUES (?, ?)", (k, v))
            c.execute("CREATE TABLE IF NOT EXISTS invocations (id INTEGER PRIMARY KEY AUTOINCREMENT, "
                      "started_at TEXT, code_version TEXT, planned INTEGER, cluster TEXT, workers INTEGER, ended_at TEXT, "
                      "ran INTEGER, simulated_s REAL, wall_s REAL)")
            p_cols = "".join(f", {column(a)} {'TEXT' if a in ('fault_fin', 'fault_kind') else 'REAL'}"
                             for a in campaign.axis_names)
            c.execute(
                "CREATE TABLE IF NOT EXISTS samples (key TEXT PRIMARY KEY, sample_index INTEGER NOT NULL, "
                "base TEXT NOT NULL, controller TEXT, params_json TEXT NOT NULL" + p_cols +
                ", scenario_json TEXT NOT NULL, state TEXT NOT NULL, error TEXT, metrics_json TEXT, "
                "complete INTEGER, rms_x REAL, rms_y REAL, rms_z REAL, rms_psi REAL, rms_position REAL, "
                "saturation_fraction REAL, duration_s REAL, simulated_s REAL, wall_s REAL, code_version TEXT, "
                "campaign_hash TEXT NOT NULL, invocation INTEGER, finished_at TEXT)")
            c.execute("COMMIT")
        except BaseException:
            c.execute("ROLLBACK")
            raise

    def close(self) -> None:
        self.conn.close()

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
            raise OutputError(f"{self.path}: cannot write samples ({exc})") from None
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
            d["params"] = json.loads(d["params_json"])
            d["metrics"] = json.loads(d["metrics_json"]) if d["metrics_json"] else None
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


__all__ = ["CSV_FILE", "DB_FILE", "METRIC_COLUMNS", "Store"]
