"""The fault table (ucat_twin.core.faults): every kind runs in a scenario, a campaign axis, the
report's fault text and the overlay's colour, all read from its row."""

from __future__ import annotations

import numpy as np
import pytest

from ucat_twin.campaign.runner import STATE_DONE, run_samples
from ucat_twin.campaign.spec import AXES, load_campaign
from ucat_twin.core import constants
from ucat_twin.core.faults import FAULT_CODE, FAULT_KINDS, FAULT_RGBA, FAULT_TABLE, fault_kind
from ucat_twin.core.types import FaultSpec
from ucat_twin.report.runs import faults_text
from ucat_twin.sim import engine
from ucat_twin.sim.loop import Simulation
from ucat_twin.sim.scenario import SCENARIO_DIR, load_scenario
from ucat_twin.viz import overlays

RUN_S = 0.6
"""s, each kind's run: the fault at 0.2 s, then 40 control ticks with it."""
FAULT_T = 0.2


def _entry(kind: str) -> str:
    k = fault_kind(kind)
    eff = "\neffectiveness = 0.5" if k.takes_effectiveness else ""
    return f'[[faults]]\nfin = "FR"\nkind = "{kind}"\ntime = {FAULT_T}{eff}\n'


def _base_text() -> str:
    return (SCENARIO_DIR / "nominal_smc.toml").read_text()  # no fault (its [[faults]] lines are comments)


def test_the_vocabulary_is_the_table():
    assert constants.FAULT_KINDS == FAULT_KINDS == tuple(k.name for k in FAULT_TABLE)
    assert constants.SWITCHING_KINDS == tuple(k.name for k in FAULT_TABLE if k.switches_allocation)
    assert engine.FAULT_CODE == FAULT_CODE and FAULT_CODE[None] == 0
    assert AXES["fault_kind"].choices == FAULT_KINDS
    assert overlays.FAULT_RGBA == FAULT_RGBA


@pytest.mark.parametrize("kind", FAULT_KINDS)
def test_every_kind_runs_in_a_scenario(kind, tmp_path):
    k = fault_kind(kind)
    path = tmp_path / f"{kind}.toml"
    path.write_text(_base_text() + "\n" + _entry(kind))
    sc = load_scenario(path).with_overrides(duration=RUN_S)
    assert sc.faults[0].spec == FaultSpec("FR", kind, 0.5 if k.takes_effectiveness else None)
    sim = Simulation(sc, scene=False)
    res = sim.run()
    assert res.complete, res.error
    t, code = res.log["t"], res.log["fault_FR"]
    assert np.all(code[t < FAULT_T - 1e-9] == 0.0) and np.all(code[t > FAULT_T + 0.011] == k.code)
    assert sim.twin.faults == {"FR": kind}
    # the controller switches its allocation for the kinds that the table says switch
    assert (sim.controller.allocation_faulty == ("FR",)) == k.switches_allocation
    assert np.all(np.isfinite(res.log["eta"]))


def test_every_kind_is_a_campaign_axis_value_that_runs(tmp_path):
    (tmp_path / "base.toml").write_text(_base_text() + "\n" + _entry(FAULT_KINDS[0]))
    values = ", ".join(f'"{k}"' for k in FAULT_KINDS)
    (tmp_path / "kinds.toml").write_text(
        f'name = "kinds"\ndescription = "every fault kind"\nbase = ["base.toml"]\nsampling = "grid"\n'
        f"duration = {RUN_S}\n\n[axes.fault_kind]\nvalues = [{values}]\n\n"
        "[axes.fault_effectiveness]\nvalues = [0.5]\n")
    camp = load_campaign(tmp_path / "kinds.toml")
    tasks = camp.tasks()
    assert sorted(t.scenario["faults"][0]["kind"] for t in tasks) == sorted(FAULT_KINDS)
    rows = run_samples(tasks)
    assert [r["state"] for r in rows] == [STATE_DONE] * len(tasks), [r["error"] for r in rows]
    for task, row in zip(tasks, rows):
        kind = task.scenario["faults"][0]["kind"]
        assert row["metrics"]["faults"][0]["kind"] == kind
        assert row["error"] is None


@pytest.mark.parametrize("kind", FAULT_KINDS)
def test_every_kind_has_its_report_text_and_overlay_colour(kind):
    k = fault_kind(kind)
    eff = 0.5 if k.takes_effectiveness else None
    text = faults_text([{"fin": "RL", "kind": kind, "time": 30.0, "effectiveness": eff}])
    assert text == f"RL {k.text(eff)} at 30 s"
    assert k.label in text and (("50%" in text) == k.takes_effectiveness)
    rgba = overlays.FAULT_RGBA[kind]
    assert len(rgba) == 4 and all(0.0 <= c <= 1.0 for c in rgba) and rgba[3] == 1.0


def test_the_twin_implements_every_plant_action():
    from ucat_twin.plant import twin

    for k in FAULT_TABLE:
        assert callable(getattr(twin.Twin, twin._PLANT_ACTIONS[k.plant]))


@pytest.mark.parametrize("kind", FAULT_KINDS)
def test_every_kind_is_drawn_in_its_colour(kind, tmp_path):
    """The renderer's scene gives the faulty fin its kind's colour (the model's colours untouched)."""
    import mujoco
    from mujoco.rendering.classic import gl_context

    from ucat_twin.viz import render

    if not getattr(gl_context.GLContext, "__module__", "").startswith("mujoco.egl"):
        pytest.skip("offscreen rendering needs MUJOCO_GL=egl set before MuJoCo is imported")
    path = tmp_path / f"{kind}.toml"
    path.write_text(_base_text() + "\n" + _entry(kind).replace(f"time = {FAULT_T}", "time = 0.0"))
    sim = Simulation(load_scenario(path).with_overrides(duration=0.05))
    rgba0 = sim.twin.model.geom_rgba.copy()
    with render.FrameRenderer(sim, render.RenderOptions(width=64, height=48, antialias=0)) as fr:
        sim.run(on_tick=fr.observe)
        fr.render(sim)
        scene = fr._renderer.scene
        geoms = [scene.geoms[i] for i in range(scene.ngeom) if scene.geoms[i].objtype == mujoco.mjtObj.mjOBJ_GEOM]
        want = np.asarray(FAULT_RGBA[kind], dtype=np.float32)
        faulty = [g for g in geoms if g.objid in fr._fin_geoms["FR"]]
        healthy = [g for g in geoms if g.objid in fr._fin_geoms["RL"]]
        assert faulty and all(np.allclose(g.rgba, want) for g in faulty)
        assert healthy and not any(np.allclose(g.rgba, want) for g in healthy)
    assert np.array_equal(sim.twin.model.geom_rgba, rgba0)
