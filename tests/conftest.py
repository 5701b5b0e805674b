"""Shared test fixtures: scenarios for the tests (stubs, bundled scenarios, scenario files).

Imported by the test modules as ``from conftest import ...`` (pytest puts this folder on the path)."""

from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path
from types import SimpleNamespace

import pytest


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


def egl_script_json(script: str, timeout: float, env: dict | None = None,
                    unavailable: str = "EGL unavailable") -> dict:
    """Run ``script`` in a fresh interpreter with ``MUJOCO_GL=egl`` (and ``env`` on top of this
    process's environment) and return the JSON object it prints on its last line of stdout. The
    script exits 0 either way; it prints ``{"skip": why}`` where it cannot render here, and the
    test is then skipped ("UNAVAILABLE: why"). A non-zero exit fails the test with the end of the
    script's stderr."""
    res = subprocess.run([sys.executable, "-c", script], capture_output=True, text=True,
                         env={**os.environ, "MUJOCO_GL": "egl", **(env or {})}, timeout=timeout)
    assert res.returncode == 0, res.stderr[-2000:]
    out = json.loads(res.stdout.strip().splitlines()[-1])
    if "skip" in out:
        pytest.skip(f"{unavailable}: {out['skip']}")
    return out


#: The test files whose few tests take longest (a wheel built and installed into a fresh virtual
#: environment, numba's kernels compiled into an empty cache, the benchmark run end to end, the
#: report's figures drawn), in that order. They are collected first, so that under pytest-xdist
#: (the README's test command: ``-n auto --dist loadfile --no-loadscope-reorder``) a worker starts
#: each of them at once, while the other workers share the many short files, instead of one worker
#: finishing alone on a long file handed out last. In a serial run only the order changes.
LONG_FILES = ("test_wheel.py", "test_startup.py", "test_render.py", "test_bench.py", "test_report.py")


def pytest_collection_modifyitems(config, items):
    rank = {name: i for i, name in enumerate(LONG_FILES)}
    items.sort(key=lambda item: rank.get(item.path.name, len(LONG_FILES)))  # stable: each file keeps its order
