"""The control-law interface and the helpers every law shares (no MuJoCo, no MjData).

A control law maps (time, measurement, reference) to a body-frame wrench demand
tau = [X, Y, Z, K, M, N] (N, N m), Fossen body frame (x forward, y starboard, z down).
It keeps its own state (an integral, say), which :meth:`ControlLaw.reset` clears.

Degrees of freedom: ``dofs`` selects the controlled ones by name, earth-frame names
("x", "y", "z", "phi", "theta", "psi") or body-frame names ("u", "v", "w", "p", "q", "r"), which
select the same six slots of tau (surge, sway, heave, roll, pitch, yaw). The default is the paper's
("x", "z", "psi") = surge, heave and yaw (Sec. 4.1); the demands of the others are 0. Every law is
written for all six.
"""

from __future__ import annotations

import math
from abc import ABC, abstractmethod
from typing import ClassVar

import numpy as np

from ucat_twin.core.errors import ConfigError
from ucat_twin.core.types import Measurement
from ucat_twin.core.kinematics import wrap_angle, wrap_angle_float
from ucat_twin.core.params import DOF_NAMES, NU_NAMES

DEFAULT_DOFS: tuple[str, ...] = ("x", "z", "psi")
"""The paper's controlled degrees of freedom: surge, heave, yaw (Sec. 4.1)."""


def parse_dofs(dofs) -> np.ndarray:
    """(6,) bool mask of the controlled DOFs named in ``dofs`` (see the module docstring)."""
    if isinstance(dofs, str):
        dofs = (dofs,)
    try:
        names = tuple(dofs)
    except TypeError:
        raise ConfigError(f"dofs must be a sequence of names, got {dofs!r}") from None
    mask = np.zeros(6, dtype=bool)
    for name in names:
        if name in DOF_NAMES:
            mask[DOF_NAMES.index(name)] = True
        elif name in NU_NAMES:
            mask[NU_NAMES.index(name)] = True
        else:
            raise ConfigError(
                f"unknown degree of freedom {name!r} in dofs; allowed: {', '.join(DOF_NAMES + NU_NAMES)}"
            )
    return mask


def gain_vector(name: str, value, *, positive_where=None) -> np.ndarray:
    """A (6,) gain vector: finite and >= 0; > 0 where ``positive_where`` (6,) bool is True."""
    try:
        v = np.asarray(value, dtype=float).reshape(-1)
    except (TypeError, ValueError):
        raise ConfigError(f"{name} must be 6 numbers, got {value!r}") from None
    if v.shape != (6,) or not np.all(np.isfinite(v)) or np.any(v < 0):
        raise ConfigError(f"{name} must be 6 finite numbers >= 0 (one per DOF x, y, z, phi, theta, psi), got {value!r}")
    if positive_where is not None and np.any(v[positive_where] <= 0):
        bad = [DOF_NAMES[i] for i in np.flatnonzero(positive_where & (v <= 0))]
        raise ConfigError(f"{name} must be > 0 for the controlled DOFs; it is {value!r}, zero for {', '.join(bad)}")
    return v


def check_dt(dt) -> float:
    try:
        v = float(dt)
    except (TypeError, ValueError):
        raise ConfigError(f"dt must be a control period in s, got {dt!r}") from None
    if not (math.isfinite(v) and v > 0):
        raise ConfigError(f"dt must be a finite control period > 0 s, got {dt!r}")
    return v


def pose_error(eta_d, eta) -> np.ndarray:
    """Eq. 40, eta_tilde = eta_d - eta (6,), earth frame; the three angle errors wrapped to
    [-pi, pi), so an unwrapped reference and a wrapped measurement never differ by 2 pi."""
    e = np.asarray(eta_d, dtype=float) - np.asarray(eta, dtype=float)
    if e.shape != (6,):
        e[3:] = wrap_angle(e[3:])
        return e
    x, y, z, phi, theta, psi = e.tolist()  # one pose: wrap the angles as floats (same values)
    return np.array([x, y, z, wrap_angle_float(phi), wrap_angle_float(theta), wrap_angle_float(psi)])


class ControlLaw(ABC):
    """Base class of the registered control laws.

    ``name``: the registry name. ``mask``: (6,) bool of the controlled DOFs. ``dt``: the control
    period (s) the law assumes between two :meth:`compute` calls.
    """

    name: ClassVar[str] = "base"

    def __init__(self, *, dofs=DEFAULT_DOFS, dt: float = 0.01):
        self.mask = parse_dofs(dofs)
        self.dofs = tuple(DOF_NAMES[i] for i in np.flatnonzero(self.mask))
        self.dt = check_dt(dt)

    def reset(self) -> None:
        """Clear the law's internal state (integrals, memories)."""

    @abstractmethod
    def compute(self, t: float, meas: Measurement, ref) -> np.ndarray:
        """Body-frame wrench demand tau (6,) [X, Y, Z, K, M, N] (N, N m) at time ``t`` (s) from
        the measurement and the guidance :class:`~ucat_twin.control.guidance.Reference`."""

    def _masked(self, tau: np.ndarray) -> np.ndarray:
        """tau with the demands of the uncontrolled DOFs set to 0."""
        return np.where(self.mask, tau, 0.0)


__all__ = ["ControlLaw", "DEFAULT_DOFS", "parse_dofs", "gain_vector", "check_dt", "pose_error"]
