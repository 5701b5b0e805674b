"""The time-series log of a run, at the control rate, and its CSV form.

Columns (units SI, Fossen frames, fins FR, RR, RL, FL):
  t [s]; x, y, z, phi, theta, psi [m, rad] (true state, NED); x_d ... psi_d (reference eta_d);
  u, v, w, p, q, r [m/s, rad/s] (body); tau_X ... tau_N [N, N m] (control law demand);
  per fin F: A_cmd_F, phi_cmd_F [rad] (filtered commands sent to the fin), A_real_F, phi_real_F
  [rad] (realised over the last cycle), thrust_F [N] (applied mean thrust), force_alloc_F [N]
  (allocated force), fault_F (0 healthy, 1 dead, 2 stuck, 3 partial), alloc_faulty_F (1 when the
  allocation treats the fin as failed); saturated (0/1), scale (common force scale factor);
  est_err_x, est_err_y, est_err_z [m], est_err_u, est_err_v, est_err_w [m/s] (the state
  estimator's estimate minus the truth at the tick before the row's t, position in NED and
  linear velocity in the body frame; 0 without the estimator), fix_err [m] (mean horizontal error
  against the truth of the position fixes fused at that tick), fix_fused (their count).

Row layout for kernels (:data:`LOG`, a :class:`~ucat_twin.core.layout.Layout` over the same
columns, in the same order): one log row is a float64 (L_SIZE,) = (59,) array, fields at

  L_T = 0 (1), L_ETA = 1 (6), L_ETA_D = 7 (6), L_NU = 13 (6), L_TAU = 19 (6),
  L_AMP_CMD = 25 (4), L_ZERO_CMD = 29 (4), L_AMP_REAL = 33 (4), L_ZERO_REAL = 37 (4),
  L_THRUST = 41 (4), L_FORCE_ALLOC = 45 (4), L_FAULT = 49 (4), L_ALLOC_FAULTY = 53 (4),
  L_SATURATED = 57 (1), L_SCALE = 58 (1), L_EST_ERR = 59 (6), L_FIX_ERR = 65 (1),
  L_FIX_FUSED = 66 (1); L_SIZE = 67.

The lockstep engine fills such rows in a kernel (into a scratch row every tick for the running
metrics, :mod:`ucat_twin.sim.metrics`, and into a preallocated (capacity, L_SIZE) array when a
log is kept), and hands the array to :meth:`RunLog.over`, which wraps it without copying.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from ucat_twin.core.errors import ConfigError
from ucat_twin.core.io import atomic_path
from ucat_twin.core.layout import Layout
from ucat_twin.core.params import DOF_NAMES, FIN_NAMES, NU_NAMES

_VECTOR_FIELDS: list[tuple[str, list[str]]] = [
    ("t", ["t"]),
    ("eta", list(DOF_NAMES)),
    ("eta_d", [f"{n}_d" for n in DOF_NAMES]),
    ("nu", list(NU_NAMES)),
    ("tau", [f"tau_{n}" for n in ("X", "Y", "Z", "K", "M", "N")]),
    ("amplitude_cmd", [f"A_cmd_{f}" for f in FIN_NAMES]),
    ("zero_direction_cmd", [f"phi_cmd_{f}" for f in FIN_NAMES]),
    ("amplitude_real", [f"A_real_{f}" for f in FIN_NAMES]),
    ("zero_direction_real", [f"phi_real_{f}" for f in FIN_NAMES]),
    ("thrust", [f"thrust_{f}" for f in FIN_NAMES]),
    ("force_alloc", [f"force_alloc_{f}" for f in FIN_NAMES]),
    ("fault", [f"fault_{f}" for f in FIN_NAMES]),
    ("alloc_faulty", [f"alloc_faulty_{f}" for f in FIN_NAMES]),
    ("saturated", ["saturated"]),
    ("scale", ["scale"]),
    ("est_err", [f"est_err_{n}" for n in ("x", "y", "z", "u", "v", "w")]),
    ("fix_err", ["fix_err"]),
    ("fix_fused", ["fix_fused"]),
]

COLUMNS: list[str] = [c for _, cols in _VECTOR_FIELDS for c in cols]
_SLICES: dict[str, slice] = {}
_i = 0
for _name, _cols in _VECTOR_FIELDS:
    _SLICES[_name] = slice(_i, _i + len(_cols))
    _i += len(_cols)
del _i

LOG = Layout(*((name, len(cols)) for name, cols in _VECTOR_FIELDS))
"""One log row: the fields of :data:`COLUMNS`, in order (module docstring)."""
L_T = LOG.offset("t")
L_ETA = LOG.offset("eta")
L_ETA_D = LOG.offset("eta_d")
L_NU = LOG.offset("nu")
L_TAU = LOG.offset("tau")
L_AMP_CMD = LOG.offset("amplitude_cmd")
L_ZERO_CMD = LOG.offset("zero_direction_cmd")
L_AMP_REAL = LOG.offset("amplitude_real")
L_ZERO_REAL = LOG.offset("zero_direction_real")
L_THRUST = LOG.offset("thrust")
L_FORCE_ALLOC = LOG.offset("force_alloc")
L_FAULT = LOG.offset("fault")
L_ALLOC_FAULTY = LOG.offset("alloc_faulty")
L_SATURATED = LOG.offset("saturated")
L_SCALE = LOG.offset("scale")
L_EST_ERR = LOG.offset("est_err")
L_FIX_ERR = LOG.offset("fix_err")
L_FIX_FUSED = LOG.offset("fix_fused")
L_SIZE = LOG.size
assert L_SIZE == len(COLUMNS) and all(LOG.slice(n) == sl for n, sl in _SLICES.items())


class RunLog:
    """A preallocated (rows, columns) float array filled one row per control tick.

    ``RunLog(capacity)`` owns its array and grows it on :meth:`append`. ``RunLog.over(array,
    counter)`` wraps an array someone else fills (the engine's kernels), without copying; the
    number of rows filled is then read from ``counter[0]`` at every access (see :meth:`over`)."""

    columns = COLUMNS

    def __init__(self, capacity: int = 1024):
        self._data = np.zeros((max(int(capacity), 1), L_SIZE))
        self._n = 0
        self._counter: np.ndarray | None = None

    @classmethod
    def over(cls, array: np.ndarray, counter: np.ndarray | None = None, n: int = 0) -> "RunLog":
        """A log over ``array`` (capacity, L_SIZE) float64, shared, not copied: rows written into
        ``array`` by anyone are the log's rows. The row count is ``counter[0]`` when ``counter``
        (a 1-element int or float array, e.g. a view ``counts[i:i + 1]`` of the engine's per-sim
        counts, which its kernel increments) is given, else the attribute ``n`` (initially
        ``n``), which the owner sets. :meth:`append` writes into the same array (and advances the
        counter) until it is full; beyond that the log grows into a copy of its own."""
        a = array
        if not isinstance(a, np.ndarray) or a.dtype != np.float64 or a.ndim != 2 or a.shape[1] != L_SIZE:
            raise ValueError(f"RunLog.over needs a (capacity, {L_SIZE}) float64 array, got "
                             f"{getattr(a, 'shape', None)} {getattr(a, 'dtype', type(a).__name__)}")
        if counter is not None and (not isinstance(counter, np.ndarray) or counter.shape != (1,)):
            raise ValueError(f"RunLog.over: counter must be a 1-element array, got {counter!r}")
        log = cls.__new__(cls)
        log._data = a
        log._counter = counter
        log._n = 0
        log.n = int(n) if counter is None else int(counter[0])
        return log

    @property
    def n(self) -> int:
        """Rows filled (read from the counter of :meth:`over` when there is one)."""
        return self._n if self._counter is None else int(self._counter[0])

    @n.setter
    def n(self, value: int) -> None:
        value = int(value)
        if not 0 <= value <= self._data.shape[0]:
            raise ValueError(f"RunLog.n = {value} outside 0..{self._data.shape[0]} (the capacity)")
        if self._counter is None:
            self._n = value
        else:
            self._counter[0] = value

    def append(self, **values) -> None:
        n = self.n
        if n >= self._data.shape[0]:
            self._data = np.concatenate([self._data, np.zeros_like(self._data)])
            self._counter, self._n = None, n  # a copy of its own from now on
        row = self._data[n]
        for name, value in values.items():
            row[_SLICES[name]] = value
        self.n = n + 1

    @property
    def data(self) -> np.ndarray:
        """(n, len(COLUMNS)) view of the rows logged so far."""
        return self._data[: self.n]

    def __len__(self) -> int:
        return self.n

    def __getitem__(self, key: str) -> np.ndarray:
        """A field (e.g. "eta", (n, 6); one-column fields such as "t" give (n,)) or a single
        column (e.g. "thrust_FR", (n,))."""
        if key in _SLICES:
            sl = _SLICES[key]
            return self.data[:, sl.start] if sl.stop - sl.start == 1 else self.data[:, sl]
        return self.data[:, COLUMNS.index(key)]

    def to_csv_text(self) -> str:
        """The CSV text: the header, then one row per tick, every value as ``%.17g`` (exact: the
        CSV of a deterministic run is byte-identical run to run), the bytes ``np.savetxt`` writes.

        Formatting is most of a full log's cost, so a column whose values are all the same bits
        (the pose channels a scenario holds at zero, the flags of the healthy fins: a third of
        a typical run's columns) is formatted once and written into the row template as text;
        the other columns are formatted in one pass over the whole table."""
        data = self.data
        header = ",".join(COLUMNS) + "\n"
        if len(data) == 0:
            return header
        bits = np.ascontiguousarray(data).view(np.uint64)
        const = np.all(bits == bits[0], axis=0)
        fields = [("%.17g" % data[0, j]) if const[j] else "%.17g" for j in range(data.shape[1])]
        row = ",".join(fields) + "\n"
        return header + (row * len(data)) % tuple(data[:, ~const].ravel().tolist())

    def write_csv(self, path: str | Path) -> None:
        """The CSV at ``path``, atomically. The text is formatted before the temporary file is
        created, so the temporary file exists only for the moment of the write itself."""
        text = self.to_csv_text()
        with atomic_path(path) as tmp:
            tmp.write_text(text)

    @classmethod
    def read_csv(cls, path: str | Path) -> "RunLog":
        path = Path(path)
        with path.open() as fh:
            header = fh.readline().strip().split(",")
        if header != COLUMNS:
            raise ConfigError(f"{path}: not a ucat-twin run log (columns differ)")
        import warnings

        with warnings.catch_warnings():  # a log of no rows (``run --log none``) is a valid, empty log
            warnings.filterwarnings("ignore", message=".*input contained no data.*")
            data = np.loadtxt(path, delimiter=",", skiprows=1, ndmin=2)
        if data.size == 0:
            data = np.zeros((0, L_SIZE))
        log = cls(capacity=len(data))
        log._data[: len(data)] = data
        log.n = len(data)
        return log


__all__ = ["COLUMNS", "LOG", "L_T", "L_ETA", "L_ETA_D", "L_NU", "L_TAU", "L_AMP_CMD", "L_ZERO_CMD", "L_AMP_REAL",
           "L_ZERO_REAL", "L_THRUST", "L_FORCE_ALLOC", "L_FAULT", "L_ALLOC_FAULTY", "L_SATURATED", "L_SCALE",
           "L_EST_ERR", "L_FIX_ERR", "L_FIX_FUSED", "L_SIZE", "RunLog"]
