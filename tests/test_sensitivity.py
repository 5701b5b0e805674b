"""app/sensitivity.py: the plants of the study and the flip table (logic on hand-made findings; the
runs themselves are the paper runs, tested elsewhere)."""

import pytest

from ucat_twin.app import sensitivity as sens
from ucat_twin.core import paramsets as ps


def test_every_uncertain_value_at_both_ends():
    plants = sens.plants("derived")
    assert plants[0] == ("nominal", {})
    assert len(plants) == 1 + 2 * len(ps.parameter_set("derived").uncertain)
    u = ps.parameter_set("derived").uncertain["blade_cn"]
    assert ("blade_cn:low", {"blade_cn": u.low}) in plants and ("blade_cn:high", {"blade_cn": u.high}) in plants
    for _, ov in plants[1:]:
        ps.vary("derived", **ov)  # every end is inside its own range


def _plant(holds):
    return {"overrides": {}, "runs": {}, "n_runs": 10,
            "findings": {f: {"holds": h, "explanation": ""} for f, h in zip(sens.FINDING_IDS, holds)}}


def test_flip_table_names_fragile_findings_and_what_flips_them():
    study = {"set": "derived", "plants": {
        "nominal": _plant([True, False, True, None, True]),
        "drag_surge:low": _plant([False, False, True, None, True]),
        "drag_surge:high": _plant([True, True, True, None, True]),
        "blade_cn:low": {"overrides": {}, "runs": {}, "n_runs": 10},  # not finished: left out
    }}
    rows = {r["id"]: r for r in sens.flip_table(study)}
    f = sens.FINDING_IDS
    assert rows[f[0]]["verdict"] == "fragile"
    assert rows[f[0]]["flipped_by"] == ["drag_surge:low"]
    assert rows[f[1]]["verdict"].startswith("not reproduced; holds at some end")
    assert rows[f[1]]["flipped_by"] == ["drag_surge:high"]
    assert rows[f[2]]["verdict"] == "robust"
    assert rows[f[3]]["verdict"] == "not evaluated"
    assert rows[f[5]]["verdict"] == "not evaluated"  # no plant has a verdict for it
    md = sens.study_markdown(study)
    assert f"| {f[0]} | holds | fragile | drag_surge:low |" in md
    assert "blade_cn:low |" not in md


def test_bad_options_are_refused(tmp_path):
    from ucat_twin.core.errors import ConfigError

    with pytest.raises(ConfigError, match="--only 'thrust'"):
        sens.run_cli(tmp_path, only=["thrust"])
    with pytest.raises(ConfigError, match="--jobs"):
        sens.run_cli(tmp_path, jobs=0)


def test_cli_writes_the_study_into_out(tmp_path, capsys):
    """`ucat-twin sensitivity --out DIR` end to end: three plants (nominal, one value at both ends)
    x the ten paper runs, 0.5 s each; the study lands in DIR, complete, with a flip row per finding."""
    import json

    from ucat_twin.app.cli import main

    out = tmp_path / "sens"
    rc = main(["sensitivity", "--out", str(out), "--jobs", "1", "--duration", "0.5", "--only", "blade_cn",
               "--store", str(tmp_path / "store")])
    assert rc == 0, capsys.readouterr().err
    study = json.loads((out / "sensitivity.json").read_text())
    assert study["complete"] is True
    assert set(study["plants"]) == {"nominal", "blade_cn:low", "blade_cn:high"}
    assert all(p["n_runs"] == 10 for p in study["plants"].values())
    assert [r["id"] for r in study["flips"]] == list(sens.FINDING_IDS)
    assert (out / "sensitivity.md").is_file()
    assert "30 runs (30 run now, 0 errors)" in capsys.readouterr().out
    # the runs are the campaign engine's: the nominal and the high-end runs are the ones a single
    # Simulation of the same scenario and plant gives, bit for bit
    from ucat_twin.sim.build import build_twin
    from ucat_twin.sim.loop import Simulation
    from ucat_twin.sim.scenario import SCENARIO_DIR, load_scenario

    sc = load_scenario(SCENARIO_DIR / "fr_pid.toml").with_overrides(duration=0.5)
    u = ps.parameter_set("derived").uncertain["blade_cn"]
    assert study["plants"]["blade_cn:high"]["overrides"] == {"blade_cn": u.high}
    for label, pset in (("nominal", None), ("blade_cn:high", ps.vary("derived", blade_cn=u.high))):
        m = Simulation(sc, twin=build_twin(sc, parameters=pset)).run().metrics
        assert study["plants"][label]["runs"]["fr_pid"]["rms_position"] == m["rms_position"]
    # a second invocation finds every run in the store, runs none and writes the same study
    first = (out / "sensitivity.json").read_bytes()
    rc = main(["sensitivity", "--out", str(out), "--jobs", "1", "--duration", "0.5", "--only", "blade_cn",
               "--store", str(tmp_path / "store")])
    assert rc == 0 and "30 runs (0 run now, 0 errors)" in capsys.readouterr().out
    assert (out / "sensitivity.json").read_bytes() == first


def test_the_study_is_a_one_at_a_time_campaign():
    """scenarios/campaigns/sensitivity.toml: the nominal plant, then each uncertain value alone at
    the low and the high end of its documented range (the plants() of the study), x the ten runs."""
    from ucat_twin.campaign.spec import PLANT_PREFIX
    from ucat_twin.sim.scenario import PAPER_SCENARIOS

    camp = sens.study_campaign()
    assert camp.sampling == "one_at_a_time"
    pts = camp.design()
    want = sens.plants("derived")
    assert len(pts) == len(want) == 29
    for pt, (label, ov) in zip(pts, want):
        assert {k[len(PLANT_PREFIX):]: v for k, v in pt.items()} == ov
        assert sens._label(pt, camp.axes) == label
    tasks = camp.tasks()
    assert len(tasks) == 29 * len(PAPER_SCENARIOS) and {t.base for t in tasks} == set(PAPER_SCENARIOS)
    only = sens.study_campaign(only=["drag_yaw"], duration=2.0)
    assert [sens._label(p, only.axes) for p in only.design()] == ["nominal", "drag_yaw:low", "drag_yaw:high"]
    assert {t.scenario["duration"] for t in only.tasks()} == {2.0}
    lab = sens.study_campaign("lab_sim")
    assert {b.model.parameters for b in lab.bases} == {"lab_sim"}
    assert len(lab.design()) == len(sens.plants("lab_sim"))


def test_one_at_a_time_sampling_in_a_campaign_file(tmp_path):
    from ucat_twin.campaign.spec import CampaignError, load_campaign

    f = tmp_path / "oat.toml"
    f.write_text('name = "oat"\nbase = "fr_smc"\nsampling = "one_at_a_time"\n'
                 '[axes.fault_fin]\nvalues = ["FR", "RL"]\n[axes.fault_time]\nrange = [10.0, 20.0]\n')
    camp = load_campaign(f)
    assert camp.design() == [{}, {"fault_fin": "FR"}, {"fault_fin": "RL"}, {"fault_time": 10.0},
                             {"fault_time": 20.0}]
    f.write_text('name = "oat"\nbase = "fr_smc"\nsampling = "one_at_a_time"\nsamples = 4\n'
                 '[axes.fault_fin]\nvalues = ["FR"]\n')
    with pytest.raises(CampaignError, match="samples"):
        load_campaign(f)
