"""Shared test fixtures: scenarios for the tests (stubs, bundled scenarios, scenario files).

Imported by the test modules as ``from conftest import ...`` (pytest puts this folder on the path)."""

from __future__ import annotations

from pathlib import Path
from types import SimpleNamespace


def scenario_stub(name: str = "synthetic", controller: str = "smc", faults=(), seed: int = 0,
                  duration: float = 1.0) -> SimpleNamespace:
    """The scenario fields that the metrics and the report read (name, controller.type, faults,
    seed, duration), without a scenario file: ``faults`` as (fin, kind, time[, effectiveness])."""
    return SimpleNamespace(
        name=name,
        controller=SimpleNamespace(type=controller),
        faults=[SimpleNamespace(fin=f[0], kind=f[1], time=f[2], effectiveness=f[3] if len(f) > 3 else None)
                for f in faults],
        seed=seed,
        duration=duration,
    )


def bundled_scenario(name: str, duration: float | None = None):
    """The bundled scenario scenarios/NAME.toml, with ``duration`` s if given."""
    from ucat_twin.sim.scenario import SCENARIO_DIR, load_scenario

    sc = load_scenario(SCENARIO_DIR / f"{name}.toml")
    return sc if duration is None else sc.with_overrides(duration=duration)


def scenario_file(folder: Path, name: str, body: str = "", duration: float = 0.1) -> Path:
    """A scenario file folder/NAME.toml with ``name``, ``duration`` and the TOML ``body``."""
    f = Path(folder) / f"{name}.toml"
    f.write_text(f'name = "{name}"\nduration = {duration}\n{body}')
    return f
