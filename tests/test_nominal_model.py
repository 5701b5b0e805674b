"""The controller's own model: [controller] nominal_model (plant | derived | lab_sim | rigid) and
nominal_scale, what reaches the SMC's kernel row, its checks, metrics.json, the listing, and the
principle that the plant's uncertainty never moves the controller's model."""

from __future__ import annotations

import json
import re
import textwrap
from pathlib import Path

import numpy as np
import pytest

from ucat_twin.campaign.runner import prepare, run_samples
from ucat_twin.campaign.spec import load_campaign
from ucat_twin.control.laws.base import SMC_NOMINAL
from ucat_twin.control.nominal_model import (NOMINAL_MODELS, NOMINAL_P_SIZE, SCALE_AXES, NominalModel, NominalScale,
                                             controller_model)
from ucat_twin.core.errors import ConfigError, ScenarioError
from ucat_twin.core.params import HullParams
from ucat_twin.core.paramsets import parameter_set
from ucat_twin.sim.build import build_controller, build_twin
from ucat_twin.sim.loop import Simulation
from ucat_twin.sim.scenario import SCENARIO_DIR, load_scenario, scenario_from_dict

_MSG_RE = re.compile(r"^(?P<file>.+?): (?P<field>\S+): (?P<problem>.+) \(got (?P<got>.+); allowed (?P<allowed>.+)\)$")
HEAD = 'name = "t"\nduration = 10.0\n[controller]\ntype = "smc"\n'


def _sc(name: str, duration: float | None = None, **controller):
    d = load_scenario(SCENARIO_DIR / f"{name}.toml").to_dict()
    if duration is not None:
        d["duration"] = duration
    d["controller"].update(controller)
    return scenario_from_dict(d)


def _row(scenario) -> np.ndarray:
    """The nominal-model row inside the SMC's kernel parameters (what Eq. 44 reads)."""
    return build_controller(scenario).controller.params[SMC_NOMINAL:SMC_NOMINAL + NOMINAL_P_SIZE]


def test_the_default_is_the_plants_own_set():
    s = _sc("nominal_smc")
    assert s.controller.nominal_model == "plant" and s.model.parameters == "derived"
    derived = NominalModel(parameter_set("derived").hull)
    np.testing.assert_array_equal(_row(s), derived.params)
    # the derived plant's nominal values: 19 kg + its added mass, not the lab_sim set's 59 / 168 kg
    m = np.diag(derived.M)
    assert 22.0 < m[0] < 23.0 and 45.0 < m[2] < 46.0 and 0.55 < m[5] < 0.56
    assert not np.array_equal(_row(s), NominalModel().params)


def test_each_choice_reaches_the_kernel_row():
    lab = NominalModel(HullParams())  # the lab_sim set: the field defaults of HullParams
    np.testing.assert_array_equal(_row(_sc("nominal_smc", nominal_model="lab_sim")), lab.params)
    np.testing.assert_array_equal(_row(_sc("nominal_smc", nominal_model="derived")),
                                  NominalModel(parameter_set("derived").hull).params)
    # on a lab_sim plant, "plant" is the lab_sim set and "derived" still the derived one
    d = _sc("nominal_smc").to_dict()
    d["model"]["parameters"] = "lab_sim"
    on_lab = scenario_from_dict(d)
    np.testing.assert_array_equal(_row(on_lab), lab.params)
    d["controller"]["nominal_model"] = "derived"
    np.testing.assert_array_equal(_row(scenario_from_dict(d)), NominalModel(parameter_set("derived").hull).params)


def test_rigid_is_mass_and_inertia_only_and_keeps_the_restoring_forces():
    rigid = controller_model("rigid", "derived")
    hull = parameter_set("derived").hull
    np.testing.assert_array_equal(np.diag(rigid.M), [hull.mass] * 3 + list(hull.inertia))
    assert np.all(rigid.quadratic_damping == 0.0) and np.all(rigid.linear_damping == 0.0)
    plant = controller_model("plant", "derived")
    eta = np.array([0.0, 0.0, 0.3, 0.1, -0.2, 0.4])
    np.testing.assert_array_equal(rigid.restoring(eta), plant.restoring(eta))
    nu = np.array([0.2, -0.1, 0.05, 0.1, 0.0, 0.3])
    assert abs(rigid.damping(nu)).sum() == 0.0
    np.testing.assert_array_equal(_row(_sc("nominal_smc", nominal_model="rigid")), rigid.params)


def test_nominal_scale_multiplies_the_axes_it_names_only():
    base = controller_model("plant", "derived")
    s = _sc("nominal_smc", nominal_scale={"mass_x": 2.0, "inertia_psi": 0.5, "damping_z": 0.0, "damping_psi": 3.0})
    m = build_controller(s).controller.model
    f = np.array([2.0, 1.0, 1.0, 1.0, 1.0, 0.5])
    np.testing.assert_array_equal(np.diag(m.M), np.diag(base.M) * f)
    np.testing.assert_array_equal(m.quadratic_damping, base.quadratic_damping * [1, 1, 0, 1, 1, 3])
    # C(nu) is linear in M and follows it; the weight W = m g does not (gravity, not inertia)
    nu = np.array([0.1, 0.2, 0.0, 0.0, 0.0, 0.5])
    assert (m.coriolis(nu) @ nu)[1] == pytest.approx(2.0 * (base.coriolis(nu) @ nu)[1])
    assert m.weight == base.weight and m.buoyancy == base.buoyancy
    # all 1.0: the model unchanged, bit for bit
    np.testing.assert_array_equal(_row(_sc("nominal_smc", nominal_scale={"mass_x": 1.0})), base.params)
    assert s.to_dict()["controller"]["nominal_scale"] == {"mass_x": 2.0, "inertia_psi": 0.5, "damping_z": 0.0,
                                                          "damping_psi": 3.0}
    assert scenario_from_dict(json.loads(json.dumps(s.to_dict()))).controller == s.controller
    with pytest.raises(ConfigError, match="mass_x"):
        NominalScale(mass_x=0.0)


def test_nominal_scale_inherits_key_by_key(tmp_path):
    (tmp_path / "belief.toml").write_text('[controller]\nnominal_model = "lab_sim"\n'
                                          "nominal_scale = { mass_x = 0.5, damping_x = 2.0 }\n")
    p = tmp_path / "c.toml"
    p.write_text('base = "belief.toml"\n' + HEAD + "nominal_scale = { damping_x = 0.25 }\n")
    s = load_scenario(p)
    assert s.controller.nominal_model == "lab_sim"
    assert s.controller.nominal_scale.changed() == {"mass_x": 0.5, "damping_x": 0.25}


BAD = [
    ("unknown_model", HEAD + 'nominal_model = "derivd"\n', "controller.nominal_model", "'derivd'",
     "plant | derived | lab_sim | rigid"),
    ("model_not_a_string", HEAD + "nominal_model = 1\n", "controller.nominal_model", "1", "plant | derived"),
    ("unknown_axis", HEAD + "nominal_scale = { mass_psi = 1.1 }\n", "controller.nominal_scale.mass_psi",
     "'mass_psi'", "mass_x, mass_y"),
    ("zero_mass", HEAD + "nominal_scale = { mass_x = 0.0 }\n", "controller.nominal_scale.mass_x", "0.0", "(0, 10]"),
    ("too_large", HEAD + "nominal_scale = { damping_y = 11 }\n", "controller.nominal_scale.damping_y", "11",
     "[0, 10]"),
    ("negative_damping", HEAD + "nominal_scale = { damping_y = -0.1 }\n", "controller.nominal_scale.damping_y",
     "-0.1", "[0, 10]"),
    ("nan", HEAD + "nominal_scale = { inertia_psi = nan }\n", "controller.nominal_scale.inertia_psi", "nan",
     "(0, 10]"),
    ("string", HEAD + 'nominal_scale = { inertia_psi = "2" }\n', "controller.nominal_scale.inertia_psi", "'2'",
     "(0, 10]"),
    ("not_a_table", HEAD + "nominal_scale = 2.0\n", "controller.nominal_scale", "2.0", "mass_x"),
]


@pytest.mark.parametrize("text, fld, value, allowed", [c[1:] for c in BAD], ids=[c[0] for c in BAD])
def test_bad_model_fields_are_one_line_errors(tmp_path, text, fld, value, allowed):
    p = tmp_path / "bad.toml"
    p.write_text(text)
    with pytest.raises(ScenarioError) as exc:
        load_scenario(p)
    m = _MSG_RE.match(str(exc.value))
    assert m and m["field"] == fld and m["got"] == value and allowed in m["allowed"], str(exc.value)


def test_the_plant_drawn_from_its_box_never_moves_the_controllers_model(tmp_path):
    """The principle: plant.* axes (and [water] net_buoyancy) move the true plant only."""
    p = tmp_path / "box.toml"
    p.write_text(textwrap.dedent("""
        base = ["nominal_smc"]
        duration = 1.0
        [axes.plant.added_mass_surge]
        scale = [0.8, 1.7]
        steps = 2
        [axes.plant.net_buoyancy]
        values = [0.1, 1.5]
        """))
    nominal = _row(_sc("nominal_smc"))
    keys = set()
    for task in load_campaign(p).tasks():
        sc, pset = prepare(task)
        assert pset is not None and pset.hull != parameter_set("derived").hull  # the plant is drawn
        keys.add(build_twin(sc, parameters=pset).model_key)
        np.testing.assert_array_equal(_row(sc), nominal)  # the model is not
    assert len(keys) == 4


def test_metrics_and_summary_record_the_model():
    from ucat_twin.app.cli import _summary_line

    m = Simulation(_sc("nominal_smc", 0.05, nominal_scale={"mass_x": 1.5})).run().metrics
    nm = m["nominal_model"]
    assert nm["model"] == "plant" and nm["set"] == "derived" and nm["scale"] == {"mass_x": 1.5}
    assert nm["mass_diagonal"] == pytest.approx(np.diag(controller_model("plant", "derived",
                                                                         NominalScale(mass_x=1.5)).M).tolist())
    json.dumps(m)
    assert "model plant = derived x mass_x=1.5" in _summary_line("t", m)
    lab = Simulation(_sc("nominal_smc", 0.05, nominal_model="lab_sim")).run().metrics["nominal_model"]
    assert lab["model"] == lab["set"] == "lab_sim" and lab["mass_diagonal"][0] == 59.0
    assert Simulation(_sc("nominal_pid", 0.05)).run().metrics["nominal_model"] is None


def test_a_pid_scenario_takes_the_field_and_ignores_it():
    """A model-free law (Eq. 42) has no model: a shared base may set nominal_model for every law;
    the PID's run is the same and its metrics record no model."""
    a = Simulation(_sc("fr_pid", 1.0)).run()
    b = Simulation(_sc("fr_pid", 1.0, nominal_model="lab_sim", nominal_scale={"mass_z": 2.0})).run()
    np.testing.assert_array_equal(a.log.data, b.log.data)
    assert b.metrics["nominal_model"] is None


def test_the_model_changes_the_smc_run():
    plant = Simulation(_sc("nominal_smc", 2.0)).run()
    lab = Simulation(_sc("nominal_smc", 2.0, nominal_model="lab_sim")).run()
    # Eq. 44's M scales every acceleration: the lab_sim model (59 kg against 22.5 kg in surge) asks more
    assert np.mean(np.abs(lab.log["tau"][:, 0])) > np.mean(np.abs(plant.log["tau"][:, 0]))


def test_list_shows_the_controllers_model(capsys):
    from ucat_twin.app.cli import main

    assert main(["list"]) == 0
    rows = {line.split()[0]: line for line in capsys.readouterr().out.splitlines() if line.strip()}
    assert "model plant = derived" in rows["nominal_smc"]
    assert "model" not in rows["nominal_pid"].split("]")[0]


def test_model_axes_in_a_campaign_equal_the_scenarios_run_alone(tmp_path):
    p = tmp_path / "m.toml"
    p.write_text(textwrap.dedent("""
        base = ["nominal_pid", "nominal_smc"]
        duration = 1.5
        [axes.nominal_model]
        values = ["plant", "lab_sim", "rigid"]
        [axes.nominal_scale.damping_x]
        values = [1.0, 2.0]
        """))
    tasks = load_campaign(p).tasks()
    # 6 points x 2 bases; the PID takes no model: its base runs once
    assert len(tasks) == 7 and sum(t.controller == "pid" for t in tasks) == 1
    rows = run_samples(tasks)
    for t, r in zip(tasks, rows):
        if t.controller == "pid":
            assert t.scenario["controller"]["nominal_model"] == "plant"
            continue
        extra = {"nominal_model": t.point["nominal_model"]}
        if t.point["nominal_scale.damping_x"] != 1.0:
            extra["nominal_scale"] = {"damping_x": t.point["nominal_scale.damping_x"]}
        alone = Simulation(_sc("nominal_smc", 1.5, **extra)).run().metrics
        got = json.loads(json.dumps(r["metrics"], default=float))
        assert got == json.loads(json.dumps(alone, default=float)), t.point
        assert got["nominal_model"]["model"] == t.point["nominal_model"]


@pytest.mark.parametrize("axes, fld", [
    ("[axes.nominal_model]\nvalues = [\"exact\"]\n", "axes.nominal_model.values[0]"),
    ("[axes.nominal_scale.mass_q]\nvalues = [1.0]\n", "axes.nominal_scale.mass_q"),
    ("[axes.nominal_scale.mass_x]\nvalues = [0.0]\n", "axes.nominal_scale.mass_x.values[0]"),
])
def test_bad_model_axes_are_refused(tmp_path, axes, fld):
    p = tmp_path / "m.toml"
    p.write_text('base = ["nominal_smc"]\nduration = 1.0\n' + axes)
    with pytest.raises(ConfigError) as exc:
        load_campaign(p)
    assert f": {fld}: " in str(exc.value), str(exc.value)


def test_a_model_axis_needs_a_base_whose_law_takes_a_model(tmp_path):
    p = tmp_path / "m.toml"
    p.write_text('base = ["nominal_pid"]\nduration = 1.0\n[axes.nominal_model]\nvalues = ["lab_sim"]\n')
    with pytest.raises(ConfigError, match=r"axes\.nominal_model: no base scenario runs a law that takes a model"):
        load_campaign(p)


def test_every_choice_and_axis_is_named_once():
    assert NOMINAL_MODELS == ("plant", "derived", "lab_sim", "rigid")
    assert len(SCALE_AXES) == 12 and SCALE_AXES[0] == "mass_x" and SCALE_AXES[-1] == "damping_psi"
    from ucat_twin.campaign.spec import AXES

    assert AXES["nominal_model"].choices is NOMINAL_MODELS
