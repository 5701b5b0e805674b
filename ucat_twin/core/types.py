"""Data exchanged between the twin, the loop and the controller plugin (no MuJoCo here).

All arrays follow the package convention (see :mod:`ucat_twin.core.params`): Fossen frames, SI units,
fin order FR, RR, RL, FL.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from ucat_twin.core.constants import FAULT_KINDS, SWITCHING_KINDS
from ucat_twin.core.faults import EFFECTIVENESS_KINDS, fault_kind
from ucat_twin.core.errors import ConfigError
from ucat_twin.core.params import FIN_NAMES


@dataclass
class FinCommand:
    """What the controller asks of the fins for one control period (Eq. 4 parameters).

    amplitude:      (4,) rad, oscillation amplitude A_i, in [0, A_max].
    zero_direction: (4,) rad, zero-direction phi_i; continuous (not wrapped), so a hinge is
                    never asked to spin a whole turn because an angle wrapped.

    Fins in the order FR, RR, RL, FL. A user's controller with ``output="fins"`` may return one.

    Example::

        >>> import ucat_twin
        >>> c = ucat_twin.FinCommand([0.5, 0.5, 0.5, 0.5], [0.0, 0.0, 3.14159, 3.14159])
        >>> c.amplitude.shape, float(c.zero_direction[2])
        ((4,), 3.14159)
    """

    amplitude: np.ndarray
    zero_direction: np.ndarray

    def __post_init__(self) -> None:
        self.amplitude = np.asarray(self.amplitude, dtype=float).reshape(4)
        self.zero_direction = np.asarray(self.zero_direction, dtype=float).reshape(4)


@dataclass
class Measurement:
    """What the robot's sensors report at one control tick.

    t:          s, simulated time.
    eta:        (6,) [x, y, z, phi, theta, psi], earth frame NED (m, rad). The position part is
                the latest position fix (held between fixes of a slower camera), possibly noisy.
    nu:         (6,) [u, v, w, p, q, r], body frame (m/s, rad/s).
    fin_angle:  (4,) rad, measured hinge angles (encoders), continuous (not wrapped).
    position_fresh: True when the position in eta is a new fix taken at this tick.

    A user's controller receives one each control tick (``compute(t, meas, ref)``).

    Example::

        >>> import numpy as np, ucat_twin
        >>> m = ucat_twin.Measurement(t=0.0, eta=np.zeros(6), nu=np.zeros(6), fin_angle=np.zeros(4))
        >>> float(m.eta[2]), m.position_fresh
        (0.0, True)
    """

    t: float
    eta: np.ndarray
    nu: np.ndarray
    fin_angle: np.ndarray
    position_fresh: bool = True


@dataclass
class TrueState:
    """The twin's exact state, for logs and metrics (never given to a controller)."""

    t: float
    eta: np.ndarray
    nu: np.ndarray
    fin_angle: np.ndarray = field(default_factory=lambda: np.zeros(4))


@dataclass(frozen=True)
class FaultSpec:
    """One validated fin fault: what fails and how (not when).

    fin:           one of FIN_NAMES (FR, RR, RL, FL; the paper's fins 1..4).
    kind:          one of FAULT_KINDS: "dead", "stuck" or "partial".
    effectiveness: for "partial" only, the share of thrust left, in (0, 1); None otherwise.

    Built once (from a scenario's [[faults]] entry, a viewer key or user code) and handed,
    unchanged, first to the controller and then to the plant, so both see the same fault.
    Invalid values raise :class:`~ucat_twin.core.errors.ConfigError` naming the field.

    Example::

        >>> import ucat_twin
        >>> ucat_twin.FaultSpec("RL", "partial", 0.5).switches_allocation
        False
        >>> ucat_twin.FaultSpec("XX")
        Traceback (most recent call last):
        ucat_twin.core.errors.ConfigError: fault fin='XX' is unknown; allowed: FR, RR, RL, FL
    """

    fin: str
    kind: str = "dead"
    effectiveness: float | None = None

    def __post_init__(self) -> None:
        if not isinstance(self.fin, str) or self.fin not in FIN_NAMES:
            raise ConfigError(f"fault fin={self.fin!r} is unknown; allowed: {', '.join(FIN_NAMES)}")
        if not isinstance(self.kind, str) or self.kind not in FAULT_KINDS:
            raise ConfigError(f"fault kind={self.kind!r} for fin {self.fin} is invalid; "
                              f"allowed: {', '.join(FAULT_KINDS)}")
        e = self.effectiveness
        if fault_kind(self.kind).takes_effectiveness:
            ok = isinstance(e, (int, float)) and not isinstance(e, bool) and math.isfinite(e)
            if not (ok and 0.0 < e < 1.0):
                raise ConfigError(f"effectiveness={e!r} for a {self.kind} fault of fin {self.fin} is invalid; "
                                  "allowed: a number in (0, 1)")
            object.__setattr__(self, "effectiveness", float(e))
        elif e is not None:
            raise ConfigError(f"effectiveness={e!r} given for a {self.kind!r} fault of fin {self.fin}; "
                              f"allowed: only with kind {' or '.join(repr(k) for k in EFFECTIVENESS_KINDS)}")

    @property
    def switches_allocation(self) -> bool:
        """True if the controller drops this fin's column (dead or stuck)."""
        return self.kind in SWITCHING_KINDS


# --- packed rows for the compiled kernels (ucat_twin.core.layout) ------------------------------
from ucat_twin.core.layout import Layout  # noqa: E402

MEAS = Layout(("eta", 6), ("nu", 6), ("fin_angle", 4), ("fresh", 1))
"""A Measurement as the kernels see it (t passed beside it): eta (NED, m, rad), nu (body, m/s,
rad/s), fin_angle (rad), fresh (1.0 when the position is a new fix)."""
M_ETA, M_NU, M_FIN, M_FRESH = (MEAS.offset(n) for n in ("eta", "nu", "fin_angle", "fresh"))
M_SIZE = MEAS.size


def measurement_row(meas: "Measurement") -> np.ndarray:
    """The packed MEAS row of a Measurement."""
    return MEAS.pack(eta=meas.eta, nu=meas.nu, fin_angle=meas.fin_angle, fresh=1.0 if meas.position_fresh else 0.0)


def measurement_from_row(t: float, row: np.ndarray) -> "Measurement":
    """The Measurement of a packed MEAS row (copies)."""
    return Measurement(t=float(t), eta=row[M_ETA:M_ETA + 6].copy(), nu=row[M_NU:M_NU + 6].copy(),
                       fin_angle=row[M_FIN:M_FIN + 4].copy(), position_fresh=bool(row[M_FRESH] != 0.0))
