"""The compiled external-action input (ucat_twin.control.controller.EXTERNAL_INPUT): a wrench or fin
command written into the engine's buffer replaces the control law's output inside the compiled tick.

Feeding back what the law computed must reproduce the law's own run bit for bit (the same
allocation, filters and physics), in a run with a fault that switches the allocation mid-run."""

from __future__ import annotations

import numpy as np
import pytest

from ucat_twin.core.errors import ConfigError
from ucat_twin.sim.engine import Engine
from ucat_twin.sim.loop import Simulation
from ucat_twin.sim.scenario import SCENARIO_DIR, load_scenario, scenario_from_dict

DUR = 3.0


def _sc(name="fr_fails_mid_smc"):
    d = load_scenario(SCENARIO_DIR / f"{name}.toml").to_dict()
    d["duration"] = DUR
    for f in d.get("faults", []):
        f["time"] = 1.5  # the fault path inside the short run
    return scenario_from_dict(d, source=name, base_dir=SCENARIO_DIR)


@pytest.fixture(scope="module")
def law_run():
    cmds = []  # the allocation's command of each tick, before the filters (the log keeps the filtered one)
    res = Simulation(_sc()).run(on_tick=lambda s: cmds.append(np.hstack([s.controller.info.amplitude_cmd,
                                                                            s.controller.info.zero_direction_cmd])))
    res.allocation_cmd = np.array(cmds)
    return res


def _replay(mode, rows):
    sim = Simulation(_sc())
    sim.engine.set_command_mode(mode)
    for k in range(sim.n_ticks):
        sim.engine.command(rows[k][None, :])
        sim.tick()
    return sim.log


def test_a_wrench_equal_to_the_law_s_gives_the_law_s_run_bit_for_bit(law_run):
    log = law_run.log
    assert len(log) == round(DUR / 0.01) and np.any(log["fault"] != 0)  # the fault is inside the run
    replay = _replay("wrench", log["tau"])
    np.testing.assert_array_equal(replay.data, log.data)


def test_fin_commands_equal_to_the_allocation_s_give_the_same_motion_bit_for_bit(law_run):
    log = law_run.log
    rows = law_run.allocation_cmd
    replay = _replay("fins", rows)
    for col in ("eta", "nu", "amplitude_cmd", "zero_direction_cmd", "amplitude_real", "zero_direction_real", "thrust"):
        np.testing.assert_array_equal(replay[col], log[col], err_msg=col)
    assert not replay["tau"].any()  # no wrench demanded: the allocation was bypassed


def test_fin_amplitudes_are_bounded_to_the_actuator_limit():
    sim = Simulation(_sc("nominal_pid"))
    sim.engine.set_command_mode("fins")
    sim.engine.command(np.array([[5.0, -1.0, 0.6, 0.6, 7.0, 0.0, 0.0, 0.0]]))
    sim.tick()
    info = sim.controller.info
    a_max = sim.controller.fin.a_max
    np.testing.assert_array_equal(info.amplitude_cmd, [a_max, 0.0, 0.6, 0.6])
    assert info.allocation.saturated
    assert info.zero_direction_cmd[0] == pytest.approx(7.0 - 2 * np.pi)


def test_bad_commands_are_refused_and_nothing_is_written():
    eng = Engine([_sc("nominal_pid")], log="none")
    before = eng.CS.copy()
    for bad, what in ((np.full((1, 6), np.nan), "nan"), (np.full((1, 8), np.inf), "inf"),
                      (np.zeros((1, 5)), "shape"), (np.zeros((2, 6)), "shape")):
        with pytest.raises(ConfigError, match="command"):
            eng.command(bad)
    np.testing.assert_array_equal(eng.CS, before)
    with pytest.raises(ConfigError, match="command mode = 'torque' is invalid; allowed: law, wrench, fins"):
        eng.set_command_mode("torque")
