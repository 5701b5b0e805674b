"""Fault kinds as one table: what each kind is called, its code in the run log, what the twin does,
whether it takes an effectiveness, whether the controller drops the fin's column, its label and
its colour.

Adding a kind is one row of :data:`FAULT_TABLE` plus its plant behaviour: the twin
(:mod:`ucat_twin.plant.twin`) dispatches on the row's ``plant`` action and refuses, at import, a
row whose action it does not implement. Everything else (the scenario and campaign checks, the
run log's ``fault_*`` codes, the report's fault text, the overlays' colours) reads the table.
"""

from __future__ import annotations

from dataclasses import dataclass


@dataclass(frozen=True)
class FaultKind:
    """One fault kind (a row of :data:`FAULT_TABLE`)."""

    name: str
    """The kind's name in scenarios, campaigns, FaultSpec and the logs."""
    code: int
    """The value of the run log's ``fault_<fin>`` column while the fin has this fault (0: healthy)."""
    plant: str
    """What the twin does (:mod:`ucat_twin.plant.twin`): "servo_off" (the servo's gains are zeroed:
    the fin hangs free and the drag model's thrust stops), "lock" (the hinge is held at the angle it
    has), "scale_thrust" (the drag model's thrust is multiplied by the effectiveness)."""
    takes_effectiveness: bool
    """True: the kind needs an effectiveness, the share of thrust left, in (0, 1); False: it takes none."""
    switches_allocation: bool
    """True: the controller drops the fin's column (column elimination, Eqs. 35-39, Table 2) once
    the fault is known; False: the nominal allocation is kept."""
    label: str
    """The kind in the report's fault text ("FR dead at 0 s")."""
    rgba: tuple[float, float, float, float]
    """Colour of a fin with this fault in renders and the viewer (RGBA in [0, 1])."""
    description: str
    """One line: what the fault is."""

    def text(self, effectiveness: float | None = None) -> str:
        """The label, with the effectiveness as a percentage where the kind takes one ("partial 50%")."""
        if self.takes_effectiveness and effectiveness is not None:
            return f"{self.label} {100 * float(effectiveness):.0f}%"
        return self.label


FAULT_TABLE: tuple[FaultKind, ...] = (
    FaultKind("dead", 1, "servo_off", False, True, "dead", (0.95, 0.05, 0.05, 1.0),
              "servo off: the fin hangs free and produces no thrust"),
    FaultKind("stuck", 2, "lock", False, True, "stuck", (0.95, 0.05, 0.05, 1.0),
              "the hinge is locked at the angle it has when the fault occurs"),
    FaultKind("partial", 3, "scale_thrust", True, False, "partial", (1.0, 0.45, 0.0, 1.0),
              "the fin's thrust is multiplied by its effectiveness in (0, 1)"),
)
"""Every fault kind (failed fins red, a partial fin orange)."""

FAULT_KINDS: tuple[str, ...] = tuple(k.name for k in FAULT_TABLE)
"""The kinds' names, in table order."""
SWITCHING_KINDS: tuple[str, ...] = tuple(k.name for k in FAULT_TABLE if k.switches_allocation)
"""Kinds after which the controller switches to the column-elimination allocation (Eqs. 35-39)."""
EFFECTIVENESS_KINDS: tuple[str, ...] = tuple(k.name for k in FAULT_TABLE if k.takes_effectiveness)
"""Kinds that take an effectiveness in (0, 1)."""
FAULT_CODE: dict[str | None, int] = {None: 0, **{k.name: k.code for k in FAULT_TABLE}}
"""The run log's fault code of each kind (None: healthy, 0)."""
FAULT_RGBA: dict[str, tuple[float, float, float, float]] = {k.name: k.rgba for k in FAULT_TABLE}
"""Colour of a faulty fin by kind."""

_BY_NAME = {k.name: k for k in FAULT_TABLE}
assert len(_BY_NAME) == len(FAULT_TABLE) and len({k.code for k in FAULT_TABLE} | {0}) == len(FAULT_TABLE) + 1, \
    "fault kinds need distinct names and distinct nonzero codes"


def fault_kind(name: str) -> FaultKind:
    """The row of a kind; KeyError for an unknown name (callers validate names first)."""
    return _BY_NAME[name]


__all__ = ["FaultKind", "FAULT_TABLE", "FAULT_KINDS", "SWITCHING_KINDS", "EFFECTIVENESS_KINDS", "FAULT_CODE",
           "FAULT_RGBA", "fault_kind"]
