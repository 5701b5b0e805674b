"""Data exchanged between the twin, the loop and the controller plugin (no MuJoCo here).

All arrays follow the package convention (see :mod:`ucat_twin.core.params`): Fossen frames, SI units,
fin order FR, RR, RL, FL.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np


@dataclass
class FinCommand:
    """What the controller asks of the fins for one control period (Eq. 4 parameters).

    amplitude:      (4,) rad, oscillation amplitude A_i, in [0, A_max].
    zero_direction: (4,) rad, zero-direction phi_i; continuous (not wrapped), so a hinge is
                    never asked to spin a whole turn because an angle wrapped.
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
