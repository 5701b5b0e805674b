"""Fixed layouts of the packed float64 rows the kernels read and write.

A kernel takes one simulation's parameters and state as 1-D float64 arrays (the engine's rows
``P[i]``, ``S[i]`` of (N, size) arrays); a :class:`Layout` names the slots. Its offsets are plain
module-level ints, which numba compiles as constants::

    GUIDANCE_P = Layout(("gamma", 1), ("origin", 6))
    G_GAMMA = GUIDANCE_P.offset("gamma")      # used inside kernels as p[G_GAMMA]

Sizes are fixed per layout (configuration-dependent lengths have a documented maximum, checked
when the row is packed), so that rows of different simulations stack into one array.
"""

from __future__ import annotations

import numpy as np

from ucat_twin.core.errors import ConfigError


class Layout:
    """Named slots of a packed row: ``Layout((name, length), ...)``."""

    def __init__(self, *fields: tuple[str, int]):
        self.fields: dict[str, tuple[int, int]] = {}
        off = 0
        for name, n in fields:
            if name in self.fields or int(n) < 1:
                raise ValueError(f"bad layout field {name!r} ({n})")
            self.fields[name] = (off, int(n))
            off += int(n)
        self.size = off

    def offset(self, name: str) -> int:
        return self.fields[name][0]

    def length(self, name: str) -> int:
        return self.fields[name][1]

    def slice(self, name: str) -> slice:
        o, n = self.fields[name]
        return slice(o, o + n)

    def zeros(self) -> np.ndarray:
        return np.zeros(self.size)

    def pack(self, **values) -> np.ndarray:
        """A row with ``values`` (scalars or arrays, by field name) and zeros elsewhere."""
        row = self.zeros()
        for name, v in values.items():
            o, n = self.fields[name]
            a = np.asarray(v, dtype=float).reshape(-1)
            if a.size > n:
                raise ConfigError(f"{name}: {a.size} values do not fit the kernel layout's {n}")
            row[o:o + a.size] = a
        return row

    def view(self, row: np.ndarray, name: str) -> np.ndarray:
        o, n = self.fields[name]
        return row[..., o:o + n]


def check_row(name: str, view, size: int) -> None:
    """A ConfigError unless ``view`` is a float64 (size,) array (a row a kernel can use)."""
    if not isinstance(view, np.ndarray) or view.dtype != np.float64 or view.shape != (size,):
        got = f"{view.dtype} {view.shape}" if isinstance(view, np.ndarray) else type(view).__name__
        raise ConfigError(f"{name} must be a float64 array of shape ({size},), got {got}")


def adopt_rows(obj, params_view: np.ndarray, state_view: np.ndarray, p_size: int, s_size: int) -> None:
    """``obj.adopt``: copy ``obj.params`` and ``obj.state`` into the given views (checked with
    :func:`check_row`; e.g. rows of the engine's (N, size) arrays) and make the views its rows."""
    check_row("params_view", params_view, p_size)
    check_row("state_view", state_view, s_size)
    params_view[:] = obj.params
    state_view[:] = obj.state
    obj.params, obj.state = params_view, state_view


__all__ = ["Layout", "check_row", "adopt_rows"]
