"""The robot as data: one description of U-CAT's fins, read by the model, the parameter sets, the
allocation and the kernels.

Frame: Fossen body frame (x forward, y starboard, z down), origin at the centre of gravity.
Fin order: the description's order is the paper's fin numbering (FR, RR, RL, FL = fins 1..4).

Each fin has a sign pair (sx, sy) (Eq. 5): its thrust direction at zero-direction phi is
``d_i(phi) = (sx cos(psi_f) cos(phi), sy sin(psi_f) cos(phi), sin(phi))`` and its hinge point is
``(sx mount_x, -sy mount_y, mount_z)``. From the pairs follow the signs of Eq. 6's matrix B
(:meth:`RobotDescription.allocation_signs`): X row sx, Y row sy, Z row 1, roll row -sy, pitch row
-sx, yaw row sx sy, which are the moments of the hinge points' forces.

The geometry values here are the defaults of :class:`ucat_twin.core.params.FinParams` (psi_f, hinge
point, blade) and :class:`ucat_twin.core.params.AllocationParams` (psi_f and Eq. 5's moment arms);
a second robot is another :class:`RobotDescription`, turned into parameters with
:meth:`RobotDescription.fin_params` and :meth:`RobotDescription.allocation_params`.

This module imports nothing of the package (every other module may read it).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, replace


@dataclass(frozen=True)
class FinSlot:
    """One fin of the description: its name and Eq. 5's sign pair."""

    name: str
    sx: int
    """-, sign of the fin's thrust along body x at zero-direction 0 (+1 pushes forward), Eq. 5."""
    sy: int
    """-, sign of the fin's thrust along body y at zero-direction 0 (+1 pushes starboard), Eq. 5."""


@dataclass(frozen=True)
class RobotDescription:
    """A four-fin robot of U-CAT's layout: fin names, order, sign pairs and geometry."""

    name: str
    fins: tuple[FinSlot, ...]
    """The fins in the paper's order 1..n."""
    psi_f: float
    """rad, fin orientation angle in the body's horizontal plane (Eq. 5, Fig. 3)."""
    mount_x: float
    """m, |x| of the hinge points, body frame."""
    mount_y: float
    """m, |y| of the hinge points, body frame."""
    mount_z: float
    """m, z of the hinge points, body frame."""
    blade_span: float
    """m, blade length along the hinge axis."""
    blade_chord: float
    """m, blade width from the hinge outwards."""
    blade_thickness: float
    """m, blade thickness."""
    m_phi: float
    """m, the allocation's roll moment arm M_Phi (Eq. 5)."""
    m_theta: float
    """m, the allocation's pitch moment arm M_theta (Eq. 5)."""
    m_psi: float
    """m, the allocation's yaw moment arm M_psi (Eq. 5)."""

    @property
    def fin_names(self) -> tuple[str, ...]:
        return tuple(f.name for f in self.fins)

    @property
    def fin_signs(self) -> tuple[tuple[int, int], ...]:
        """(sx, sy) of each fin, in order."""
        return tuple((f.sx, f.sy) for f in self.fins)

    @property
    def n_fins(self) -> int:
        return len(self.fins)

    def hinge_point(self, i: int) -> tuple[float, float, float]:
        """m, hinge point of fin i, body frame."""
        f = self.fins[i]
        return (f.sx * self.mount_x, -f.sy * self.mount_y, self.mount_z)

    def allocation_signs(self) -> tuple[tuple[int, ...], ...]:
        """(6, 2 n) entries of Eq. 6's B, columns C_h^1..n then C_v^1..n, rows X, Y, Z, K, M, N."""
        n = self.n_fins
        sx = [f.sx for f in self.fins]
        sy = [f.sy for f in self.fins]
        zero = [0] * n
        return (
            tuple(sx + zero),
            tuple(sy + zero),
            tuple(zero + [1] * n),
            tuple(zero + [-s for s in sy]),
            tuple(zero + [-s for s in sx]),
            tuple([a * b for a, b in zip(sx, sy)] + zero),
        )

    def fin_params(self, base):
        """``base`` (a :class:`ucat_twin.core.params.FinParams`) with this robot's psi_f, hinge point
        and blade size."""
        return replace(base, psi_f=self.psi_f, mount_x=self.mount_x, mount_y=self.mount_y, mount_z=self.mount_z,
                       blade_span=self.blade_span, blade_chord=self.blade_chord,
                       blade_thickness=self.blade_thickness)

    def allocation_params(self, base):
        """``base`` (a :class:`ucat_twin.core.params.AllocationParams`) with this robot's psi_f and
        Eq. 5 moment arms."""
        return replace(base, psi_f=self.psi_f, m_phi=self.m_phi, m_theta=self.m_theta, m_psi=self.m_psi)


UCAT = RobotDescription(
    name="U-CAT",
    fins=(FinSlot("FR", 1, -1), FinSlot("RR", -1, -1), FinSlot("RL", -1, 1), FinSlot("FL", 1, 1)),
    # Paper, Eq. 5 and Fig. 3: front-right, rear-right, rear-left, front-left = fins 1..4
    psi_f=math.radians(30.0),  # Paper, Eq. 5 (30 degrees)
    mount_x=0.226,  # Lab sim (U-CAT.urdf hinge points); the "derived" parameter set moves them
    mount_y=0.096,  # Lab sim
    mount_z=0.0,  # Lab sim
    blade_span=0.18,  # Lab sim (0.18 x 0.10 m blades)
    blade_chord=0.10,  # Lab sim
    blade_thickness=0.006,  # Twin
    m_phi=0.15,  # Paper, Eq. 5
    m_theta=0.26,  # Paper, Eq. 5
    m_psi=0.29,  # Paper, Eq. 5
)
"""U-CAT (Paper Eq. 5, Table 1; Lab sim hinge points and blades)."""

ROBOT = UCAT
"""The robot the package is built for."""

FIN_NAMES: tuple[str, ...] = ROBOT.fin_names
"""Fin order, the paper's 1..4 (Eq. 4): FR, RR, RL, FL."""

FIN_SIGNS: tuple[tuple[int, int], ...] = ROBOT.fin_signs
"""(sx, sy) of each fin in FIN_NAMES order: the signs of Eq. 5's tau_x and tau_y rows."""

N_FINS: int = ROBOT.n_fins
"""Number of fins (4): the length of every per-fin row and layout field."""

__all__ = ["FinSlot", "RobotDescription", "UCAT", "ROBOT", "FIN_NAMES", "FIN_SIGNS", "N_FINS"]
