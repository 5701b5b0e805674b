"""The time-series log of a run, at the control rate, and its CSV form.

Columns (units SI, Fossen frames, fins FR, RR, RL, FL):
  t [s]; x, y, z, phi, theta, psi [m, rad] (true state, NED); x_d ... psi_d (reference eta_d);
  u, v, w, p, q, r [m/s, rad/s] (body); tau_X ... tau_N [N, N m] (control law demand);
  per fin F: A_cmd_F, phi_cmd_F [rad] (filtered commands sent to the fin), A_real_F, phi_real_F
  [rad] (realised over the last cycle), thrust_F [N] (applied mean thrust), force_alloc_F [N]
  (allocated force), fault_F (0 healthy, 1 dead, 2 stuck, 3 partial), alloc_faulty_F (1 when the
  allocation treats the fin as failed); saturated (0/1), scale (common force scale factor).
"""

from __future__ import annotations

import io as _io
from pathlib import Path

import numpy as np

from ucat_twin.core.io import atomic_path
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
]

COLUMNS: list[str] = [c for _, cols in _VECTOR_FIELDS for c in cols]
_SLICES: dict[str, slice] = {}
_i = 0
for _name, _cols in _VECTOR_FIELDS:
    _SLICES[_name] = slice(_i, _i + len(_cols))
    _i += len(_cols)
del _i


class RunLog:
    """A preallocated (rows, columns) float array filled one row per control tick."""

    columns = COLUMNS

    def __init__(self, capacity: int = 1024):
        self._data = np.zeros((max(int(capacity), 1), len(COLUMNS)))
        self.n = 0

    def append(self, **values) -> None:
        if self.n >= self._data.shape[0]:
            self._data = np.concatenate([self._data, np.zeros_like(self._data)])
        row = self._data[self.n]
        for name, value in values.items():
            row[_SLICES[name]] = value
        self.n += 1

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
        buf = _io.StringIO()
        # repr-exact floats: the CSV of a deterministic run is byte-identical run to run.
        np.savetxt(buf, self.data, delimiter=",", fmt="%.17g", header=",".join(COLUMNS), comments="")
        return buf.getvalue()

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
            raise ValueError(f"{path}: not a ucat-twin run log (columns differ)")
        data = np.loadtxt(path, delimiter=",", skiprows=1, ndmin=2)
        log = cls(capacity=len(data))
        log._data[: len(data)] = data
        log.n = len(data)
        return log
