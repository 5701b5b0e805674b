"""One path for a fault: a validated FaultSpec goes from a viewer key or the scenario's
schedule through Simulation.fail, which asks the controller first and changes the twin only when
the controller accepted. After any key sequence the twin and the controller hold the same faults.

The keys are driven through the viewer's own key handling (viz.viewer.apply_key, and the
ViewerLoop that queues them as MuJoCo's key callback does) on a headless Simulation: no window."""

from __future__ import annotations

import contextlib

import numpy as np
import pytest

from ucat_twin.control.controller import FaultRefused
from ucat_twin.core.constants import SWITCHING_KINDS
from ucat_twin.core.errors import ConfigError
from ucat_twin.core.types import FaultSpec
from ucat_twin.sim.loop import Simulation
from ucat_twin.sim.scenario import scenario_from_dict
from ucat_twin.viz import viewer

KEYS = tuple(viewer.KEY_ACTIONS) + ("x",)  # every viewer key and one that does nothing


def _sim(faults=(), **fault_handling) -> Simulation:
    data = {"name": "keys", "duration": 5.0, "faults": list(faults)}
    if fault_handling:
        data["fault_handling"] = fault_handling
    return Simulation(scenario_from_dict(data), scene=False)


def _assert_agree(sim: Simulation) -> None:
    twin = dict(sim.twin.faults)
    assert twin == sim.controller.notified, (twin, sim.controller.notified)
    assert sum(kind in SWITCHING_KINDS for kind in twin.values()) <= 2


def _assert_allocation_follows(sim: Simulation) -> None:
    """Known mode, no delay: after a tick the allocation drops exactly the twin's lost fins."""
    lost = {fin for fin, kind in sim.twin.faults.items() if kind in SWITCHING_KINDS}
    assert set(sim.controller.allocation_faulty) == lost
    force = np.asarray(sim.controller.info.allocation.force)
    for i, fin in enumerate(("FR", "RR", "RL", "FL")):
        if fin in lost:
            assert force[i] == 0.0


def test_a_third_fin_is_refused_by_the_controller_and_left_healthy_in_the_twin():
    sim = _sim()
    msgs = [viewer.apply_key(sim, k)[2] for k in ("1", "2", "3")]
    assert msgs[:2] == ["FR dead", "RR dead"]
    assert msgs[2].startswith("RL not failed: cannot treat fin 'RL' as failed: FR, RR already are"), msgs[2]
    assert sim.twin.faults == {"FR": "dead", "RR": "dead"}
    _assert_agree(sim)
    sim.tick()
    _assert_allocation_follows(sim)
    assert viewer.apply_key(sim, "1")[2] == "FR is already failed"
    assert viewer.apply_key(sim, "0")[2] == "all fins healed"
    assert sim.twin.faults == {} and sim.controller.notified == {}
    sim.tick()
    assert sim.controller.allocation_faulty == ()


def test_any_key_sequence_keeps_the_twin_and_the_controller_in_agreement():
    rng = np.random.default_rng(11)
    sim = _sim()
    for _ in range(300):
        key = KEYS[rng.integers(len(KEYS))]
        viewer.apply_key(sim, key)
        _assert_agree(sim)
        if rng.random() < 0.5:
            sim.tick()
            _assert_allocation_follows(sim)


def test_the_viewer_loop_applies_queued_keys_through_the_same_path():
    class Window:  # the part of MuJoCo's viewer handle the key path uses: its lock
        user_scn = None

        def lock(self):
            return contextlib.nullcontext()

    sim = _sim()
    loop = viewer.ViewerLoop(sim, Window(), out=open("/dev/null", "w"))
    for key in "1243 40":
        loop.key_callback(ord(key))
    loop._apply_keys()
    results = [(e["key"], e["result"]) for e in loop.events]
    assert results[:3] == [("1", "FR dead"), ("2", "RR dead"), ("4", "FL not failed: cannot treat fin 'FL' "
                           "as failed: FR, RR already are, and the allocation handles at most 2 failed fins")]
    assert results[3][1].startswith("RL not failed") and results[4] == (" ", "paused")
    assert results[5][1].startswith("FL not failed") and results[6] == ("0", "all fins healed")
    assert loop.paused
    _assert_agree(sim)
    loop.key_callback(ord("3"))
    loop._apply_keys()
    assert sim.twin.faults == {"RL": "dead"} == {f: k for f, k in sim.controller.notified.items()}


def test_a_scheduled_fault_the_controller_refuses_changes_neither_and_is_recorded():
    sim = _sim(faults=[{"fin": "FL", "kind": "stuck", "time": 0.05}])
    viewer.apply_key(sim, "1")
    viewer.apply_key(sim, "3")
    for _ in range(10):
        sim.tick()
        _assert_agree(sim)
    assert sim.twin.faults == {"FR": "dead", "RL": "dead"}
    assert len(sim.refused) == 1
    t, spec, reason = sim.refused[0]
    assert spec == FaultSpec("FL", "stuck") and t == pytest.approx(0.05) and "at most 2" in reason


def test_a_partial_fault_is_accepted_beside_two_lost_fins_and_reaches_both():
    sim = _sim(faults=[{"fin": "RR", "kind": "partial", "effectiveness": 0.4, "time": 0.0}])
    viewer.apply_key(sim, "1")
    viewer.apply_key(sim, "4")
    sim.tick()
    assert sim.twin.faults == {"FR": "dead", "FL": "dead", "RR": "partial"}
    _assert_agree(sim)
    _assert_allocation_follows(sim)


def test_fail_takes_only_a_validated_fault():
    sim = _sim()
    with pytest.raises(ConfigError, match="a fault must be a FaultSpec, got tuple"):
        sim.fail(("FR", "dead"))
    with pytest.raises(ConfigError, match="fault fin='XX' is unknown"):
        sim.fail(FaultSpec("XX", "dead"))
    sim.fail(FaultSpec("FR", "dead"))
    sim.fail(FaultSpec("RL", "stuck"))
    with pytest.raises(FaultRefused):
        sim.fail(FaultSpec("RR", "dead"))
    _assert_agree(sim)


def test_detector_mode_keeps_the_same_agreement():
    sim = _sim(mode="detector")
    for key in "12341":
        viewer.apply_key(sim, key)
        _assert_agree(sim)
    assert sim.twin.faults == {"FR": "dead", "RR": "dead"}
