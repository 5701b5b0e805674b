"""Contract tests parametrised over the control-law registry: every registered law, whatever its
name, builds, honours its DOF mask, steps the same in its kernel as in Python, resets, refuses an
unknown option, and runs in a scenario. (The fault-kind table's contract: tests/test_fault_table.py.)"""

from __future__ import annotations

import math

import numpy as np
import pytest

from conftest import bundled_scenario
from ucat_twin.control.guidance import Reference
from ucat_twin.control.laws import (LAW_P_SIZE, LAW_S_SIZE, REGISTRY, ControlLaw, controller_options, law_step_kernel,
                                    make_controller)
from ucat_twin.control.laws.base import reference_row
from ucat_twin.core.errors import ConfigError
from ucat_twin.core.types import Measurement, measurement_row
from ucat_twin.sim.loop import Simulation

OPTIONS = {"open_loop": {"tau": (5.0, 0.0, 1.0, 0.0, 0.0, -0.5)}}
"""Options a law needs to be built (none for a law not named here)."""

REF = Reference(eta_p=np.zeros(6), eta_d=np.array([1.1, 2.3, 0.3, 0.0, 0.0, math.pi / 2 + 0.2]),
                eta_d_dot=np.array([0.04, 0.02, 0.01, 0.0, 0.0, 0.05]),
                eta_d_ddot=np.array([0.01, -0.02, 0.0, 0.0, 0.0, 0.03]))


def _meas(k: int) -> Measurement:
    return Measurement(t=0.01 * k, eta=np.array([1.0, 2.0, 0.25, 0.01, -0.02, math.pi / 2 + 0.01 * k]),
                       nu=np.array([0.05, 0.01, -0.02, 0.0, 0.0, 0.1]), fin_angle=np.zeros(4))


def _law(name: str, **kw) -> ControlLaw:
    return make_controller(name, **{**OPTIONS.get(name, {}), **kw})


@pytest.mark.parametrize("name", sorted(REGISTRY))
def test_every_law_builds_with_its_name_and_rows(name):
    law = _law(name)
    assert isinstance(law, ControlLaw) and type(law) is REGISTRY[name] and law.name == name
    assert law.params.shape == (LAW_P_SIZE,) and law.state.shape == (LAW_S_SIZE,)
    with pytest.raises(ConfigError, match="no option 'nonsense'"):
        _law(name, nonsense=1)


@pytest.mark.parametrize("name", sorted(REGISTRY))
def test_every_law_is_finite_masked_and_repeats_after_reset(name):
    masked = "dofs" in controller_options(name)  # a law with no DOF choice (open_loop) is given its wrench
    law = _law(name, dofs=("x", "psi")) if masked else _law(name)
    first = [law.compute(0.01 * k, _meas(k), REF) for k in range(5)]
    assert all(t.shape == (6,) and np.all(np.isfinite(t)) for t in first)
    if masked:
        assert law.dofs == ("x", "psi") and all(np.all(t[~law.mask] == 0.0) for t in first)
    law.reset()
    again = [law.compute(0.01 * k, _meas(k), REF) for k in range(5)]
    assert all(np.array_equal(a, b) for a, b in zip(first, again))


@pytest.mark.parametrize("name", sorted(n for n, c in REGISTRY.items() if c.compiled))
def test_every_compiled_law_steps_in_its_kernel_as_in_python(name):
    a, b = _law(name), _law(name)
    for k in range(5):
        tau = np.empty(6)
        assert law_step_kernel(b.params, b.state, 0.01 * k, measurement_row(_meas(k)), reference_row(REF), tau) == 0
        assert np.array_equal(tau, a.compute(0.01 * k, _meas(k), REF))


@pytest.mark.parametrize("name", sorted(REGISTRY))
def test_every_law_runs_in_a_scenario(name, tmp_path):
    """The scenario's [controller] type takes every registered name; a short run stays finite."""
    from ucat_twin.sim.scenario import SCENARIO_DIR, load_scenario

    base = bundled_scenario("open_loop_surge" if name in OPTIONS else "nominal_smc")
    text = (SCENARIO_DIR / f"{base.name}.toml").read_text().replace(f'type = "{base.controller.type}"',
                                                                     f'type = "{name}"')
    path = tmp_path / f"{name}.toml"
    path.write_text(text)
    sc = load_scenario(path).with_overrides(duration=0.5)
    assert sc.controller.type == name
    res = Simulation(sc, scene=False).run()
    assert res.complete, res.error
    assert np.all(np.isfinite(res.log["eta"])) and np.all(np.isfinite(res.log["tau"]))
    assert res.metrics["controller"] == name
